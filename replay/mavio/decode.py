"""MAVLink messages → typed samples (SI units, vehicle time), live one at a time or a whole tlog.

:class:`Decoder` is the streaming form (the ground station's ingest and replay feed it pymavlink
messages); :func:`read_sensor_log` reads a whole tlog into a :class:`SensorLog` in bulk (numpy
over the packed payloads, no message object per IMU sample); :func:`read_vehicle_attitude` reads
the vehicle's own ATTITUDE_QUATERNION / ATTITUDE as a reference stream.

Units and assumptions (one place):

- HIGHRES_IMU: m/s² and rad/s in the IMU frame, ``time_usec`` µs. A sample needs all six
  accel/gyro bits of ``fields_updated`` (0x3F), or ``fields_updated == 0`` (a sender that does
  not fill the bitmask); a partial update repeats stale values and is skipped (counted).
  Its pressure fields are not used (SCALED_PRESSURE is the barometer). The magnetometer
  ``xmag..zmag`` (gauss) is read where ``fields_updated`` marks it (0x1C0), NaN elsewhere.
- SCALED_IMU / SCALED_IMU2 / SCALED_IMU3: mG and mrad/s (MAVLink units), ``time_boot_ms``.
- RAW_IMU: MAVLink calls the values "raw", but ArduPilot — the autopilot that sends it —
  fills it exactly like SCALED_IMU (mG, mrad/s; common.xml: "On ArduPilot platforms, this message
  is identical to SCALED_IMU"), so it is scaled as SCALED_IMU. Raw ADC counts from other
  autopilots would come out wrong by their LSB scale: pass ``imu="HIGHRES_IMU"`` (or another
  type) to exclude it.
- 1 mG = 9.80665e-3 m/s² (standard gravity, as ArduPilot's GRAVITY_MSS).
- Which IMU: HIGHRES_IMU > SCALED_IMU > RAW_IMU > SCALED_IMU2 > SCALED_IMU3 (the vehicle's first
  IMU before its second), lower instance id first. The streaming decoder switches up when a
  better stream appears (counted); :func:`read_sensor_log` picks the best stream of the file.
- GPS_RAW_INT: lat/lon 1e-7°, alt mm MSL, ground speed cm/s + course cdeg → horizontal velocity;
  65535 = unknown → NaN; accuracies in mm (0 = unknown → NaN). Its ``time_usec`` is µs since
  boot, or — when it is later than 2001 (ArduPilot can send GPS time) — UNIX time, in which case
  the sample is stamped with the vehicle's latest boot time seen (counted).
- GLOBAL_POSITION_INT: its NED velocity (cm/s) fills a GPS_RAW_INT fix of the same time (±1.5 ms;
  the vertical speed a GPS fix otherwise lacks). It becomes a GPS sample itself only for a vehicle
  that never sends GPS_RAW_INT (after 3 of them), since on autopilots it is the fused estimate.
- SCALED_PRESSURE: hPa → Pa, cdegC → °C, ``time_boot_ms``.
- Vehicle: the (system, component) that sends an IMU message first. Other senders are ignored
  and listed in :attr:`Decoder.others`. The streaming decoder emits nothing before the vehicle
  is known (unless its system id is given: then its first sensor message decides), while
  :func:`read_sensor_log`, with hindsight, also keeps the vehicle's GPS/baro sent before its first
  IMU message, and takes the first sender of sensor data when no one sends IMU.
- Time: each stream keeps only strictly increasing vehicle times (duplicates from two receivers,
  reordering); the streaming decoder accepts a jump back of more than 5 s as a vehicle reboot.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from estimator.math.constants import STANDARD_GRAVITY_MPS2
from estimator.samples import BaroSample, GpsSample, ImuSample, Sample, SensorLog
from replay.mavio.columns import collect_payloads, message_dtype
from replay.mavio.encode import HIGHRES_IMU_MAG
from replay.mavio.sanity import AHEAD_S, ahead_of_clock
from replay.mavio.tlog import TlogStats

__all__ = [
    "DecodeStats",
    "Decoder",
    "IMU_TYPES",
    "read_sensor_log",
    "read_vehicle_attitude",
    "euler_zyx_to_q_nb",
]

MG_TO_MPS2 = STANDARD_GRAVITY_MPS2 / 1000.0
"""1 mG in m/s² (standard gravity / 1000)."""
_MRAD = 1e-3
_EPOCH_2001_US = 978_307_200_000_000
_REBOOT_BACK_S = 5.0
_GPI_MATCH_S = 0.0015
_GPI_ONLY_AFTER = 3

IMU_TYPES = ("HIGHRES_IMU", "SCALED_IMU", "RAW_IMU", "SCALED_IMU2", "SCALED_IMU3")
"""IMU message types in order of preference."""
_IMU_RANK = {name: i for i, name in enumerate(IMU_TYPES)}
_SCALED_INSTANCE = {"SCALED_IMU": 0, "SCALED_IMU2": 1, "SCALED_IMU3": 2}
_SENSOR_TYPES = {*IMU_TYPES, "GPS_RAW_INT", "GLOBAL_POSITION_INT", "SCALED_PRESSURE"}


@dataclass(slots=True)
class DecodeStats:
    """What the decoder did with the messages it was given."""

    messages: int = 0
    """Messages given to the decoder."""
    bad_data: int = 0
    """pymavlink BAD_DATA pseudo-messages given to the streaming decoder (skipped)."""
    imu: int = 0
    gps: int = 0
    baro: int = 0
    """Samples produced per stream."""
    other_senders: int = 0
    """Messages from systems/components other than the vehicle (ignored)."""
    not_sensor: int = 0
    """Messages of the vehicle that carry no sensor sample (HEARTBEAT, ATTITUDE, ...)."""
    imu_not_selected: int = 0
    """IMU messages of a less preferred stream than the one in use."""
    imu_partial_update: int = 0
    """HIGHRES_IMU messages whose fields_updated lacks some accel/gyro bits."""
    non_finite: int = 0
    """Messages rejected for NaN/inf or impossible values (lat beyond ±90°, pressure <= 0)."""
    out_of_order: int = 0
    """Samples dropped because their vehicle time did not increase (duplicates, reordering)."""
    ahead_of_clock: int = 0
    """Samples whose vehicle time lay far ahead of their stream's clock, never confirmed by the
    samples after them — one forged or corrupt time stamp (:func:`replay.mavio.sanity.ahead_of_clock`),
    dropped before the time-order rules so that it cannot make the real samples after it look
    out of order or like a reboot (read_sensor_log; live: ``Decoder`` does not move its clock to it)."""
    reboots: int = 0
    """Vehicle time jumped back more than 5 s and was accepted (streaming decoder only)."""
    imu_switches: int = 0
    """Times the streaming decoder moved to a better IMU stream."""
    boots: int = 1
    """Boot segments of the vehicle in the file (IMU time jumping back > 5 s = a reboot)."""
    boot: int = 0
    """The boot segment read (read_sensor_log / read_vehicle_attitude)."""
    other_boot: int = 0
    """Sensor messages of the other boot segments, left out (read_sensor_log)."""
    gps_epoch_time: int = 0
    """GPS fixes stamped in UNIX time, re-stamped with the vehicle's boot time."""
    gps_velocity_merged: int = 0
    """GPS fixes that got their NED velocity from GLOBAL_POSITION_INT."""
    vehicle: tuple[int, int] | None = None
    """(system id, component id) of the vehicle."""
    others: dict[tuple[int, int], int] = field(default_factory=dict)
    """Message counts of the other senders."""
    imu_source: str | None = None
    """The IMU stream in use, e.g. ``"HIGHRES_IMU id 0"``."""
    tlog: TlogStats | None = None
    """The reader's counts when reading a file."""


class Decoder:
    """Streaming MAVLink → sample decoder for one vehicle.

    Args:
        system_id, component_id: the vehicle, when known; None = the first sender of IMU data.
        imu: use only this IMU message type (one of :data:`IMU_TYPES`); None = best available.
    """

    def __init__(
        self, *, system_id: int | None = None, component_id: int | None = None, imu: str | None = None
    ):
        if imu is not None and imu not in _IMU_RANK:
            raise ValueError(f"Decoder: imu={imu!r} is not one of {', '.join(IMU_TYPES)}")
        self.stats = DecodeStats()
        self._fixed_sys = system_id
        self._fixed_comp = component_id
        self._imu_only = imu
        self._vehicle: tuple[int, int] | None = None
        self._vehicle_has_imu = False
        if system_id is not None and component_id is not None:
            self._vehicle = (system_id, component_id)
            self._vehicle_has_imu = True
        self._imu_rank: tuple[int, int] | None = None
        self._last_t = {"imu": -math.inf, "gps": -math.inf, "baro": -math.inf}
        self._jump: dict[str, float | None] = dict.fromkeys(self._last_t)
        """Per stream: a time far ahead of it, not yet confirmed by a second sample near it."""
        self.ahead = False
        """The last sample's time was such a jump (passed on; the stream's time did not move)."""
        self._now_s: float | None = None
        self._gpi: tuple[float, np.ndarray] | None = None
        self._gpi_count = 0
        self._has_gps_raw = False
        self.vehicle_q_nb: np.ndarray | None = None
        """The vehicle's own latest attitude (ATTITUDE_QUATERNION, else ATTITUDE), body → NED."""
        self.vehicle_attitude_time_s: float | None = None
        """Vehicle time of :attr:`vehicle_q_nb` (s)."""
        self._has_attitude_quaternion = False
        self.vehicle_position: dict | None = None
        """The vehicle's own newest GLOBAL_POSITION_INT (its fused estimate): ``time_s``,
        ``lat_deg``, ``lon_deg``, ``alt_m`` (MSL), ``relative_alt_m`` (above its home),
        ``vel_ned_mps``, ``heading_deg`` (None when unknown)."""

    @property
    def vehicle(self) -> tuple[int, int] | None:
        """(system id, component id) of the vehicle, once known."""
        return self._vehicle

    @property
    def others(self) -> list[tuple[int, int]]:
        """Other (system id, component id) pairs heard, ignored."""
        return sorted(self.stats.others)

    def decode(self, msg: mavlink2.MAVLink_message, *, recv_time_s: float = math.nan) -> Sample | None:
        """One pymavlink message → an ImuSample / GpsSample / BaroSample of the vehicle, or None."""
        st = self.stats
        st.messages += 1
        mtype = msg.get_type()
        if mtype == "BAD_DATA":  # pymavlink's robust parser hands these out; they have no sender
            st.bad_data += 1
            return None
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if not self._is_vehicle(sender, mtype):
            st.other_senders += 1
            st.others[sender] = st.others.get(sender, 0) + 1
            return None
        if mtype in _IMU_RANK:
            return self._imu(msg, mtype, recv_time_s)
        if mtype == "GPS_RAW_INT":
            return self._gps_raw(msg, recv_time_s)
        if mtype == "GLOBAL_POSITION_INT":
            return self._global_position(msg, recv_time_s)
        if mtype == "SCALED_PRESSURE":
            return self._baro(msg, recv_time_s)
        if mtype == "ATTITUDE_QUATERNION":
            self._attitude_quaternion(msg)
        elif mtype == "ATTITUDE":
            self._attitude(msg)
        st.not_sensor += 1
        return None

    # -- vehicle selection ---------------------------------------------------------------------
    def _is_vehicle(self, sender: tuple[int, int], mtype: str) -> bool:
        if self._vehicle_has_imu:
            return sender == self._vehicle
        if (self._fixed_sys is not None and sender[0] != self._fixed_sys) or (
            self._fixed_comp is not None and sender[1] != self._fixed_comp
        ):
            return False
        if mtype in _IMU_RANK:
            if self._vehicle is not None and self._vehicle != sender:
                # the tentative vehicle (sensor data without IMU) becomes another sender
                prev = self._vehicle
                self.stats.others[prev] = self.stats.others.get(prev, 0)
                self._reset_streams()
            self._vehicle = sender
            self._vehicle_has_imu = True
            self._claim(sender)
            return True
        if self._vehicle is None and self._fixed_sys is not None and mtype in _SENSOR_TYPES:
            # a vehicle named by system id may have no IMU at all: take its sensor data now
            self._vehicle = sender
            self._claim(sender)
        return sender == self._vehicle

    def _claim(self, sender: tuple[int, int]) -> None:
        """Make ``sender`` the vehicle; what it sent before it was known is not "other"."""
        st = self.stats
        st.vehicle = sender
        earlier = st.others.pop(sender, 0)
        st.other_senders -= earlier
        st.not_sensor += earlier

    def _reset_streams(self) -> None:
        self._last_t = {"imu": -math.inf, "gps": -math.inf, "baro": -math.inf}
        self._jump = dict.fromkeys(self._last_t)
        self._now_s = None
        self._gpi = None
        self._gpi_count = 0
        self._has_gps_raw = False

    def _accept_time(self, stream: str, t: float) -> bool:
        """Strictly increasing vehicle time per stream; a > 5 s step back is a reboot.

        A step more than ``AHEAD_S`` ahead passes the sample on (the screen after the decoder,
        :class:`replay.mavio.sanity.SampleScreen`, holds it until the clock confirms it or drops
        it) but moves the stream's time only when a second sample lands within ``AHEAD_S`` of it
        — a real gap in the link. One forged time stamp a few seconds ahead therefore neither
        makes the real samples after it "out of order" nor, far ahead, a reboot.
        """
        last = self._last_t[stream]
        self.ahead = False
        if t > last:
            if t > last + AHEAD_S and math.isfinite(last):
                jump = self._jump[stream]
                if jump is None or abs(t - jump) > AHEAD_S:
                    self._jump[stream] = t
                    self.ahead = True
                    return True
            self._last_t[stream] = t
            self._jump[stream] = None
            return True
        if t < last - _REBOOT_BACK_S:
            self.stats.reboots += 1
            self._last_t = {k: -math.inf for k in self._last_t}
            self._last_t[stream] = t
            return True
        self.stats.out_of_order += 1
        return False

    # -- per message type ----------------------------------------------------------------------
    def _imu(self, msg, mtype: str, recv_time_s: float) -> ImuSample | None:
        st = self.stats
        instance = msg.id if mtype in ("HIGHRES_IMU", "RAW_IMU") else _SCALED_INSTANCE[mtype]
        rank = (_IMU_RANK[mtype], instance)
        if self._imu_only is not None and mtype != self._imu_only:
            st.imu_not_selected += 1
            return None
        if self._imu_rank is None or rank < self._imu_rank:
            if self._imu_rank is not None:
                st.imu_switches += 1
                self._last_t["imu"] = -math.inf
            self._imu_rank = rank
            st.imu_source = f"{mtype} id {instance}"
        elif rank != self._imu_rank:
            st.imu_not_selected += 1
            return None
        mag = np.full(3, np.nan)
        if mtype == "HIGHRES_IMU":
            bits = msg.fields_updated & 0x3F
            if bits != 0x3F and msg.fields_updated != 0:
                st.imu_partial_update += 1
                return None
            t = msg.time_usec * 1e-6
            accel = np.array((msg.xacc, msg.yacc, msg.zacc), dtype=float)
            gyro = np.array((msg.xgyro, msg.ygyro, msg.zgyro), dtype=float)
            if msg.fields_updated & HIGHRES_IMU_MAG == HIGHRES_IMU_MAG:
                mag = np.array((msg.xmag, msg.ymag, msg.zmag), dtype=float)
        else:
            t = msg.time_usec * 1e-6 if mtype == "RAW_IMU" else msg.time_boot_ms * 1e-3
            accel = np.array((msg.xacc, msg.yacc, msg.zacc), dtype=float) * MG_TO_MPS2
            gyro = np.array((msg.xgyro, msg.ygyro, msg.zgyro), dtype=float) * _MRAD
        if not (np.all(np.isfinite(accel)) and np.all(np.isfinite(gyro))):
            st.non_finite += 1
            return None
        if not self._accept_time("imu", t):
            return None
        if not self.ahead:  # (a time not yet confirmed does not stamp the GPS fixes)
            self._now_s = t
        st.imu += 1
        return ImuSample(t, accel, gyro, recv_time_s, instance, mag)

    def _gps_raw(self, msg, recv_time_s: float) -> GpsSample | None:
        st = self.stats
        self._has_gps_raw = True
        if msg.time_usec >= _EPOCH_2001_US:
            if self._now_s is None:
                st.out_of_order += 1
                return None
            st.gps_epoch_time += 1
            t = self._now_s
            epoch = True
        else:
            t = msg.time_usec * 1e-6
            epoch = False
        lat = msg.lat * 1e-7
        lon = msg.lon * 1e-7
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            st.non_finite += 1
            return None
        vel = np.full(3, np.nan)
        gpi = self._gpi
        if gpi is not None and not epoch and abs(gpi[0] - t) <= _GPI_MATCH_S:
            vel = gpi[1].copy()
            st.gps_velocity_merged += 1
        elif msg.vel != 65535 and msg.cog != 65535:
            speed = msg.vel * 0.01
            course = math.radians(msg.cog * 0.01)
            vel[0] = speed * math.cos(course)
            vel[1] = speed * math.sin(course)
        if not self._accept_time("gps", t):
            return None
        st.gps += 1
        return GpsSample(
            t,
            lat,
            lon,
            msg.alt * 1e-3,
            vel,
            int(msg.fix_type),
            int(msg.satellites_visible),
            _mm_or_nan(getattr(msg, "h_acc", 0)),
            _mm_or_nan(getattr(msg, "v_acc", 0)),
            _mm_or_nan(getattr(msg, "vel_acc", 0)),
            recv_time_s,
        )

    def _global_position(self, msg, recv_time_s: float) -> GpsSample | None:
        st = self.stats
        t = msg.time_boot_ms * 1e-3
        vel = np.array((msg.vx, msg.vy, msg.vz), dtype=float) * 0.01
        self._gpi = (t, vel)
        self._own_position(msg, t, vel)
        self._gpi_count += 1
        if self._now_s is None or t > self._now_s:
            self._now_s = t if self._now_s is None else max(self._now_s, t)
        if self._has_gps_raw or self._gpi_count < _GPI_ONLY_AFTER:
            st.not_sensor += 1
            return None
        lat = msg.lat * 1e-7
        lon = msg.lon * 1e-7
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            st.non_finite += 1
            return None
        if not self._accept_time("gps", t):
            return None
        st.gps += 1
        return GpsSample(t, lat, lon, msg.alt * 1e-3, vel.copy(), 3, 255, recv_time_s=recv_time_s)

    def _own_position(self, msg, t: float, vel: np.ndarray) -> None:
        """GLOBAL_POSITION_INT as the vehicle's own estimate: lat/lon 1e-7°, alt and relative_alt
        mm, velocity cm/s NED, heading cdeg (UINT16_MAX = unknown)."""
        lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return
        self.vehicle_position = {
            "time_s": t,
            "lat_deg": lat,
            "lon_deg": lon,
            "alt_m": msg.alt * 1e-3,
            "relative_alt_m": msg.relative_alt * 1e-3,
            "vel_ned_mps": vel.tolist(),
            "heading_deg": None if msg.hdg == 65535 else msg.hdg * 0.01,
        }

    def _baro(self, msg, recv_time_s: float) -> BaroSample | None:
        st = self.stats
        pressure_pa = msg.press_abs * 100.0
        if not (math.isfinite(pressure_pa) and pressure_pa > 0.0):
            st.non_finite += 1
            return None
        t = msg.time_boot_ms * 1e-3
        if not self._accept_time("baro", t):
            return None
        st.baro += 1
        return BaroSample(t, pressure_pa, msg.temperature * 0.01, recv_time_s)

    def _attitude_quaternion(self, msg) -> None:
        q = np.array((msg.q1, msg.q2, msg.q3, msg.q4), dtype=float)
        if np.all(np.isfinite(q)) and np.linalg.norm(q) > 0.5:
            self._has_attitude_quaternion = True
            self.vehicle_q_nb = q / np.linalg.norm(q)
            self.vehicle_attitude_time_s = msg.time_boot_ms * 1e-3

    def _attitude(self, msg) -> None:
        if self._has_attitude_quaternion:
            return
        q = euler_zyx_to_q_nb(np.array([[msg.roll, msg.pitch, msg.yaw]], dtype=float))[0]
        if np.all(np.isfinite(q)):
            self.vehicle_q_nb = q
            self.vehicle_attitude_time_s = msg.time_boot_ms * 1e-3


def _mm_or_nan(value: int) -> float:
    return value * 1e-3 if value else math.nan


def euler_zyx_to_q_nb(rpy_rad: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (roll φ, pitch θ, yaw ψ; body FRD → NED) → Hamilton q_nb (w, x, y, z).

    Implements: q = q_z(ψ) ⊗ q_y(θ) ⊗ q_x(φ), i.e. w = cφcθcψ + sφsθsψ, x = sφcθcψ − cφsθsψ,
    y = cφsθcψ + sφcθsψ, z = cφcθsψ − sφsθcψ with half angles (MAVLink ATTITUDE convention).

    Args:
        rpy_rad: (..., 3) roll, pitch, yaw (rad).

    Returns:
        (..., 4) unit quaternions.
    """
    rpy = np.asarray(rpy_rad, dtype=float)
    half = 0.5 * rpy
    cr, cp, cy = np.cos(half[..., 0]), np.cos(half[..., 1]), np.cos(half[..., 2])
    sr, sp, sy = np.sin(half[..., 0]), np.sin(half[..., 1]), np.sin(half[..., 2])
    return np.stack(
        (
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ),
        axis=-1,
    )


# -- bulk reading ----------------------------------------------------------------------------

_BULK_ID = {
    getattr(mavlink2, f"MAVLINK_MSG_ID_{name}"): name
    for name in (
        *IMU_TYPES,
        "GPS_RAW_INT",
        "GLOBAL_POSITION_INT",
        "SCALED_PRESSURE",
        "ATTITUDE",
        "ATTITUDE_QUATERNION",
    )
}
"""The messages read in bulk (their payloads decoded by :mod:`replay.mavio.columns`)."""
_IMU_MSGIDS = {i for i, name in _BULK_ID.items() if name in IMU_TYPES}


class _Progress:
    """Minimal progress on stderr (replay/ may not import tqdm): a line every ~0.5 s."""

    def __init__(self, enabled: bool, label: str, total: int):
        self.enabled = enabled
        self.label = label
        self.total = max(total, 1)
        self.next_t = time.monotonic() + 0.5

    def update(self, done: int) -> None:
        if self.enabled and time.monotonic() >= self.next_t:
            self.next_t = time.monotonic() + 0.5
            print(f"{self.label}: {100.0 * done / self.total:5.1f}%", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled:
            print(f"{self.label}: 100.0%", file=sys.stderr, flush=True)


def _collect(path: str | os.PathLike[str], wanted: set[str], progress: bool, stats: DecodeStats):
    """Frame the file once; group the payloads of the wanted types by (sender, type), in file order.

    Returns ``(groups, first_imu_sender, first_sensor_sender, counts)`` where groups maps
    ``(sender, name)`` to ``(structured array, file-order index array)`` and counts gives the
    messages per sender. The file is read a window at a time, frames and payloads with numpy
    (:func:`replay.mavio.columns.collect_payloads`): memory is the wanted columns', not the file's.
    """
    tstats = TlogStats()
    stats.tlog = tstats
    bar = _Progress(progress, f"reading {os.fspath(path)}", 1)
    found = collect_payloads(path, wanted & set(_BULK_ID.values()), tstats)
    bar.close()
    ids = {name: i for i, name in _BULK_ID.items() if name in wanted}
    first_imu = found.first_sender(i for name, i in ids.items() if i in _IMU_MSGIDS)
    first_sensor = found.first_sender(i for name, i in ids.items() if name in _SENSOR_TYPES)
    stats.messages += found.frames
    return found.groups, first_imu, first_sensor, found.by_sender


def _columns(
    groups, sender, name, window=None, st: DecodeStats | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Structured array of one (sender, type) group and its file-order indices, within a window.

    ``window = (first, end)`` keeps the messages with file-order index in ``[first, end)`` (one
    boot segment); the others are counted in ``st.other_boot``.
    """
    group = groups.get((sender, name))
    if group is None:
        return np.zeros(0, dtype=message_dtype(name)), np.zeros(0, dtype=np.int64)
    arr, order = group
    if window is not None:
        inside = (order >= window[0]) & (order < window[1])
        if st is not None:
            st.other_boot += int(np.count_nonzero(~inside))
        arr, order = arr[inside], order[inside]
    return arr, order


def _boot_window(t: np.ndarray, order: np.ndarray, boot: int | None, st: DecodeStats) -> tuple[int, int]:
    """Split the IMU stream at vehicle reboots; the file-order window of the chosen boot.

    A reboot is an IMU time more than 5 s below the latest one (the streaming decoder's rule).
    ``boot`` None = the segment with the most IMU samples.
    """
    starts = [0]
    while True:  # the latest time of the segment so far: a running maximum from its first sample
        seg = t[starts[-1] :]
        latest = np.fmax.accumulate(seg)  # NaN is never the latest, nor a reboot
        back = np.flatnonzero(seg[1:] < latest[:-1] - _REBOOT_BACK_S)
        if len(back) == 0:
            break
        starts.append(starts[-1] + 1 + int(back[0]))
    st.boots = len(starts)
    bounds = [*starts, len(t)]
    sizes = [bounds[i + 1] - bounds[i] for i in range(len(starts))]
    if boot is None:
        boot = int(np.argmax(sizes)) if sizes else 0
    elif not (0 <= boot < len(starts)):
        raise ValueError(f"read_sensor_log: boot={boot} but the file has {len(starts)} boot segment(s)")
    st.boot = boot
    first = int(order[bounds[boot]]) if boot > 0 else 0
    end = int(order[bounds[boot + 1]]) if boot + 1 < len(starts) else 1 << 62
    return first, end


def _not_forged(t: np.ndarray, st: DecodeStats) -> np.ndarray:
    """Mask keeping the samples of one stream (file order) whose time the clock does not reject
    (:func:`replay.mavio.sanity.ahead_of_clock`: far ahead of the median of the times before it,
    and not confirmed by those after it); the rejected ones are counted in ``st.ahead_of_clock``."""
    drop, _ = ahead_of_clock(t)
    st.ahead_of_clock += int(np.count_nonzero(drop))
    return ~drop


def _increasing(t: np.ndarray) -> np.ndarray:
    """Mask keeping each sample whose time exceeds every earlier one (the streaming rule)."""
    if len(t) == 0:
        return np.zeros(0, dtype=bool)
    prev_max = np.maximum.accumulate(np.concatenate(([-np.inf], t[:-1])))
    return t > prev_max


def _pick_vehicle(first_imu, first_sensor, system_id, component_id, groups) -> tuple[int, int] | None:
    if system_id is not None or component_id is not None:
        senders = sorted({s for s, _ in groups})
        for s in senders:
            matches = (system_id is None or s[0] == system_id) and (
                component_id is None or s[1] == component_id
            )
            if matches and (any((s, n) in groups for n in IMU_TYPES) or first_imu is None):
                return s
        return None
    return first_imu if first_imu is not None else first_sensor


def read_sensor_log(
    path: str | os.PathLike[str],
    *,
    progress: bool = False,
    system_id: int | None = None,
    component_id: int | None = None,
    imu: str | None = None,
    boot: int | None = None,
    stats: DecodeStats | None = None,
) -> SensorLog:
    """Read a tlog's sensor streams of one vehicle into columns, fast.

    Frames the file once, a window at a time (:func:`replay.mavio.frames.frame_windows`, CRC-checked,
    corruption skipped),
    keeps the packed payloads of the sensor messages, and decodes each (sender, type) group with
    one numpy ``frombuffer`` — no message object per sample. Rules as in the module docstring
    (the same as :class:`Decoder`), with hindsight: the IMU stream is the best one in the file.

    Args:
        path: the tlog.
        progress: report progress on stderr.
        system_id, component_id: the vehicle; None = the first sender of IMU data.
        imu: use only this IMU message type (one of :data:`IMU_TYPES`).
        boot: which boot segment of the vehicle to read when it rebooted during the log (its
            vehicle time restarts, so segments cannot share one time axis); None = the one with
            the most IMU samples. ``stats.boots`` says how many there are.
        stats: filled in with the counts, the vehicle, the other senders and the reader's counts.

    Returns:
        The flight as a :class:`SensorLog` (each stream in increasing vehicle time).
    """
    if imu is not None and imu not in _IMU_RANK:
        raise ValueError(f"read_sensor_log: imu={imu!r} is not one of {', '.join(IMU_TYPES)}")
    st = stats if stats is not None else DecodeStats()
    wanted = set(_SENSOR_TYPES)
    groups, first_imu, first_sensor, counts = _collect(path, wanted, progress, st)
    vehicle = _pick_vehicle(first_imu, first_sensor, system_id, component_id, groups)
    st.vehicle = vehicle
    for sender, count in counts.items():
        if sender != vehicle:
            st.others[sender] = st.others.get(sender, 0) + count
            st.other_senders += count
    st.not_sensor += counts.get(vehicle, 0) - sum(len(p) for (s, _), (p, _) in groups.items() if s == vehicle)

    # the rules on the times alone (rows: the kept samples of the IMU stream), the readings
    # gathered once at the end: a 1 kHz log's columns are 100 MB, copied at every rule before
    imu_t, imu_order, rows, imu_columns = _bulk_imu(groups, vehicle, imu, st)
    keep = _not_forged(imu_t, st)
    imu_t, imu_order, rows = imu_t[keep], imu_order[keep], rows[keep]
    window = _boot_window(imu_t, imu_order, boot, st)
    inside = (imu_order >= window[0]) & (imu_order < window[1])
    st.other_boot += int(np.count_nonzero(~inside))
    imu_t, imu_order, rows = imu_t[inside], imu_order[inside], rows[inside]
    keep = _increasing(imu_t)
    st.out_of_order += int(np.count_nonzero(~keep))
    st.imu = int(np.count_nonzero(keep))
    imu_t, imu_order, rows = imu_t[keep], imu_order[keep], rows[keep]
    accel, gyro, mag = imu_columns(rows)
    gps = _bulk_gps(groups, vehicle, imu_t, imu_order, window, st)
    baro_arr, _ = _columns(groups, vehicle, "SCALED_PRESSURE", window, st)
    baro_t = baro_arr["time_boot_ms"].astype(np.float64) * 1e-3
    baro_p = baro_arr["press_abs"].astype(np.float64) * 100.0
    baro_c = baro_arr["temperature"].astype(np.float64) * 0.01
    good = np.isfinite(baro_p) & (baro_p > 0)
    st.non_finite += int(np.count_nonzero(~good))
    baro_t, baro_p, baro_c = baro_t[good], baro_p[good], baro_c[good]
    keep = _not_forged(baro_t, st)
    baro_t, baro_p, baro_c = baro_t[keep], baro_p[keep], baro_c[keep]
    keep = _increasing(baro_t)
    st.out_of_order += int(np.count_nonzero(~keep))
    st.baro = int(np.count_nonzero(keep))
    return SensorLog(
        imu_time_s=imu_t,
        accel_mps2=accel,
        gyro_rps=gyro,
        baro_time_s=baro_t[keep],
        baro_pressure_pa=baro_p[keep],
        baro_temperature_c=baro_c[keep],
        mag_gauss=mag,
        **gps,
    )


def _bulk_imu(groups, vehicle, imu_only: str | None, st: DecodeStats):
    """The best IMU stream of the vehicle → (time_s, file-order index, rows, columns) of its
    complete, finite samples, where ``columns(rows)`` gives (accel, gyro, mag) of those rows;
    mag in gauss from HIGHRES_IMU rows that mark it updated (fields_updated 0x1C0), NaN otherwise."""
    candidates = []  # (rank, name, instance, array, order)
    for name in IMU_TYPES:
        if imu_only is not None and name != imu_only:
            arr, _ = _columns(groups, vehicle, name)
            st.imu_not_selected += len(arr)
            continue
        arr, order = _columns(groups, vehicle, name)
        if len(arr) == 0:
            continue
        if name in ("HIGHRES_IMU", "RAW_IMU"):
            ids = arr["id"].astype(np.int64)
            for instance in np.unique(ids).tolist():
                sel = ids == instance
                candidates.append(((_IMU_RANK[name], instance), name, instance, arr[sel], order[sel]))
        else:
            candidates.append(
                ((_IMU_RANK[name], _SCALED_INSTANCE[name]), name, _SCALED_INSTANCE[name], arr, order)
            )
    if not candidates:
        nothing = np.zeros(0, dtype=np.int64)

        def no_columns(rows: np.ndarray):
            return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3))

        return np.zeros(0), nothing, nothing, no_columns
    candidates.sort(key=lambda c: c[0])
    _, name, instance, arr, order = candidates[0]
    st.imu_not_selected += sum(len(c[3]) for c in candidates[1:])
    st.imu_source = f"{name} id {instance}"
    if name == "HIGHRES_IMU":
        t = arr["time_usec"].astype(np.float64) * 1e-6
        fu = arr["fields_updated"].astype(np.int64)
        full = ((fu & 0x3F) == 0x3F) | (fu == 0)
        st.imu_partial_update += int(np.count_nonzero(~full))
    else:
        t = (
            (arr["time_usec"].astype(np.float64) * 1e-6)
            if name == "RAW_IMU"
            else (arr["time_boot_ms"].astype(np.float64) * 1e-3)
        )
        full = np.ones(len(t), dtype=bool)
    finite = np.ones(len(t), dtype=bool)  # (the float fields' finiteness is the scaled values')
    for axis_field in ("xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro"):
        finite &= np.isfinite(arr[axis_field])
    st.non_finite += int(np.count_nonzero(full & ~finite))
    ok = np.flatnonzero(full & finite)

    def columns(rows: np.ndarray):
        at = ok[rows]
        acc, gyro, mag = np.empty((len(at), 3)), np.empty((len(at), 3)), np.full((len(at), 3), np.nan)
        for c, axis in enumerate("xyz"):  # each field gathered straight into its float64 column
            acc[:, c] = arr[axis + "acc"][at]
            gyro[:, c] = arr[axis + "gyro"][at]
        if name == "HIGHRES_IMU":
            has_mag = (arr["fields_updated"][at].astype(np.int64) & HIGHRES_IMU_MAG) == HIGHRES_IMU_MAG
            for c, axis in enumerate("xyz"):
                mag[has_mag, c] = arr[axis + "mag"][at[has_mag]]
        else:
            acc *= MG_TO_MPS2
            gyro *= _MRAD
        return acc, gyro, mag

    return t[ok], order[ok], np.arange(len(ok)), columns


def _bulk_gps(groups, vehicle, imu_t, imu_order, window, st: DecodeStats) -> dict[str, np.ndarray]:
    raw, raw_order = _columns(groups, vehicle, "GPS_RAW_INT", window, st)
    gpi, gpi_order = _columns(groups, vehicle, "GLOBAL_POSITION_INT", window, st)
    if len(raw):
        t_us = raw["time_usec"].astype(np.int64)
        t = t_us.astype(np.float64) * 1e-6
        epoch = t_us >= _EPOCH_2001_US
        if np.any(epoch):
            # stamp with the vehicle's latest IMU time before the fix in file order
            j = np.searchsorted(imu_order, raw_order[epoch]) - 1
            has = j >= 0
            stamped = np.full(int(np.count_nonzero(epoch)), np.nan)
            stamped[has] = imu_t[j[has]]
            t[epoch] = stamped
            st.gps_epoch_time += int(np.count_nonzero(has))
            st.out_of_order += int(np.count_nonzero(~has))
        lat = raw["lat"].astype(np.float64) * 1e-7
        lon = raw["lon"].astype(np.float64) * 1e-7
        alt = raw["alt"].astype(np.float64) * 1e-3
        vel = np.full((len(raw), 3), np.nan)
        known = (raw["vel"] != 65535) & (raw["cog"] != 65535)
        speed = raw["vel"].astype(np.float64) * 0.01
        course = np.radians(raw["cog"].astype(np.float64) * 0.01)
        vel[known, 0] = (speed * np.cos(course))[known]
        vel[known, 1] = (speed * np.sin(course))[known]
        if len(gpi):
            # the latest GLOBAL_POSITION_INT before each fix in file order, if of the same time
            j = np.searchsorted(gpi_order, raw_order) - 1
            has = (j >= 0) & ~epoch
            jj = np.where(has, j, 0)
            gpi_t = gpi["time_boot_ms"].astype(np.float64) * 1e-3
            match = has & (np.abs(gpi_t[jj] - t) <= _GPI_MATCH_S)
            gpi_v = np.stack((gpi["vx"], gpi["vy"], gpi["vz"]), axis=1).astype(np.float64) * 0.01
            vel[match] = gpi_v[jj[match]]
            st.gps_velocity_merged += int(np.count_nonzero(match))
        fix = raw["fix_type"].astype(np.int64)
        sats = raw["satellites_visible"].astype(np.int64)
        h_acc = np.where(raw["h_acc"] > 0, raw["h_acc"] * 1e-3, np.nan)
        v_acc = np.where(raw["v_acc"] > 0, raw["v_acc"] * 1e-3, np.nan)
        vel_acc = np.where(raw["vel_acc"] > 0, raw["vel_acc"] * 1e-3, np.nan)
    elif len(gpi) >= _GPI_ONLY_AFTER:
        gpi = gpi[_GPI_ONLY_AFTER - 1 :]
        t = gpi["time_boot_ms"].astype(np.float64) * 1e-3
        lat = gpi["lat"].astype(np.float64) * 1e-7
        lon = gpi["lon"].astype(np.float64) * 1e-7
        alt = gpi["alt"].astype(np.float64) * 1e-3
        vel = np.stack((gpi["vx"], gpi["vy"], gpi["vz"]), axis=1).astype(np.float64) * 0.01
        fix = np.full(len(gpi), 3, dtype=np.int64)
        sats = np.full(len(gpi), 255, dtype=np.int64)
        h_acc = v_acc = vel_acc = np.full(len(gpi), np.nan)
    else:
        t = lat = lon = alt = h_acc = v_acc = vel_acc = np.zeros(0)
        vel = np.zeros((0, 3))
        fix = sats = np.zeros(0, dtype=np.int64)
    valid = np.isfinite(t) & (np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0)
    st.non_finite += int(np.count_nonzero(np.isfinite(t) & ~valid))
    valid[valid] = _not_forged(t[valid], st)
    keep = np.zeros(len(t), dtype=bool)
    keep[valid] = _increasing(t[valid])
    st.out_of_order += int(np.count_nonzero(valid & ~keep))
    st.gps = int(np.count_nonzero(keep))
    return {
        "gps_time_s": t[keep],
        "gps_lat_deg": lat[keep],
        "gps_lon_deg": lon[keep],
        "gps_alt_m": alt[keep],
        "gps_vel_ned_mps": vel[keep],
        "gps_fix_type": fix[keep],
        "gps_satellites": sats[keep],
        "gps_h_acc_m": h_acc[keep],
        "gps_v_acc_m": v_acc[keep],
        "gps_vel_acc_mps": vel_acc[keep],
    }


def read_vehicle_attitude(
    path: str | os.PathLike[str],
    *,
    system_id: int | None = None,
    component_id: int | None = None,
    boot: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The vehicle's own attitude estimate (a reference, never trusted) from a tlog.

    Uses ATTITUDE_QUATERNION when the vehicle sends it, else ATTITUDE (ZYX roll/pitch/yaw of the
    vehicle's body frame → NED; for ArduPilot the body frame is FRD and its IMU messages are in
    the same frame). The vehicle and boot segment are chosen as in :func:`read_sensor_log`.

    Returns:
        ``(time_s (K,), q_nb (K, 4))``: vehicle time (``time_boot_ms`` / 1e3) and Hamilton unit
        quaternions body → NED, strictly increasing in time.
    """
    st = DecodeStats()
    groups, first_imu, first_sensor, _ = _collect(
        path, {*_SENSOR_TYPES, "ATTITUDE", "ATTITUDE_QUATERNION"}, False, st
    )
    vehicle = _pick_vehicle(first_imu, first_sensor, system_id, component_id, groups)
    imu_t, imu_order, _, _ = _bulk_imu(groups, vehicle, None, st)
    window = _boot_window(imu_t, imu_order, boot, st)
    quat, _ = _columns(groups, vehicle, "ATTITUDE_QUATERNION", window)
    if len(quat):
        t = quat["time_boot_ms"].astype(np.float64) * 1e-3
        q = np.stack((quat["q1"], quat["q2"], quat["q3"], quat["q4"]), axis=1).astype(np.float64)
        norm = np.linalg.norm(q, axis=1)
        ok = np.all(np.isfinite(q), axis=1) & (norm > 0.5)
        q = q[ok] / norm[ok, None]
        t = t[ok]
    else:
        att, _ = _columns(groups, vehicle, "ATTITUDE", window)
        t = att["time_boot_ms"].astype(np.float64) * 1e-3
        rpy = np.stack((att["roll"], att["pitch"], att["yaw"]), axis=1).astype(np.float64)
        ok = np.all(np.isfinite(rpy), axis=1)
        t, q = t[ok], euler_zyx_to_q_nb(rpy[ok])
    keep = _increasing(t)
    return t[keep], q[keep]
