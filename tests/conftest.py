"""Fixtures of the end-to-end tests; what they share is in support/.

`sitl_run` starts `sitl run` (support.sitl) and stops every sitl it
started when the test ends (SIGTERM, so that tlogs are flushed); `bridge`
does the same for `gcs-bridge` (support.bridge) and checks each exited
cleanly; `fleet_dialect` is the fleet dialect as a pymavlink module.
"""
import pytest

# Before support is first imported: its asserts explained as a test's are.
pytest.register_assert_rewrite("support")

from support.bridge import Bridge  # noqa: E402
from support.dialect import load_fleet_dialect  # noqa: E402
from support.sitl import start_sitl  # noqa: E402


@pytest.fixture
def sitl_run(tmp_path):
    """Factory: `sitl_run(ships=1, speedup="1", extra=[...])`; every sitl it
    started is stopped when the test ends."""
    started = []

    def start(**kw):
        s = start_sitl(tmp_path, **kw)
        started.append(s)
        return s

    yield start
    for s in started:
        s.stop()


@pytest.fixture
def bridge(tmp_path):
    """Factory: `bridge(*endpoints, extra=[...])`; every bridge it started
    is stopped when the test ends, and must exit with 0 and no panic."""
    started = []

    def start(*endpoints, extra=()):
        b = Bridge(tmp_path, endpoints, extra)
        started.append(b)
        return b

    yield start
    for b in started:
        code = b.stop()
        assert code == 0, f"gcs-bridge exited with {code}:\n{b.log()}"
        assert "panicked" not in b.log()


@pytest.fixture(scope="session")
def fleet_dialect(tmp_path_factory):
    """The fleet dialect as a pymavlink module (support.dialect)."""
    return load_fleet_dialect(tmp_path_factory.mktemp("dialect"))
