//! Our client and the vehicle's mission server over a real TCP socket with
//! real time: what `mission upload/download` do against `sitl run`.

#[path = "support/vehicle.rs"]
mod vehicle;

use mission::geo::Geo;
use mission::item::{MissionItem, MissionPlan, MissionType};
use mission::protocol::ClientEvent;

fn plan(n: usize) -> MissionPlan {
    let home = MissionItem {
        frame: 0,
        param4: 0.0,
        ..MissionItem::waypoint(0, Geo::new(57.048, 9.918, 0.0))
    };
    let mut items = vec![home];
    items.extend((1..n).map(|i| {
        MissionItem::waypoint(
            0,
            Geo::new(
                57.048 + (i / 25) as f64 * 1e-4,
                9.918 + (i % 25) as f64 * 1e-4,
                0.0,
            ),
        )
    }));
    let mut p = MissionPlan::new(items);
    p.renumber();
    p
}

#[test]
fn a_500_item_mission_round_trips_over_tcp() {
    let v = vehicle::Vehicle::spawn();
    let mut link = v.connect();
    let boat = link.wait_vehicle(None, 5.0).expect("heartbeat");
    assert_eq!(boat, fleet_link::Addr::new(1, 1));

    let p = plan(500);
    let mut client = link.client(boat);
    client.upload(link.now(), MissionType::Mission, &p).unwrap();
    let mut last = None;
    link.drive(&mut client, |e| last = Some(e.clone())).unwrap();
    assert!(
        matches!(last, Some(ClientEvent::Uploaded { .. })),
        "{last:?}"
    );

    let mut client = link.client(boat);
    client.download(link.now(), MissionType::Mission).unwrap();
    let mut back = None;
    link.drive(&mut client, |e| {
        if let ClientEvent::Downloaded { plan, .. } = e {
            back = Some(plan.clone());
        }
    })
    .unwrap();
    assert!(back.expect("downloaded").same_bits(&p));
    drop(link);
    let server = v.stop();
    assert!(server.plan(MissionType::Mission).same_bits(&p));
}
