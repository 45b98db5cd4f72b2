"""kill -9 of the real `sitl` binary at seeded random moments of 200
mission uploads and parameter writes over the wire (pymavlink on TCP).

After every restart the boat holds either the old or the new plan,
complete and bit for bit, and either the old or the new value of every
parameter: the new one once the boat has answered (MISSION_ACK ACCEPTED,
PARAM_VALUE: it saves before it answers), the old one while the last item
or the PARAM_SET has not been sent, either in between. A temporary file
left behind is removed at start; a file corrupted while the boat was down
is kept aside under its `.corrupt-N` name and told in a STATUSTEXT.
"""
import random
import struct
import time

import pytest

from support.dialect import mav2
from support.gcs import param_read, param_set, wait_for, wait_heartbeat
from support.mission import HOME, MISSION, Trace, _recv, diff, download, item, send_item
from support.sitl import start_sitl

pytestmark = pytest.mark.timeout(240)

OPERATIONS = 200
KILLS = 24
SEED = 9
# Parameters written, with the range the boat takes (values outside are
# refused and answered with the old value, which the test then expects).
PARAMS = {"HDG_P": (0.0, 5.0), "HDG_D": (0.0, 5.0), "HDG_IMAX": (0.0, 1.0), "WP_RADIUS": (0.5, 100.0)}
ORDINARY = [10.4, 9.1, 3.9, 57.123, 1.1, 2.3, 0.1, 0.7, 4.9]


def f32(v):
    return struct.unpack("<f", struct.pack("<f", v))[0]


def bits(v):
    return struct.unpack("<I", struct.pack("<f", v))[0]


def awkward(rng):
    """A float32 a user or a fuzzer might put in a mission parameter."""
    k = rng.random()
    if k < 0.15:
        return rng.choice(ORDINARY)
    if k < 0.25:
        return rng.choice([0.0, -0.0, float("nan"), 1e-45, -1e-45, 1.1754942e-38, 3.4028235e38,
                           -3.4028235e38])
    while True:  # any finite pattern (NaN payloads do not survive Python floats)
        v = struct.unpack("<f", rng.getrandbits(32).to_bytes(4, "little"))[0]
        if v == v and abs(v) != float("inf"):
            return v


def random_plan(rng):
    n = rng.randint(1, 30)
    items = [item(0, *HOME, params=(0, 0, 0, 0), frame=mav2.MAV_FRAME_GLOBAL)]
    for i in range(1, n + 1):
        lat, lon = HOME[0] + rng.uniform(-0.01, 0.01), HOME[1] + rng.uniform(-0.01, 0.01)
        items.append(item(i, lat, lon, alt_m=f32(rng.uniform(-10, 10)),
                          params=tuple(awkward(rng) for _ in range(4))))
    return items


def random_value(rng, name):
    lo, hi = PARAMS[name]
    if rng.random() < 0.3:
        return rng.choice([v for v in ORDINARY if lo <= v <= hi] + [lo, hi])
    return f32(rng.uniform(lo, hi))


def same_plan(a, b):
    return not diff(a, b)


class Boat:
    """One `sitl` process and a TCP connection to it."""

    def __init__(self, tmp_path, state):
        self.tmp_path, self.state = tmp_path, state
        self.sitl = self.conn = None
        self.starts = 0

    def start(self):
        self.sitl = start_sitl(self.tmp_path, state_dir=self.state)
        self.conn = self.sitl.tcp()
        wait_heartbeat(self.conn)
        self.starts += 1

    def kill(self):
        self.sitl.proc.kill()  # SIGKILL: no handler, no flush
        self.sitl.proc.wait()
        self.conn.close()

    def stop(self):
        self.conn.close()
        assert self.sitl.stop() == 0


def upload_until(conn, items, stop_after):
    """Uploads `items`, answering requests until `stop_after` items have
    been sent (None: to the end); returns the MISSION_ACK or None."""
    trace, hb = Trace(), [0.0]
    sent = set()
    conn.mav.mission_count_send(1, 1, len(items), MISSION)
    deadline = time.monotonic() + 20
    while True:
        m = _recv(conn, ["MISSION_REQUEST_INT", "MISSION_ACK"], deadline, trace, hb)
        assert m is not None, f"upload of {len(items)} items timed out\n  {trace}"
        if m.target_system != conn.source_system or m.mission_type != MISSION:
            continue
        if m.get_type() == "MISSION_ACK":
            return m
        send_item(conn, items[m.seq])
        sent.add(m.seq)
        if stop_after is not None and len(sent) >= stop_after:
            return None


def test_kill_9_at_random_moments_leaves_old_or_new_state_bit_for_bit(tmp_path):
    rng = random.Random(SEED)
    state = tmp_path / "state"
    sysdir = state / "sys001"
    kill_at = set(rng.sample(range(5, OPERATIONS), KILLS))
    corrupt_at = sorted(kill_at)[KILLS // 2]
    leftover_at = sorted(kill_at)[KILLS // 3]
    boat = Boat(tmp_path, state)
    t0 = time.monotonic()
    boat.start()
    plan = []  # what the boat holds (empty: no plan yet)
    params = {n: param_read(boat.conn, n).param_value for n in PARAMS}
    kinds = {"between": 0, "mid-upload": 0, "after-last-item": 0, "after-param-set": 0}
    outcomes = {"old": 0, "new": 0}

    for op in range(OPERATIONS):
        kill = op in kill_at
        moment = rng.choice(list(kinds)) if kill else None
        if moment in ("mid-upload", "after-last-item") or (
                moment in (None, "between") and rng.random() < 0.5):
            new = random_plan(rng)
            if moment == "mid-upload":
                # Killed before the last item went: only the old plan.
                k = rng.randint(0, len(new) - 1)
                if k:
                    assert upload_until(boat.conn, new, k) is None
                else:
                    boat.conn.mav.mission_count_send(1, 1, len(new), MISSION)
                candidates = [plan]
            elif moment == "after-last-item":
                upload_until(boat.conn, new, len(new))
                time.sleep(rng.uniform(0, 0.004))  # around the save itself
                candidates = [plan, new]
            else:
                ack = upload_until(boat.conn, new, None)
                assert ack.type == mav2.MAV_MISSION_ACCEPTED, ack
                plan = new
                candidates = [plan]
            pending = ("plan", candidates)
        else:
            name = rng.choice(list(PARAMS))
            value = random_value(rng, name)
            if moment == "after-param-set":
                boat.conn.mav.param_set_send(1, 1, name.encode(), value,
                                             mav2.MAV_PARAM_TYPE_REAL32)
                time.sleep(rng.uniform(0, 0.004))
                candidates = [params[name], f32(value)]
            else:
                got = param_set(boat.conn, name, value).param_value
                assert bits(got) == bits(f32(value)), (name, value, got)
                params[name] = got
                candidates = [got]
            pending = (name, candidates)
        if not kill:
            continue

        kinds[moment] += 1
        boat.kill()
        if op == leftover_at:
            # What a writer killed between creating and renaming leaves.
            (sysdir / ".params.txt.Xy12Ab.tmp").write_text("# survey-boat parameters v1\nHDG_P 1")
            (sysdir / ".mission.json.Qw34Er.tmp").write_bytes(b'{"format": "mission-pl')
        corrupted = op == corrupt_at
        if corrupted:
            garbage = b'{"format": "mission-plan", "version": 1, "items": [{"seq": 0, "fr'
            (sysdir / "mission.json").write_bytes(garbage)
            before = set(sysdir.glob("mission.json.corrupt-*"))
        boat.start()
        assert not list(sysdir.glob(".*.tmp")), "temporary files left after a restart"
        if corrupted:
            wait_for(boat.conn, "STATUSTEXT", lambda m: "mission file unusable" in m.text, 10,
                     "STATUSTEXT saying the mission file is unusable")
            kept = set(sysdir.glob("mission.json.corrupt-*")) - before
            assert len(kept) == 1 and kept.pop().read_bytes() == garbage
            plan = []
        back = download(boat.conn, MISSION)
        if pending[0] == "plan" and not corrupted:
            matches = [c for c in pending[1] if same_plan(c, back)]
            assert matches, f"after a kill {moment} at op {op} the plan is neither old nor new:" \
                f" {diff(pending[1][-1], back)[:5]}"
            if len(pending[1]) > 1:
                outcomes["new" if matches[0] is pending[1][-1] else "old"] += 1
            plan = matches[0]
        else:
            assert same_plan(plan, back), f"op {op}: plan changed: {diff(plan, back)[:5]}"
        for name in PARAMS:
            got = param_read(boat.conn, name).param_value
            if name == pending[0]:
                assert bits(got) in {bits(c) for c in pending[1]}, (op, name, pending[1], got)
                if len(pending[1]) > 1:
                    outcomes["new" if bits(got) == bits(pending[1][-1]) else "old"] += 1
                params[name] = got
            else:
                assert bits(got) == bits(params[name]), (op, name, params[name], got)

    # A clean stop and start: the last state, exactly.
    boat.stop()
    boat.start()
    assert same_plan(plan, download(boat.conn, MISSION))
    for name, v in params.items():
        assert bits(param_read(boat.conn, name).param_value) == bits(v), name
    boat.stop()
    wall = time.monotonic() - t0
    # Kills that caught a save between its temporary file and the rename
    # (the boat removed the temporary at its next start), besides the two
    # planted ones.
    caught = sum(p.read_text(errors="replace").count("left by an interrupted write")
                 for p in tmp_path.glob("sitl-*.log")) - 2
    print(f"\n{OPERATIONS} operations, {KILLS} kills {kinds}, interrupted writes came back "
          f"{outcomes}, {caught} mid-save, {boat.starts} starts, {wall:.1f} s")
    assert wall < 90, f"{wall:.1f} s"
