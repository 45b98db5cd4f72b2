"""FOLLOW with plain ArduPilot parameters, over the wire: in one
`sitl run --ships 2` the boats hear each other on the fleet's local bus;
pymavlink gives boat 2 FOLL_ENABLE, FOLL_SYSID 1 and an offset behind and
to starboard of boat 1's heading, puts it in FOLLOW (DO_SET_MODE 6), and
drives boat 1 200 m north in GUIDED (DO_REPOSITION). Both boats' simulated
truth (SIM_STATE) shows boat 2 keeping its place."""
import math
import time

import pytest

from support.dialect import mav2
from support.gcs import (command, gcs_heartbeat, param_set, wait_for, wait_heartbeat,
                         wait_position_ok)

pytestmark = pytest.mark.timeout(300)

OFS_X, OFS_Y = -6.0, 5.0  # behind, to starboard of boat 1's heading
EARTH_R = 6_371_000.0


def ne(lat0, lon0, lat, lon):
    """North, east of (lat0, lon0), m (flat earth: ample over 300 m)."""
    return (math.radians(lat - lat0) * EARTH_R,
            math.radians(lon - lon0) * EARTH_R * math.cos(math.radians(lat0)))


def test_boat_2_follows_boat_1_in_guided_with_plain_follow_parameters(sitl_run):
    s = sitl_run(ships=2, speedup="5")
    c1, c2 = s.tcp(0), s.tcp(1)
    wait_heartbeat(c1, sysid=1)
    wait_heartbeat(c2, sysid=2)
    wait_position_ok(c1, timeout=90.0, sysid=1)
    wait_position_ok(c2, timeout=90.0, sysid=2)

    # FOLLOW is refused until FOLL_ENABLE is set, as in ArduPilot.
    assert command(c2, mav2.MAV_CMD_DO_SET_MODE, 1, 6, timeout=10.0, sysid=2).result \
        == mav2.MAV_RESULT_FAILED
    for name, value in (("FOLL_ENABLE", 1), ("FOLL_SYSID", 1), ("FOLL_OFS_X", OFS_X),
                        ("FOLL_OFS_Y", OFS_Y), ("FOLL_OFS_TYPE", 1)):
        assert param_set(c2, name, value, timeout=10.0, sysid=2).param_value \
            == pytest.approx(value), name
    for c, sysid in ((c1, 1), (c2, 2)):
        assert command(c, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout=10.0, sysid=sysid).result \
            == mav2.MAV_RESULT_ACCEPTED
    assert command(c2, mav2.MAV_CMD_DO_SET_MODE, 1, 6, timeout=10.0, sysid=2).result \
        == mav2.MAV_RESULT_ACCEPTED
    wait_for(c2, "HEARTBEAT", lambda h: h.custom_mode == 6, timeout=30.0, sysid=2)

    p = wait_for(c1, "GLOBAL_POSITION_INT", timeout=30.0, sysid=1)
    lat0, lon0 = p.lat * 1e-7, p.lon * 1e-7
    target_lat = lat0 + math.degrees(200.0 / EARTH_R)
    ack = command(c1, mav2.MAV_CMD_DO_REPOSITION, -1, mav2.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0,
                  float("nan"), int(target_lat * 1e7), int(lon0 * 1e7), 0,
                  int_frame=mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, timeout=10.0, sysid=1)
    assert ack.result == mav2.MAV_RESULT_ACCEPTED
    wait_for(c1, "HEARTBEAT", lambda h: h.custom_mode == 15, timeout=30.0, sysid=1)

    # Both boats' truth, until boat 1 is 180 m on.
    truth = {1: None, 2: None}
    errors = []
    deadline = time.monotonic() + 150
    next_hb = 0.0
    while time.monotonic() < deadline:
        if time.monotonic() >= next_hb:
            gcs_heartbeat(c1)
            gcs_heartbeat(c2)
            next_hb = time.monotonic() + 1.0
        for c, sysid in ((c1, 1), (c2, 2)):
            m = c.recv_match(type="SIM_STATE", blocking=True, timeout=0.05)
            if m is not None and m.get_srcSystem() == sysid:
                truth[sysid] = m
        a, b = truth[1], truth[2]
        if a is None or b is None:
            continue
        n1, e1 = ne(lat0, lon0, a.lat_int * 1e-7, a.lon_int * 1e-7)
        n2, e2 = ne(lat0, lon0, b.lat_int * 1e-7, b.lon_int * 1e-7)
        if n1 > 180.0:
            break
        if n1 > 60.0:
            # The slot: OFS_X forward, OFS_Y to starboard of boat 1's heading.
            h = a.yaw
            sn = n1 + OFS_X * math.cos(h) - OFS_Y * math.sin(h)
            se = e1 + OFS_X * math.sin(h) + OFS_Y * math.cos(h)
            errors.append(math.hypot(n2 - sn, e2 - se))
            truth[2] = None
    c1.close()
    c2.close()
    assert len(errors) > 50, f"boat 1 did not get 180 m north ({len(errors)} samples)"
    errors.sort()
    median, worst = errors[len(errors) // 2], errors[-1]
    print(f"boat 2 off its slot: median {median:.2f} m, worst {worst:.2f} m, {len(errors)} samples")
    assert median < 1.5 and worst < 4.0, (median, worst)
