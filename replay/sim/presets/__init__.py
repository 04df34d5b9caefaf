"""Bundled rocket presets (TOML), read by replay.sim.rocket_config.load_preset."""
