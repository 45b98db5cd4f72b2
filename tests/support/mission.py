"""The MAVLink mission protocol from the ground station's side, written with
pymavlink as a script would: upload and download of mission, fence and rally
plans, items as plain dicts of MISSION_ITEM_INT fields, and an exact
(bitwise for floats) comparison of two plans.

Every wait is for a message with a deadline; the trace of what was received
is kept so that a failure says what the boat actually sent.
"""
import math
import struct
import time

from support.dialect import mav2
from support.gcs import AUTOPILOT, BOAT, gcs_heartbeat

MISSION, FENCE, RALLY = 0, 1, 2
HOME = (57.0500, 9.9200)  # the boat's start (sitl default), degrees

FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3",
          "param4", "x", "y", "z", "mission_type")
FLOAT_FIELDS = {"param1", "param2", "param3", "param4", "z"}
NAN = float("nan")


class ProtocolError(AssertionError):
    """The transfer did not complete; the message names the last messages seen."""


def f32_bits(v: float) -> int:
    """The float32 bit pattern of `v` (so NaN compares equal to itself)."""
    return struct.unpack("<I", struct.pack("<f", v))[0]


def item(seq, lat_deg, lon_deg, alt_m=0.0, command=mav2.MAV_CMD_NAV_WAYPOINT,
         frame=mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT, params=(0.0, 0.0, 0.0, NAN), current=0,
         autocontinue=1, mission_type=MISSION):
    """A MISSION_ITEM_INT as a dict (x/y in degE7)."""
    return dict(seq=seq, frame=frame, command=command, current=current,
                autocontinue=autocontinue, param1=params[0], param2=params[1],
                param3=params[2], param4=params[3], x=round(lat_deg * 1e7),
                y=round(lon_deg * 1e7), z=alt_m, mission_type=mission_type)


def offset(lat_deg, lon_deg, north_m, east_m):
    """A point `north_m`, `east_m` from (lat, lon), spherical Earth (close
    enough for test geometry of a few km)."""
    r = 6378137.0
    return (lat_deg + math.degrees(north_m / r),
            lon_deg + math.degrees(east_m / (r * math.cos(math.radians(lat_deg)))))


def survey_mission(n_waypoints, home=HOME, spacing_m=20.0, row=25):
    """Home at seq 0 (frame 0, as QGC and ArduPilot scripts send it), then a
    lawnmower of `n_waypoints` waypoints in frame 3 near home, with varied
    parameters: hold times, acceptance radii, NaN yaw (QGC's "default")."""
    items = [item(0, *home, alt_m=0.0, frame=mav2.MAV_FRAME_GLOBAL, params=(0, 0, 0, 0))]
    for i in range(n_waypoints):
        r, c = divmod(i, row)
        if r % 2:
            c = row - 1 - c
        lat, lon = offset(*home, 30.0 + r * spacing_m, -240.0 + c * spacing_m)
        yaw = NAN if i % 3 else float(i % 360)
        items.append(item(i + 1, lat, lon, alt_m=0.0,
                          params=(float(i % 5), 2.0 + (i % 4) * 0.5, 0.0, yaw)))
    return items


def to_item_int(m):
    return {f: getattr(m, f) for f in FIELDS}


def diff(sent, got):
    """The differences between two item lists, as readable strings."""
    out = []
    if len(sent) != len(got):
        out.append(f"count {len(sent)} != {len(got)}")
    for a, b in zip(sent, got):
        for f in FIELDS:
            x, y = a[f], b[f]
            same = f32_bits(x) == f32_bits(y) if f in FLOAT_FIELDS else x == y
            if not same:
                out.append(f"seq {a['seq']} {f}: sent {x!r}, got {y!r}")
    return out


class Trace:
    """The last messages of a transfer, for failure messages."""

    def __init__(self, size=30):
        self.size = size
        self.seen = []

    def add(self, m):
        self.seen.append(str(m))
        del self.seen[:-self.size]

    def __str__(self):
        return "\n  ".join(["last messages:"] + self.seen)


def _recv(conn, types, deadline, trace, hb, boat=BOAT):
    """The next of `types` from `boat` before `deadline`, or None;
    keeps sending GCS heartbeats once a second."""
    while time.monotonic() < deadline:
        if time.monotonic() >= hb[0]:
            gcs_heartbeat(conn)
            hb[0] = time.monotonic() + 1.0
        m = conn.recv_match(type=types, blocking=True,
                            timeout=max(0.01, min(0.2, deadline - time.monotonic())))
        if m is not None and m.get_srcSystem() == boat:
            trace.add(m)
            return m
    return None


def upload(conn, items, mission_type=MISSION, answer_plain=True, answer_int=True,
           float_items=False, timeout=60.0, boat=BOAT):
    """Uploads `items`; returns (MISSION_ACK, stats). The boat drives the
    transfer: every request is answered with the item it names (as
    MISSION_ITEM when `float_items`, else MISSION_ITEM_INT). A script that
    knows only the plain MISSION_REQUEST sets `answer_int=False`."""
    trace, hb = Trace(), [0.0]
    stats = {"MISSION_REQUEST": 0, "MISSION_REQUEST_INT": 0}
    conn.mav.mission_count_send(boat, AUTOPILOT, len(items), mission_type)
    deadline = time.monotonic() + timeout
    while True:
        m = _recv(conn, ["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], deadline, trace,
                  hb, boat)
        if m is None:
            raise ProtocolError(f"upload of {len(items)} items timed out\n  {trace}")
        if m.target_system != conn.source_system or m.mission_type != mission_type:
            continue
        kind = m.get_type()
        if kind == "MISSION_ACK":
            return m, stats
        stats[kind] += 1
        if (kind == "MISSION_REQUEST" and not answer_plain) or (
                kind == "MISSION_REQUEST_INT" and not answer_int):
            continue
        if m.seq >= len(items):
            raise ProtocolError(f"boat requested seq {m.seq} of {len(items)}\n  {trace}")
        send_item(conn, items[m.seq], float_items, boat)


def send_item(conn, it, float_items=False, boat=BOAT):
    p = (it["param1"], it["param2"], it["param3"], it["param4"])
    if float_items:
        conn.mav.mission_item_send(boat, AUTOPILOT, it["seq"], it["frame"], it["command"],
                                   it["current"], it["autocontinue"], *p, it["x"] / 1e7,
                                   it["y"] / 1e7, it["z"], it["mission_type"])
    else:
        conn.mav.mission_item_int_send(boat, AUTOPILOT, it["seq"], it["frame"], it["command"],
                                       it["current"], it["autocontinue"], *p, it["x"], it["y"],
                                       it["z"], it["mission_type"])


def download(conn, mission_type=MISSION, timeout=60.0, retry_s=0.5, boat=BOAT):
    """Downloads a plan with MISSION_REQUEST_LIST and MISSION_REQUEST_INT
    (re-requesting after `retry_s` without an answer), acknowledges it and
    returns the items as dicts."""
    trace, hb = Trace(), [0.0]
    deadline = time.monotonic() + timeout
    count = None
    while count is None:
        conn.mav.mission_request_list_send(boat, AUTOPILOT, mission_type)
        m = _recv(conn, "MISSION_COUNT", min(deadline, time.monotonic() + retry_s * 4), trace, hb,
                  boat)
        if m is not None and m.target_system == conn.source_system and m.mission_type == mission_type:
            count = m.count
        elif time.monotonic() >= deadline:
            raise ProtocolError(f"no MISSION_COUNT\n  {trace}")
    items = []
    while len(items) < count:
        seq = len(items)
        conn.mav.mission_request_int_send(boat, AUTOPILOT, seq, mission_type)
        m = _recv(conn, "MISSION_ITEM_INT", min(deadline, time.monotonic() + retry_s), trace, hb,
                  boat)
        if m is not None and m.seq == seq and m.mission_type == mission_type:
            items.append(to_item_int(m))
        elif time.monotonic() >= deadline:
            raise ProtocolError(f"download stuck at seq {seq} of {count}\n  {trace}")
    conn.mav.mission_ack_send(boat, AUTOPILOT, mav2.MAV_MISSION_ACCEPTED, mission_type)
    return items


def result_name(ack):
    return mav2.enums["MAV_MISSION_RESULT"][ack.type].name
