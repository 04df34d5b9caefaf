"""Samples → MAVLink 2 packets, and a whole :class:`SensorLog` → a tlog.

The packets are what a flight computer's radio would deliver: HEARTBEAT (1 Hz), HIGHRES_IMU
(``time_usec`` = vehicle µs), GPS_RAW_INT, GLOBAL_POSITION_INT and SCALED_PRESSURE, from one
system/component id with a running sequence number. Frames are built here from the message
classes of pymavlink's ``ardupilotmega`` MAVLink 2 dialect (field order, struct layout, CRC_EXTRA)
— byte-identical to ``msg.pack(mav)``, which the tests check — because pymavlink's own packer
costs ~3× more per message and the simulator writes >100k of them.

Quantisation on the wire (what a round trip can keep): HIGHRES_IMU float32; GPS lat/lon 1e-7°,
altitude 1 mm, speed 1 cm/s, course 0.01°; GLOBAL_POSITION_INT velocity 1 cm/s (int16, so only
written when every component is within ±327.67 m/s — a faster fix keeps its horizontal speed
and course in GPS_RAW_INT and loses its vertical speed); SCALED_PRESSURE float32 hPa, temperature
0.01 °C, time 1 ms.
"""

from __future__ import annotations

import math
import os
import struct
from collections.abc import Iterable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from estimator.samples import BaroSample, GpsSample, ImuSample, SensorLog

__all__ = ["EPOCH_US", "MavlinkEncoder", "write_sensor_log"]

EPOCH_US = 1_780_272_000_000_000
"""Record timestamp of vehicle time 0 in tlogs written by :func:`write_sensor_log`:
2026-06-01T00:00:00Z in µs since the UNIX epoch (fixed, so the files are deterministic)."""

HIGHRES_IMU_ACCEL_GYRO = 0x3F
"""HIGHRES_IMU.fields_updated bits for x/y/z acceleration and x/y/z rate."""
HIGHRES_IMU_MAG = 0x1C0
"""HIGHRES_IMU.fields_updated bits for x/y/z magnetic field (gauss)."""
_HIGHRES_ABS_PRESSURE = mavlink2.HIGHRES_IMU_UPDATED_ABS_PRESSURE
_HIGHRES_TEMPERATURE = mavlink2.HIGHRES_IMU_UPDATED_TEMPERATURE

_INT16_MAX_CM = 32767
_UINT16_UNKNOWN = 65535
_MCRF4XX = mavlink2.mcrf4xx
_HEADER = struct.Struct("<BBBBBBBHB")
_TS = struct.Struct(">Q")


class _Frame:
    """Field order, struct and CRC_EXTRA of one message class, to build its frames fast."""

    __slots__ = ("msgid", "crc_extra", "pack", "cls", "wire_order")

    def __init__(self, cls: type) -> None:
        self.cls = cls
        self.msgid = cls.id
        self.crc_extra = bytes((cls.crc_extra,))
        self.pack = cls.unpacker.pack
        self.wire_order = tuple(cls.ordered_fieldnames)


_FRAMES = {
    name: _Frame(getattr(mavlink2, f"MAVLink_{name.lower()}_message"))
    for name in ("HEARTBEAT", "HIGHRES_IMU", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "SCALED_PRESSURE")
}
_FRAMES["ATTITUDE_QUATERNION"] = _Frame(mavlink2.MAVLink_attitude_quaternion_message)


def _crc(data: bytes, extra: bytes) -> int:
    if _MCRF4XX is not None:
        return _MCRF4XX(extra, _MCRF4XX(data, 0xFFFF))
    crc = mavlink2.x25crc(data)  # pragma: no cover - fastcrc is a pymavlink dependency
    crc.accumulate(extra)
    return crc.crc


class MavlinkEncoder:
    """Builds packed MAVLink 2 packets from one system/component, numbering them in sequence.

    Every method returns one complete frame (magic to CRC) and advances the sequence number
    (0..255, wrapping), so packets must be sent or logged in the order they were built.

    Args:
        system_id: MAVLink system id of the vehicle (1..255).
        component_id: MAVLink component id (0..255; 1 = autopilot).
    """

    def __init__(self, *, system_id: int = 1, component_id: int = 1):
        if not (isinstance(system_id, int) and 1 <= system_id <= 255):
            raise ValueError(f"MavlinkEncoder: system_id must be an int in 1..255, got {system_id!r}")
        if not (isinstance(component_id, int) and 0 <= component_id <= 255):
            raise ValueError(f"MavlinkEncoder: component_id must be an int in 0..255, got {component_id!r}")
        self.system_id = system_id
        self.component_id = component_id
        self.seq = 0
        """Sequence number the next packet gets."""
        self._mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)

    # -- any message ---------------------------------------------------------------------------
    def encode(self, msg: mavlink2.MAVLink_message) -> bytes:
        """Pack any pymavlink message (of the ardupilotmega dialect) with this sender's ids."""
        self._mav.seq = self.seq
        buf = msg.pack(self._mav)
        self.seq = (self.seq + 1) & 0xFF
        return buf

    def _frame(self, frame: _Frame, values: tuple) -> bytes:
        """Implements: MAVLink 2 framing — header, payload with trailing zeros cut, x25 CRC."""
        try:
            payload = frame.pack(*values)
        except struct.error as exc:
            raise ValueError(f"MavlinkEncoder: a {frame.cls.msgname} field is out of range: {exc}") from exc
        plen = len(payload)
        while plen > 1 and payload[plen - 1] == 0:
            plen -= 1
        msgid = frame.msgid
        header = _HEADER.pack(
            0xFD, plen, 0, 0, self.seq, self.system_id, self.component_id, msgid & 0xFFFF, msgid >> 16
        )
        body = header[1:] + payload[:plen]
        crc = _crc(body, frame.crc_extra)
        self.seq = (self.seq + 1) & 0xFF
        return b"\xfd" + body + bytes((crc & 0xFF, crc >> 8))

    # -- the messages of a rocket's telemetry ------------------------------------------------
    def heartbeat(
        self,
        *,
        mav_type: int = mavlink2.MAV_TYPE_ROCKET,
        autopilot: int = mavlink2.MAV_AUTOPILOT_GENERIC,
        base_mode: int = 0,
        custom_mode: int = 0,
        system_status: int = mavlink2.MAV_STATE_ACTIVE,
    ) -> bytes:
        """HEARTBEAT of a rocket (MAV_TYPE_ROCKET) with a generic autopilot."""
        # wire order: custom_mode, type, autopilot, base_mode, system_status, mavlink_version
        return self._frame(
            _FRAMES["HEARTBEAT"], (custom_mode, mav_type, autopilot, base_mode, system_status, 3)
        )

    def highres_imu(
        self,
        sample: ImuSample,
        *,
        abs_pressure_hpa: float | None = None,
        temperature_c: float | None = None,
    ) -> bytes:
        """HIGHRES_IMU: time_usec = vehicle µs, accel m/s² and rate rad/s in the IMU frame.

        ``fields_updated`` marks accel and gyro (0x3F), the magnetometer (0x1C0, gauss) when the
        sample has one, pressure/temperature when given; ``id`` = ``sample.source_id``.
        """
        return self.highres_imu_values(
            _time_us(sample.time_s, "ImuSample.time_s"),
            sample.accel_mps2,
            sample.gyro_rps,
            mag_gauss=sample.mag_gauss,
            imu_id=sample.source_id,
            abs_pressure_hpa=abs_pressure_hpa,
            temperature_c=temperature_c,
        )

    def highres_imu_values(
        self,
        time_us: int,
        accel_mps2,
        gyro_rps,
        *,
        mag_gauss=None,
        imu_id: int = 0,
        abs_pressure_hpa: float | None = None,
        temperature_c: float | None = None,
    ) -> bytes:
        """HIGHRES_IMU from plain numbers (the hot path of :func:`write_sensor_log`); a
        magnetometer reading with a NaN component is not sent (its bits stay clear)."""
        fields = HIGHRES_IMU_ACCEL_GYRO
        press = 0.0
        temp = 0.0
        mx = my = mz = 0.0
        if mag_gauss is not None:
            bx, by, bz = (float(v) for v in mag_gauss)
            if math.isfinite(bx) and math.isfinite(by) and math.isfinite(bz):
                fields |= HIGHRES_IMU_MAG
                mx, my, mz = bx, by, bz
        if abs_pressure_hpa is not None:
            fields |= _HIGHRES_ABS_PRESSURE
            press = float(abs_pressure_hpa)
        if temperature_c is not None:
            fields |= _HIGHRES_TEMPERATURE
            temp = float(temperature_c)
        ax, ay, az = accel_mps2
        gx, gy, gz = gyro_rps
        # wire order: time_usec, xacc..zgyro, xmag..zmag, abs_pressure, diff_pressure,
        # pressure_alt, temperature, fields_updated, id
        return self._frame(
            _FRAMES["HIGHRES_IMU"],
            (time_us, ax, ay, az, gx, gy, gz, mx, my, mz, press, 0.0, 0.0, temp, fields, imu_id),
        )

    def gps_raw_int(self, sample: GpsSample) -> bytes:
        """GPS_RAW_INT: lat/lon 1e-7°, MSL alt mm, ground speed cm/s, course cdeg, accuracies mm.

        Unknown values use MAVLink's markers: speed/course/HDOP/VDOP 65535, accuracies 0.
        """
        time_us = _time_us(sample.time_s, "GpsSample.time_s")
        vn, ve, _ = (float(v) for v in sample.vel_ned_mps)
        vel, cog = _speed_course(vn, ve)
        # wire order: time_usec, lat, lon, alt, eph, epv, vel, cog, fix_type, satellites_visible,
        # alt_ellipsoid, h_acc, v_acc, vel_acc, hdg_acc, yaw
        return self._frame(
            _FRAMES["GPS_RAW_INT"],
            (
                time_us,
                _deg_e7(sample.lat_deg, "lat_deg"),
                _deg_e7(sample.lon_deg, "lon_deg"),
                _mm(sample.alt_m, "alt_m"),
                _UINT16_UNKNOWN,
                _UINT16_UNKNOWN,
                vel,
                cog,
                int(sample.fix_type),
                int(sample.satellites),
                0,
                _accuracy_mm(sample.h_acc_m),
                _accuracy_mm(sample.v_acc_m),
                _accuracy_mm(sample.vel_acc_mps),
                0,
                0,
            ),
        )

    def global_position_int(self, sample: GpsSample, *, home_alt_m: float = 0.0) -> bytes | None:
        """GLOBAL_POSITION_INT: time_boot_ms, lat/lon 1e-7°, alt and relative_alt mm, NED cm/s.

        Returns None when the velocity is unknown (NaN) or does not fit int16 cm/s (±327.67 m/s):
        MAVLink has no "unknown" value for vx/vy/vz, and a wrong zero would be worse than none.
        """
        vel = np.asarray(sample.vel_ned_mps, dtype=float)
        if not np.all(np.isfinite(vel)) or np.any(np.abs(vel) * 100.0 > _INT16_MAX_CM):
            return None
        vn, ve, vd = (round(float(v) * 100.0) for v in vel)
        _, hdg = _speed_course(float(vel[0]), float(vel[1]))
        # wire order: time_boot_ms, lat, lon, alt, relative_alt, vx, vy, vz, hdg
        return self._frame(
            _FRAMES["GLOBAL_POSITION_INT"],
            (
                _time_ms(sample.time_s, "GpsSample.time_s"),
                _deg_e7(sample.lat_deg, "lat_deg"),
                _deg_e7(sample.lon_deg, "lon_deg"),
                _mm(sample.alt_m, "alt_m"),
                _mm(sample.alt_m - home_alt_m, "relative alt"),
                vn,
                ve,
                vd,
                hdg,
            ),
        )

    def scaled_pressure(self, sample: BaroSample) -> bytes:
        """SCALED_PRESSURE: time_boot_ms, press_abs hPa, temperature cdegC (0 when unknown)."""
        temp = sample.temperature_c
        temp_cdeg = 0 if not math.isfinite(temp) else max(-32768, min(32767, round(temp * 100.0)))
        if not math.isfinite(sample.pressure_pa):
            raise ValueError(f"MavlinkEncoder.scaled_pressure: pressure_pa is {sample.pressure_pa}")
        # wire order: time_boot_ms, press_abs, press_diff, temperature, temperature_press_diff
        return self._frame(
            _FRAMES["SCALED_PRESSURE"],
            (_time_ms(sample.time_s, "BaroSample.time_s"), sample.pressure_pa / 100.0, 0.0, temp_cdeg, 0),
        )

    def attitude_quaternion(self, time_s: float, q_nb, rate_b_rps=(0.0, 0.0, 0.0)) -> bytes:
        """ATTITUDE_QUATERNION: the vehicle's own attitude q_nb (w, x, y, z), body rates rad/s."""
        w, x, y, z = (float(v) for v in q_nb)
        p, q, r = (float(v) for v in rate_b_rps)
        # wire order: time_boot_ms, q1..q4, rollspeed, pitchspeed, yawspeed, repr_offset_q[4]
        return self._frame(
            _FRAMES["ATTITUDE_QUATERNION"],
            (_time_ms(time_s, "time_s"), w, x, y, z, p, q, r, 0.0, 0.0, 0.0, 0.0),
        )


def _time_us(time_s: float, what: str) -> int:
    if not (math.isfinite(time_s) and time_s >= 0.0):
        raise ValueError(f"MavlinkEncoder: {what} = {time_s!r}; vehicle time must be finite and >= 0 s")
    return round(time_s * 1e6)


def _time_ms(time_s: float, what: str) -> int:
    if not (math.isfinite(time_s) and 0.0 <= time_s < 4294967.0):
        raise ValueError(f"MavlinkEncoder: {what} = {time_s!r}; time_boot_ms needs 0 <= t < 4294967 s")
    return round(time_s * 1e3)


def _deg_e7(deg: float, what: str) -> int:
    if not math.isfinite(deg):
        raise ValueError(f"MavlinkEncoder: GPS {what} is {deg}")
    return round(deg * 1e7)


def _mm(m: float, what: str) -> int:
    if not math.isfinite(m):
        raise ValueError(f"MavlinkEncoder: GPS {what} is {m}")
    return round(m * 1e3)


def _accuracy_mm(value: float) -> int:
    """Accuracy (m or m/s) → mm or mm/s; 0 = unknown; at least 1 when known."""
    if not math.isfinite(value) or value < 0:
        return 0
    return min(0xFFFFFFFF, max(1, round(value * 1e3)))


def _speed_course(vn_mps: float, ve_mps: float) -> tuple[int, int]:
    """Ground speed (cm/s) and course over ground (cdeg, 0..35999) or 65535 when unknown."""
    if not (math.isfinite(vn_mps) and math.isfinite(ve_mps)):
        return _UINT16_UNKNOWN, _UINT16_UNKNOWN
    speed_cm = round(math.hypot(vn_mps, ve_mps) * 100.0)
    if speed_cm >= _UINT16_UNKNOWN:
        return _UINT16_UNKNOWN, _UINT16_UNKNOWN
    course = round(math.degrees(math.atan2(ve_mps, vn_mps)) * 100.0) % 36000
    return speed_cm, course


def write_sensor_log(
    log: SensorLog,
    path: str | os.PathLike[str],
    *,
    system_id: int = 1,
    component_id: int = 1,
    heartbeat_hz: float = 1.0,
    extra: Iterable[tuple[float, bytes]] = (),
) -> int:
    """Write a whole flight as a MAVLink 2 tlog, every stream merged in vehicle-time order.

    Record timestamps are :data:`EPOCH_US` + vehicle µs (deterministic). At equal times the
    order is HEARTBEAT, HIGHRES_IMU, GLOBAL_POSITION_INT, GPS_RAW_INT, SCALED_PRESSURE, extra
    (GLOBAL_POSITION_INT goes first so a reader has the fix's vertical speed when GPS_RAW_INT
    arrives). Heartbeats run from the first to the last sample time. GLOBAL_POSITION_INT's
    relative_alt is measured from the first fix's altitude.

    Args:
        log: the flight (vehicle times >= 0 s).
        path: the tlog to create (replaced if it exists).
        system_id, component_id: the sender.
        heartbeat_hz: HEARTBEAT rate (Hz); 0 = none.
        extra: already packed packets with their vehicle time (s), e.g. a reference stream.

    Returns:
        The number of packets written.
    """
    if heartbeat_hz < 0 or not math.isfinite(heartbeat_hz):
        raise ValueError(f"write_sensor_log: heartbeat_hz must be >= 0, got {heartbeat_hz!r}")
    enc = MavlinkEncoder(system_id=system_id, component_id=component_id)
    extra_list = [(float(t), bytes(p)) for t, p in extra]

    times = [np.asarray(log.imu_time_s, float), np.asarray(log.gps_time_s, float)]
    times += [np.asarray(log.baro_time_s, float), np.array([t for t, _ in extra_list], float)]
    for name, t in zip(("imu", "gps", "baro", "extra"), times, strict=True):
        if len(t) and not (np.all(np.isfinite(t)) and t.min() >= 0.0):
            raise ValueError(f"write_sensor_log: {name} times must be finite and >= 0 s")
    everything = np.concatenate(times)
    if len(everything) == 0:
        raise ValueError("write_sensor_log: the log has no samples")
    t0, t1 = float(everything.min()), float(everything.max())
    hb = np.arange(t0, t1 + 1e-9, 1.0 / heartbeat_hz) if heartbeat_hz > 0 else np.zeros(0)

    # kind: 0 heartbeat, 1 imu, 2 gps (GLOBAL_POSITION_INT then GPS_RAW_INT), 3 baro, 4 extra
    kinds = [np.full(len(hb), 0), np.full(len(times[0]), 1), np.full(len(times[1]), 2)]
    kinds += [np.full(len(times[2]), 3), np.full(len(times[3]), 4)]
    index = [np.arange(len(k)) for k in kinds]
    all_t = np.concatenate([hb, *times])
    all_kind = np.concatenate(kinds)
    all_index = np.concatenate(index)
    order = np.lexsort((all_index, all_kind, all_t))

    imu_us = np.round(np.asarray(log.imu_time_s, float) * 1e6).astype(np.int64)
    accel = np.asarray(log.accel_mps2, float).tolist()
    gyro = np.asarray(log.gyro_rps, float).tolist()
    has_mag = np.all(np.isfinite(log.mag_gauss), axis=1)
    mag = [row if ok else None for row, ok in zip(log.mag_gauss.tolist(), has_mag.tolist(), strict=True)]
    imu_us_list = imu_us.tolist()
    gps = _gps_samples(log)
    home_alt_m = float(log.gps_alt_m[0]) if len(log.gps_alt_m) else 0.0
    baro = [
        BaroSample(float(t), float(p), float(c))
        for t, p, c in zip(log.baro_time_s, log.baro_pressure_pa, log.baro_temperature_c, strict=True)
    ]
    t_list = all_t.tolist()
    kind_list = all_kind[order].tolist()
    idx_list = all_index[order].tolist()

    ts_pack = _TS.pack
    chunks: list[bytes] = []
    count = 0
    imu = enc.highres_imu_values
    for k, i, j in zip(kind_list, idx_list, order.tolist(), strict=True):
        if k == 1:
            chunks.append(ts_pack(EPOCH_US + imu_us_list[i]))
            chunks.append(imu(imu_us_list[i], accel[i], gyro[i], mag_gauss=mag[i]))
            count += 1
            continue
        stamp = ts_pack(EPOCH_US + round(t_list[j] * 1e6))
        if k == 0:
            chunks += (stamp, enc.heartbeat())
            count += 1
        elif k == 2:
            packet = enc.global_position_int(gps[i], home_alt_m=home_alt_m)
            if packet is not None:
                chunks += (stamp, packet)
                count += 1
            chunks += (stamp, enc.gps_raw_int(gps[i]))
            count += 1
        elif k == 3:
            chunks += (stamp, enc.scaled_pressure(baro[i]))
            count += 1
        else:
            chunks += (stamp, extra_list[i][1])
            count += 1
    with open(path, "wb") as f:
        f.write(b"".join(chunks))
    return count


def _gps_samples(log: SensorLog) -> list[GpsSample]:
    return [
        GpsSample(
            float(log.gps_time_s[i]),
            float(log.gps_lat_deg[i]),
            float(log.gps_lon_deg[i]),
            float(log.gps_alt_m[i]),
            np.asarray(log.gps_vel_ned_mps[i], float),
            int(log.gps_fix_type[i]),
            int(log.gps_satellites[i]),
            float(log.gps_h_acc_m[i]),
            float(log.gps_v_acc_m[i]),
            float(log.gps_vel_acc_mps[i]),
        )
        for i in range(len(log.gps_time_s))
    ]
