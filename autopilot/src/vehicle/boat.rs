//! The survey boat as a MAVLink vehicle: [`VehicleBackend`] for the
//! [`Autopilot`], and the mission protocol's [`MissionServer`] embedded as the
//! vehicle's [`MissionEndpoint`].
//!
//! A host builds one with [`boat_vehicle`]: the parameter store must hold the
//! autopilot's groups and the vehicle's ([`param_defs`]).

use fleet_link::dialect::MavMessage;
use mission::geo::Geo;
use mission::item::{MissionPlan, MissionType};
use mission::protocol::{MissionEvent, MissionServer, ServerConfig};

use crate::autopilot::{Autopilot, AutopilotEvent, Mode};
use crate::failsafe::BatteryLevel;
use crate::model::VesselModel;
use crate::params::{ParamDef, ParamError, ParamStore};
use crate::sensors::FixType;

use super::backend::*;
use super::formation_wire::FormationMessage;
use super::identity::Identity;
use super::{modes, MissionEndpoint, MissionNote, Vehicle, VehicleEvent};
use fleet_link::{Origin, Outgoing, RawMessage};

/// The echosounder's working range (the seed's single-beam sounder, as the
/// simulator models it), m.
pub const ECHOSOUNDER_MIN_M: f64 = 0.3;
pub const ECHOSOUNDER_MAX_M: f64 = 100.0;
/// A GPS fix older than this no longer counts as healthy, s.
pub const GPS_STALE_S: f64 = 2.0;
/// An echosounder reading older than this is no reading (the sounder is
/// lost or silent): no depth is reported and its health bit drops, s.
pub const DEPTH_STALE_S: f64 = 2.0;
/// An IMU silent this long is lost (the LLI board unplugged or hung): the
/// gyro, accelerometer, magnetometer and AHRS health bits drop, s.
pub const IMU_STALE_S: f64 = 0.5;

/// Every parameter group of a boat: the autopilot's and the vehicle's.
pub fn param_defs() -> Vec<&'static [ParamDef]> {
    let mut g = Autopilot::param_defs();
    g.extend(super::PARAM_GROUPS);
    g
}

/// A boat's vehicle: the autopilot behind the MAVLink services, with the
/// mission server embedded (holding `plans`, e.g. reloaded from the state
/// directory). The system id is `SYSID_THISMAV` of `params`.
pub fn boat_vehicle(
    params: ParamStore,
    plans: Vec<(MissionType, MissionPlan)>,
    now: f64,
) -> Vehicle<Autopilot> {
    boat_vehicle_with(&VesselModel::aauship(), params, plans, now)
}

/// [`boat_vehicle`] for the hull `model` (which should have passed
/// [`VesselModel::validate`]) instead of the seed's AAUSHIP.
pub fn boat_vehicle_with(
    model: &VesselModel,
    params: ParamStore,
    plans: Vec<(MissionType, MissionPlan)>,
    now: f64,
) -> Vehicle<Autopilot> {
    let sysid = params.get("SYSID_THISMAV") as u8;
    let identity = Identity::survey_boat(sysid);
    let mut autopilot = Autopilot::with_model(params, model);
    let mut server =
        MissionServer::new(ServerConfig::new(identity.system_id, identity.component_id));
    for (t, plan) in plans {
        match t {
            MissionType::Mission => autopilot.set_mission(plan.clone()),
            MissionType::Fence => autopilot.set_fence(plan.clone()),
            MissionType::Rally => {}
        }
        server.restore(t, plan);
    }
    let mut v = Vehicle::new(identity, autopilot, now);
    v.set_mission_endpoint(Box::new(server));
    v
}

/// Autopilot refusals are pre-arm or mode-need failures: MAV_RESULT_FAILED,
/// as ArduPilot answers them.
fn refusal(r: crate::autopilot::Refusal) -> Refusal {
    Refusal::failed(r.reason)
}

impl VehicleBackend for Autopilot {
    fn snapshot(&self, now: f64) -> VehicleSnapshot {
        let mode = self.mode();
        let mut s = VehicleSnapshot::empty(mode.number());
        let e = self.nav().estimate();
        let h = self.nav().health();
        s.armed = self.armed();
        s.failsafe = self.failsafe().active();
        s.underway = s.armed && mode != Mode::Hold;
        s.attitude = Some(Attitude {
            roll: e.phi,
            pitch: e.theta,
            yaw: e.psi,
            roll_rate: e.p,
            pitch_rate: e.q,
            yaw_rate: e.r,
        });
        let position_ok = self.nav_state().is_some();
        if let (true, Some(geo)) = (position_ok, e.geo) {
            s.position = Some(PositionEstimate {
                geo,
                vel_ned: [e.vel_n, e.vel_e, 0.0],
            });
        }
        s.gps = self.latest_gps();
        s.battery = self.latest_battery();
        let depth = self.latest_depth();
        let depth_stale = depth.is_some_and(|d| now - d.t > DEPTH_STALE_S);
        s.depth = depth.filter(|_| !depth_stale).map(|sample| DepthReading {
            sample,
            min_m: ECHOSOUNDER_MIN_M,
            max_m: ECHOSOUNDER_MAX_M,
        });
        s.home = self.home();
        let n = self.nav_controller();
        if n.active {
            s.nav = Some(NavOutput {
                xtrack_m: n.xtrack_m,
                wp_dist_m: n.wp_dist_m,
                nav_bearing_deg: n.desired_heading.to_degrees().rem_euclid(360.0),
                target_bearing_deg: n.target_bearing.to_degrees().rem_euclid(360.0),
                speed_error_m_s: n.desired_speed - e.sog,
            });
        }
        let count = self.mission().len().min(u16::MAX as usize) as u16;
        s.mission = MissionStatus {
            current: self.mission_current(),
            count,
            state: mission_run_state(self),
            ..MissionStatus::default()
        };
        let gps_healthy = s
            .gps
            .is_some_and(|g| g.fix >= FixType::Fix3d && now - g.t <= GPS_STALE_S);
        let batt_low = f64::from(self.params().get("BATT_LOW_VOLT"));
        let levels = self.failsafe().battery_levels();
        s.battery_levels = levels;
        let prearm_ok = h.attitude_ok && (!mode.needs_position() || position_ok);
        let imu_fresh = self.last_imu().is_some_and(|t| now - t <= IMU_STALE_S);
        s.health = Health {
            gyro: Subsystem::fitted(h.attitude_ok && imu_fresh),
            accel: Subsystem::fitted(h.attitude_ok && imu_fresh),
            mag: Subsystem::fitted(h.heading_ok && imu_fresh),
            gps: Subsystem {
                present: true,
                enabled: true,
                healthy: gps_healthy,
            },
            ahrs: Subsystem::fitted(
                h.attitude_ok && imu_fresh && h.initialised && !self.failsafe().ekf_failsafe(),
            ),
            battery: match &s.battery {
                Some(b) => Subsystem::fitted(b.banks.iter().zip(levels).all(|(b, l)| {
                    l == BatteryLevel::Ok && !crate::failsafe::battery::below(b, batt_low)
                })),
                None => Subsystem::ABSENT,
            },
            depth: match &s.depth {
                Some(d) => Subsystem::fitted(d.sample.depth_m.is_some()),
                // Heard once, silent since: fitted and failing.
                None if depth_stale => Subsystem::fitted(false),
                None => Subsystem::ABSENT,
            },
            motors: Subsystem {
                present: true,
                enabled: s.armed,
                healthy: true,
            },
            prearm: Subsystem::fitted(prearm_ok),
            fence: FenceHealth::default(),
        };
        let fs = self.failsafe();
        let fence = fs.settings.fence;
        let watch = fs.fence_watch();
        let present = fs.fence_present() != 0;
        s.health.fence = FenceHealth {
            present,
            enabled: present && fence.enabled && fence.action != crate::failsafe::FsAction::Nothing,
            breached: watch.breaches() != 0,
        };
        s.fence = fence.enabled.then(|| FenceReport {
            breached: watch.breaches() != 0,
            breach_count: watch.count(),
            boundary: watch.breaches() != 0,
            breach_age_s: watch.breach_time().map(|t| (now - t).max(0.0)),
        });
        s.ekf = Some(EkfReport {
            velocity_ratio: h.vel_test_ratio,
            pos_horiz_ratio: h.pos_test_ratio,
            pos_vert_ratio: 0.0,
            compass_ratio: h.hdg_test_ratio,
            attitude_ok: h.attitude_ok,
            velocity_ok: h.velocity_ok,
            pos_horiz_ok: h.position_usable,
        });
        let cmd = self.last_command();
        let mains = (cmd.pwm[crate::sensors::thruster::MAIN_STARBOARD]
            + cmd.pwm[crate::sensors::thruster::MAIN_PORT])
            / 2.0;
        s.throttle_pct =
            (mains / crate::sensors::ActuatorCommand::PWM_MAX * 100.0).clamp(0.0, 100.0);
        s
    }

    fn arm(&mut self, now: f64, force: bool) -> Result<(), Refusal> {
        Autopilot::arm(self, now, force).map_err(refusal)
    }

    fn disarm(&mut self, now: f64, force: bool) -> Result<(), Refusal> {
        Autopilot::disarm(self, now, force).map_err(refusal)
    }

    fn set_mode(&mut self, now: f64, custom_mode: u32) -> Result<(), Refusal> {
        match Mode::from_number(custom_mode) {
            Some(m) => Autopilot::set_mode(self, now, m).map_err(refusal),
            None => Err(Refusal::failed(format!(
                "{} is not available on this boat",
                modes::name(custom_mode).unwrap_or("this mode")
            ))),
        }
    }

    fn start_mission(&mut self, now: f64, first: Option<u16>) -> Result<(), Refusal> {
        match first {
            Some(f) => {
                Autopilot::set_mission_current(self, f).map_err(refusal)?;
                Autopilot::set_mode(self, now, Mode::Auto).map_err(refusal)
            }
            None => Autopilot::start_mission(self, now).map_err(refusal),
        }
    }

    fn set_mission_current(&mut self, _now: f64, seq: u16) -> Result<(), Refusal> {
        Autopilot::set_mission_current(self, seq).map_err(refusal)
    }

    fn set_speed(&mut self, _now: f64, speed_m_s: f64) -> Result<(), Refusal> {
        Autopilot::set_speed(self, speed_m_s).map_err(|r| Refusal::denied(r.reason))
    }

    fn set_home(&mut self, _now: f64, home: Option<Geo>) -> Result<(), Refusal> {
        let g = match home {
            Some(g) => g,
            None => match (self.nav_state(), self.nav().estimate().geo) {
                (Some(_), Some(g)) => g,
                _ => return Err(Refusal::failed("position estimate not usable")),
            },
        };
        Autopilot::set_home(self, g);
        Ok(())
    }

    fn guided_goto(
        &mut self,
        now: f64,
        target: Geo,
        speed_m_s: Option<f64>,
    ) -> Result<(), Refusal> {
        if let Some(v) = speed_m_s {
            Autopilot::set_speed(self, v).map_err(|r| Refusal::denied(r.reason))?;
        }
        Autopilot::guided_goto(self, now, target).map_err(refusal)
    }

    fn params(&self) -> &ParamStore {
        Autopilot::params(self)
    }

    fn set_param(&mut self, _now: f64, name: &str, value: f32) -> Result<f32, ParamError> {
        Autopilot::set_param(self, name, value)
    }

    fn heard_peer(&mut self, now: f64, report: &crate::formation::PeerReport) {
        Autopilot::handle_peer(self, now, report);
    }

    fn heard_heartbeat(&mut self, now: f64, system_id: u8) {
        Autopilot::handle_heartbeat(self, now, system_id);
    }

    /// The coordinator's formation messages: this boat's slot (and the
    /// others', for the field's shape term) and the virtual leader.
    fn heard_message(&mut self, now: f64, from: fleet_link::Addr, to_me: bool, msg: &MavMessage) {
        match super::formation_wire::decode(msg) {
            Some(FormationMessage::Slot(a)) => self.handle_slot_assignment(a, to_me),
            Some(FormationMessage::Leader(s)) => self.handle_leader_state(now, from.system_id, &s),
            Some(FormationMessage::Status(_)) | None => {}
        }
    }

    fn formation_status(&self, now: f64) -> Option<crate::formation::FormationStatus> {
        // Only a boat holding a coordinator's slot reports (plain FOLLOW
        // of FOLL_SYSID has nobody waiting on it).
        self.formation().assignment()?;
        Autopilot::formation_status(self, now)
    }

    fn poll_event(&mut self) -> Option<BackendEvent> {
        loop {
            match Autopilot::poll_event(self)? {
                AutopilotEvent::Text { severity, text } => {
                    return Some(BackendEvent::StatusText { severity, text })
                }
                AutopilotEvent::MissionItemReached(seq) => {
                    return Some(BackendEvent::MissionItemReached { seq })
                }
                AutopilotEvent::FenceBreached => {
                    return Some(BackendEvent::SendNow(super::telemetry::id::FENCE_STATUS))
                }
                AutopilotEvent::Sounding => {
                    return Some(BackendEvent::SendNow(super::telemetry::id::WATER_DEPTH))
                }
                // Told by the autopilot's own text ("Mission complete"), or
                // carried by HEARTBEAT and MISSION_CURRENT.
                AutopilotEvent::MissionFinished
                | AutopilotEvent::ModeChanged(_)
                | AutopilotEvent::MissionCurrent(_) => {}
            }
        }
    }
}

impl MissionHost for Autopilot {
    fn set_mission(&mut self, plan: MissionPlan) {
        Autopilot::set_mission(self, plan);
    }

    fn set_fence(&mut self, plan: MissionPlan) {
        Autopilot::set_fence(self, plan);
    }

    /// A mission whose waypoints or legs leave the enabled fence, or come
    /// within FENCE_MARGIN of it, is refused with MAV_MISSION_INVALID and
    /// the place named: each item is valid in itself (INVALID_PARAM5_X or
    /// 6_Y would say its latitude or longitude is out of range, and a leg
    /// is two items), DENIED means this sender is not listened to, and
    /// ERROR says nothing. INVALID ("one of the parameters has an invalid
    /// value") is what QGC and MAVSDK show as the plan being wrong, and the
    /// STATUSTEXT says where. A fence is never refused for the mission.
    fn check_plan(
        &self,
        mission_type: MissionType,
        plan: &MissionPlan,
    ) -> Result<(), mission::protocol::server::PlanRefusal> {
        if mission_type != MissionType::Mission {
            return Ok(());
        }
        match self.mission_leaves_fence(plan) {
            Some(l) => Err(mission::protocol::server::PlanRefusal {
                result: fleet_link::dialect::MavMissionResult::MAV_MISSION_INVALID,
                reason: format!("Mission refused: {l}"),
            }),
            None => Ok(()),
        }
    }

    fn set_mission_current(&mut self, seq: u16) -> Result<(), String> {
        Autopilot::set_mission_current(self, seq).map_err(|r| r.reason)
    }

    fn mission_current(&self) -> u16 {
        Autopilot::mission_current(self)
    }

    fn mission_run_state(&self) -> MissionRunState {
        mission_run_state(self)
    }

    fn in_auto(&self) -> bool {
        self.mode() == Mode::Auto
    }
}

/// The mission server over any [`MissionHost`]: the boat's autopilot, or
/// the coordinator's fleet.
impl<B: MissionHost> MissionEndpoint<B> for MissionServer {
    fn handle(&mut self, now: f64, from: Origin, msg: &MavMessage, backend: &B) -> bool {
        MissionServer::handle_checked(self, now, from, msg, &|t, plan| backend.check_plan(t, plan))
    }

    fn handle_raw(&mut self, now: f64, from: Origin, msg: &RawMessage) -> bool {
        MissionServer::handle_raw(self, now, from, msg)
    }

    fn poll_transmit(&mut self, now: f64) -> Option<Outgoing> {
        MissionServer::poll_transmit(self, now)
    }

    fn save_failed(&mut self, mission_type: MissionType) -> bool {
        MissionServer::save_failed(self, mission_type)
    }

    fn handle_timeout(&mut self, now: f64) {
        if self.poll_timeout().is_some_and(|t| now >= t) {
            MissionServer::handle_timeout(self, now);
        }
    }

    fn poll_timeout(&self) -> Option<f64> {
        MissionServer::poll_timeout(self)
    }

    fn sync(&mut self, now: f64, ap: &mut B, notes: &mut Vec<MissionNote>) {
        while let Some(e) = self.poll_event() {
            match e {
                MissionEvent::PlanAccepted {
                    mission_type, plan, ..
                } => {
                    match mission_type {
                        MissionType::Mission => ap.set_mission(plan.clone()),
                        MissionType::Fence => ap.set_fence(plan.clone()),
                        MissionType::Rally => {}
                    }
                    notes.push(MissionNote::Text(
                        Severity::Info,
                        format!("{} received: {} items", mission_type.name(), plan.len()),
                    ));
                    notes.push(MissionNote::Event(VehicleEvent::MissionChanged {
                        mission_type,
                        plan,
                    }));
                }
                MissionEvent::Cleared { mission_type } => {
                    match mission_type {
                        MissionType::Mission => ap.set_mission(MissionPlan::default()),
                        MissionType::Fence => ap.set_fence(MissionPlan::default()),
                        MissionType::Rally => {}
                    }
                    notes.push(MissionNote::Event(VehicleEvent::MissionChanged {
                        mission_type,
                        plan: MissionPlan::default(),
                    }));
                }
                MissionEvent::Reverted { mission_type, plan } => {
                    match mission_type {
                        MissionType::Mission => ap.set_mission(plan),
                        MissionType::Fence => ap.set_fence(plan),
                        MissionType::Rally => {}
                    }
                    notes.push(MissionNote::Text(
                        Severity::Error,
                        format!("{} not saved: previous plan kept", mission_type.name()),
                    ));
                }
                MissionEvent::SetCurrent(seq) => {
                    if let Err(r) = ap.set_mission_current(seq) {
                        notes.push(MissionNote::Text(Severity::Warning, r));
                    }
                }
                MissionEvent::SetCurrentRejected { seq, count } => notes.push(MissionNote::Text(
                    Severity::Warning,
                    format!("Mission has no item {seq} (it has {count})"),
                )),
                MissionEvent::UploadStarted { .. } => {}
                MissionEvent::PlanRefused { reason, .. } => {
                    notes.push(MissionNote::Text(Severity::Warning, reason))
                }
                MissionEvent::UploadFailed {
                    mission_type,
                    failure,
                } => notes.push(MissionNote::Text(
                    Severity::Warning,
                    format!("{} upload failed: {failure:?}", mission_type.name()),
                )),
            }
        }
        self.report_current(ap.mission_current());
        let state = super::telemetry::mission_state(ap.mission_run_state());
        self.set_execution_state(state, u8::from(ap.in_auto()));
        let _ = now;
    }

    fn mission_current(&self) -> Option<MavMessage> {
        Some(self.mission_current_msg())
    }
}

/// Where the boat is in its mission, as MISSION_CURRENT reports it. MAVSDK
/// calls a mission finished only on `MISSION_STATE_COMPLETE`, not on the last
/// MISSION_ITEM_REACHED, so a finished plan must say so.
fn mission_run_state(ap: &Autopilot) -> MissionRunState {
    if ap.mission().is_empty() {
        MissionRunState::NoMission
    } else if ap.mission_finished() {
        MissionRunState::Complete
    } else if ap.mode() == Mode::Auto {
        MissionRunState::Active
    } else {
        MissionRunState::NotStarted
    }
}

#[cfg(test)]
mod tests {
    use fleet_link::dialect::*;
    use fleet_link::Origin;
    use nalgebra::Vector3;

    use super::*;
    use crate::params::encode_param_id;
    use crate::sensors::{GpsFix, ImuSample, Measurement};

    const GCS: Origin = Origin::local(255, 190);

    /// A boat at rest in the harbour: IMU at 50 Hz, GPS at 5 Hz.
    fn measurements(t0: f64, t1: f64) -> Vec<Measurement> {
        let mut out = Vec::new();
        let mut k = (t0 * 50.0).round() as i64;
        loop {
            let t = k as f64 / 50.0;
            if t >= t1 {
                break;
            }
            out.push(Measurement::Imu(ImuSample {
                t,
                accel: Vector3::new(0.0, 0.0, -9.82),
                gyro: Vector3::zeros(),
                mag: Vector3::new(0.17, 0.0, 0.47),
            }));
            if k % 10 == 0 {
                out.push(Measurement::Gps(GpsFix {
                    t,
                    fix: FixType::Fix3d,
                    lat_deg: 57.05,
                    lon_deg: 9.92,
                    alt_m: 40.0,
                    sog: 0.0,
                    cog: 0.0,
                    satellites: 11,
                    hdop: 0.9,
                    h_acc: 1.2,
                    v_acc: 2.5,
                    speed_acc: 0.1,
                }));
            }
            k += 1;
        }
        out
    }

    struct Run {
        v: Vehicle<Autopilot>,
        t: f64,
        sent: Vec<Outgoing>,
        events: Vec<VehicleEvent>,
    }

    impl Run {
        fn new() -> Self {
            let mut params = ParamStore::new(param_defs());
            params.set("SYSID_THISMAV", 3.0).unwrap();
            Self {
                v: boat_vehicle(params, Vec::new(), 0.0),
                t: 0.0,
                sent: Vec::new(),
                events: Vec::new(),
            }
        }

        fn drain(&mut self) {
            while let Some(e) = self.v.poll_event() {
                self.events.push(e);
            }
            while let Some(o) = self.v.poll_transmit(self.t) {
                self.sent.push(o);
            }
        }

        /// Sails (at rest) until `t1`, stepping the autopilot at 20 Hz.
        fn run_until(&mut self, t1: f64) {
            for m in measurements(self.t, t1) {
                if m.t() >= self.t + 0.05 {
                    self.t = m.t();
                    self.v.backend_mut().step(self.t);
                    self.drain();
                }
                self.v.backend_mut().handle_measurement(&m);
            }
            self.t = t1;
            self.drain();
        }

        fn send(&mut self, msg: MavMessage) {
            self.v.handle(self.t, GCS, &msg);
            self.drain();
        }

        fn last_ack(&self) -> MavResult {
            self.sent
                .iter()
                .rev()
                .find_map(|o| match o.msg.typed()? {
                    MavMessage::COMMAND_ACK(a) => Some(a.result),
                    _ => None,
                })
                .expect("no ACK")
        }

        fn texts(&self) -> Vec<String> {
            self.sent
                .iter()
                .filter_map(|o| match o.msg.typed()? {
                    MavMessage::STATUSTEXT(s) => Some(s.text.to_str().unwrap_or("").to_string()),
                    _ => None,
                })
                .collect()
        }
    }

    fn long(command: MavCmd, p1: f32, p2: f32) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p1,
            param2: p2,
            command,
            target_system: 3,
            target_component: 1,
            ..COMMAND_LONG_DATA::DEFAULT
        })
    }

    #[test]
    fn an_echosounder_gone_silent_is_no_reading_and_fails_its_health_bit() {
        use crate::sensors::{DepthSample, Measurement};
        let mut ap = Autopilot::new(Autopilot::default_params());
        assert_eq!(
            VehicleBackend::snapshot(&ap, 0.0).health.depth,
            Subsystem::ABSENT
        );
        ap.handle_measurement(&Measurement::Depth(DepthSample {
            t: 10.0,
            depth_m: Some(5.0),
        }));
        let fresh = VehicleBackend::snapshot(&ap, 11.0);
        assert_eq!(fresh.depth.map(|d| d.sample.depth_m), Some(Some(5.0)));
        assert_eq!(fresh.health.depth, Subsystem::fitted(true));
        let stale = VehicleBackend::snapshot(&ap, 10.0 + DEPTH_STALE_S + 0.1);
        assert!(
            stale.depth.is_none(),
            "an old depth is not reported as current"
        );
        assert_eq!(stale.health.depth, Subsystem::fitted(false));
    }

    #[test]
    fn an_imu_gone_silent_fails_the_inertial_and_ahrs_health_bits() {
        let mut r = Run::new();
        r.run_until(30.0);
        let ap = r.v.backend();
        let fresh = VehicleBackend::snapshot(ap, 30.0);
        for (name, bit) in [
            ("gyro", fresh.health.gyro),
            ("accel", fresh.health.accel),
            ("mag", fresh.health.mag),
            ("ahrs", fresh.health.ahrs),
        ] {
            assert_eq!(bit, Subsystem::fitted(true), "{name} with the IMU fresh");
        }
        let last = ap.last_imu().expect("IMU samples came");
        // The LLI board unplugged: no sample for longer than IMU_STALE_S.
        let silent = VehicleBackend::snapshot(ap, last + IMU_STALE_S + 0.05);
        for (name, bit) in [
            ("gyro", silent.health.gyro),
            ("accel", silent.health.accel),
            ("mag", silent.health.mag),
            ("ahrs", silent.health.ahrs),
        ] {
            assert_eq!(bit, Subsystem::fitted(false), "{name} with the IMU silent");
        }
    }

    #[test]
    fn identity_comes_from_sysid_thismav_and_prearm_refusal_is_told_once() {
        let mut r = Run::new();
        r.drain();
        assert_eq!(r.v.identity().system_id, 3);
        assert!(r.sent.iter().any(|o| matches!(o.msg.typed(), Some(MavMessage::HEARTBEAT(h)) if h.mavtype == MavType::MAV_TYPE_SURFACE_BOAT)));
        r.sent.clear();
        r.send(long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
        assert_eq!(r.last_ack(), MavResult::MAV_RESULT_FAILED);
        let prearm: Vec<_> = r
            .texts()
            .into_iter()
            .filter(|t| t.starts_with("PreArm"))
            .collect();
        assert_eq!(prearm.len(), 1, "{prearm:?}");
        r.send(long(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, modes::DOCK as f32));
        assert_eq!(r.last_ack(), MavResult::MAV_RESULT_FAILED);
        assert!(r
            .texts()
            .iter()
            .any(|t| t.contains("DOCK is not available")));
    }

    #[test]
    fn a_boat_at_rest_reports_position_home_and_healthy_gps_then_arms_and_changes_modes() {
        let mut r = Run::new();
        r.run_until(20.0);
        let st = r
            .sent
            .iter()
            .rev()
            .find_map(|o| match o.msg.typed()? {
                MavMessage::SYS_STATUS(s) => Some(s.clone()),
                _ => None,
            })
            .unwrap();
        let gps = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS;
        assert!(st.onboard_control_sensors_health.contains(gps));
        assert!(st
            .onboard_control_sensors_health
            .contains(MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK));
        let pos = r
            .sent
            .iter()
            .rev()
            .find_map(|o| match o.msg.typed()? {
                MavMessage::GLOBAL_POSITION_INT(p) => Some(p.clone()),
                _ => None,
            })
            .unwrap();
        assert!((pos.lat - 570_500_000).abs() < 50, "{}", pos.lat);
        assert!((pos.lon - 99_200_000).abs() < 50, "{}", pos.lon);
        assert!(r
            .sent
            .iter()
            .any(|o| matches!(o.msg.typed(), Some(MavMessage::HOME_POSITION(_)))));

        r.send(long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
        assert_eq!(r.last_ack(), MavResult::MAV_RESULT_ACCEPTED);
        for m in Mode::ALL {
            if m == Mode::Auto || m == Mode::Follow {
                continue; // need a mission and FOLL_ENABLE: below
            }
            r.send(long(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, m.number() as f32));
            assert_eq!(r.last_ack(), MavResult::MAV_RESULT_ACCEPTED, "{m}");
            assert_eq!(r.v.backend().mode(), m);
        }
        r.send(long(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, modes::AUTO as f32));
        assert_eq!(r.last_ack(), MavResult::MAV_RESULT_FAILED);
    }

    #[test]
    fn a_mission_uploaded_through_the_vehicle_reaches_the_autopilot() {
        let mut r = Run::new();
        r.run_until(10.0);
        r.sent.clear();
        r.send(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: 2,
            target_system: 3,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }));
        for seq in 0..2u16 {
            assert!(
                r.sent.iter().any(|o| matches!(o.msg.typed(), Some(MavMessage::MISSION_REQUEST_INT(q)) if q.seq == seq)
                    && o.to == Some(GCS)),
                "no request for {seq}"
            );
            r.send(waypoint_item(
                seq,
                570_500_000 + 2000 * i32::from(seq),
                99_200_000 + 3000,
            ));
        }
        assert!(r.sent.iter().any(|o| matches!(o.msg.typed(), Some(MavMessage::MISSION_ACK(a)) if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED)));
        assert!(r.events.iter().any(|e| matches!(e,
            VehicleEvent::MissionChanged { mission_type: MissionType::Mission, plan } if plan.len() == 2)));
        assert_eq!(r.v.backend().mission().len(), 2);
        r.send(long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
        r.send(long(MavCmd::MAV_CMD_MISSION_START, 0.0, 0.0));
        assert_eq!(r.last_ack(), MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(r.v.backend().mode(), Mode::Auto);
        r.sent.clear();
        r.run_until(12.0);
        assert!(r.sent.iter().any(|o| matches!(o.msg.typed(), Some(MavMessage::MISSION_CURRENT(m)) if m.total >= 1 && m.mission_state == MissionState::MISSION_STATE_ACTIVE)));
        // Parameters set through the vehicle reach the autopilot's store.
        r.send(MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: 1.5,
            target_system: 3,
            target_component: 1,
            param_id: encode_param_id("WP_SPEED").into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }));
        assert_eq!(r.v.backend().params().get("WP_SPEED"), 1.5);
        assert!(r.events.contains(&VehicleEvent::ParamsChanged));
    }

    fn position_of(north_m: f64, vx_cm_s: i16) -> MavMessage {
        MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            lat: 570_500_000 + (north_m / 111_320.0 * 1e7).round() as i32,
            lon: 99_200_000,
            vx: vx_cm_s,
            hdg: 0,
            ..GLOBAL_POSITION_INT_DATA::DEFAULT
        })
    }

    /// Mission item `seq` of an upload to boat 3: a waypoint at `x`, `y`
    /// (degE7), the first one current.
    fn waypoint_item(seq: u16, x: i32, y: i32) -> MavMessage {
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param4: f32::NAN,
            x,
            y,
            seq,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 3,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            current: u8::from(seq == 0),
            autocontinue: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            ..MISSION_ITEM_INT_DATA::DEFAULT
        })
    }

    fn param_set(name: &str, v: f32) -> MavMessage {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: v,
            target_system: 3,
            target_component: 1,
            param_id: encode_param_id(name).into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    }

    #[test]
    fn every_parameter_the_boat_declares_is_read_by_some_code() {
        let mut r = Run::new();
        r.run_until(5.0);
        let unread = r.v.backend().params().unread();
        assert!(
            unread.is_empty(),
            "declared, shown to users, read by nobody: {unread:?}"
        );
        // The GCS failsafe's parameters are declared, and read (above).
        for name in [
            "FS_ACTION",
            "FS_TIMEOUT",
            "FS_GCS_ENABLE",
            "FS_GCS_TIMEOUT",
            "SYSID_MYGCS",
        ] {
            assert!(r.v.backend().params().index_of(name).is_some(), "{name}");
        }
    }

    fn gcs_heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    /// Uploads a two-waypoint mission, 200 m north.
    fn upload_mission(r: &mut Run) {
        r.send(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: 2,
            target_system: 3,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }));
        for seq in 0..2u16 {
            r.send(waypoint_item(
                seq,
                570_500_000 + 18_000 * i32::from(seq),
                99_200_000,
            ));
        }
        assert_eq!(r.v.backend().mission().len(), 2);
    }

    /// Heartbeats from `gcs` every second until `t1`, the boat at rest.
    fn heartbeats_until(r: &mut Run, gcs: Origin, t1: f64) {
        while r.t < t1 {
            r.v.handle(r.t, gcs, &gcs_heartbeat());
            let t = (r.t + 1.0).min(t1);
            r.run_until(t);
        }
    }

    /// Steps until the mode leaves `mode` (or `t1`); the time it did.
    fn until_mode_leaves(r: &mut Run, mode: Mode, t1: f64) -> Option<f64> {
        while r.t < t1 {
            let t = r.t + 0.05;
            for m in measurements(r.t, t) {
                r.v.backend_mut().handle_measurement(&m);
            }
            r.t = t;
            r.v.backend_mut().step(t);
            r.drain();
            if r.v.backend().mode() != mode {
                return Some(r.t);
            }
        }
        None
    }

    fn armed_in_auto_hearing(gcs: Origin, params: &[(&str, f32)]) -> Run {
        let mut r = Run::new();
        for (name, v) in params {
            r.send(param_set(name, *v));
            assert_eq!(r.v.backend().params().get(name), *v, "{name}");
        }
        heartbeats_until(&mut r, gcs, 20.0);
        upload_mission(&mut r);
        r.send(long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
        r.send(long(MavCmd::MAV_CMD_MISSION_START, 0.0, 0.0));
        assert_eq!(r.v.backend().mode(), Mode::Auto);
        r.v.handle(r.t, gcs, &gcs_heartbeat());
        r.sent.clear();
        r
    }

    #[test]
    fn with_fs_gcs_enable_1_a_boat_in_auto_that_stops_hearing_its_gcs_holds() {
        let mut r = armed_in_auto_hearing(GCS, &[("FS_GCS_ENABLE", 1.0)]);
        let last = r.t;
        let t = until_mode_leaves(&mut r, Mode::Auto, last + 20.0).expect("sailed on");
        assert_eq!(r.v.backend().mode(), Mode::Hold);
        // FS_GCS_TIMEOUT 5 s, then FS_TIMEOUT 1.5 s, checked at 20 Hz.
        let after = t - last;
        assert!(after > 6.5 && after <= 6.5 + 0.051, "{after}");
        assert!(
            r.texts().iter().any(|t| t == "GCS Failsafe"),
            "{:?}",
            r.texts()
        );
        r.run_until(r.t + 1.5);
        let hb = r
            .sent
            .iter()
            .rev()
            .find_map(|o| match o.msg.typed()? {
                MavMessage::HEARTBEAT(h) => Some(h.clone()),
                _ => None,
            })
            .unwrap();
        assert_eq!(hb.system_status, MavState::MAV_STATE_CRITICAL);
        // The GCS comes back: cleared, and the boat stays in HOLD.
        r.v.handle(r.t, GCS, &gcs_heartbeat());
        r.run_until(r.t + 0.2);
        assert!(r.texts().iter().any(|t| t == "GCS Failsafe Cleared"));
        assert_eq!(r.v.backend().mode(), Mode::Hold);
    }

    #[test]
    fn fs_gcs_enable_0_sails_on_and_sysid_mygcs_picks_whose_heartbeats_count() {
        let mut r = armed_in_auto_hearing(GCS, &[]);
        let t1 = r.t + 15.0;
        assert_eq!(until_mode_leaves(&mut r, Mode::Auto, t1), None);
        // A coordinator (system 200, a boat type) made the GCS: the
        // ground station's heartbeats go on, the coordinator's stop.
        let coordinator = Origin::local(200, 1);
        let mut r = armed_in_auto_hearing(
            coordinator,
            &[
                ("FS_GCS_ENABLE", 1.0),
                ("SYSID_MYGCS", 200.0),
                ("FS_ACTION", 1.0),
            ],
        );
        let last = r.t;
        let mut t = None;
        while t.is_none() && r.t < last + 20.0 {
            r.v.handle(r.t, GCS, &gcs_heartbeat());
            let t1 = r.t + 1.0;
            t = until_mode_leaves(&mut r, Mode::Auto, t1);
        }
        let after = t.expect("sailed on") - last;
        assert!(after > 6.5 && after <= 6.6, "{after}");
        assert_eq!(r.v.backend().mode(), Mode::Rtl, "FS_ACTION 1");
    }

    #[test]
    fn follow_needs_foll_enable_then_follows_foll_sysid_at_the_separation_of_entry() {
        let leader = Origin::local(1, 1);
        let mut r = Run::new();
        r.run_until(20.0);
        r.send(long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
        r.send(long(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, modes::FOLLOW as f32));
        assert_eq!(r.last_ack(), MavResult::MAV_RESULT_FAILED);
        assert!(r.texts().iter().any(|t| t.contains("FOLL_ENABLE is 0")));
        r.send(param_set("FOLL_ENABLE", 1.0));
        r.send(param_set("FOLL_SYSID", 1.0));
        // Another boat, not the one FOLL_SYSID names, is heard first.
        r.v.handle(r.t, Origin::local(2, 1), &position_of(-40.0, 0));
        r.v.handle(r.t, leader, &position_of(20.0, 100));
        r.send(long(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, modes::FOLLOW as f32));
        assert_eq!(r.last_ack(), MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(r.v.backend().mode(), Mode::Follow);
        let t0 = r.t;
        for k in 1..=8 {
            let t = t0 + 0.25 * k as f64;
            r.v.handle(r.t, leader, &position_of(20.0 + (r.t - t0), 100));
            r.run_until(t);
        }
        let step = *r.v.backend().formation().last_step().expect("FOLLOW ran");
        assert_eq!(step.leader_system, 1);
        // FOLL_OFS_* all zero: the slot is where the boat was at entry,
        // 20 m behind, and it moves with the leader at 1 m/s north.
        let v = step.output.velocity;
        let nav = r.v.backend().nav_state().unwrap();
        assert!(
            (0.9..1.3).contains(&v.x) && v.y.abs() < 0.05,
            "{step:?} at {:?}",
            nav.pos
        );
        // The simulated boat lies still: it lags by what the leader moved.
        assert!(step.output.error.norm() < 2.5, "{}", step.output.error);
        assert!(r.v.backend().formation_status(r.t).is_some());
    }

    #[test]
    fn once_follow_target_is_heard_the_leaders_global_position_is_ignored() {
        let leader = Origin::local(1, 1);
        let mut r = Run::new();
        r.run_until(1.0);
        let ft = MavMessage::FOLLOW_TARGET(FOLLOW_TARGET_DATA {
            lat: 570_500_000 + 2695, // 30 m north
            lon: 99_200_000,
            est_capabilities: 1 | 2,
            vel: [0.5, 0.0, 0.0],
            ..FOLLOW_TARGET_DATA::DEFAULT
        });
        r.v.handle(r.t, leader, &ft);
        r.v.handle(r.t + 0.1, leader, &position_of(100.0, 0));
        let n = *r.v.backend().formation().neighbours().get(1).unwrap();
        assert_eq!(n.report.kind, crate::formation::ReportKind::FollowTarget);
        assert!((n.report.vel_ne[0] - 0.5).abs() < 1e-6);
        // Without its position bit a FOLLOW_TARGET is not a position.
        let blind = MavMessage::FOLLOW_TARGET(FOLLOW_TARGET_DATA {
            est_capabilities: 2,
            ..FOLLOW_TARGET_DATA::DEFAULT
        });
        r.v.handle(r.t, Origin::local(9, 1), &blind);
        assert!(r.v.backend().formation().neighbours().get(9).is_none());
    }
}
