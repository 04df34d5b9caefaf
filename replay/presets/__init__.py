"""Bundled rocket presets (TOML), read by replay.rocket_config.load_preset."""
