"""A ground station in pymavlink, as the tests drive a boat: connecting as
system 255 component 190, the GCS heartbeat, waiting for a message from a
boat (with a deadline, sending the heartbeat meanwhile), commands with
their ACK, parameter reads and sets, STATUSTEXT chunks put together.

Every helper speaks to boat 0 (system 1) unless given `sysid`."""
import time

import pytest

from support.dialect import mav2, mavutil

BOAT = 1  # system id of boat 0
AUTOPILOT = 1  # its component id

# Rover mode numbers (ArduPilot), and the ones this boat implements.
ROVER_MODES = {
    "MANUAL": 0, "ACRO": 1, "STEERING": 3, "HOLD": 4, "LOITER": 5, "FOLLOW": 6, "SIMPLE": 7,
    "DOCK": 8, "CIRCLE": 9, "AUTO": 10, "RTL": 11, "SMART_RTL": 12, "GUIDED": 15,
}
BOAT_MODES = {"MANUAL", "HOLD", "LOITER", "FOLLOW", "AUTO", "RTL", "GUIDED"}


def connect(url, **kw):
    """A pymavlink connection to `url` as a ground station (255/190)."""
    return mavutil.mavlink_connection(url, source_system=255, source_component=190, **kw)


def gcs_heartbeat(conn):
    conn.mav.heartbeat_send(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, mav2.MAV_STATE_ACTIVE)


def wait_heartbeat(conn, timeout: float = 30.0, sysid: int = BOAT):
    """The next HEARTBEAT from `sysid`, or a test failure (sends nothing)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=deadline - time.monotonic())
        if m is not None and m.get_srcSystem() == sysid:
            return m
    pytest.fail(f"no HEARTBEAT from system {sysid} within {timeout} s")


def wait_for(conn, mtype, cond=lambda m: True, timeout=10.0, what=None, sysid=BOAT):
    """The first `mtype` message from the boat that satisfies `cond`."""
    deadline = time.monotonic() + timeout
    next_hb = 0.0
    while time.monotonic() < deadline:
        if time.monotonic() >= next_hb:
            gcs_heartbeat(conn)
            next_hb = time.monotonic() + 1.0
        m = conn.recv_match(type=mtype, blocking=True, timeout=0.2)
        if m is not None and m.get_srcSystem() == sysid and cond(m):
            return m
    pytest.fail(f"no {what or mtype} from system {sysid} within {timeout} s")


def command(conn, cmd, *params, timeout=5.0, int_frame=None, sysid=BOAT):
    """Sends COMMAND_LONG (or COMMAND_INT when `int_frame` is given) and
    returns the COMMAND_ACK for it, addressed to us."""
    p = list(params) + [0.0] * (7 - len(params))
    if int_frame is None:
        conn.mav.command_long_send(sysid, AUTOPILOT, cmd, 0, *p)
    else:
        conn.mav.command_int_send(sysid, AUTOPILOT, int_frame, cmd, 0, 0, *p[:4], int(p[4]), int(p[5]), p[6])
    return wait_for(
        conn, "COMMAND_ACK",
        lambda a: a.command == cmd and a.target_system == conn.source_system,
        timeout, f"COMMAND_ACK for command {cmd}", sysid,
    )


def param_read(conn, name, timeout=5.0, sysid=BOAT):
    conn.mav.param_request_read_send(sysid, AUTOPILOT, name.encode(), -1)
    return wait_for(conn, "PARAM_VALUE", lambda m: m.param_id == name, timeout, f"PARAM_VALUE {name}",
                    sysid)


def param_set(conn, name, value, timeout=5.0, sysid=BOAT):
    """Sets a parameter; returns the PARAM_VALUE that answers it (the new
    value, or the old one when refused)."""
    conn.mav.param_set_send(sysid, AUTOPILOT, name.encode(), value, mav2.MAV_PARAM_TYPE_REAL32)
    return wait_for(conn, "PARAM_VALUE", lambda m: m.param_id == name, timeout, f"PARAM_VALUE {name}",
                    sysid)


def wait_position_ok(conn, timeout=60.0, sysid=BOAT):
    """Waits until SYS_STATUS says the GPS is present, enabled and healthy
    and HOME_POSITION has arrived (what MAVSDK waits for)."""
    gps = mav2.MAV_SYS_STATUS_SENSOR_GPS
    wait_for(
        conn, "SYS_STATUS",
        lambda m: m.onboard_control_sensors_present & m.onboard_control_sensors_enabled
        & m.onboard_control_sensors_health & gps,
        timeout, "SYS_STATUS with a healthy GPS", sysid,
    )
    return wait_for(conn, "HOME_POSITION", timeout=timeout, sysid=sysid)


class Texts:
    """STATUSTEXT chunks put together by their id."""

    def __init__(self):
        self.parts = {}

    def feed(self, m):
        if m.get_type() != "STATUSTEXT":
            return None
        text = m.text if isinstance(m.text, str) else m.text.decode(errors="replace")
        text = text.rstrip("\x00")
        if getattr(m, "id", 0) == 0:
            return (m.severity, text)
        self.parts.setdefault(m.id, []).append(text)
        if len(text) < 50:
            return (m.severity, "".join(self.parts.pop(m.id)))
        return None
