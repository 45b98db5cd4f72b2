"""MAVProxy, run non-interactively as a script would, loads a `QGC WPL 110`
`.waypoints` file onto the boat with `wp load`; a pymavlink download then
finds exactly the file's items on the boat."""
import subprocess
import threading
import time
from pathlib import Path

import pytest

from support.gcs import wait_heartbeat
from support.mission import HOME, diff, download, item, offset
from support.procs import mavproxy

pytestmark = pytest.mark.timeout(180)


def waypoints_file(path: Path, n: int):
    """Home (frame 0) then `n` waypoints in frame 3 with hold times and
    acceptance radii, as Mission Planner writes them; returns the items."""
    items = [item(0, *HOME, alt_m=0.0, frame=0, params=(0, 0, 0, 0), current=1)]
    for i in range(n):
        lat, lon = offset(*HOME, 40.0 + 15.0 * (i // 5), -30.0 + 15.0 * (i % 5))
        items.append(item(i + 1, lat, lon, alt_m=0.0, frame=3,
                          params=(float(i % 3), 2.5, 0.0, 0.0)))
    lines = ["QGC WPL 110"]
    for it in items:
        lines.append("\t".join([
            str(it["seq"]), str(it["current"]), str(it["frame"]), str(it["command"]),
            *(f"{it[p]:.8f}" for p in ("param1", "param2", "param3", "param4")),
            f"{it['x'] / 1e7:.7f}", f"{it['y'] / 1e7:.7f}", f"{it['z']:.6f}",
            str(it["autocontinue"])]))
    path.write_text("\n".join(lines) + "\n")
    return items


class Output:
    """MAVProxy's output, read on a thread, with a wait for a line."""

    def __init__(self, proc):
        self.lines = []
        self.cond = threading.Condition()
        self.thread = threading.Thread(target=self._read, args=(proc,), daemon=True)
        self.thread.start()

    def _read(self, proc):
        for line in proc.stdout:
            with self.cond:
                self.lines.append(line.rstrip("\n"))
                self.cond.notify_all()

    def wait(self, text, timeout):
        deadline = time.monotonic() + timeout
        with self.cond:
            while not any(text in l for l in self.lines):
                left = deadline - time.monotonic()
                if left <= 0:
                    pytest.fail(f"MAVProxy never printed {text!r}:\n" + "\n".join(self.lines))
                self.cond.wait(left)

    def text(self):
        with self.cond:
            return "\n".join(self.lines)


def test_mavproxy_wp_load_of_a_waypoints_file(sitl_run, tmp_path):
    s = sitl_run()
    wpfile = tmp_path / "lawn.waypoints"
    sent = waypoints_file(wpfile, 20)
    proc, _ = mavproxy(tmp_path, s.tcp_port(0), "--cmd", f"repeat add 4 wp load {wpfile}",
                       unbuffered=True)
    # MAVProxy lists the boat's (empty) mission when it first hears it, which
    # empties a plan loaded before that: `wp load` is repeated until it takes.
    out = Output(proc)
    try:
        out.wait(f"Loaded {len(sent)} waypoints from {wpfile}", 60)
        out.wait(f"Loaded {len(sent)} waypoints in", 60)
        out.wait("Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 30)
        out.wait(f"Sent all {len(sent)} waypoints", 5)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    text = out.text()
    assert "Detected vehicle 1:1" in text, text
    c = s.tcp()
    wait_heartbeat(c)
    got = download(c)
    c.close()
    # MAVProxy turns the file's degrees into degE7 with int(), truncating:
    # positions agree to 1e-7 degree (1 cm), every other field exactly
    # (`current` aside, which MAVProxy sets itself).
    assert len(got) == len(sent)
    for a, b in zip(sent, got):
        assert abs(a["x"] - b["x"]) <= 1 and abs(a["y"] - b["y"]) <= 1, (a, b)
        b["x"], b["y"], b["current"] = a["x"], a["y"], a["current"]
    assert diff(sent, got) == []
