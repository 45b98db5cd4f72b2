//! Endpoint tests over loopback sockets and a pseudo-terminal.

use super::*;
use crate::dialect::MavlinkVersion;
use crate::dialect::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA, SYSTEM_TIME_DATA,
};
use crate::frame::{FrameDecoder, Reject, UnknownIds};
use crate::tlog::read_tlog;
use std::net::{Ipv4Addr, SocketAddrV4};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio::time::timeout;

pub(super) const BOAT: Addr = Addr::new(7, 1);
pub(super) const GCS: Addr = Addr::new(255, 190);
/// Upper bound for anything to happen on loopback; tests never wait it out
/// unless they fail.
const PATIENCE: Duration = Duration::from_secs(5);

pub(super) fn local(port: u16) -> SocketAddr {
    SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::LOCALHOST, port))
}

pub(super) fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

pub(super) fn time_msg(ms: u32) -> MavMessage {
    MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
        time_unix_usec: 0,
        time_boot_ms: ms,
    })
}

fn any(m: MavMessage) -> AnyMessage {
    AnyMessage::Typed(m)
}

async fn recv(ep: &mut Endpoint) -> Inbound {
    timeout(PATIENCE, ep.recv())
        .await
        .expect("a frame in time")
        .expect("endpoint alive")
}

/// Waits for the next link change.
async fn link_event(ep: &mut Endpoint) -> LinkEvent {
    timeout(PATIENCE, async {
        loop {
            match ep.event().await.expect("endpoint alive") {
                LinkEvent::Frame(_) => continue,
                e => return e,
            }
        }
    })
    .await
    .expect("a link event in time")
}

/// A frame and its message.
struct Got {
    raw: RawFrame,
    msg: MavMessage,
}

fn decoded(raw: RawFrame) -> Got {
    let msg = raw.decode().expect("decodable");
    Got { raw, msg }
}

/// Reads frames from a client socket until `n` have been decoded.
async fn read_frames<R: AsyncRead + Unpin>(rd: &mut R, n: usize) -> Vec<Got> {
    let mut d = FrameDecoder::new();
    let mut out = Vec::new();
    let mut buf = [0u8; 1024];
    while out.len() < n {
        let k = timeout(PATIENCE, rd.read(&mut buf))
            .await
            .expect("bytes in time")
            .expect("read");
        assert!(k > 0, "stream closed early");
        d.push(&buf[..k]);
        while let Some(r) = d.next_frame() {
            out.push(decoded(r.expect("valid frames only")));
        }
    }
    out
}

async fn udp_frame(sock: &UdpSocket) -> (Got, SocketAddr) {
    let mut buf = [0u8; 2048];
    let (n, from) = timeout(PATIENCE, sock.recv_from(&mut buf))
        .await
        .expect("datagram in time")
        .expect("recv");
    let mut d = FrameDecoder::new();
    d.push(&buf[..n]);
    d.finish();
    (
        decoded(d.next_frame().expect("a frame").expect("valid")),
        from,
    )
}

fn udp(destinations: Vec<SocketAddr>) -> Transport {
    Transport::Udp {
        bind: local(0),
        destinations,
    }
}

fn config(transports: Vec<Transport>) -> EndpointConfig {
    let mut c = EndpointConfig::new(BOAT);
    c.transports = transports;
    c
}

#[tokio::test]
async fn udp_peer_is_answered_at_its_reply_address_with_its_own_sequence() {
    let dest = UdpSocket::bind(local(0)).await.unwrap();
    let mut ep = Endpoint::open(config(vec![udp(vec![dest.local_addr().unwrap()])]))
        .await
        .unwrap();
    let boat = ep.local_udp_addr().unwrap();

    // The configured destination hears us before it ever speaks.
    ep.send(&time_msg(1));
    let (f, from) = udp_frame(&dest).await;
    assert_eq!(from, boat);
    assert_eq!(f.raw.sender(), BOAT);
    assert_eq!(f.raw.sequence(), 0);
    assert!(!ep.has_clients(), "a silent destination is not a client");

    // A client speaks from its own port and becomes a link.
    let client = UdpSocket::bind(local(0)).await.unwrap();
    let hb = RawFrame::encode(GCS, 0, &heartbeat());
    client.send_to(hb.bytes(), boat).await.unwrap();
    let got = recv(&mut ep).await;
    assert_eq!(got.from, PeerAddr::Udp(client.local_addr().unwrap()));
    assert_eq!(got.transport, 0);
    assert_eq!(got.frame.decode().unwrap(), heartbeat());
    assert!(ep.has_clients());

    ep.send(&time_msg(2));
    let (to_client, _) = udp_frame(&client).await;
    let (to_dest, _) = udp_frame(&dest).await;
    assert_eq!(to_client.msg, time_msg(2));
    assert_eq!(to_client.raw.sequence(), 0, "the client's link starts at 0");
    assert_eq!(to_dest.raw.sequence(), 1, "the destination's link goes on");

    // An answer: only the link that asked gets it.
    ep.send_to(got.link, &any(time_msg(3)));
    let (only, _) = udp_frame(&client).await;
    assert_eq!(only.msg, time_msg(3));
    ep.send(&time_msg(4));
    let (next_dest, _) = udp_frame(&dest).await;
    assert_eq!(next_dest.msg, time_msg(4), "the destination skipped msg 3");
    assert_eq!(udp_frame(&client).await.0.msg, time_msg(4));

    // A routed send goes where that system spoke from.
    assert_eq!(ep.route(GCS), Some(got.link));
    assert_eq!(ep.route(Addr::new(255, 0)), Some(got.link));
    ep.send_routed(GCS, &any(time_msg(5)));
    assert_eq!(udp_frame(&client).await.0.msg, time_msg(5));
    let unknown = Addr::new(42, 1);
    assert_eq!(ep.route(unknown), None);
    ep.send_routed(unknown, &any(time_msg(6)));
    assert_eq!(
        udp_frame(&dest).await.0.msg,
        time_msg(6),
        "unknown: everywhere"
    );
    assert_eq!(udp_frame(&client).await.0.msg, time_msg(6));
    assert_eq!(ep.counts().frames_in, 1);
}

#[tokio::test]
async fn a_crowd_of_udp_senders_gets_no_more_than_the_cap() {
    let wake = Arc::new(Notify::new());
    let mut c = config(vec![udp(vec![])]);
    c.max_udp_peers = 4;
    c.wake = Some(wake.clone());
    let mut ep = Endpoint::open(c).await.unwrap();
    let boat = ep.local_udp_addr().unwrap();
    let mut crowd = Vec::new();
    for i in 0..20u8 {
        let s = UdpSocket::bind(local(0)).await.unwrap();
        s.send_to(RawFrame::encode(GCS, i, &heartbeat()).bytes(), boat)
            .await
            .unwrap();
        crowd.push(s);
    }
    let mut got = 0u64;
    timeout(PATIENCE, async {
        loop {
            while ep.try_recv().is_some() {
                got += 1;
            }
            let c = ep.counts();
            if c.frames_in == 20 && got + c.peers_refused == 20 {
                return;
            }
            wake.notified().await;
        }
    })
    .await
    .expect("every frame handled");
    assert_eq!(got, 4, "only the first four senders are links");
    assert_eq!(ep.links().len(), 4);
    assert_eq!(ep.counts().peers_refused, 16);
    ep.send(&time_msg(1));
    assert_eq!(
        ep.counts().frames_out,
        4,
        "one frame to each link, none to the rest"
    );
    for s in &crowd[..4] {
        let mut buf = [0u8; 300];
        timeout(PATIENCE, s.recv_from(&mut buf))
            .await
            .unwrap()
            .unwrap();
    }
}

#[tokio::test]
async fn a_mavlink1_peer_is_answered_in_mavlink1() {
    let mut ep = Endpoint::open(config(vec![udp(vec![])])).await.unwrap();
    let boat = ep.local_udp_addr().unwrap();
    let client = UdpSocket::bind(local(0)).await.unwrap();
    let v1 = RawFrame::encode(GCS, 0, &heartbeat()).to_v1().unwrap();
    client.send_to(v1.bytes(), boat).await.unwrap();
    let got = recv(&mut ep).await;
    assert_eq!(got.frame.version(), MavlinkVersion::V1);
    ep.send_to(got.link, &any(time_msg(3)));
    let (answer, _) = udp_frame(&client).await;
    assert_eq!(answer.raw.version(), MavlinkVersion::V1);
    assert_eq!(answer.msg, time_msg(3));
    // A message MAVLink 1 cannot carry is not sent to it; the next one is.
    let big = crate::RawMessage::named("FLEET_FORMATION_STATUS").unwrap();
    ep.send_to(got.link, &AnyMessage::Raw(big));
    ep.send_to(got.link, &any(time_msg(4)));
    assert_eq!(udp_frame(&client).await.0.msg, time_msg(4));
    assert_eq!(ep.counts().frames_in_v1, 1);
    // Once it speaks MAVLink 2, it is answered in MAVLink 2.
    client
        .send_to(RawFrame::encode(GCS, 1, &heartbeat()).bytes(), boat)
        .await
        .unwrap();
    recv(&mut ep).await;
    ep.send(&time_msg(5));
    assert_eq!(udp_frame(&client).await.0.raw.version(), MavlinkVersion::V2);
}

#[tokio::test]
async fn two_tcp_clients_are_served_at_once() {
    let mut ep = Endpoint::open(config(vec![Transport::TcpIn { listen: local(0) }]))
        .await
        .unwrap();
    let addr = ep.local_tcp_addr().unwrap();
    let mut a = TcpStream::connect(addr).await.unwrap();
    let mut b = TcpStream::connect(addr).await.unwrap();
    a.write_all(RawFrame::encode(GCS, 0, &time_msg(10)).bytes())
        .await
        .unwrap();
    b.write_all(RawFrame::encode(GCS, 0, &time_msg(20)).bytes())
        .await
        .unwrap();
    let first = recv(&mut ep).await;
    let second = recv(&mut ep).await;
    assert_ne!(first.link, second.link);
    let mut got = [
        first.frame.decode().unwrap(),
        second.frame.decode().unwrap(),
    ];
    got.sort_by_key(|m| match m {
        MavMessage::SYSTEM_TIME(t) => t.time_boot_ms,
        _ => 0,
    });
    assert_eq!(got, [time_msg(10), time_msg(20)]);
    assert!(ep.has_clients());

    for i in 0..3 {
        ep.send(&time_msg(100 + i));
    }
    for client in [&mut a, &mut b] {
        let frames = read_frames(client, 3).await;
        let seqs: Vec<u8> = frames.iter().map(|f| f.raw.sequence()).collect();
        assert_eq!(seqs, vec![0, 1, 2]);
        assert_eq!(frames[2].msg, time_msg(102));
    }

    // One client leaves; its link goes down and the other is still served.
    drop(a);
    assert!(matches!(link_event(&mut ep).await, LinkEvent::Down { .. }));
    ep.send(&time_msg(7));
    let f = read_frames(&mut b, 1).await;
    assert_eq!(f[0].msg, time_msg(7));
}

#[tokio::test]
async fn heartbeats_overtake_a_full_queue() {
    let mut c = config(vec![Transport::TcpIn { listen: local(0) }]);
    c.stream_queue = 4;
    let mut ep = Endpoint::open(c).await.unwrap();
    let mut client = TcpStream::connect(ep.local_tcp_addr().unwrap())
        .await
        .unwrap();
    assert!(matches!(link_event(&mut ep).await, LinkEvent::Up { .. }));
    // The client reads nothing while far more is sent than its queue and
    // the socket buffers hold.
    let flood = 20_000;
    for i in 0..flood {
        ep.send(&time_msg(i));
    }
    ep.send(&heartbeat());
    assert!(
        ep.counts().send_dropped > 0,
        "the flood overflowed the queue"
    );
    let frames = timeout(PATIENCE, async {
        let mut seen = Vec::new();
        let mut d = FrameDecoder::new();
        let mut buf = vec![0u8; 65536];
        loop {
            let n = client.read(&mut buf).await.unwrap();
            assert!(n > 0);
            d.push(&buf[..n]);
            while let Some(Ok(f)) = d.next_frame() {
                seen.push(f.message_id());
            }
            if seen.contains(&0) {
                return seen;
            }
        }
    })
    .await
    .expect("the heartbeat arrives");
    assert!(
        frames.len() < flood as usize,
        "frames were dropped, not the heartbeat"
    );
}

#[tokio::test]
async fn a_tcp_client_endpoint_reconnects_when_its_server_returns() {
    let listener = TcpListener::bind(local(0)).await.unwrap();
    let server = listener.local_addr().unwrap();
    let mut ep = Endpoint::open(config(vec![Transport::TcpOut { connect: server }]))
        .await
        .unwrap();
    let (mut conn, _) = timeout(PATIENCE, listener.accept()).await.unwrap().unwrap();
    assert!(matches!(link_event(&mut ep).await, LinkEvent::Up { .. }));
    ep.send(&time_msg(1));
    assert_eq!(read_frames(&mut conn, 1).await[0].msg, time_msg(1));
    drop(conn);
    assert!(matches!(link_event(&mut ep).await, LinkEvent::Down { .. }));
    // The server is back (same listener): the endpoint connects again.
    let (mut conn, _) = timeout(PATIENCE, listener.accept()).await.unwrap().unwrap();
    assert!(matches!(link_event(&mut ep).await, LinkEvent::Up { .. }));
    conn.write_all(RawFrame::encode(GCS, 4, &heartbeat()).bytes())
        .await
        .unwrap();
    assert_eq!(recv(&mut ep).await.frame.sequence(), 4);
}

#[tokio::test]
async fn garbage_and_corrupted_frames_are_counted_per_transport_and_the_link_goes_on() {
    let mut ep = Endpoint::open(config(vec![
        udp(vec![]),
        Transport::TcpIn { listen: local(0) },
    ]))
    .await
    .unwrap();
    let client = UdpSocket::bind(local(0)).await.unwrap();
    let boat = ep.local_udp_addr().unwrap();

    let mut corrupted = RawFrame::encode(GCS, 0, &heartbeat()).bytes().to_vec();
    corrupted[11] ^= 0xFF;
    client.send_to(&corrupted, boat).await.unwrap();
    client
        .send_to(&[0x00, 0x01, 0x02, 0x03], boat)
        .await
        .unwrap();
    client
        .send_to(RawFrame::encode(GCS, 1, &heartbeat()).bytes(), boat)
        .await
        .unwrap();
    let got = recv(&mut ep).await;
    assert_eq!(got.frame.sequence(), 1, "only the good frame arrives");

    let mut tcp = TcpStream::connect(ep.local_tcp_addr().unwrap())
        .await
        .unwrap();
    let mut stream = vec![0x55u8; 100];
    stream.extend_from_slice(&corrupted);
    stream.extend_from_slice(RawFrame::encode(GCS, 2, &heartbeat()).bytes());
    tcp.write_all(&stream).await.unwrap();
    let got = recv(&mut ep).await;
    assert_eq!(got.frame.sequence(), 2);
    assert_eq!(got.transport, 1);

    let c = ep.counts();
    assert_eq!(c.rejected(Reject::BadCrc), 2);
    assert_eq!(c.frames_in, 2);
    assert!(c.noise_bytes >= 104);
    let per = ep.transport_counts();
    assert_eq!(per[0].rejected(Reject::BadCrc), 1);
    assert_eq!(per[1].rejected(Reject::BadCrc), 1);
    assert_eq!(per[1].noise_bytes, 100 + (corrupted.len() as u64 - 1));
}

#[tokio::test]
async fn a_router_endpoint_keeps_unknown_message_ids_byte_for_byte() {
    let mut c = config(vec![udp(vec![])]);
    c.unknown_ids = UnknownIds::Forward;
    let mut ep = Endpoint::open(c).await.unwrap();
    let client = UdpSocket::bind(local(0)).await.unwrap();
    let unknown = [0xFD, 2, 0, 0, 9, 1, 1, 0x56, 0x34, 0x12, 7, 7, 0xAB, 0xCD];
    client
        .send_to(&unknown, ep.local_udp_addr().unwrap())
        .await
        .unwrap();
    let got = recv(&mut ep).await;
    assert_eq!(got.frame.bytes(), &unknown[..]);
    ep.forward(&got.frame, |_| true);
    let mut buf = [0u8; 64];
    let (n, _) = timeout(PATIENCE, client.recv_from(&mut buf))
        .await
        .unwrap()
        .unwrap();
    assert_eq!(&buf[..n], &unknown[..]);
}

#[tokio::test]
async fn a_partial_frame_on_a_silent_stream_does_not_hold_back_the_next() {
    let mut c = config(vec![Transport::TcpIn { listen: local(0) }]);
    c.stream_idle = Duration::from_millis(20);
    let mut ep = Endpoint::open(c).await.unwrap();
    let mut tcp = TcpStream::connect(ep.local_tcp_addr().unwrap())
        .await
        .unwrap();
    // A stray start byte claiming 200 bytes, then one real frame, then silence.
    let mut bytes = vec![0xFD, 200, 0];
    bytes.extend_from_slice(RawFrame::encode(GCS, 5, &heartbeat()).bytes());
    tcp.write_all(&bytes).await.unwrap();
    let got = recv(&mut ep).await;
    assert_eq!(got.frame.sequence(), 5);
    assert_eq!(ep.counts().rejected(Reject::Truncated), 1);
}

#[tokio::test]
async fn arrivals_wake_a_shared_notify() {
    let wake = Arc::new(Notify::new());
    let mut c = config(vec![udp(vec![])]);
    c.wake = Some(wake.clone());
    let mut ep = Endpoint::open(c).await.unwrap();
    let client = UdpSocket::bind(local(0)).await.unwrap();
    client
        .send_to(
            RawFrame::encode(GCS, 0, &heartbeat()).bytes(),
            ep.local_udp_addr().unwrap(),
        )
        .await
        .unwrap();
    timeout(PATIENCE, wake.notified()).await.expect("woken");
    assert!(ep.try_recv().is_some());
}

#[tokio::test]
async fn every_frame_in_and_out_is_in_the_tlog() {
    let dir = std::env::temp_dir().join(format!("endpoint-tlog-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("boat.tlog");
    let mut c = config(vec![udp(vec![])]);
    c.tlog = Some(path.clone());
    let mut ep = Endpoint::open(c).await.unwrap();
    let client = UdpSocket::bind(local(0)).await.unwrap();
    ep.send(&time_msg(1)); // no link yet: still logged
    client
        .send_to(
            RawFrame::encode(GCS, 0, &heartbeat()).bytes(),
            ep.local_udp_addr().unwrap(),
        )
        .await
        .unwrap();
    recv(&mut ep).await;
    // A key sent to set up signing is taken, but never written down.
    let setup = MavMessage::SETUP_SIGNING(crate::dialect::SETUP_SIGNING_DATA {
        initial_timestamp: 1,
        target_system: 7,
        target_component: 1,
        secret_key: [9; 32],
    });
    client
        .send_to(
            RawFrame::encode(GCS, 1, &setup).bytes(),
            ep.local_udp_addr().unwrap(),
        )
        .await
        .unwrap();
    assert_eq!(recv(&mut ep).await.frame.message_id(), 256);
    ep.send(&time_msg(2));
    ep.flush();
    let (records, bad) = read_tlog(&path).unwrap();
    assert_eq!(bad, 0);
    let ids: Vec<(u8, u32)> = records
        .iter()
        .map(|r| (r.frame.sender().system_id, r.frame.message_id()))
        .collect();
    assert_eq!(ids, vec![(7, 2), (255, 0), (7, 2)]);
    assert_eq!(
        records[2].frame.sequence(),
        1,
        "the tlog counts its own sequence"
    );
    assert!(records
        .windows(2)
        .all(|w| w[0].time_unix_us <= w[1].time_unix_us));
    let now_us = wall_clock_us();
    assert!(now_us - records[0].time_unix_us < 60_000_000);
    drop(ep);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[tokio::test]
async fn a_bind_failure_is_a_clear_error() {
    let taken = UdpSocket::bind(local(0)).await.unwrap();
    let c = config(vec![Transport::Udp {
        bind: taken.local_addr().unwrap(),
        destinations: vec![],
    }]);
    let err = Endpoint::open(c).await.err().expect("port is taken");
    assert!(
        err.to_string().starts_with("cannot bind UDP 127.0.0.1:"),
        "{err}"
    );
}

#[tokio::test]
async fn a_serial_port_carries_frames_both_ways() {
    use nix::pty::openpty;
    use nix::sys::termios::{cfmakeraw, tcgetattr, tcsetattr, SetArg};

    let pty = openpty(None, None).expect("openpty");
    let slave_path = nix::unistd::ttyname(&pty.slave).expect("ttyname");
    // The far end of the line (the radio) sees raw bytes.
    let mut t = tcgetattr(&pty.master).unwrap();
    cfmakeraw(&mut t);
    tcsetattr(&pty.master, SetArg::TCSANOW, &t).unwrap();
    let master = std::fs::File::from(pty.master);
    let mut radio = tokio::fs::File::from_std(master.try_clone().unwrap());

    let mut ep = Endpoint::open(config(vec![Transport::Serial(SerialConfig {
        path: slave_path.to_string_lossy().into_owned(),
        baud: 57600,
    })]))
    .await
    .unwrap();
    // The port opens in the endpoint's task: its link comes up.
    match link_event(&mut ep).await {
        LinkEvent::Up { addr, .. } => assert_eq!(addr, PeerAddr::Serial(0)),
        e => panic!("expected the serial link up, got {e:?}"),
    }

    radio
        .write_all(RawFrame::encode(GCS, 3, &heartbeat()).bytes())
        .await
        .unwrap();
    radio.flush().await.unwrap();
    let got = recv(&mut ep).await;
    assert_eq!(got.from, PeerAddr::Serial(0));
    assert_eq!(got.frame.decode().unwrap(), heartbeat());

    ep.send(&time_msg(9));
    let frames = read_frames(&mut radio, 1).await;
    assert_eq!(frames[0].msg, time_msg(9));
    assert_eq!(frames[0].raw.sender(), BOAT);
    drop(pty.slave);
}

/// A frame signed by a GCS holding `key`, stamped `ts`.
fn gcs_signed(key: crate::signing::SecretKey, ts: u64, msg: &MavMessage) -> RawFrame {
    let mut f = RawFrame::encode(GCS, 0, msg);
    crate::signing::Signing::new(key, ts - 1).sign(&mut f, 3, 0);
    f
}

#[tokio::test]
async fn with_signing_on_untrusted_links_take_only_signed_frames_and_we_sign_ours() {
    use crate::signing::{wall_clock_timestamp, SecretKey, Signing};
    let key = SecretKey::from_passphrase("survey");
    let mut cfg = EndpointConfig::new(BOAT);
    cfg.transports.push(Transport::Udp {
        bind: local(0),
        destinations: vec![],
    });
    cfg.transports.push(Transport::TcpIn { listen: local(0) });
    cfg.trusted = vec![1];
    cfg.signing = Some(Signing::new(key, wall_clock_timestamp()));
    let mut ep = Endpoint::open(cfg).await.unwrap();
    let udp = ep.local_udp_addr().unwrap();
    let gcs = UdpSocket::bind(local(0)).await.unwrap();

    let now = wall_clock_timestamp();
    let unsigned = RawFrame::encode(GCS, 0, &heartbeat());
    let wrong = gcs_signed(SecretKey::from_passphrase("guess"), now, &heartbeat());
    let good = gcs_signed(key, now, &heartbeat());
    let later = gcs_signed(key, now + 10, &time_msg(1));
    for f in [&unsigned, &wrong, &good, &good, &later] {
        gcs.send_to(f.bytes(), udp).await.unwrap();
    }
    let first = recv(&mut ep).await;
    assert_eq!(first.frame, good);
    assert!(!first.trusted);
    let second = recv(&mut ep).await;
    assert_eq!(second.frame, later, "the replayed copy was refused");
    let c = ep.counts();
    assert_eq!(c.rejected(Reject::Unsigned), 1);
    assert_eq!(c.rejected(Reject::BadSignature), 1);
    assert_eq!(c.rejected(Reject::Replay), 1);
    assert_eq!(c.rejected_summary(), "unsigned 1 badsig 1 replay 1");

    // What we send is signed with the key, on every link.
    ep.send_to(first.link, &any(time_msg(2)));
    let (got, _) = udp_frame(&gcs).await;
    assert!(got.raw.is_signed());
    let mut gcs_side = Signing::new(key, now);
    assert_eq!(gcs_side.check(&got.raw, now), Ok(()));

    // The trusted TCP link takes unsigned frames, and says it is trusted.
    let mut tcp = TcpStream::connect(ep.local_tcp_addr().unwrap())
        .await
        .unwrap();
    tcp.write_all(unsigned.bytes()).await.unwrap();
    let on_tcp = recv(&mut ep).await;
    assert!(on_tcp.trusted);
    assert_eq!(on_tcp.frame, unsigned);

    // Signing off: unsigned frames are taken anywhere again.
    ep.set_signing(Some(Signing::new(SecretKey::ZERO, 0)));
    assert!(ep.signing().is_none(), "the zero key is off");
    gcs.send_to(unsigned.bytes(), udp).await.unwrap();
    assert_eq!(recv(&mut ep).await.frame, unsigned);
}

#[tokio::test]
async fn held_sends_go_out_in_order_at_the_flush_and_are_counted() {
    let dest = UdpSocket::bind(local(0)).await.unwrap();
    let mut ep = Endpoint::open(config(vec![udp(vec![dest.local_addr().unwrap()])]))
        .await
        .unwrap();
    // More than a batch, with a full batch along the way.
    let n = 3 * udp_batch::MAX_BATCH + 5;
    ep.hold_sends();
    for i in 0..n {
        let f = RawFrame::encode(GCS, i as u8, &time_msg(i as u32));
        ep.forward(&f, |_| true);
    }
    let full_batches = 3 * udp_batch::MAX_BATCH as u64;
    assert_eq!(
        ep.counts().frames_out,
        full_batches,
        "full batches go at once, the rest waits"
    );
    ep.flush_sends();
    assert_eq!(ep.counts().frames_out, n as u64);
    for i in 0..n {
        let (got, _) = udp_frame(&dest).await;
        assert!(
            matches!(got.msg, MavMessage::SYSTEM_TIME(t) if t.time_boot_ms == i as u32),
            "frame {i} in its place"
        );
    }
    // Not holding: out at once.
    ep.send(&time_msg(9999));
    assert_eq!(ep.counts().frames_out, n as u64 + 1);
    let (got, _) = udp_frame(&dest).await;
    assert!(matches!(got.msg, MavMessage::SYSTEM_TIME(t) if t.time_boot_ms == 9999));
}

#[tokio::test]
async fn held_sends_go_out_before_the_endpoint_waits() {
    let dest = UdpSocket::bind(local(0)).await.unwrap();
    let mut ep = Endpoint::open(config(vec![udp(vec![dest.local_addr().unwrap()])]))
        .await
        .unwrap();
    ep.hold_sends();
    ep.forward(&RawFrame::encode(GCS, 0, &time_msg(1)), |_| true);
    // Nothing will arrive: polling the wait once must have sent what was
    // held.
    tokio::select! {
        biased;
        _ = ep.event() => panic!("no event expected"),
        () = std::future::ready(()) => {}
    }
    let (got, _) = udp_frame(&dest).await;
    assert!(matches!(got.msg, MavMessage::SYSTEM_TIME(t) if t.time_boot_ms == 1));
}
