"""The boat seen by MAVSDK 4.x (the native binding): it connects, its global
and home positions become usable, telemetry is sane, and arm and hold work."""
import asyncio

import pytest

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from support.aio import autopilot, first

pytestmark = pytest.mark.timeout(180)


async def scenario(port):
    drone = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    system = await autopilot(drone, port)
    tel = TelemetryAsync(system)
    action = ActionAsync(system)

    health = await first(tel.subscribe_health(),
                         lambda h: h.is_global_position_ok and h.is_home_position_ok, 90)
    assert health.is_global_position_ok and health.is_home_position_ok

    pos = await first(tel.subscribe_position())
    assert abs(pos.latitude_deg - 57.05) < 0.01 and abs(pos.longitude_deg - 9.92) < 0.01
    home = await first(tel.subscribe_home())
    assert abs(home.latitude_deg - pos.latitude_deg) < 0.001

    banks = {}
    async def two_banks():
        async for b in tel.subscribe_battery():
            banks[b.id] = b
            if len(banks) == 2:
                return
    await asyncio.wait_for(two_banks(), 20)
    for b in banks.values():
        assert 12.0 < b.voltage_v < 17.2, b.voltage_v  # 4S LiPo
        assert 0.0 <= b.remaining_percent <= 100.0, b.remaining_percent

    await action.arm()
    assert await first(tel.subscribe_armed(), lambda a: a, 10)
    await action.hold()
    assert await first(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 10) == FlightMode.HOLD
    await action.disarm()
    assert await first(tel.subscribe_armed(), lambda a: not a, 10) is False


def test_mavsdk_connects_sees_position_and_battery_arms_and_holds(sitl_run):
    s = sitl_run()
    asyncio.run(scenario(s.udp_out_port(0)))
