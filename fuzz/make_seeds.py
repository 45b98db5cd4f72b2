"""Writes the committed seed corpus of the fuzz targets (`seeds/TARGET/`):
real frames made by pymavlink, NMEA 0183 streams, and the structured inputs of the targets
that drive a vehicle or a protocol service (see `fleet_link::fuzzing`:
flags, time step, message id, sender, payload length, payload).

Run from the repository with the test environment's Python:
    python fuzz/make_seeds.py
Inputs that fuzzing found are added beside these by hand (`regress-*`);
`seeds/stored_plan/` holds plan files a `sitl` boat saved.
"""
import os
import shutil
import struct
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav2  # noqa: E402
from pymavlink.dialects.v10 import ardupilotmega as mav1  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SEEDS = HERE / "seeds"


class Sink:
    def write(self, b):
        pass


def link(v1=False, sysid=255, compid=190):
    m = (mav1 if v1 else mav2).MAVLink(Sink(), srcSystem=sysid, srcComponent=compid)
    return m


def frame(msg, v1=False, sysid=255, compid=190):
    return bytes(msg.pack(link(v1, sysid, compid)))


def payload(msg):
    """The payload bytes of a MAVLink 2 frame (trailing zeros cut, as sent)."""
    b = frame(msg)
    return b[10:10 + b[1]]


def record(msg, dt=1, flags=0, sysid=255, compid=190):
    p = payload(msg)
    return bytes([flags, dt]) + struct.pack("<H", msg.id) + bytes([sysid, compid, len(p)]) + p


def write(target, name, data):
    d = SEEDS / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data)


def main():
    for d in SEEDS.glob("*"):
        if d.name == "stored_plan":
            continue  # files a boat saved (sitl), not made here
        for f in d.glob("seed-*"):
            f.unlink()
    m = mav2.MAVLink(Sink(), srcSystem=255, srcComponent=190)
    hb = m.heartbeat_encode(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 4)
    item = m.mission_item_int_encode(1, 1, 0, 3, 16, 1, 1, 0.0, 2.0, 0.0, float("nan"),
                                     570500000, 99200000, 0.0, 0)
    pset = m.param_set_encode(1, 1, b"WP_SPEED", 1.5, mav2.MAV_PARAM_TYPE_REAL32)

    # The frame decoder: real frames, one v1, one with noise between.
    write("frame_decoder", "seed-heartbeat-v2", frame(hb))
    write("frame_decoder", "seed-param-set-v1",
          frame(mav1.MAVLink_param_set_message(1, 1, b"WP_SPEED", 1.5, 9), v1=True))
    write("frame_decoder", "seed-items-noise",
          bytes([0]) + frame(item) + b"\xfd\x03junk" + frame(hb))

    # The mission server: an upload of three items, a download, a clear.
    up = [record(m.mission_count_encode(1, 1, 3, 0))]
    for seq in range(3):
        it = m.mission_item_int_encode(1, 1, seq, 3, 16, int(seq == 0), 1, 0.0, 2.0, 0.0,
                                       float("nan"), 570500000 + seq * 1000, 99200000, 0.0, 0)
        up.append(record(it, dt=0))
    up.append(record(m.mission_request_list_encode(1, 1, 0)))
    up += [record(m.mission_request_int_encode(1, 1, s, 0), dt=0) for s in range(3)]
    up.append(record(m.mission_ack_encode(1, 1, 0, 0)))
    write("mission_server", "seed-upload-download", b"".join(up))
    fence = [record(m.mission_count_encode(1, 1, 3, 1))]
    for seq in range(3):
        fence.append(record(m.mission_item_int_encode(1, 1, seq, 0, 5001, 0, 1, 3.0, 0, 0, 0,
                                                      570500000 + seq * 700, 99200000 + seq * 300,
                                                      0.0, 1), dt=0))
    fence.append(record(m.mission_clear_all_encode(1, 1, 1), dt=30))
    write("mission_server", "seed-fence-clear", b"".join(fence))

    # The parameter service: a list, a read by name and index, sets.
    params = [record(hb), record(m.param_request_list_encode(1, 1)),
              record(m.param_request_read_encode(1, 1, b"WP_RADIUS", -1)),
              record(m.param_request_read_encode(1, 1, b"", 3)), record(pset),
              record(m.param_set_encode(1, 1, b"WP_SPEED", float("nan"), 9))]
    write("param_service", "seed-list-read-set", b"".join(params))

    # The whole vehicle: a GCS heartbeat, commands, a mode, a mission.
    veh = [record(hb),
           record(m.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)),
           record(m.set_mode_encode(1, 1, 15)),
           record(m.command_int_encode(1, 1, 6, 192, 0, 0, -1, 0, 0, 0, 570510000, 99210000, 0)),
           record(m.request_data_stream_encode(1, 1, 0, 4, 1)),
           record(m.command_long_encode(1, 1, 176, 0, 1, 10, 0, 0, 0, 0, 0))] + up[:4] + params[2:]
    write("vehicle", "seed-gcs-session", b"".join(veh))

    # Files.
    data = ROOT / "mission" / "tests" / "data"
    shutil.copy(data / "survey_qgc.plan", SEEDS / "plan_file" / "seed-survey_qgc.plan")
    for g in ("harbour", "concave", "pillars"):
        shutil.copy(data / f"{g}.geojson", SEEDS / "geojson_file" / f"seed-{g}.geojson")
    shutil.copy(data / "basin.kml", SEEDS / "kml_file" / "seed-basin.kml")
    write("waypoints_file", "seed-mission.waypoints", (
        "QGC WPL 110\n"
        "0\t1\t0\t16\t0\t0\t0\t0\t57.05\t9.92\t0\t1\n"
        "1\t0\t3\t16\t0\t2\t0\tnan\t57.0503\t9.9201\t0\t1\n"
        "2\t0\t3\t178\t1\t1.5\t-1\t0\t0\t0\t0\t1\n"
        "3\t0\t3\t21\t0\t0\t0\t0\t57.0505\t9.9203\t0\t1\n").encode())
    write("param_file", "seed-params.txt",
          b"# survey-boat parameters v1\nWP_SPEED 1.5\nWP_RADIUS 2.3\nHDG_P -0\n"
          b"OLD_PARAM 4\n# end 4\n")

    # NMEA 0183: a u-blox M8 (GN talker, GST on), an NMEA 2.1 SiRF, a
    # Garmin sounder (DPT and DBT) and an Airmar (DBT, no checksum), a
    # receiver without fix; cut lines and noise between.
    def nmea(payload):
        x = 0
        for c in payload.encode():
            x ^= c
        return f"${payload}*{x:02X}\r\n".encode()

    ublox = b"".join(nmea(p) for p in (
        "GNRMC,083559.00,A,5703.00000,N,00955.20000,E,3.887,77.52,161226,,,A,V",
        "GNVTG,77.52,T,,M,3.887,N,7.199,K,A",
        "GNGGA,083559.00,5703.00000,N,00955.20000,E,1,12,0.86,12.4,M,41.2,M,,",
        "GNGSA,A,3,05,07,13,15,18,23,24,,,,,,1.52,0.86,1.25,1",
        "GNGSA,A,3,65,66,72,73,88,,,,,,,,1.52,0.86,1.25,2",
        "GPGSV,2,1,07,05,32,286,41,07,15,046,38,13,61,187,45,15,44,233,40,1",
        "GNGST,083559.00,12.0,0.80,0.60,45.0,0.71,0.62,1.40",
        "GNRMC,083600.00,A,5703.00100,N,00955.20200,E,3.901,77.60,161226,,,A,V",
        "GNVTG,77.60,T,,M,3.901,N,7.225,K,A",
        "GNGGA,083600.00,5703.00100,N,00955.20200,E,1,12,0.86,12.5,M,41.2,M,,",
        "GNGSA,A,3,05,07,13,15,18,23,24,,,,,,1.52,0.86,1.25,1",
        "GNGST,083600.00,12.0,0.80,0.60,45.0,0.71,0.62,1.40"))
    write("nmea", "seed-ublox-m8", ublox)
    write("nmea", "seed-sirf", b"".join(nmea(p) for p in (
        "GPGGA,111500.000,3351.46800,S,15112.34500,E,1,07,1.2,3.1,M,42.5,M,,0000",
        "GPGSA,A,3,07,02,26,27,09,04,15,,,,,,2.0,1.2,1.6",
        "GPRMC,111500.000,A,3351.46800,S,15112.34500,E,2.10,185.3,161226,,",
        "GPGGA,111501.000,3351.46900,S,15112.34400,E,1,07,1.2,3.1,M,42.5,M,,0000",
        "GPRMC,111501.000,A,3351.46900,S,15112.34400,E,2.10,185.3,161226,,")))
    write("nmea", "seed-no-fix", b"".join(nmea(p) for p in (
        "GPGGA,,,,,,0,00,99.99,,,,,,",
        "GPRMC,,V,,,,,,,,,,N",
        "GPGSA,A,1,,,,,,,,,,,,,99.99,99.99,99.99",
        "GNRMC,083559.00,V,,,,,,,161226,,,N,V",
        "GNGGA,083559.00,,,,,0,00,99.99,,,,,,")))
    write("nmea", "seed-sounders", b"".join(nmea(p) for p in (
        "SDDPT,4.2,0.4,100.0",
        "SDDBT,13.8,f,4.2,M,2.3,F",
        "SDDPT,,0.4,100.0",
        "SDDBT,,f,,M,,F")) + b"$IIDBT,036.3,f,011.1,M,006.0,F\r\n$YXDBT,,f,,M,006.0,F\n")
    write("nmea", "seed-cut-and-noise",
          ublox[:40] + bytes(range(0, 256, 7)) + b"\r\n" + ublox[40:]
          + b"$GPGGA,1,2,3*00\r\n" + b"$GPGSV," + b"1" * 150 + b"\r\n" + ublox[:200])

    # UBX: NAV-PVT of a u-blox M8 (3D, RTK fixed, a cold start), NAV-SAT
    # and ACK-ACK between; a cut frame, a bad checksum and noise.
    def ubx(cls, mid, body):
        f = struct.pack("<BBH", cls, mid, len(body)) + body
        a = b = 0
        for c in f:
            a = (a + c) & 0xFF
            b = (b + a) & 0xFF
        return b"\xb5\x62" + f + bytes((a, b))

    def nav_pvt(fix_type, flags, lat, lon, sats, valid=0x07):
        return ubx(1, 7, struct.pack(
            "<IHBBBBBBIiBBBBiiiiIIiiiiiIIHB5sihH",
            475_200_000, 2026, 6, 1, 12, 0, 0, valid, 50, 0, fix_type, flags, 0xE0, sats,
            round(lon * 1e7), round(lat * 1e7), 41_234, 1_234, 1_200, 2_500,
            1_000, 500, 0, 1_118, 2_656_505, 120, 1_000_000, 127, 0, bytes(5), 0, 0, 0))

    m8 = (nav_pvt(3, 0x01, 57.05, 9.92, 14) + ubx(1, 0x35, bytes(8 + 12 * 2))
          + nav_pvt(3, 0x83, 57.050001, 9.920001, 17) + ubx(5, 1, b"\x06\x01"))
    write("ubx", "seed-ublox-m8", m8)
    write("ubx", "seed-cold-start", nav_pvt(0, 0, 0, 0, 0, valid=0)
          + nav_pvt(2, 0x01, -33.8578, 151.2057, 5))
    bad = bytearray(nav_pvt(3, 0x01, 57.05, 9.92, 14))
    bad[-1] ^= 0x40
    write("ubx", "seed-cut-and-noise", m8[:40] + bytes(range(0, 256, 7)) + bytes(bad)
          + b"\xb5\x62\x01\x07\x54\x00" + m8[:30] + b"\xb5\x62\x01\x07\xff\xff" + m8)


if __name__ == "__main__":
    main()
