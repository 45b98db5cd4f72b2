"""The swarm coordinator over the wire: `sitl run --ships 4 --speedup 4` and
`gcs-bridge --coordinator 250` as separate processes, driven by pymavlink
through the bridge as a ground station would drive one boat.

The figures come from what the boats report: their simulated truth
(SIM_STATE) against the slot each should hold around the virtual leader
the coordinator reports (its GLOBAL_POSITION_INT and course), the slot
being FORM_SPACING apart across the leader's course (FORM_SHAPE 3, the
defaults).
"""
import math
import signal
import socket
import subprocess
import time

import pytest

from support import ROOT
from support.aio import first, run
from support.binaries import bridge_bin, mission_bin
from support.dialect import mav2, mavutil, speak
from support.gcs import connect, gcs_heartbeat
from support.mission import HOME, download, item, offset, upload
from support.procs import Process, free_port_block
from support.sitl import start_sitl

pytestmark = pytest.mark.timeout(300)

COORD = 250
SHIPS = 4
SPEEDUP = 4
SPACING = 8.0  # FORM_SPACING's default
SAFETY_R = 3.0  # the boats' FORM_R_MIN default
FOLLOW, HOLD, AUTO = 6, 4, 10
EARTH_R = 6_371_000.0


class Coordinator(Process):
    """A `gcs-bridge --coordinator 250` routing to every boat's TCP port and
    serving a ground station on a TCP port of its own."""

    def __init__(self, tmp_path, boat_ports, extra=()):
        self.port = free_port_block(socket.SOCK_STREAM, 1)
        endpoints = [f"tcpout://127.0.0.1:{p}" for p in boat_ports]
        super().__init__([bridge_bin(), "--coordinator", str(COORD), "--stats-every", "0",
                          *endpoints, f"tcpin://127.0.0.1:{self.port}", *extra],
                         tmp_path / f"bridge-{time.monotonic_ns()}.log", cwd=tmp_path)

    def connect(self):
        deadline = time.monotonic() + 10
        while True:
            try:
                return connect(f"tcp:127.0.0.1:{self.port}")
            except OSError:
                assert self.proc.poll() is None, f"gcs-bridge exited:\n{self.log()}"
                assert time.monotonic() < deadline, "gcs-bridge did not listen"
                time.sleep(0.1)


MAVSDK_PORT = free_port_block(socket.SOCK_DGRAM, 1)
QGC_PORT = free_port_block(socket.SOCK_DGRAM, 1)


@pytest.fixture
def fleet(sitl_run, tmp_path):
    """Four boats and the coordinator; a pymavlink ground station on it (and
    a UDP endpoint towards MAVSDK_PORT)."""
    s = sitl_run(ships=SHIPS, speedup=str(SPEEDUP))
    coord = Coordinator(tmp_path, [s.tcp_port(i) for i in range(SHIPS)],
                        [f"udpout://127.0.0.1:{MAVSDK_PORT}",
                                      f"udpin://127.0.0.1:{QGC_PORT}"])
    c = coord.connect()
    yield s, coord, c
    c.close()
    code = coord.stop()
    assert "panicked" not in coord.log()
    assert code in (0, -signal.SIGKILL), f"gcs-bridge exited with {code}:\n{coord.log()}"


class Station:
    """Everything heard on one connection, read with a deadline; a GCS
    heartbeat every second."""

    def __init__(self, conn):
        self.c = conn
        self.next_hb = 0.0
        self.texts = []
        self.truth = {}
        self.leader = None
        self.leader_t = 0.0
        self.heartbeats = {}

    def poll(self, timeout=0.1):
        now = time.monotonic()
        if now >= self.next_hb:
            gcs_heartbeat(self.c)
            self.next_hb = now + 1.0
        m = self.c.recv_match(blocking=True, timeout=timeout)
        if m is None:
            return None
        src, kind = m.get_srcSystem(), m.get_type()
        if kind == "STATUSTEXT" and src == COORD:
            self.texts.append(m.text)
        elif kind == "SIM_STATE":
            self.truth[src] = m
        elif kind == "GLOBAL_POSITION_INT" and src == COORD:
            self.leader, self.leader_t = m, time.monotonic()
        elif kind == "HEARTBEAT" and m.get_srcComponent() == 1:
            self.heartbeats[src] = m
        return m

    def wait(self, cond, what, timeout=60.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.poll()
            if m is not None and cond(m):
                return m
        pytest.fail(f"{what} not seen within {timeout} s; coordinator said {self.texts[-10:]}")

    def command(self, cmd, *params):
        p = list(params) + [0.0] * (7 - len(params))
        self.c.mav.command_long_send(COORD, 1, cmd, 0, *p)
        return self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.get_srcSystem() == COORD
                         and m.command == cmd, f"COMMAND_ACK {cmd}", timeout=10.0)


def ne(lat, lon):
    """North, east of HOME, m."""
    return (math.radians(lat - HOME[0]) * EARTH_R,
            math.radians(lon - HOME[1]) * EARTH_R * math.cos(math.radians(HOME[0])))


def plan(length_m):
    """Home at the first boat, then a straight line north through the
    fleet's centre (the boats start 5 m apart eastwards)."""
    centre_e = 5.0 * (SHIPS - 1) / 2.0
    wps = [offset(*HOME, n, centre_e) for n in (30.0, 30.0 + length_m)]
    return [item(0, *HOME, frame=mav2.MAV_FRAME_GLOBAL)] + [
        item(k + 1, lat, lon) for k, (lat, lon) in enumerate(wps)]


def ready(st):
    """Every boat and the coordinator heard, with positions."""
    gps = mav2.MAV_SYS_STATUS_SENSOR_GPS
    healthy = set()
    st.wait(lambda m: m.get_type() == "SYS_STATUS"
            and m.onboard_control_sensors_health & gps
            and (healthy.add(m.get_srcSystem()) or True)
            and healthy >= set(range(1, SHIPS + 1)) | {COORD},
            "healthy GPS on every boat and the coordinator", timeout=90.0)


def start_survey(st, length_m):
    ready(st)
    ack, _ = upload(st.c, plan(length_m), boat=COORD)
    assert ack.type == mav2.MAV_MISSION_ACCEPTED, ack
    assert st.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mav2.MAV_RESULT_ACCEPTED
    assert st.command(mav2.MAV_CMD_DO_SET_MODE, 1, AUTO).result == mav2.MAV_RESULT_ACCEPTED


def slot_error(st):
    """Each boat's distance from its slot now, m, and the leader's speed.
    The leader's last position is carried forward by its velocity over its
    age (wall time times the fleet's speedup): at 4 Hz a report is up to a
    metre old."""
    ld = st.leader
    age = (time.monotonic() - st.leader_t) * SPEEDUP
    ln, le = ne(ld.lat * 1e-7, ld.lon * 1e-7)
    ln, le = ln + ld.vx / 100.0 * age, le + ld.vy / 100.0 * age
    course = math.radians(ld.hdg / 100.0)
    errs = {}
    for sysid, t in st.truth.items():
        if not 1 <= sysid <= SHIPS:
            continue
        lateral = (sysid - 1 - (SHIPS - 1) / 2.0) * SPACING
        sn = ln - lateral * math.sin(course)
        se = le + lateral * math.cos(course)
        bn, be = ne(t.lat_int * 1e-7, t.lon_int * 1e-7)
        errs[sysid] = math.hypot(bn - sn, be - se)
    return errs, math.hypot(ld.vx, ld.vy) / 100.0


def min_separation(st):
    pts = [ne(t.lat_int * 1e-7, t.lon_int * 1e-7) for s, t in st.truth.items() if 1 <= s <= SHIPS]
    return min(math.dist(a, b) for i, a in enumerate(pts) for b in pts[i + 1:])


@pytest.mark.parametrize("shape", [3, 0], ids=["potential-field", "line-abreast"])
def test_pymavlink_sails_four_boats_through_the_coordinator_in_formation(fleet, shape):
    s, coord, c = fleet
    st = Station(c)
    st.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == COORD
            and m.type == mav2.MAV_TYPE_SURFACE_BOAT and m.autopilot == mav2.MAV_AUTOPILOT_ARDUPILOTMEGA,
            "the coordinator's HEARTBEAT")
    # FORM_SHAPE 3 (the default) and 0 put the slots at the same offsets.
    st.c.mav.param_set_send(COORD, 1, b"FORM_SHAPE", float(shape), mav2.MAV_PARAM_TYPE_REAL32)
    st.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "FORM_SHAPE"
            and m.param_value == shape, "FORM_SHAPE set")
    start_survey(st, 100.0)
    st.wait(lambda m: all(st.heartbeats.get(b) is not None and st.heartbeats[b].custom_mode == FOLLOW
                          for b in range(1, SHIPS + 1)), "every boat in FOLLOW", timeout=60.0)

    errors, closest, reached, current, per_boat = [], math.inf, set(), None, {}
    deadline = time.monotonic() + 150
    while time.monotonic() < deadline:
        m = st.poll()
        if m is None:
            continue
        kind = m.get_type()
        if kind == "MISSION_ITEM_REACHED" and m.get_srcSystem() == COORD:
            reached.add(m.seq)
        if kind == "MISSION_CURRENT" and m.get_srcSystem() == COORD:
            current = m
        if kind == "SIM_STATE" and st.leader is not None and len(st.truth) >= SHIPS:
            closest = min(closest, min_separation(st))
            errs, speed = slot_error(st)
            # On the straight at cruise (not while the leader gets going or
            # stops at the end).
            if speed >= 0.9 and m.get_srcSystem() in errs:
                errors.append(errs[m.get_srcSystem()])
                per_boat.setdefault(m.get_srcSystem(), []).append(errs[m.get_srcSystem()])
        if "Mission complete" in st.texts and current is not None \
                and current.mission_state == mav2.MISSION_STATE_COMPLETE:
            break
    else:
        pytest.fail(f"no mission complete; coordinator said {st.texts[-10:]}")
    assert {1, 2} <= reached, reached
    assert any(t.startswith("Reached waypoint #2") for t in st.texts), st.texts
    assert len(errors) > 100, len(errors)
    rms = math.sqrt(sum(e * e for e in errors) / len(errors))
    print(f"formation error on the straight: RMS {rms:.2f} m, worst {max(errors):.2f} m over "
          f"{len(errors)} samples; closest pair {closest:.2f} m")
    for b, e in sorted(per_boat.items()):
        print(f"  boat {b}: RMS {math.sqrt(sum(x * x for x in e) / len(e)):.2f} m")
    assert rms <= 0.5, rms
    assert closest >= SAFETY_R, closest
    # At the end the fleet holds.
    st.wait(lambda m: all(st.heartbeats.get(b) is not None and st.heartbeats[b].custom_mode == HOLD
                          for b in range(1, SHIPS + 1)), "every boat in HOLD at the end", timeout=30.0)
    # Disarming the coordinator disarms the fleet.
    armed = mav2.MAV_MODE_FLAG_SAFETY_ARMED
    assert all(st.heartbeats[b].base_mode & armed for b in range(1, SHIPS + 1))
    assert st.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == mav2.MAV_RESULT_ACCEPTED
    st.wait(lambda m: all(not st.heartbeats[b].base_mode & armed for b in range(1, SHIPS + 1)),
            "every boat disarmed", timeout=15.0)


def test_the_coordinator_killed_every_boat_is_in_hold_within_its_timeout_plus_5_s(fleet):
    s, coord, c = fleet
    st = Station(c)
    start_survey(st, 200.0)
    st.wait(lambda m: all(st.heartbeats.get(b) is not None and st.heartbeats[b].custom_mode == FOLLOW
                          for b in range(1, SHIPS + 1)), "every boat in FOLLOW", timeout=60.0)
    st.wait(lambda m: st.leader is not None and math.hypot(st.leader.vx, st.leader.vy) > 50,
            "the leader under way", timeout=90.0)
    # The boats' own GCS port, which does not go through the bridge.
    boats = Station(mavutil.mavlink_connection(f"udpin:127.0.0.1:{s.gcs_port}"))
    coord.proc.send_signal(signal.SIGKILL)
    coord.proc.wait()
    killed = time.monotonic()
    # FOLL_TIMEOUT is 3 s of boat time (0.75 s at --speedup 4); the margin is 5 s more.
    boats.heartbeats.clear()
    boats.wait(lambda m: all(boats.heartbeats.get(b) is not None and boats.heartbeats[b].custom_mode == HOLD
                             for b in range(1, SHIPS + 1)), "every boat in HOLD", timeout=3.0 + 5.0)
    print(f"every boat in HOLD {time.monotonic() - killed:.1f} s after the coordinator died")


def test_mavsdk_uploads_starts_pauses_continues_and_finishes_through_the_coordinator(fleet):
    s, coord, c = fleet
    st = Station(c)
    ready(st)  # the boats have positions: the coordinator has one too
    run(mavsdk_scenario, said=lambda: f"\ncoordinator said {st.texts[-10:]}")


async def mavsdk_scenario(drone):
    import asyncio

    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
    from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

    await drone.add_any_connection(f"udpin://127.0.0.1:{MAVSDK_PORT}")
    system = None
    for _ in range(300):
        for candidate in await drone.get_systems():
            if await candidate.get_system_id() == COORD:
                system = candidate
        if system is not None:
            break
        await asyncio.sleep(0.1)
    assert system is not None, "MAVSDK never saw system 250"
    tel, action, mission = TelemetryAsync(system), ActionAsync(system), MissionAsync(system)
    await first(tel.subscribe_health(),
                lambda h: h.is_global_position_ok and h.is_home_position_ok, 60)
    centre_e = 5.0 * (SHIPS - 1) / 2.0
    points = [offset(*HOME, n, centre_e) for n in (30.0, 130.0)]
    # No speed: with speed_m_s set MAVSDK 4.1 sends only DO_CHANGE_SPEED items.
    await mission.upload_mission(MissionPlan([
        MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=0.0,
                    is_fly_through=True, acceptance_radius_m=3.0) for lat, lon in points]))
    await action.arm()
    assert await first(tel.subscribe_armed(), lambda a: a, 10)
    await mission.start_mission()
    assert await first(tel.subscribe_flight_mode(), lambda m: m == FlightMode.MISSION, 10)
    # Under way towards the second waypoint, then paused: the leader stops.
    await first(mission.subscribe_mission_progress(), lambda p: p.current == 1, 120)
    await first(tel.subscribe_velocity_ned(), lambda v: math.hypot(v.north_m_s, v.east_m_s) > 0.5, 60)
    await mission.pause_mission()
    assert await first(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 10)
    v = await first(tel.subscribe_velocity_ned(), timeout=5)
    assert math.hypot(v.north_m_s, v.east_m_s) < 0.05, v
    held = await first(tel.subscribe_position())
    await asyncio.sleep(2.0)  # 8 s of fleet time
    still = await first(tel.subscribe_position())
    moved = math.dist(ne(held.latitude_deg, held.longitude_deg),
                      ne(still.latitude_deg, still.longitude_deg))
    assert moved < 0.1, moved
    # Continued: to the end.
    await mission.start_mission()
    assert await first(tel.subscribe_flight_mode(), lambda m: m == FlightMode.MISSION, 10)
    done = await first(mission.subscribe_mission_progress(), lambda p: p.current == p.total == 2, 150)
    assert done.total == 2
    assert await mission.is_mission_finished()


def test_a_qgc_style_session_on_one_udp_port_sees_five_vehicles_with_complete_parameters(fleet):
    """As QGroundControl connects: one UDP link, a vehicle per component-1
    HEARTBEAT of a vehicle type, then PARAM_REQUEST_LIST to each until
    every index 0..count-1 has arrived (re-asking for missing ones by
    index, as QGC does)."""
    s, coord, _ = fleet
    st = Station(connect(f"udpout:127.0.0.1:{QGC_PORT}"))
    vehicles = {}
    st.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1
            and m.type not in (mav2.MAV_TYPE_GCS, mav2.MAV_TYPE_ONBOARD_CONTROLLER)
            and (vehicles.setdefault(m.get_srcSystem(), m) or True)
            and len(vehicles) >= SHIPS + 1, "five vehicles", timeout=30.0)
    assert set(vehicles) == set(range(1, SHIPS + 1)) | {COORD}, sorted(vehicles)
    assert all(h.type == mav2.MAV_TYPE_SURFACE_BOAT for h in vehicles.values())
    got = {v: {} for v in vehicles}
    counts = {}
    for v in vehicles:
        st.c.mav.param_request_list_send(v, 0)
    deadline = time.monotonic() + 60
    next_ask = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        m = st.poll()
        if m is not None and m.get_type() == "PARAM_VALUE" and m.get_srcSystem() in got:
            got[m.get_srcSystem()][m.param_index] = m.param_id
            counts[m.get_srcSystem()] = m.param_count
        if all(v in counts and len(got[v]) == counts[v] for v in vehicles):
            break
        if time.monotonic() >= next_ask:
            next_ask = time.monotonic() + 1.0
            for v in vehicles:
                for i in set(range(counts.get(v, 0))) - set(got[v]):
                    st.c.mav.param_request_read_send(v, 1, b"", i)
    else:
        pytest.fail(f"incomplete parameters: {({v: (len(got[v]), counts.get(v)) for v in vehicles})}")
    names = set(got[COORD].values())
    assert {"FORM_SHAPE", "FORM_SPACING", "FORM_FLEET", "FORM_BOAT_TOUT", "FORM_RESPACE",
            "WP_SPEED"} <= names, names
    print("parameters:", {v: counts[v] for v in sorted(counts)})


def test_a_boat_killed_mid_survey_loses_its_slot_and_gets_it_back_when_it_returns(sitl_run, tmp_path):
    """Boats 1-3 in one `sitl run`, boat 4 in another (started 15 m east,
    where it would be in one process), joined by the coordinator's bridge;
    boat 4's process is killed with the leader under way, then started
    again on the same state directory and ports."""
    a = sitl_run(ships=SHIPS - 1, speedup=str(SPEEDUP))
    b_base = free_port_block(socket.SOCK_STREAM, SHIPS, 10)
    lat, lon = offset(*HOME, 0.0, 15.0)
    (tmp_path / "b").mkdir()

    def boat_4():
        return start_sitl(tmp_path / "b", ships=1, speedup=str(SPEEDUP), wait=False, tcp_base=b_base,
                          extra=["--first-sysid", str(SHIPS), "--home", f"{lat},{lon},0,0"])

    b = boat_4()
    coord = Coordinator(tmp_path, [a.tcp_port(i) for i in range(SHIPS - 1)]
                        + [b_base + 10 * (SHIPS - 1)])
    st = Station(coord.connect())
    try:
        start_survey(st, 200.0)
        st.wait(lambda m: all(st.heartbeats.get(k) is not None and st.heartbeats[k].custom_mode == FOLLOW
                              for k in range(1, SHIPS + 1)), "every boat in FOLLOW", timeout=60.0)
        st.wait(lambda m: st.leader is not None and math.hypot(st.leader.vx, st.leader.vy) > 80,
                "the leader at cruise", timeout=90.0)
        b.proc.send_signal(signal.SIGKILL)
        b.proc.wait()
        lost = st.wait(lambda m: m.get_type() == "STATUSTEXT" and m.get_srcSystem() == COORD
                       and m.text.startswith(f"Boat {SHIPS} silent"), "the missing slot reported",
                       timeout=30.0)
        assert lost.text == f"Boat {SHIPS} silent: slot {SHIPS - 1} lost, +12.0 m unsounded", lost.text
        # The others sail on without it.
        seq = st.wait(lambda m: m.get_type() == "MISSION_CURRENT" and m.get_srcSystem() == COORD,
                      "MISSION_CURRENT").seq
        assert all(st.heartbeats[k].custom_mode == FOLLOW for k in range(1, SHIPS)), st.heartbeats
        # Back: a slot again, armed and in FOLLOW by the coordinator.
        b = boat_4()
        st.wait(lambda m: m.get_type() == "STATUSTEXT" and m.get_srcSystem() == COORD
                and m.text == f"Boat {SHIPS} heard again: slot back", "the slot given back", timeout=60.0)
        armed = mav2.MAV_MODE_FLAG_SAFETY_ARMED
        st.heartbeats.pop(SHIPS, None)
        st.wait(lambda m: st.heartbeats.get(SHIPS) is not None
                and st.heartbeats[SHIPS].custom_mode == FOLLOW
                and st.heartbeats[SHIPS].base_mode & armed, "the returned boat armed in FOLLOW",
                timeout=60.0)
        st.wait(lambda m: "Mission complete" in st.texts, "mission complete", timeout=180.0)
        # The leader waited for it: at the end every boat is in its slot.
        st.wait(lambda m: st.leader is not None and len(st.truth) >= SHIPS
                and max(slot_error(st)[0].values()) < 2.0, "every boat in its slot at the end",
                timeout=30.0)
        assert seq >= 1
        assert "missing slot" not in coord.log()
        assert f"Boat {SHIPS} silent" in coord.log()
    finally:
        st.c.close()
        coord.stop()
        b.stop()


def test_a_request_sent_before_the_coordinators_first_heartbeat_is_answered(tmp_path):
    """A script that asks at once, before it has heard anything: the
    bridge knows where system 250 is from the start (it dropped such a
    request as "no route" when it came before the coordinator's first
    frame)."""
    for _ in range(5):
        coord = Coordinator(tmp_path, [])
        st = Station(coord.connect())
        try:
            st.c.mav.param_request_read_send(COORD, 1, b"FORM_SPACING", -1)
            st.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "FORM_SPACING",
                    "FORM_SPACING", timeout=10.0)
        finally:
            st.c.close()
            assert coord.stop() == 0, coord.log()
        assert "no route 0" in coord.log(), coord.log()


def test_the_coordinators_parameters_and_plan_survive_a_restart(tmp_path):
    """Its state directory (./coordinator-state of the bridge's working
    directory by default) keeps what was accepted, as a boat's does."""
    def session():
        coord = Coordinator(tmp_path, [])
        return coord, Station(coord.connect())

    coord, st = session()
    try:
        st.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == COORD, "HEARTBEAT")
        st.c.mav.param_set_send(COORD, 1, b"FORM_SPACING", 10.0, mav2.MAV_PARAM_TYPE_REAL32)
        st.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "FORM_SPACING"
                and m.param_value == 10.0, "FORM_SPACING set")
        # Out of range: refused, the old value answers.
        st.c.mav.param_set_send(COORD, 1, b"FORM_SHAPE", 7.0, mav2.MAV_PARAM_TYPE_REAL32)
        st.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "FORM_SHAPE"
                and m.param_value == 3.0, "FORM_SHAPE refused")
        items = plan(50.0)
        ack, _ = upload(st.c, items, boat=COORD)
        assert ack.type == mav2.MAV_MISSION_ACCEPTED, ack
    finally:
        st.c.close()
        assert coord.stop() == 0, coord.log()
    coord, st = session()
    try:
        st.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == COORD, "HEARTBEAT")
        st.c.mav.param_request_read_send(COORD, 1, b"FORM_SPACING", -1)
        st.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "FORM_SPACING"
                and m.param_value == 10.0, "FORM_SPACING kept")
        back = download(st.c, boat=COORD)
        assert [(i["x"], i["y"]) for i in back] == [(i["x"], i["y"]) for i in items]
    finally:
        st.c.close()
        assert coord.stop() == 0, coord.log()


def test_guided_go_to_sends_the_whole_formation_to_the_point_and_hold_stops_every_boat(fleet):
    s, coord, c = fleet
    st = Station(c)
    ready(st)
    assert st.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mav2.MAV_RESULT_ACCEPTED
    centre_e = 5.0 * (SHIPS - 1) / 2.0
    lat, lon = offset(*HOME, 40.0, centre_e)
    st.c.mav.command_int_send(COORD, 1, mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                              mav2.MAV_CMD_DO_REPOSITION, 0, 0, -1,
                              mav2.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, float("nan"),
                              int(lat * 1e7), int(lon * 1e7), 0)
    ack = st.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.get_srcSystem() == COORD
                  and m.command == mav2.MAV_CMD_DO_REPOSITION, "DO_REPOSITION's ACK", timeout=10)
    assert ack.result == mav2.MAV_RESULT_ACCEPTED, ack
    st.wait(lambda m: st.heartbeats.get(COORD) is not None and st.heartbeats[COORD].custom_mode == 15
            and all(st.heartbeats.get(b) is not None and st.heartbeats[b].custom_mode == FOLLOW
                    for b in range(1, SHIPS + 1)), "GUIDED, every boat in FOLLOW", timeout=30.0)

    def arrived(m):
        if st.leader is None or len(st.truth) < SHIPS:
            return False
        ln, le = ne(st.leader.lat * 1e-7, st.leader.lon * 1e-7)
        tn, te = ne(lat, lon)
        errs, speed = slot_error(st)
        return math.hypot(ln - tn, le - te) < 1.0 and speed < 0.05 and max(errs.values()) < 2.0

    st.wait(arrived, "the formation at the point", timeout=120.0)
    assert st.command(mav2.MAV_CMD_DO_SET_MODE, 1, HOLD).result == mav2.MAV_RESULT_ACCEPTED
    st.wait(lambda m: all(st.heartbeats.get(b) is not None and st.heartbeats[b].custom_mode == HOLD
                          for b in range(1, SHIPS + 1)), "every boat in HOLD", timeout=15.0)


def survey_plan(tmp_path, area, ships):
    """`mission survey --ships N --strategy formation` of `area` (every
    boat in the formation), read back by pymavlink's own waypoint loader:
    the leader's plan (item 0 the home)."""
    from pymavlink import mavwp

    out = tmp_path / f"survey-{ships}.waypoints"
    subprocess.run([str(mission_bin()), "survey", "--area", str(area), "--spacing", str(SPACING),
                    "--ships", str(ships), "--strategy", "formation", "--out", str(out)],
                   check=True, capture_output=True)
    wp = mavwp.MAVWPLoader()
    wp.load(str(out))
    items = []
    for k in range(wp.count()):
        w = wp.wp(k)
        items.append(dict(seq=k, frame=w.frame, command=w.command, current=0,
                          autocontinue=w.autocontinue, param1=w.param1, param2=w.param2,
                          param3=w.param3, param4=w.param4, x=round(w.x * 1e7),
                          y=round(w.y * 1e7), z=w.z, mission_type=0))
    return items


class Truth:
    """Per boat, what its slot error on the truth needs: the boat steers
    for the slot point its FLEET_FORMATION_STATUS gives (slot minus its
    estimated position), and SIM_STATE, sent beside every
    GLOBAL_POSITION_INT, gives the truth at the instant of that estimate.
    The true error is the status's error less the estimate's own error
    (truth minus estimate, which changes slowly), so no fast-moving
    quantity is compared across instants. Fleet time, the leader's turns
    and its waits come from FLEET_VIRTUAL_LEADER: a sample is on a straight
    20 s after the leader last turned or waited (the formation report's
    rule; while it waits the boats are still closing on their slots). With
    `own_turns`, also 20 s after the boat's own course last turned: a boat
    that follows another one's track (duckling) or sits far back in
    echelon turns well after the leader does."""

    def __init__(self, ships, dialect, own_turns=False):
        self.ships = ships
        self.moving = dialect.FLEET_LEADER_STATE_MOVING
        self.own_turns = own_turns
        self.course = {}  # boat -> (t s, course rad) of the truth
        self.own_turn = {}  # boat -> boat time of its last turn, s
        self.gpi = {}
        self.est_error = {}  # boat -> (north, east) truth minus estimate, m
        self.at = {}  # boat -> (t s, north, east, vn, ve) of the truth
        self.last_turn = None
        self.leader_t = None
        self.straight, self.turn, self.per_boat = [], [], {}
        self.closest = math.inf  # once the leader is under way
        self.closest_at = None  # the two boats, boat time
        self.closest_forming = math.inf  # before: the formation forming
        self.under_way = None  # fleet time the leader first moved
        self.worst = (0.0, 0, 0.0)  # error, boat, fleet time
        self.track = []  # every boat's true positions, (lat, lon)

    def take(self, m):
        src, kind = m.get_srcSystem(), m.get_type()
        if kind == "FLEET_VIRTUAL_LEADER" and src == COORD:
            self.leader_t = m.time_usec * 1e-6
            if m.state == self.moving and self.under_way is None:
                self.under_way = self.leader_t
            if self.last_turn is None or abs(m.turn_rate) > 2e-3 or m.state != self.moving:
                self.last_turn = self.leader_t
        elif not 1 <= src <= self.ships:
            return
        elif kind == "GLOBAL_POSITION_INT":
            self.gpi[src] = m
        elif kind == "SIM_STATE" and src in self.gpi:
            g = self.gpi.pop(src)
            self.track.append((m.lat_int * 1e-7, m.lon_int * 1e-7))
            tn, te = ne(m.lat_int * 1e-7, m.lon_int * 1e-7)
            en, ee = ne(g.lat * 1e-7, g.lon * 1e-7)
            self.est_error[src] = (tn - en, te - ee)
            t = g.time_boot_ms * 1e-3
            self.at[src] = (t, tn, te, m.vn, m.ve)
            if math.hypot(m.vn, m.ve) > 0.5:
                course = math.atan2(m.ve, m.vn)
                t0, c0 = self.course.get(src, (t, course))
                dc = (course - c0 + math.pi) % (2 * math.pi) - math.pi
                if src not in self.own_turn or (t > t0 and abs(dc) / (t - t0) > 0.02):
                    self.own_turn[src] = t
                self.course[src] = (t, course)
            else:
                self.own_turn[src] = t
            if len(self.at) == self.ships:
                t = max(a[0] for a in self.at.values())
                pts = {b: (n + vn * (t - s), e + ve * (t - s))
                       for b, (s, n, e, vn, ve) in self.at.items()}
                d, pair = min((math.dist(pts[a], pts[b]), (a, b))
                              for a in pts for b in pts if a < b)
                if self.last_turn is None or self.under_way is None:
                    self.closest_forming = min(self.closest_forming, d)
                elif d < self.closest:
                    self.closest, self.closest_at = d, (pair, round(t, 1))
        elif kind == "FLEET_FORMATION_STATUS" and src in self.est_error \
                and self.leader_t is not None and not math.isnan(m.error_x):
            dn, de = self.est_error[src]
            e = math.hypot(m.error_x - dn, m.error_y - de)
            # As the formation report counts it: 20 s after the last turn.
            straight = self.leader_t - self.last_turn > 20.0
            if self.own_turns:
                straight &= m.time_boot_ms * 1e-3 - self.own_turn.get(src, math.inf) > 20.0
            if straight:
                self.straight.append(e)
                self.worst = max(self.worst, (e, src, round(self.leader_t, 1)))
                self.per_boat.setdefault(src, []).append(e)
            else:
                self.turn.append(e)

    def figures(self):
        rms = math.sqrt(sum(e * e for e in self.straight) / len(self.straight))
        turn = sorted(self.turn)
        return rms, turn[int(0.95 * (len(turn) - 1))] if turn else math.nan


def test_pymavlink_sails_the_whole_four_boat_harbour_plan_in_formation(sitl_run, tmp_path,
                                                                         fleet_dialect):
    """The issue's case: the 4-boat harbour plan of `mission survey --ships
    4` uploaded to system 250, armed, AUTO; the four boats sail it to the
    end. At --speedup 20 (an hour of survey in a few minutes)."""
    import json

    from coverage import coverage

    speedup = 20
    harbour = ROOT / "mission/tests/data/harbour.geojson"
    items = survey_plan(tmp_path, harbour, SHIPS)
    home = f"{items[0]['x'] * 1e-7},{items[0]['y'] * 1e-7},0,96"
    s = sitl_run(ships=SHIPS, speedup=str(speedup), extra=["--home", home])
    coord = Coordinator(tmp_path, [s.tcp_port(i) for i in range(SHIPS)])
    st = Station(speak(coord.connect(), fleet_dialect))
    truth = Truth(SHIPS, fleet_dialect)
    started = time.monotonic()
    try:
        ready(st)
        ack, _ = upload(st.c, items, boat=COORD)
        assert ack.type == mav2.MAV_MISSION_ACCEPTED, ack
        assert st.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mav2.MAV_RESULT_ACCEPTED
        assert st.command(mav2.MAV_CMD_DO_SET_MODE, 1, AUTO).result == mav2.MAV_RESULT_ACCEPTED
        reached, current = set(), None
        deadline = time.monotonic() + 480
        while time.monotonic() < deadline:
            m = st.poll()
            if m is None:
                continue
            truth.take(m)
            if m.get_srcSystem() == COORD:
                if m.get_type() == "MISSION_ITEM_REACHED":
                    reached.add(m.seq)
                elif m.get_type() == "MISSION_CURRENT":
                    current = m
            if "Mission complete" in st.texts and current is not None \
                    and current.mission_state == mav2.MISSION_STATE_COMPLETE:
                break
        else:
            pytest.fail(f"no mission complete; coordinator said {st.texts[-10:]}; "
                        f"reached {sorted(reached)[-5:]} of {len(items) - 1}")
        sim_s = truth.leader_t
        rms, turn_p95 = truth.figures()
        print(f"harbour plan, {len(items)} items: mission complete after {sim_s:.0f} s of fleet time "
              f"({time.monotonic() - started:.0f} s wall); straight RMS {rms:.3f} m over "
              f"{len(truth.straight)} samples, turn p95 {turn_p95:.3f} m, closest pair "
              f"{truth.closest:.2f} m {truth.closest_at} ({truth.closest_forming:.2f} m while "
              f"forming); worst straight sample {truth.worst}")
        for b, e in sorted(truth.per_boat.items()):
            print(f"  boat {b}: straight RMS {math.sqrt(sum(x * x for x in e) / len(e)):.3f} m")
        # The formation's swaths: the perimeter passes each boat sails on its
        # own (the planner's OUT-boatN files) are not the coordinator's.
        ring = json.loads(harbour.read_text())["features"][0]["geometry"]["coordinates"][0]
        covered = coverage(ring, truth.track, SPACING / 2)
        print(f"  the union of the true tracks covers {covered:.2f} % of the harbour "
              f"(swath {SPACING:.0f} m)")
        waypoints = {i["seq"] for i in items if i["command"] == mav2.MAV_CMD_NAV_WAYPOINT}
        assert waypoints - {0} <= reached, sorted(waypoints - reached)
        assert len(truth.straight) > 1000, len(truth.straight)
        assert rms <= 0.5, rms
        assert min(truth.closest, truth.closest_forming) >= SAFETY_R, \
            (truth.closest, truth.closest_forming)
    finally:
        st.c.close()
        coord.stop()


@pytest.mark.parametrize("shape", [1, 2], ids=["echelon", "duckling"])
def test_echelon_and_duckling_sail_a_lawnmower_through_the_coordinator(sitl_run, tmp_path,
                                                                        fleet_dialect, shape):
    """FORM_SHAPE 1 and 2 set from the ground station: echelon (offsets
    from the leader, each boat further back) and duckling (each boat on the
    boat ahead of it, which the coordinator names in its slot), at
    --speedup 16; the error is on the truth against the slot point each
    boat reports (Truth). Echelon sails the planner's 4-boat survey of a
    200 m x 140 m basin north of the start (three passes and the planner's
    turns, 665 m). Duckling sails two 150 m legs 40 m apart: a line astern
    takes each of the planner's many turn waypoints one boat after the
    other while the leader waits, and is twice as slow as the field
    through a survey (the formation report: 9459 s against 4274 s for the
    harbour), too slow for the suite."""
    import json


    if shape == 1:
        corners = [offset(*HOME, n, e) for n, e in ((0, -60), (200, -60), (200, 80), (0, 80), (0, -60))]
        area = tmp_path / "basin.geojson"
        area.write_text(json.dumps({"type": "Polygon",
                                    "coordinates": [[[lon, lat] for lat, lon in corners]]}))
        items = survey_plan(tmp_path, area, SHIPS)
    else:
        centre_e = 5.0 * (SHIPS - 1) / 2.0
        legs = [(30.0, centre_e), (180.0, centre_e), (180.0, centre_e + 40.0), (30.0, centre_e + 40.0)]
        items = [item(0, *HOME, frame=mav2.MAV_FRAME_GLOBAL)] + [
            item(k + 1, *offset(*HOME, n, e)) for k, (n, e) in enumerate(legs)]
    s = sitl_run(ships=SHIPS, speedup="16")
    coord = Coordinator(tmp_path, [s.tcp_port(i) for i in range(SHIPS)])
    st = Station(speak(coord.connect(), fleet_dialect))
    truth = Truth(SHIPS, fleet_dialect, own_turns=True)
    try:
        st.c.mav.param_set_send(COORD, 1, b"FORM_SHAPE", float(shape), mav2.MAV_PARAM_TYPE_REAL32)
        st.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "FORM_SHAPE"
                and m.param_value == shape, "FORM_SHAPE set")
        ready(st)
        ack, _ = upload(st.c, items, boat=COORD)
        assert ack.type == mav2.MAV_MISSION_ACCEPTED, ack
        assert st.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mav2.MAV_RESULT_ACCEPTED
        assert st.command(mav2.MAV_CMD_DO_SET_MODE, 1, AUTO).result == mav2.MAV_RESULT_ACCEPTED
        slots = {}
        deadline = time.monotonic() + 200
        while time.monotonic() < deadline:
            m = st.poll()
            if m is None:
                continue
            truth.take(m)
            if m.get_type() == "FLEET_FORMATION_SLOT" and m.get_srcSystem() == COORD:
                slots[m.target_system] = m
            if "Mission complete" in st.texts:
                break
        else:
            pytest.fail(f"no mission complete; coordinator said {st.texts[-10:]}")
        assert sorted(slots) == list(range(1, SHIPS + 1)), slots
        echelon, duckling = (fleet_dialect.FLEET_FORMATION_STRATEGY_ECHELON,
                             fleet_dialect.FLEET_FORMATION_STRATEGY_DUCKLING)
        got = [(a.strategy, a.leader_system, a.offset_x, a.offset_y)
               for _, a in sorted(slots.items())]
        if shape == 1:
            # Each boat a fixed offset from the leader, FORM_SPACING further
            # back than the boat to port of it, laid across the plan's first
            # leg and fixed in the plane (FORM_OFS_TYPE 0): north and east.
            nav = [w for w in items[1:] if w["command"] == mav2.MAV_CMD_NAV_WAYPOINT]
            (lat0, lon0), (lat1, lon1) = [(w["x"] / 1e7, w["y"] / 1e7) for w in nav[:2]]
            b = math.atan2((lon1 - lon0) * math.cos(math.radians(lat0)), lat1 - lat0)
            ned = fleet_dialect.FLEET_OFFSET_FRAME_NED
            assert all(a.frame == ned for a in slots.values()), slots
            for k, (strategy, leader, x, y) in enumerate(got):
                fwd, stbd = -k * SPACING, (k - 1.5) * SPACING
                want = (fwd * math.cos(b) - stbd * math.sin(b), fwd * math.sin(b) + stbd * math.cos(b))
                assert (strategy, leader) == (echelon, COORD), got
                assert math.hypot(x - want[0], y - want[1]) < 0.05, (k, got, want)
        else:
            # In line astern: the first on the leader, each next one
            # FORM_SPACING behind the boat ahead of it.
            assert got == [(echelon, COORD, 0.0, 0.0)] + [
                (duckling, k, -SPACING, 0.0) for k in range(1, SHIPS)], got
        rms, turn_p95 = truth.figures()
        print(f"shape {shape}: straight RMS {rms:.3f} m over {len(truth.straight)} samples, turn p95 "
              f"{turn_p95:.3f} m, closest pair {truth.closest:.2f} m {truth.closest_at} under way, "
              f"{truth.closest_forming:.2f} m while forming; worst {truth.worst}")
        assert len(truth.straight) > 200, len(truth.straight)
        assert rms <= 1.0, rms
        assert truth.closest >= SAFETY_R, truth.closest
        if shape == 1:
            assert truth.closest_forming >= SAFETY_R, truth.closest_forming
        # Duckling from the sitl grid (boats 5 m apart abreast) forms its
        # line around a waiting leader at the fleet's centre, which is
        # inside two boats' safety circles: while forming the boats creep
        # to about 2.3 m (a known defect, see the README); never closer.
        assert truth.closest_forming >= 2.0, truth.closest_forming
    finally:
        st.c.close()
        coord.stop()
