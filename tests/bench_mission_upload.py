"""Upload time of a mission of 100 and of 1000 items over loopback TCP to
`sitl run`, with pymavlink (answering every request as it arrives) and with
our own client (`mission upload`, the process's whole run, connection and
heartbeat wait included). Prints a table; not a test.

    SITL_BIN=... MISSION_BIN=... python tests/bench_mission_upload.py [--repeat N]
"""
import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from support.binaries import mission_bin
from support.gcs import wait_heartbeat
from support.mission import diff, download, result_name, survey_mission, upload
from support.sitl import start_sitl


def waypoints_text(items):
    lines = ["QGC WPL 110"]
    for it in items:
        p = [it["param1"], it["param2"], it["param3"], it["param4"]]
        p = [0.0 if v != v else v for v in p]  # the text format has no NaN
        lines.append("\t".join(map(str, [
            it["seq"], it["current"], it["frame"], it["command"], *p,
            f"{it['x'] / 1e7:.7f}", f"{it['y'] / 1e7:.7f}", it["z"], it["autocontinue"]])))
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--speedup", default="1", help="sitl run --speedup (the boat answers once a step)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        s = start_sitl(tmp, speedup=args.speedup)
        try:
            c = s.tcp()
            wait_heartbeat(c)
            addr = f"tcp:127.0.0.1:{s.tcp_port(0)}"
            print(f"sitl run --speedup {args.speedup}")
            print(f"{'items':>6} {'client':<22} {'median s':>9} {'min s':>7} {'items/s':>8}")
            for n in (100, 1000):
                items = survey_mission(n - 1, row=40)
                times = []
                for _ in range(args.repeat):
                    t0 = time.perf_counter()
                    ack, _ = upload(c, items)
                    times.append(time.perf_counter() - t0)
                    assert result_name(ack) == "MAV_MISSION_ACCEPTED", ack
                assert diff(items, download(c)) == []
                report(n, "pymavlink", times)

                wp = tmp / f"m{n}.waypoints"
                wp.write_text(waypoints_text(items))
                times = []
                for _ in range(args.repeat):
                    t0 = time.perf_counter()
                    subprocess.run([str(mission_bin()), "upload", "--to", addr, str(wp)], check=True,
                                   capture_output=True)
                    times.append(time.perf_counter() - t0)
                assert len(download(c)) == n
                report(n, "mission upload (process)", times)
            c.close()
        finally:
            s.stop()


def report(n, who, times):
    med = statistics.median(times)
    print(f"{n:>6} {who:<22} {med:>9.3f} {min(times):>7.3f} {n / med:>8.0f}", flush=True)


if __name__ == "__main__":
    main()
