"""The mission protocol against `sitl run` with pymavlink, as ground-station
scripts use it: a 500-item mission round trip (every field, NaN bitwise), an
ArduPilot-style script that knows only the plain MISSION_REQUEST and the
float MISSION_ITEM, and fence and rally plans beside the mission."""
import pytest

from support.dialect import mav2
from support.gcs import wait_heartbeat
from support.mission import (FENCE, HOME, MISSION, RALLY, diff, download, item, offset, result_name,
                             survey_mission, upload)

pytestmark = pytest.mark.timeout(180)


def test_500_item_mission_round_trip_is_identical(sitl_run):
    s = sitl_run()
    c = s.tcp()
    wait_heartbeat(c)
    sent = survey_mission(499)
    assert len(sent) == 500
    ack, stats = upload(c, sent)
    assert result_name(ack) == "MAV_MISSION_ACCEPTED", ack
    # The boat asks with MISSION_REQUEST_INT for a client that answers it.
    assert stats["MISSION_REQUEST_INT"] >= 500, stats
    got = download(c)
    assert diff(sent, got) == []
    c.close()


def test_ardupilot_style_script_waiting_for_plain_mission_request(sitl_run):
    s = sitl_run()
    c = s.tcp()
    wait_heartbeat(c)
    sent = survey_mission(30)
    ack, stats = upload(c, sent, answer_int=False, float_items=True)
    assert result_name(ack) == "MAV_MISSION_ACCEPTED", ack
    assert stats["MISSION_REQUEST"] >= len(sent), stats
    got = download(c)
    assert len(got) == len(sent)
    for a, b in zip(sent, got):
        # A float latitude carries about 7 significant digits: within 1e-5 deg (~1 m).
        assert abs(a["x"] - b["x"]) <= 100 and abs(a["y"] - b["y"]) <= 100, (a, b)
        assert (a["command"], a["frame"], a["param1"], a["param2"]) == (
            b["command"], b["frame"], b["param1"], b["param2"])
    c.close()


def fence_plan():
    """An inclusion polygon of 5 vertices around home, an exclusion circle
    (a pillar) inside it and a return point, all in frame 0 as QGC sends them."""
    north, east = [-200, -200, 300, 400, 300], [-300, 300, 350, 0, -350]
    items = [
        item(i, *offset(*HOME, n, e), command=mav2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
             frame=mav2.MAV_FRAME_GLOBAL, params=(5.0, 0.0, 0.0, 0.0), mission_type=FENCE)
        for i, (n, e) in enumerate(zip(north, east))
    ]
    items.append(item(5, *offset(*HOME, 100, 50), command=mav2.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                      frame=mav2.MAV_FRAME_GLOBAL, params=(12.5, 0.0, 0.0, 0.0), mission_type=FENCE))
    items.append(item(6, *offset(*HOME, 10, 10), command=mav2.MAV_CMD_NAV_FENCE_RETURN_POINT,
                      frame=mav2.MAV_FRAME_GLOBAL, params=(0.0, 0.0, 0.0, 0.0), mission_type=FENCE))
    return items


def rally_plan():
    return [
        item(i, *offset(*HOME, n, e), command=mav2.MAV_CMD_NAV_RALLY_POINT,
             frame=mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT, params=(0.0, 0.0, 0.0, 0.0),
             mission_type=RALLY)
        for i, (n, e) in enumerate([(0, 40), (150, -120), (-80, 60)])
    ]


def test_fence_and_rally_round_trip_beside_the_mission(sitl_run):
    s = sitl_run()
    c = s.tcp()
    wait_heartbeat(c)
    mission = survey_mission(10)
    fence, rally = fence_plan(), rally_plan()
    for t, plan in ((MISSION, mission), (FENCE, fence), (RALLY, rally)):
        ack, _ = upload(c, plan, mission_type=t)
        assert result_name(ack) == "MAV_MISSION_ACCEPTED", (t, ack)
        assert ack.mission_type == t
    # Each type has its own store: the three come back as uploaded.
    assert diff(fence, download(c, FENCE)) == []
    assert diff(rally, download(c, RALLY)) == []
    assert diff(mission, download(c, MISSION)) == []
    c.close()


def test_refused_fence_leaves_the_previous_one(sitl_run):
    s = sitl_run()
    c = s.tcp()
    wait_heartbeat(c)
    fence = fence_plan()
    assert result_name(upload(c, fence, mission_type=FENCE)[0]) == "MAV_MISSION_ACCEPTED"
    bad = fence_plan()
    bad[2]["x"] = 95 * 10**7  # latitude 95 degrees
    ack, _ = upload(c, bad, mission_type=FENCE)
    assert result_name(ack) == "MAV_MISSION_INVALID_PARAM5_X", ack
    assert diff(fence, download(c, FENCE)) == []
    c.close()
