//! `sitl survey`'s ground station gives every boat the area as its
//! geofence through the mission protocol and PARAM_SET, before the
//! coordinator is armed, and hears the breaches the boats report: two
//! boats and the coordinator stepped on one clock, the area a basin with a
//! pier (a hole) laid over boat 2's starting place.

use std::net::Ipv4Addr;

use mission::geo::{Geo, LocalFrame, Ned};
use mission::item::{cmd, MissionPlan};
use mission::survey::area::{GeoArea, GeoPolygon};
use sitl::fleet::{self, Fleet, FleetConfig, PortPlan};
use sitl::survey::coordinated::{Coordinated, CoordinatorSetup};
use sitl::survey::job::{Job, Phase};

const HOME: Geo = Geo::new(57.05, 9.92, 0.0);

/// A ring of the square of half side `half` m around `centre` (north,
/// east of home), counter-clockwise seen from above.
fn square(frame: &LocalFrame, centre: (f64, f64), half: f64) -> Vec<Geo> {
    [(-1.0, -1.0), (-1.0, 1.0), (1.0, 1.0), (1.0, -1.0)]
        .iter()
        .map(|(n, e)| {
            frame.to_geo(Ned {
                north: centre.0 + n * half,
                east: centre.1 + e * half,
                down: 0.0,
            })
        })
        .collect()
}

#[tokio::test(flavor = "current_thread")]
async fn every_boat_gets_the_area_as_its_fence_and_a_boat_on_the_pier_is_a_breach() {
    let dir = tempfile::tempdir().unwrap();
    let config = FleetConfig {
        ships: 2,
        home: HOME,
        heading_rad: 0.0,
        starts: Vec::new(),
        seed: 5,
        ports: PortPlan {
            first_sysid: 1,
            bind_ip: Ipv4Addr::LOCALHOST.into(),
            udp_out_ip: Ipv4Addr::LOCALHOST.into(),
            udp_out_base: None,
            gcs: None,
            udp_bind_base: 0,
            tcp_base: None,
            extra_destinations: Vec::new(),
        },
        state_dir: dir.path().to_path_buf(),
        tlog_dir: None,
        tlog_max_bytes: u64::MAX,
        sounding_dir: None,
        seabed_origin: None,
        seabed: None,
        wake: None,
    };
    let frame = LocalFrame::new(HOME);
    let second = frame.to_ned(fleet::start_position(HOME, 1));
    let area = GeoArea {
        polygons: vec![GeoPolygon {
            exterior: square(&frame, (0.0, 0.0), 150.0),
            // 4 m across: boat 1 is 5 m from boat 2.
            holes: vec![square(&frame, (second.north, second.east), 2.0)],
        }],
    };
    let fence = mission::format::fence_from_area(&area);
    let fleet = Fleet::open(&config).await.unwrap();
    let setup = CoordinatorSetup {
        system_id: 250,
        state_dir: dir.path().join("coordinator"),
        plan: MissionPlan::default(),
        fence: MissionPlan::default(),
        params: vec![],
        endpoint: None,
    };
    let mut c = Coordinated::open(fleet, setup).await.unwrap();
    let mut job = Job::new(&[1, 2], 2, vec![None, None], fence.clone(), 600.0);
    // Before the job: no fence on any boat.
    for b in c.fleet.boats() {
        assert_eq!(b.autopilot().params().get("FENCE_ENABLE"), 0.0);
        assert!(b.autopilot().failsafe().fence_plan().items.is_empty());
    }
    let mut fenced_t = None;
    while c.time() < 60.0 {
        c.step();
        let inbox = c.take_gcs_inbox();
        job.step(&mut c, &inbox);
        if fenced_t.is_none() && *job.phase() == Phase::Engaging {
            fenced_t = Some(c.time());
            // Not armed yet: the fence is set before the coordinator is.
            assert!(!c.coordinator().is_armed());
            assert!(c.fleet.boats().iter().all(|b| !b.autopilot().armed()));
        }
        // A few seconds more for FENCE_STATUS (1 Hz).
        if fenced_t.is_some_and(|t| c.time() > t + 3.0) {
            break;
        }
    }
    assert!(
        fenced_t.is_some(),
        "the job did not set the fences: {:?}",
        job.phase()
    );
    assert!(
        !matches!(job.phase(), Phase::Failed(_)),
        "{:?}",
        job.phase()
    );
    for b in c.fleet.boats() {
        let ap = b.autopilot();
        assert_eq!(
            ap.params().get("FENCE_ENABLE"),
            1.0,
            "boat {}",
            b.system_id()
        );
        assert_eq!(ap.params().get("FENCE_TYPE"), 4.0, "boat {}", b.system_id());
        // The boat's default breach action is kept: RTL, else HOLD.
        assert_eq!(ap.params().get("FENCE_ACTION"), 1.0);
        let stored = ap.failsafe().fence_plan();
        assert_eq!(
            stored.items.len(),
            8,
            "4 vertices of the basin, 4 of the pier"
        );
        for (got, want) in stored.items.iter().zip(&fence.items) {
            assert_eq!((got.command, got.x, got.y), (want.command, want.x, want.y));
            assert_eq!(got.param1, 4.0, "a polygon of 4 vertices");
        }
        let kinds: Vec<u16> = stored.items.iter().map(|i| i.command).collect();
        assert_eq!(
            kinds,
            [
                [cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION; 4],
                [cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION; 4]
            ]
            .concat()
        );
        let f = ap.fence().expect("the fence is enabled");
        assert_eq!(f.plan.len(), 2, "the basin and the pier");
        assert!(f.circle.is_none(), "FENCE_TYPE 4: no home circle");
    }
    // Boat 2 lies on the pier: its fence is breached (counted while
    // disarmed, as ArduPilot does), and the job heard it; boat 1 is in the
    // water.
    let [b1, b2] = [&c.fleet.boats()[0], &c.fleet.boats()[1]];
    assert_eq!(b1.autopilot().failsafe().fence_watch().count(), 0);
    assert!(b2.autopilot().failsafe().fence_watch().count() >= 1);
    assert_eq!(job.breaches.count(1), 0, "{:?}", job.breaches.log);
    assert_eq!(
        job.breaches.count(2),
        u32::from(b2.autopilot().failsafe().fence_watch().count())
    );
    let first = &job.breaches.log[0];
    assert_eq!(first.boat, 2);
    let at = frame.to_ned(first.position.expect("a position heard before the breach"));
    assert!(
        (at.north - second.north).hypot(at.east - second.east) < 2.0,
        "the breach is logged where boat 2 is: {at:?}"
    );
    assert_eq!(job.breaches.total(), job.breaches.count(2));
}

/// The check the job plans by is the boat's own: a plan within
/// FENCE_MARGIN (2 m) of the area's edge, or across a pier, is refused,
/// one 3 m clear passes.
#[test]
fn a_plan_closer_to_the_edge_than_fence_margin_is_one_a_boat_refuses() {
    use mission::item::MissionItem;
    use sitl::survey::fence::{fence_margin_m, plan_refused};
    let frame = LocalFrame::new(HOME);
    let area = GeoArea {
        polygons: vec![GeoPolygon {
            exterior: square(&frame, (0.0, 0.0), 100.0),
            holes: vec![square(&frame, (0.0, 50.0), 10.0)],
        }],
    };
    let fence = mission::format::fence_from_area(&area);
    let at = |n: f64, e: f64| {
        frame.to_geo(Ned {
            north: n,
            east: e,
            down: 0.0,
        })
    };
    let plan = |pts: &[(f64, f64)]| {
        MissionPlan::new(
            pts.iter()
                .enumerate()
                .map(|(i, &(n, e))| MissionItem::waypoint(i as u16, at(n, e)))
                .collect(),
        )
    };
    assert_eq!(fence_margin_m(), 2.0);
    // Item 0 is home (not checked); then a line 3 m from the west wall.
    let clear = plan(&[(0.0, 0.0), (-90.0, -97.0), (90.0, -97.0)]);
    assert_eq!(plan_refused(&fence, &clear), None);
    let close = plan(&[(0.0, 0.0), (-90.0, -98.5), (90.0, -98.5)]);
    let why = plan_refused(&fence, &close).expect("1.5 m from the wall");
    assert!(why.contains("within fence margin"), "{why}");
    let across = plan(&[(0.0, 0.0), (0.0, 20.0), (0.0, 80.0)]);
    let why = plan_refused(&fence, &across).expect("across the pier");
    assert!(why.contains("crosses fence"), "{why}");
}
