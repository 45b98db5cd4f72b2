"""Gap re-sailing over the wire: `sitl run --ships 2` and `gcs-bridge
--coordinator 250` as separate processes, pymavlink as the ground station.

The station uploads a small basin to the coordinator as its geofence (an
inclusion polygon, MISSION_TYPE_FENCE, as QGroundControl does) and a
lawnmower of it for the 2-boat formation (two lines, four swaths side
by side) as its mission, and
starts it. On the formation's first line boat 2's echosounder is failed
(SIM_SONAR_FAIL 1) for 60 s of sim time: a strip of its swath goes
unsounded. After the plan the coordinator finds the gaps in the coverage
it built from the WATER_DEPTH it heard, sends a boat to each with a plan
of its own (the boat tells "Mission received"), and says the survey is
complete only when it is; `mission report` over the boats' tlogs then
rebuilds at least 99.9 % coverage.
"""
import json
import math
import socket
import subprocess
import time

import pytest

from support.binaries import bridge_bin, mission_bin
from support.dialect import mav2
from support.gcs import Texts, connect, gcs_heartbeat
from support.mission import FENCE, HOME, item, offset, upload
from support.procs import Process, free_port_block

pytestmark = pytest.mark.timeout(240)

COORD = 250
SHIPS = 2
SPEEDUP = 20
SWATH = 8.0
FAILED_BOAT = 2
FAIL_S = 60.0
AUTO = 10
# The basin, m north and east of the boats' start: 48 m by 32 m.
CORNERS = [(15.0, -10.0), (63.0, -10.0), (63.0, 22.0), (15.0, 22.0)]


class Coordinator(Process):
    def __init__(self, tmp_path, boat_ports):
        self.port = free_port_block(socket.SOCK_STREAM, 1)
        endpoints = [f"tcpout://127.0.0.1:{p}" for p in boat_ports]
        super().__init__([bridge_bin(), "--coordinator", str(COORD), "--stats-every", "0",
                          *endpoints, f"tcpin://127.0.0.1:{self.port}"],
                         tmp_path / "bridge.log", cwd=tmp_path)

    def connect(self):
        deadline = time.monotonic() + 10
        while True:
            try:
                return connect(f"tcp:127.0.0.1:{self.port}")
            except OSError:
                assert self.proc.poll() is None, f"gcs-bridge exited:\n{self.log()}"
                assert time.monotonic() < deadline, "gcs-bridge did not listen"
                time.sleep(0.1)


class Station:
    """Everything heard through the bridge, with a GCS heartbeat a second."""

    def __init__(self, conn):
        self.c = conn
        self.next_hb = 0.0
        self.parts = Texts()
        self.texts = []  # (source system, text)
        self.boat_t = {}  # system -> its time_boot, s
        self.current = None  # the coordinator's last MISSION_CURRENT

    def poll(self):
        now = time.monotonic()
        if now >= self.next_hb:
            gcs_heartbeat(self.c)
            self.next_hb = now + 1.0
        m = self.c.recv_match(blocking=True, timeout=0.1)
        if m is None:
            return None
        src, kind = m.get_srcSystem(), m.get_type()
        if kind == "STATUSTEXT":
            t = self.parts.feed(m)
            if t is not None:
                self.texts.append((src, t[1]))
        elif kind in ("GLOBAL_POSITION_INT", "SYSTEM_TIME"):
            self.boat_t[src] = m.time_boot_ms / 1000.0
        elif kind == "MISSION_CURRENT" and src == COORD:
            self.current = m
        return m

    def said(self, src, part):
        return [t for s, t in self.texts if s == src and part in t]

    def wait(self, cond, what, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.poll()
            if cond(m):
                return m
        pytest.fail(f"{what} not seen within {timeout} s; coordinator said "
                    f"{[t for s, t in self.texts if s == COORD][-12:]}")

    def command(self, target, cmd, *params):
        p = list(params) + [0.0] * (7 - len(params))
        self.c.mav.command_long_send(target, 1, cmd, 0, *p)
        return self.wait(lambda m: m is not None and m.get_type() == "COMMAND_ACK"
                         and m.get_srcSystem() == target and m.command == cmd,
                         f"COMMAND_ACK {cmd} from {target}", 10.0)

    def fence_the_coordinator(self, fence):
        """Waits for a healthy GPS on both boats and the coordinator, then
        uploads `fence` to the coordinator as its geofence."""
        gps = mav2.MAV_SYS_STATUS_SENSOR_GPS
        healthy = set()
        self.wait(lambda m: m is not None and m.get_type() == "SYS_STATUS"
                  and m.onboard_control_sensors_health & gps
                  and (healthy.add(m.get_srcSystem()) or True)
                  and healthy >= {1, 2, COORD}, "healthy GPS on both boats and the coordinator", 60)
        ack, _ = upload(self.c, fence, mission_type=FENCE, boat=COORD)
        assert ack.type == mav2.MAV_MISSION_ACCEPTED, ack

    def param_set(self, target, name, value):
        self.c.mav.param_set_send(target, 1, name.encode(), float(value),
                                  mav2.MAV_PARAM_TYPE_REAL32)
        return self.wait(lambda m: m is not None and m.get_type() == "PARAM_VALUE"
                         and m.get_srcSystem() == target and m.param_id == name
                         and m.param_value == value, f"{name} {value} on {target}", 10.0)


def area_files(tmp_path):
    """The basin as GeoJSON (for `mission`) and as fence items."""
    ring = [offset(*HOME, n, e) for n, e in CORNERS]
    path = tmp_path / "basin.geojson"
    path.write_text(json.dumps({"type": "Feature", "properties": {}, "geometry": {
        "type": "Polygon", "coordinates": [[[lon, lat] for lat, lon in ring + ring[:1]]]}}))
    fence = [item(k, lat, lon, command=mav2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                  frame=mav2.MAV_FRAME_GLOBAL, params=(float(len(ring)), 0.0, 0.0, 0.0),
                  mission_type=FENCE)
             for k, (lat, lon) in enumerate(ring)]
    return path, fence


def tlog_report(tmp_path, area, s):
    """`mission report` over the boats' tlogs: its metrics."""
    out = tmp_path / "report"
    logs = [s.tlog(b) for b in range(1, SHIPS + 1)]
    p = subprocess.run([str(mission_bin()), "report", "--area", str(area), "--swath", str(SWATH),
                        *map(str, logs), "--out", str(out)], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    return json.loads((out / "metrics.json").read_text())


def lawnmower():
    """The leader's plan: home, then two lines north-south through the
    basin a formation's width (two swaths) apart, from 5 m beyond its south
    edge to 5 m beyond its north edge and back: with the boats a swath
    either side of the leader, four swaths side by side across it."""
    (s0, w0), (n1, _) = CORNERS[0], CORNERS[2]
    e1 = w0 + SWATH
    e2 = e1 + 2 * SWATH
    wps = [(s0 - 5, e1), (n1 + 5, e1), (n1 + 5, e2), (s0 - 5, e2)]
    return [item(0, *HOME, frame=mav2.MAV_FRAME_GLOBAL)] + [
        item(k + 1, *offset(*HOME, n, e)) for k, (n, e) in enumerate(wps)]


def test_the_coordinator_re_sails_what_a_failed_echosounder_missed(sitl_run, tmp_path):
    started = time.monotonic()
    area, fence = area_files(tmp_path)
    plan = lawnmower()
    s = sitl_run(ships=SHIPS, speedup=str(SPEEDUP))
    coord = Coordinator(tmp_path, [s.tcp_port(i) for i in range(SHIPS)])
    st = Station(coord.connect())
    try:
        st.fence_the_coordinator(fence)
        ack, _ = upload(st.c, plan, boat=COORD)
        assert ack.type == mav2.MAV_MISSION_ACCEPTED, ack
        ok = mav2.MAV_RESULT_ACCEPTED
        assert st.command(COORD, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ok
        assert st.command(COORD, mav2.MAV_CMD_DO_SET_MODE, 1, AUTO).result == ok
        # At the end of the first line (item 2): boat 2's echosounder fails
        # for the leg across and most of the second line, which no other
        # line sounds again.
        st.wait(lambda m: st.said(COORD, "Reached waypoint #2"), "the first line", 120)
        st.param_set(FAILED_BOAT, "SIM_SONAR_FAIL", 1)
        failed_at = st.boat_t[FAILED_BOAT]
        st.wait(lambda m: st.boat_t[FAILED_BOAT] >= failed_at + FAIL_S, "60 s of sim time", 60)
        st.param_set(FAILED_BOAT, "SIM_SONAR_FAIL", 0)
        print(f"echosounder of boat {FAILED_BOAT} failed from {failed_at:.1f} s to "
              f"{st.boat_t[FAILED_BOAT]:.1f} s of its time; the coordinator had said "
              f"{[t for x, t in st.texts if x == COORD][-3:]}")
        assert not st.said(COORD, "Mission complete"), "the plan ended before the sonar came back"
        st.wait(lambda m: st.said(COORD, "survey complete"), "the survey complete", 150)
        finished_t = st.boat_t[FAILED_BOAT]
        said = [t for src, t in st.texts if src == COORD]
        print("coordinator:", *said[said.index("Mission complete"):], sep="\n  ")
        gaps = [t for t in said if " gaps, boat " in t and " to gap at " in t]
        assert gaps, said
        assert said.index("Mission complete") < said.index(gaps[0])
        # Every boat sent to a gap got the plan (the boat says so) after it.
        sent = {int(t.split(" gaps, boat ")[1].split()[0]) for t in gaps}
        for b in sent:
            assert st.said(b, "ission received"), (b, [t for x, t in st.texts if x == b])
        done = [t for t in said if "survey complete" in t][-1]
        live = float(done.split("Coverage ")[1].split(" %")[0])
        assert live >= 99.9, done
        assert "unreachable" not in " ".join(said), said
        # Its mission state shows the survey finished.
        st.wait(lambda m: st.current is not None
                and st.current.mission_state == mav2.MISSION_STATE_COMPLETE,
                "MISSION_CURRENT complete", 10)
    finally:
        st.c.close()
        coord.stop()
        s.stop()
    m = tlog_report(tmp_path, area, s)
    print(f"re-sailed by boats {sorted(sent)}; survey complete at {finished_t:.0f} s of sim time "
          f"({time.monotonic() - started:.0f} s wall); live coverage {live:.2f} %, "
          f"the tlogs' report {m['coverage_percent']:.2f} %")
    assert m["coverage_percent"] >= 99.9, m["coverage_percent"]
    assert math.isfinite(live)


def own_line(east):
    """A boat's own plan: home, then one line north through the basin at
    `east` m, from 4 m inside its south edge to 4 m inside its north edge."""
    (s0, _), (n1, _) = CORNERS[0], CORNERS[2]
    wps = [(s0 + 4, east), (n1 - 4, east)]
    return [item(0, *HOME, frame=mav2.MAV_FRAME_GLOBAL)] + [
        item(k + 1, *offset(*HOME, n, e)) for k, (n, e) in enumerate(wps)]


def test_with_no_plan_of_its_own_the_coordinator_re_sails_what_the_boats_left(sitl_run, tmp_path):
    """A split, as a station sails one: each boat gets a plan of its own
    (one line each: the west half of the basin), the coordinator only the
    basin as its fence. Once both are done, the station arms the
    coordinator and puts it in AUTO: with no plan of its own it says so and
    sends the boats (none of them in a formation) to the east half."""
    started = time.monotonic()
    area, fence = area_files(tmp_path)
    w0 = CORNERS[0][1]
    lines = {1: own_line(w0 + SWATH / 2), 2: own_line(w0 + 1.5 * SWATH)}
    s = sitl_run(ships=SHIPS, speedup=str(SPEEDUP))
    coord = Coordinator(tmp_path, [s.tcp_port(i) for i in range(SHIPS)])
    st = Station(coord.connect())
    ok = mav2.MAV_RESULT_ACCEPTED
    try:
        st.fence_the_coordinator(fence)
        for b, plan in lines.items():
            ack, _ = upload(st.c, plan, boat=b)
            assert ack.type == mav2.MAV_MISSION_ACCEPTED, (b, ack)
            assert st.command(b, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ok
            assert st.command(b, mav2.MAV_CMD_DO_SET_MODE, 1, AUTO).result == ok
        st.wait(lambda m: all(st.said(b, "Mission complete") for b in lines),
                "both boats done with their own lines", 120)
        assert not st.said(COORD, "gap"), "nothing re-sailed before the coordinator is asked"
        assert st.command(COORD, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ok
        assert st.command(COORD, mav2.MAV_CMD_DO_SET_MODE, 1, AUTO).result == ok
        st.wait(lambda m: st.said(COORD, "AUTO: no plan of its own"), "the coordinator's word", 10)
        st.wait(lambda m: st.said(COORD, "survey complete"), "the survey complete", 150)
        said = [t for src, t in st.texts if src == COORD]
        print("coordinator:", *said, sep="\n  ")
        gaps = [t for t in said if " gaps, boat " in t and " to gap at " in t]
        assert gaps, said
        sent = {int(t.split(" gaps, boat ")[1].split()[0]) for t in gaps}
        for b in sent:
            # The re-sail plan after the boat's own one.
            assert len(st.said(b, "ission received")) >= 2, (b, [t for x, t in st.texts if x == b])
        done = [t for t in said if "survey complete" in t][-1]
        live = float(done.split("Coverage ")[1].split(" %")[0])
        assert live >= 99.9, done
    finally:
        st.c.close()
        coord.stop()
        s.stop()
    m = tlog_report(tmp_path, area, s)
    print(f"re-sailed by boats {sorted(sent)} ({time.monotonic() - started:.0f} s wall); live "
          f"coverage {live:.2f} %, the tlogs' report {m['coverage_percent']:.2f} %")
    assert m["coverage_percent"] >= 99.9, m["coverage_percent"]
