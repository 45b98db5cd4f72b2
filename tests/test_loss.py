"""Mission transfers over a bad link: the real `sitl` behind the seeded
UDP proxy of `lossy_proxy.py` (latency with jitter, loss, duplication and
reordering, each direction), with MAVSDK's Mission plugin and with our own
`mission upload` / `mission download`."""
import asyncio
import random
import socket
import struct
import time

import pytest
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan

from lossy_proxy import Impair, LossyProxy
from support.aio import autopilot, run
from support.mission import HOME, offset
from support.procs import free_port_block, run_mission

pytestmark = pytest.mark.timeout(300)


def bad(loss):
    return Impair(loss=loss, duplicate=0.05, latency_s=0.005, jitter_s=0.02, reorder=0.05,
                  reorder_s=0.05)


def proxied(s, loss, seed):
    """A proxy taking boat 0's UDP link to a fresh client port; (proxy, port)."""
    port = free_port_block(socket.SOCK_DGRAM, 1)
    p = LossyProxy(s.udp_out_port(0), ("127.0.0.1", port), to_client=bad(loss),
                   to_boat=bad(loss), seed=seed)
    return p, port


def test_the_proxy_does_what_it_says():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    rx.bind(("127.0.0.1", 0))
    listen = free_port_block(socket.SOCK_DGRAM, 1)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    n = 2000
    got = []
    impair = Impair(loss=0.3, duplicate=0.1, reorder=0.2, reorder_s=0.02)
    with LossyProxy(listen, rx.getsockname(), to_client=impair, seed=3) as p:
        for i in range(n):
            tx.sendto(i.to_bytes(4, "little"), ("127.0.0.1", listen))
            # The next burst once the proxy has taken this one (a deadline,
            # so that a proxy that stops fails the test instead of hanging).
            if i % 50 == 49:
                deadline = time.monotonic() + 5
                while p.stats["to_client"]["received"] <= i and time.monotonic() < deadline:
                    rx.settimeout(0.001)
                    try:
                        got.append(int.from_bytes(rx.recv(16), "little"))
                    except socket.timeout:
                        pass
        deadline = time.monotonic() + 5
        st = p.stats["to_client"]
        while len(got) < n - st["dropped"] + st["duplicated"] and time.monotonic() < deadline:
            rx.settimeout(max(0.001, deadline - time.monotonic()))
            try:
                got.append(int.from_bytes(rx.recv(16), "little"))
            except socket.timeout:
                break
            st = p.stats["to_client"]
    st = p.stats["to_client"]  # the proxy has stopped: final
    assert st["received"] == n
    assert 0.25 < st["dropped"] / n < 0.35, st
    assert 0.05 < st["duplicated"] / n < 0.15, st
    assert len(got) == st["sent"] == n - st["dropped"] + st["duplicated"], (len(got), st)
    assert len(set(got)) == n - st["dropped"]
    assert any(a > b for a, b in zip(got, got[1:])), "some reordering"
    rx.close()
    tx.close()


async def upload_and_download(drone, port, n):
    system = await autopilot(drone, port)
    mission = MissionAsync(system)
    points = [offset(*HOME, 20 + 10 * (i // 5), 10 * (i % 5)) for i in range(n)]
    plan = MissionPlan([MissionItem(latitude_deg=a, longitude_deg=b, relative_altitude_m=0.0,
                                    is_fly_through=True, acceptance_radius_m=2.0 + 0.5 * (i % 3))
                        for i, (a, b) in enumerate(points)])
    t0 = time.monotonic()
    await asyncio.wait_for(mission.upload_mission(plan), 120)
    t_up = time.monotonic() - t0
    back = await asyncio.wait_for(mission.download_mission(), 120)
    t_down = time.monotonic() - t0 - t_up
    assert len(back.mission_items) == n
    for sent, got in zip(plan.mission_items, back.mission_items):
        assert abs(got.latitude_deg - sent.latitude_deg) < 1e-7
        assert abs(got.longitude_deg - sent.longitude_deg) < 1e-7
        assert got.acceptance_radius_m == sent.acceptance_radius_m
    return t_up, t_down


# MAVSDK 4.1's own limits (mavlink_mission_transfer_client.cpp), seen in its
# debug log (MAVSDK_MISSION_TRANSFER_DEBUGGING=1) at 30 % loss: an upload
# sends each item at most 5 times, counting the vehicle's re-requests and
# its own 0.5 s timeouts together ("mission_request_int: retries exceeded");
# after its last item it only waits for MISSION_ACK, 5 timeouts, and never
# sends the item again, so a lost final ACK fails the upload although the
# boat holds the complete plan ("mission received: 20 items" arrived, the
# ACK did not); a download asks for each item at most 5 times. The boat
# re-requests every 250 ms and answers every request, as ArduPilot does.
# Measured with this proxy (16 seeds each, 20 items, upload and download):
# 2 % 16/16, 5 % 15/16 (a lost final ACK), 10 % 14/16, 20 % 12/16,
# 30 % 5/8 on a fresh boat. The test runs the highest loss every seed
# survived.
MAVSDK_SURVIVES = 0.02


@pytest.mark.parametrize("loss", [MAVSDK_SURVIVES])
def test_mavsdk_uploads_and_downloads_a_mission_through_a_lossy_link(sitl_run, loss):
    s = sitl_run()
    p, port = proxied(s, loss, seed=30)
    with p:
        t_up, t_down = run(upload_and_download, port, 20)
    st = p.stats
    print(f"\nMAVSDK at {loss:.0%} loss each way: 20 items up in {t_up:.1f} s, down in "
          f"{t_down:.1f} s; {st}")
    for d in st.values():
        assert d["dropped"] > 0, st


def waypoints_file(path, n, rng):
    """A QGC WPL 110 file: home, then `n` waypoints with odd float32 values."""
    lines = ["QGC WPL 110", f"0\t1\t0\t16\t0\t0\t0\t0\t{HOME[0]}\t{HOME[1]}\t0\t1"]
    for i in range(1, n + 1):
        lat, lon = offset(*HOME, 20 + 10 * (i // 8), 10 * (i % 8))
        p = [rng.choice([0, 2.5, 10.4, 9.1, 3.9, 57.123, -0.0, 1e-45]) for _ in range(3)]
        lines.append(f"{i}\t0\t3\t16\t{p[0]!r}\t{p[1]!r}\t{p[2]!r}\tnan\t{lat:.7f}\t"
                     f"{lon:.7f}\t{rng.choice([0, 1.5, -2.25])}\t1")
    path.write_text("\n".join(lines) + "\n")


def items_of(path):
    """The items of a waypoints file, floats as their float32 bits."""
    f32 = lambda v: struct.unpack("<I", struct.pack("<f", float(v)))[0]  # noqa: E731
    out = []
    for line in path.read_text().splitlines()[1:]:
        f = line.split()
        out.append((int(f[0]), int(f[2]), int(f[3]), *(f32(v) for v in f[4:8]),
                    round(float(f[8]) * 1e7), round(float(f[9]) * 1e7), f32(f[10]), int(f[11])))
    return out


@pytest.mark.parametrize("loss", [0.3])
def test_the_mission_tool_uploads_and_downloads_through_a_lossy_link(sitl_run, tmp_path, loss):
    plan = tmp_path / "sent.waypoints"
    waypoints_file(plan, 40, random.Random(40))
    s = sitl_run()
    p, port = proxied(s, loss, seed=31)
    addr = f"udp:127.0.0.1:{port}"
    with p:
        t0 = time.monotonic()
        run_mission("upload", "--to", addr, plan, timeout=120)
        t_up = time.monotonic() - t0
        out = tmp_path / "back.waypoints"
        run_mission("download", "--from", addr, out, timeout=120)
        t_down = time.monotonic() - t0 - t_up
    # The format keeps every field: what went up comes back bit for bit.
    sent, got = items_of(plan), items_of(out)
    assert len(got) == len(sent)
    assert got[1:] == sent[1:]
    assert got[0][8:10] == sent[0][8:10], "home"
    st = p.stats
    print(f"\nmission tool at {loss:.0%} loss each way: 41 items up in {t_up:.1f} s, down in "
          f"{t_down:.1f} s; {st}")
    for d in st.values():
        assert d["dropped"] > 0.2 * d["received"], st
