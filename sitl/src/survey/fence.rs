//! The survey area as every boat's geofence, set as a ground station sets
//! it, and the breaches the boats report.
//!
//! [`FenceSetup`]: before the coordinator is armed, each boat gets the
//! area as its fence plan through the mission protocol (mission type 1:
//! [`mission::format::fence_from_area`], an inclusion polygon per outer
//! ring and an exclusion polygon per hole), then FENCE_TYPE 4 (the fence
//! plan's polygons only: the home circle of FENCE_RADIUS is not the area)
//! and FENCE_ENABLE 1 by PARAM_SET, each repeated every
//! [`RETRY_S`](super::job::RETRY_S) until its PARAM_VALUE echoes the value.
//! A boat that refuses the fence or a value stops the survey with its
//! reason. FENCE_ACTION is the boat's own (default 1: RTL, else HOLD).
//! A boat refuses a mission that comes within FENCE_MARGIN of its fence:
//! the survey is planned `--margin` (that FENCE_MARGIN by default) from the
//! shore and holes, and every plan is checked before anything sails as the
//! boat will check it ([`plan_refused`]).
//!
//! [`Breaches`]: what the boats' FENCE_STATUS tells the ground station: a
//! breach is `breach_count` going up (or `breach_status` going to 1); each
//! is logged as a warning with the boat's last reported position
//! (GLOBAL_POSITION_INT).

use std::collections::BTreeMap;

use fleet_link::dialect::{MavMessage, MavParamType, PARAM_SET_DATA};
use fleet_link::Addr;
use mission::geo::Geo;
use mission::item::{MissionPlan, MissionType};
use mission::protocol::client::{ClientEvent, MissionClient, TransferError};
use mission::protocol::Timing;

use super::coordinated::{Coordinated, GCS};
use super::job::RETRY_S;

/// The parameters set on every boat after its fence plan, in order.
pub const FENCE_PARAMS: &[(&str, f32)] = &[("FENCE_TYPE", 4.0), ("FENCE_ENABLE", 1.0)];

/// The boats' FENCE_MARGIN, m (its default: the job does not change it).
pub fn fence_margin_m() -> f64 {
    autopilot::failsafe::fence::PARAMS
        .iter()
        .find(|d| d.name == "FENCE_MARGIN")
        .map_or(0.0, |d| f64::from(d.default))
}

/// Where `mission` leaves the fence `fence_plan` or comes within the boats'
/// FENCE_MARGIN of it: the check a boat makes at upload
/// ([`autopilot::failsafe::Fence::mission_leaves`], in the frame a boat
/// takes, at the fence's first vertex). `None`: the boat accepts it.
pub fn plan_refused(fence_plan: &MissionPlan, mission: &MissionPlan) -> Option<String> {
    use autopilot::failsafe::fence::{Fence, FenceSettings, TYPE_POLYGON};
    let first = fence_plan.items.iter().find_map(|i| i.global_position())?;
    let frame = mission::geo::LocalFrame::new(first);
    let settings = FenceSettings {
        enabled: true,
        types: TYPE_POLYGON,
        action: autopilot::failsafe::FsAction::Rtl,
        radius_m: 300.0,
        margin_m: fence_margin_m(),
    };
    let fence = Fence::build(fence_plan, &frame, None, &settings);
    fence
        .mission_leaves(mission, &frame, settings.margin_m)
        .map(|l| l.to_string())
}

/// One boat's fence, being set.
struct BoatFence {
    client: MissionClient,
    uploading: bool,
    uploaded: bool,
    /// The next of [`FENCE_PARAMS`] to set (all set: its length).
    param: usize,
    next_t: f64,
}

/// Every boat's fence, being set.
pub struct FenceSetup {
    plan: MissionPlan,
    boats: BTreeMap<u8, BoatFence>,
}

impl FenceSetup {
    /// The fence `plan` (mission type 1) for each of `boats`.
    pub fn new(boats: &[u8], plan: MissionPlan) -> Self {
        let boats = boats
            .iter()
            .map(|&id| {
                (
                    id,
                    BoatFence {
                        client: MissionClient::new(GCS, Addr::new(id, 1), Timing::default()),
                        uploading: false,
                        uploaded: false,
                        param: 0,
                        next_t: 0.0,
                    },
                )
            })
            .collect();
        Self { plan, boats }
    }

    /// Every boat has its fence and FENCE_ENABLE 1.
    pub fn done(&self) -> bool {
        self.boats
            .values()
            .all(|b| b.uploaded && b.param == FENCE_PARAMS.len())
    }

    /// What a boat sent the ground station. `Err`: it refused the fence or
    /// a parameter's value.
    pub fn handle(&mut self, t: f64, from: Addr, msg: &MavMessage) -> Result<(), String> {
        let Some(b) = self.boats.get_mut(&from.system_id) else {
            return Ok(());
        };
        b.client.handle(t, from, msg);
        if let MavMessage::PARAM_VALUE(v) = msg {
            let Some(&(name, want)) = FENCE_PARAMS.get(b.param) else {
                return Ok(());
            };
            if !b.uploaded || v.param_id.to_str().ok() != Some(name) {
                return Ok(());
            }
            if v.param_value == want {
                tracing::info!(t, boat = from.system_id, "survey: {name} {want}");
                b.param += 1;
                b.next_t = t;
            } else {
                return Err(format!(
                    "boat {}: {name} {want} refused (it keeps {})",
                    from.system_id, v.param_value
                ));
            }
        }
        Ok(())
    }

    /// Sends what is due at `t`. `Err`: a boat refused the fence plan.
    pub fn step(&mut self, c: &mut Coordinated, t: f64) -> Result<(), String> {
        let ids: Vec<u8> = self.boats.keys().copied().collect();
        for id in ids {
            let b = self.boats.get_mut(&id).expect("listed");
            b.client.handle_timeout(t);
            while let Some(e) = b.client.poll_event() {
                match e {
                    ClientEvent::Uploaded { .. } => {
                        b.uploading = false;
                        b.uploaded = true;
                        b.next_t = t;
                        tracing::info!(
                            t,
                            boat = id,
                            "survey: the area is the boat's fence ({} vertices)",
                            self.plan.items.len()
                        );
                    }
                    ClientEvent::Failed {
                        error: TransferError::Rejected(r),
                        ..
                    } => return Err(format!("boat {id}: the fence refused ({r:?})")),
                    ClientEvent::Failed { error, .. } => {
                        tracing::warn!(boat = id, "fence upload failed: {error}; again");
                        b.uploading = false;
                        b.next_t = t + RETRY_S;
                    }
                    _ => {}
                }
            }
            let mut out = Vec::new();
            if !b.uploaded && !b.uploading && b.client.is_idle() && t >= b.next_t {
                b.client
                    .upload(t, MissionType::Fence, &self.plan)
                    .map_err(|e| format!("boat {id}: the fence cannot be sent: {e}"))?;
                b.uploading = true;
            }
            while let Some(m) = b.client.poll_transmit(t) {
                out.push(m);
            }
            if b.uploaded && t >= b.next_t {
                if let Some(&(name, value)) = FENCE_PARAMS.get(b.param) {
                    b.next_t = t + RETRY_S;
                    out.push(param_set(id, name, value));
                }
            }
            for m in out {
                c.send_from_gcs(id, &m);
            }
        }
        Ok(())
    }
}

fn param_set(target: u8, name: &str, value: f32) -> MavMessage {
    MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: value,
        target_system: target,
        target_component: 1,
        param_id: autopilot::params::encode_param_id(name).into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

/// One breach a boat reported.
#[derive(Debug, Clone, PartialEq)]
pub struct Breach {
    /// Fleet time it was heard, s.
    pub t: f64,
    pub boat: u8,
    /// The boat's last reported position then (its own estimate).
    pub position: Option<Geo>,
    /// The boat's breach count with it.
    pub count: u16,
}

#[derive(Debug, Clone, Default)]
struct BoatBreaches {
    count: u16,
    breached: bool,
    position: Option<Geo>,
}

/// The breaches the boats report in FENCE_STATUS.
#[derive(Debug, Clone, Default)]
pub struct Breaches {
    boats: BTreeMap<u8, BoatBreaches>,
    /// Every breach heard, in order.
    pub log: Vec<Breach>,
}

impl Breaches {
    /// What a boat sent the ground station at `t`.
    pub fn heard(&mut self, t: f64, from: Addr, msg: &MavMessage) {
        if from.component_id != 1 {
            return;
        }
        match msg {
            MavMessage::GLOBAL_POSITION_INT(g) if g.lat != 0 || g.lon != 0 => {
                self.boats.entry(from.system_id).or_default().position =
                    Some(Geo::from_e7(g.lat, g.lon, 0.0));
            }
            MavMessage::FENCE_STATUS(f) => {
                let b = self.boats.entry(from.system_id).or_default();
                let began = f.breach_status == 1 && !b.breached;
                let new = if f.breach_count > b.count {
                    f.breach_count - b.count
                } else {
                    u16::from(began)
                };
                b.breached = f.breach_status == 1;
                if new == 0 {
                    return;
                }
                b.count = b.count.saturating_add(new).max(f.breach_count);
                let at = b.position.map_or("no position yet".to_string(), |g| {
                    format!("{:.7}, {:.7}", g.lat_deg, g.lon_deg)
                });
                tracing::warn!(
                    "boat {} breached its fence at {t:.1} s of fleet time, at {at} (breach {} of the boat)",
                    from.system_id,
                    b.count
                );
                self.log.push(Breach {
                    t,
                    boat: from.system_id,
                    position: b.position,
                    count: b.count,
                });
            }
            _ => {}
        }
    }

    /// Boat `id`'s breaches so far.
    pub fn count(&self, id: u8) -> u32 {
        self.boats.get(&id).map_or(0, |b| u32::from(b.count))
    }

    /// All boats' breaches.
    pub fn total(&self) -> u32 {
        self.boats.values().map(|b| u32::from(b.count)).sum()
    }
}
