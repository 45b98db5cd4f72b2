//! A fleet stepped in-process: every boat speaks on its own endpoint with
//! its own system id, on one runtime and one simulation clock.

use std::net::{Ipv4Addr, SocketAddr};
use std::time::Duration;

use fleet_link::dialect::{MavMessage, MavModeFlag, MavState, MavType};
use fleet_link::FrameDecoder;
use mission::geo::Geo;
use mission::sounding::{read_soundings, Sounding};
use sitl::fleet::{Fleet, FleetConfig, PortPlan, SIM_DT};
use tokio::net::UdpSocket;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_boats_heartbeat_and_send_their_truth_to_the_gcs() {
    let gcs = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).await.unwrap();
    let dir = std::env::temp_dir().join(format!("fleet-run-{}", std::process::id()));
    let home = Geo {
        lat_deg: 57.05,
        lon_deg: 9.92,
        alt_m: 0.0,
    };
    let config = FleetConfig {
        ships: 3,
        home,
        heading_rad: 0.0,
        starts: Vec::new(),
        seed: 7,
        ports: PortPlan {
            first_sysid: 1,
            bind_ip: Ipv4Addr::LOCALHOST.into(),
            udp_out_ip: Ipv4Addr::LOCALHOST.into(),
            udp_out_base: None,
            gcs: Some(gcs.local_addr().unwrap()),
            udp_bind_base: 0,
            tcp_base: Some(0),
            extra_destinations: Vec::new(),
        },
        state_dir: dir.clone(),
        tlog_dir: Some(dir.join("tlog")),
        tlog_max_bytes: u64::MAX,
        sounding_dir: Some(dir.join("tlog")),
        seabed_origin: None,
        seabed: None,
        wake: None,
    };
    let mut fleet = Fleet::open(&config).await.unwrap();
    let sources: Vec<SocketAddr> = fleet
        .boats()
        .iter()
        .map(|b| b.endpoint().local_udp_addr().unwrap())
        .collect();
    // The ground station reads while the fleet steps (a burst of a few
    // hundred datagrams would overflow its socket's buffer).
    let reader = tokio::spawn(async move {
        let mut got = Vec::new();
        let mut buf = vec![0u8; 65536];
        while let Ok(Ok((n, from))) =
            tokio::time::timeout(Duration::from_millis(300), gcs.recv_from(&mut buf)).await
        {
            got.push((buf[..n].to_vec(), from));
        }
        got
    });
    // 2.5 s of sim time: heartbeats at t = 0.01, 1, 2 and GLOBAL_POSITION_INT
    // at 4 Hz, each followed by SIM_STATE.
    for _ in 0..250 {
        fleet.step();
        tokio::task::yield_now().await;
    }
    assert!((fleet.time() - 250.0 * SIM_DT).abs() < 1e-9);
    fleet.flush();
    let received = reader.await.unwrap();

    let mut heartbeats = [0usize; 3];
    let mut sim_states = [0usize; 3];
    let mut last_id = [u32::MAX; 3];
    for (bytes, from) in received {
        let i = sources
            .iter()
            .position(|s| *s == from)
            .expect("from a boat");
        let mut d = FrameDecoder::new();
        d.push(&bytes);
        let f = d.next_frame().expect("one frame").expect("valid");
        assert_eq!(usize::from(f.sender().system_id), i + 1);
        let previous = std::mem::replace(&mut last_id[i], f.message_id());
        match f.decode().unwrap() {
            MavMessage::HEARTBEAT(h) => {
                assert_eq!(h.mavtype, MavType::MAV_TYPE_SURFACE_BOAT);
                assert!(h
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED));
                assert!(!h
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
                assert_eq!(h.system_status, MavState::MAV_STATE_STANDBY);
                heartbeats[i] += 1;
            }
            MavMessage::SIM_STATE(s) => {
                // The truth at the instant of the estimate before it.
                assert_eq!(
                    previous, 33,
                    "boat {i}: SIM_STATE after GLOBAL_POSITION_INT"
                );
                // Boats start 5 m apart along the row, east of home.
                let east_m = (f64::from(s.lon_int) * 1e-7 - 9.92).to_radians()
                    * 6_378_137.0
                    * 57.05f64.to_radians().cos();
                assert!(
                    (east_m - 5.0 * i as f64).abs() < 0.5,
                    "boat {i}: {east_m} m east"
                );
                sim_states[i] += 1;
            }
            _ => {}
        }
    }
    assert_eq!(heartbeats, [3, 3, 3]);
    assert_eq!(sim_states, [11, 11, 11]);
    for sysid in 1..=3 {
        let tlog = dir.join("tlog").join(format!("sys{sysid:03}-0001.tlog"));
        let (records, bad) = fleet_link::tlog::read_tlog(&tlog).unwrap();
        assert_eq!(bad, 0);
        assert!(records.len() > 16, "{} records", records.len());
        assert!(dir.join(format!("sys{sysid:03}")).is_dir());
        // One WATER_DEPTH per echosounder ping (5 Hz), each one a line of
        // the sounding log beside the tlog, bit for bit.
        let sent: Vec<Sounding> = records
            .iter()
            .filter_map(|r| match r.frame.decode().ok()? {
                MavMessage::WATER_DEPTH(w) => Some(Sounding::from_water_depth(sysid, &w)),
                _ => None,
            })
            .collect();
        assert!(
            (12..=13).contains(&sent.len()),
            "{} soundings in 2.5 s",
            sent.len()
        );
        let log = read_soundings(&tlog.with_extension("soundings.csv")).unwrap();
        assert_eq!(log.bad_count, 0);
        assert_eq!(log.soundings, sent);
    }
    drop(fleet);
    std::fs::remove_dir_all(&dir).unwrap();
}
