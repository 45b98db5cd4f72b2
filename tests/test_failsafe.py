"""The failsafes over the wire: the real `sitl run` binary, driven by
pymavlink as a ground-station script would, with ArduPilot Rover's
parameters. Times are measured on the boat's own (simulated) clock, from
the `time_boot_ms` of the ATTITUDE stream (asked for at 20 Hz), so that a
loaded machine does not move them."""
import time

import pytest

from support.dialect import mav2
from support.gcs import (BOAT, command, gcs_heartbeat, param_read, param_set, wait_for,
                         wait_heartbeat, wait_position_ok)
from support.mission import HOME, item, offset, upload

pytestmark = pytest.mark.timeout(300)

HOLD, AUTO = 4, 10


def boat_ready(sitl_run, speedup="2"):
    s = sitl_run(ships=1, speedup=speedup)
    c = s.tcp(0)
    wait_heartbeat(c)
    wait_position_ok(c)
    # ATTITUDE at 20 Hz: its time_boot_ms is the boat's clock.
    ack = command(c, mav2.MAV_CMD_SET_MESSAGE_INTERVAL, mav2.MAVLINK_MSG_ID_ATTITUDE, 50_000)
    assert ack.result == mav2.MAV_RESULT_ACCEPTED
    return s, c


def sail_auto(c):
    """Uploads home and two waypoints 300 m north, arms and starts AUTO."""
    north = offset(*HOME, 300.0, 0.0)
    items = [item(0, *HOME, current=1), item(1, *offset(*HOME, 150.0, 0.0)), item(2, *north)]
    ack, _ = upload(c, items)
    assert ack.type == mav2.MAV_MISSION_ACCEPTED
    assert command(c, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mav2.MAV_RESULT_ACCEPTED
    assert command(c, mav2.MAV_CMD_MISSION_START, 0, 0).result == mav2.MAV_RESULT_ACCEPTED
    wait_for(c, "HEARTBEAT", lambda h: h.custom_mode == AUTO, what="HEARTBEAT in AUTO")


class Clock:
    """The boat's clock as its ATTITUDE stream shows it: every message is
    read through `recv`, which keeps the stamp of the last ATTITUDE."""

    def __init__(self, conn):
        self.conn = conn
        self.last_ms = None

    def recv(self, timeout=0.2):
        m = self.conn.recv_match(blocking=True, timeout=timeout)
        if m is not None and m.get_srcSystem() == BOAT and m.get_type() == "ATTITUDE":
            self.last_ms = m.time_boot_ms
        return m

    def next_stamp(self, timeout=5.0):
        """The stamp of the next ATTITUDE to arrive."""
        before = self.last_ms
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.recv()
            if m is not None and m.get_type() == "ATTITUDE" and m.get_srcSystem() == BOAT:
                return m.time_boot_ms
        pytest.fail(f"no ATTITUDE within {timeout} s (last {before})")


def test_gcs_loss_in_auto_leaves_auto_for_the_fs_action_mode(sitl_run):
    s, c = boat_ready(sitl_run)
    assert param_set(c, "FS_GCS_ENABLE", 1).param_value == 1
    assert param_set(c, "FS_ACTION", 2).param_value == 2  # Hold, Rover's default
    gcs_timeout = param_read(c, "FS_GCS_TIMEOUT").param_value
    fs_timeout = param_read(c, "FS_TIMEOUT").param_value
    assert (gcs_timeout, fs_timeout) == (5.0, 1.5)  # Rover's defaults
    sail_auto(c)

    clock = Clock(c)
    clock.next_stamp()
    # The last heartbeat: handled by the boat at a time between the stamp
    # before it was sent (s0) and the first one after (s1).
    s0 = clock.last_ms
    gcs_heartbeat(c)
    s1 = clock.next_stamp()
    texts, a0, a1 = [], None, None
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and a1 is None:
        m = clock.recv()
        if m is None or m.get_srcSystem() != BOAT:
            continue
        if m.get_type() == "STATUSTEXT":
            texts.append((m.severity, m.text))
            if m.text == "GCS Failsafe":
                a0 = clock.last_ms
                a1 = clock.next_stamp()
        if m.get_type() == "HEARTBEAT":
            assert m.custom_mode == AUTO or a0 is not None, "left AUTO before the failsafe"
    assert a1 is not None, f"no GCS failsafe within 60 s: {texts}"
    assert (mav2.MAV_SEVERITY_WARNING, "GCS Failsafe") in texts
    earliest, latest = (a0 - s1) / 1000.0, (a1 - s0) / 1000.0
    print(f"GCS failsafe {earliest:.2f}..{latest:.2f} s after the last heartbeat "
          f"(FS_GCS_TIMEOUT {gcs_timeout} + FS_TIMEOUT {fs_timeout})")
    # Rover's timing: FS_GCS_TIMEOUT without a heartbeat is the condition,
    # FS_TIMEOUT more of it takes FS_ACTION; one second of margin.
    assert earliest >= gcs_timeout + fs_timeout - 0.2, (earliest, latest)
    assert latest <= gcs_timeout + fs_timeout + 1.0, (earliest, latest)

    # Now in HOLD, and the heartbeat says CRITICAL while the GCS is lost.
    hb = wait_for_no_gcs(clock, "HEARTBEAT", lambda h: h.custom_mode == HOLD)
    assert hb.system_status == mav2.MAV_STATE_CRITICAL
    # The GCS comes back: cleared, told at INFO, the boat stays in HOLD.
    t = wait_for(c, "STATUSTEXT", lambda m: m.text == "GCS Failsafe Cleared")
    assert t.severity == mav2.MAV_SEVERITY_INFO
    hb = wait_for(c, "HEARTBEAT", lambda h: h.system_status != mav2.MAV_STATE_CRITICAL)
    assert hb.custom_mode == HOLD
    c.close()
    s.stop()
    assert "GCS Failsafe" in s.log()


def wait_for_no_gcs(clock, mtype, cond, timeout=10.0):
    """Like `wait_for`, but without sending heartbeats."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = clock.recv()
        if m is not None and m.get_srcSystem() == BOAT and m.get_type() == mtype and cond(m):
            return m
    pytest.fail(f"no {mtype} within {timeout} s")


def test_a_weak_cell_makes_its_bank_low_and_takes_batt_fs_low_act(sitl_run):
    s, c = boat_ready(sitl_run)
    assert param_set(c, "BATT_FS_LOW_ACT", 2).param_value == 2  # Hold
    timer = param_read(c, "BATT_LOW_TIMER").param_value
    low_v = param_read(c, "BATT_LOW_VOLT").param_value
    assert (timer, low_v) == (10.0, 14.0)
    sail_auto(c)
    battery = mav2.MAV_SYS_STATUS_SENSOR_BATTERY
    st = wait_for(c, "SYS_STATUS")
    assert st.onboard_control_sensors_health & battery, "battery unhealthy before the fault"

    # Cell 1 of bank 1 reads 0.8 V low: under 14 / 4 = 3.5 V, the pack
    # still above 14 V.
    clock = Clock(c)
    clock.next_stamp()
    s0 = clock.last_ms
    assert param_set(c, "SIM_BATT_WEAK_V", 0.8).param_value == pytest.approx(0.8)
    text = wait_for(c, "STATUSTEXT", lambda m: m.text.startswith("Battery 1 is low"),
                    timeout=60.0)
    a1 = clock.next_stamp()
    assert text.severity == mav2.MAV_SEVERITY_WARNING
    print(f"{text.text}: {(a1 - s0) / 1000.0:.2f} s after the weak cell "
          f"(BATT_LOW_TIMER {timer})")
    assert (a1 - s0) / 1000.0 <= timer + 2.0
    wait_for(c, "HEARTBEAT", lambda h: h.custom_mode == HOLD, what="HEARTBEAT in HOLD")
    bs = wait_for(c, "BATTERY_STATUS", lambda m: m.id == 0)
    assert bs.charge_state == mav2.MAV_BATTERY_CHARGE_STATE_LOW
    assert bs.voltages[0] < 3500 and sum(bs.voltages[:4]) > 14000, bs.voltages[:4]
    assert wait_for(c, "BATTERY_STATUS", lambda m: m.id == 1).charge_state \
        == mav2.MAV_BATTERY_CHARGE_STATE_OK
    st = wait_for(c, "SYS_STATUS")
    assert st.onboard_control_sensors_present & battery
    assert not st.onboard_control_sensors_health & battery
    assert wait_for(c, "HEARTBEAT").system_status == mav2.MAV_STATE_CRITICAL

    # Disarmed, it refuses to arm on the weak cell, and says why.
    assert command(c, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == mav2.MAV_RESULT_ACCEPTED
    pre = refused_arming(c)
    print(f"arming refused: {pre}")
    assert pre == "PreArm: Battery 1 low voltage failsafe"
    c.close()
    s.stop()
    assert "Battery 1 is low" in s.log()


def refused_arming(c):
    """Asks to arm; asserts COMMAND_ACK FAILED and a disarmed boat, and
    returns the PreArm text that said why."""
    c.mav.command_long_send(BOAT, 1, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    texts, ack = [], None
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and (ack is None or not texts):
        m = c.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.2)
        if m is None or m.get_srcSystem() != BOAT:
            continue
        if m.get_type() == "STATUSTEXT" and m.text.startswith("PreArm:"):
            texts.append(m.text)
        elif m.get_type() == "COMMAND_ACK" and m.command == mav2.MAV_CMD_COMPONENT_ARM_DISARM:
            ack = m
    assert ack is not None and ack.result == mav2.MAV_RESULT_FAILED, ack
    assert texts, "no PreArm text"
    hb = wait_for(c, "HEARTBEAT")
    assert not hb.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED
    return texts[0]



def test_gps_loss_is_an_ekf_failsafe_and_arming_is_refused_with_the_reason(sitl_run):
    s, c = boat_ready(sitl_run)
    assert param_read(c, "FS_EKF_ACTION").param_value == 1  # Hold
    thresh = param_read(c, "FS_EKF_THRESH").param_value
    assert thresh == pytest.approx(0.8)
    sail_auto(c)
    gps, ahrs = mav2.MAV_SYS_STATUS_SENSOR_GPS, mav2.MAV_SYS_STATUS_AHRS
    st = wait_for(c, "SYS_STATUS")
    assert st.onboard_control_sensors_health & gps and st.onboard_control_sensors_health & ahrs

    # ArduPilot SITL's SIM_GPS_DISABLE: no fix reaches the autopilot.
    clock = Clock(c)
    clock.next_stamp()
    s0 = clock.last_ms
    assert param_set(c, "SIM_GPS_DISABLE", 1).param_value == 1
    t = wait_for(c, "STATUSTEXT", lambda m: m.text == "EKF failsafe!", timeout=60.0)
    print(f"EKF failsafe at most {(clock.next_stamp() - s0) / 1000.0:.2f} s after the GPS was cut")
    assert t.severity == mav2.MAV_SEVERITY_CRITICAL
    wait_for(c, "HEARTBEAT", lambda h: h.custom_mode == HOLD, what="HEARTBEAT in HOLD")
    st = wait_for(c, "SYS_STATUS", lambda m: not m.onboard_control_sensors_health & gps)
    assert st.onboard_control_sensors_present & gps
    assert not st.onboard_control_sensors_health & ahrs, "AHRS healthy in EKF failsafe"
    assert wait_for(c, "HEARTBEAT").system_status == mav2.MAV_STATE_CRITICAL

    # Disarmed, the boat refuses to arm while the GPS is out, and says why.
    assert command(c, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == mav2.MAV_RESULT_ACCEPTED
    pre = refused_arming(c)
    print(f"arming refused: {pre}")
    assert pre == "PreArm: GPS 1: Bad fix"
    c.close()
    s.stop()
    assert "EKF failsafe!" in s.log()
