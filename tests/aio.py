"""Small helpers for the tests that drive MAVSDK's asyncio API."""
import asyncio


async def first(gen, cond=lambda x: True, timeout=60.0):
    """The first item of an async generator that satisfies `cond`."""
    async def take():
        async for x in gen:
            if cond(x):
                return x
    return await asyncio.wait_for(take(), timeout)
