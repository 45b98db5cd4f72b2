"""The link layer end to end: the real `sitl` binary and the real pymavlink.

What a ground station needs from the bytes: the boat is heard on TCP and on
UDP, two clients are served at once, garbage does not stop it (and the
rejections are reported), and its tlog reads in pymavlink's tools.
"""
import random
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from support import ROOT
from support.dialect import mav2, mavutil
from support.gcs import wait_heartbeat
from support.sitl import start_sitl

pytestmark = pytest.mark.timeout(120)


def check_identity(hb):
    assert hb.get_srcSystem() == 1
    assert hb.get_srcComponent() == 1
    assert hb.type == mav2.MAV_TYPE_SURFACE_BOAT
    assert hb.autopilot == mav2.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode & mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == 4  # Rover HOLD, the mode a boat starts in
    assert hb.system_status == mav2.MAV_STATE_STANDBY


def test_heartbeat_on_tcp_and_on_udp(sitl_run):
    s = sitl_run()
    tcp = s.tcp()
    check_identity(wait_heartbeat(tcp))
    udp = s.udp_listen()
    check_identity(wait_heartbeat(udp))
    # Every frame is MAVLink 2 (QGC drops MAVLink 1).
    assert tcp.WIRE_PROTOCOL_VERSION == "2.0"
    tcp.close()
    udp.close()


def test_sim_state_carries_the_truth_near_home(sitl_run):
    s = sitl_run()
    c = s.tcp()
    m = c.recv_match(type="SIM_STATE", blocking=True, timeout=10)
    assert m is not None, "SIM_STATE within 10 s"
    assert m.get_srcSystem() == 1
    assert abs(m.lat - 57.05) < 1e-3 and abs(m.lon - 9.92) < 1e-3
    assert abs(m.lat_int * 1e-7 - 57.05) < 1e-4
    assert abs(m.zacc + 9.81) < 0.5
    c.close()


def test_three_boats_have_their_own_ids_and_ports(sitl_run):
    s = sitl_run(ships=3)
    for i in range(3):
        c = s.tcp(i)
        hb = wait_heartbeat(c, sysid=i + 1)
        assert hb.type == mav2.MAV_TYPE_SURFACE_BOAT
        c.close()
        u = s.udp_listen(i)
        wait_heartbeat(u, sysid=i + 1)
        u.close()


def timesync_roundtrip(conn, ts1: int, timeout: float = 10.0):
    """Sends TIMESYNC(tc1=0, ts1) and waits for the boat's answer with that ts1."""
    conn.mav.timesync_send(0, ts1)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = conn.recv_match(type="TIMESYNC", blocking=True, timeout=deadline - time.monotonic())
        if m is not None and m.ts1 == ts1 and m.tc1 != 0:
            return m
    return None


def test_two_clients_at_once_tcp_and_udp_both_get_answers(sitl_run):
    s = sitl_run()
    tcp = s.tcp()
    udp = s.udp_listen()
    wait_heartbeat(tcp)
    wait_heartbeat(udp)  # pymavlink's udpin now answers to the boat's socket
    a = timesync_roundtrip(tcp, 111_111)
    b = timesync_roundtrip(udp, 222_222)
    assert a is not None, "TCP client answered"
    assert b is not None, "UDP client answered"
    # Both stay served together.
    assert timesync_roundtrip(tcp, 333_333) is not None
    assert timesync_roundtrip(udp, 444_444) is not None
    tcp.close()
    udp.close()


def corrupted_frames(rng: random.Random, n: int):
    """Real MAVLink 2 frames (from pymavlink) with one byte changed each."""
    out = []
    m = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
    for i in range(n):
        msg = m.command_long_encode(1, 1, mav2.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
        frame = bytearray(msg.pack(m))
        k = rng.randrange(10, len(frame))  # payload or CRC: the CRC catches it
        frame[k] ^= 1 << rng.randrange(8)
        out.append(bytes(frame))
    return out


def test_garbage_into_udp_and_tcp_leaves_the_boat_answering_and_is_reported(sitl_run):
    s = sitl_run(speedup="2")
    rng = random.Random(5)
    # The well-behaved client is there first, to hear the report.
    c = s.tcp()
    wait_heartbeat(c)
    # UDP: random datagrams and corrupted frames at the boat's own socket.
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for _ in range(50):
        udp.sendto(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))),
                   ("127.0.0.1", s.udp_bind_port()))
    for f in corrupted_frames(rng, 20):
        udp.sendto(f, ("127.0.0.1", s.udp_bind_port()))
    # TCP: a stream of random bytes with corrupted frames inside.
    raw = socket.create_connection(("127.0.0.1", s.tcp_port()))
    blob = bytearray()
    for f in corrupted_frames(rng, 20):
        blob += bytes(rng.randrange(256) for _ in range(rng.randrange(0, 100)))
        blob += f
    raw.sendall(bytes(blob))

    # The boat still answers, on TCP and on UDP.
    assert timesync_roundtrip(c, 987_654) is not None
    u = s.udp_listen()
    wait_heartbeat(u)
    assert timesync_roundtrip(u, 876_543) is not None
    u.close()

    # The rejections are told: a STATUSTEXT ...
    deadline = time.monotonic() + 20
    text = None
    while time.monotonic() < deadline and text is None:
        m = c.recv_match(type="STATUSTEXT", blocking=True, timeout=1)
        if m is not None and m.text.startswith("Link rejected"):
            text = m.text
    assert text is not None, "a STATUSTEXT reports the rejected frames"
    total = int(text.split()[2].rstrip(":"))
    assert total >= 40, text  # at least the 40 corrupted frames
    assert "crc" in text
    # ... and a log line.
    deadline = time.monotonic() + 10
    while "Link rejected" not in s.log() and time.monotonic() < deadline:
        c.recv_match(blocking=True, timeout=0.5)
    assert "Link rejected" in s.log()
    raw.close()
    udp.close()
    c.close()


def read_tlog_raw(path: Path):
    """Our own reading of the tlog format, independent of pymavlink:
    (timestamp_us, msgid, sysid) per record."""
    data = path.read_bytes()
    out, at = [], 0
    while at + 8 < len(data):
        (t_us,) = struct.unpack(">Q", data[at:at + 8])
        assert data[at + 8] == 0xFD, f"MAVLink 2 frame at {at + 8}"
        plen, flags = data[at + 9], data[at + 10]
        n = 10 + plen + 2 + (13 if flags & 1 else 0)
        sysid = data[at + 13]
        msgid = int.from_bytes(data[at + 15:at + 18], "little")
        out.append((t_us, msgid, sysid))
        at += 8 + n
    assert at == len(data), "the file ends on a record boundary"
    return out


def test_tlog_of_a_run_reads_in_pymavlink_with_the_right_counts(tmp_path):
    s = start_sitl(tmp_path, speedup="max", extra=["--duration", "20", "--no-gcs", "--no-tcp"],
                   wait=False)
    assert s.proc.wait(timeout=60) == 0, s.log()
    tlog = s.tlog()
    records = read_tlog_raw(tlog)
    # 20 s of sim time: heartbeats at 1 Hz from the first step, SIM_STATE
    # after each GLOBAL_POSITION_INT (4 Hz).
    heartbeats = [r for r in records if r[1] == 0]
    sim_states = [r for r in records if r[1] == 108]
    assert len(heartbeats) == 21
    assert len(sim_states) == 81
    now_us = time.time() * 1e6
    assert all(abs(now_us - r[0]) < 600e6 for r in records), "wall-clock timestamps"
    assert all(a[0] <= b[0] for a, b in zip(records, records[1:]))

    conn = mavutil.mavlink_connection(str(tlog))
    counts = {}
    while True:
        m = conn.recv_match()
        if m is None:
            break
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    assert counts.get("HEARTBEAT") == 21
    assert counts.get("SIM_STATE") == 81
    assert sum(counts.values()) == len(records)

    dump = subprocess.run(
        [sys.executable, str(Path(sys.executable).parent / "mavlogdump.py"), "--types", "HEARTBEAT",
         str(tlog)],
        capture_output=True, text=True, check=True,
    )
    lines = [ln for ln in dump.stdout.splitlines() if "HEARTBEAT" in ln]
    assert len(lines) == 21, dump.stdout[-2000:]
    assert "MAV_TYPE_SURFACE_BOAT" in lines[0] or "type : 11" in lines[0]


def test_tlog_records_frames_in_as_well_as_out(sitl_run):
    s = sitl_run()
    c = s.tcp()
    wait_heartbeat(c)
    for i in range(7):
        c.mav.heartbeat_send(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    # The boat has taken them in once it has answered a later request.
    assert timesync_roundtrip(c, 55_555) is not None
    c.close()
    assert s.stop() == 0
    records = read_tlog_raw(s.tlog())
    from_gcs = [r for r in records if r[2] == 255]
    assert len([r for r in from_gcs if r[1] == 0]) == 7
    assert any(r[1] == 111 for r in from_gcs), "the TIMESYNC request"


def test_capture_for_the_rust_decoder_test_is_current():
    sys.path.insert(0, str(ROOT / "tests"))
    import gen_capture

    committed = (ROOT / "link/src/frame/pymavlink_capture.bin").read_bytes()
    assert gen_capture.capture() == committed


def test_pymavlink_on_tcp_and_mavsdk_on_udp_are_served_together(sitl_run):
    import asyncio

    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.info import InfoAsync
    from mavsdk.asyncio.plugins.param import ParamAsync

    s = sitl_run()
    tcp = s.tcp()
    wait_heartbeat(tcp)

    async def mavsdk_side():
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as mavsdk:
            await mavsdk.add_any_connection(f"udpin://127.0.0.1:{s.udp_out_port()}")
            system = await mavsdk.first_autopilot(timeout_s=20.0)
            assert system is not None, "MAVSDK found the boat"
            radius = await asyncio.wait_for(ParamAsync(system).get_param_float("WP_RADIUS"), 20)
            version = await asyncio.wait_for(InfoAsync(system).get_version(), 20)
            return radius, version

    radius, version = asyncio.run(mavsdk_side())
    assert radius > 0
    assert version is not None
    # pymavlink on TCP was answered meanwhile and still is.
    assert timesync_roundtrip(tcp, 424_242) is not None
    tcp.mav.param_request_read_send(1, 1, b"WP_RADIUS", -1)
    m = tcp.recv_match(type="PARAM_VALUE", blocking=True, timeout=10)
    assert m is not None and m.param_id == "WP_RADIUS"
    assert abs(m.param_value - radius) < 1e-6
    tcp.close()
