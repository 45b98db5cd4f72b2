//! The state on virtual time: no socket, no clock. Each test feeds it bytes
//! and link changes at chosen instants and reads what it would send.

use super::*;
use crate::dialect::{MavMessage, RADIO_STATUS_DATA};
use crate::endpoint::tests::{heartbeat, local, time_msg, BOAT, GCS};
use crate::signing::{SecretKey, TICKS_PER_S};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Where the boat's ground station listens, and where a client speaks from.
const GCS_PORT: u16 = 14550;
const CLIENT_PORT: u16 = 40000;
/// A signing timestamp in 2025.
const UTC: u64 = 10 * 365 * 86_400 * TICKS_PER_S;

fn ms(n: u64) -> Duration {
    Duration::from_millis(n)
}

fn boot_ms(frame: &RawFrame) -> u32 {
    match frame.decode() {
        Ok(MavMessage::SYSTEM_TIME(t)) => t.time_boot_ms,
        other => panic!("not a SYSTEM_TIME: {other:?}"),
    }
}

fn ours(msg: &MavMessage) -> RawFrame {
    RawFrame::encode(BOAT, 0, msg)
}

fn from_gcs(seq: u8, msg: &MavMessage) -> RawFrame {
    RawFrame::encode(GCS, seq, msg)
}

/// A frame signed by a ground station holding `key` on its link 3,
/// stamped `ts`.
fn gcs_signed(key: SecretKey, ts: u64, msg: &MavMessage) -> RawFrame {
    gcs_signed_on(3, key, ts, msg)
}

fn gcs_signed_on(link_id: u8, key: SecretKey, ts: u64, msg: &MavMessage) -> RawFrame {
    let mut f = from_gcs(0, msg);
    Signing::new(key, ts - 1).sign(&mut f, link_id, 0);
    f
}

/// A boat's state with `transports`.
fn state(transports: Vec<Transport>, tune: impl FnOnce(&mut EndpointConfig)) -> State {
    let mut c = EndpointConfig::new(BOAT);
    c.transports = transports;
    tune(&mut c);
    State::new(&c)
}

fn udp(destinations: Vec<SocketAddr>) -> Transport {
    Transport::Udp {
        bind: local(0),
        destinations,
    }
}

fn tcp_in() -> Transport {
    Transport::TcpIn { listen: local(0) }
}

/// A datagram from `port` on UDP transport `transport`.
fn datagram(s: &mut State, now: Instant, transport: usize, port: u16, bytes: &[u8]) {
    let from = Source::Udp {
        transport,
        addr: local(port),
    };
    s.handle(now, UTC, from, bytes);
}

/// The frames taken so far.
fn frames(s: &mut State) -> Vec<Inbound> {
    std::iter::from_fn(|| s.poll_event())
        .filter_map(|e| match e {
            LinkEvent::Frame(f) => Some(f),
            _ => None,
        })
        .collect()
}

/// The datagrams the state has to send, each reported sent.
fn datagrams(s: &mut State) -> Vec<(SocketAddr, RawFrame)> {
    let mut all = Vec::new();
    let mut batch = Vec::new();
    while let Some(t) = s.poll_transmit(1, &mut batch) {
        for (_, f) in &batch {
            s.sent(t, Ok(f.bytes().len()));
        }
        all.append(&mut batch);
    }
    all
}

/// The sequence numbers of what was sent to `port`.
fn seqs_to(sent: &[(SocketAddr, RawFrame)], port: u16) -> Vec<u8> {
    sent.iter()
        .filter(|(a, _)| *a == local(port))
        .map(|(_, f)| f.sequence())
        .collect()
}

/// What a stream link's writer would write, in its order.
fn written(queue: &SharedQueue) -> Vec<RawFrame> {
    let mut q = lock(queue);
    std::iter::from_fn(|| q.pop()).collect()
}

#[test]
fn sequence_numbers_and_versions_are_each_links_own() {
    let t0 = Instant::now();
    let mut s = state(vec![udp(vec![local(GCS_PORT)]), tcp_in()], |_| {});
    let (stream, queue) = s.stream_opened(1, PeerAddr::Tcp(local(50000)));
    assert!(matches!(s.poll_event(), Some(LinkEvent::Up { link, .. }) if link == stream));
    s.send_own(t0, UTC, &ours(&time_msg(1)), |_| true);
    // A client speaking MAVLink 1 becomes a link of its own, from 0.
    let v1 = from_gcs(0, &heartbeat()).to_v1().unwrap();
    datagram(&mut s, t0, 0, CLIENT_PORT, v1.bytes());
    let client = frames(&mut s)[0].link;
    for ms in 2..=3 {
        s.send_own(t0, UTC, &ours(&time_msg(ms)), |_| true);
    }
    // MAVLink 1 cannot carry it: the client skips it, and no sequence
    // number of its link is spent on it.
    let big = RawFrame::encode_raw(
        BOAT,
        0,
        &crate::RawMessage::named("FLEET_FORMATION_STATUS").unwrap(),
    );
    s.send_own(t0, UTC, &big, |_| true);
    s.send_own(t0, UTC, &ours(&time_msg(4)), |l| l == client);
    // A forwarded frame keeps its own number and spends none of ours.
    s.forward(t0, &from_gcs(200, &time_msg(5)), |_| true);
    s.send_own(t0, UTC, &ours(&time_msg(6)), |_| true);

    let sent = datagrams(&mut s);
    assert_eq!(seqs_to(&sent, GCS_PORT), [0, 1, 2, 3, 200, 4]);
    assert_eq!(seqs_to(&sent, CLIENT_PORT), [0, 1, 2, 200, 3]);
    assert!(sent
        .iter()
        .filter(|(a, _)| *a == local(CLIENT_PORT))
        .all(|(_, f)| f.version() == MavlinkVersion::V1));
    let on_stream: Vec<u8> = written(&queue).iter().map(|f| f.sequence()).collect();
    assert_eq!(on_stream, [0, 1, 2, 3, 200, 4]);
    // Once the client speaks MAVLink 2, it is answered in MAVLink 2.
    datagram(
        &mut s,
        t0,
        0,
        CLIENT_PORT,
        from_gcs(1, &heartbeat()).bytes(),
    );
    s.send_own(t0, UTC, &ours(&time_msg(7)), |l| l == client);
    let (_, f) = &datagrams(&mut s)[0];
    assert_eq!((f.version(), f.sequence()), (MavlinkVersion::V2, 4));
}

#[test]
fn learned_peers_time_out_and_come_back_as_new_links() {
    let t0 = Instant::now();
    let mut s = state(vec![udp(vec![local(GCS_PORT)])], |c| {
        c.udp_peer_timeout = Duration::from_secs(10);
    });
    assert!(!s.has_clients(t0), "a silent destination is not a client");
    datagram(
        &mut s,
        t0,
        0,
        CLIENT_PORT,
        from_gcs(0, &heartbeat()).bytes(),
    );
    let first = frames(&mut s)[0].link;
    assert!(s.has_clients(t0));
    assert_eq!(s.route(t0, GCS), Some(first));
    s.send_own(t0, UTC, &ours(&time_msg(1)), |_| true);
    assert_eq!(seqs_to(&datagrams(&mut s), CLIENT_PORT), [0]);

    // Still a link just before its timeout, gone after it.
    let t9 = t0 + ms(9_999);
    assert_eq!(s.links(t9).len(), 2);
    assert_eq!(s.route(t9, GCS), Some(first));
    let t10 = t0 + Duration::from_secs(10);
    assert!(!s.has_clients(t10));
    assert_eq!(s.links(t10), [(1, PeerAddr::Udp(local(GCS_PORT)))]);
    assert_eq!(s.route(t10, GCS), None, "its route went with it");
    s.send_own(t10, UTC, &ours(&time_msg(2)), |_| true);
    let sent = datagrams(&mut s);
    assert_eq!(seqs_to(&sent, GCS_PORT), [1]);
    assert!(seqs_to(&sent, CLIENT_PORT).is_empty());

    // Back: a new link, numbered from 0 again.
    let t12 = t0 + Duration::from_secs(12);
    datagram(
        &mut s,
        t12,
        0,
        CLIENT_PORT,
        from_gcs(1, &heartbeat()).bytes(),
    );
    let second = frames(&mut s)[0].link;
    assert_ne!(second, first);
    assert_eq!(s.route(t12, GCS), Some(second));
    s.send_own(t12, UTC, &ours(&time_msg(3)), |_| true);
    assert_eq!(seqs_to(&datagrams(&mut s), CLIENT_PORT), [0]);
}

#[test]
fn a_full_peer_table_refuses_a_newcomer_counted_once_per_frame() {
    let t0 = Instant::now();
    let mut s = state(vec![udp(vec![])], |c| c.max_udp_peers = 2);
    for (i, port) in [1, 2, 3, 3, 1].into_iter().enumerate() {
        let f = from_gcs(i as u8, &heartbeat());
        datagram(&mut s, t0 + ms(i as u64), 0, port, f.bytes());
    }
    let got: Vec<u8> = frames(&mut s).iter().map(|f| f.frame.sequence()).collect();
    assert_eq!(got, [0, 1, 4], "the third sender is no link");
    let c = s.counts()[0];
    assert_eq!((c.frames_in, c.peers_refused), (5, 2));
}

#[test]
fn a_stream_queue_is_bounded_and_heartbeats_go_ahead() {
    let t0 = Instant::now();
    let mut s = state(vec![udp(vec![local(GCS_PORT)]), tcp_in()], |c| {
        c.stream_queue = 4;
    });
    let (_, queue) = s.stream_opened(1, PeerAddr::Tcp(local(50000)));
    for ms in 0..10 {
        s.send_own(t0, UTC, &ours(&time_msg(ms)), |_| true);
    }
    s.send_own(t0, UTC, &ours(&heartbeat()), |_| true);
    let out = written(&queue);
    assert_eq!(out[0].message_id(), 0, "the HEARTBEAT overtakes");
    let bulk: Vec<u32> = out[1..].iter().map(boot_ms).collect();
    assert_eq!(
        bulk,
        [0, 1, 2, 3],
        "the first four waited, the rest dropped"
    );
    let c = s.counts()[1];
    assert_eq!((c.frames_out, c.send_dropped), (5, 6));
    assert_eq!(
        c.bytes_out,
        out.iter().map(|f| f.bytes().len() as u64).sum::<u64>()
    );
    // The UDP link is no stream: it got every frame.
    assert_eq!(datagrams(&mut s).len(), 11);
    assert_eq!(s.counts()[0].send_dropped, 0);

    // HEARTBEATs have a bound of their own.
    for _ in 0..20 {
        s.send_own(t0, UTC, &ours(&heartbeat()), |_| true);
    }
    assert_eq!(written(&queue).len(), queue::PRIORITY_QUEUE);
    assert_eq!(
        s.counts()[1].send_dropped,
        6 + 20 - queue::PRIORITY_QUEUE as u64
    );
}

#[test]
fn signing_refusals_are_counted_per_transport_and_a_trusted_link_takes_unsigned_frames() {
    let t0 = Instant::now();
    let key = SecretKey::from_passphrase("survey");
    let mut s = state(vec![udp(vec![]), tcp_in()], |c| {
        c.trusted = vec![1];
        c.signing = Some(Signing::new(key, UTC));
    });
    let unsigned = from_gcs(0, &heartbeat());
    let radio = from_gcs(0, &MavMessage::RADIO_STATUS(RADIO_STATUS_DATA::default()));
    let good = gcs_signed(key, UTC + 1, &heartbeat());
    let frames_in = [
        unsigned.clone(),
        gcs_signed(SecretKey::from_passphrase("guess"), UTC + 1, &heartbeat()),
        good.clone(),
        good.clone(),
        // A new stream (another link id) more than a minute behind us.
        gcs_signed_on(4, key, UTC - 61 * TICKS_PER_S, &time_msg(0)),
        radio.clone(),
        gcs_signed(key, UTC + 2, &time_msg(1)),
    ];
    for f in &frames_in {
        datagram(&mut s, t0, 0, CLIENT_PORT, f.bytes());
    }
    let taken: Vec<RawFrame> = frames(&mut s).into_iter().map(|i| i.frame).collect();
    assert_eq!(taken, [good, radio, frames_in[6].clone()]);
    let c = s.counts()[0];
    assert_eq!(c.frames_in, 7);
    assert_eq!(
        c.rejected_summary(),
        "unsigned 1 badsig 1 replay 2",
        "a copy, and a new stream a minute old, are replays"
    );

    // The trusted link takes it unsigned, and says it is trusted.
    let (link, _) = s.stream_opened(1, PeerAddr::Tcp(local(50000)));
    s.handle(t0, UTC, Source::Stream(link), unsigned.bytes());
    let on_tcp = frames(&mut s);
    assert!(on_tcp[0].trusted);
    assert_eq!(on_tcp[0].frame, unsigned);
    assert_eq!(s.counts()[1].rejected_total(), 0);
}

#[test]
fn with_signing_on_a_refused_frame_changes_nothing_of_the_link_it_came_on() {
    let t0 = Instant::now();
    let key = SecretKey::from_passphrase("survey");
    let mut s = state(vec![udp(vec![])], |c| {
        c.signing = Some(Signing::new(key, UTC));
    });
    let unsigned = from_gcs(0, &heartbeat());
    let v1 = unsigned.to_v1().unwrap();
    let radio = from_gcs(0, &MavMessage::RADIO_STATUS(RADIO_STATUS_DATA::default()));
    let radio_v1 = radio.to_v1().unwrap();
    // A sender whose frames are all refused is not a peer: nothing is sent
    // to it. RADIO_STATUS is taken unsigned only from a known peer, and
    // never in MAVLink 1.
    for f in [&unsigned, &v1, &radio_v1, &radio] {
        datagram(&mut s, t0, 0, CLIENT_PORT + 1, f.bytes());
    }
    assert!(frames(&mut s).is_empty());
    assert!(!s.has_clients(t0));
    s.send_own(t0, UTC, &ours(&time_msg(1)), |_| true);
    assert!(
        datagrams(&mut s).is_empty(),
        "the refused sender gets nothing"
    );
    assert_eq!(s.counts()[0].rejected_summary(), "unsigned 4");

    // A signing station; then unsigned MAVLink 1 and 2 frames from its
    // address (CVE-2020-10283): it is still answered in signed MAVLink 2,
    // and they do not keep it a peer past its own silence.
    let good = gcs_signed(key, UTC + 1, &heartbeat());
    datagram(&mut s, t0, 0, CLIENT_PORT, good.bytes());
    for (i, f) in [&v1, &unsigned, &radio_v1, &radio].into_iter().enumerate() {
        datagram(
            &mut s,
            t0 + ms(1000 * (i as u64 + 1)),
            0,
            CLIENT_PORT,
            f.bytes(),
        );
    }
    let taken: Vec<RawFrame> = frames(&mut s).into_iter().map(|i| i.frame).collect();
    assert_eq!(taken, [good, radio], "RADIO_STATUS from the known peer");
    // Nor does an unsigned frame taken note a route for its sender.
    let radio_from = Addr::new(51, 68);
    let other_radio = RawFrame::encode(
        radio_from,
        0,
        &MavMessage::RADIO_STATUS(RADIO_STATUS_DATA::default()),
    );
    datagram(&mut s, t0 + ms(4500), 0, CLIENT_PORT, other_radio.bytes());
    assert_eq!(frames(&mut s).len(), 1);
    assert_eq!(s.route(t0 + ms(4500), radio_from), None);
    s.send_own(t0 + ms(5000), UTC + 9, &ours(&time_msg(2)), |_| true);
    let sent = datagrams(&mut s);
    assert_eq!(sent.len(), 1);
    let (to, f) = &sent[0];
    assert_eq!(*to, local(CLIENT_PORT));
    assert_eq!(f.version(), MavlinkVersion::V2);
    assert!(f.is_signed());
    assert!(
        !s.has_clients(t0 + ms(10_500)),
        "silent 10.5 s since its last signed frame"
    );
}

#[test]
fn signing_turned_on_answers_a_mavlink_1_peer_of_an_untrusted_link_in_signed_mavlink_2() {
    let t0 = Instant::now();
    let key = SecretKey::from_passphrase("survey");
    let mut s = state(vec![udp(vec![])], |_| {});
    let v1 = from_gcs(0, &heartbeat()).to_v1().unwrap();
    datagram(&mut s, t0, 0, CLIENT_PORT, v1.bytes());
    assert_eq!(frames(&mut s).len(), 1);
    s.send_own(t0, UTC, &ours(&time_msg(1)), |_| true);
    assert_eq!(datagrams(&mut s)[0].1.version(), MavlinkVersion::V1);
    s.set_signing(Some(Signing::new(key, UTC)));
    s.send_own(t0, UTC, &ours(&time_msg(2)), |_| true);
    let sent = datagrams(&mut s);
    assert_eq!(sent[0].1.version(), MavlinkVersion::V2);
    assert!(sent[0].1.is_signed());
}

#[test]
fn our_frames_are_signed_per_link_at_the_time_given_and_forwarded_ones_never() {
    let t0 = Instant::now();
    let key = SecretKey::from_passphrase("survey");
    let mut s = state(vec![udp(vec![local(GCS_PORT)]), tcp_in()], |c| {
        c.signing = Some(Signing::new(key, UTC));
    });
    let (stream, queue) = s.stream_opened(1, PeerAddr::Tcp(local(50000)));
    let later = UTC + 500;
    s.send_own(t0, later, &ours(&time_msg(1)), |_| true);
    s.send_own(t0, later, &ours(&heartbeat()), |_| true);
    s.forward(t0, &from_gcs(9, &time_msg(2)), |_| true);

    let stamps = |frames: &[RawFrame]| -> Vec<Option<(u8, u64)>> {
        frames
            .iter()
            .map(|f| f.signature().map(|g| (g.link_id, g.timestamp)))
            .collect()
    };
    let udp: Vec<RawFrame> = datagrams(&mut s).into_iter().map(|(_, f)| f).collect();
    let tcp = written(&queue);
    // Stamped max(last + 1, now), one clock for every link: the UDP link
    // first, then the stream, whose HEARTBEAT signs as a link of its own.
    let hb = stream as u8 * 2 + 1;
    assert_eq!(stamps(&udp), [Some((1, later)), Some((1, later + 2)), None]);
    assert_eq!(
        stamps(&tcp),
        [Some((hb, later + 3)), Some((hb - 1, later + 1)), None],
        "the HEARTBEAT was written first"
    );
    assert_eq!(s.signing().unwrap().timestamp(), later + 3);
    let mut gcs = Signing::new(key, UTC);
    for f in udp.iter().chain(&tcp).filter(|f| f.is_signed()) {
        assert_eq!(gcs.check(f, later), Ok(()), "{f:?}");
    }
}

#[test]
fn a_partial_frame_is_given_up_after_the_streams_silence() {
    let t0 = Instant::now();
    let mut s = state(vec![tcp_in()], |c| c.stream_idle = ms(100));
    let (link, _) = s.stream_opened(0, PeerAddr::Tcp(local(50000)));
    assert_eq!(s.poll_timeout(), None);
    // A stray start byte claiming 200 bytes, then one real frame, then
    // silence.
    let mut bytes = vec![0xFD, 200, 0];
    bytes.extend_from_slice(from_gcs(5, &heartbeat()).bytes());
    s.handle(t0, UTC, Source::Stream(link), &bytes);
    assert!(
        frames(&mut s).is_empty(),
        "the stray start waits for its 200"
    );
    assert_eq!(s.poll_timeout(), Some(t0 + ms(100)));
    // More bytes move the deadline.
    s.handle(t0 + ms(60), UTC, Source::Stream(link), &[0x55]);
    assert_eq!(s.poll_timeout(), Some(t0 + ms(160)));
    s.handle_timeout(t0 + ms(159), UTC);
    assert!(frames(&mut s).is_empty());
    s.handle_timeout(t0 + ms(160), UTC);
    let got = frames(&mut s);
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].frame.sequence(), 5);
    assert_eq!(s.counts()[0].rejected(Reject::Truncated), 1);
    assert_eq!(s.poll_timeout(), None);
}

#[test]
fn a_closed_stream_goes_down_after_its_frames_and_takes_its_routes() {
    let t0 = Instant::now();
    let mut s = state(vec![tcp_in()], |_| {});
    let (link, _) = s.stream_opened(0, PeerAddr::Tcp(local(50000)));
    let mut bytes = from_gcs(1, &heartbeat()).bytes().to_vec();
    bytes.extend_from_slice(&[0xFD, 9]);
    s.handle(t0, UTC, Source::Stream(link), &bytes);
    assert_eq!(s.route(t0, GCS), Some(link));
    s.stream_closed(t0, UTC, link);
    let events: Vec<LinkEvent> = std::iter::from_fn(|| s.poll_event()).collect();
    assert!(matches!(
        events.as_slice(),
        [
            LinkEvent::Up { .. },
            LinkEvent::Frame(_),
            LinkEvent::Down { link: l, .. }
        ] if *l == link
    ));
    assert_eq!(
        s.counts()[0].rejected(Reject::Truncated),
        1,
        "the cut frame"
    );
    assert_eq!(s.route(t0, GCS), None);
    assert!(s.links(t0).is_empty());
    // A late read of a closed link is nobody's.
    s.handle(
        t0,
        UTC,
        Source::Stream(link),
        from_gcs(2, &heartbeat()).bytes(),
    );
    assert!(s.poll_event().is_none());
}

/// What became of a datagram on the way.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fate {
    Delivered,
    Lost,
    /// Delivered twice.
    Duplicated,
    /// Only its first byte arrives.
    Cut,
    /// A byte of its signature changed.
    Corrupted,
}

/// A seeded radio link between a boat and a ground station, each a
/// state, both signing with one key: the boat sends a frame every 10 ms
/// of virtual time to the station's address for 20 s, and every datagram
/// meets its fate on the way.
#[test]
fn a_lossy_link_delivers_what_survives_in_order_and_counts_the_rest() {
    let t0 = Instant::now();
    let key = SecretKey::from_passphrase("survey");
    let mut boat = state(vec![udp(vec![local(GCS_PORT)])], |c| {
        c.signing = Some(Signing::new(key, UTC));
    });
    let mut gcs_config = EndpointConfig::new(GCS);
    gcs_config.transports = vec![udp(vec![])];
    gcs_config.signing = Some(Signing::new(key, UTC));
    let mut gcs = State::new(&gcs_config);
    let mut rng = ChaCha8Rng::seed_from_u64(26);
    let mut fates = Vec::new();
    let mut expected = Vec::new();
    let n = 2000u32;
    for i in 0..n {
        let now = t0 + ms(10 * u64::from(i));
        let utc = UTC + u64::from(i) * TICKS_PER_S / 100;
        boat.send_own(now, utc, &ours(&time_msg(i)), |_| true);
        for (to, frame) in datagrams(&mut boat) {
            assert_eq!(to, local(GCS_PORT));
            let fate = match rng.gen_range(0..100) {
                0..=29 => Fate::Lost,
                30..=39 => Fate::Duplicated,
                40..=44 => Fate::Cut,
                45..=49 => Fate::Corrupted,
                _ => Fate::Delivered,
            };
            fates.push(fate);
            let mut bytes = frame.bytes().to_vec();
            let copies = match fate {
                Fate::Lost => 0,
                Fate::Duplicated => 2,
                Fate::Cut => {
                    bytes.truncate(1);
                    1
                }
                Fate::Corrupted => {
                    *bytes.last_mut().unwrap() ^= 0x01;
                    1
                }
                Fate::Delivered => 1,
            };
            if matches!(fate, Fate::Delivered | Fate::Duplicated) {
                expected.push(i);
            }
            for _ in 0..copies {
                datagram(&mut gcs, now, 0, 5760, &bytes);
            }
        }
    }
    let count = |f: Fate| fates.iter().filter(|&&x| x == f).count() as u64;
    assert_eq!(fates.len(), n as usize, "one datagram per frame");
    assert!(
        count(Fate::Lost) > 500 && count(Fate::Cut) > 50,
        "the seed's mix"
    );

    let got = frames(&mut gcs);
    let times: Vec<u32> = got.iter().map(|f| boot_ms(&f.frame)).collect();
    assert_eq!(times, expected, "what survived, once each, in order");
    // The boat's sequence numbers show the gaps.
    assert!(got
        .iter()
        .all(|f| u32::from(f.frame.sequence()) == boot_ms(&f.frame) % 256));
    assert!(
        got.iter().all(|f| f.link == got[0].link),
        "one peer, one link"
    );
    let c = gcs.counts()[0];
    assert_eq!(c.rejected(Reject::Truncated), count(Fate::Cut));
    assert_eq!(c.rejected(Reject::BadSignature), count(Fate::Corrupted));
    assert_eq!(c.rejected(Reject::Replay), count(Fate::Duplicated));
    assert_eq!(
        c.rejected_total(),
        count(Fate::Cut) + count(Fate::Corrupted) + count(Fate::Duplicated)
    );
    assert_eq!(
        c.frames_in,
        expected.len() as u64 + count(Fate::Duplicated) + count(Fate::Corrupted)
    );
    assert_eq!(boat.counts()[0].frames_out, u64::from(n));
}

/// The state's code (its tests aside) names no clock, socket, file or
/// runtime: time and bytes come in as arguments.
#[test]
fn the_state_reads_no_clock_and_opens_no_socket() {
    let files = [
        ("state.rs", include_str!("../state.rs")),
        ("state/peers.rs", include_str!("peers.rs")),
        ("state/queue.rs", include_str!("queue.rs")),
    ];
    for (name, text) in files {
        let code = text.split("#[cfg(test)]").next().unwrap();
        for word in [
            "Instant::now",
            "SystemTime",
            "wall_clock",
            "tokio",
            "std::net::UdpSocket",
            "TcpStream",
            "std::fs",
        ] {
            assert!(!code.contains(word), "{name} names {word}");
        }
    }
}
