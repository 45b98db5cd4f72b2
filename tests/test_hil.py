"""Hardware in the loop: `sitl hil` and the real `autopilot` binary as two
processes over pseudo-terminals, as the autopilot would sail on the water.

The simulator is the boat's hardware: a GNSS receiver speaking NMEA 0183
at 5 Hz, an echosounder (DPT, DBT), and the LLI board (HIGHRES_IMU,
BATTERY_STATUS out; FLEET_LLI_PROPELLERS in), each on a pty whose slave is
linked in a directory of the test's. The `autopilot` binary reads them
through its `boat.toml` and talks to pymavlink over UDP. The simulator
sends its truth (SIM_STATE) to a port of the test's, so the figures are
the vessel's true track, not the autopilot's own belief.

Both run on the host's clock (real time): these tests sail for minutes.
"""
import math
import socket
import threading
import time
from pathlib import Path

import pytest

from support.binaries import autopilot_bin, sitl_bin
from support.dialect import mav2, mavutil
from support.gcs import (BOAT, Texts, command, gcs_heartbeat, param_read, wait_for, wait_heartbeat,
                         wait_position_ok)
from support.mission import HOME, item, offset, upload
from support.procs import Process, free_port_block

pytestmark = pytest.mark.timeout(600)

HOLD, AUTO = 4, 10
# sitl's GPS model: each solution's sentences leave 0.1 s after its time of
# validity (the boat's config says so, as it would from a datasheet).
GPS_LATENCY_MS = 100
EARTH_R = 6_371_000.0
# The mission: north, then east, then back south (metres from home).
CORNERS = [(0.0, 0.0), (40.0, 0.0), (40.0, 25.0), (0.0, 25.0)]


def ne(lat, lon):
    """North, east of HOME, m."""
    return (math.radians(lat - HOME[0]) * EARTH_R,
            math.radians(lon - HOME[1]) * EARTH_R * math.cos(math.radians(HOME[0])))


class Tap(threading.Thread):
    """Every SIM_STATE the simulator sends, with its arrival time."""

    def __init__(self, port):
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=250)
        self.samples = []  # (monotonic s, north m, east m)
        self.lock = threading.Lock()
        self.stop = False
        self.start()

    def run(self):
        while not self.stop:
            m = self.conn.recv_match(type="SIM_STATE", blocking=True, timeout=0.2)
            if m is not None:
                n, e = ne(m.lat_int * 1e-7, m.lon_int * 1e-7)
                with self.lock:
                    self.samples.append((time.monotonic(), n, e))

    def between(self, t0, t1):
        with self.lock:
            return [s for s in self.samples if t0 <= s[0] <= t1]

    def at(self, t):
        """The truth at time `t`, interpolated; None outside the samples."""
        with self.lock:
            s = self.samples
            for a, b in zip(s, s[1:]):
                if a[0] <= t <= b[0]:
                    w = (t - a[0]) / max(b[0] - a[0], 1e-9)
                    return (a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2]))
        return None

    def close(self):
        self.stop = True
        self.join()
        self.conn.close()


class Hil:
    """`sitl hil` and `autopilot --config boat.toml` on its ptys."""

    def __init__(self, tmp: Path, extra=()):
        # Its own directory: a `sitl run` of the same test keeps its state in tmp/state.
        tmp = tmp / "hil"
        tmp.mkdir()
        self.tmp = tmp
        truth_port = free_port_block(socket.SOCK_DGRAM, 1)
        gcs_port = free_port_block(socket.SOCK_DGRAM, 1)
        self.tap = Tap(truth_port)
        self.gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255)
        ptys = tmp / "ptys"
        self.launched = time.monotonic()
        self.sim = Process([sitl_bin(), "hil", "--ptys", ptys, "--sysid", BOAT,
                            "--truth", f"127.0.0.1:{truth_port}", *extra], tmp / "sitl-hil.log")
        deadline = time.monotonic() + 20
        while not all((ptys / p).exists() for p in ("gps", "echosounder", "lli")):
            assert self.sim.alive(), self.sim.log()
            assert time.monotonic() < deadline, "sitl hil made no ptys in 20 s"
            time.sleep(0.05)
        self.gps_path = ptys / "gps"
        cfg = tmp / "boat.toml"
        cfg.write_text(f"""
[boat]
system_id = {BOAT}
state_dir = "state"

[gps]
port = "{ptys / 'gps'}"
baud = 115200
latency_ms = {GPS_LATENCY_MS}

[echosounder]
port = "{ptys / 'echosounder'}"
baud = 4800

[lli]
port = "{ptys / 'lli'}"
baud = 115200

[[link]]
url = "udpout://127.0.0.1:{gcs_port}"
""")
        self.closed = False
        self.ap = Process([autopilot_bin(), "--config", cfg], tmp / "autopilot.log")

    def close(self):
        if self.closed:
            return
        self.closed = True
        for p in (self.ap, self.sim):
            p.stop(timeout=15)
        self.gcs.close()
        self.tap.close()
        for p in (self.ap, self.sim):
            print(f"--- {p.log_path.name}\n{p.log()[-3000:]}")


@pytest.fixture
def hil(tmp_path):
    made = []

    def start(extra=()):
        h = Hil(tmp_path, extra)
        made.append(h)
        return h

    yield start
    for h in made:
        h.close()


def mission_items():
    return [item(i, *offset(*HOME, n, e), current=int(i == 0)) for i, (n, e) in enumerate(CORNERS)]


class Log:
    """What the boat sent while sailing, with arrival times: every message
    read goes through `recv`, so that none is lost to a wait."""

    def __init__(self, conn):
        self.conn = conn
        self.texts = Texts()
        self.events = []  # (monotonic s, msg)
        self.next_hb = 0.0

    def recv(self, timeout=0.2):
        if time.monotonic() >= self.next_hb:
            gcs_heartbeat(self.conn)
            self.next_hb = time.monotonic() + 1.0
        m = self.conn.recv_match(blocking=True, timeout=timeout)
        if m is None or m.get_srcSystem() != BOAT:
            return None
        self.events.append((time.monotonic(), m))
        return m

    def until(self, want, timeout, what):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.recv()
            if m is not None and want(m):
                return m
        pytest.fail(f"no {what} within {timeout} s")

    def text(self, words, timeout):
        return wait_text_at(self, words, timeout)

    def of(self, kind):
        return [(t, m) for t, m in self.events if m.get_type() == kind]


def start_mission(conn, at_boat_s=None):
    """Uploads the mission, arms and starts AUTO; with `at_boat_s`, not
    before the boat's clock (GLOBAL_POSITION_INT's time_boot_ms) reads
    that many seconds. Returns the boat's time at the start."""
    wait_position_ok(conn)
    ack, _ = upload(conn, mission_items())
    assert ack.type == mav2.MAV_MISSION_ACCEPTED
    gpi = wait_for(conn, "GLOBAL_POSITION_INT",
                   lambda m: at_boat_s is None or m.time_boot_ms >= at_boat_s * 1000.0,
                   timeout=120, what="the start time on the boat's clock")
    assert command(conn, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mav2.MAV_RESULT_ACCEPTED
    assert command(conn, mav2.MAV_CMD_MISSION_START, 0, 0).result == mav2.MAV_RESULT_ACCEPTED
    wait_for(conn, "HEARTBEAT", lambda h: h.custom_mode == AUTO, what="HEARTBEAT in AUTO")
    return gpi.time_boot_ms / 1000.0


def leg_of(log, t):
    """The leg sailed at `t`: the last MISSION_CURRENT's seq before it."""
    seq = None
    for tm, m in log.of("MISSION_CURRENT"):
        if tm > t:
            break
        seq = m.seq
    return seq


def cross_track(points):
    """RMS distance of (leg, north, east) points from their legs, and how
    many were counted: straight parts only (5 m after a leg's start to 2 m
    before its end), the same cut for every run."""
    errs = []
    for seq, n, e in points:
        if seq is None or not 1 <= seq < len(CORNERS):
            continue
        (n0, e0), (n1, e1) = CORNERS[seq - 1], CORNERS[seq]
        length = math.hypot(n1 - n0, e1 - e0)
        un, ue = (n1 - n0) / length, (e1 - e0) / length
        along = (n - n0) * un + (e - e0) * ue
        if 5.0 <= along <= length - 2.0:
            errs.append((n - n0) * ue - (e - e0) * un)
    assert len(errs) > 50, f"only {len(errs)} samples on the straights"
    return math.sqrt(sum(x * x for x in errs) / len(errs)), len(errs)


def rms(xs):
    return math.sqrt(sum(x * x for x in xs) / len(xs))


def sail_to_the_end(log, timeout):
    log.text(["Mission complete"], timeout)


def test_pymavlink_sails_a_mission_through_the_autopilot_binary_as_in_sitl_run(hil, sitl_run):
    # On the hardware: the truth comes from the simulator's own port,
    # paired with each position estimate by arrival (both on this host).
    h = hil()
    start_mission(h.gcs)
    # The simulator's clock at the start (it runs in real time from its launch):
    # the reference starts at the same simulated second. `sitl hil --sysid 1`
    # is `sitl run`'s boat 1 (the same random streams), so both boats sail
    # through the same stretch of the same sensor noise; a GPS error of
    # another stretch alone moves the position figure by 10-25 %.
    hil_start_s = time.monotonic() - h.launched
    log = Log(h.gcs)
    t0 = time.monotonic()
    sail_to_the_end(log, 240)
    t1 = time.monotonic()
    wall_s = t1 - t0
    truth = [(leg_of(log, t), n, e) for t, n, e in h.tap.between(t0, t1)]
    hil_xt, hil_n = cross_track(truth)
    pos_err, hil_along = [], []
    for t, m in log.of("GLOBAL_POSITION_INT"):
        a, b = h.tap.at(t), h.tap.at(t + 0.1)
        if a is None or b is None:
            continue
        gn, ge = ne(m.lat * 1e-7, m.lon * 1e-7)
        pos_err.append(math.hypot(gn - a[0], ge - a[1]))
        d = math.hypot(b[0] - a[0], b[1] - a[1])
        if d > 0.05:  # moving: the error along the motion (a timing error shows there)
            hil_along.append(((gn - a[0]) * (b[0] - a[0]) + (ge - a[1]) * (b[1] - a[1])) / d)
    hil_pos = rms(pos_err)
    reached = [m.seq for _, m in log.of("MISSION_ITEM_REACHED")]
    end = h.tap.between(t1 - 1.0, t1)[-1]
    assert h.ap.alive() and h.sim.alive()
    h.close()

    # The reference: the same boat, mission and seed in `sitl run`, the
    # truth sent right after each position estimate (SIM_STATE after
    # GLOBAL_POSITION_INT: the truth at the instant of the estimate).
    s = sitl_run(ships=1, speedup="4")
    ref = s.tcp(0)
    wait_heartbeat(ref)
    sitl_start_s = start_mission(ref, at_boat_s=hil_start_s)
    rlog = Log(ref)
    sail_to_the_end(rlog, 120)
    truth, pos_err, last_gpi, sitl_along = [], [], None, []
    for t, m in rlog.events:
        kind = m.get_type()
        if kind == "GLOBAL_POSITION_INT":
            last_gpi = m
        elif kind == "SIM_STATE":
            n, e = ne(m.lat_int * 1e-7, m.lon_int * 1e-7)
            truth.append((leg_of(rlog, t), n, e))
            if last_gpi is not None:
                gn, ge = ne(last_gpi.lat * 1e-7, last_gpi.lon * 1e-7)
                pos_err.append(math.hypot(gn - n, ge - e))
                sp = math.hypot(m.vn, m.ve)
                if sp > 0.5:
                    sitl_along.append(((gn - n) * m.vn + (ge - e) * m.ve) / sp)
                last_gpi = None
    sitl_xt, sitl_n = cross_track(truth)
    sitl_pos = rms(pos_err)
    s.stop()

    print(f"mission started at simulated {hil_start_s:.1f} s (hil) and {sitl_start_s:.1f} s (sitl run); "
          f"hil mission {wall_s:.0f} s of wall time")
    print(f"cross-track RMS on the straights: sitl run {sitl_xt:.3f} m ({sitl_n} samples), "
          f"hil {hil_xt:.3f} m ({hil_n} samples)")
    print(f"position error RMS: sitl run {sitl_pos:.3f} m, hil {hil_pos:.3f} m; mean along the motion: "
          f"sitl run {sum(sitl_along) / len(sitl_along):+.3f} m, hil {sum(hil_along) / len(hil_along):+.3f} m")
    # Every corner was reached, in order, by the autopilot binary, and the
    # truth ends at the last one.
    assert reached[-3:] == [1, 2, 3], reached
    assert math.hypot(end[1] - CORNERS[-1][0], end[2] - CORNERS[-1][1]) < 4.0, end
    assert abs(hil_xt - sitl_xt) <= 0.2 * sitl_xt, (hil_xt, sitl_xt)
    assert abs(hil_pos - sitl_pos) <= 0.2 * sitl_pos, (hil_pos, sitl_pos)


def test_the_gps_unplugged_mid_mission_is_dead_reckoned_then_held_and_the_mission_resumes(hil):
    # The GPS pty goes away 35 s into the simulation (on the first leg) for 15 s.
    unplug_at, unplug_for = 35, 15
    h = hil(extra=["--gps-unplug", f"{unplug_at}+{unplug_for}"])
    c = h.gcs
    wait_for(c, "HEARTBEAT", timeout=20)  # the boat's udpout: then it hears us
    assert param_read(c, "FS_EKF_ACTION").param_value == 1  # Hold
    timeout_s = param_read(c, "EK_GPS_TIMEOUT").param_value
    start_mission(c)
    log = Log(c)
    mode = {"now": AUTO}

    def track_mode(m):
        if m.get_type() == "HEARTBEAT":
            mode["now"] = m.custom_mode
        return m

    # The operator is told, with the port, while the boat sails on in AUTO.
    sev, text, t_lost = wait_text_at(log, ["GPS", "lost"], unplug_at + 30, track_mode)
    assert sev == mav2.MAV_SEVERITY_WARNING and str(h.gps_path) in text, text
    assert mode["now"] == AUTO, f"not in AUTO when the GPS went: mode {mode['now']}"

    # Dead reckoning: the estimate goes on from the IMU and the model, and
    # stays with the truth while the boat sails, until EK_GPS_TIMEOUT.
    sev, text, t_fs = wait_text_at(log, ["EKF failsafe!"], timeout_s + 10, track_mode)
    assert sev == mav2.MAV_SEVERITY_CRITICAL
    print(f"EKF failsafe {t_fs - t_lost:.1f} s after the GPS was lost (EK_GPS_TIMEOUT {timeout_s:.0f} s)")
    assert t_fs - t_lost >= timeout_s - 0.5
    dr = [(t, m) for t, m in log.of("GLOBAL_POSITION_INT") if t_lost <= t <= t_lost + timeout_s - 1.0]
    assert len(dr) >= 3 * (timeout_s - 1.0), f"{len(dr)} estimates while dead reckoning"  # 4 Hz
    errs = []
    for t, m in dr:
        at = h.tap.at(t)
        gn, ge = ne(m.lat * 1e-7, m.lon * 1e-7)
        errs.append(math.hypot(gn - at[0], ge - at[1]))
    first, last = h.tap.at(dr[0][0]), h.tap.at(dr[-1][0])
    sailed = math.hypot(last[0] - first[0], last[1] - first[1])
    print(f"dead reckoning: {sailed:.1f} m sailed in {dr[-1][0] - dr[0][0]:.1f} s, "
          f"estimate within {max(errs):.2f} m of the truth")
    assert sailed > 2.0 and max(errs) < 3.0, (sailed, errs)

    # The failsafe's action: HOLD, and the GPS reported unhealthy.
    log.until(lambda m: track_mode(m) is not None and m.get_type() == "HEARTBEAT"
              and m.custom_mode == HOLD, 5, "HEARTBEAT in HOLD")
    gps_bit = mav2.MAV_SYS_STATUS_SENSOR_GPS
    log.until(lambda m: m.get_type() == "SYS_STATUS" and not m.onboard_control_sensors_health & gps_bit,
              5, "SYS_STATUS with the GPS unhealthy")

    # The GPS comes back: told, healthy, the failsafe clears.
    sev, text, t_back = wait_text_at(log, ["GPS", "back"], unplug_for + 10, track_mode)
    assert sev == mav2.MAV_SEVERITY_INFO
    print(f"GPS back {t_back - t_lost:.1f} s after it was lost")
    # (Texts first: a state lasts, a text is said once.)
    wait_text_at(log, ["EKF failsafe cleared"], 40, track_mode)
    log.until(lambda m: m.get_type() == "SYS_STATUS" and m.onboard_control_sensors_health & gps_bit,
              10, "SYS_STATUS with the GPS healthy again")

    # The operator resumes the mission, as after any Hold.
    ack = command(c, mav2.MAV_CMD_DO_SET_MODE, mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, AUTO)
    assert ack.result == mav2.MAV_RESULT_ACCEPTED
    log.text(["Mission complete"], 180)
    end = h.tap.samples[-1]
    assert math.hypot(end[1] - CORNERS[-1][0], end[2] - CORNERS[-1][1]) < 4.0, end
    reached = [m.seq for _, m in log.of("MISSION_ITEM_REACHED")]
    assert reached[-3:] == [1, 2, 3], reached
    assert h.ap.alive() and h.sim.alive()


def wait_text_at(log, words, timeout, each=lambda m: m):
    """(severity, text, arrival time) of the first STATUSTEXT holding `words`."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = log.recv()
        if m is None:
            continue
        each(m)
        t = log.texts.feed(m)
        if t is not None and all(w in t[1] for w in words):
            return t[0], t[1], log.events[-1][0]
    pytest.fail(f"no STATUSTEXT with {words} within {timeout} s")
