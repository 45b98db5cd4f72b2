"""A mission from MAVSDK 4.x (the native binding) against `sitl run`: it
uploads three close waypoints (MAVSDK's shape: no home item, the first
waypoint at seq 0 marked current), downloads them back identical, arms,
starts the mission and follows its progress to the last item, at a speedup
so that the sail takes seconds of wall time."""
import asyncio
import math

import pytest
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from support.aio import autopilot, first, run
from support.mission import offset

pytestmark = pytest.mark.timeout(240)

SPEEDUP = "10"


def waypoint(lat, lon):
    # No speed: with speed_m_s set MAVSDK 4.1 sends only DO_CHANGE_SPEED items.
    return MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=0.0,
                       is_fly_through=True, acceptance_radius_m=3.0)


def metres(a, b):
    """Distance between two (lat, lon) in m (equirectangular, short range)."""
    dn = math.radians(b[0] - a[0]) * 6378137.0
    de = math.radians(b[1] - a[1]) * 6378137.0 * math.cos(math.radians(a[0]))
    return math.hypot(dn, de)


async def scenario(drone, port, expect_finished):
    system = await autopilot(drone, port)
    tel, action = TelemetryAsync(system), ActionAsync(system)
    mission, raw = MissionAsync(system), MissionRawAsync(system)

    await first(tel.subscribe_health(),
                lambda h: h.is_global_position_ok and h.is_home_position_ok, 90)
    pos = await first(tel.subscribe_position())
    here = (pos.latitude_deg, pos.longitude_deg)
    # Three waypoints 20 m apart ahead of the boat (a dog-leg).
    legs = [(20, 0), (20, 20), (40, 20)]
    points = [offset(*here, n, e) for n, e in legs]
    assert 15 < metres(points[0], points[1]) < 25 and 15 < metres(points[1], points[2]) < 25
    plan = MissionPlan([waypoint(*p) for p in points])
    await mission.upload_mission(plan)

    back = await mission.download_mission()
    assert len(back.mission_items) == 3
    for sent, got in zip(plan.mission_items, back.mission_items):
        assert abs(got.latitude_deg - sent.latitude_deg) < 1e-7
        assert abs(got.longitude_deg - sent.longitude_deg) < 1e-7
        assert got.is_fly_through == sent.is_fly_through
        assert abs(got.acceptance_radius_m - sent.acceptance_radius_m) < 1e-6
    # The raw items: MAVSDK's shape (seq 0 is the first waypoint, current,
    # relative frame) stored and echoed as sent.
    items = await raw.download_mission()
    assert [i.command for i in items] == [16, 16, 16]
    frames = [i.frame for i in items]
    assert items[0].current == 1 and frames[0] in (3, 6) and len(set(frames)) == 1, frames
    assert [(i.x, i.y) for i in items] == [(round(p[0] * 1e7), round(p[1] * 1e7)) for p in points]

    await action.arm()
    assert await first(tel.subscribe_armed(), lambda a: a, 10)
    progress = []

    async def watch(target):
        async for p in mission.subscribe_mission_progress():
            progress.append((p.current, p.total))
            if (p.current, p.total) == target:
                return p

    on_last = asyncio.ensure_future(watch((2, 3)))
    await mission.start_mission()
    assert await first(tel.subscribe_flight_mode(), lambda m: m == FlightMode.MISSION, 10)
    # Progress goes through every waypoint (MAVSDK's first one included) to
    # the last, and the boat sails onto it.
    await asyncio.wait_for(on_last, 60)
    assert [c for c, t in progress if t == 3][:3] == [0, 1, 2], progress
    end = await first(tel.subscribe_position(),
                      lambda p: metres((p.latitude_deg, p.longitude_deg), points[-1]) < 5.0, 30)
    assert metres((end.latitude_deg, end.longitude_deg), points[-1]) < 5.0
    if expect_finished:
        # MAVSDK's own end-of-mission signal: progress current == total.
        try:
            done = await first(mission.subscribe_mission_progress(), lambda p: p.current == 3, 20)
        except asyncio.TimeoutError:
            pytest.fail(f"MAVSDK never reported the mission finished: progress {progress}")
        assert done.total == 3
        assert await mission.is_mission_finished()
    await action.disarm()


def test_mavsdk_uploads_downloads_and_sails_a_mission(sitl_run):
    s = sitl_run(speedup=SPEEDUP)
    run(scenario, s.udp_out_port(0), False)


# MAVSDK 4.1 calls a mission finished only when MISSION_CURRENT says
# mission_state MISSION_STATE_COMPLETE (5); MISSION_ITEM_REACHED of the last
# item is not enough (checked against a scripted vehicle: state 5 gives
# progress 3/3 and is_mission_finished, state ACTIVE never does).
def test_mavsdk_sees_the_mission_finished(sitl_run):
    s = sitl_run(speedup=SPEEDUP)
    run(scenario, s.udp_out_port(0), True)
