"""Motor models: the seed's thrust/mass against hand-built values, RASP parsing on real files."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from estimator.baseline.motor import EngMotor, LinearMass, PiecewiseThrustCurve, impulse_class, parse_eng

REPO = Path(__file__).resolve().parents[2]
TEST_DATA = REPO / "tests" / "data"
SHARED_DATA = REPO.parent / "shared" / "data"  # the real-data folder beside the checkout, if present
SHARED_MOTORS = sorted((SHARED_DATA / "motors").glob("*.eng"))
COMMITTED_MOTORS = sorted((TEST_DATA / "motors").glob("*.eng"))
ALL_MOTORS = COMMITTED_MOTORS + SHARED_MOTORS


def test_seed_thrust_piecewise_values() -> None:
    curve = PiecewiseThrustCurve(peak_thrust_n=1000.0, ramp_end_s=0.1, hold_end_s=2.0, decay_n_per_s=2000.0)
    t = np.array([-1.0, 0.0, 0.05, 0.1, 1.0, 2.0, 2.25, 2.5, 3.0])
    expected = [0.0, 0.0, 500.0, 1000.0, 1000.0, 1000.0, 500.0, 0.0, 0.0]
    np.testing.assert_allclose(curve.thrust_n(t), expected, atol=1e-9)
    assert curve.burnout_s == pytest.approx(2.5)
    assert isinstance(curve.thrust_n(1.0), float)


@settings(deadline=None)  # numpy work per example; timing varies on a shared machine
@given(
    st.floats(10.0, 5000.0),
    st.floats(0.0, 0.5),
    st.floats(0.0, 5.0),
    st.floats(100.0, 1e5),
)
def test_seed_thrust_is_continuous_nonnegative_and_integrates_to_closed_form(
    f: float, t1: float, hold: float, m: float
) -> None:
    curve = PiecewiseThrustCurve(peak_thrust_n=f, ramp_end_s=t1, hold_end_s=t1 + hold, decay_n_per_s=m)
    # The corners are on the grid, so the trapezoid rule is exact up to rounding.
    t = np.unique(np.r_[np.linspace(0.0, curve.burnout_s + 1.0, 20_001), t1, t1 + hold, curve.burnout_s])
    thrust = curve.thrust_n(t)
    assert np.all(thrust >= 0) and np.all(thrust <= f + 1e-9)
    assert np.all(curve.thrust_n(np.linspace(-1.0, -1e-9, 50)) == 0.0)
    # Continuity (except the ramp-less step at t = 0): neighbouring samples differ by at most slope·dt.
    slope = max(f / t1 if t1 > 0 else 0.0, m)
    dt = np.diff(t)
    after_ignition = t[:-1] > 0
    jumps = np.abs(np.diff(thrust))[after_ignition]
    assert np.all(jumps <= slope * dt[after_ignition] * (1 + 1e-6) + 1e-9)
    numeric = np.trapezoid(thrust, t)
    assert numeric == pytest.approx(curve.total_impulse_ns, rel=1e-7), (numeric, curve.total_impulse_ns)


def test_seed_thrust_rejects_bad_parameters() -> None:
    with pytest.raises(ValueError, match="hold_end_s"):
        PiecewiseThrustCurve(peak_thrust_n=100.0, ramp_end_s=1.0, hold_end_s=0.5, decay_n_per_s=10.0)
    with pytest.raises(ValueError, match="peak_thrust_n"):
        PiecewiseThrustCurve(peak_thrust_n=float("nan"), ramp_end_s=0.1, hold_end_s=1.0, decay_n_per_s=10.0)
    with pytest.raises(ValueError, match="decay_n_per_s"):
        PiecewiseThrustCurve(peak_thrust_n=100.0, ramp_end_s=0.1, hold_end_s=1.0, decay_n_per_s=0.0)
    curve = PiecewiseThrustCurve(peak_thrust_n=100.0, ramp_end_s=0.1, hold_end_s=1.0, decay_n_per_s=10.0)
    with pytest.raises(ValueError, match="NaN"):
        curve.thrust_n(np.array([0.0, np.nan]))


def test_linear_mass() -> None:
    mass = LinearMass(initial_kg=20.0, final_kg=16.0, burnout_s=4.0)
    np.testing.assert_allclose(mass.mass_kg(np.array([-1.0, 0.0, 1.0, 4.0, 10.0])), [20, 20, 19, 16, 16])
    assert mass.mass_flow_kgps == pytest.approx(1.0)
    assert isinstance(mass.mass_kg(2.0), float)
    with pytest.raises(ValueError, match="final_kg"):
        LinearMass(initial_kg=10.0, final_kg=12.0, burnout_s=1.0)
    with pytest.raises(ValueError, match="burnout_s"):
        LinearMass(initial_kg=10.0, final_kg=8.0, burnout_s=float("inf"))


@pytest.mark.parametrize(
    ("impulse", "letter"),
    [(2.5, "A"), (2.51, "B"), (1280.0, "J"), (1280.1, "K"), (2560.0, "K"), (7579.0, "M"), (1.0, "1/2A")],
)
def test_impulse_class(impulse: float, letter: str) -> None:
    assert impulse_class(impulse) == letter


def _raw_points(text: str) -> tuple[np.ndarray, np.ndarray]:
    """An independent reading of the points: every two-number line that is not a comment."""
    rows = []
    for line in text.splitlines():
        parts = line.strip().split()
        if len(parts) == 2 and not line.lstrip().startswith(";"):
            rows.append((float(parts[0]), float(parts[1])))
    arr = np.array(rows)
    return arr[:, 0], arr[:, 1]


def test_real_motor_files_are_present() -> None:
    assert len(COMMITTED_MOTORS) >= 2, COMMITTED_MOTORS


@pytest.mark.parametrize("path", ALL_MOTORS, ids=lambda p: f"{p.parent.parent.name}/{p.name}")
def test_parse_real_eng_file(path: Path) -> None:
    text = path.read_text()
    motor = parse_eng(text, source=str(path))
    t_raw, f_raw = _raw_points(text)
    # Independent trapezoid over the raw points, with RASP's implicit (0, 0) start.
    t_ind = np.r_[0.0, t_raw]
    f_ind = np.r_[0.0, f_raw]
    expected = float(np.sum(np.diff(t_ind) * (f_ind[1:] + f_ind[:-1]) / 2))
    assert motor.total_impulse_ns == pytest.approx(expected, rel=1e-12)
    # ... and a dense numerical integral of the interpolated thrust.
    grid = np.linspace(-0.1, motor.burnout_s + 0.1, 400_001)
    dense = np.trapezoid(motor.thrust_n(grid), grid)
    assert dense == pytest.approx(expected, rel=1e-4), f"{path.name}: dense {dense} vs points {expected}"
    # The designation's letter is the impulse class. Test-stand curves may sit a little over the
    # class limit (AeroTech M1939W's TMT curve integrates to 10369 N·s, 1.3 % above M's 10240).
    letter = motor.name[0]
    upper = 1.25 * 2 ** ("ABCDEFGHIJKLMNOPQRSTUVWXYZ".index(letter) + 1)
    assert upper / 2 < motor.total_impulse_ns <= upper * 1.02, (
        f"{path.name}: {motor.total_impulse_ns:.0f} N·s is not class {letter} ({upper / 2:g}, {upper:g}]"
    )
    if motor.total_impulse_ns <= upper:
        assert motor.impulse_class == letter
    # Cesaroni names carry the impulse: "7579M1520" = 7579 N·s.
    m = re.match(r"Cesaroni_(\d+)[A-Z]", path.name)
    if m:
        stated = float(m.group(1))
        assert motor.total_impulse_ns == pytest.approx(stated, rel=0.03), (stated, motor.total_impulse_ns)
    # The designation's number is the certified average thrust (N), measured over a burn time that
    # excludes the ignition and tail-off: it lies between our impulse / last time and the peak.
    number = float(re.match(r"[A-Z](\d+)", motor.name).group(1))  # type: ignore[union-attr]
    peak = float(motor.thrust_n_points.max())
    assert 0.95 * motor.average_thrust_n <= number <= peak, (number, motor.average_thrust_n, peak)
    assert motor.time_s[0] == 0.0 and motor.thrust_n(-1.0) == 0.0 and motor.thrust_n(1e3) == 0.0
    assert 0 < motor.propellant_mass_kg < motor.total_mass_kg


def test_parsed_header_fields() -> None:
    motor = parse_eng((TEST_DATA / "motors" / "Cesaroni_1597K400-14A.eng").read_text())
    assert isinstance(motor, EngMotor)
    assert (motor.name, motor.diameter_mm, motor.length_mm, motor.maker) == ("K400-GR", 54.0, 404.0, "CTI")
    assert motor.delays == "14-13-12-11-10-9-8-7-6-5-4"
    assert motor.propellant_mass_kg == pytest.approx(0.969)
    assert motor.total_mass_kg == pytest.approx(1.5513)
    assert motor.burnout_s == pytest.approx(4.017)
    assert motor.thrust_n(0.102) == pytest.approx(475.4)
    assert motor.thrust_n(0.007) == pytest.approx(359.164 / 2)
    mass = motor.mass_model(airframe_mass_kg=10.0)
    assert mass.initial_kg == pytest.approx(11.5513) and mass.final_kg == pytest.approx(10.5823)


GOOD_HEADER = "; comment\nK400 54 404 P 0.969 1.5513 CTI\n"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", r"bad\.eng: no motor header"),
        ("; only a comment\n", r"bad\.eng: no motor header"),
        ("K400 54 404 P 0.969 CTI\n0.1 10\n", r"bad\.eng:1: header needs 7 fields"),
        ("; c\nK400 54 x P 0.969 1.5 CTI\n0.1 10\n0.2 0\n", r"bad\.eng:2: length_mm 'x' is not a number"),
        (GOOD_HEADER + "0.1 10\n0.2 abc\n", r"bad\.eng:4: thrust 'abc' is not a number"),
        (GOOD_HEADER + "0.1 10\n0.1 5\n", r"bad\.eng:4: time 0\.1 s is not after"),
        (GOOD_HEADER + "0.1 10\n0.2 -5\n", r"bad\.eng:4: thrust -5\.0 N is negative"),
        (GOOD_HEADER + "0.1 10\n0.2 nan\n", r"bad\.eng:4: thrust 'nan' is not finite"),
        (GOOD_HEADER + "0.1 10 3\n", r"bad\.eng:3: expected 'time_s thrust_n', got 3"),
        (GOOD_HEADER, r"bad\.eng: header on line 2 but no 'time thrust' points"),
        (GOOD_HEADER + "0.1 0\n", r"bad\.eng: thrust curve has no positive thrust"),
        ("K400 54 404 P 2.0 1.5 CTI\n0.1 10\n", r"bad\.eng:1: propellant mass"),
        (GOOD_HEADER + "0.1 10\n0.2 0\nK500 54 404 P 0.9 1.5 CTI\n", r"bad\.eng:5: a second motor"),
    ],
)
def test_parse_errors_name_source_and_line(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_eng(text, source="bad.eng")


def test_inline_comments_crlf_and_missing_final_newline() -> None:
    text = "; c\r\nK400 54 404 P 0.969 1.5513 CTI ; trailing\r\n0.0 0\r\n0.5 100 ; peak\r\n1.0 0"
    motor = parse_eng(text)
    np.testing.assert_allclose(motor.time_s, [0.0, 0.5, 1.0])
    assert motor.total_impulse_ns == pytest.approx(50.0)
