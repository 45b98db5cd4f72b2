"""The boat's MAVLink vehicle services seen by pymavlink: identity, the
telemetry a ground station needs, parameters (list, set, refusal,
persistence across a restart), arming, modes and command answers."""
import time

import pytest

from support.dialect import mav2
from support.gcs import (BOAT_MODES, ROVER_MODES, command, gcs_heartbeat, param_read, param_set,
                         wait_for, wait_heartbeat, wait_position_ok)

pytestmark = pytest.mark.timeout(180)

# MAVLINK.md: the "minimal" set every client needs, and the "expected" one.
MINIMAL = {"HEARTBEAT", "SYS_STATUS", "ATTITUDE", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "VFR_HUD",
           "BATTERY_STATUS", "HOME_POSITION", "MISSION_CURRENT"}
EXPECTED = {"NAV_CONTROLLER_OUTPUT", "EXTENDED_SYS_STATE", "STATUSTEXT", "SYSTEM_TIME",
            "DISTANCE_SENSOR", "WATER_DEPTH"}


def test_heartbeat_identity(sitl_run):
    c = sitl_run().tcp()
    hb = wait_heartbeat(c)
    assert hb.get_srcComponent() == 1
    assert hb.type == mav2.MAV_TYPE_SURFACE_BOAT
    assert hb.autopilot == mav2.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode & mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == ROVER_MODES["HOLD"]
    assert hb.system_status == mav2.MAV_STATE_STANDBY
    # AUTOPILOT_VERSION on request, with the capabilities clients check.
    ack = command(c, mav2.MAV_CMD_REQUEST_MESSAGE, mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == mav2.MAV_RESULT_ACCEPTED
    v = wait_for(c, "AUTOPILOT_VERSION")
    for cap in (mav2.MAV_PROTOCOL_CAPABILITY_MISSION_INT, mav2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                mav2.MAV_PROTOCOL_CAPABILITY_MAVLINK2, mav2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST):
        assert v.capabilities & cap, cap
    c.close()


def test_every_minimal_and_expected_message_within_5_s(sitl_run):
    c = sitl_run().tcp()
    wait_heartbeat(c)
    # A boat that has found itself (GPS fix, home) streams everything.
    wait_position_ok(c)
    seen = set()
    start = time.monotonic()
    gcs_heartbeat(c)
    while time.monotonic() - start < 5.0 and not (MINIMAL | EXPECTED) <= seen:
        m = c.recv_match(blocking=True, timeout=0.2)
        if m is not None and m.get_srcSystem() == 1:
            seen.add(m.get_type())
        if m is not None and m.get_type() == "HEARTBEAT":
            gcs_heartbeat(c)
    missing = (MINIMAL | EXPECTED) - seen
    assert not missing, f"not seen within 5 s: {sorted(missing)}"
    c.close()


def test_two_battery_banks_with_four_plausible_cells(sitl_run):
    c = sitl_run().tcp()
    wait_heartbeat(c)
    banks = {}
    deadline = time.monotonic() + 10
    while len(banks) < 2 and time.monotonic() < deadline:
        m = c.recv_match(type="BATTERY_STATUS", blocking=True, timeout=1)
        if m is not None:
            banks[m.id] = m
    assert sorted(banks) == [0, 1]
    for b in banks.values():
        cells = b.voltages[:4]
        assert all(3000 <= v <= 4300 for v in cells), cells
        assert all(v == 65535 for v in b.voltages[4:]), b.voltages
        assert list(b.voltages_ext) == [0, 0, 0, 0]
        assert 0 <= b.battery_remaining <= 100
        assert b.current_consumed >= 0
    c.close()


def test_full_parameter_list_with_contiguous_indices(sitl_run):
    c = sitl_run().tcp()
    wait_heartbeat(c)
    gcs_heartbeat(c)
    c.mav.param_request_list_send(1, 0)  # QGC asks component 0
    values = {}
    count = None
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and (count is None or len(values) < count):
        m = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=1)
        if m is None:
            continue
        count = m.param_count
        values[m.param_index] = m
    assert count is not None and count > 30
    assert sorted(values) == list(range(count))
    names = [values[i].param_id for i in range(count)]
    assert len(set(names)) == count
    for name in ("SYSID_THISMAV", "WP_SPEED", "WP_RADIUS", "FOLL_ENABLE", "BATT_LOW_VOLT",
                 "FOLL_SYSID", "FOLL_OFS_X", "FOLL_OFS_Y", "FOLL_OFS_TYPE", "SR0_POSITION"):
        assert name in names, name
    assert values[names.index("SYSID_THISMAV")].param_value == 1.0
    c.close()


def test_a_parameter_set_survives_a_restart(sitl_run, tmp_path):
    state = tmp_path / "kept-state"
    s = sitl_run(state_dir=state)
    c = s.tcp()
    wait_heartbeat(c)
    old = param_read(c, "WP_SPEED").param_value
    new = round(old + 0.25, 2)
    v = param_set(c, "WP_SPEED", new)
    assert abs(v.param_value - new) < 1e-6
    c.close()
    assert s.stop() is not None
    c = sitl_run(state_dir=state).tcp()
    wait_heartbeat(c)
    assert abs(param_read(c, "WP_SPEED").param_value - new) < 1e-6
    c.close()


def test_an_out_of_range_set_is_refused_and_the_old_value_kept(sitl_run):
    c = sitl_run().tcp()
    wait_heartbeat(c)
    old = param_read(c, "WP_SPEED").param_value
    c.mav.param_set_send(1, 1, b"WP_SPEED", 1000.0, mav2.MAV_PARAM_TYPE_REAL32)
    answer, why = None, None
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and (answer is None or why is None):
        m = c.recv_match(type=["PARAM_VALUE", "STATUSTEXT"], blocking=True, timeout=0.5)
        if m is None:
            continue
        if m.get_type() == "PARAM_VALUE" and m.param_id == "WP_SPEED":
            answer = m
        elif m.get_type() == "STATUSTEXT" and "WP_SPEED" in m.text:
            why = m
    assert answer is not None, "PARAM_SET got no PARAM_VALUE"
    assert answer.param_value == old
    assert why is not None, "no STATUSTEXT with the reason"
    assert why.severity <= mav2.MAV_SEVERITY_WARNING
    assert "outside" in why.text
    assert param_read(c, "WP_SPEED").param_value == old
    c.close()


def test_arm_and_do_set_mode_to_each_mode(sitl_run):
    c = sitl_run().tcp()
    wait_heartbeat(c)
    wait_position_ok(c)
    ack = command(c, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == mav2.MAV_RESULT_ACCEPTED
    wait_for(c, "HEARTBEAT", lambda h: h.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED, what="armed HEARTBEAT")
    for name, number in ROVER_MODES.items():
        ack = command(c, mav2.MAV_CMD_DO_SET_MODE, mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)
        if name in BOAT_MODES and name not in ("AUTO", "FOLLOW"):
            assert ack.result == mav2.MAV_RESULT_ACCEPTED, name
            wait_for(c, "HEARTBEAT", lambda h: h.custom_mode == number, what=f"HEARTBEAT in {name}")
        else:
            # AUTO has no mission yet, FOLLOW waits for FOLL_ENABLE (as
            # ArduPilot's); the others are not on this boat.
            assert ack.result == mav2.MAV_RESULT_FAILED, name
    # pymavlink's own set_mode (the SET_MODE message) works too.
    c.target_system, c.target_component = 1, 1
    c.set_mode(ROVER_MODES["HOLD"])
    wait_for(c, "HEARTBEAT", lambda h: h.custom_mode == ROVER_MODES["HOLD"], what="HEARTBEAT in HOLD")
    ack = command(c, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert ack.result == mav2.MAV_RESULT_ACCEPTED
    c.close()


def test_unknown_commands_are_unsupported(sitl_run):
    c = sitl_run().tcp()
    wait_heartbeat(c)
    assert command(c, mav2.MAV_CMD_NAV_TAKEOFF).result == mav2.MAV_RESULT_UNSUPPORTED
    assert command(c, mav2.MAV_CMD_DO_SET_RELAY, 0, 1).result == mav2.MAV_RESULT_UNSUPPORTED
    # QGC's AVAILABLE_MODES and COMPONENT_METADATA: answered at once.
    for msg_id in (435, 397):
        assert command(c, mav2.MAV_CMD_REQUEST_MESSAGE, msg_id).result == mav2.MAV_RESULT_UNSUPPORTED
    c.close()


def test_forced_arming_and_disarming(sitl_run):
    # Force (param 2 = 21196) skips the pre-arm checks, right after start.
    # (The refusal with a reason is covered by the Rust tests of the vehicle
    # over the real autopilot, which can hold the boat before its fix.)
    c = sitl_run().tcp()
    wait_heartbeat(c)
    ack = command(c, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)
    assert ack.result == mav2.MAV_RESULT_ACCEPTED
    wait_for(c, "HEARTBEAT", lambda h: h.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED, what="armed HEARTBEAT")
    assert command(c, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == mav2.MAV_RESULT_ACCEPTED
    c.close()
