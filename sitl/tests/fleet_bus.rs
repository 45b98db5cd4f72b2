//! The boats of one `sitl run` hear each other on the fleet's local bus:
//! each one's GLOBAL_POSITION_INT reaches the others' formation layer,
//! unless the bus loses it or the boats are out of its range.

use std::net::Ipv4Addr;

use mission::geo::Geo;
use sitl::fleet::{BusConfig, Fleet, FleetConfig, PortPlan};

async fn two_boats(tag: &str) -> Fleet {
    let dir = std::env::temp_dir().join(format!("fleet-bus-{tag}-{}", std::process::id()));
    let config = FleetConfig {
        ships: 2,
        home: Geo::new(57.05, 9.92, 0.0),
        heading_rad: 0.0,
        starts: Vec::new(),
        seed: 3,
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
        state_dir: dir,
        tlog_dir: None,
        tlog_max_bytes: u64::MAX,
        sounding_dir: None,
        seabed_origin: None,
        seabed: None,
        wake: None,
    };
    Fleet::open(&config).await.expect("opens")
}

/// When boat `to` last heard boat `from`'s position, s.
fn heard(fleet: &Fleet, to: usize, from: u8) -> Option<f64> {
    fleet.boats()[to]
        .autopilot()
        .formation()
        .neighbours()
        .get(from)
        .map(|n| n.heard_t)
}

#[tokio::test(flavor = "current_thread")]
async fn boats_of_one_fleet_hear_each_others_positions() {
    let mut fleet = two_boats("on").await;
    for _ in 0..500 {
        fleet.step();
    }
    let t = fleet.time();
    let h = heard(&fleet, 1, 1).expect("boat 2 heard boat 1");
    assert!(t - h < 0.5, "heard {:.2} s ago", t - h);
    assert!(heard(&fleet, 0, 2).is_some(), "and the other way round");
    // The other boat is 5 m east on the starting grid.
    let n = fleet.boats()[1]
        .autopilot()
        .formation()
        .neighbours()
        .get(1)
        .copied();
    let d = mission::geo::haversine_m(n.unwrap().report.geo, fleet.boats()[1].truth().geo);
    assert!((d - 5.0).abs() < 3.0, "{d}");

    // A bus that loses everything, then one too short to reach: silence.
    fleet.set_bus(BusConfig {
        loss: 1.0,
        ..BusConfig::default()
    });
    for _ in 0..300 {
        fleet.step();
    }
    let before = heard(&fleet, 1, 1).unwrap();
    assert!(fleet.time() - before >= 2.9, "nothing heard for 3 s");
    fleet.set_bus(BusConfig {
        range_m: Some(2.0),
        ..BusConfig::default()
    });
    for _ in 0..300 {
        fleet.step();
    }
    assert_eq!(heard(&fleet, 1, 1).unwrap(), before, "out of range");
    fleet.set_bus(BusConfig::default());
    for _ in 0..100 {
        fleet.step();
    }
    assert!(heard(&fleet, 1, 1).unwrap() > before, "in range again");
}
