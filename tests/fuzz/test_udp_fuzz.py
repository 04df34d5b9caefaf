"""A bounded UDP fuzzer on loopback (issue 14, items 3–5): noise mixed into a 400 Hz pad stream
sent into a live station; the session tlog must hold exactly the valid packets.

Before: 5,408 fake packets were recorded in one such session (pymavlink then read 539 BAD_DATA
from the tlog) and each fake sender was listed in /api/status, which grew to 1.9 MB.
"""

from __future__ import annotations

import random
import socket
import time

import httpx
from mavtools import PacketMaker, pad_stream, read_tlog_raw
from noise import noise_before, noisy_datagram
from pymavlink import mavutil
from stationkit import TOY, running_station, wait_until

from server.station import StationConfig


def test_noise_into_a_live_station_records_only_valid_packets(tmp_path) -> None:
    rng = random.Random(1414)
    config = StationConfig(
        sources=("udpin:127.0.0.1:0",), flights_dir=tmp_path / "flights", estimator_factory=TOY
    )
    vehicle = [raw for _, raw in pad_stream(4.0)]
    forged = [PacketMaker(2 + i // 200, i % 200).heartbeat() for i in range(300)]  # valid CRC, many senders
    valid: list[bytes] = []
    datagrams: list[bytes] = []
    for i, raw in enumerate(vehicle):
        datagrams += [noisy_datagram(rng) for _ in range(8)]
        datagrams.append(noise_before(rng, raw) if i % 10 == 0 else raw)
        valid.append(raw)
        if i % 6 == 0 and forged:
            datagrams.append(forged[-1])
            valid.append(forged.pop())
    with running_station(config) as gs:
        address = gs.station.sources[1].address
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for k in range(0, len(datagrams), 200):  # ~5,000 datagrams/s
            for d in datagrams[k : k + 200]:
                tx.sendto(d, address)
            time.sleep(0.04)
        tx.close()
        wait_until(
            lambda: gs.station.recorder.packets >= len(valid), timeout_s=20, what="valid packets recorded"
        )
        time.sleep(0.3)  # anything late (a fake would be) is recorded too
        status = httpx.get(gs.url + "api/status").json()
        recording = gs.station.recorder.path
    recorded = [raw for _, raw in read_tlog_raw(recording)]
    fakes = [r for r in recorded if r not in set(valid)]
    assert fakes == [], f"{len(fakes)} fake packets recorded among {len(recorded)}"
    assert recorded == valid, "every valid packet, in order, once"
    bad = 0
    reader = mavutil.mavlink_connection(str(recording))
    while (m := reader.recv_msg()) is not None:
        bad += m.get_type() == "BAD_DATA"
    assert bad == 0
    link = status["link"]
    assert len(link["senders"]) == 32 and link["others"]["evicted"] == 300 + 1 - 32
    assert any((s["system_id"], s["component_id"]) == (1, 1) for s in link["senders"]), (
        "the vehicle is listed"
    )
    source = status["sources"][0]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as plain:
        default = plain.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
    assert source["rcvbuf_bytes"] > default, "a bigger receive buffer than a plain socket's"
    assert source["bad_bytes"] > 0 and source["unknown"] == 0
