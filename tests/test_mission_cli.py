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


BASINS = ROOT / "sitl" / "areas"


def estimates(stdout):
    """The choice line and the table's rows {strategy: (bearing, levels, min, left out m)}."""
    lines = stdout.splitlines()
    chosen = next(l for l in lines if l.startswith("strategy ") and " chosen of " in l)
    head = lines.index(next(l for l in lines if l.split()[:2] == ["strategy", "bearing"]))
    rows = {}
    for l in lines[head + 1:]:
        f = l.split()
        if len(f) != 5:
            break
        rows[f[0]] = (float(f[1]), int(f[2]), float(f[3]), float(f[4]))
    return chosen, rows


def test_survey_states_its_choice_and_every_estimate(tmp_path):
    out = tmp_path / "c.plan"
    p = run_mission("survey", "--area", BASINS / "concave-pier.geojson", "--spacing", 10,
                    "--ships", 4, "--out", out, timeout=300)
    chosen, rows = estimates(p.stdout)
    assert list(rows) == ["formation", "split", "mix:1", "mix:2", "mix:3"], p.stdout
    # Auto plans the fastest of what leaves out least (in 5 m steps).
    rank = {k: (math.ceil(v[3] / 5 - 1e-9), v[2]) for k, v in rows.items()}
    best = min(rank, key=rank.get)
    assert chosen.startswith(f"strategy {best} chosen of 5 estimated"), (chosen, rows)
    assert "leader turn radius 5.0 m" in p.stdout
    # Every boat's plan is written, and each keeps to the area's fence.
    for i in range(1, 5):
        plan = json.loads((tmp_path / f"c-boat{i}.plan").read_text())
        assert len(plan["mission"]["items"]) > 2
        assert plan["geoFence"]["polygons"]


def test_survey_strategy_and_split_alias(tmp_path):
    out = tmp_path / "s.plan"
    p = run_mission("survey", "--area", BASINS / "corner30.geojson", "--spacing", 10,
                    "--ships", 3, "--strategy", "mix:2", "--out", out, timeout=300)
    chosen, rows = estimates(p.stdout)
    assert list(rows) == ["mix:2"] and chosen.startswith("strategy mix:2 chosen of 1"), p.stdout
    assert "2 in formation of 3 boats" in chosen
    p = run_mission("survey", "--area", BASINS / "corner30.geojson", "--spacing", 10,
                    "--ships", 2, "--split", "--out", out, timeout=300)
    assert "strategy split chosen of 1 estimated" in p.stdout
    assert (tmp_path / "s-boat1.plan").exists() and (tmp_path / "s-boat2.plan").exists()


@pytest.mark.parametrize("strategy,message", [
    ("swarm", "expected auto, formation, split, mix or mix:K"),
    ("mix:0", "whole number of at least 1"),
    ("mix:4", "a mix keeps 1 to 3 of the 4 boats in formation"),
])
def test_survey_refuses_a_bad_strategy_clearly(tmp_path, strategy, message):
    p = subprocess.run([str(mission_bin()), "survey", "--area", str(BASINS / "channel.geojson"),
                        "--spacing", "10", "--ships", "4", "--strategy", strategy,
                        "--out", str(tmp_path / "x.plan")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode != 0
    assert message in p.stderr, p.stderr
    assert not (tmp_path / "x.plan").exists()
