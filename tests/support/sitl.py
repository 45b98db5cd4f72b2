"""`sitl run` for a test: a temporary state directory and ports of its own
(so tests run beside another sitl, or each other), started by
`start_sitl`, which waits until the first boat's HEARTBEAT arrives on the
UDP port it sends to. The `sitl_run` fixture (conftest.py) stops every
sitl it started when the test ends."""
import socket
import time
from pathlib import Path

import pytest

from support.binaries import sitl_bin
from support.dialect import mavutil
from support.gcs import connect
from support.procs import Process, free_port_block


class Sitl(Process):
    """A running `sitl run` and the ports its boats use."""

    def __init__(self, args, log_path, cwd, ships, tcp_base, udp_out_base, udp_bind_base,
                 gcs_port, state_dir, tlog_dir):
        self.args = args
        self.ships = ships
        self.tcp_base = tcp_base
        self.udp_out_base = udp_out_base
        self.udp_bind_base = udp_bind_base
        self.gcs_port = gcs_port
        self.state_dir = state_dir
        self.tlog_dir = tlog_dir
        super().__init__(args, log_path, cwd)

    def tcp_port(self, i: int = 0) -> int:
        return self.tcp_base + 10 * i

    def udp_out_port(self, i: int = 0) -> int:
        return self.udp_out_base + (i if i < 10 else i + 10)

    def udp_bind_port(self, i: int = 0) -> int:
        return self.udp_bind_base + i

    def tcp(self, i: int = 0, **kw):
        """A pymavlink connection to boat i's TCP server (source 255/190)."""
        return connect(f"tcp:127.0.0.1:{self.tcp_port(i)}", **kw)

    def udp_listen(self, i: int = 0, **kw):
        """A pymavlink connection on the UDP port boat i sends to."""
        return connect(f"udpin:127.0.0.1:{self.udp_out_port(i)}", **kw)

    def tlog(self, sysid: int = 1) -> Path:
        """The newest tlog of boat `sysid` (one file per start)."""
        logs = sorted(self.tlog_dir.glob(f"sys{sysid:03}-*.tlog"))
        if not logs:
            pytest.fail(f"no tlog of system {sysid} in {self.tlog_dir}")
        return logs[-1]

    def stop(self, timeout: float = 15.0) -> int:
        return super().stop(timeout)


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
    s = Sitl(args, log_path, tmp_path, ships, tcp_base, udp_out_base, udp_bind_base, gcs_port,
             state_dir, tlog_dir)
    if listener is not None:
        try:
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                if s.proc.poll() is not None:
                    pytest.fail(f"sitl exited with {s.proc.returncode}:\n{s.log()}")
                if listener.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5):
                    break
            else:
                s.stop()
                pytest.fail(f"sitl sent no HEARTBEAT within 30 s:\n{s.log()}")
        finally:
            listener.close()
    return s
