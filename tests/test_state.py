"""What a boat keeps across restarts, tried from outside with pymavlink
against the real `sitl` binary: plans and parameters come back bit for bit
(the ordinary values users type too), a state directory that cannot be
written is said and an upload into it is refused, an unusable file is kept
aside and told to a ground station that connects later, every start has a
tlog of its own, and SYS_STATUS carries the battery."""
import random
import struct

import pytest

from support.dialect import mav2
from support.gcs import param_read, param_set, wait_for, wait_heartbeat
from support.mission import HOME, download, item, survey_mission, upload
from support.sitl import start_sitl

pytestmark = pytest.mark.timeout(180)


def f32(v):
    return struct.unpack("<f", struct.pack("<f", v))[0]


def bits(v):
    return struct.unpack("<I", struct.pack("<f", v))[0]


def texts_until(conn, want, timeout=10.0):
    """STATUSTEXTs from the boat until one contains `want`; all of them."""
    seen = []

    def heard(m):
        seen.append(m.text)
        return want in m.text

    wait_for(conn, "STATUSTEXT", heard, timeout, what=f"STATUSTEXT with {want!r}")
    return seen


def test_plans_and_parameters_come_back_bit_for_bit_after_a_restart(tmp_path):
    rng = random.Random(104)
    ordinary = [10.4, 9.1, 3.9, 57.123]
    items = [item(0, *HOME, params=(0, 0, 0, 0), frame=mav2.MAV_FRAME_GLOBAL)]
    for i in range(1, 40):
        lat, lon = HOME[0] + 0.0001 * i, HOME[1] + 0.0001 * (i % 7)
        p = [ordinary[(i + k) % 4] for k in range(4)] if i < 10 else [
            f32(rng.uniform(-1e6, 1e6)) for _ in range(4)]
        items.append(item(i, lat, lon, alt_m=f32(rng.uniform(-5, 5)), params=tuple(p),
                          command=mav2.MAV_CMD_NAV_WAYPOINT))
    # The edges of float32: -0, subnormals, the largest, QGC's NaN.
    edges = [(-0.0, 1e-45, -1e-45, float("nan")), (1.1754942e-38, f32(3.4028235e38),
                                                    f32(-3.4028235e38), 0.0)]
    for p in edges:
        items.append(item(len(items), *HOME, alt_m=-0.0, params=p))
    state = tmp_path / "state"
    s = start_sitl(tmp_path, state_dir=state)
    c = s.tcp()
    wait_heartbeat(c)
    ack, _ = upload(c, items)
    assert ack.type == mav2.MAV_MISSION_ACCEPTED
    # HDG_P to 0 and then to -0: a change of bits only, saved all the same.
    for name, value in [("WP_SPEED", 1.1), ("WP_RADIUS", 2.3), ("HDG_P", 0.0), ("HDG_P", -0.0)]:
        assert bits(param_set(c, name, value).param_value) == bits(value), name
    c.close()
    assert s.stop() == 0

    s = start_sitl(tmp_path, state_dir=state)
    c = s.tcp()
    wait_heartbeat(c)
    back = download(c)
    assert len(back) == len(items)
    for a, b in zip(items, back):
        for k in ("param1", "param2", "param3", "param4", "z"):
            assert bits(a[k]) == bits(b[k]), (a["seq"], k, a[k], b[k])
        assert (a["x"], a["y"], a["command"]) == (b["x"], b["y"], b["command"])
    assert bits(param_read(c, "WP_SPEED").param_value) == bits(1.1)
    assert bits(param_read(c, "WP_RADIUS").param_value) == bits(2.3)
    assert bits(param_read(c, "HDG_P").param_value) == bits(-0.0)
    c.close()
    s.stop()


def test_an_unwritable_state_dir_is_said_and_an_upload_into_it_refused(tmp_path):
    blocker = tmp_path / "not-a-directory"
    blocker.write_text("a file where the state directory should be\n")
    s = start_sitl(tmp_path, state_dir=blocker / "state")
    c = s.tcp()
    wait_heartbeat(c)
    # A ground station that connects after the start still hears it.
    texts_until(c, "not writable")
    ack, _ = upload(c, survey_mission(5))
    assert ack.type == mav2.MAV_MISSION_ERROR, mav2.enums["MAV_MISSION_RESULT"][ack.type].name
    assert download(c) == [], "the refused plan is not the boat's plan"
    c.close()
    s.stop()


def test_an_unusable_mission_file_is_kept_aside_and_told_to_a_later_gcs(tmp_path):
    state = tmp_path / "state"
    (state / "sys001").mkdir(parents=True)
    bad = b'{"format": "mission-plan", "version": 1, "items": [trunc'
    (state / "sys001" / "mission.json").write_bytes(bad)
    s = start_sitl(tmp_path, state_dir=state)
    c = s.tcp()
    wait_heartbeat(c)
    texts_until(c, "mission file unusable")
    assert (state / "sys001" / "mission.json.corrupt-1").read_bytes() == bad
    ack, _ = upload(c, survey_mission(3))
    assert ack.type == mav2.MAV_MISSION_ACCEPTED
    assert (state / "sys001" / "mission.json.corrupt-1").read_bytes() == bad, "kept as it was"
    c.close()
    s.stop()


def test_every_start_writes_a_tlog_of_its_own(tmp_path):
    state = tmp_path / "state"
    s = start_sitl(tmp_path, state_dir=state)
    first = s.tlog()
    s.stop()
    size = first.stat().st_size
    assert size > 0
    s = start_sitl(tmp_path, state_dir=state)
    second = s.tlog()
    s.stop()
    assert second != first
    assert first.stat().st_size == size, "the first run's log is untouched"


def test_sys_status_carries_the_battery(sitl_run):
    s = sitl_run()
    c = s.tcp()
    wait_heartbeat(c)
    st = wait_for(c, "SYS_STATUS", lambda m: m.voltage_battery != 65535, 10)
    bats = {}
    while len(bats) < 2:
        b = wait_for(c, "BATTERY_STATUS", timeout=10)
        bats[b.id] = b
    packs = [sum(v for v in b.voltages if v != 65535) for b in bats.values()]
    assert st.voltage_battery == min(packs) or abs(st.voltage_battery - min(packs)) <= 40
    assert 12000 < st.voltage_battery < 17200
    assert 0 <= st.battery_remaining <= 100
    assert st.battery_remaining == min(b.battery_remaining for b in bats.values())
    c.close()
