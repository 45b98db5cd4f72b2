"""Fixtures that run the real `sitl` binary for the end-to-end tests.

`sitl_run` starts `sitl run` with a temporary state directory and ports of
its own (so tests run beside another sitl, or each other), waits until the
first boat's HEARTBEAT arrives on the UDP port it sends to, and stops the
process at the end of the test (SIGTERM, so that tlogs are flushed).

The binary is `$SITL_BIN`, or target/release/sitl of this repository.
"""
import signal
import socket
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from support.binaries import sitl_bin
from support.dialect import load_fleet_dialect, mavutil

ROOT = Path(__file__).resolve().parent.parent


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


@dataclass
class Sitl:
    """A running `sitl run` and the ports its boats use."""

    proc: subprocess.Popen
    ships: int
    tcp_base: int
    udp_out_base: int
    udp_bind_base: int
    gcs_port: int
    state_dir: Path
    tlog_dir: Path
    log_path: Path
    args: list = field(default_factory=list)

    def tcp_port(self, i: int = 0) -> int:
        return self.tcp_base + 10 * i

    def udp_out_port(self, i: int = 0) -> int:
        return self.udp_out_base + (i if i < 10 else i + 10)

    def udp_bind_port(self, i: int = 0) -> int:
        return self.udp_bind_base + i

    def tcp(self, i: int = 0, **kw):
        """A pymavlink connection to boat i's TCP server (source 255/190)."""
        return mavutil.mavlink_connection(
            f"tcp:127.0.0.1:{self.tcp_port(i)}", source_system=255, source_component=190, **kw
        )

    def udp_listen(self, i: int = 0, **kw):
        """A pymavlink connection on the UDP port boat i sends to."""
        return mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{self.udp_out_port(i)}", source_system=255, source_component=190, **kw
        )

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def tlog(self, sysid: int = 1) -> Path:
        """The newest tlog of boat `sysid` (one file per start)."""
        logs = sorted(self.tlog_dir.glob(f"sys{sysid:03}-*.tlog"))
        if not logs:
            pytest.fail(f"no tlog of system {sysid} in {self.tlog_dir}")
        return logs[-1]

    def stop(self, timeout: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode


def wait_heartbeat(conn, timeout: float = 30.0, sysid: int = 1):
    """The next HEARTBEAT from `sysid`, or a test failure."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=deadline - time.monotonic())
        if m is not None and m.get_srcSystem() == sysid:
            return m
    pytest.fail(f"no HEARTBEAT from system {sysid} within {timeout} s")


def start_sitl(tmp_path: Path, ships: int = 1, speedup: str = "1", extra=(), state_dir=None,
               wait: bool = True, tcp_base=None) -> Sitl:
    tcp_base = tcp_base or free_port_block(socket.SOCK_STREAM, ships, 10)
    udp_out_base = free_port_block(socket.SOCK_DGRAM, ships + (10 if ships > 10 else 0))
    udp_bind_base = free_port_block(socket.SOCK_DGRAM, ships)
    gcs_port = free_port_block(socket.SOCK_DGRAM, 1)
    state_dir = Path(state_dir or tmp_path / "state")
    tlog_dir = tmp_path / "tlog"
    log_path = tmp_path / f"sitl-{time.monotonic_ns()}.log"
    args = [
        str(sitl_bin()), "run",
        "--ships", str(ships),
        "--speedup", str(speedup),
        "--state-dir", str(state_dir),
        "--tlog", str(tlog_dir),
        "--bind", "127.0.0.1",
        "--tcp-base-port", str(tcp_base),
        "--udp-base-port", str(udp_out_base),
        "--udp-bind-base-port", str(udp_bind_base),
        "--gcs", f"127.0.0.1:{gcs_port}",
        *extra,
    ]
    # Listen before the boats start, so the first heartbeat is not missed.
    listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{udp_out_base}") if wait else None
    log = open(log_path, "w")
    proc = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path)
    log.close()
    s = Sitl(proc, ships, tcp_base, udp_out_base, udp_bind_base, gcs_port, state_dir, tlog_dir,
             log_path, args)
    if listener is not None:
        try:
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                if proc.poll() is not None:
                    pytest.fail(f"sitl exited with {proc.returncode}:\n{s.log()}")
                if listener.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5):
                    break
            else:
                s.stop()
                pytest.fail(f"sitl sent no HEARTBEAT within 30 s:\n{s.log()}")
        finally:
            listener.close()
    return s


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


@pytest.fixture(scope="session")
def fleet_dialect(tmp_path_factory):
    """The fleet dialect as a pymavlink module (support.dialect)."""
    return load_fleet_dialect(tmp_path_factory.mktemp("dialect"))
