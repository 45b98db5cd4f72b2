"""The processes the tests start, and free ports for them.

A `Process` writes its stdout and stderr to a log file of the test's and
is stopped with SIGTERM, which the binaries take as a clean stop (tlogs
flushed), then killed if it is still running. `mavproxy` runs MAVProxy
as a script would; `run_mission` runs the `mission` binary to its end.
"""
import signal
import socket
import subprocess
import sys
from pathlib import Path

from support.binaries import mavproxy_bin, mission_bin


def _free(kind: int, port: int) -> bool:
    s = socket.socket(socket.AF_INET, kind)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def free_port_block(kind: int, count: int, stride: int = 1) -> int:
    """A base port such that base + stride*i is free for i < count."""
    for _ in range(200):
        s = socket.socket(socket.AF_INET, kind)
        s.bind(("127.0.0.1", 0))
        base = s.getsockname()[1]
        s.close()
        if base + stride * count >= 65535:
            continue
        if all(_free(kind, base + stride * i) for i in range(count)):
            return base
    raise RuntimeError("no free block of ports")


class Process:
    """`args` running with its output in `log_path`; `proc` is the Popen."""

    def __init__(self, args, log_path: Path, cwd=None):
        self.log_path = Path(log_path)
        with open(self.log_path, "w") as log:
            self.proc = subprocess.Popen([str(a) for a in args], stdout=log,
                                         stderr=subprocess.STDOUT, cwd=cwd)

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout: float = 10.0) -> int:
        """SIGTERM, SIGKILL after `timeout` s; the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode


def mavproxy(tmp_path: Path, master_port: int, *args, unbuffered=False):
    """MAVProxy, non-interactive, on the TCP port `master_port`, its state
    in tmp_path/mavproxy: (the Popen, whose stdout is MAVProxy's output as
    text, and that directory). `unbuffered` (python -u) for a reader of
    its output line by line while it runs."""
    logdir = tmp_path / "mavproxy"
    logdir.mkdir()
    proc = subprocess.Popen(
        [sys.executable, *(["-u"] if unbuffered else []), mavproxy_bin(),
         "--master", f"tcp:127.0.0.1:{master_port}", "--non-interactive",
         "--state-basedir", str(logdir), *args],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True,
        cwd=tmp_path,
    )
    return proc, logdir


def run_mission(*args, timeout=120):
    """`mission ARGS...` run to its end, which must be a success."""
    p = subprocess.run([str(mission_bin()), *map(str, args)], capture_output=True, text=True,
                       timeout=timeout)
    assert p.returncode == 0, f"mission {' '.join(map(str, args))}: exit {p.returncode}\n{p.stderr}"
    return p
