"""The `autopilot` binary on pseudo-terminals: a GPS and an echosounder
speaking NMEA 0183 (or the GPS u-blox UBX NAV-PVT), telemetry on UDP to
pymavlink.

Each sensor is a pty whose slave name is linked at a path of the test's;
unplugging closes the master, plugging in again makes a new pty and
re-points the link (pty names change, as USB adapters' do).

There is no LLI board here (no IMU), so what is checked is what the boat
reports from the GPS fix itself (GPS_RAW_INT) and the sounder
(DISTANCE_SENSOR, WATER_DEPTH), not an EKF position; the whole boat, LLI
included, sails against `sitl hil` in test_hil.py.

The binary is `$AUTOPILOT_BIN`, or target/release/autopilot.
"""
import contextlib
import os
import socket
import struct
import subprocess
import threading
import time
import tty
from pathlib import Path

import pytest

from support.binaries import autopilot_bin
from support.dialect import mavutil
from support.gcs import Texts, connect
from support.procs import Process, free_port_block

SYSID = 7
DEPTH_M = 12.3


def nmea(body: str) -> bytes:
    cs = 0
    for c in body.encode():
        cs ^= c
    return f"${body}*{cs:02X}\r\n".encode()


def ddmm(deg: float, width: int) -> str:
    d = int(abs(deg))
    m = (abs(deg) - d) * 60.0
    return f"{d:0{width}d}{m:08.5f}"


def gps_epoch(t: float, lat: float, lon: float) -> bytes:
    tm = time.gmtime(t)
    hms = time.strftime("%H%M%S", tm) + ".00"
    date = time.strftime("%d%m%y", tm)
    la, lo = ddmm(lat, 2), ddmm(lon, 3)
    gga = nmea(f"GPGGA,{hms},{la},N,{lo},E,1,09,0.9,2.0,M,40.0,M,,")
    rmc = nmea(f"GPRMC,{hms},A,{la},N,{lo},E,1.9,45.0,{date},,,A")
    return gga + rmc


def ubx(cls: int, mid: int, body: bytes) -> bytes:
    """A UBX frame: sync, class, id, length, payload, Fletcher checksum."""
    f = struct.pack("<BBH", cls, mid, len(body)) + body
    a = b = 0
    for c in f:
        a = (a + c) & 0xFF
        b = (b + a) & 0xFF
    return b"\xb5\x62" + f + bytes((a, b))


def nav_pvt(t: float, lat: float, lon: float, fix_type=3, flags=0x01, sats=11) -> bytes:
    """A u-blox M8's NAV-PVT (92 bytes): gnssFixOK in `flags`, carrSoln in
    its bits 6-7; 1.5 m/s at 45 degrees, 1.2 m horizontal accuracy."""
    tm = time.gmtime(t)
    ms = int(t * 1000) % 1000
    return ubx(0x01, 0x07, struct.pack(
        "<IHBBBBBBIiBBBBiiiiIIiiiiiIIHB5sihH",
        int(t * 1000) % (7 * 86_400_000), tm.tm_year, tm.tm_mon, tm.tm_mday, tm.tm_hour,
        tm.tm_min, tm.tm_sec, 0x07, 50, ms * 1_000_000, fix_type, flags, 0xE0, sats,
        round(lon * 1e7), round(lat * 1e7), 42_000, 2_000, 1_200, 2_500,
        1_061, 1_061, 0, 1_500, 4_500_000, 200, 800_000, 130, 0, bytes(5), 4_500_000, 0, 0))


def dbt(depth_m: float) -> bytes:
    return nmea(f"SDDBT,{depth_m / 0.3048:.1f},f,{depth_m:.1f},M,{depth_m / 1.8288:.1f},F")


class Pty:
    """A pty whose slave is linked at `link`; the master is the device."""

    def __init__(self, link: Path):
        self.master, self.slave = os.openpty()
        tty.setraw(self.master)
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        tmp = link.with_name(link.name + ".new")
        if tmp.is_symlink() or tmp.exists():
            tmp.unlink()
        tmp.symlink_to(os.ttyname(self.slave))
        os.replace(tmp, link)

    def write(self, data: bytes) -> None:
        try:
            os.write(self.master, data)
        except OSError:
            pass  # closed, or nobody reads (the buffer is full)

    def close(self) -> None:
        os.close(self.master)
        os.close(self.slave)


class Sensors:
    """Writes GGA+RMC at 1 Hz (moving north) and DBT at 5 Hz."""

    def __init__(self, tmp: Path):
        self.gps_link = tmp / "gps"
        self.sounder_link = tmp / "sounder"
        self.gps = Pty(self.gps_link)
        self.sounder = Pty(self.sounder_link)
        self.lock = threading.Lock()
        self.lat0 = 57.0
        self.written = []  # (lat, lon) of every epoch
        self.stop = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        i = 0
        while not self.stop:
            with self.lock:
                if i % 5 == 0 and self.gps is not None:
                    lat = self.lat0 + (i // 5) * 1e-5
                    lon = 9.9
                    self.written.append((lat, lon))
                    self.gps.write(gps_epoch(time.time(), lat, lon))
                self.sounder.write(dbt(DEPTH_M))
            i += 1
            time.sleep(0.2)

    def unplug_gps(self):
        with self.lock:
            self.gps.close()
            self.gps = None

    def plug_gps(self, lat0: float):
        with self.lock:
            self.gps = Pty(self.gps_link)
            self.lat0 = lat0

    def garbage_on_gps(self, data: bytes):
        with self.lock:
            self.gps.write(data)

    def close(self):
        self.stop = True
        self.thread.join()
        if self.gps is not None:
            self.gps.close()
        self.sounder.close()


def write_config(tmp: Path, udp_port: int, gps: Path, sounder: Path, gps_baud=9600,
                 gps_protocol=None, vessel=None) -> Path:
    cfg = tmp / "boat.toml"
    cfg.write_text(
        f"""
[boat]
system_id = {SYSID}
state_dir = "state"
{f'vessel = "{vessel}"' if vessel else ""}

[gps]
port = "{gps}"
baud = {gps_baud}
{f'protocol = "{gps_protocol}"' if gps_protocol else ""}

[echosounder]
port = "{sounder}"
baud = 4800

[[link]]
url = "udpout://127.0.0.1:{udp_port}"
"""
    )
    return cfg


@pytest.fixture
def boat(tmp_path):
    port = free_port_block(socket.SOCK_DGRAM, 1)
    gcs = connect(f"udpin:127.0.0.1:{port}")
    sensors = Sensors(tmp_path)
    cfg = write_config(tmp_path, port, sensors.gps_link, sensors.sounder_link)
    try:
        with running(tmp_path, cfg) as proc:
            yield proc, gcs, sensors
    finally:
        sensors.close()
        gcs.close()


@contextlib.contextmanager
def running(tmp_path, cfg):
    """The `autopilot` binary on `cfg`, its log in tmp_path; stopped (and
    its log's tail printed) at the end."""
    ap = Process([autopilot_bin(), "--config", cfg], tmp_path / "autopilot.log")
    try:
        yield ap.proc
    finally:
        ap.stop()
        print(ap.log()[-4000:])


def wait_for(gcs, want, timeout, what):
    """The first message for which `want(msg)` is true."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = gcs.recv_match(blocking=True, timeout=0.2)
        if m is None or m.get_srcSystem() != SYSID:
            continue
        if want(m):
            return m
    pytest.fail(f"no {what} within {timeout} s")


def wait_text(gcs, texts, words, timeout):
    found = []

    def want(m):
        t = texts.feed(m)
        if t and all(w in t[1] for w in words):
            found.append(t)
            return True
        return False

    wait_for(gcs, want, timeout, f"STATUSTEXT with {words}")
    return found[0]


def fix_at(sensors, lat_from):
    def want(m):
        if m.get_type() != "GPS_RAW_INT" or m.fix_type < 3:
            return False
        return any(abs(m.lat - round(la * 1e7)) <= 2 and abs(m.lon - round(lo * 1e7)) <= 2
                   for la, lo in list(sensors.written) if la >= lat_from)
    return want


def test_gps_and_sounder_are_reported_and_an_unplugged_gps_comes_back(boat, tmp_path):
    proc, gcs, sensors = boat
    hb = wait_for(gcs, lambda m: m.get_type() == "HEARTBEAT", 10, "HEARTBEAT")
    assert hb.type == mavutil.mavlink.MAV_TYPE_SURFACE_BOAT
    wait_for(gcs, fix_at(sensors, 57.0), 10, "GPS_RAW_INT at a written position with a 3D fix")
    ds = wait_for(gcs, lambda m: m.get_type() == "DISTANCE_SENSOR", 10, "DISTANCE_SENSOR")
    assert ds.current_distance == round(DEPTH_M * 100)
    wd = wait_for(gcs, lambda m: m.get_type() == "WATER_DEPTH", 10, "WATER_DEPTH")
    assert wd.distance == pytest.approx(DEPTH_M, abs=1e-3)
    # Every sounding sent is a line of the boat's sounding log.
    logs = list((tmp_path / "state").glob(f"sys{SYSID:03}-*.soundings.csv"))
    assert len(logs) == 1, logs
    lines = logs[0].read_text().splitlines()
    assert lines[0].startswith("sysid,time_boot_ms,lat_deg,lon_deg,range_m")
    assert len(lines) > 1 and all(float(x.split(",")[4]) == pytest.approx(DEPTH_M, abs=1e-3)
                                  for x in lines[1:] if x.count(",") == 8)

    texts = Texts()
    t0 = time.monotonic()
    sensors.unplug_gps()
    sev, text = wait_text(gcs, texts, ["GPS", "lost"], 3)
    lost_s = time.monotonic() - t0
    assert sev == mavutil.mavlink.MAV_SEVERITY_WARNING
    assert str(sensors.gps_link) in text
    assert proc.poll() is None
    print(f"unplug to STATUSTEXT: {lost_s:.2f} s")
    gps_bit = mavutil.mavlink.MAV_SYS_STATUS_SENSOR_GPS
    wait_for(gcs, lambda m: m.get_type() == "SYS_STATUS"
             and m.onboard_control_sensors_present & gps_bit
             and not m.onboard_control_sensors_health & gps_bit, 4,
             "SYS_STATUS with the GPS unhealthy")
    print(f"unplug to GPS unhealthy in SYS_STATUS: {time.monotonic() - t0:.2f} s")

    t0 = time.monotonic()
    sensors.plug_gps(58.0)
    sev, text = wait_text(gcs, texts, ["GPS", "back"], 5)
    back_s = time.monotonic() - t0
    assert sev == mavutil.mavlink.MAV_SEVERITY_INFO
    wait_for(gcs, fix_at(sensors, 58.0), 5, "GPS_RAW_INT from the new port")
    print(f"plug to STATUSTEXT back: {back_s:.2f} s, to a new fix: {time.monotonic() - t0:.2f} s")
    wait_for(gcs, lambda m: m.get_type() == "SYS_STATUS"
             and m.onboard_control_sensors_health & gps_bit, 4,
             "SYS_STATUS with the GPS healthy again")
    assert proc.poll() is None


def test_garbage_on_the_gps_port_is_survived(boat):
    proc, gcs, sensors = boat
    wait_for(gcs, fix_at(sensors, 57.0), 10, "a first GPS fix")
    # What a receiver at another baud rate looks like: bytes with the high
    # bit, framing garbage, stray '$'.
    junk = bytes((i * 37 + 11) % 256 for i in range(4000))
    for k in range(0, len(junk), 500):
        sensors.garbage_on_gps(junk[k:k + 500])
        time.sleep(0.05)
    assert proc.poll() is None
    sensors.lat0 = 59.0
    wait_for(gcs, fix_at(sensors, 59.0), 10, "GPS_RAW_INT from the sentences after the garbage")
    assert proc.poll() is None


def test_a_bad_field_is_named_and_the_boat_does_not_start(tmp_path):
    cfg = write_config(tmp_path, 14550, tmp_path / "gps", tmp_path / "sounder", gps_baud=1234)
    r = subprocess.run([str(autopilot_bin()), "--config", str(cfg)], capture_output=True, text=True, timeout=20)
    assert r.returncode != 0
    assert "gps.baud" in r.stderr and "1234" in r.stderr, r.stderr


def test_a_printed_vessel_file_starts_the_boat_and_a_broken_one_is_named(tmp_path):
    printed = subprocess.run([str(autopilot_bin()), "--print-vessel"], capture_output=True,
                             text=True, timeout=20)
    assert printed.returncode == 0, printed.stderr
    assert "valid_surge_mps" in printed.stdout
    (tmp_path / "vessel.toml").write_text(printed.stdout)

    port = free_port_block(socket.SOCK_DGRAM, 1)
    gcs = connect(f"udpin:127.0.0.1:{port}")
    sensors = Sensors(tmp_path)
    cfg = write_config(tmp_path, port, sensors.gps_link, sensors.sounder_link, vessel="vessel.toml")
    try:
        with running(tmp_path, cfg) as proc:
            hb = wait_for(gcs, lambda m: m.get_type() == "HEARTBEAT", 10, "HEARTBEAT")
            assert hb.type == mavutil.mavlink.MAV_TYPE_SURFACE_BOAT
            assert proc.poll() is None
    finally:
        sensors.close()
        gcs.close()

    # A negative surge mass: the mass matrix is no longer positive definite.
    broken = printed.stdout.replace("[13.0,", "[-13.0,", 1)
    assert broken != printed.stdout
    (tmp_path / "broken.toml").write_text(broken)
    cfg = write_config(tmp_path, 14550, tmp_path / "gps", tmp_path / "sounder", vessel="broken.toml")
    r = subprocess.run([str(autopilot_bin()), "--config", str(cfg)], capture_output=True, text=True, timeout=20)
    assert r.returncode != 0
    assert "boat.vessel" in r.stderr and "broken.toml" in r.stderr, r.stderr
    cfg = write_config(tmp_path, 14550, tmp_path / "gps", tmp_path / "sounder", vessel="missing.toml")
    r = subprocess.run([str(autopilot_bin()), "--config", str(cfg)], capture_output=True, text=True, timeout=20)
    assert r.returncode != 0
    assert "boat.vessel" in r.stderr and "missing.toml" in r.stderr, r.stderr


def test_a_bad_lli_section_is_named_and_the_boat_does_not_start(tmp_path):
    cfg = write_config(tmp_path, 14550, tmp_path / "gps", tmp_path / "sounder")
    base = cfg.read_text()
    for lli, want in [('port = "/dev/ttyS1"\nbaud = 115200\nbank_capacity_mah = -1',
                       "lli.bank_capacity_mah: must be a capacity above 0 mAh, got -1"),
                      ('port = "/dev/ttyS1"', "missing field `baud`"),
                      (f'port = "{tmp_path / "gps"}"\nbaud = 115200', "is already gps.port")]:
        cfg.write_text(f"{base}\n[lli]\n{lli}\n")
        r = subprocess.run([str(autopilot_bin()), "--config", str(cfg)], capture_output=True, text=True,
                           timeout=20)
        assert r.returncode != 0
        assert want in r.stderr, r.stderr


def test_a_sounder_missing_at_start_is_told_and_taken_when_it_appears(tmp_path):
    port = free_port_block(socket.SOCK_DGRAM, 1)
    gcs = connect(f"udpin:127.0.0.1:{port}")
    gps = Pty(tmp_path / "gps")
    sounder_link = tmp_path / "sounder"
    cfg = write_config(tmp_path, port, tmp_path / "gps", sounder_link)
    ap = Process([autopilot_bin(), "--config", cfg], tmp_path / "autopilot.log")
    proc = ap.proc
    sounder = None
    try:
        texts = Texts()
        sev, text = wait_text(gcs, texts, ["Echosounder", "missing"], 10)
        assert sev == mavutil.mavlink.MAV_SEVERITY_WARNING
        assert proc.poll() is None
        sounder = Pty(sounder_link)
        wait_text(gcs, texts, ["Echosounder", "back"], 5)
        end = time.monotonic() + 5
        while time.monotonic() < end:
            sounder.write(dbt(4.5))
            m = gcs.recv_match(type="DISTANCE_SENSOR", blocking=True, timeout=0.2)
            if m is not None and m.current_distance == 450:
                break
        else:
            pytest.fail("no DISTANCE_SENSOR at the depth written after the sounder appeared")
    finally:
        ap.stop()
        gps.close()
        if sounder is not None:
            sounder.close()
        gcs.close()


def test_a_ublox_speaking_ubx_nav_pvt_is_read_and_survives_garbage(tmp_path):
    """protocol = "ubx": NAV-PVT frames packed here, GPS_RAW_INT at the
    written position with the written fix type; garbage and a cut frame
    on the port, then fixes again."""
    port = free_port_block(socket.SOCK_DGRAM, 1)
    gcs = connect(f"udpin:127.0.0.1:{port}")
    gps = Pty(tmp_path / "gps")
    sounder = Pty(tmp_path / "sounder")
    cfg = write_config(tmp_path, port, tmp_path / "gps", tmp_path / "sounder", gps_protocol="ubx")
    ap = Process([autopilot_bin(), "--config", cfg], tmp_path / "autopilot.log")
    proc = ap.proc
    state = {"lat": 57.0, "fix_type": 3, "flags": 0x01, "junk": b""}
    written = []
    lock = threading.Lock()
    stop = threading.Event()

    def writer():
        i = 0
        while not stop.is_set():
            with lock:
                lat = state["lat"] + i * 1e-6
                written.append((lat, state["fix_type"], state["flags"]))
                gps.write(state["junk"] + nav_pvt(time.time(), lat, 9.9, state["fix_type"], state["flags"]))
                state["junk"] = b""
            i += 1
            time.sleep(0.2)

    def fix_like(lat_from, want_type):
        def want(m):
            if m.get_type() != "GPS_RAW_INT" or m.fix_type != want_type:
                return False
            return any(abs(m.lat - round(la * 1e7)) <= 1 and abs(m.lon - 99_000_000) <= 1
                       for la, _, _ in list(written) if la >= lat_from)
        return want

    thread = threading.Thread(target=writer, daemon=True)
    thread.start()
    try:
        m = wait_for(gcs, fix_like(57.0, mavutil.mavlink.GPS_FIX_TYPE_3D_FIX), 10,
                     "GPS_RAW_INT at a written NAV-PVT position with a 3D fix")
        assert m.satellites_visible == 11
        assert m.vel == 150 and m.cog == 4500, (m.vel, m.cog)
        assert (m.eph, m.h_acc, m.v_acc, m.vel_acc, m.alt_ellipsoid) == (130, 1200, 2500, 200, 42000), m
        # RTK fixed (carrSoln 2, diffSoln) is told as such.
        with lock:
            state.update(lat=57.1, flags=0x83)
        wait_for(gcs, fix_like(57.1, mavutil.mavlink.GPS_FIX_TYPE_RTK_FIXED), 5, "an RTK fixed fix")
        # Garbage at another baud rate, a frame cut short, then good frames.
        junk = bytes((i * 37 + 11) % 256 for i in range(4000))
        cut = nav_pvt(time.time(), 1.0, 1.0)[:50]
        for k in range(0, len(junk), 500):
            with lock:
                state["junk"] = junk[k:k + 500] + cut
            time.sleep(0.25)
        assert proc.poll() is None
        with lock:
            state.update(lat=59.0, flags=0x01, fix_type=2)
        wait_for(gcs, fix_like(59.0, mavutil.mavlink.GPS_FIX_TYPE_2D_FIX), 10,
                 "GPS_RAW_INT from the frames after the garbage")
        # No fix: no position is made up.
        with lock:
            state.update(lat=60.0, fix_type=0, flags=0)
        m = wait_for(gcs, lambda m: m.get_type() == "GPS_RAW_INT" and m.fix_type <= 1, 5, "a no-fix GPS_RAW_INT")
        assert abs(m.lat - 600_000_000) > 10_000
        assert proc.poll() is None
    finally:
        stop.set()
        thread.join()
        ap.stop()
        gps.close()
        sounder.close()
        gcs.close()
        print(ap.log()[-4000:])


class Board(threading.Thread):
    """The LLI board on a pty: HIGHRES_IMU at 20 Hz (a level boat at rest)
    and both banks' BATTERY_STATUS at 2 Hz out, FLEET_LLI_PROPELLERS in."""

    def __init__(self, link: Path, dialect):
        super().__init__(daemon=True)
        self.pty = Pty(link)
        self.mav = dialect.MAVLink(None, srcSystem=SYSID, srcComponent=158)
        self.dialect = dialect
        self.imu_on = True
        self.stop = False
        self.commands = []  # (monotonic s, pwm)
        self.start()

    def run(self):
        d, k = self.dialect, 0
        while not self.stop:
            t_us = int(time.monotonic() * 1e6)
            out = b""
            if self.imu_on:
                out += self.mav.highres_imu_encode(
                    t_us, 0.0, 0.0, -9.82, 0.0, 0.0, 0.0, 0.16, 0.01, 0.47,
                    float("nan"), float("nan"), float("nan"), float("nan"), 0x1ff, 0).pack(self.mav)
            if k % 10 == 0:
                for bank in (0, 1):
                    cells = [4000 + 10 * bank] * 4 + [65535] * 6
                    out += self.mav.battery_status_encode(
                        bank, d.MAV_BATTERY_FUNCTION_ALL, d.MAV_BATTERY_TYPE_LIPO, 32767, cells,
                        250 + bank, 1200, -1, -1).pack(self.mav)
            self.pty.write(out)
            try:
                got = os.read(self.pty.master, 4096)
            except OSError:
                got = b""
            for m in self.mav.parse_buffer(got) or []:
                if m.get_type() == "FLEET_LLI_PROPELLERS":
                    self.commands.append((time.monotonic(), list(m.pwm)))
            k += 1
            time.sleep(0.05)

    def close(self):
        self.stop = True
        self.join()
        self.pty.close()


def test_the_lli_board_gives_attitude_and_battery_takes_commands_and_its_loss_is_told(tmp_path,
                                                                                        fleet_dialect):
    port = free_port_block(socket.SOCK_DGRAM, 1)
    gcs = connect(f"udpin:127.0.0.1:{port}")
    board = Board(tmp_path / "lli", fleet_dialect)
    cfg = write_config(tmp_path, port, tmp_path / "gps", tmp_path / "sounder")
    cfg.write_text(cfg.read_text() + f'\n[lli]\nport = "{tmp_path / "lli"}"\nbaud = 115200\n'
                   'bank_capacity_mah = 4800\n')
    ap = Process([autopilot_bin(), "--config", cfg], tmp_path / "autopilot.log")
    proc = ap.proc
    # (The AHRS bit waits for the EKF, which needs a GPS: none here.)
    inertial = mavutil.mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavutil.mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    try:
        # The board's samples make an attitude: level, and its health bits set.
        wait_for(gcs, lambda m: m.get_type() == "SYS_STATUS"
                 and m.onboard_control_sensors_health & inertial == inertial, 15,
                 "SYS_STATUS with gyro and accelerometer healthy")
        att = wait_for(gcs, lambda m: m.get_type() == "ATTITUDE", 5, "ATTITUDE")
        assert abs(att.roll) < 0.02 and abs(att.pitch) < 0.02, att
        # Both banks as the board measured them.
        b1 = wait_for(gcs, lambda m: m.get_type() == "BATTERY_STATUS" and m.id == 1, 5,
                      "BATTERY_STATUS of bank 1")
        assert list(b1.voltages[:4]) == [4010] * 4 and b1.current_battery == 251, b1
        # 1200 mAh drawn of the configured 4800: 75 % left.
        assert b1.current_consumed == 1200 and b1.battery_remaining == 75, b1
        # A thruster command every control tick, all stop while disarmed.
        n0 = len(board.commands)
        time.sleep(2.0)
        cmds = board.commands[n0:]
        assert len(cmds) >= 30, f"{len(cmds)} commands in 2 s"
        assert all(pwm == [0, 0, 0, 0] for _, pwm in cmds), cmds[:3]

        # The IMU falls silent: the inertial health bits drop.
        board.imu_on = False
        t0 = time.monotonic()
        wait_for(gcs, lambda m: m.get_type() == "SYS_STATUS"
                 and not m.onboard_control_sensors_health & mavutil.mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO,
                 5, "SYS_STATUS with the gyro unhealthy")
        print(f"IMU silent to gyro unhealthy: {time.monotonic() - t0:.2f} s")
        # The board unplugged: told, and the autopilot goes on.
        texts = Texts()
        board.close()
        sev, text = wait_text(gcs, texts, ["LLI", "lost"], 5)
        assert sev == mavutil.mavlink.MAV_SEVERITY_WARNING and str(tmp_path / "lli") in text, text
        assert proc.poll() is None
    finally:
        ap.stop()
        if not board.stop:
            board.close()
        gcs.close()
        print(ap.log()[-3000:])
