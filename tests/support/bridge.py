"""`gcs-bridge` between the endpoints a test names, its counters logged
every second; started once it logs that it is routing. The `bridge`
fixture (conftest.py) stops every bridge it started and checks that each
exited cleanly."""
import time

from support.binaries import bridge_bin
from support.procs import Process


class Bridge(Process):
    def __init__(self, tmp_path, endpoints, extra=()):
        super().__init__([bridge_bin(), "--stats-every", "1", *extra, *endpoints],
                         tmp_path / f"bridge-{time.monotonic_ns()}.log", cwd=tmp_path)
        deadline = time.monotonic() + 10
        while "routing between" not in self.log():
            assert self.proc.poll() is None, f"gcs-bridge exited:\n{self.log()}"
            assert time.monotonic() < deadline, f"gcs-bridge did not start:\n{self.log()}"
            time.sleep(0.05)
