//! Endpoint tests over loopback sockets and a pseudo-terminal.

use super::*;
use crate::link::frame::Reject;
use crate::link::tlog::read_tlog;
use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavModeFlag, MavState, MavType, HEARTBEAT_DATA, SYSTEM_TIME_DATA,
};
use std::net::{Ipv4Addr, SocketAddrV4};
use tokio::net::TcpStream;
use tokio::time::timeout;

const BOAT: Sender = Sender {
    system_id: 7,
    component_id: 1,
};
const GCS: Sender = Sender {
    system_id: 255,
    component_id: 190,
};
/// Upper bound for anything to happen on loopback; tests never wait it out
/// unless they fail.
const PATIENCE: Duration = Duration::from_secs(5);

fn local(port: u16) -> SocketAddr {
    SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::LOCALHOST, port))
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn time_msg(ms: u32) -> MavMessage {
    MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
        time_unix_usec: 0,
        time_boot_ms: ms,
    })
}

async fn recv(ep: &mut Endpoint) -> Inbound {
    timeout(PATIENCE, ep.recv())
        .await
        .expect("a frame in time")
        .expect("endpoint alive")
}

/// Reads frames from a client socket until `n` have been decoded.
async fn read_frames<R: AsyncRead + Unpin>(rd: &mut R, n: usize) -> Vec<Frame> {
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
            out.push(r.expect("valid frames only"));
        }
    }
    out
}

async fn udp_frame(sock: &UdpSocket) -> (Frame, SocketAddr) {
    let mut buf = [0u8; 2048];
    let (n, from) = timeout(PATIENCE, sock.recv_from(&mut buf))
        .await
        .expect("datagram in time")
        .expect("recv");
    let mut d = FrameDecoder::new();
    d.push(&buf[..n]);
    (d.next_frame().expect("a frame").expect("valid"), from)
}

fn udp_config() -> EndpointConfig {
    let mut c = EndpointConfig::new(BOAT);
    c.udp_bind = Some(local(0));
    c
}

#[tokio::test]
async fn udp_peer_is_answered_at_its_reply_address_with_its_own_sequence() {
    let dest = UdpSocket::bind(local(0)).await.unwrap();
    let mut config = udp_config();
    config.udp_destinations = vec![dest.local_addr().unwrap()];
    let mut ep = Endpoint::open(config).await.unwrap();
    let boat = ep.local_udp_addr().unwrap();

    // The configured destination hears us before it ever speaks.
    ep.send(&time_msg(1));
    let (f, from) = udp_frame(&dest).await;
    assert_eq!(from, boat);
    assert_eq!(f.raw.sender(), BOAT);
    assert_eq!(f.raw.sequence(), 0);
    assert!(!ep.has_clients(), "a silent destination is not a client");

    // A client speaks from its own port and becomes a peer.
    let client = UdpSocket::bind(local(0)).await.unwrap();
    let hb = RawFrame::encode(GCS, 0, &heartbeat());
    client.send_to(hb.bytes(), boat).await.unwrap();
    let got = recv(&mut ep).await;
    assert_eq!(got.from, PeerAddr::Udp(client.local_addr().unwrap()));
    assert_eq!(got.frame.msg, heartbeat());
    assert!(ep.has_clients());

    ep.send(&time_msg(2));
    let (to_client, _) = udp_frame(&client).await;
    let (to_dest, _) = udp_frame(&dest).await;
    assert_eq!(to_client.msg, time_msg(2));
    assert_eq!(to_client.raw.sequence(), 0, "the client's link starts at 0");
    assert_eq!(to_dest.raw.sequence(), 1, "the destination's link goes on");

    // Targeted: only the client gets it.
    ep.send_to(got.peer, &time_msg(3));
    let (only, _) = udp_frame(&client).await;
    assert_eq!(only.msg, time_msg(3));
    ep.send(&time_msg(4));
    let (next_dest, _) = udp_frame(&dest).await;
    assert_eq!(next_dest.msg, time_msg(4), "the destination skipped msg 3");
    assert_eq!(udp_frame(&client).await.0.msg, time_msg(4));

    // A reply to the GCS's system goes where that system spoke from.
    assert_eq!(ep.route(GCS), Some(got.peer));
    let any_component = Sender {
        system_id: 255,
        component_id: 0,
    };
    assert_eq!(ep.route(any_component), Some(got.peer));
    ep.send_to_sender(GCS, &time_msg(5));
    let (reply, _) = udp_frame(&client).await;
    assert_eq!(reply.msg, time_msg(5));
    let unknown = Sender {
        system_id: 42,
        component_id: 1,
    };
    assert_eq!(ep.route(unknown), None);
    ep.send_to_sender(unknown, &time_msg(6));
    assert_eq!(
        udp_frame(&dest).await.0.msg,
        time_msg(6),
        "unknown: everywhere"
    );
    assert_eq!(udp_frame(&client).await.0.msg, time_msg(6));
    assert_eq!(ep.counts().frames_in, 1);
}

#[test]
fn learned_udp_peers_expire_configured_ones_stay() {
    let t0 = Instant::now();
    let mut peers = UdpPeers::new(Duration::from_secs(10));
    peers.add_configured(1, local(14550));
    let (id, new) = peers.heard(local(40000), t0, || 2);
    assert_eq!((id, new), (2, true));
    assert_eq!(peers.heard(local(40000), t0, || 99), (2, false));
    assert!(peers.any_fresh(t0 + Duration::from_secs(9)));
    peers.expire(t0 + Duration::from_secs(9));
    assert_eq!(peers.iter().count(), 2);
    assert!(!peers.any_fresh(t0 + Duration::from_secs(11)));
    peers.expire(t0 + Duration::from_secs(11));
    let left: Vec<_> = peers.iter().map(|p| p.addr).collect();
    assert_eq!(left, vec![local(14550)]);
    // Hearing a configured destination makes it a client while it speaks.
    peers.heard(local(14550), t0 + Duration::from_secs(12), || 3);
    assert!(peers.any_fresh(t0 + Duration::from_secs(13)));
}

#[tokio::test]
async fn two_tcp_clients_are_served_at_once() {
    let mut config = EndpointConfig::new(BOAT);
    config.tcp_listen = Some(local(0));
    let mut ep = Endpoint::open(config).await.unwrap();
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
    assert_ne!(first.peer, second.peer);
    let mut got = [first.frame.msg, second.frame.msg];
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

    // One client leaves; the other is still served.
    drop(a);
    ep.send(&time_msg(7));
    let f = read_frames(&mut b, 1).await;
    assert_eq!(f[0].msg, time_msg(7));
}

#[tokio::test]
async fn garbage_and_corrupted_frames_are_counted_and_the_link_goes_on() {
    let mut config = udp_config();
    config.tcp_listen = Some(local(0));
    let mut ep = Endpoint::open(config).await.unwrap();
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
    assert_eq!(got.frame.raw.sequence(), 1, "only the good frame arrives");

    let mut tcp = TcpStream::connect(ep.local_tcp_addr().unwrap())
        .await
        .unwrap();
    let mut stream = vec![0x55u8; 100];
    stream.extend_from_slice(&corrupted);
    stream.extend_from_slice(RawFrame::encode(GCS, 2, &heartbeat()).bytes());
    tcp.write_all(&stream).await.unwrap();
    let got = recv(&mut ep).await;
    assert_eq!(got.frame.raw.sequence(), 2);

    let c = ep.counts();
    assert_eq!(c.rejected(Reject::BadCrc), 2);
    assert_eq!(c.frames_in, 2);
    assert!(c.noise_bytes >= 104);
}

#[tokio::test]
async fn a_partial_frame_on_a_silent_stream_does_not_hold_back_the_next() {
    let mut config = EndpointConfig::new(BOAT);
    config.tcp_listen = Some(local(0));
    config.stream_idle = Duration::from_millis(20);
    let mut ep = Endpoint::open(config).await.unwrap();
    let mut tcp = TcpStream::connect(ep.local_tcp_addr().unwrap())
        .await
        .unwrap();
    // A stray start byte claiming 200 bytes, then one real frame, then silence.
    let mut bytes = vec![0xFD, 200, 0];
    bytes.extend_from_slice(RawFrame::encode(GCS, 5, &heartbeat()).bytes());
    tcp.write_all(&bytes).await.unwrap();
    let got = recv(&mut ep).await;
    assert_eq!(got.frame.raw.sequence(), 5);
    assert_eq!(ep.counts().rejected(Reject::Truncated), 1);
}

#[tokio::test]
async fn every_frame_in_and_out_is_in_the_tlog() {
    let dir = std::env::temp_dir().join(format!("endpoint-tlog-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("boat.tlog");
    let mut config = udp_config();
    config.tlog = Some(path.clone());
    let mut ep = Endpoint::open(config).await.unwrap();
    let client = UdpSocket::bind(local(0)).await.unwrap();
    ep.send(&time_msg(1)); // no peer yet: still logged
    client
        .send_to(
            RawFrame::encode(GCS, 0, &heartbeat()).bytes(),
            ep.local_udp_addr().unwrap(),
        )
        .await
        .unwrap();
    recv(&mut ep).await;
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
    let mut config = EndpointConfig::new(BOAT);
    config.udp_bind = Some(taken.local_addr().unwrap());
    let err = Endpoint::open(config).await.err().expect("port is taken");
    assert!(
        err.to_string().starts_with("cannot bind UDP 127.0.0.1:"),
        "{err}"
    );
}

#[tokio::test]
async fn a_serial_port_carries_frames_both_ways() {
    use nix::pty::openpty;
    use nix::sys::termios::{cfmakeraw, tcgetattr, tcsetattr, SetArg};
    use std::os::fd::AsRawFd;

    let pty = openpty(None, None).expect("openpty");
    let slave_path = nix::unistd::ttyname(&pty.slave).expect("ttyname");
    // The far end of the line (the radio) sees raw bytes.
    let mut t = tcgetattr(&pty.master).unwrap();
    cfmakeraw(&mut t);
    tcsetattr(&pty.master, SetArg::TCSANOW, &t).unwrap();
    let master_fd = pty.master.as_raw_fd();
    assert!(master_fd >= 0);
    let master = std::fs::File::from(pty.master);
    let mut radio = tokio::fs::File::from_std(master.try_clone().unwrap());

    let mut config = EndpointConfig::new(BOAT);
    config.serial = vec![SerialConfig {
        path: slave_path.to_string_lossy().into_owned(),
        baud: 57600,
    }];
    let mut ep = Endpoint::open(config).await.unwrap();
    // The port opens in the endpoint's task; wait until it is a peer.
    timeout(PATIENCE, async {
        while !ep.peers().iter().any(|(_, a)| *a == PeerAddr::Serial(0)) {
            assert!(ep.try_recv().is_none());
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    })
    .await
    .expect("serial port opened");

    radio
        .write_all(RawFrame::encode(GCS, 3, &heartbeat()).bytes())
        .await
        .unwrap();
    radio.flush().await.unwrap();
    let got = recv(&mut ep).await;
    assert_eq!(got.from, PeerAddr::Serial(0));
    assert_eq!(got.frame.msg, heartbeat());

    ep.send(&time_msg(9));
    let frames = read_frames(&mut radio, 1).await;
    assert_eq!(frames[0].msg, time_msg(9));
    assert_eq!(frames[0].raw.sender(), BOAT);
    drop(pty.slave);
}
