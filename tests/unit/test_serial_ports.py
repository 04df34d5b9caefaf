"""The serial port list: what a port is taken for from its USB ids and names."""

from __future__ import annotations

from serial.tools.list_ports_common import ListPortInfo

from server.serial_ports import KIND_ORDER, SIK_BAUD, classify, describe, list_serial_ports


def usb_port(device, vid, pid, *, manufacturer=None, product=None) -> ListPortInfo:
    """A port as pyserial describes a USB one (its own data class, filled as its Linux lister does)."""
    info = ListPortInfo(device, skip_link_detection=True)
    info.vid, info.pid, info.manufacturer, info.product = vid, pid, manufacturer, product
    info.description = product or "n/a"
    return info


def test_sik_radios_are_marked_by_the_usb_ids_qgroundcontrol_autoconnects_to() -> None:
    # QGroundControl's USBBoardInfo.json "SiK Radio": 1027/24597, 1027/24577, 4292/60000 (decimal).
    for vid, pid in ((1027, 24597), (1027, 24577), (4292, 60000)):
        assert classify(vid, pid, None, None)[0] == "radio", (vid, pid)
    port = describe(usb_port("/dev/ttyUSB0", 0x0403, 0x6015, manufacturer="FTDI", product="FT231X USB UART"))
    assert (port.kind, port.vid, port.pid, port.baud) == ("radio", "0403", "6015", SIK_BAUD)
    assert port.label == "SiK radio (FTDI FT231X) · FTDI FT231X USB UART"


def test_a_radio_is_known_by_its_name_on_another_chip_and_others_are_not_radios() -> None:
    assert classify(0x1234, 0x5678, "RFD900x", "RFDesign")[0] == "radio"
    assert classify(None, None, None, None) == ("serial", None)
    assert classify(0x1A86, 0x7523, "USB Serial", None)[0] == "usb_serial"  # CH340: anything
    fc = describe(usb_port("/dev/ttyACM0", 0x1209, 0x5740, manufacturer="ArduPilot", product="CubeOrange"))
    assert (fc.kind, fc.baud) == ("flight_controller", 115200)


def test_allowed_devices_are_listed_after_the_ports_found_and_not_twice(tmp_path) -> None:
    link = tmp_path / "radio"
    link.symlink_to("/dev/ttyS0")
    ports = list_serial_ports([str(tmp_path / "pty7"), str(link)])
    allowed = [p.device for p in ports if p.kind == "allowed"]
    assert str(tmp_path / "pty7") in allowed
    found = [p.device for p in ports if p.kind != "allowed"]
    if "/dev/ttyS0" in found:
        assert str(link) not in allowed, "a link to a port found is that port"
    ranks = [KIND_ORDER.index(p.kind) for p in ports]
    assert ranks == sorted(ranks), "the likeliest radio first, then the rest, the allowed ones after"
