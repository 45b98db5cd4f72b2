"""`sitl survey`, the main job, as a user runs it: with no arguments it
plans the built-in harbour, sails it with four boats in formation under the
swarm coordinator and each boat's own perimeter passes after, and writes the
bathymetry report. Its figures, the report page in a real browser, the same
grid again from the boats' tlogs with `mission report`, one boat against
four, Ctrl-C on a terminal, and bad input."""

import json
import os
import pty
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

from support import ROOT
from support.binaries import mission_bin, sitl_bin
from support.browser import check_report_page
from support.procs import free_port_block

SAFETY_R = 3.0  # the coordinator's FORM_R_MIN default
# Every socket on a free port, nothing sent to a ground station: for the
# runs beside the default one.
QUIET = ["--no-gcs", "--no-tcp", "--udp-bind-base-port", "0"]


def survey(cwd: Path, *args, timeout=600):
    started = time.monotonic()
    p = subprocess.run([str(sitl_bin()), "survey", *args], cwd=cwd, capture_output=True,
                       text=True, timeout=timeout)
    return p, time.monotonic() - started


def metrics(report: Path):
    return json.loads((report / "metrics.json").read_text())


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """`sitl survey` with no arguments, as the README runs it. Sailed to its
    end or not, it writes its report (the figures tests below read it)."""
    cwd = tmp_path_factory.mktemp("survey")
    p, wall = survey(cwd)
    assert p.returncode in (0, 1), p.stderr[-3000:]
    assert (cwd / "survey-report" / "metrics.json").is_file(), p.stderr[-3000:]
    return cwd, p, wall, metrics(cwd / "survey-report")


def check_outside_and_fence(p, m, boats):
    """The figures of the boats' true track against the area, and the
    fence breaches they reported, in metrics.json, on the page and in the
    summary, consistent with each other."""
    assert "every boat has the area as its fence, enabled" in p.stderr
    per = m["per_boat"]
    assert len(per) == boats
    for b in per:
        assert 0.0 <= b["outside_max_m"] < 100.0, b
        assert 0.0 <= b["outside_share"] <= 1.0, b
        assert (b["outside_max_m"] > 0) == (b["outside_share"] > 0), b
        assert isinstance(b["fence_breaches"], int) and b["fence_breaches"] >= 0, b
        logged = len(re.findall(rf"boat {b['system_id']} breached its fence at", p.stderr))
        assert (logged > 0) == (b["fence_breaches"] > 0) and logged <= b["fence_breaches"], b
        farthest = f"boat {b['system_id']} left the area's water: {b['outside_max_m']:.2f} m outside"
        assert (farthest in p.stderr) == (b["outside_max_m"] > 0), b
    assert m["outside_max_m"] == max(b["outside_max_m"] for b in per)
    assert 0.0 <= m["outside_share"] <= max(b["outside_share"] for b in per)
    assert m["fence_breaches"] == sum(b["fence_breaches"] for b in per)
    summary = (f"outside the area's water (truth) {m['outside_max_m']:.3f} m at the farthest, "
               f"{100 * m['outside_share']:.2f} % of the samples; {m['fence_breaches']} fence breaches")
    assert summary in p.stderr, p.stderr[-3000:]
    return per


def page_rows(report: Path):
    """The Figures table of a report's page: {heading: value}."""
    page = (report / "index.html").read_text()
    return dict(re.findall(r"<tr><th>([^<]+)</th><td>([^<]*)</td></tr>", page))


def test_the_default_survey_measures_how_far_the_boats_left_the_water_and_the_fence_breaches(
        default_run):
    cwd, p, _, m = default_run
    per = check_outside_and_fence(p, m, 4)
    print("outside the area (truth), per boat: " + ", ".join(
        f"boat {b['system_id']} {b['outside_max_m']:.2f} m, {100 * b['outside_share']:.2f} %, "
        f"{b['fence_breaches']} breaches" for b in per))
    rows = page_rows(cwd / "survey-report")
    assert rows["farthest outside the area (truth)"] == f"{m['outside_max_m']:.2f} m"
    assert rows["time outside the area (truth)"] == f"{100 * m['outside_share']:.2f} %"
    assert rows["fence breaches"] == str(m["fence_breaches"])
    page = (cwd / "survey-report" / "index.html").read_text()
    assert "<th>farthest outside</th><th>time outside</th><th>fence breaches</th>" in page


def test_the_default_survey_covers_the_harbour_within_its_figures(default_run):
    cwd, p, wall, m = default_run
    assert p.returncode == 0, p.stderr[-3000:]
    print(f"sitl survey: {m['sim_time_s']:.0f} s of fleet time in {wall:.1f} s of wall time; "
          f"coverage {m['coverage_percent']:.2f} %, depth error RMS {m['depth_rms_error_m']:.3f} m "
          f"(p95 {m['depth_p95_error_m']:.3f}, max {m['depth_max_error_m']:.3f}), formation RMS "
          f"{m['formation_rms_m']:.3f} m, cross-track RMS {m['cross_track_rms_m']:.3f} m, "
          f"closest {m['min_separation_m']:.2f} m, {m['soundings']} soundings")
    assert m["boats"] == 4 and m["completed"] is True
    # The figures, on the simulator's truth: every cell sounded
    # before going home, no boat more than 1 m outside the water, no fence
    # breach.
    assert m["coverage_percent"] >= 99.9
    assert m["outside_max_m"] <= 1.0
    assert m["fence_breaches"] == 0
    # The planner states its choice and every estimate; the coordinator
    # says when the survey is complete (after re-sailing any gap).
    assert re.search(r"sitl survey: \S+ chosen \(estimated \d+ min\); estimates: formation", p.stderr)
    assert "survey complete" in p.stderr
    assert m["depth_rms_error_m"] <= 0.1
    assert m["min_separation_m"] >= SAFETY_R
    assert m["formation_rms_m"] <= 0.5
    assert 0.0 < m["cross_track_rms_m"] < 2.0
    assert m["wall_time_s"] > 0 and m["sim_time_s"] > 10 * m["wall_time_s"], "faster than real time"
    for b in m["per_boat"]:
        assert b["distance_m"] > 1000 and b["energy_wh"] > 0, b
        assert b["cross_track_rms_m"] is not None, b
    # The planner's mix: boats 1-3 in formation, boat 4 on the perimeter
    # beside it (no formation error of its own).
    assert "mix:3 chosen" in p.stderr, p.stderr[-2000:]
    in_formation = [b["formation_rms_m"] is not None for b in m["per_boat"]]
    assert in_formation == [True, True, True, False], m["per_boat"]
    # Without a terminal: plain progress lines, no bar redrawn in place.
    assert "\r" not in p.stderr
    assert re.search(r"sitl survey: +\d+ % .* waypoints \d+/\d+ +coverage", p.stderr), p.stderr[-2000:]
    assert "coordinator sails the formation's plan" in p.stderr
    assert "own passes sailed" in p.stderr
    report = cwd / "survey-report"
    for name in ["index.html", "metrics.json", "depth.asc", "depth.xyz.csv", "depth.svg",
                 "coverage.svg", "error.svg", "error-histogram.svg", "soundings.csv"]:
        assert (report / name).is_file(), name
    logs = sorted(p.name for p in (cwd / "survey-logs").iterdir())
    assert logs == ["area-0001.geojson"] + [f"sys00{i}-0001.{k}" for i in range(1, 5)
                                            for k in ("soundings.csv", "tlog")], logs


def test_mission_report_on_the_boats_tlogs_gives_the_same_grid(default_run):
    cwd, p, _, m = default_run
    # The survey prints the command that makes its grid again from the logs.
    line = next(x for x in p.stderr.splitlines() if "mission report --swath" in x)
    args = line.split("mission report ", 1)[1].replace("--out OTHER", "").split()
    for kind, logs in [("tlogs", args), ("sounding logs", [a.replace(".tlog", ".soundings.csv")
                                                         for a in args])]:
        out = cwd / f"again-{kind.split()[0]}"
        r = subprocess.run([str(mission_bin()), "report", *logs, "--out", str(out)], cwd=cwd,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        for name in ["depth.asc", "depth.xyz.csv"]:
            assert (out / name).read_bytes() == (cwd / "survey-report" / name).read_bytes(), \
                f"{name} from the {kind} differs"
        again = metrics(out)
        assert again["coverage_percent"] == m["coverage_percent"]
        assert again["soundings"] == m["soundings"]
        # Real boats' logs carry no truth.
        assert again["depth_rms_error_m"] is None
        assert again["outside_max_m"] is None and again["outside_share"] is None
        if kind == "tlogs":
            # The boats' own FENCE_STATUS counts, as the survey heard them.
            assert again["fence_breaches"] == m["fence_breaches"]
            assert [b["fence_breaches"] for b in again["per_boat"]] == \
                [b["fence_breaches"] for b in m["per_boat"]]


def test_the_report_page_opens_in_a_headless_browser(default_run):
    cwd, _, _, _ = default_run
    images = check_report_page(cwd / "survey-report", min_images=4)
    assert {"depth.svg", "coverage.svg", "error.svg", "error-histogram.svg"} <= set(images), images


def test_one_boat_against_four_on_the_same_harbour(default_run, tmp_path):
    _, _, _, four = default_run
    p, wall = survey(tmp_path, "--ships", "1", *QUIET)
    one = metrics(tmp_path / "survey-report")
    b = check_outside_and_fence(p, one, 1)[0]
    print(f"1 boat: outside the area (truth) {b['outside_max_m']:.2f} m, "
          f"{100 * b['outside_share']:.2f} % of its samples, {b['fence_breaches']} fence breaches")
    assert p.returncode == 0, p.stderr[-3000:]
    ratio = one["sim_time_s"] / four["sim_time_s"]
    print(f"1 boat: {one['sim_time_s']:.0f} s, coverage {one['coverage_percent']:.2f} %; "
          f"4 boats: {four['sim_time_s']:.0f} s, coverage {four['coverage_percent']:.2f} %; "
          f"the fleet takes 1/{ratio:.2f} of the time ({wall:.1f} s of wall time for one boat)")
    assert one["boats"] == 1 and one["completed"] is True
    assert one["coverage_percent"] >= 99.9
    assert one["outside_max_m"] <= 1.0 and one["fence_breaches"] == 0
    assert one["formation_rms_m"] is None, "one boat sails no formation"
    # A fleet that pays for itself: four boats at least 3.4 times faster.
    assert ratio >= 3.4, ratio


def read_until(fd, into: bytearray, done, deadline):
    """Reads a pseudo-terminal into `into` until `done()`, its end, or the
    deadline."""
    while not done() and time.monotonic() < deadline:
        try:
            chunk = os.read(fd, 4096)
        except OSError:  # the other side closed (EIO)
            return
        if not chunk:
            return
        into += chunk


def test_ctrl_c_on_a_terminal_stops_cleanly_and_writes_what_was_gathered(tmp_path):
    master, slave = pty.openpty()
    proc = subprocess.Popen([str(sitl_bin()), "survey", *QUIET, "--speedup", "100"],
                            cwd=tmp_path, stdin=subprocess.DEVNULL, stdout=slave, stderr=slave)
    os.close(slave)
    seen = bytearray()
    try:
        read_until(master, seen, lambda: b"in formation" in seen, time.monotonic() + 120)
        assert b"in formation" in seen, bytes(seen[-2000:])
        proc.send_signal(signal.SIGINT)
        read_until(master, seen, lambda: False, time.monotonic() + 60)
        rc = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    text = bytes(seen).decode(errors="replace")
    # On a terminal the bar is redrawn in place.
    assert "\r\x1b[2K[" in text and "waypoints" in text and "coverage" in text, text[-2000:]
    assert rc == 130, text[-2000:]
    assert "interrupted" in text
    m = metrics(tmp_path / "survey-report")
    assert m["completed"] is False
    assert 0 < m["coverage_percent"] < 99 and m["soundings"] > 0
    page = (tmp_path / "survey-report" / "index.html").read_text()
    assert "interrupted" in page


def test_a_ground_station_watching_a_paced_survey_sees_the_fleet_and_talks_to_the_coordinator(
        tmp_path, fleet_dialect):
    """At --speedup N the boats and the coordinator send to the ground
    station's port as `sitl run` and the bridge do: QGroundControl on 14550
    sees five vehicles, and the coordinator answers it."""
    import socket

    gcs_port = free_port_block(socket.SOCK_DGRAM, 1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", gcs_port))
    sock.settimeout(1.0)
    mav = fleet_dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.robust_parsing = True
    proc = subprocess.Popen([str(sitl_bin()), "survey", "--no-tcp", "--udp-bind-base-port", "0",
                             "--gcs", f"127.0.0.1:{gcs_port}", "--speedup", "5"],
                            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    try:
        heard, coordinator_at, leader, answer = set(), None, None, None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (len(heard) < 5 or leader is None or answer is None):
            try:
                data, addr = sock.recvfrom(65536)
            except socket.timeout:
                continue
            for m in mav.parse_buffer(data) or []:
                src = m.get_srcSystem()
                if m.get_type() == "HEARTBEAT":
                    heard.add(src)
                if src == 250 and coordinator_at is None:
                    # Ask the coordinator itself, at the address it sends from.
                    coordinator_at = addr
                    req = mav.param_request_read_encode(250, 1, b"FORM_SPACING", -1)
                    sock.sendto(req.pack(mav), addr)
                if src == 250 and m.get_type() == "FLEET_VIRTUAL_LEADER":
                    leader = m
                if src == 250 and m.get_type() == "PARAM_VALUE" and m.param_id == "FORM_SPACING":
                    answer = m
        assert heard >= {1, 2, 3, 4, 250}, heard
        assert leader is not None, "no FLEET_VIRTUAL_LEADER from the coordinator"
        assert answer is not None and abs(answer.param_value - 6.8) < 1e-4, answer
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            rc = proc.wait(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
    sock.close()
    assert rc == 130, proc.stderr.read()[-2000:]


def test_bad_input_is_refused_before_anything_sails(tmp_path):
    def refused(args, *words):
        out = tmp_path / "report"
        p, _ = survey(tmp_path, *QUIET, "--out", str(out), *args, timeout=60)
        assert p.returncode != 0, p.stderr
        for w in words:
            assert w in p.stderr, (w, p.stderr)
        assert not out.exists(), "no report for a survey that never sailed"
        assert not list(tmp_path.glob(".report*")), "no half-written report"

    # An area the fleet cannot enter: far narrower than its turns.
    tiny = tmp_path / "tiny.geojson"
    tiny.write_text(json.dumps({"type": "Polygon", "coordinates": [[
        [9.9570, 57.0540], [9.95705, 57.0540], [9.95705, 57.05403], [9.9570, 57.05403],
        [9.9570, 57.0540]]]}))
    refused(["--area", str(tiny)], "tiny.geojson", "cannot survey this area")
    # A plan file cut short.
    plan = tmp_path / "harbour.plan"
    subprocess.run([str(mission_bin()), "survey", "--area",
                    str(ROOT / "mission/tests/data/harbour.geojson"), "--spacing", "8",
                    "--out", str(plan)],
                   check=True, capture_output=True)
    text = plan.read_text()
    cut = tmp_path / "cut.plan"
    cut.write_text(text[: len(text) // 2])
    refused(["--area", str(cut)], "cut.plan")
    # A file with no polygon in it.
    point = tmp_path / "point.geojson"
    point.write_text(json.dumps({"type": "Point", "coordinates": [9.957, 57.054]}))
    refused(["--area", str(point)], "point.geojson")
    refused(["--overlap", "95"], "--overlap")
    refused(["--swath", "0"], "--swath")
    # A report directory that holds something else is never replaced.
    other = tmp_path / "report"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    p, _ = survey(tmp_path, *QUIET, "--out", str(other), timeout=60)
    assert p.returncode != 0 and "not a survey report" in p.stderr, p.stderr
    assert (other / "notes.txt").read_text() == "mine"
    assert sorted(x.name for x in other.iterdir()) == ["notes.txt"]
