"""The serial ports found (``GET /api/serial/ports``): the page's list to connect a radio from.

Connecting is ``POST /api/sources {"conn": "DEVICE,BAUD"}`` (server/api/sources.py), which
opens only a port of this list (or a device given with ``--allow-serial``).
"""

from __future__ import annotations

from fastapi import APIRouter, HTTPException

from server.api.deps import SettingsDep
from server.serial_ports import BAUD_RATES, SIK_BAUD, list_serial_ports

router = APIRouter(prefix="/serial", tags=["serial"])


@router.get("/ports")
def serial_ports(settings: SettingsDep) -> dict:
    try:
        ports = list_serial_ports(settings.serial_devices)
    except Exception as exc:  # a platform where pyserial cannot enumerate: say so, keep the page
        raise HTTPException(503, f"cannot list the serial ports: {type(exc).__name__}: {exc}") from None
    return {
        "ports": [p.to_dict() for p in ports],
        "baud_rates": list(BAUD_RATES),
        "default_baud": SIK_BAUD,
        "conn": 'DEVICE,BAUD — POST /api/sources {"conn": "/dev/ttyUSB0,57600"}',
    }
