//! The mission protocol's two state machines against each other, and against
//! scripted clients that behave like real ones, on virtual time.

// MISSION_REQUEST and MISSION_SET_CURRENT are deprecated but still sent.
#![allow(deprecated)]

use fleet_link::dialect::{
    MavCmd, MavFrame, MavMessage, MavMissionResult as R, MavMissionType, MissionState,
    COMMAND_LONG_DATA, MISSION_ACK_DATA, MISSION_CLEAR_ALL_DATA, MISSION_COUNT_DATA,
    MISSION_ITEM_INT_DATA, MISSION_REQUEST_LIST_DATA, MISSION_SET_CURRENT_DATA,
};
use fleet_link::{Addr, Origin, RawFrame};
use mission::geo::Geo;
use mission::item::{cmd, frame, MissionItem, MissionPlan, MissionType};
use mission::protocol::server::UploadFailure;
use mission::protocol::sim::{LinkConfig, Node, Pair};
use mission::protocol::wire::{float_msg, int_msg, item_from_float};
use mission::protocol::{
    first_item_is_home, ClientEvent, MissionClient, MissionEvent, MissionServer, ServerConfig,
    Timing, TransferError,
};

const GCS_ADDR: Addr = Addr::new(255, 190);
/// The ground station as the server sees it: its address and its link.
const GCS: Origin = Origin::new(GCS_ADDR, 3);
const BOAT: Addr = Addr::new(1, 1);

fn server() -> MissionServer {
    MissionServer::new(ServerConfig::new(BOAT.system_id, BOAT.component_id))
}

/// The server's next message; an answer must go back on the asker's link.
fn sent(s: &mut MissionServer, now: f64) -> Option<MavMessage> {
    let out = s.poll_transmit(now)?;
    if let Some(to) = out.to {
        assert_eq!(to, GCS, "answered on the link that asked");
    }
    Some(out.msg.typed().expect("a typed message").clone())
}

fn client() -> MissionClient {
    MissionClient::new(GCS_ADDR, BOAT, Timing::default())
}

fn pair(up: LinkConfig, down: LinkConfig, seed: u64) -> Pair<MissionClient, MissionServer> {
    Pair::new(client(), server(), up, down, seed)
}

/// A QGC-shaped survey: home in frame 0, then waypoints in frame 3 with yaw
/// NaN, a speed change, a loiter, and frame-6 items as MAVSDK sends them.
fn survey(n: usize) -> MissionPlan {
    let mut items = vec![MissionItem {
        frame: frame::GLOBAL,
        param4: 0.0,
        ..MissionItem::waypoint(0, Geo::new(57.0480, 9.9180, 0.0))
    }];
    for i in 1..n {
        let at = Geo::new(
            57.0481 + (i / 20) as f64 * 1e-4,
            9.9181 + (i % 20) as f64 * 2e-4,
            0.0,
        );
        let mut it = match i % 10 {
            3 => MissionItem::command(0, cmd::DO_CHANGE_SPEED, [1.0, 1.6, -1.0, 0.0]),
            7 => MissionItem {
                command: cmd::NAV_LOITER_TIME,
                param1: 5.0,
                ..MissionItem::waypoint(0, at)
            },
            _ => MissionItem::waypoint(0, at),
        };
        if i % 4 == 0 && it.command == cmd::NAV_WAYPOINT {
            it.frame = frame::GLOBAL_RELATIVE_ALT_INT;
        }
        items.push(it);
    }
    let mut p = MissionPlan::new(items);
    p.renumber();
    p
}

fn client_events(p: &mut Pair<MissionClient, MissionServer>) -> Vec<ClientEvent> {
    std::iter::from_fn(|| p.a.poll_event()).collect()
}

fn server_events(s: &mut MissionServer) -> Vec<MissionEvent> {
    std::iter::from_fn(|| s.poll_event()).collect()
}

/// Upload through the pair; the client's final event.
fn upload(
    p: &mut Pair<MissionClient, MissionServer>,
    t: MissionType,
    plan: &MissionPlan,
) -> ClientEvent {
    let now = p.now;
    p.a.upload(now, t, plan).unwrap();
    assert!(p.run(now + 600.0), "the transfer must end");
    let evs = client_events(p);
    for w in evs.windows(2) {
        if let [ClientEvent::Progress { done: a, .. }, ClientEvent::Progress { done: b, .. }] = w {
            assert!(b >= a, "progress never goes back");
        }
    }
    evs.into_iter().last().expect("a final event")
}

fn download(p: &mut Pair<MissionClient, MissionServer>, t: MissionType) -> ClientEvent {
    let now = p.now;
    p.a.download(now, t).unwrap();
    assert!(p.run(now + 600.0), "the transfer must end");
    client_events(p).into_iter().last().expect("a final event")
}

fn round_trip(loss: f64, seed: u64, n: usize) {
    let mut p = pair(LinkConfig::lossy(loss), LinkConfig::lossy(loss), seed);
    let plan = survey(n);
    let ev = upload(&mut p, MissionType::Mission, &plan);
    let ClientEvent::Uploaded { opaque_id, .. } = ev else {
        panic!("loss {loss} seed {seed}: upload ended with {ev:?}");
    };
    assert!(
        p.b.plan(MissionType::Mission).same_bits(&plan),
        "stored bit for bit"
    );
    assert_eq!(opaque_id, p.b.opaque_id(MissionType::Mission));
    let accepted: Vec<_> = server_events(&mut p.b)
        .into_iter()
        .filter(|e| matches!(e, MissionEvent::PlanAccepted { .. }))
        .collect();
    assert_eq!(accepted.len(), 1, "one plan accepted");

    let ev = download(&mut p, MissionType::Mission);
    let ClientEvent::Downloaded {
        plan: back,
        opaque_id: id_back,
        ..
    } = ev
    else {
        panic!("loss {loss} seed {seed}: download ended with {ev:?}");
    };
    assert!(back.same_bits(&plan), "downloaded bit for bit");
    assert_eq!(id_back, opaque_id);
    if loss > 0.0 {
        assert!(
            p.a_to_b.lost > 0 && p.b_to_a.lost > 0,
            "the link did lose messages"
        );
    }
}

#[test]
fn round_trip_without_loss() {
    round_trip(0.0, 1, 200);
}

#[test]
fn round_trip_with_10_percent_loss_each_way() {
    for seed in 0..4 {
        round_trip(0.10, seed, 200);
    }
}

#[test]
fn round_trip_with_30_percent_loss_each_way() {
    for seed in 10..14 {
        round_trip(0.30, seed, 200);
    }
}

#[test]
fn duplicated_and_reordered_messages() {
    let bad = LinkConfig {
        loss: 0.05,
        duplicate: 0.25,
        latency_s: 0.02,
        // Larger than the gap between a re-request and its answer: reorders.
        jitter_s: 0.3,
    };
    for seed in 0..4 {
        let mut p = pair(bad, bad, seed);
        let plan = survey(150);
        let ev = upload(&mut p, MissionType::Mission, &plan);
        assert!(matches!(ev, ClientEvent::Uploaded { .. }), "{ev:?}");
        assert!(p.b.plan(MissionType::Mission).same_bits(&plan));
        let ev = download(&mut p, MissionType::Mission);
        let ClientEvent::Downloaded { plan: back, .. } = ev else {
            panic!("{ev:?}");
        };
        assert!(back.same_bits(&plan));
        assert!(p.a_to_b.duplicated > 0 && p.b_to_a.duplicated > 0);
    }
}

#[test]
fn a_client_that_vanishes_leaves_the_old_mission() {
    let mut p = pair(LinkConfig::perfect(), LinkConfig::perfect(), 7);
    let old = survey(30);
    assert!(matches!(
        upload(&mut p, MissionType::Mission, &old),
        ClientEvent::Uploaded { .. }
    ));
    let old_id = p.b.opaque_id(MissionType::Mission);
    server_events(&mut p.b);

    let new = survey(80);
    let now = p.now;
    p.a.upload(now, MissionType::Mission, &new).unwrap();
    while p
        .b
        .upload_progress(MissionType::Mission)
        .is_none_or(|(got, _)| got < 40)
    {
        assert!(p.step());
    }
    // The ground station's radio dies.
    p.a_to_b.set_config(LinkConfig::lossy(1.0));
    p.b_to_a.set_config(LinkConfig::lossy(1.0));
    let vanished_at = p.now;
    assert!(p.run(vanished_at + 60.0));
    let evs = server_events(&mut p.b);
    let failure = evs.iter().find_map(|e| match e {
        MissionEvent::UploadFailed { failure, .. } => Some(*failure),
        _ => None,
    });
    assert!(
        matches!(failure, Some(UploadFailure::TimedOut { received, count: 80 }) if received >= 40),
        "{evs:?}"
    );
    assert!(!evs
        .iter()
        .any(|e| matches!(e, MissionEvent::PlanAccepted { .. })));
    assert!(
        p.b.plan(MissionType::Mission).same_bits(&old),
        "old mission intact"
    );
    assert_eq!(p.b.opaque_id(MissionType::Mission), old_id);
    assert!(
        p.b.upload_progress(MissionType::Mission).is_none(),
        "transfer cancelled"
    );
    // The client gives up too, with a timeout, 7.5 s after its last answer.
    let last = client_events(&mut p).into_iter().last();
    assert_eq!(
        last,
        Some(ClientEvent::Failed {
            mission_type: MissionType::Mission,
            error: TransferError::TimedOut
        })
    );
    assert!(
        p.now - vanished_at < 7.6,
        "gave up after {} s",
        p.now - vanished_at
    );
}

/// Upload `plan` where item `bad` was altered by `alter`; the result and the
/// failing seq the server reports.
fn refused(
    alter: impl Fn(&mut MissionItem),
    bad: usize,
) -> (ClientEvent, Vec<MissionEvent>, MissionServer) {
    let mut p = pair(LinkConfig::perfect(), LinkConfig::perfect(), 3);
    let old = survey(5);
    assert!(matches!(
        upload(&mut p, MissionType::Mission, &old),
        ClientEvent::Uploaded { .. }
    ));
    server_events(&mut p.b);
    let mut plan = survey(12);
    alter(&mut plan.items[bad]);
    let ev = upload(&mut p, MissionType::Mission, &plan);
    assert!(
        p.b.plan(MissionType::Mission).same_bits(&old),
        "old mission intact"
    );
    let evs = server_events(&mut p.b);
    (ev, evs, p.b)
}

fn rejected(r: R) -> ClientEvent {
    ClientEvent::Failed {
        mission_type: MissionType::Mission,
        error: TransferError::Rejected(r),
    }
}

#[test]
fn latitude_95_degrees_is_invalid_param5() {
    let (ev, evs, _) = refused(|it| it.x = 950_000_000, 4);
    assert_eq!(ev, rejected(R::MAV_MISSION_INVALID_PARAM5_X));
    assert!(evs.contains(&MissionEvent::UploadFailed {
        mission_type: MissionType::Mission,
        failure: UploadFailure::InvalidItem {
            seq: 4,
            result: R::MAV_MISSION_INVALID_PARAM5_X
        }
    }));
}

#[test]
fn longitude_out_of_range_is_invalid_param6() {
    let (ev, _, _) = refused(|it| it.y = 1_900_000_000, 5);
    assert_eq!(ev, rejected(R::MAV_MISSION_INVALID_PARAM6_Y));
}

#[test]
fn a_frame_the_boat_cannot_use_is_unsupported_frame() {
    let (ev, _, _) = refused(|it| it.frame = frame::LOCAL_NED, 2);
    assert_eq!(ev, rejected(R::MAV_MISSION_UNSUPPORTED_FRAME));
}

/// The fields of `msg` as a vehicle reads them from a frame it cannot
/// decode, with `field` set to `value`.
fn raw_with(msg: &MavMessage, field: &str, value: i64) -> fleet_link::RawMessage {
    let mut raw = RawFrame::encode(GCS_ADDR, 0, msg).raw_message().unwrap();
    raw.set_int(field, value).unwrap();
    let frame = RawFrame::encode_raw(GCS_ADDR, 0, &raw);
    assert!(
        frame.decode().is_err(),
        "{field} {value} is outside the dialect"
    );
    raw
}

fn start_upload(s: &mut MissionServer) {
    let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: 2,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    });
    assert!(s.handle(0.0, GCS, &count));
    let _request = sent(s, 0.0).unwrap();
}

#[test]
fn a_frame_outside_the_dialect_is_unsupported_frame_at_once() {
    let mut s = server();
    start_upload(&mut s);
    let it = MissionItem::waypoint(0, Geo::new(57.0, 9.9, 0.0));
    let msg = MavMessage::MISSION_ITEM_INT(int_msg(&it, BOAT).unwrap());
    assert!(s.handle_raw(0.01, GCS, &raw_with(&msg, "frame", 99)));
    let Some(MavMessage::MISSION_ACK(a)) = sent(&mut s, 0.01) else {
        panic!("an ack");
    };
    assert_eq!(a.mavtype, R::MAV_MISSION_UNSUPPORTED_FRAME);
    assert_eq!(Addr::new(a.target_system, a.target_component), GCS_ADDR);
    assert!(s.upload_progress(MissionType::Mission).is_none());
}

#[test]
fn a_command_outside_the_dialect_is_unsupported_at_once() {
    let mut s = server();
    start_upload(&mut s);
    let it = MissionItem::waypoint(0, Geo::new(57.0, 9.9, 0.0));
    let msg = MavMessage::MISSION_ITEM_INT(int_msg(&it, BOAT).unwrap());
    assert!(s.handle_raw(0.01, GCS, &raw_with(&msg, "command", 31999)));
    let Some(MavMessage::MISSION_ACK(a)) = sent(&mut s, 0.01) else {
        panic!("an ack");
    };
    assert_eq!(a.mavtype, R::MAV_MISSION_UNSUPPORTED);
    assert!(s.upload_progress(MissionType::Mission).is_none());
}

#[test]
fn an_undefined_mission_type_is_answered_unsupported_with_that_type() {
    let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: 2,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    });
    let list = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    });
    let clear = MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    });
    for msg in [count, list, clear] {
        let mut s = server();
        assert!(s.handle_raw(0.0, GCS, &raw_with(&msg, "mission_type", 7)));
        let out = s.poll_transmit(0.0).expect("an answer");
        assert_eq!(out.to, Some(GCS));
        let ack = out.msg.to_raw();
        assert_eq!(ack.name(), "MISSION_ACK");
        assert_eq!(
            ack.int("mavtype").unwrap(),
            R::MAV_MISSION_UNSUPPORTED as i64
        );
        assert_eq!(ack.int("mission_type").unwrap(), 7, "the type is echoed");
        assert_eq!(ack.int("target_system").unwrap(), 255);
        assert!(s.poll_transmit(0.0).is_none());
    }
}

#[test]
fn a_raw_message_for_another_vehicle_or_not_of_the_protocol_is_left_alone() {
    let mut s = server();
    let list = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
        target_system: 9,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    });
    assert!(!s.handle_raw(0.0, GCS, &raw_with(&list, "mission_type", 7)));
    let cmd = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        target_system: 1,
        target_component: 1,
        ..COMMAND_LONG_DATA::default()
    });
    assert!(!s.handle_raw(0.0, GCS, &raw_with(&cmd, "command", 31999)));
    assert!(s.poll_transmit(0.0).is_none());
}

#[test]
fn a_count_above_capacity_is_no_space() {
    let cfg = ServerConfig::new(1, 1).with_capacity(MissionType::Mission, 50);
    let mut p = Pair::new(
        client(),
        MissionServer::new(cfg),
        LinkConfig::perfect(),
        LinkConfig::perfect(),
        1,
    );
    let ev = upload(&mut p, MissionType::Mission, &survey(51));
    assert_eq!(ev, rejected(R::MAV_MISSION_NO_SPACE));
    let ev = upload(&mut p, MissionType::Mission, &survey(50));
    assert!(matches!(ev, ClientEvent::Uploaded { .. }));
}

fn count_msg(count: u16, t: MavMissionType) -> MavMessage {
    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count,
        target_system: 1,
        target_component: 0, // pymavlink leaves it 0
        mission_type: t,
        opaque_id: 0,
    })
}

fn item_msg(it: &MissionItem) -> MavMessage {
    MavMessage::MISSION_ITEM_INT(int_msg(it, Addr::new(1, 0)).unwrap())
}

fn requested_seq(m: Option<MavMessage>) -> (u16, bool) {
    match m {
        Some(MavMessage::MISSION_REQUEST_INT(r)) => (r.seq, true),
        Some(MavMessage::MISSION_REQUEST(r)) => (r.seq, false),
        other => panic!("expected a request, got {other:?}"),
    }
}

#[test]
fn an_out_of_sequence_item_is_dropped_and_the_expected_one_re_requested() {
    let mut s = server();
    let plan = survey(4);
    s.handle(
        0.0,
        GCS,
        &count_msg(4, MavMissionType::MAV_MISSION_TYPE_MISSION),
    );
    assert_eq!(requested_seq(sent(&mut s, 0.0)), (0, true));
    s.handle(0.01, GCS, &item_msg(&plan.items[0]));
    assert_eq!(requested_seq(sent(&mut s, 0.01)), (1, true));
    // Item 2 before item 1.
    s.handle(0.02, GCS, &item_msg(&plan.items[2]));
    assert_eq!(
        requested_seq(sent(&mut s, 0.02)),
        (1, true),
        "re-request 1 at once"
    );
    assert_eq!(s.upload_progress(MissionType::Mission), Some((1, 4)));
    for (i, it) in plan.items.iter().enumerate().skip(1) {
        s.handle(0.03 + i as f64 * 0.01, GCS, &item_msg(it));
        sent(&mut s, 0.0);
    }
    assert!(s.plan(MissionType::Mission).same_bits(&plan));
    // A duplicate of item 0 now changes nothing.
    assert!(s.handle(0.2, GCS, &item_msg(&plan.items[0])));
    assert!(s.plan(MissionType::Mission).same_bits(&plan));
}

#[test]
fn an_item_beyond_the_count_is_invalid_sequence() {
    let mut s = server();
    let plan = survey(6);
    s.handle(
        0.0,
        GCS,
        &count_msg(3, MavMissionType::MAV_MISSION_TYPE_MISSION),
    );
    sent(&mut s, 0.0);
    s.handle(0.01, GCS, &item_msg(&plan.items[5]));
    let Some(MavMessage::MISSION_ACK(a)) = sent(&mut s, 0.01) else {
        panic!("an ack");
    };
    assert_eq!(a.mavtype, R::MAV_MISSION_INVALID_SEQUENCE);
    assert!(s.plan(MissionType::Mission).is_empty());
}

/// An old ArduPilot-style script: it sends COUNT, then waits for the plain
/// `MISSION_REQUEST` only (a `MISSION_REQUEST_INT` means nothing to it) and
/// answers with a float `MISSION_ITEM` or with `MISSION_ITEM_INT`.
struct OldScript {
    items: Vec<MissionItem>,
    float_items: bool,
    started: bool,
    ack: Option<R>,
    ignored_int_requests: usize,
    out: Vec<MavMessage>,
}

impl OldScript {
    fn new(plan: &MissionPlan, float_items: bool) -> Self {
        Self {
            items: plan.items.clone(),
            float_items,
            started: false,
            ack: None,
            ignored_int_requests: 0,
            out: vec![],
        }
    }
}

impl Node for OldScript {
    fn address(&self) -> Addr {
        GCS_ADDR
    }
    fn handle(&mut self, _now: f64, _from: Addr, msg: &MavMessage) -> bool {
        match msg {
            #[allow(deprecated)]
            MavMessage::MISSION_REQUEST(r) => {
                let it = &self.items[r.seq as usize];
                self.out.push(if self.float_items {
                    #[allow(deprecated)]
                    MavMessage::MISSION_ITEM(float_msg(it, Addr::new(1, 0)).unwrap())
                } else {
                    item_msg(it)
                });
            }
            MavMessage::MISSION_REQUEST_INT(_) => self.ignored_int_requests += 1,
            MavMessage::MISSION_ACK(a) => self.ack = Some(a.mavtype),
            _ => return false,
        }
        true
    }
    fn poll_transmit(&mut self, _now: f64) -> Option<MavMessage> {
        if !self.started {
            self.started = true;
            return Some(count_msg(
                self.items.len() as u16,
                MavMissionType::MAV_MISSION_TYPE_MISSION,
            ));
        }
        (!self.out.is_empty()).then(|| self.out.remove(0))
    }
    fn poll_timeout(&self) -> Option<f64> {
        None
    }
    fn handle_timeout(&mut self, _now: f64) {}
}

#[test]
fn a_script_that_waits_for_plain_mission_request_succeeds() {
    for float_items in [true, false] {
        let plan = survey(60);
        let mut p = Pair::new(
            OldScript::new(&plan, float_items),
            server(),
            LinkConfig::perfect(),
            LinkConfig::perfect(),
            5,
        );
        assert!(p.run(60.0));
        assert_eq!(
            p.a.ack,
            Some(R::MAV_MISSION_ACCEPTED),
            "float items: {float_items}"
        );
        // One ignored MISSION_REQUEST_INT, then plain requests only.
        assert_eq!(p.a.ignored_int_requests, 1);
        assert!(
            p.now < 0.5 + 60.0 * 0.03,
            "one 250 ms wait, took {} s",
            p.now
        );
        let stored = p.b.plan(MissionType::Mission);
        if float_items {
            // Float degrees carry ~7 digits: stored as the script sent them,
            // rounded to 1e-7 degrees.
            for (s, it) in stored.items.iter().zip(&plan.items) {
                let sent = item_from_float(
                    &float_msg(it, Addr::new(1, 0)).unwrap(),
                    MissionType::Mission,
                )
                .unwrap();
                assert!(s.same_bits(&sent));
            }
        } else {
            assert!(stored.same_bits(&plan));
        }
    }
}

/// A strict modern client that answers only MISSION_REQUEST_INT (MAVSDK with
/// a non-ArduPilot vehicle): the fallback costs it nothing even on a lossy link.
struct IntOnly {
    items: Vec<MissionItem>,
    started: bool,
    ack: Option<R>,
    out: Vec<MavMessage>,
}

impl Node for IntOnly {
    fn address(&self) -> Addr {
        GCS_ADDR
    }
    fn handle(&mut self, _now: f64, _from: Addr, msg: &MavMessage) -> bool {
        match msg {
            MavMessage::MISSION_REQUEST_INT(r) => {
                self.out.push(item_msg(&self.items[r.seq as usize]))
            }
            MavMessage::MISSION_ACK(a) => self.ack = Some(a.mavtype),
            _ => return false,
        }
        true
    }
    fn poll_transmit(&mut self, _now: f64) -> Option<MavMessage> {
        if !self.started {
            self.started = true;
            return Some(count_msg(
                self.items.len() as u16,
                MavMissionType::MAV_MISSION_TYPE_MISSION,
            ));
        }
        (!self.out.is_empty()).then(|| self.out.remove(0))
    }
    fn poll_timeout(&self) -> Option<f64> {
        None
    }
    fn handle_timeout(&mut self, _now: f64) {}
}

#[test]
fn an_int_only_client_succeeds_on_a_lossy_link() {
    for seed in 0..3 {
        let plan = survey(100);
        let node = IntOnly {
            items: plan.items.clone(),
            started: false,
            ack: None,
            out: vec![],
        };
        // The COUNT itself is never lost here (the node does not retry it).
        let mut p = Pair::new(
            node,
            server(),
            LinkConfig::lossy(0.0),
            LinkConfig::lossy(0.2),
            seed,
        );
        assert!(p.run(600.0));
        assert_eq!(p.a.ack, Some(R::MAV_MISSION_ACCEPTED), "seed {seed}");
        assert!(p.b.plan(MissionType::Mission).same_bits(&plan));
    }
}

fn fence() -> MissionPlan {
    let mut items = vec![];
    for (i, (dlat, dlon)) in [(0.0, 0.0), (0.0, 0.01), (0.01, 0.01), (0.01, 0.0)]
        .iter()
        .enumerate()
    {
        let mut v = MissionItem::waypoint(i as u16, Geo::new(57.04 + dlat, 9.91 + dlon, 0.0));
        v.command = cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION;
        v.frame = frame::GLOBAL;
        v.param1 = 4.0;
        v.param4 = 0.0;
        items.push(v);
    }
    let mut c = MissionItem::waypoint(4, Geo::new(57.045, 9.915, 0.0));
    c.command = cmd::NAV_FENCE_CIRCLE_EXCLUSION;
    c.frame = frame::GLOBAL;
    c.param1 = 25.0;
    items.push(c);
    let mut r = MissionItem::waypoint(5, Geo::new(57.041, 9.911, 0.0));
    r.command = cmd::NAV_FENCE_RETURN_POINT;
    items.push(r);
    items
        .iter_mut()
        .for_each(|i| i.mission_type = MissionType::Fence);
    MissionPlan::new(items)
}

fn rally() -> MissionPlan {
    let mut p = MissionPlan::new(
        (0..3)
            .map(|i| {
                let mut r = MissionItem::waypoint(i, Geo::new(57.04 + i as f64 * 1e-3, 9.91, 0.0));
                r.command = cmd::NAV_RALLY_POINT;
                r.param4 = 0.0;
                r.mission_type = MissionType::Rally;
                r
            })
            .collect(),
    );
    p.renumber();
    p
}

#[test]
fn fence_and_rally_round_trip_in_their_own_stores() {
    let mut p = pair(LinkConfig::lossy(0.1), LinkConfig::lossy(0.1), 21);
    let mission = survey(20);
    assert!(matches!(
        upload(&mut p, MissionType::Mission, &mission),
        ClientEvent::Uploaded { .. }
    ));
    for (t, plan) in [(MissionType::Fence, fence()), (MissionType::Rally, rally())] {
        let ev = upload(&mut p, t, &plan);
        assert!(
            matches!(ev, ClientEvent::Uploaded { mission_type, .. } if mission_type == t),
            "{ev:?}"
        );
        let ClientEvent::Downloaded {
            plan: back,
            mission_type,
            ..
        } = download(&mut p, t)
        else {
            panic!("download of {t:?}");
        };
        assert_eq!(mission_type, t);
        assert!(back.same_bits(&plan), "{t:?}");
        assert!(back.items.iter().all(|i| i.mission_type == t));
    }
    assert!(
        p.b.plan(MissionType::Mission).same_bits(&mission),
        "mission untouched"
    );
    let MavMessage::MISSION_CURRENT(c) = p.b.mission_current_msg() else {
        panic!()
    };
    assert_eq!(c.mission_id, p.b.opaque_id(MissionType::Mission));
    assert_eq!(c.fence_id, p.b.opaque_id(MissionType::Fence));
    assert_eq!(c.rally_points_id, p.b.opaque_id(MissionType::Rally));
    assert!(c.fence_id != 0 && c.rally_points_id != 0 && c.fence_id != c.mission_id);
}

#[test]
fn a_waypoint_in_a_fence_plan_is_unsupported_and_a_broken_polygon_invalid() {
    let mut p = pair(LinkConfig::perfect(), LinkConfig::perfect(), 2);
    let mut f = fence();
    f.items[4].command = cmd::NAV_WAYPOINT;
    let ev = upload(&mut p, MissionType::Fence, &f);
    assert_eq!(
        ev,
        ClientEvent::Failed {
            mission_type: MissionType::Fence,
            error: TransferError::Rejected(R::MAV_MISSION_UNSUPPORTED)
        }
    );
    let mut f = fence();
    f.items.remove(2); // a 4-vertex polygon with 3 vertices
    let ev = upload(&mut p, MissionType::Fence, &f);
    assert_eq!(
        ev,
        ClientEvent::Failed {
            mission_type: MissionType::Fence,
            error: TransferError::Rejected(R::MAV_MISSION_INVALID)
        }
    );
    assert!(p.b.plan(MissionType::Fence).is_empty());
    let ev = upload(&mut p, MissionType::Rally, &survey(3));
    assert!(matches!(
        ev,
        ClientEvent::Failed {
            error: TransferError::Rejected(R::MAV_MISSION_UNSUPPORTED),
            ..
        }
    ));
}

#[test]
fn opaque_id_changes_with_every_plan() {
    let mut p = pair(LinkConfig::perfect(), LinkConfig::perfect(), 4);
    let a = survey(10);
    let mut b = survey(10);
    b.items[3].y += 10;
    let ClientEvent::Uploaded {
        opaque_id: id_a, ..
    } = upload(&mut p, MissionType::Mission, &a)
    else {
        panic!()
    };
    let ClientEvent::Uploaded {
        opaque_id: id_b, ..
    } = upload(&mut p, MissionType::Mission, &b)
    else {
        panic!()
    };
    assert!(id_a != 0 && id_b != 0 && id_a != id_b);
    let MavMessage::MISSION_CURRENT(c) = p.b.mission_current_msg() else {
        panic!()
    };
    assert_eq!(c.mission_id, id_b);
    let ClientEvent::Downloaded { opaque_id, .. } = download(&mut p, MissionType::Mission) else {
        panic!()
    };
    assert_eq!(opaque_id, id_b, "MISSION_COUNT carries the id");
    // Re-uploading plan A gives A's id back: clients may cache by id.
    let ClientEvent::Uploaded {
        opaque_id: again, ..
    } = upload(&mut p, MissionType::Mission, &a)
    else {
        panic!()
    };
    assert_eq!(again, id_a);
    let now = p.now;
    p.a.clear(now, MissionType::Mission).unwrap();
    assert!(p.run(now + 60.0));
    assert_eq!(p.b.opaque_id(MissionType::Mission), 0);
    let MavMessage::MISSION_CURRENT(c) = p.b.mission_current_msg() else {
        panic!()
    };
    assert_eq!(
        (c.mission_id, c.total, c.mission_state),
        (0, u16::MAX, MissionState::MISSION_STATE_NO_MISSION)
    );
}

/// MAVSDK's Mission plugin: the first waypoint at seq 0, current 1, frame 6.
fn mavsdk_plan() -> MissionPlan {
    let mut p = MissionPlan::new(
        (0..4)
            .map(|i| {
                let mut w = MissionItem::waypoint(i, Geo::new(57.05 + i as f64 * 1e-4, 9.92, 0.0));
                w.frame = frame::GLOBAL_RELATIVE_ALT_INT;
                w.current = u8::from(i == 0);
                w
            })
            .collect(),
    );
    p.renumber();
    p
}

#[test]
fn mavsdk_and_qgc_plans_are_stored_as_sent_and_home_is_told_apart() {
    let mut p = pair(LinkConfig::perfect(), LinkConfig::perfect(), 6);
    for (plan, home, total) in [(mavsdk_plan(), false, 4), (survey(12), true, 11)] {
        assert!(matches!(
            upload(&mut p, MissionType::Mission, &plan),
            ClientEvent::Uploaded { .. }
        ));
        let stored = p.b.plan(MissionType::Mission);
        assert!(
            stored.same_bits(&plan),
            "storage keeps exactly what was uploaded"
        );
        assert_eq!(first_item_is_home(stored), home);
        let MavMessage::MISSION_CURRENT(c) = p.b.mission_current_msg() else {
            panic!()
        };
        assert_eq!(
            c.total, total,
            "MISSION_CURRENT.total leaves out a home item"
        );
        let ClientEvent::Downloaded { plan: back, .. } = download(&mut p, MissionType::Mission)
        else {
            panic!()
        };
        assert!(back.same_bits(&plan), "frame 6 and current 1 echoed back");
    }
}

#[test]
fn a_second_client_is_denied_while_an_upload_runs() {
    let mut s = server();
    s.handle(
        0.0,
        GCS,
        &count_msg(3, MavMissionType::MAV_MISSION_TYPE_MISSION),
    );
    sent(&mut s, 0.0);
    let other = Origin::new(Addr::new(254, 1), 4);
    s.handle(
        0.01,
        other,
        &count_msg(2, MavMissionType::MAV_MISSION_TYPE_MISSION),
    );
    let out = s.poll_transmit(0.01).unwrap();
    assert_eq!(out.to, Some(other));
    let Some(MavMessage::MISSION_ACK(a)) = out.msg.typed() else {
        panic!()
    };
    assert_eq!((a.mavtype, a.target_system), (R::MAV_MISSION_DENIED, 254));
    assert_eq!(s.upload_progress(MissionType::Mission), Some((0, 3)));
}

#[test]
fn a_second_client_with_the_same_ids_on_another_link_cannot_steal_an_upload() {
    // Two pymavlink scripts are both 255/0: their links tell them apart.
    let mut s = server();
    s.handle(
        0.0,
        GCS,
        &count_msg(3, MavMissionType::MAV_MISSION_TYPE_MISSION),
    );
    assert_eq!(requested_seq(sent(&mut s, 0.0)), (0, true));
    let twin = Origin::new(GCS_ADDR, 99);
    s.handle(
        0.01,
        twin,
        &count_msg(2, MavMissionType::MAV_MISSION_TYPE_MISSION),
    );
    let out = s.poll_transmit(0.01).unwrap();
    assert_eq!(out.to, Some(twin), "the twin's refusal goes to the twin");
    // An item from the twin does not count for the upload either.
    let plan = survey(3);
    s.handle(0.02, twin, &item_msg(&plan.items[0]));
    assert_eq!(s.upload_progress(MissionType::Mission), Some((0, 3)));
    s.handle(0.03, GCS, &item_msg(&plan.items[0]));
    assert_eq!(s.upload_progress(MissionType::Mission), Some((1, 3)));
    let out = s.poll_transmit(0.03).unwrap();
    assert_eq!(out.to, Some(GCS), "requests go to the uploader's link");
}

#[test]
fn a_client_ack_with_an_error_cancels_the_upload() {
    let mut s = server();
    let plan = survey(3);
    s.handle(
        0.0,
        GCS,
        &count_msg(3, MavMissionType::MAV_MISSION_TYPE_MISSION),
    );
    s.handle(0.01, GCS, &item_msg(&plan.items[0]));
    let cancel = MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: 1,
        target_component: 1,
        mavtype: R::MAV_MISSION_OPERATION_CANCELLED,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    });
    assert!(s.handle(0.02, GCS, &cancel));
    assert!(s.upload_progress(MissionType::Mission).is_none());
    assert!(server_events(&mut s).contains(&MissionEvent::UploadFailed {
        mission_type: MissionType::Mission,
        failure: UploadFailure::CancelledByClient(R::MAV_MISSION_OPERATION_CANCELLED)
    }));
    assert_eq!(s.poll_timeout(), None, "no timers left");
}

#[test]
fn a_lost_final_ack_is_sent_again() {
    let mut p = pair(LinkConfig::perfect(), LinkConfig::perfect(), 8);
    let plan = survey(5);
    p.a.upload(0.0, MissionType::Mission, &plan).unwrap();
    // Run until the server accepted, then lose its ACK.
    while p.b.opaque_id(MissionType::Mission) == 0 {
        assert!(p.step());
    }
    p.b_to_a.set_config(LinkConfig::lossy(1.0));
    for _ in 0..3 {
        p.step();
    }
    p.b_to_a.set_config(LinkConfig::perfect());
    assert!(p.run(60.0));
    let last = client_events(&mut p).into_iter().last().unwrap();
    assert!(
        matches!(last, ClientEvent::Uploaded { opaque_id, .. } if opaque_id == p.b.opaque_id(MissionType::Mission))
    );
    assert!(
        p.now < 1.0,
        "recovered by the client's 250 ms re-send, at {} s",
        p.now
    );
}

#[test]
fn clear_all_and_count_zero_clear() {
    let mut s = server();
    s.restore(MissionType::Mission, survey(5));
    s.restore(MissionType::Rally, rally());
    let clear = |t| {
        MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: t,
        })
    };
    assert!(s.handle(0.0, GCS, &clear(MavMissionType::MAV_MISSION_TYPE_RALLY)));
    let Some(MavMessage::MISSION_ACK(a)) = sent(&mut s, 0.0) else {
        panic!()
    };
    assert_eq!(a.mavtype, R::MAV_MISSION_ACCEPTED);
    assert!(s.plan(MissionType::Rally).is_empty());
    assert_eq!(s.plan(MissionType::Mission).len(), 5);
    assert_eq!(
        server_events(&mut s),
        vec![MissionEvent::Cleared {
            mission_type: MissionType::Rally
        }]
    );
    s.handle(
        0.1,
        GCS,
        &count_msg(0, MavMissionType::MAV_MISSION_TYPE_MISSION),
    );
    assert!(
        matches!(sent(&mut s, 0.1), Some(MavMessage::MISSION_ACK(a)) if a.mavtype == R::MAV_MISSION_ACCEPTED)
    );
    assert!(s.plan(MissionType::Mission).is_empty());
    s.restore(MissionType::Fence, fence());
    s.handle(0.2, GCS, &clear(MavMissionType::MAV_MISSION_TYPE_ALL));
    assert!(s.plan(MissionType::Fence).is_empty());
}

#[test]
fn set_current_by_message_broadcasts_mission_current() {
    let mut s = server();
    s.restore(MissionType::Mission, survey(6));
    let set = |seq| {
        #[allow(deprecated)]
        MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
            seq,
            target_system: 1,
            target_component: 1,
        })
    };
    assert!(s.handle(0.0, GCS, &set(3)));
    assert_eq!(s.current(), 3);
    assert!(
        matches!(sent(&mut s, 0.0), Some(MavMessage::MISSION_CURRENT(c)) if c.seq == 3 && c.total == 5)
    );
    assert_eq!(server_events(&mut s), vec![MissionEvent::SetCurrent(3)]);
    assert!(s.handle(0.1, GCS, &set(6)));
    assert_eq!(s.current(), 3);
    assert_eq!(
        server_events(&mut s),
        vec![MissionEvent::SetCurrentRejected { seq: 6, count: 6 }]
    );
    assert_eq!(s.set_current(9), Err(R::MAV_MISSION_INVALID_SEQUENCE));
    // Execution advancing reports without an event.
    s.report_current(4);
    assert!(matches!(sent(&mut s, 0.2), Some(MavMessage::MISSION_CURRENT(c)) if c.seq == 4));
    assert!(s.poll_event().is_none());
    assert!(matches!(s.item_reached_msg(4), MavMessage::MISSION_ITEM_REACHED(r) if r.seq == 4));
}

#[test]
fn messages_for_another_vehicle_are_not_consumed() {
    let mut s = server();
    let mut m = count_msg(3, MavMissionType::MAV_MISSION_TYPE_MISSION);
    if let MavMessage::MISSION_COUNT(c) = &mut m {
        c.target_system = 2;
    }
    assert!(!s.handle(0.0, GCS, &m));
    assert!(sent(&mut s, 0.0).is_none());
    let list = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    });
    assert!(s.handle(0.0, GCS, &list));
    assert!(
        matches!(sent(&mut s, 0.0), Some(MavMessage::MISSION_COUNT(c)) if c.count == 0 && c.target_system == 255)
    );
}

#[test]
fn the_client_refuses_items_the_dialect_cannot_carry() {
    let mut c = client();
    let mut plan = survey(3);
    plan.items[1].command = 65_000;
    assert!(matches!(
        c.upload(0.0, MissionType::Mission, &plan),
        Err(TransferError::Encode(_))
    ));
    assert!(c.is_idle());
    c.download(0.0, MissionType::Mission).unwrap();
    assert_eq!(
        c.upload(0.0, MissionType::Mission, &survey(2)),
        Err(TransferError::Busy)
    );
    // The dialect's enums agree with the raw numbers the items keep.
    assert_eq!(MavCmd::MAV_CMD_NAV_WAYPOINT as u16, cmd::NAV_WAYPOINT);
    assert_eq!(
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT as u8,
        frame::GLOBAL_RELATIVE_ALT_INT
    );
    let _ = MISSION_ITEM_INT_DATA::default();
}

/// Uploads `plan` to `s` item by item; returns the events it produced.
fn upload_items(s: &mut MissionServer, plan: &MissionPlan) -> Vec<MissionEvent> {
    let n = plan.items.len() as u16;
    s.handle(
        0.0,
        GCS,
        &count_msg(n, MavMissionType::MAV_MISSION_TYPE_MISSION),
    );
    sent(s, 0.0);
    for (i, it) in plan.items.iter().enumerate() {
        s.handle(0.01 * (i + 1) as f64, GCS, &item_msg(it));
        if i + 1 < plan.items.len() {
            sent(s, 0.0);
        }
    }
    std::iter::from_fn(|| s.poll_event()).collect()
}

#[test]
fn a_plan_the_host_could_not_save_is_undone_and_answered_error() {
    let mut s = server();
    let first = survey(3);
    assert!(upload_items(&mut s, &first)
        .iter()
        .any(|e| matches!(e, MissionEvent::PlanAccepted { .. })));
    let Some(MavMessage::MISSION_ACK(a)) = sent(&mut s, 0.1) else {
        panic!("an ack")
    };
    assert_eq!(a.mavtype, R::MAV_MISSION_ACCEPTED);
    let first_id = s.opaque_id(MissionType::Mission);

    // The second upload completes, but the host cannot save it.
    let second = survey(5);
    let events = upload_items(&mut s, &second);
    assert!(events
        .iter()
        .any(|e| matches!(e, MissionEvent::PlanAccepted { .. })));
    assert!(s.save_failed(MissionType::Mission));
    let Some(MissionEvent::Reverted { plan, .. }) = s.poll_event() else {
        panic!("the change is undone")
    };
    assert!(plan.same_bits(&first));
    let Some(MavMessage::MISSION_ACK(a)) = sent(&mut s, 0.2) else {
        panic!("an ack")
    };
    assert_eq!(a.mavtype, R::MAV_MISSION_ERROR);
    assert!(s.plan(MissionType::Mission).same_bits(&first));
    assert_eq!(s.opaque_id(MissionType::Mission), first_id);
    assert!(sent(&mut s, 0.2).is_none(), "no ACCEPTED after the ERROR");
    // Nothing left to undo.
    assert!(!s.save_failed(MissionType::Mission));
    // A resent last item (the client lost our ERROR) gets ERROR again.
    s.handle(0.3, GCS, &item_msg(&second.items[4]));
    let Some(MavMessage::MISSION_ACK(a)) = sent(&mut s, 0.3) else {
        panic!("an ack")
    };
    assert_eq!(a.mavtype, R::MAV_MISSION_ERROR);
}

#[test]
fn a_clear_the_host_could_not_save_is_undone_too() {
    let mut s = server();
    let plan = survey(3);
    upload_items(&mut s, &plan);
    sent(&mut s, 0.1);
    s.handle(
        0.2,
        GCS,
        &count_msg(0, MavMissionType::MAV_MISSION_TYPE_MISSION),
    );
    assert!(matches!(s.poll_event(), Some(MissionEvent::Cleared { .. })));
    assert!(s.save_failed(MissionType::Mission));
    let Some(MavMessage::MISSION_ACK(a)) = sent(&mut s, 0.2) else {
        panic!("an ack")
    };
    assert_eq!(a.mavtype, R::MAV_MISSION_ERROR);
    assert!(s.plan(MissionType::Mission).same_bits(&plan));
}

#[test]
fn a_plan_the_host_refuses_is_answered_with_its_result_and_the_old_one_kept() {
    use mission::protocol::server::PlanRefusal;
    let mut s = server();
    let first = survey(3);
    upload_items(&mut s, &first);
    sent(&mut s, 0.1);
    let first_id = s.opaque_id(MissionType::Mission);
    // The host refuses any plan of 5 items (a mission leaving its fence).
    let refuse = |t: MissionType, p: &MissionPlan| {
        if t == MissionType::Mission && p.len() == 5 {
            Err(PlanRefusal {
                result: R::MAV_MISSION_INVALID,
                reason: "Mission refused: item 4 outside fence".into(),
            })
        } else {
            Ok(())
        }
    };
    let second = survey(5);
    s.handle_checked(
        0.0,
        GCS,
        &count_msg(5, MavMissionType::MAV_MISSION_TYPE_MISSION),
        &refuse,
    );
    sent(&mut s, 0.0);
    for (i, it) in second.items.iter().enumerate() {
        s.handle_checked(0.01 * (i + 1) as f64, GCS, &item_msg(it), &refuse);
        if i + 1 < second.items.len() {
            sent(&mut s, 0.0);
        }
    }
    let events: Vec<_> = std::iter::from_fn(|| s.poll_event()).collect();
    assert_eq!(
        events,
        vec![
            MissionEvent::UploadStarted {
                mission_type: MissionType::Mission,
                count: 5,
                from: GCS
            },
            MissionEvent::PlanRefused {
                mission_type: MissionType::Mission,
                result: R::MAV_MISSION_INVALID,
                reason: "Mission refused: item 4 outside fence".into(),
            }
        ]
    );
    let Some(MavMessage::MISSION_ACK(a)) = sent(&mut s, 0.2) else {
        panic!("an ack")
    };
    assert_eq!(a.mavtype, R::MAV_MISSION_INVALID);
    assert!(s.plan(MissionType::Mission).same_bits(&first));
    assert_eq!(s.opaque_id(MissionType::Mission), first_id);
    // A resent last item (the client lost the ACK) gets the refusal again.
    s.handle(0.3, GCS, &item_msg(&second.items[4]));
    let Some(MavMessage::MISSION_ACK(a)) = sent(&mut s, 0.3) else {
        panic!("an ack")
    };
    assert_eq!(a.mavtype, R::MAV_MISSION_INVALID);
}
