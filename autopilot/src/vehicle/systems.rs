//! The other MAVLink systems this vehicle hears: ground stations, other
//! boats, a coordinator. Kept for the formation layer (it needs the other
//! boats' positions, [`peer_report`]) and for GCS-loss failsafes (the last
//! GCS heartbeat).

use std::collections::BTreeMap;

use fleet_link::dialect::{MavMessage, MavType};
use fleet_link::{Addr, Origin};
use mission::geo::Geo;

use crate::formation::{PeerReport, ReportKind};

/// FOLLOW_TARGET `est_capabilities` bits (MAVLink's, as ArduPilot reads them).
const FT_POS: u8 = 1;
const FT_VEL: u8 = 2;
const FT_ACCEL: u8 = 4;
const FT_ATT_RATES: u8 = 8;

/// Another system's position in `msg`, for the formation layer:
/// GLOBAL_POSITION_INT, or FOLLOW_TARGET with its position bit set (as
/// ArduPilot requires).
pub fn peer_report(from: Addr, msg: &MavMessage) -> Option<PeerReport> {
    match msg {
        MavMessage::GLOBAL_POSITION_INT(p) => Some(PeerReport {
            system_id: from.system_id,
            kind: ReportKind::GlobalPosition,
            geo: Geo::from_e7(p.lat, p.lon, f64::from(p.alt) / 1000.0),
            vel_ne: [f64::from(p.vx) / 100.0, f64::from(p.vy) / 100.0],
            heading: (p.hdg != u16::MAX).then(|| (f64::from(p.hdg) / 100.0).to_radians()),
            turn_rate: None,
            accel_ne: None,
        }),
        MavMessage::FOLLOW_TARGET(f) if f.est_capabilities & FT_POS != 0 => {
            let caps = f.est_capabilities;
            let vel_ne = if caps & FT_VEL != 0 {
                [f64::from(f.vel[0]), f64::from(f.vel[1])]
            } else {
                [0.0, 0.0]
            };
            let (heading, turn_rate) = if caps & FT_ATT_RATES != 0 {
                let [w, x, y, z] = f.attitude_q.map(f64::from);
                let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
                (Some(yaw), Some(f64::from(f.rates[2])))
            } else {
                (None, None)
            };
            Some(PeerReport {
                system_id: from.system_id,
                kind: ReportKind::FollowTarget,
                geo: Geo::from_e7(f.lat, f.lon, f64::from(f.alt)),
                vel_ne,
                heading,
                turn_rate,
                accel_ne: (caps & FT_ACCEL != 0)
                    .then(|| [f64::from(f.acc[0]), f64::from(f.acc[1])]),
            })
        }
        _ => None,
    }
}

impl SystemInfo {
    pub fn is_gcs(&self) -> bool {
        self.mav_type == MavType::MAV_TYPE_GCS as u8
    }
}

/// What was last heard from one system.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SystemInfo {
    /// Its address and the link it was last heard on.
    pub origin: Origin,
    /// MAV_TYPE as sent (a number the dialect may not define is kept).
    pub mav_type: u8,
    pub custom_mode: u32,
    /// Time of the last HEARTBEAT, s (vehicle clock).
    pub last_heartbeat: f64,
    /// Last GLOBAL_POSITION_INT: where, velocity NED (m/s), heading (rad), when.
    pub position: Option<HeardPosition>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeardPosition {
    pub geo: Geo,
    pub vel_ned: [f64; 3],
    /// Heading, rad from north; `None` when the sender did not know it.
    pub heading: Option<f64>,
    pub t: f64,
}

/// The table of heard systems, keyed by system id.
#[derive(Debug, Clone, Default)]
pub struct Systems {
    by_id: BTreeMap<u8, SystemInfo>,
}

impl Systems {
    /// Records `msg` from `from`; returns true when it was the first
    /// HEARTBEAT heard from a ground station.
    pub fn observe(&mut self, now: f64, from: Origin, msg: &MavMessage) -> bool {
        match msg {
            MavMessage::HEARTBEAT(h) => {
                self.observe_heartbeat(now, from, h.mavtype as u8, h.custom_mode)
            }
            MavMessage::GLOBAL_POSITION_INT(p) => {
                if let Some(e) = self.by_id.get_mut(&from.addr.system_id) {
                    e.position = Some(HeardPosition {
                        geo: Geo::from_e7(p.lat, p.lon, f64::from(p.alt) / 1000.0),
                        vel_ned: [
                            f64::from(p.vx) / 100.0,
                            f64::from(p.vy) / 100.0,
                            f64::from(p.vz) / 100.0,
                        ],
                        heading: (p.hdg != u16::MAX)
                            .then(|| (f64::from(p.hdg) / 100.0).to_radians()),
                        t: now,
                    });
                }
                false
            }
            _ => false,
        }
    }

    /// Records a HEARTBEAT given field by field (its type may be one the
    /// dialect does not define: the sender is known all the same). Returns
    /// true when it was the first heard from a ground station.
    pub fn observe_heartbeat(
        &mut self,
        now: f64,
        from: Origin,
        mav_type: u8,
        custom_mode: u32,
    ) -> bool {
        let new = !self.by_id.contains_key(&from.addr.system_id);
        let e = self.by_id.entry(from.addr.system_id).or_insert(SystemInfo {
            origin: from,
            mav_type,
            custom_mode,
            last_heartbeat: now,
            position: None,
        });
        e.origin = from;
        e.mav_type = mav_type;
        e.custom_mode = custom_mode;
        e.last_heartbeat = now;
        new && e.is_gcs()
    }

    pub fn get(&self, system_id: u8) -> Option<&SystemInfo> {
        self.by_id.get(&system_id)
    }

    pub fn iter(&self) -> impl Iterator<Item = &SystemInfo> {
        self.by_id.values()
    }

    /// Time of the last heartbeat from any ground station.
    pub fn last_gcs_heartbeat(&self) -> Option<f64> {
        self.by_id
            .values()
            .filter(|s| s.is_gcs())
            .map(|s| s.last_heartbeat)
            .max_by(f64::total_cmp)
    }
}
