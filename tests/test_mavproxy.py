"""The boat under MAVProxy, run non-interactively as a script would: it sees
the boat, downloads every parameter (MAVLink FTP is refused at once, so it
falls back to PARAM_REQUEST_LIST without waiting) and switches its mode."""
import time

import pytest

from support.gcs import wait_heartbeat
from support.procs import mavproxy

pytestmark = pytest.mark.timeout(180)


def test_mavproxy_sees_the_boat_reads_parameters_and_switches_mode(sitl_run, tmp_path):
    s = sitl_run()
    watch = s.udp_listen()
    wait_heartbeat(watch)
    # `mode` needs the vehicle type from a heartbeat first: repeat it until it takes.
    proc, logdir = mavproxy(tmp_path, s.tcp_port(0), "--cmd", "repeat add 2 mode MANUAL")
    try:
        deadline = time.monotonic() + 60
        manual = False
        while time.monotonic() < deadline and not manual:
            hb = watch.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
            manual = hb is not None and hb.get_srcSystem() == 1 and hb.custom_mode == 0
        assert manual, "the boat never reported MANUAL"
        parm = logdir / "mav.parm"
        while time.monotonic() < deadline and not parm.exists():
            time.sleep(0.2)
    finally:
        proc.terminate()
        out = proc.communicate(timeout=20)[0]
        watch.close()
    assert "Detected vehicle 1:1" in out, out
    assert "Got COMMAND_ACK: DO_SET_MODE: ACCEPTED" in out, out
    assert "Received" in out and "parameters" in out, out
    lines = [l for l in parm.read_text().splitlines() if l.strip() and not l.startswith("#")]
    names = {l.split()[0] for l in lines}
    assert {"SYSID_THISMAV", "WP_SPEED", "FOLL_ENABLE", "FOLL_OFS_TYPE"} <= names
    assert len(lines) > 30
    assert "fence breach" not in out
