"""MAVLink 2 signing on a boat of `sitl run`, driven by pymavlink and by
MAVProxy's `signing` module: the key is set over TCP (the trusted link),
and then over UDP an unsigned DO_SET_MODE is ignored and a signed one
obeyed, a replayed signed frame is refused, and key and signing survive a
restart. `gcs-bridge` forwards signed frames byte for byte, so the boat
takes them on its untrusted UDP port; given the key, the bridge itself
refuses unsigned frames from its untrusted endpoints. A refused sender
gets nothing, spoofed unsigned and MAVLink 1 frames from a signing
station's address leave its link signed MAVLink 2 (CVE-2020-10283), and
the boat's signing timestamps stay at the clock across quick restarts and
after a frame stamped a year ahead."""
import hashlib
import socket
import stat
import time

import pytest

from support.dialect import mav2
from support.gcs import AUTOPILOT, BOAT, command, connect, gcs_heartbeat, wait_heartbeat
from support.procs import free_port_block, mavproxy

pytestmark = pytest.mark.timeout(240)

PASSPHRASE = "harbour survey"
KEY = hashlib.sha256(PASSPHRASE.encode()).digest()
MANUAL, HOLD = 0, 4


def texts_until(conn, pred, timeout=20.0, what="a STATUSTEXT"):
    """Reads STATUSTEXTs from the boat until one satisfies `pred`."""
    deadline = time.monotonic() + timeout
    seen = []
    while time.monotonic() < deadline:
        m = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5)
        if m is None or m.get_srcSystem() != BOAT:
            continue
        seen.append(m.text)
        if pred(m.text):
            return m.text
    pytest.fail(f"no {what} within {timeout} s; saw {seen}")


def mode_of(conn, timeout=10.0):
    m = wait_heartbeat(conn, timeout)
    return m.custom_mode


def set_mode_frame(conn, mode):
    """DO_SET_MODE as bytes, signed when `conn` signs (pymavlink's own encoder)."""
    msg = conn.mav.command_long_encode(BOAT, AUTOPILOT, mav2.MAV_CMD_DO_SET_MODE, 0, 1, mode,
                                       0, 0, 0, 0, 0)
    return msg.pack(conn.mav)


def wait_ack(conn, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        a = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if a is not None and a.command == mav2.MAV_CMD_DO_SET_MODE:
            return a
    return None


def set_key_over_tcp(s):
    """pymavlink: SETUP_SIGNING to the boat over its TCP port, then sign
    locally too; waits for the boat to say signing is on."""
    tcp = s.tcp()
    wait_heartbeat(tcp)
    now = int((time.time() - 1420070400) * 1e5)
    tcp.mav.setup_signing_send(BOAT, AUTOPILOT, list(KEY), now)
    tcp.setup_signing(KEY, sign_outgoing=True)
    texts_until(tcp, lambda t: t.startswith("Signing on"), what="'Signing on'")
    hb = wait_heartbeat(tcp)
    assert hb.get_signed(), "the boat signs what it sends"
    return tcp


def udp_client(s, key=None):
    """A pymavlink client of the boat's own (untrusted) UDP socket."""
    u = connect(f"udpout:127.0.0.1:{s.udp_bind_port(0)}")
    if key is not None:
        u.setup_signing(key, sign_outgoing=True, link_id=2)
    gcs_heartbeat(u)
    return u


def test_pymavlink_sets_the_key_over_tcp_then_udp_takes_only_signed_frames_and_it_survives_a_restart(
        sitl_run):
    s = sitl_run()
    tcp = set_key_over_tcp(s)
    key_file = s.state_dir / "sys001" / "signing.key"
    assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
    assert KEY.hex() in key_file.read_text()

    # Unsigned over UDP: ignored, and counted (the boat reports rejects).
    plain = udp_client(s)
    plain.write(set_mode_frame(plain, MANUAL))
    texts_until(tcp, lambda t: "unsigned" in t, what="an 'unsigned' reject report")
    assert mode_of(tcp) == HOLD
    plain.close()

    # Signed over UDP: obeyed, and the answer is signed.
    u = udp_client(s, KEY)
    ack = command(u, mav2.MAV_CMD_DO_SET_MODE, 1, MANUAL)
    assert ack.result == mav2.MAV_RESULT_ACCEPTED
    assert ack.get_signed()
    assert mode_of(tcp) == MANUAL

    # The same signed bytes twice: the copy is refused as a replay.
    frame = set_mode_frame(u, HOLD)
    u.write(frame)
    assert wait_ack(u).result == mav2.MAV_RESULT_ACCEPTED
    u.write(frame)
    texts_until(tcp, lambda t: "replay" in t, what="a 'replay' reject report")
    assert wait_ack(u, timeout=1.0) is None, "a replay is not answered"
    u.close()
    tcp.close()

    # Restart on the same state directory: still signing, same key.
    s.stop()
    s2 = sitl_run(state_dir=s.state_dir)
    watch = s2.tcp()
    # pymavlink marks a frame signed only when it checked the signature.
    watch.setup_signing(KEY, sign_outgoing=True)
    hb = wait_heartbeat(watch)
    assert hb.get_signed(), "signing is on again after the restart"
    assert "signing on (key from the state directory)" in s2.log()
    plain = udp_client(s2)
    plain.write(set_mode_frame(plain, MANUAL))
    texts_until(watch, lambda t: "unsigned" in t, what="an 'unsigned' reject report")
    assert mode_of(watch) == HOLD
    u = udp_client(s2, KEY)
    ack = command(u, mav2.MAV_CMD_DO_SET_MODE, 1, MANUAL)
    assert ack.result == mav2.MAV_RESULT_ACCEPTED
    # A wrong key is refused as a bad signature.
    wrong = udp_client(s2, hashlib.sha256(b"guess").digest())
    wrong.write(set_mode_frame(wrong, HOLD))
    texts_until(watch, lambda t: "badsig" in t, what="a 'badsig' reject report")
    assert mode_of(watch) == MANUAL
    for c in (plain, u, wrong, watch):
        c.close()


def test_setup_signing_over_udp_is_refused_and_the_zero_key_turns_signing_off(sitl_run):
    s = sitl_run()
    watch = s.tcp()
    wait_heartbeat(watch)
    u = udp_client(s)
    u.mav.setup_signing_send(BOAT, AUTOPILOT, list(KEY), 0)
    texts_until(watch, lambda t: "not a trusted link" in t, what="the refusal")
    assert not (s.state_dir / "sys001" / "signing.key").exists()
    u.close()
    watch.close()

    tcp = set_key_over_tcp(s)
    # The boat's "Signing off" comes unsigned: let this client take it.
    tcp.mav.signing.allow_unsigned_callback = lambda mav, msg_id: True
    tcp.mav.setup_signing_send(BOAT, AUTOPILOT, [0] * 32, 0)
    texts_until(tcp, lambda t: t.startswith("Signing off"), what="'Signing off'")
    tcp.close()
    plain = udp_client(s)
    ack = command(plain, mav2.MAV_CMD_DO_SET_MODE, 1, MANUAL)
    assert ack.result == mav2.MAV_RESULT_ACCEPTED
    assert not ack.get_signed()
    plain.close()


def test_mavproxy_signing_module_sets_the_key(sitl_run, tmp_path):
    s = sitl_run()
    watch = s.udp_listen()
    wait_heartbeat(watch)
    proc, _ = mavproxy(tmp_path, s.tcp_port(0), "--cmd",
                       f"signing setup {PASSPHRASE.replace(' ', '_')}")
    key = hashlib.sha256(PASSPHRASE.replace(" ", "_").encode()).digest()
    try:
        texts_until(watch, lambda t: t.startswith("Signing on"), timeout=60, what="'Signing on'")
        u = udp_client(s, key)
        ack = command(u, mav2.MAV_CMD_DO_SET_MODE, 1, MANUAL)
        assert ack.result == mav2.MAV_RESULT_ACCEPTED
        u.close()
        plain = udp_client(s)
        plain.write(set_mode_frame(plain, HOLD))
        texts_until(watch, lambda t: "unsigned" in t, what="an 'unsigned' reject report")
        plain.close()
    finally:
        proc.terminate()
        out = proc.communicate(timeout=20)[0]
        watch.close()
    assert "Sent secret_key" in out, out
    assert key.hex() in (s.state_dir / "sys001" / "signing.key").read_text()


def test_the_bridge_forwards_signed_frames_byte_for_byte(sitl_run, bridge):
    s = sitl_run()
    set_key_over_tcp(s).close()
    port = free_port_block(socket.SOCK_DGRAM, 1)
    # The bridge reaches the boat on its untrusted UDP socket: only a signed
    # frame forwarded unchanged is taken there.
    bridge(f"udpin://127.0.0.1:{port}", f"udpout://127.0.0.1:{s.udp_bind_port(0)}")
    u = connect(f"udpout:127.0.0.1:{port}")
    u.setup_signing(KEY, sign_outgoing=True, link_id=4)
    # The bridge routes to the boat once it has heard it, and the boat
    # sends to the bridge once it has heard a (signed) frame from it.
    gcs_heartbeat(u)
    hb = wait_heartbeat(u)
    assert hb.get_signed()
    ack = command(u, mav2.MAV_CMD_DO_SET_MODE, 1, MANUAL)
    assert ack.result == mav2.MAV_RESULT_ACCEPTED
    assert ack.get_signed(), "the boat's signed answer came back through the bridge intact"
    u.close()


def test_a_bridge_with_the_key_refuses_unsigned_frames_from_an_untrusted_endpoint(
        sitl_run, bridge, tmp_path):
    s = sitl_run()
    set_key_over_tcp(s).close()
    key_file = tmp_path / "fleet.key"
    key_file.write_text(PASSPHRASE + "\n")
    port = free_port_block(socket.SOCK_DGRAM, 1)
    boat = f"tcpout://127.0.0.1:{s.tcp_port(0)}"
    # The boat's TCP port takes anything: the bridge is what keeps unsigned
    # frames from the UDP side away from it.
    b = bridge(f"udpin://127.0.0.1:{port}", boat,
               extra=["--signing-key-file", str(key_file), "--trusted", boat])
    u = connect(f"udpout:127.0.0.1:{port}")
    u.setup_signing(KEY, sign_outgoing=True, link_id=5)
    gcs_heartbeat(u)
    wait_heartbeat(u)
    # The bridge routes to the boat now; an unsigned client's command is
    # refused there, and the refused client gets nothing back.
    plain = connect(f"udpout:127.0.0.1:{port}")
    gcs_heartbeat(plain)
    plain.write(set_mode_frame(plain, MANUAL))
    got = []
    deadline = time.monotonic() + 15
    while "unsigned" not in b.log():
        assert time.monotonic() < deadline, f"no unsigned reject counted:\n{b.log()}"
        m = plain.recv_match(blocking=True, timeout=0.5)
        if m is not None:
            got.append(m)
    # Refused, it keeps speaking for 2 s more and still hears nothing.
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        gcs_heartbeat(plain)
        m = plain.recv_match(blocking=True, timeout=0.5)
        if m is not None:
            got.append(m)
    assert mode_of(u) == HOLD
    assert not got, f"the refused client received {len(got)} messages: {got[:5]}"
    plain.close()
    ack = command(u, mav2.MAV_CMD_DO_SET_MODE, 1, MANUAL)
    assert ack.result == mav2.MAV_RESULT_ACCEPTED
    assert ack.get_signed()
    u.close()


def test_the_coordinator_signs_its_own_frames_with_the_bridges_key(bridge, tmp_path):
    """`gcs-bridge --coordinator 250 --signing-key-file`: a ground station
    that takes only signed frames (pymavlink with the key and no unsigned
    callback) hears the coordinator and is answered by it; without the key
    the coordinator's frames are plain."""
    key_file = tmp_path / "fleet.key"
    key_file.write_text(PASSPHRASE + "\n")
    for keyed in (True, False):
        port = free_port_block(socket.SOCK_DGRAM, 1)
        extra = ["--coordinator", "250", "--coordinator-state", str(tmp_path / f"state-{keyed}")]
        if keyed:
            extra += ["--signing-key-file", str(key_file)]
        b = bridge(f"udpin://127.0.0.1:{port}", extra=extra)
        u = connect(f"udpout:127.0.0.1:{port}")
        if keyed:
            u.setup_signing(KEY, sign_outgoing=True, link_id=3)
        gcs_heartbeat(u)
        hb = wait_heartbeat(u, sysid=250)
        assert hb.get_signed() == keyed, hb
        u.mav.param_request_read_send(250, 1, b"FORM_SPACING", -1)
        deadline = time.monotonic() + 10
        while True:
            m = u.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
            if m is not None and m.get_srcSystem() == 250:
                break
            assert time.monotonic() < deadline, f"no PARAM_VALUE:\n{b.log()}"
        assert m.param_id == "FORM_SPACING" and m.get_signed() == keyed, m
        u.close()


def ticks_now():
    """The signing clock now: 10 µs units since 2015-01-01 UTC."""
    return int((time.time() - 1420070400) * 1e5)


def stamp(m):
    """The signing timestamp of a received signed frame (bytes 2-7 of its
    13-byte signature block)."""
    return int.from_bytes(m.get_msgbuf()[-12:-6], "little")


def signed_stamps(conn, count=3, timeout=10.0):
    """The timestamps of the next `count` frames from the boat that `conn`
    (holding the key) checked, each with how far it was ahead of our
    clock when it arrived, in seconds."""
    out = []
    deadline = time.monotonic() + timeout
    while len(out) < count and time.monotonic() < deadline:
        m = conn.recv_match(blocking=True, timeout=0.5)
        if m is None or m.get_type() == "BAD_DATA" or m.get_srcSystem() != BOAT:
            continue
        assert m.get_signed(), m
        out.append((stamp(m), (stamp(m) - ticks_now()) / 1e5))
    assert len(out) == count, f"only {len(out)} signed frames within {timeout} s"
    return out


def v1_heartbeat(conn):
    """An unsigned MAVLink 1 HEARTBEAT as `conn` would send it (pymavlink
    never signs a MAVLink 1 frame)."""
    msg = conn.mav.heartbeat_encode(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0,
                                    mav2.MAV_STATE_ACTIVE)
    return msg.pack(conn.mav, force_mavlink1=True)


def unsigned_v2_heartbeat(conn):
    msg = conn.mav.heartbeat_encode(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0,
                                    mav2.MAV_STATE_ACTIVE)
    sign, conn.mav.signing.sign_outgoing = conn.mav.signing.sign_outgoing, False
    try:
        return msg.pack(conn.mav)
    finally:
        conn.mav.signing.sign_outgoing = sign


def test_a_spoofed_unsigned_frame_from_the_signed_stations_address_changes_nothing_on_its_link(
        sitl_run):
    """CVE-2020-10283: unsigned MAVLink 1 (and unsigned MAVLink 2) frames
    sent from the very UDP address and port of a signing ground station do
    not switch the boat's answers to that address to MAVLink 1: every
    frame it sends there stays MAVLink 2 and signed."""
    s = sitl_run()
    tcp = set_key_over_tcp(s)
    u = udp_client(s, KEY)
    # This station takes unsigned and MAVLink 1 frames too, so that a
    # downgrade would show.
    u.mav.signing.allow_unsigned_callback = lambda mav, msg_id: True
    hb = wait_heartbeat(u)
    assert hb.get_signed() and hb.get_msgbuf()[0] == 0xFD
    # The spoof, from u's own socket: then nothing signed from u for 3 s
    # (the station's own heartbeat would switch a downgraded link back).
    radio_v1 = u.mav.radio_status_encode(200, 200, 100, 90, 90, 0, 0).pack(u.mav,
                                                                          force_mavlink1=True)
    for frame in (v1_heartbeat(u), unsigned_v2_heartbeat(u), radio_v1):
        u.write(frame)
    texts_until(tcp, lambda t: "unsigned" in t, what="the spoof's 'unsigned' reject report")
    seen = []
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        m = u.recv_match(blocking=True, timeout=0.5)
        if m is not None and m.get_type() != "BAD_DATA" and m.get_srcSystem() == BOAT:
            seen.append((m.get_type(), m.get_msgbuf()[0], m.get_signed()))
    assert len(seen) > 10, f"the boat kept sending to the station: {seen}"
    bad = [f for f in seen if f[1] != 0xFD or not f[2]]
    assert not bad, f"{len(bad)} of {len(seen)} frames to the station were not signed MAVLink 2: {bad[:5]}"
    u.close()
    tcp.close()


def test_a_sender_whose_frames_signing_refuses_receives_nothing(sitl_run):
    """Unsigned MAVLink 2 and MAVLink 1 HEARTBEATs to the boat's UDP socket
    with signing on: the sender is never a peer, so it gets no telemetry,
    while a signing station beside it does."""
    s = sitl_run()
    tcp = set_key_over_tcp(s)
    plain = connect(f"udpout:127.0.0.1:{s.udp_bind_port(0)}")
    signed = udp_client(s, KEY)
    got = []
    signed_heartbeats = 0
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        gcs_heartbeat(plain)
        plain.write(v1_heartbeat(plain))
        gcs_heartbeat(signed)
        m = plain.recv_match(blocking=True, timeout=0.25)
        if m is not None:
            got.append(m)
        while (hb := signed.recv_match(type="HEARTBEAT", blocking=False)) is not None:
            signed_heartbeats += hb.get_signed() and hb.get_srcSystem() == BOAT
    texts_until(tcp, lambda t: "unsigned" in t, what="an 'unsigned' reject report")
    m = plain.recv_match(blocking=True, timeout=1.0)
    if m is not None:
        got.append(m)
    assert signed_heartbeats >= 2, "the signing station beside it is served"
    assert not got, f"the refused sender received {len(got)} messages: {got[:5]}"
    for c in (plain, signed, tcp):
        c.close()


def test_signing_timestamps_follow_the_clock_across_quick_restarts(sitl_run):
    """Restarted twice within seconds, the boat stamps its frames at the
    clock (within 2 s), never behind what it stamped before."""
    s = sitl_run()
    tcp = set_key_over_tcp(s)
    last = max(ts for ts, _ in signed_stamps(tcp))
    tcp.close()
    for _ in range(2):
        s.stop()
        s = sitl_run(state_dir=s.state_dir)
        watch = s.tcp()
        watch.setup_signing(KEY, sign_outgoing=True)
        stamps = signed_stamps(watch)
        watch.close()
        assert all(ts > last for ts, _ in stamps), (last, stamps)
        assert all(ahead < 2.0 for _, ahead in stamps), f"ahead of the clock: {stamps}"
        last = max(ts for ts, _ in stamps)


def test_a_frame_stamped_a_year_ahead_is_taken_but_its_timestamp_never_becomes_the_boats(sitl_run):
    """A signed frame stamped a year ahead is a valid new stream and is
    obeyed, but the boat's own timestamp stays at the clock, before and
    after a restart, so ground stations at the right time still get in."""
    s = sitl_run()
    tcp = set_key_over_tcp(s)
    year = 365 * 86400 * 100_000
    ahead = connect(f"udpout:127.0.0.1:{s.udp_bind_port(0)}")
    ahead.setup_signing(KEY, sign_outgoing=True, link_id=6, initial_timestamp=ticks_now() + year)
    ahead.write(set_mode_frame(ahead, MANUAL))
    deadline = time.monotonic() + 10
    while mode_of(tcp) != MANUAL:
        assert time.monotonic() < deadline, "the year-ahead DO_SET_MODE was not obeyed"
    stamps = signed_stamps(tcp)
    assert all(a < 5.0 for _, a in stamps), f"the boat took the year-ahead timestamp: {stamps}"
    ahead.close()
    tcp.close()

    s.stop()
    s = sitl_run(state_dir=s.state_dir)
    watch = s.tcp()
    watch.setup_signing(KEY, sign_outgoing=True)
    stamps = signed_stamps(watch)
    assert all(a < 5.0 for _, a in stamps), f"a year ahead after the restart: {stamps}"
    u = udp_client(s, KEY)
    ack = command(u, mav2.MAV_CMD_DO_SET_MODE, 1, HOLD)
    assert ack.result == mav2.MAV_RESULT_ACCEPTED and ack.get_signed()
    u.close()
    watch.close()
