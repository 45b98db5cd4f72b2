"""Our own client against `sitl run`: a survey planned by `mission survey`
goes up with `mission upload --to tcp:...` and comes back with `mission
download --from ...`, the same plan (mission items, planned home, the
survey area's fence); the boat holds it as pymavlink sees it."""
import json
import math
import socket
import subprocess

import pytest

from support import ROOT
from support.binaries import mission_bin
from support.gcs import wait_heartbeat
from support.mission import FENCE, MISSION, download
from support.procs import free_port_block, run_mission

pytestmark = pytest.mark.timeout(180)

AREA = ROOT / "mission" / "tests" / "data" / "harbour.geojson"


def same_number(a, b, tol):
    if a is None or b is None:  # QGC writes NaN as null
        return a is None and b is None
    return abs(a - b) <= tol * max(1.0, abs(a))


def assert_same_items(sent, got):
    assert len(sent) == len(got), (len(sent), len(got))
    for i, (a, b) in enumerate(zip(sent, got)):
        assert (a["command"], a["frame"], a["autoContinue"]) == (
            b["command"], b["frame"], b["autoContinue"]), (i, a, b)
        # Parameters travel as float32, positions as degE7.
        for k, (x, y) in enumerate(zip(a["params"], b["params"])):
            tol = 1e-7 if k in (4, 5) else 1e-6
            assert same_number(x, y, tol), (i, k, a["params"], b["params"])


def test_survey_plan_upload_and_download_with_the_mission_tool(sitl_run, tmp_path):
    plan = tmp_path / "harbour.plan"
    run_mission("survey", "--area", AREA, "--spacing", 20, "--out", plan)
    sent = json.loads(plan.read_text())
    assert len(sent["mission"]["items"]) > 100
    s = sitl_run()
    addr = f"tcp:127.0.0.1:{s.tcp_port(0)}"
    run_mission("upload", "--to", addr, plan)
    out = tmp_path / "back.plan"
    run_mission("download", "--from", addr, out)
    got = json.loads(out.read_text())

    assert_same_items(sent["mission"]["items"], got["mission"]["items"])
    for x, y in zip(sent["mission"]["plannedHomePosition"], got["mission"]["plannedHomePosition"]):
        assert same_number(x, y, 1e-7)
    polys_sent = sent["geoFence"]["polygons"]
    polys_got = got["geoFence"]["polygons"]
    assert len(polys_sent) == len(polys_got) == 1
    for a, b in zip(polys_sent, polys_got):
        assert a["inclusion"] == b["inclusion"]
        assert len(a["polygon"]) == len(b["polygon"])
        for p, q in zip(a["polygon"], b["polygon"]):
            assert math.dist(p, q) < 2e-7, (p, q)
    assert got["rallyPoints"]["points"] == []

    # On the boat: home at seq 0, then every item of the plan; the fence's vertices.
    c = s.tcp()
    wait_heartbeat(c)
    items = download(c, MISSION)
    fence = download(c, FENCE)
    c.close()
    assert len(items) == len(sent["mission"]["items"]) + 1
    assert [it["command"] for it in items[1:]] == [it["command"] for it in sent["mission"]["items"]]
    assert len(fence) == len(polys_sent[0]["polygon"])


def test_upload_to_a_port_nobody_listens_on_fails_clearly(tmp_path):
    plan = tmp_path / "harbour.plan"
    run_mission("survey", "--area", AREA, "--spacing", 40, "--out", plan)
    port = free_port_block(socket.SOCK_STREAM, 1)
    p = subprocess.run([str(mission_bin()), "upload", "--to", f"tcp:127.0.0.1:{port}", str(plan)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode != 0
    assert "connect" in p.stderr.lower(), p.stderr
