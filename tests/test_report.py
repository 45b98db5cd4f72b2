"""`mission report` from outside: sounding CSVs written here over a made-up
seabed of the harbour area, the same soundings as a pymavlink tlog, bad
inputs, and the report's index.html opened in a real headless Chromium
(Playwright driving Debian's /usr/bin/chromium; no browser download)."""
import json
import math
import struct
import subprocess
from pathlib import Path

import pytest

from support import ROOT
from support.binaries import mission_bin
from support.browser import check_report_page
from support.dialect import mav2 as apm

pytestmark = pytest.mark.timeout(240)

AREA = ROOT / "mission" / "tests" / "data" / "harbour.geojson"
HEADER = "sysid,time_boot_ms,lat_deg,lon_deg,range_m,roll_rad,pitch_rad,yaw_rad,healthy"
# Around the harbour's centre: metres per degree (a flat frame is plenty
# for making up soundings).
LAT0, LON0 = 57.0545, 9.9578
M_LAT = 111_320.0
M_LON = 111_320.0 * math.cos(math.radians(LAT0))
DRAFT = 0.1


def run_report(*args):
    return subprocess.run([str(mission_bin()), "report", *map(str, args)],
                          capture_output=True, text=True, timeout=120)


def seabed(x, y):
    """Depth in m at x east, y north (m) of the harbour's centre."""
    return 6.0 + 0.02 * x - 0.01 * y + 0.15 * math.sin(2 * math.pi * y / 25.0)


def f32(v):
    return struct.unpack("<f", struct.pack("<f", v))[0]


def make_soundings(skip_line=None, boats=2):
    """North-south lines 8 m apart over the harbour's bounding box, a ping
    every 0.5 m, the lines dealt to the boats in turn."""
    soundings = []
    xs = [x for x in range(-280, 281, 8)]
    times = {b + 1: 0 for b in range(boats)}
    for i, x in enumerate(xs):
        if skip_line is not None and i == skip_line:
            continue
        sysid = 1 + i % boats
        y = -220.0
        while y <= 220.0:
            times[sysid] += 200
            lat_e7 = round((LAT0 + y / M_LAT) * 1e7)
            lon_e7 = round((LON0 + x / M_LON) * 1e7)
            soundings.append((sysid, times[sysid], lat_e7, lon_e7,
                              f32(seabed(x, y) - DRAFT), 0.0, 0.0, 0.0, 1))
            y += 0.5
    return soundings


def e7(v):
    sign = "-" if v < 0 else ""
    a = abs(v)
    return f"{sign}{a // 10_000_000}.{a % 10_000_000:07d}"


def write_csvs(directory: Path, soundings):
    paths = []
    for sysid in sorted({s[0] for s in soundings}):
        p = directory / f"soundings-sys{sysid:03d}.csv"
        with p.open("w") as f:
            f.write(HEADER + "\n")
            for s in soundings:
                if s[0] == sysid:
                    f.write(f"{s[0]},{s[1]},{e7(s[2])},{e7(s[3])},{s[4]!r},{s[5]!r},{s[6]!r},"
                            f"{s[7]!r},{s[8]}\n")
        paths.append(p)
    return paths


def write_tlog(path: Path, soundings):
    """A tlog as MAVProxy writes one: 8-byte big-endian µs, then the frame,
    frames packed by pymavlink, each boat its own sender."""
    links = {}
    t = 1_700_000_000_000_000
    with path.open("wb") as f:
        for s in soundings:
            sysid = s[0]
            if sysid not in links:
                links[sysid] = apm.MAVLink(None, srcSystem=sysid, srcComponent=1)
            mav = links[sysid]
            msg = apm.MAVLink_water_depth_message(
                time_boot_ms=s[1], id=0, healthy=s[8], lat=s[2], lng=s[3], alt=0.0,
                roll=s[5], pitch=s[6], yaw=s[7], distance=s[4], temperature=0.0)
            t += 50_000
            f.write(struct.pack(">Q", t) + msg.pack(mav))
            pos = apm.MAVLink_global_position_int_message(
                s[1], s[2], s[3], 0, 0, 0, 0, 0, 0)
            f.write(struct.pack(">Q", t) + pos.pack(mav))
            # Boat 2 has a fence, breached twice by its last report; boat 1
            # has none enabled and sends no FENCE_STATUS.
            if sysid == 2:
                fence = apm.MAVLink_fence_status_message(
                    breach_status=0, breach_count=min(2, s[1] // 20000), breach_type=0,
                    breach_time=0)
                f.write(struct.pack(">Q", t) + fence.pack(mav))


@pytest.fixture(scope="module")
def csv_report(tmp_path_factory):
    d = tmp_path_factory.mktemp("csv")
    soundings = make_soundings()
    logs = write_csvs(d, soundings)
    out = d / "report"
    p = run_report("--area", AREA, *logs, "--out", out)
    assert p.returncode == 0, p.stderr
    return d, out, soundings, p


def test_a_report_from_sounding_csvs(csv_report):
    _, out, soundings, p = csv_report
    assert f"wrote {out / 'index.html'}" in p.stdout
    assert "coverage" in p.stdout
    for name in ["index.html", "metrics.json", "depth.asc", "depth.xyz.csv", "soundings.csv",
                 "depth.svg", "coverage.svg"]:
        assert (out / name).is_file(), name
    assert not (out / "error.svg").exists(), "no truth, no error map"
    m = json.loads((out / "metrics.json").read_text())
    assert m["boats"] == 2
    assert m["soundings"] == len(soundings) == m["soundings_healthy"]
    assert m["coverage_percent"] > 99.0, m["coverage_percent"]
    assert m["coverage_of"] == "area"
    assert m["cell_m"] == 2.0 and m["swath_m"] == 8.0 and m["draft_m"] == 0.1
    # Real boats: no truth, no formation or navigation messages in a CSV.
    for k in ["depth_rms_error_m", "depth_max_error_m", "depth_p95_error_m", "formation_rms_m",
              "cross_track_rms_m", "wall_time_s"]:
        assert m[k] is None, k
    assert m["sim_time_s"] > 0
    # The boats' tracks are their soundings' positions: on neighbouring
    # lines 8 m apart at the same time_boot_ms.
    assert m["min_separation_m"] == pytest.approx(8.0, abs=0.5)
    assert abs(m["origin_lat"] - 57.0545) < 0.001 and abs(m["origin_lon"] - 9.9578) < 0.001
    assert [b["system_id"] for b in m["per_boat"]] == [1, 2]
    assert all(b["distance_m"] > 1000 for b in m["per_boat"])
    # The grid's depths are the seabed's (plane fit on 8 m lines).
    lo, hi = m["depth_min_m"], m["depth_max_m"]
    assert 0.0 < lo < hi < 15.0
    xyz = (out / "depth.xyz.csv").read_text().splitlines()
    assert xyz[0] == "lat,lon,depth_m"
    assert len(xyz) - 1 == m["sounded_cells"]
    errs = []
    for line in xyz[1::50]:
        lat, lon, d = map(float, line.split(","))
        x, y = (lon - LON0) * M_LON, (lat - LAT0) * M_LAT
        errs.append(d - seabed(x, y))
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
    # The flat frame of this script against the ellipsoid: a few cm.
    assert rms < 0.1, rms
    asc = (out / "depth.asc").read_text().splitlines()
    assert asc[0] == f"ncols {m['grid_cols']}" and asc[1] == f"nrows {m['grid_rows']}"
    assert asc[5] == "NODATA_value -9999"
    assert len(asc) == 6 + m["grid_rows"]
    # Sounding logs carry no truth and no fence: the keys are there, null,
    # and the page says "not known".
    for k in ["outside_max_m", "outside_share", "fence_breaches"]:
        assert k in m and m[k] is None, k
        assert all(k in b and b[k] is None for b in m["per_boat"]), k
    page = (out / "index.html").read_text()
    for row in ["farthest outside the area (truth)", "time outside the area (truth)",
                "fence breaches"]:
        assert f"<tr><th>{row}</th><td>—</td></tr>" in page, row


def test_a_missing_line_is_a_gap(tmp_path):
    soundings = make_soundings(skip_line=35)
    logs = write_csvs(tmp_path, soundings)
    out = tmp_path / "report"
    p = run_report("--area", AREA, *logs, "--out", out)
    assert p.returncode == 0, p.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["gap_cells"] > 100
    assert m["gap_area_m2"] == pytest.approx(m["gap_cells"] * 4.0)
    assert m["coverage_percent"] < 99.5
    # The largest gap is on the missing line (x = 0).
    assert abs((m["largest_gap_lon"] - LON0) * M_LON) < 4.0
    assert m["largest_gap_area_m2"] > 0.5 * m["gap_area_m2"]


def test_a_tlog_gives_the_grid_of_the_same_soundings_as_csv(csv_report, tmp_path):
    _, out_csv, soundings, _ = csv_report
    tlog = tmp_path / "fleet.tlog"
    write_tlog(tlog, soundings)
    out = tmp_path / "report"
    p = run_report("--area", AREA, tlog, "--out", out)
    assert p.returncode == 0, p.stderr
    assert (out / "depth.asc").read_bytes() == (out_csv / "depth.asc").read_bytes()
    assert (out / "soundings.csv").read_bytes() == (out_csv / "soundings.csv").read_bytes()
    m = json.loads((out / "metrics.json").read_text())
    assert m["wall_time_s"] > 0
    # Boats on neighbouring lines 8 m apart at the same time_boot_ms.
    assert m["min_separation_m"] == pytest.approx(8.0, abs=0.5)
    # The fence breaches are the boats' own FENCE_STATUS counts; how far
    # outside the area is not read from a boat's own position.
    assert m["fence_breaches"] == 2
    assert [b["fence_breaches"] for b in m["per_boat"]] == [None, 2]
    assert m["outside_max_m"] is None and m["outside_share"] is None
    assert "<tr><th>fence breaches</th><td>2</td></tr>" in (out / "index.html").read_text()
    # The CSV and the tlog of the same boats together: each sounding once.
    both = tmp_path / "both"
    logs = sorted(csv_report[0].glob("soundings-sys*.csv"))
    p = run_report("--area", AREA, tlog, *logs, "--out", both)
    assert p.returncode == 0, p.stderr
    assert json.loads((both / "metrics.json").read_text())["soundings"] == len(soundings)
    assert (both / "depth.asc").read_bytes() == (out_csv / "depth.asc").read_bytes()


def test_a_report_replaces_an_earlier_one_but_nothing_else(csv_report, tmp_path):
    d, _, soundings, _ = csv_report
    logs = sorted(d.glob("soundings-sys*.csv"))
    out = tmp_path / "r"
    assert run_report(*logs[:1], "--out", out).returncode == 0
    one = json.loads((out / "metrics.json").read_text())["boats"]
    assert run_report(*logs, "--out", out).returncode == 0
    assert json.loads((out / "metrics.json").read_text())["boats"] == 2 != one
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r"]
    other = tmp_path / "photos"
    other.mkdir()
    (other / "cat.jpg").write_text("meow")
    p = run_report(*logs, "--out", other)
    assert p.returncode != 0 and "not replaced" in p.stderr
    assert [x.name for x in other.iterdir()] == ["cat.jpg"]


def test_bad_inputs_are_refused_with_no_report(csv_report, tmp_path):
    d, _, _, _ = csv_report
    log = sorted(d.glob("soundings-sys*.csv"))[0]
    out = tmp_path / "out"

    def refused(args, *words):
        p = run_report(*args, "--out", out)
        assert p.returncode != 0, p.stdout
        for w in words:
            assert w in p.stderr, (w, p.stderr)
        assert not out.exists()
        assert sorted(x.name for x in tmp_path.iterdir() if not x.name.startswith("in-")) == []

    empty = tmp_path / "in-empty.csv"
    empty.write_text("")
    refused([empty], "in-empty.csv", "empty")
    empty_tlog = tmp_path / "in-empty.tlog"
    empty_tlog.write_bytes(b"")
    refused([empty_tlog], "in-empty.tlog", "empty")
    only_header = tmp_path / "in-header.csv"
    only_header.write_text(HEADER + "\n")
    refused([only_header], "no soundings in LOGS")
    refused([tmp_path / "in-missing.csv"], "in-missing.csv", "no such file")
    other = tmp_path / "in-notes.txt"
    other.write_text("x")
    refused([other], "in-notes.txt", "unknown kind of log")
    # A truncated .plan area.
    plan = tmp_path / "in-harbour.plan"
    p = subprocess.run([str(mission_bin()), "survey", "--area", AREA, "--spacing", "20",
                        "--out", plan], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    text = plan.read_text()
    cut = tmp_path / "in-cut.plan"
    cut.write_text(text[: len(text) // 2])
    refused(["--area", cut, log], "in-cut.plan")
    # An area file with no polygon: waypoints only.
    wp = tmp_path / "in-points.waypoints"
    wp.write_text("QGC WPL 110\n"
                  "0\t1\t0\t16\t0\t0\t0\t0\t57.0545\t9.9578\t0\t1\n"
                  "1\t0\t3\t16\t0\t0\t0\t0\t57.0550\t9.9580\t0\t1\n")
    refused(["--area", wp, log], "in-points.waypoints", "no polygon")
    refused(["--swath", "0", log], "--swath", "positive")
    refused(["--swath", "nan", log], "--swath")
    refused(["--swath", "-8", log], "--swath", "positive")
    refused(["--draft", "-1", log], "--draft", ">= 0")


def test_index_html_in_a_headless_browser(csv_report, tmp_path):
    _, out, _, _ = csv_report
    # A report with a truth section too needs the simulator
    # (tests/test_survey.py); the pictures of this one are depth and coverage.
    check_report_page(out, min_images=2)
