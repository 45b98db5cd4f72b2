"""Writes the byte stream that the Rust frame decoder test replays.

    python tests/gen_capture.py link/src/frame/pymavlink_capture.bin

Every frame is encoded by pymavlink itself (ardupilotmega dialect, MAVLink 2),
so the decoder is checked against an independent implementation: seven plain
frames, one signed HEARTBEAT and one MAVLink 1 HEARTBEAT (which our decoder
accepts, as ArduPilot does). `test_capture_is_current` in tests/test_link.py checks that
the committed file is what this script writes.
"""
import sys

from support.dialect import mav1, mav2


class _Sink:
    def __init__(self):
        self.data = bytearray()

    def write(self, b):
        self.data += b


def capture() -> bytes:
    sink = _Sink()
    m = mav2.MAVLink(sink, srcSystem=255, srcComponent=190)
    m.heartbeat_send(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    m.command_long_send(1, 1, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0)
    m.param_set_send(1, 1, b"WP_RADIUS", 3.5, mav2.MAV_PARAM_TYPE_REAL32)
    m.mission_item_int_send(
        1, 1, 1, mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav2.MAV_CMD_NAV_WAYPOINT,
        0, 1, 0, 2.0, 0, float("nan"), 570500000, 99200000, 0.0,
    )
    m.system_time_send(1_700_000_000_000_000, 4242)
    m.statustext_send(mav2.MAV_SEVERITY_INFO, b"captured by pymavlink")
    m.battery_status_send(
        0, mav2.MAV_BATTERY_FUNCTION_ALL, mav2.MAV_BATTERY_TYPE_LIPO, 2500,
        [4100, 4110, 4090, 4105] + [65535] * 6, 1230, 800, -1, 87,
    )
    # A signed frame: fixed key and timestamp so the file is reproducible.
    m.signing.secret_key = bytes(range(32))
    m.signing.link_id = 1
    m.signing.timestamp = 123456789
    m.signing.sign_outgoing = True
    m.heartbeat_send(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    m1 = mav1.MAVLink(sink, srcSystem=255, srcComponent=190)
    m1.heartbeat_send(mav1.MAV_TYPE_GCS, mav1.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    return bytes(sink.data)


if __name__ == "__main__":
    with open(sys.argv[1], "wb") as f:
        f.write(capture())
