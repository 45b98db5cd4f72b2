"""`gcs-bridge` between real boats and real clients: `sitl run` fleets
behind `tcpout://` endpoints, pymavlink, MAVSDK and MAVProxy on the shore
side, a serial endpoint on a pseudo-terminal, frames the bridge cannot
decode, and bad input on every endpoint."""
import asyncio
import os
import random
import socket
import time

import pytest

from support.dialect import mav2, mavutil
from support.gcs import connect
from support.mission import download, survey_mission, upload
from support.procs import free_port_block, mavproxy

pytestmark = pytest.mark.timeout(240)


def udp_port() -> int:
    return free_port_block(socket.SOCK_DGRAM, 1)


def tcp_port() -> int:
    return free_port_block(socket.SOCK_STREAM, 1)


def gcs(port):
    """A pymavlink ground station talking to the bridge's udpin port."""
    return connect(f"udpout:127.0.0.1:{port}")


def heartbeats_by_system(conn, want, timeout=30.0, also=None):
    """Collects HEARTBEATs (and `also` message types) until every system in
    `want` was heard; returns {sysid: {type names}}."""
    seen = {}
    deadline = time.monotonic() + timeout
    next_hb = 0.0
    while time.monotonic() < deadline:
        if time.monotonic() >= next_hb:
            conn.mav.heartbeat_send(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            next_hb = time.monotonic() + 0.5
        m = conn.recv_match(blocking=True, timeout=0.2)
        if m is None:
            continue
        seen.setdefault(m.get_srcSystem(), set()).add(m.get_type())
        done = all(s in seen and "HEARTBEAT" in seen[s] and (also is None or also <= seen[s])
                   for s in want)
        if done:
            return seen
    pytest.fail(f"heard only {sorted(seen)} of {sorted(want)}")


def tlog_messages(path):
    """(type, srcSystem, target_system or None) of every frame in a tlog."""
    out = []
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    while True:
        m = log.recv_match()
        if m is None:
            break
        out.append((m.get_type(), m.get_srcSystem(), getattr(m, "target_system", None), m))
    return out


def fleet_behind_bridge(sitl_run, bridge, ships=4, first_sysid=1, extra_sitl=(), extra_eps=()):
    s = sitl_run(ships=ships, extra=["--no-gcs", "--no-udp-out", "--first-sysid", str(first_sysid),
                                     *extra_sitl], wait=False)
    port = udp_port()
    eps = [f"udpin://127.0.0.1:{port}", *extra_eps]
    eps += [f"tcpout://127.0.0.1:{s.tcp_base + 10 * (first_sysid - 1 + i)}" for i in range(ships)]
    return s, bridge(*eps), port


def test_a_gcs_sees_four_boats_through_the_bridge_and_talks_to_one(sitl_run, bridge):
    s, b, port = fleet_behind_bridge(sitl_run, bridge)
    g = gcs(port)
    seen = heartbeats_by_system(g, {1, 2, 3, 4}, also={"GLOBAL_POSITION_INT", "SYS_STATUS"})
    assert {1, 2, 3, 4} <= set(seen)

    # A mission to boat 3 only.
    items = survey_mission(20)
    ack, _ = upload(g, items, boat=3)
    assert ack.type == mav2.MAV_MISSION_ACCEPTED
    assert len(download(g, boat=3)) == len(items)
    for other in (1, 2, 4):
        assert download(g, boat=other) == [], f"boat {other} got boat 3's mission"

    # A command to boat 2 reaches boat 2 and no other.
    g.mav.command_long_send(2, 1, mav2.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    deadline = time.monotonic() + 10
    ack = None
    while ack is None and time.monotonic() < deadline:
        m = g.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if m is not None and m.command == mav2.MAV_CMD_REQUEST_MESSAGE:
            ack = m
    assert ack is not None and ack.get_srcSystem() == 2
    g.close()
    b.stop()
    s.stop()
    for i, sysid in enumerate((1, 2, 3, 4)):
        msgs = tlog_messages(s.tlog(sysid))
        got_request = [m for t, src, tgt, m in msgs
                       if t == "COMMAND_LONG" and m.command == mav2.MAV_CMD_REQUEST_MESSAGE]
        counts = [m for t, src, tgt, m in msgs if t == "MISSION_COUNT" and src == 255]
        if sysid == 2:
            assert len(got_request) == 1
        else:
            assert got_request == [], f"boat {sysid} saw boat 2's command"
        if sysid == 3:
            assert counts, "boat 3 got the upload"
        else:
            assert counts == [], f"boat {sysid} saw boat 3's upload"
    assert "final counters" in b.log()


def test_two_sitl_processes_behind_one_bridge_are_eight_boats(sitl_run, bridge):
    a = sitl_run(ships=4, extra=["--no-gcs", "--no-udp-out"], wait=False)
    # The second process shares the first one's base ports: its system ids
    # 5..8 put it on the next slots.
    b_args = ["--no-gcs", "--no-udp-out", "--first-sysid", "5"]
    b = sitl_run(ships=4, extra=b_args, wait=False, tcp_base=a.tcp_base)
    port = udp_port()
    eps = [f"udpin://127.0.0.1:{port}"]
    eps += [f"tcpout://127.0.0.1:{a.tcp_base + 10 * i}" for i in range(8)]
    br = bridge(*eps)
    g = gcs(port)
    seen = heartbeats_by_system(g, set(range(1, 9)), also={"GLOBAL_POSITION_INT"})
    assert set(range(1, 9)) <= set(seen)
    g.close()


async def mavsdk_through(port):
    """MAVSDK sees the boat through the bridge, arms and disarms it."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from support.aio import autopilot, first

    drone = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    system = await autopilot(drone, port, " through the bridge")
    tel = TelemetryAsync(system)
    action = ActionAsync(system)
    await first(tel.subscribe_health(), lambda h: h.is_global_position_ok and h.is_home_position_ok,
                90)
    pos = await first(tel.subscribe_position())
    await action.arm()
    assert await first(tel.subscribe_armed(), lambda a: a, 10)
    await action.disarm()
    assert await first(tel.subscribe_armed(), lambda a: not a, 10) is False
    return pos


def test_mavsdk_through_the_bridge(sitl_run, bridge):
    mport = udp_port()
    s, b, _ = fleet_behind_bridge(sitl_run, bridge, ships=1,
                                  extra_eps=[f"udpout://127.0.0.1:{mport}"])
    pos = asyncio.run(asyncio.wait_for(mavsdk_through(mport), 60))
    assert abs(pos.latitude_deg - 57.05) < 0.01 and abs(pos.longitude_deg - 9.92) < 0.01


def test_mavproxy_through_the_bridge(sitl_run, bridge, tmp_path):
    tport = tcp_port()
    s, b, uport = fleet_behind_bridge(sitl_run, bridge, ships=2,
                                      extra_eps=[f"tcpin://127.0.0.1:{tport}"])
    proc, logdir = mavproxy(tmp_path, tport, "--target-system", "2")
    try:
        # With several vehicles MAVProxy names the file by system and component.
        parm = logdir / "mav_2_1.parm"
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and not parm.exists():
            time.sleep(0.2)
    finally:
        proc.terminate()
        out = proc.communicate(timeout=20)[0]
    assert "Detected vehicle 1:1" in out and "Detected vehicle 2:1" in out, out
    assert parm.exists(), out
    assert "Received" in out and "parameters" in out, out
    names = {l.split()[0] for l in parm.read_text().splitlines() if l.strip() and l[0] != "#"}
    assert {"SYSID_THISMAV", "WP_SPEED"} <= names


def frames(data, parser):
    return parser.parse_buffer(data) or []


def test_a_serial_endpoint_carries_frames_both_ways_on_a_pty(bridge):
    master, slave = os.openpty()
    import tty
    tty.setraw(master)
    port = udp_port()
    b = bridge(f"udpin://127.0.0.1:{port}", f"serial://{os.ttyname(slave)}:57600")
    radio = mav2.MAVLink(None, srcSystem=7, srcComponent=1)
    radio.robust_parsing = True
    g = gcs(port)
    g.mav.heartbeat_send(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    # Boat side -> shore: a boat heartbeat written into the pty reaches the GCS.
    hb = radio.heartbeat_encode(mav2.MAV_TYPE_SURFACE_BOAT, mav2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                0, 0, 0).pack(radio)
    got = None
    deadline = time.monotonic() + 10
    while got is None and time.monotonic() < deadline:
        os.write(master, hb)
        m = g.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if m is not None and m.get_srcSystem() == 7:
            got = m
    assert got is not None, b.log()
    # Shore -> boat: a command to system 7 comes out of the pty.
    os.set_blocking(master, False)
    parser = mav2.MAVLink(None)
    parser.robust_parsing = True
    seen = None
    deadline = time.monotonic() + 10
    while seen is None and time.monotonic() < deadline:
        g.mav.command_long_send(7, 1, mav2.MAV_CMD_REQUEST_MESSAGE, 0, 1, 0, 0, 0, 0, 0, 0)
        time.sleep(0.1)
        try:
            for m in frames(os.read(master, 4096), parser):
                if m.get_type() == "COMMAND_LONG" and m.target_system == 7:
                    seen = m
        except BlockingIOError:
            pass
    assert seen is not None
    g.close()
    os.close(master)
    os.close(slave)


def udp_pair(port):
    a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for s in (a, b):
        s.bind(("127.0.0.1", 0))
        s.settimeout(5)
    return a, b


def hello(sock, port, sysid):
    m = mav2.MAVLink(None, srcSystem=sysid, srcComponent=190)
    sock.sendto(m.heartbeat_encode(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                .pack(m), ("127.0.0.1", port))


def join(port, a, b):
    """Makes UDP sockets `a` and `b` links of the bridge, each heard by the
    other: `b` hears `a` once both have spoken."""
    hello(a, port, 250)
    hello(b, port, 251)
    hello(a, port, 250)
    assert b.recv(4096)


def recv_exact(sock, want):
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        data = sock.recv(4096)
        if data == want:
            return True
    return False


def test_unknown_ids_and_signed_frames_arrive_byte_for_byte(bridge):
    port = udp_port()
    bridge(f"udpin://127.0.0.1:{port}")
    a, b = udp_pair(port)
    join(port, a, b)
    # A MAVLink 2 frame of a message id no dialect here defines.
    unknown = bytes([0xFD, 3, 0, 0, 17, 250, 190, 0x56, 0x34, 0x12, 1, 2, 3, 0x99, 0x77])
    a.sendto(unknown, ("127.0.0.1", port))
    assert recv_exact(b, unknown)
    # A signed COMMAND_LONG, signed by pymavlink.
    signer = mav2.MAVLink(None, srcSystem=250, srcComponent=190)
    signer.signing.secret_key = bytes(range(32))
    signer.signing.link_id = 3
    signer.signing.timestamp = 123456789
    signer.signing.sign_outgoing = True
    signed = signer.command_long_encode(0, 0, mav2.MAV_CMD_REQUEST_MESSAGE, 0, 1, 0, 0, 0, 0, 0,
                                        0).pack(signer)
    assert signed[2] & 1, "the frame is signed"
    a.sendto(signed, ("127.0.0.1", port))
    assert recv_exact(b, signed)
    a.close()
    b.close()


def test_bad_input_on_every_endpoint_leaves_the_bridge_forwarding(bridge):
    uport, tport = udp_port(), tcp_port()
    master, slave = os.openpty()
    b = bridge(f"udpin://127.0.0.1:{uport}", f"tcpin://127.0.0.1:{tport}",
               f"serial://{os.ttyname(slave)}:115200")
    rng = random.Random(11)
    junk = bytes(rng.getrandbits(8) for _ in range(20000))
    # UDP: random datagrams and corrupted frames.
    u = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for i in range(0, len(junk), 500):
        u.sendto(junk[i:i + 500], ("127.0.0.1", uport))
    good = mav2.MAVLink(None, srcSystem=250, srcComponent=190)
    frame = bytearray(good.heartbeat_encode(6, 8, 0, 0, 0).pack(good))
    frame[12] ^= 0xFF
    u.sendto(bytes(frame), ("127.0.0.1", uport))
    # TCP: a client that sends garbage and vanishes mid-frame, another that
    # connects and leaves at once.
    t = socket.create_connection(("127.0.0.1", tport))
    t.sendall(junk + bytes([0xFD, 200, 0, 0]))
    t.close()
    socket.create_connection(("127.0.0.1", tport)).close()
    # Serial: garbage, then the device goes away.
    os.write(master, junk[:4000])
    os.close(master)
    os.close(slave)
    # Still forwarding between two fresh UDP clients.
    a, c = udp_pair(uport)
    join(uport, a, c)
    m = mav2.MAVLink(None, srcSystem=250, srcComponent=190)
    probe = m.system_time_encode(42, 42).pack(m)
    a.sendto(probe, ("127.0.0.1", uport))
    assert recv_exact(c, probe)
    assert b.alive()
    # The counters show what was refused.
    deadline = time.monotonic() + 5
    while "rejected" not in b.log() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert "crc" in b.log() or "rejected" in b.log()
    a.close()
    c.close()
    u.close()
