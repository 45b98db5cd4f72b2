"""Small helpers for the tests that drive MAVSDK's asyncio API."""
import asyncio
import gc
import traceback

import pytest


async def first(gen, cond=lambda x: True, timeout=60.0):
    """The first item of an async generator that satisfies `cond`."""
    async def take():
        async for x in gen:
            if cond(x):
                return x
    return await asyncio.wait_for(take(), timeout)


async def autopilot(drone, port, where=""):
    """The first autopilot `drone` hears on UDP `port` within 30 s; none
    fails the test (`where` says where it was looked for)."""
    await drone.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = await drone.first_autopilot(timeout_s=30)
    assert system is not None, f"MAVSDK found no autopilot{where}"
    return system


def run(scenario, *args, said=lambda: ""):
    """Runs `scenario(drone, *args)` on a fresh Mavsdk ground station and
    returns what it returns. A failure is re-raised only once every MAVSDK
    object is gone, the System before the Mavsdk instance (MAVSDK aborts the
    process when a System outlives it, as a traceback's frames would make
    it); `said()` is added to its message."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

    drone = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        result = asyncio.run(scenario(drone, *args))
        error = None
    except BaseException:  # noqa: B902 - re-raised below, after the cleanup
        error = traceback.format_exc()
    gc.collect()
    del drone
    gc.collect()
    if error:
        pytest.fail(error + said(), pytrace=False)
    return result
