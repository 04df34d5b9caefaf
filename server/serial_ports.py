"""The serial ports of this machine, for the page's "connect the radio" list (``GET /api/serial/ports``).

pyserial's ``serial.tools.list_ports`` finds them on Linux (sysfs), macOS (IOKit) and Windows
(SetupAPI), with the USB vendor and product ids and names where the port is a USB device. A
telemetry radio on the ground is a USB-serial adapter in front of the modem: a SiK radio (3DR,
Holybro, RFD900 and their clones) shows as an FTDI FT231X/FT232R or a Silicon Labs CP210x — the
ids QGroundControl auto-connects to as "SiK Radio" — so those are marked ``radio``; other common
USB-serial chips (CH340, PL2303, FT232H) are marked ``usb_serial``, and flight controllers that
talk MAVLink over their own USB port (PX4, ArduPilot ChibiOS) ``flight_controller``.

A pseudo-terminal (``socat``'s, a radio simulator's) is no port pyserial lists; the operator may
name one at start with ``--allow-serial PATH`` and it is listed as ``allowed`` (``kind: "allowed"``).
Nothing here opens a port.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import asdict, dataclass

SIK_BAUD = 57600
"""A SiK radio's default air-to-serial rate (and the station's default for a serial port)."""
BAUD_RATES = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600, 1500000)
"""The rates the page offers: SiK radios run 9600–115200 (57600 by default), RFD900x up to
460800, a flight controller's USB port any (115200 or 921600 usually)."""

_USB_IDS: dict[tuple[int, int], tuple[str, str]] = {
    (0x0403, 0x6015): ("radio", "SiK radio (FTDI FT231X)"),
    (0x0403, 0x6001): ("radio", "SiK radio (FTDI FT232R)"),
    (0x10C4, 0xEA60): ("radio", "SiK radio (Silicon Labs CP210x)"),
    (0x0403, 0x6014): ("usb_serial", "FTDI FT232H USB-serial"),
    (0x0403, 0x6010): ("usb_serial", "FTDI FT2232 USB-serial"),
    (0x1A86, 0x7523): ("usb_serial", "WCH CH340 USB-serial"),
    (0x1A86, 0x55D4): ("usb_serial", "WCH CH9102 USB-serial"),
    (0x067B, 0x2303): ("usb_serial", "Prolific PL2303 USB-serial"),
    (0x1209, 0x5740): ("flight_controller", "ArduPilot flight controller (USB)"),
    (0x0483, 0x5740): ("flight_controller", "ArduPilot / STM32 flight controller (USB)"),
    (0x26AC, 0x0011): ("flight_controller", "PX4 FMU v2 (USB)"),
    (0x26AC, 0x0032): ("flight_controller", "PX4 FMU v5 (USB)"),
}
"""USB (vendor, product) → (kind, what it usually is). The SiK rows are QGroundControl's."""
_RADIO_WORDS = ("sik", "rfd900", "rfd868", "3dr radio", "telemetry", "holybro radio")
"""Words in a USB product or manufacturer string that name a telemetry radio whatever its chip."""
KIND_ORDER = ("radio", "flight_controller", "usb_serial", "allowed", "serial")
"""How the list is sorted: the likeliest radio first."""


@dataclass(frozen=True, slots=True)
class SerialPort:
    """One serial port as the page lists it."""

    device: str
    """What to connect to: ``/dev/ttyUSB0``, ``/dev/cu.usbserial-A10K``, ``COM3``."""
    kind: str
    """``radio``, ``flight_controller``, ``usb_serial``, ``allowed`` (``--allow-serial``) or ``serial``."""
    label: str
    """One line for the list: what it likely is, then the USB names."""
    description: str | None = None
    manufacturer: str | None = None
    product: str | None = None
    vid: str | None = None
    """USB vendor id as 4 hex digits (None: not a USB device)."""
    pid: str | None = None
    serial_number: str | None = None
    location: str | None = None
    baud: int = SIK_BAUD
    """The rate to propose for it."""

    def to_dict(self) -> dict:
        return asdict(self)


def classify(
    vid: int | None, pid: int | None, product: str | None, manufacturer: str | None
) -> tuple[str, str | None]:
    """(kind, what it usually is) of a port from its USB ids and names; ("serial", None) if unknown."""
    if vid is not None and pid is not None and (vid, pid) in _USB_IDS:
        return _USB_IDS[(vid, pid)]
    names = " ".join(x for x in (product, manufacturer) if x).lower()
    if any(word in names for word in _RADIO_WORDS) or names.endswith("ft231x usb uart"):
        return "radio", "telemetry radio"
    return "serial", None


def describe(info) -> SerialPort:
    """A :class:`SerialPort` from one of pyserial's ``ListPortInfo``."""
    kind, what = classify(info.vid, info.pid, info.product, info.manufacturer)
    names = [x for x in (info.manufacturer, info.product) if x]
    if not names and info.description and info.description != "n/a":
        names = [info.description]
    label = " · ".join(x for x in (what, " ".join(names) or None) if x) or "serial port"
    return SerialPort(
        device=info.device,
        kind=kind,
        label=label,
        description=None if info.description in (None, "n/a") else info.description,
        manufacturer=info.manufacturer,
        product=info.product,
        vid=None if info.vid is None else f"{info.vid:04x}",
        pid=None if info.pid is None else f"{info.pid:04x}",
        serial_number=info.serial_number,
        location=info.location,
        baud=115200 if kind == "flight_controller" else SIK_BAUD,
    )


def list_serial_ports(allowed: Iterable[str] = ()) -> list[SerialPort]:
    """This machine's serial ports (pyserial), then the ``--allow-serial`` devices not among them;
    the likeliest radio first."""
    from serial.tools import list_ports

    ports = [describe(info) for info in list_ports.comports()]
    found = {same_device(p.device) for p in ports}
    for path in allowed:
        if same_device(path) not in found:
            ports.append(SerialPort(device=path, kind="allowed", label="given with --allow-serial"))
    return sorted(ports, key=lambda p: (KIND_ORDER.index(p.kind), p.device))


def same_device(path: str) -> str:
    """A name to compare devices by: POSIX resolves links (``/dev/serial/by-id/…``); a Windows
    ``COM3`` is compared as given, in upper case."""
    return os.path.realpath(path) if os.name == "posix" else path.upper()
