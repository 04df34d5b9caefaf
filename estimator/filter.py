"""The live, causal estimator: one sample in, at most one :class:`FlightState` out.

:class:`Estimator` holds the state (``x``, ``P``, the bookkeeping record and the history
ring) and hands each sample to the numba step kernels of :mod:`estimator.eskf.step` — the same
kernels :func:`estimator.run.run` loops over, so live and headless agree to the last bit.
"""

from __future__ import annotations

import math

import numpy as np

from estimator.config import EstimatorConfig
from estimator.eskf.fuse_common import FuseResult
from estimator.eskf.fuse_gps import GPS_ROWS
from estimator.eskf.fuse_static import STATIC_ROWS
from estimator.eskf.memory import HISTORY_COLS, HISTORY_LEN, PHASES, counters, new_memory
from estimator.eskf.predict import workspace
from estimator.eskf.state_layout import BA_I, BG_I, NE, NX, P_I, Q_I, SG_I, V_I
from estimator.eskf.step import IMU_ALIGNED, IMU_OK, baro_step, gps_step, imu_step, state_summary
from estimator.run import FlightEvents, axial_accel_row, thrust_table
from estimator.samples import BaroSample, GpsSample, ImuSample, Sample
from estimator.state import FlightState, Phase


class Estimator:
    """Causal flight estimator for live use (the ground station's worker process).

    Args:
        config: what is known about the flight; default: detect the axis, heading unknown.

    Example::

        est = Estimator(EstimatorConfig(axis="+x", launch_azimuth_deg=90.0))
        for sample in log.samples():
            state = est.step(sample)      # a FlightState per IMU sample once aligned
        print(est.events.apogee_m)
    """

    def __init__(self, config: EstimatorConfig | None = None) -> None:
        self.config = config or EstimatorConfig()
        if self.config.filter == "seed":
            raise ValueError(
                "Estimator: filter='seed' runs headless only (estimator.run.run); live filters: eskf, gyro"
            )
        self._prm = self.config.kernel_params().to_record()
        self._x = np.zeros(NX)
        self._x[Q_I] = 1.0
        self._P = np.eye(NE)
        self._mem = new_memory()
        self._hist = np.zeros((HISTORY_LEN, HISTORY_COLS))
        self._axis = self.config.axis_b()
        self._azimuth = self.config.azimuth_rad()
        self._static_res = np.zeros((STATIC_ROWS, 4))
        self._ws_m, self._ws_v = workspace()
        self._gps_res = np.zeros((GPS_ROWS, 4))
        self._baro_res = np.zeros(4)
        self._summary = np.empty(5)
        self._vel = np.empty(3)
        self._thrust_t, self._thrust_over_mass = thrust_table(self.config)
        self._seed_out = np.empty(2)
        self.last_gps: list[FuseResult] = []
        """The last fix's fuse results (p_N, p_E, p_D, v_N, v_E, v_D)."""
        self.last_baro: FuseResult | None = None

    # --- checkpoints (the server's worker pickles the estimator) ---------------------------------
    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        del state["_thrust_t"], state["_thrust_over_mass"]  # rebuilt from the config
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._thrust_t, self._thrust_over_mass = thrust_table(self.config)

    # --- the one entry point -------------------------------------------------------------------
    def step(self, sample: Sample) -> FlightState | None:
        """Feed one sample (vehicle-time order); returns the state after an IMU sample once aligned."""
        if isinstance(sample, ImuSample):
            return self._imu(sample)
        if isinstance(sample, GpsSample):
            self._gps(sample)
            return None
        if isinstance(sample, BaroSample):
            self._baro(sample)
            return None
        raise ValueError(
            f"Estimator.step: expected ImuSample, GpsSample or BaroSample, got {type(sample).__name__}"
        )

    # --- per sensor ------------------------------------------------------------------------------
    def _imu(self, s: ImuSample) -> FlightState | None:
        f = np.asarray(s.accel_mps2, dtype=np.float64).reshape(3)
        w = np.asarray(s.gyro_rps, dtype=np.float64).reshape(3)
        code = imu_step(
            self._x, self._P, self._mem, self._hist, self._prm, self._axis, self._azimuth,
            float(s.time_s), f, w, self._static_res, self._ws_m, self._ws_v,
        )  # fmt: skip
        if code not in (IMU_OK, IMU_ALIGNED):
            return None
        return self._state(float(s.time_s), f, w)

    def _gps(self, s: GpsSample) -> None:
        self._vel[:] = np.asarray(s.vel_ned_mps, dtype=np.float64).reshape(3)
        gps_step(
            self._x, self._P, self._mem, self._hist, self._prm, float(s.time_s), float(s.lat_deg),
            float(s.lon_deg), float(s.alt_m), self._vel, float(s.fix_type), float(s.satellites),
            float(s.h_acc_m), float(s.v_acc_m), float(s.vel_acc_mps), self._gps_res,
        )  # fmt: skip
        self.last_gps = [FuseResult.from_row(r) for r in self._gps_res]

    def _baro(self, s: BaroSample) -> None:
        baro_step(
            self._x,
            self._P,
            self._mem,
            self._hist,
            self._prm,
            float(s.time_s),
            float(s.pressure_pa),
            self._baro_res,
        )
        self.last_baro = FuseResult.from_row(self._baro_res)

    def _seed(self, t: float, f: np.ndarray, w: np.ndarray) -> float:
        """The seed's (thrust + ω×v + gravity)/m along the axis (the same kernel as the headless run)."""
        axial_accel_row(
            self._x, f, w, self._axis, self._mem, t, self._thrust_t, self._thrust_over_mass, self._seed_out
        )
        return float(self._seed_out[0])

    def _state(self, t: float, f: np.ndarray, w: np.ndarray) -> FlightState:
        x = self._x
        m = self._mem[0]
        state_summary(x, self._P, self._axis, self._summary)
        q = x[Q_I : Q_I + 4].copy()
        f_b = f - x[BA_I : BA_I + 3]
        w_b = w - x[BG_I : BG_I + 3]
        w_b = w_b - x[SG_I] * float(self._axis @ w_b) * self._axis
        pred_land = None
        if math.isfinite(m["pred_land_n_m"]) and math.isfinite(m["pred_land_e_m"]):
            pred_land = (float(m["pred_land_n_m"]), float(m["pred_land_e_m"]))
        return FlightState(
            time_s=t,
            q_nb=q,
            pos_ned_m=x[P_I : P_I + 3].copy(),
            vel_ned_mps=x[V_I : V_I + 3].copy(),
            phase=PHASES[int(m["phase"])],
            tilt_deg=math.degrees(self._summary[0]),
            tilt_sigma_deg=math.degrees(self._summary[1]),
            accel_body_mps2=f_b,
            gyro_body_rps=w_b,
            predicted_apogee_m=float(m["pred_apogee_m"]),
            predicted_apogee_s=float(m["pred_apogee_s"]),
            predicted_landing_ne_m=pred_land,
            seed_accel_mps2=self._seed(t, f, w),
        )

    # --- what the server shows -------------------------------------------------------------------
    @property
    def events(self) -> FlightEvents:
        """The events so far (liftoff, burnouts, apogee, deployments, landing)."""
        return FlightEvents.from_memory(self._mem)

    @property
    def phase(self) -> Phase:
        return PHASES[int(self._mem[0]["phase"])]

    @property
    def aligned(self) -> bool:
        return bool(self._mem[0]["aligned"])

    @property
    def attitude_available(self) -> bool:
        """False while the gyro has never changed its reading (axial-only IMU, dead or stuck gyro):
        altitude and phases stand, the attitude is the pad's (see :attr:`Estimate.attitude_available`)."""
        return bool(self._mem[0]["gyro_moved"])

    @property
    def rocket_axis_b(self) -> np.ndarray:
        """The rocket axis in the body frame (configured, or detected at alignment; zeros before)."""
        return self._axis.copy()

    @property
    def counters(self) -> dict[str, int]:
        """Bad-input and fusion counters (NaN samples, time going backwards, gaps, rejected fixes …)."""
        return counters(self._mem)

    @property
    def max_altitude_m(self) -> float:
        v = float(self._mem[0]["max_alt_m"])
        return v if math.isfinite(v) else 0.0

    @property
    def covariance(self) -> np.ndarray:
        """A copy of the error covariance P (NE × NE, :mod:`estimator.eskf.state_layout`)."""
        return self._P.copy()

    @property
    def nominal_state(self) -> np.ndarray:
        """A copy of the nominal state x (NX, :mod:`estimator.eskf.state_layout`)."""
        return self._x.copy()
