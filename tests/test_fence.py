"""The geofence over the wire: the real `sitl run` binary driven by pymavlink
as a ground-station script would, with ArduPilot Rover's FENCE_* parameters.
A small fence is uploaded (mission type 1) and enabled; the boat is sent out
of it in GUIDED, a mission leaving it is refused at upload, and arming
outside it is refused. Every wait reads messages with a deadline."""
import time

import pytest

from support.dialect import mav2
from support.gcs import (BOAT, command, param_read, param_set, wait_for, wait_heartbeat,
                         wait_position_ok)
from support.mission import FENCE, HOME, MISSION, diff, download, item, offset, result_name, upload

pytestmark = pytest.mark.timeout(300)

HOLD, RTL, GUIDED = 4, 11, 15
GEOFENCE = mav2.MAV_SYS_STATUS_GEOFENCE


def square_fence(north=(-40.0, 40.0), east=(-40.0, 40.0), exclusion=None):
    """An inclusion square (m from home) in frame 0 as QGC sends it, and an
    exclusion circle (north, east, radius) when given."""
    (s, n), (w, e) = north, east
    corners = [(s, w), (s, e), (n, e), (n, w)]
    items = [item(i, *offset(*HOME, cn, ce), command=mav2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                  frame=mav2.MAV_FRAME_GLOBAL, params=(4.0, 0.0, 0.0, 0.0), mission_type=FENCE)
             for i, (cn, ce) in enumerate(corners)]
    if exclusion:
        cn, ce, r = exclusion
        items.append(item(len(items), *offset(*HOME, cn, ce),
                          command=mav2.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, frame=mav2.MAV_FRAME_GLOBAL,
                          params=(float(r), 0.0, 0.0, 0.0), mission_type=FENCE))
    return items


def mission(points):
    """Home, then waypoints at `points` (m north, east of home)."""
    items = [item(0, *HOME, frame=mav2.MAV_FRAME_GLOBAL, params=(0, 0, 0, 0))]
    items += [item(i + 1, *offset(*HOME, n, e)) for i, (n, e) in enumerate(points)]
    return items


class Texts:
    """Every STATUSTEXT the boat sends, whichever helper is reading."""

    def __init__(self, conn):
        self.seen = []
        conn.message_hooks.append(self._hook)

    def _hook(self, conn, m):
        if m.get_type() == "STATUSTEXT" and m.get_srcSystem() == BOAT:
            self.seen.append((m.severity, m.text))

    def wait(self, conn, text, timeout=10.0):
        """The severity of `text`, once it has arrived."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for sev, t in self.seen:
                if t == text:
                    return sev
            conn.recv_match(blocking=True, timeout=0.2)
        pytest.fail(f"no STATUSTEXT {text!r} within {timeout} s: {self.seen}")


def boat_with_fence(sitl_run, fence, speedup="1"):
    s = sitl_run(ships=1, speedup=speedup)
    c = s.tcp(0)
    wait_heartbeat(c)
    texts = Texts(c)
    wait_position_ok(c)
    ack, _ = upload(c, fence, mission_type=FENCE)
    assert result_name(ack) == "MAV_MISSION_ACCEPTED", ack
    # Rover's defaults: fence off, circle and polygon, RTL, 300 m, 2 m.
    defaults = {n: param_read(c, n).param_value
                for n in ("FENCE_ENABLE", "FENCE_TYPE", "FENCE_ACTION", "FENCE_RADIUS", "FENCE_MARGIN")}
    assert defaults == {"FENCE_ENABLE": 0, "FENCE_TYPE": 6, "FENCE_ACTION": 1,
                        "FENCE_RADIUS": 300, "FENCE_MARGIN": 2}, defaults
    assert param_set(c, "FENCE_ENABLE", 1).param_value == 1
    return s, c, texts


def test_a_breach_in_guided_takes_fence_action_rtl_and_clears_back_inside(sitl_run):
    s, c, texts = boat_with_fence(sitl_run, square_fence(), speedup="5")
    st = wait_for(c, "SYS_STATUS")
    assert st.onboard_control_sensors_present & GEOFENCE
    assert st.onboard_control_sensors_enabled & GEOFENCE
    assert st.onboard_control_sensors_health & GEOFENCE
    fs = wait_for(c, "FENCE_STATUS")
    assert (fs.breach_status, fs.breach_count) == (0, 0)
    assert command(c, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mav2.MAV_RESULT_ACCEPTED

    # GUIDED to 100 m north: out of the 40 m square (Rover lets GUIDED go
    # where it is told; the fence acts when the boat crosses it).
    lat, lon = offset(*HOME, 100.0, 0.0)
    ack = command(c, mav2.MAV_CMD_DO_REPOSITION, -1, mav2.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0,
                  float("nan"), int(lat * 1e7), int(lon * 1e7), 0,
                  int_frame=mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
    assert ack.result == mav2.MAV_RESULT_ACCEPTED
    wait_for(c, "HEARTBEAT", lambda h: h.custom_mode == GUIDED)

    fs = wait_for(c, "FENCE_STATUS", lambda m: m.breach_status == 1, timeout=120.0,
                  what="FENCE_STATUS with a breach")
    assert fs.breach_count == 1
    assert fs.breach_type == mav2.FENCE_BREACH_BOUNDARY
    assert fs.breach_time > 0
    assert texts.wait(c, "Fence Breached") == mav2.MAV_SEVERITY_NOTICE
    wait_for(c, "HEARTBEAT", lambda h: h.custom_mode == RTL, what="HEARTBEAT in RTL (FENCE_ACTION 1)")
    st = wait_for(c, "SYS_STATUS", lambda m: not m.onboard_control_sensors_health & GEOFENCE,
                  what="SYS_STATUS with the GEOFENCE health bit cleared")
    assert st.onboard_control_sensors_enabled & GEOFENCE

    # RTL brings it back inside: cleared, the mode is not given back.
    fs = wait_for(c, "FENCE_STATUS", lambda m: m.breach_status == 0, timeout=120.0,
                  what="FENCE_STATUS cleared")
    assert fs.breach_count == 1
    wait_for(c, "SYS_STATUS", lambda m: m.onboard_control_sensors_health & GEOFENCE)
    hb = wait_for(c, "HEARTBEAT")
    assert hb.custom_mode == RTL
    c.close()
    s.stop()
    assert "Fence Breached" in s.log()


def test_a_mission_leaving_the_fence_is_refused_at_upload_and_the_old_one_kept(sitl_run):
    fence = square_fence(north=(-40.0, 200.0), exclusion=(100.0, 0.0, 15.0))
    s, c, texts = boat_with_fence(sitl_run, fence)
    inside = mission([(30.0, 20.0), (150.0, 20.0), (150.0, -20.0)])
    ack, _ = upload(c, inside)
    assert result_name(ack) == "MAV_MISSION_ACCEPTED", ack

    # A waypoint outside the square.
    out = mission([(30.0, 20.0), (250.0, 20.0)])
    ack, _ = upload(c, out)
    assert result_name(ack) == "MAV_MISSION_INVALID", ack
    assert texts.wait(c, "Mission refused: item 2 outside fence") == mav2.MAV_SEVERITY_WARNING
    # Both ends inside, the leg through the exclusion circle (a pillar).
    through = mission([(30.0, 0.0), (150.0, 0.0)])
    ack, _ = upload(c, through)
    assert result_name(ack) == "MAV_MISSION_INVALID", ack
    texts.wait(c, "Mission refused: leg 1-2 crosses fence")
    # Within FENCE_MARGIN (2 m) of the line.
    near = mission([(30.0, 39.0)])
    ack, _ = upload(c, near)
    assert result_name(ack) == "MAV_MISSION_INVALID", ack
    texts.wait(c, "Mission refused: item 1 within fence margin")
    assert diff(inside, download(c, MISSION)) == []

    # A new fence the stored mission leaves is accepted (a fence is never
    # refused for the mission), told, and AUTO does not start the mission.
    ack, _ = upload(c, square_fence(), mission_type=FENCE)
    assert result_name(ack) == "MAV_MISSION_ACCEPTED", ack
    texts.wait(c, "Fence: mission item 2 outside fence")
    assert command(c, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mav2.MAV_RESULT_ACCEPTED
    ack = command(c, mav2.MAV_CMD_MISSION_START, 0, 0)
    assert ack.result == mav2.MAV_RESULT_FAILED
    texts.wait(c, "AUTO: mission item 2 outside fence")
    assert diff(inside, download(c, MISSION)) == []
    # With the fence off the same mission uploads and starts.
    assert param_set(c, "FENCE_ENABLE", 0).param_value == 0
    assert command(c, mav2.MAV_CMD_MISSION_START, 0, 0).result == mav2.MAV_RESULT_ACCEPTED
    c.close()


def test_arming_outside_the_enabled_fence_is_refused_with_the_reason(sitl_run):
    # The boat lies at home, 100 m south of the square.
    s, c, texts = boat_with_fence(sitl_run, square_fence(north=(100.0, 200.0)))
    st = wait_for(c, "SYS_STATUS", lambda m: not m.onboard_control_sensors_health & GEOFENCE,
                  what="SYS_STATUS with the GEOFENCE health bit cleared while disarmed")
    assert st.onboard_control_sensors_present & GEOFENCE
    fs = wait_for(c, "FENCE_STATUS", lambda m: m.breach_status == 1)
    assert fs.breach_count == 1
    ack = command(c, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == mav2.MAV_RESULT_FAILED
    texts.wait(c, "PreArm: Vehicle breaching Polygon fence")
    # Disarmed, the breach is not told as one and takes no action.
    assert ("Fence Breached" not in [t for _, t in texts.seen])
    assert wait_for(c, "HEARTBEAT").custom_mode == HOLD
    # FENCE_TYPE without the polygon bit: only the home circle, which the
    # boat is inside.
    assert param_set(c, "FENCE_TYPE", 2).param_value == 2
    assert command(c, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mav2.MAV_RESULT_ACCEPTED
    c.close()
