"""Rocket config loading: presets parse, unknown keys and bad values are rejected with a clear message."""

from __future__ import annotations

from pathlib import Path

import pytest

from replay.sim.rocket_config import load_preset, load_rocket_config, preset_names

MINIMAL = """
name = "tiny"
[rocket]
dry_mass_kg = 1.0
diameter_m = 0.05
length_m = 0.8
cg_from_nose_m = 0.5
cp_from_nose_m = 0.6
roll_inertia_kgm2 = 0.001
pitch_inertia_kgm2 = 0.05
[[stages]]
peak_thrust_n = 50.0
ramp_end_s = 0.1
hold_end_s = 1.0
decay_n_per_s = 100.0
propellant_mass_kg = 0.1
motor_dry_mass_kg = 0.05
"""


def write(tmp_path: Path, text: str, name: str = "rocket.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_every_preset_loads() -> None:
    names = preset_names()
    assert {"high-power", "model", "two-stage", "gentle"} <= set(names), names
    for name in names:
        config = load_preset(name)
        assert config.name == name
        assert config.stages


def test_minimal_config_takes_defaults(tmp_path: Path) -> None:
    config = load_rocket_config(write(tmp_path, MINIMAL))
    assert config.rocket.dry_mass_kg == 1.0
    assert config.launch.pad_time_s == 60.0
    assert config.sensors.axis == "+x"
    assert config.stages[0].eng is None


def test_eng_motor_is_found_and_parsed(tmp_path: Path) -> None:
    text = MINIMAL.split("[[stages]]")[0] + '[[stages]]\nmotor = "AeroTech_K1000T.eng"\n'
    config = load_rocket_config(write(tmp_path, text))
    assert config.stages[0].eng is not None
    assert config.stages[0].eng.name == "K1000T-P"


def test_unknown_key_names_file_section_and_known_keys(tmp_path: Path) -> None:
    path = write(tmp_path, MINIMAL.replace("\ndry_mass_kg", "\ndyr_mass_kg"))
    with pytest.raises(ValueError) as err:
        load_rocket_config(path)
    message = str(err.value)
    assert message.startswith(f"{path}: [rocket] dyr_mass_kg is not a known key (known: "), message
    assert "dry_mass_kg" in message and "cd_mach" in message, message


def test_unknown_key_in_nested_section(tmp_path: Path) -> None:
    path = write(tmp_path, MINIMAL + "[sensors.gyro]\nbias_deg = [0, 0, 0]\n")
    with pytest.raises(ValueError, match=r"\[sensors.gyro\] bias_deg is not a known key"):
        load_rocket_config(path)


def test_unknown_top_level_section(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"top level parachute is not a known key"):
        load_rocket_config(write(tmp_path, MINIMAL + "[parachute]\nx = 1\n"))


def test_bad_axis_lists_the_choices(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r'axis = "\+w" is not one of \+x -x \+y -y \+z -z'):
        load_rocket_config(write(tmp_path, MINIMAL + '[sensors]\naxis = "+w"\n'))


def test_wrong_type_and_missing_key(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"\[rocket\] diameter_m = 'wide' must be a number"):
        load_rocket_config(write(tmp_path, MINIMAL.replace("diameter_m = 0.05", 'diameter_m = "wide"')))
    with pytest.raises(ValueError, match=r"\[rocket\] length_m is required"):
        load_rocket_config(write(tmp_path, MINIMAL.replace("length_m = 0.8\n", "")))


def test_unstable_rocket_is_rejected(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="CP behind CG"):
        load_rocket_config(write(tmp_path, MINIMAL.replace("cp_from_nose_m = 0.6", "cp_from_nose_m = 0.4")))


def test_missing_motor_lists_bundled_ones(tmp_path: Path) -> None:
    text = MINIMAL.split("[[stages]]")[0] + '[[stages]]\nmotor = "Estes_C6.eng"\n'
    with pytest.raises(
        ValueError, match=r'motor = "Estes_C6.eng" not found \(bundled motors: .*AeroTech_K1000T'
    ):
        load_rocket_config(write(tmp_path, text))


def test_bad_toml_and_unknown_preset(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="not valid TOML"):
        load_rocket_config(write(tmp_path, "[rocket\n"))
    with pytest.raises(ValueError, match=r'unknown preset "nope" \(presets: .*high-power'):
        load_preset("nope")


def test_bad_values_name_their_section(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"\[sensors.gyro\] bias_dps\[1\] = 'x' must be a number"):
        load_rocket_config(write(tmp_path, MINIMAL + '[sensors.gyro]\nbias_dps = [0, "x", 0]\n'))
    with pytest.raises(ValueError, match=r"\[sensors.gyro\] bias_dps needs 3 values"):
        load_rocket_config(write(tmp_path, MINIMAL + "[sensors.gyro]\nbias_dps = [0, 0]\n"))
    with pytest.raises(ValueError, match=r"\[launch\] inclination_deg must be in \[0, 45\)"):
        load_rocket_config(write(tmp_path, MINIMAL + "[launch]\ninclination_deg = 60.0\n"))
    with pytest.raises(ValueError, match=r"top level sensors must be a table"):
        load_rocket_config(write(tmp_path, "sensors = 3\n" + MINIMAL))
    with pytest.raises(ValueError, match=r'\[\[stages\]\] mass_model = "burn" is not one of'):
        load_rocket_config(write(tmp_path, MINIMAL + 'mass_model = "burn"\n'))
