"""What a new user found unanswered or mishandled, tried again over the wire
with pymavlink against the real `sitl` binary, each answered as ArduPilot
answers it: numbers outside the dialect's enums, MAVLink 1 requests, two
clients with the same ids, a flood, a crowd of UDP senders, SET_MODE's
acknowledgement, and log lines written to a file."""
import socket
import time

import pytest

from support.dialect import mav1, mav2
from support.gcs import AUTOPILOT, BOAT, gcs_heartbeat, wait_for, wait_heartbeat
from support.mission import send_item, survey_mission, upload

pytestmark = pytest.mark.timeout(120)


def test_a_command_number_outside_the_dialect_gets_unsupported(sitl_run):
    s = sitl_run()
    c = s.tcp()
    wait_heartbeat(c)
    for send in (
        lambda: c.mav.command_long_send(BOAT, AUTOPILOT, 31999, 0, 1, 2, 3, 4, 5, 6, 7),
        lambda: c.mav.command_int_send(BOAT, AUTOPILOT, 0, 31998, 0, 0, 1, 2, 3, 4, 5, 6, 7),
    ):
        send()
    acks = []
    deadline = time.monotonic() + 5
    while len(acks) < 2 and time.monotonic() < deadline:
        a = c.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if a is not None:
            acks.append(a)
    assert [(a.command, a.result) for a in acks] == [
        (31999, mav2.MAV_RESULT_UNSUPPORTED), (31998, mav2.MAV_RESULT_UNSUPPORTED)]
    assert all(a.target_system == 255 and a.target_component == 190 for a in acks)
    c.close()


def mission_ack(c, timeout=3.0):
    return wait_for(c, "MISSION_ACK", lambda m: m.target_system == 255, timeout)


@pytest.mark.parametrize("field,value,result", [
    ("frame", 99, mav2.MAV_MISSION_UNSUPPORTED_FRAME),
    ("command", 31999, mav2.MAV_MISSION_UNSUPPORTED),
])
def test_an_item_outside_the_dialect_ends_the_upload_with_its_error_at_once(
        sitl_run, field, value, result):
    s = sitl_run()
    c = s.tcp()
    wait_heartbeat(c)
    items = survey_mission(3)
    c.mav.mission_count_send(BOAT, AUTOPILOT, len(items), 0)
    req = wait_for(c, "MISSION_REQUEST_INT", lambda m: m.seq == 0, 3)
    assert req.seq == 0
    send_item(c, items[0])
    wait_for(c, "MISSION_REQUEST_INT", lambda m: m.seq == 1, 3)
    bad = dict(items[1], **{field: value})
    t0 = time.monotonic()
    send_item(c, bad)
    ack = mission_ack(c)
    assert ack.type == result, mav2.enums["MAV_MISSION_RESULT"][ack.type].name
    # At once, not after the 7.5 s the upload would take to time out.
    assert time.monotonic() - t0 < 2.0
    # The stored (empty) mission is unaltered.
    c.mav.mission_request_list_send(BOAT, AUTOPILOT, 0)
    count = wait_for(c, "MISSION_COUNT", lambda m: m.target_system == 255, 3)
    assert count.count == 0
    c.close()


def test_an_undefined_mission_type_is_answered_unsupported(sitl_run):
    s = sitl_run()
    c = s.tcp()
    wait_heartbeat(c)
    for send in (
        lambda: c.mav.mission_count_send(BOAT, AUTOPILOT, 3, 7),
        lambda: c.mav.mission_request_list_send(BOAT, AUTOPILOT, 7),
        lambda: c.mav.mission_clear_all_send(BOAT, AUTOPILOT, 7),
    ):
        send()
        ack = mission_ack(c)
        assert (ack.type, ack.mission_type) == (mav2.MAV_MISSION_UNSUPPORTED, 7)
    c.close()


def test_a_param_set_with_an_undefined_type_sets_the_value(sitl_run):
    s = sitl_run()
    c = s.tcp()
    wait_heartbeat(c)
    c.mav.param_set_send(BOAT, AUTOPILOT, b"WP_SPEED", 1.75, 99)
    v = wait_for(c, "PARAM_VALUE", lambda m: m.param_id == "WP_SPEED", 5)
    assert v.param_value == pytest.approx(1.75)
    c.mav.param_request_read_send(BOAT, AUTOPILOT, b"WP_SPEED", -1)
    v = wait_for(c, "PARAM_VALUE", lambda m: m.param_id == "WP_SPEED", 5)
    assert v.param_value == pytest.approx(1.75)
    c.close()


def test_set_mode_is_acknowledged_as_command_11(sitl_run):
    s = sitl_run()
    c = s.tcp()
    wait_heartbeat(c)
    c.mav.set_mode_send(BOAT, mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0)  # MANUAL
    ack = wait_for(c, "COMMAND_ACK", lambda a: a.target_system == 255, 5)
    assert (ack.command, ack.result) == (11, mav2.MAV_RESULT_ACCEPTED)
    hb = wait_for(c, "HEARTBEAT", lambda h: h.custom_mode == 0, 5)
    assert hb.custom_mode == 0
    c.close()


class V1Client:
    """A MAVLink 1 ground station on a raw TCP socket (pymavlink's v1.0
    dialect), as old scripts and some radios speak."""

    def __init__(self, port):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5)
        self.sock.settimeout(0.2)
        self.mav = mav1.MAVLink(self, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True

    def write(self, data):
        self.sock.sendall(data)

    def recv_match(self, mtype, cond=lambda m: True, timeout=5.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                data = self.sock.recv(4096)
            except socket.timeout:
                continue
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() == mtype and cond(m):
                    return m
        return None


def test_mavlink1_requests_are_answered_in_mavlink1(sitl_run):
    s = sitl_run()
    c = V1Client(s.tcp_port())
    c.mav.heartbeat_send(mav1.MAV_TYPE_GCS, mav1.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    hb = c.recv_match("HEARTBEAT", lambda m: m.get_srcSystem() == BOAT)
    assert hb is not None and hb.type == mav1.MAV_TYPE_SURFACE_BOAT
    c.mav.param_request_read_send(BOAT, AUTOPILOT, b"WP_SPEED", -1)
    v = c.recv_match("PARAM_VALUE", lambda m: m.param_id == "WP_SPEED")
    assert v is not None, "PARAM_REQUEST_READ in MAVLink 1 answered"
    c.mav.command_long_send(BOAT, AUTOPILOT, mav1.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    a = c.recv_match("COMMAND_ACK", lambda m: m.command == mav1.MAV_CMD_REQUEST_MESSAGE)
    assert a is not None and a.result == mav1.MAV_RESULT_ACCEPTED
    c.mav.mission_request_list_send(BOAT, AUTOPILOT)
    n = c.recv_match("MISSION_COUNT", lambda m: m.target_system == 255)
    assert n is not None and n.count == 0
    c.sock.close()


def test_two_clients_with_the_same_ids_each_get_their_own_answers(sitl_run):
    """Two scripts are both 255/190: one sends heartbeats at 10 Hz while the
    other uploads 60 items; the uploader's requests must not go astray."""
    s = sitl_run()
    chatty, uploader = s.tcp(), s.tcp()
    wait_heartbeat(chatty)
    wait_heartbeat(uploader)
    items = survey_mission(59)
    stop = time.monotonic() + 60
    import threading
    done = threading.Event()

    def chat():
        while not done.is_set() and time.monotonic() < stop:
            gcs_heartbeat(chatty)
            chatty.recv_match(blocking=False)
            time.sleep(0.1)

    t = threading.Thread(target=chat, daemon=True)
    t.start()
    try:
        t0 = time.monotonic()
        ack, stats = upload(uploader, items, timeout=30)
        took = time.monotonic() - t0
    finally:
        done.set()
        t.join()
    assert ack.type == mav2.MAV_MISSION_ACCEPTED
    # One request per item: none was lost to the other client and re-sent.
    assert stats["MISSION_REQUEST_INT"] == len(items), stats
    assert took < 3.0, f"60 items took {took:.1f} s"
    chatty.close()
    uploader.close()


def test_a_flooding_client_still_gets_every_heartbeat(sitl_run):
    """A client that asks far faster than it reads: frames for it are
    dropped, its HEARTBEATs never."""
    s = sitl_run()
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect(("127.0.0.1", s.tcp_port()))
    sock.setblocking(False)

    class Out:
        def write(self, data):
            try:
                sock.sendall(data)
            except BlockingIOError:
                pass

    mav = mav2.MAVLink(Out(), srcSystem=255, srcComponent=190)
    mav.robust_parsing = True
    t0 = time.monotonic()
    heartbeats = 0
    versions = 0
    asked = 0
    # 6 s: ask for AUTOPILOT_VERSION (~100 bytes with its ACK) as fast as
    # pymavlink can, and read only in one short burst per second.
    while time.monotonic() - t0 < 6.0:
        burst_end = time.monotonic() + 0.9
        while time.monotonic() < burst_end:
            for _ in range(50):
                mav.command_long_send(BOAT, AUTOPILOT, mav2.MAV_CMD_REQUEST_MESSAGE, 0, 148,
                                      0, 0, 0, 0, 0, 0)
                asked += 1
            time.sleep(0.001)
        read_end = time.monotonic() + 0.1
        while time.monotonic() < read_end:
            try:
                data = sock.recv(512)
            except BlockingIOError:
                time.sleep(0.005)
                continue
            for m in mav.parse_buffer(data) or []:
                if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == BOAT:
                    heartbeats += 1
                elif m.get_type() == "AUTOPILOT_VERSION":
                    versions += 1
    # Read what was queued for us, for two more seconds (telemetry goes on
    # flowing, so "until quiet" never comes).
    sock.setblocking(True)
    sock.settimeout(0.2)
    drain_end = time.monotonic() + 2.0
    while time.monotonic() < drain_end:
        try:
            data = sock.recv(65536)
        except socket.timeout:
            continue
        if not data:
            break
        for m in mav.parse_buffer(data) or []:
            if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == BOAT:
                heartbeats += 1
            elif m.get_type() == "AUTOPILOT_VERSION":
                versions += 1
    sock.close()
    elapsed = time.monotonic() - t0
    assert versions < asked / 2, f"{versions} answers to {asked} requests: the flood was too slow"
    assert heartbeats >= int(elapsed) - 1, f"{heartbeats} heartbeats in {elapsed:.1f} s"


def test_a_crowd_of_udp_senders_gets_telemetry_only_up_to_the_cap(sitl_run):
    """200 source ports each send one HEARTBEAT to the boat's UDP port: at
    most 32 of them become links (a sender that speaks is kept, the rest
    are refused while the table is full)."""
    s = sitl_run()
    crowd = []
    boat = ("127.0.0.1", s.udp_bind_port())
    frame = mav2.MAVLink(None, srcSystem=200, srcComponent=1).heartbeat_encode(
        mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(
        mav2.MAVLink(None, srcSystem=200, srcComponent=1))
    for _ in range(200):
        u = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        u.bind(("127.0.0.1", 0))
        u.setblocking(False)
        u.sendto(frame, boat)
        crowd.append(u)
    # Telemetry goes out at 1-10 Hz: within two seconds every link has had
    # some; the assertion is on how many, which no timing can raise.
    time.sleep(2.0)
    heard = 0
    for u in crowd:
        try:
            u.recv(2048)
            heard += 1
        except BlockingIOError:
            pass
        u.close()
    assert 1 <= heard <= 32, heard
    assert "UDP peer refused" in s.log()


def test_log_lines_in_a_file_carry_no_colour_codes(sitl_run):
    s = sitl_run()
    c = s.tcp()
    wait_heartbeat(c)
    c.close()
    s.stop()
    log = s.log()
    assert "boat ready" in log
    assert "\x1b[" not in log
