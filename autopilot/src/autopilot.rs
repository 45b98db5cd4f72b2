//! One boat's autopilot behind one facade: navigation, modes, guidance,
//! control, mission execution and parameters, stepped on injected time.
//!
//! The caller (the MAVLink vehicle, `sitl`, a test) feeds measurements with
//! [`Autopilot::handle_measurement`], calls [`Autopilot::step`] at a fixed
//! rate (20 Hz is the seed's rate) and sends the returned command to the
//! propellers; commands from the GCS map onto the methods one to one, and
//! what the GCS should hear comes out of [`Autopilot::poll_event`].
//!
//! Safety rules kept here: disarmed, in HOLD, or in a mode that lost its
//! position (which falls back to HOLD), the propellers get zero; the
//! controllers restart from the boat's own state whenever they take over.

use std::collections::VecDeque;

use mission::geo::{Geo, LocalFrame};
use mission::item::MissionPlan;
use nalgebra::Vector2;

use crate::control::allocation::allocate;
use crate::control::plant::Plant;
use crate::control::{self, Controller};
use crate::exec::{ExecEvent, MissionExecutor};
use crate::failsafe::{self, BoatState, FailsafeSettings, Failsafes, FsAction};
use crate::formation::{
    self, Formation, FormationConfig, FormationStatus, PeerReport, SlotAssignment,
    VirtualLeaderState,
};
use crate::guidance::{self, Guidance, GuidanceConfig, NavState};
use crate::model::VesselModel;
use crate::modes::{self, auto::Auto, hold::Hold, manual::Manual};
use crate::modes::{Demand, EntryContext, ModeBehaviour, ModeContext, ModeSettings};
use crate::nav::ekf::VesselMatrices;
use crate::nav::{self, Navigator};
use crate::params::{ParamDef, ParamError, ParamStore};
use crate::sensors::{ActuatorCommand, BatterySample, DepthSample, GpsFix, Measurement};

pub use crate::modes::{Mode, Refusal};

/// Longest control step taken as one, s: after a longer gap (a stalled
/// caller) the controllers integrate at most this much.
const MAX_DT: f64 = 0.5;

/// `MAV_SEVERITY` of a text message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    Emergency = 0,
    Alert = 1,
    Critical = 2,
    Error = 3,
    Warning = 4,
    Notice = 5,
    Info = 6,
    Debug = 7,
}

/// What the autopilot tells the outside world.
#[derive(Debug, Clone, PartialEq)]
pub enum AutopilotEvent {
    MissionItemReached(u16),
    /// A fence breach began: FENCE_STATUS should go out now.
    FenceBreached,
    MissionCurrent(u16),
    MissionFinished,
    ModeChanged(Mode),
    /// An echosounder ping arrived: a sounding (WATER_DEPTH) goes out now,
    /// one per ping, so that the log of what the boat sent holds every one.
    Sounding,
    Text {
        severity: Severity,
        text: String,
    },
}

/// The figures of NAV_CONTROLLER_OUTPUT.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NavControllerState {
    /// Heading the controller steers to now (the reference model's), rad.
    pub desired_heading: f64,
    /// Heading guidance asks for, rad.
    pub guidance_heading: f64,
    /// Bearing to the current waypoint or point, rad.
    pub target_bearing: f64,
    /// Distance to it, m.
    pub wp_dist_m: f64,
    /// Cross-track error, m (positive to starboard of the line).
    pub xtrack_m: f64,
    /// Speed asked for, m/s.
    pub desired_speed: f64,
    /// True while guidance is steering (not stopped, not manual).
    pub active: bool,
}

/// One boat.
#[derive(Debug)]
pub struct Autopilot {
    params: ParamStore,
    settings: ModeSettings,
    nav: Navigator,
    plant: Plant,
    guidance: Guidance,
    control: Controller,
    executor: MissionExecutor,
    formation: Formation,
    failsafe: Failsafes,
    /// The active mode and its state.
    mode: Box<dyn ModeBehaviour>,
    manual: Manual,
    armed: bool,
    home: Option<Geo>,
    frame: Option<LocalFrame>,
    guided_speed: Option<f64>,
    last_step: Option<f64>,
    tracking: bool,
    last_cmd: ActuatorCommand,
    last_tau: [f64; 5],
    nav_ctl: NavControllerState,
    events: VecDeque<AutopilotEvent>,
    battery: Option<BatterySample>,
    depth: Option<DepthSample>,
    gps: Option<GpsFix>,
    /// Time of the last IMU sample taken.
    last_imu: Option<f64>,
    /// Texts the modes asked for on the last step.
    mode_texts: Vec<(Severity, String)>,
    /// The fence's walls near the boat on the last step (reused).
    walls: Vec<failsafe::fence::Wall>,
}

impl Autopilot {
    /// Every parameter group the autopilot reads, for building its store.
    pub fn param_defs() -> Vec<&'static [ParamDef]> {
        let mut g = vec![nav::PARAMS, guidance::PARAMS, control::PARAMS];
        g.extend(modes::PARAM_GROUPS);
        g.push(formation::PARAMS);
        g.push(failsafe::PARAMS);
        g.push(failsafe::battery::PARAMS);
        g.push(failsafe::ekf::PARAMS);
        g.push(failsafe::fence::PARAMS);
        g
    }

    /// A store with every parameter at its default.
    pub fn default_params() -> ParamStore {
        ParamStore::new(Self::param_defs())
    }

    /// A boat tuned by `params`, which must hold every group of
    /// [`Self::param_defs`] (a store missing one is a programming error and
    /// panics on first read). Starts disarmed in HOLD.
    /// An autopilot for the seed's AAUSHIP.
    pub fn new(params: ParamStore) -> Self {
        Self::with_model(params, &VesselModel::aauship())
    }

    /// An autopilot for the vessel `model`: the controllers' plant and the
    /// navigator's prediction both come from it. The model should have
    /// passed [`VesselModel::validate`].
    pub fn with_model(params: ParamStore, model: &VesselModel) -> Self {
        let plant = Plant::from_model(model);
        Self {
            settings: ModeSettings::from_params(&params),
            formation: Formation::new(FormationConfig::from_params(
                &params,
                plant.mass_kg / plant.surge_damping,
            )),
            failsafe: Failsafes::new(FailsafeSettings::from_params(&params)),
            nav: Navigator::with_model(&params, VesselMatrices::from_model(model)),
            plant,
            guidance: Guidance::new(GuidanceConfig::from_params(&params)),
            control: Controller::new(plant, &params),
            executor: MissionExecutor::default(),
            mode: Box::new(Hold),
            manual: Manual::default(),
            armed: false,
            home: None,
            frame: None,
            guided_speed: None,
            last_step: None,
            tracking: false,
            last_cmd: ActuatorCommand::default(),
            last_tau: [0.0; 5],
            nav_ctl: NavControllerState::default(),
            events: VecDeque::new(),
            battery: None,
            depth: None,
            gps: None,
            last_imu: None,
            mode_texts: Vec::new(),
            walls: Vec::new(),
            params,
        }
    }

    pub fn params(&self) -> &ParamStore {
        &self.params
    }

    /// Sets a parameter and applies it at once to guidance, control and the
    /// modes. Navigation parameters are read when the navigator starts: a
    /// change to one takes effect at the next start of the autopilot.
    pub fn set_param(&mut self, name: &str, v: f32) -> Result<f32, ParamError> {
        let v = self.params.set(name, v)?;
        self.settings = ModeSettings::from_params(&self.params);
        self.guidance.config = GuidanceConfig::from_params(&self.params);
        self.control.apply_params(&self.params);
        let p = &self.control.plant();
        self.formation.config =
            FormationConfig::from_params(&self.params, p.mass_kg / p.surge_damping);
        self.failsafe.settings = FailsafeSettings::from_params(&self.params);
        Ok(v)
    }

    pub fn handle_measurement(&mut self, m: &Measurement) {
        match m {
            Measurement::Battery(b) => self.battery = Some(*b),
            Measurement::Depth(d) => {
                self.depth = Some(*d);
                self.events.push_back(AutopilotEvent::Sounding);
            }
            Measurement::Gps(g) => self.gps = Some(*g),
            Measurement::Imu(s) => self.last_imu = Some(s.t),
        }
        self.nav.handle(m);
        if self.frame.is_none() {
            self.frame = self.nav.origin().map(LocalFrame::new);
        }
    }

    pub fn nav(&self) -> &Navigator {
        &self.nav
    }

    /// The navigation state for guidance, when the position is usable.
    pub fn nav_state(&self) -> Option<NavState> {
        let e = self.nav.estimate();
        (e.valid && self.nav.health().position_usable).then(|| NavState {
            t: e.t,
            pos: Vector2::new(e.ned.north, e.ned.east),
            psi: e.psi,
            u: e.u,
            v: e.v,
            r: e.r,
            current: Vector2::new(e.current_n, e.current_e),
        })
    }

    /// The boat's position in the local frame (north, east m), when usable.
    fn position(&self) -> Option<Vector2<f64>> {
        self.nav_state().map(|s| s.pos)
    }

    fn text(&mut self, severity: Severity, text: impl Into<String>) {
        self.events.push_back(AutopilotEvent::Text {
            severity,
            text: text.into(),
        });
    }

    fn to_local(&self, g: Geo) -> Option<Vector2<f64>> {
        self.frame.map(|f| {
            let n = f.to_ned(g);
            Vector2::new(n.north, n.east)
        })
    }

    /// One control step at time `now` (s). Returns the propeller command,
    /// all zero when disarmed or stopped.
    pub fn step(&mut self, now: f64) -> ActuatorCommand {
        let dt = match self.last_step {
            Some(t) if now > t => (now - t).min(MAX_DT),
            _ => 0.0,
        };
        self.last_step = Some(now);
        let nav = self.nav_state();

        if self.home.is_none() && nav.is_some() {
            if let Some(g) = self.nav.estimate().geo {
                self.set_home(g);
            }
        }
        if nav.is_none() && self.mode.mode().needs_position() {
            let m = self.mode.mode();
            self.enter(Box::new(Hold));
            self.text(
                Severity::Critical,
                format!("Position estimate lost: {m} -> HOLD"),
            );
        }

        self.check_failsafes(now);
        let mut demand = self.mode_demand(now, nav);
        if self.formation.take_hold_request() && self.mode.mode() == Mode::Follow {
            self.enter(Box::new(Hold));
            self.text(
                Severity::Warning,
                "FOLLOW: coordinator lost for FOLL_TIMEOUT -> HOLD",
            );
            demand = Demand::Stop;
        }
        let state = nav.unwrap_or_else(|| {
            let e = self.nav.estimate();
            NavState {
                t: e.t,
                pos: Vector2::new(e.ned.north, e.ned.east),
                psi: e.psi,
                u: e.u,
                v: e.v,
                r: e.r,
                current: Vector2::new(e.current_n, e.current_e),
            }
        });
        let alloc = match (self.armed, demand) {
            (true, Demand::Track(target)) => {
                if !self.tracking {
                    self.control.reset(&state);
                    self.tracking = true;
                }
                let g = self.guidance.step(dt, &state, &target);
                // FOLLOW's demand went through the formation's barrier
                // already; every other mode keeps clear of the boats heard.
                let (heading, speed) = match self.frame {
                    Some(frame) if self.mode.mode() != Mode::Follow => {
                        let range = self.formation.wall_range_m();
                        match self.failsafe.checked_fence() {
                            Some(f) => f.walls_near(state.pos, range, &mut self.walls),
                            None => self.walls.clear(),
                        }
                        self.formation.keep_clear(
                            now,
                            self.system_id(),
                            &frame,
                            state.pos,
                            state.psi,
                            (g.heading, g.speed),
                            &self.walls,
                        )
                    }
                    _ => (g.heading, g.speed),
                };
                let a = self.control.step(dt, &state, heading, speed);
                self.nav_ctl = NavControllerState {
                    desired_heading: self.control.heading_reference(),
                    guidance_heading: g.heading,
                    target_bearing: g.bearing,
                    wp_dist_m: g.dist_m,
                    xtrack_m: g.xtrack_m,
                    desired_speed: g.speed,
                    active: true,
                };
                Some(a)
            }
            (true, Demand::Direct { throttle, steering }) => {
                self.tracking = false;
                let p = &self.plant;
                let x_max = 2.0
                    * p.x_per_n()
                    * if throttle >= 0.0 {
                        p.f_max_n
                    } else {
                        -p.f_min_n
                    };
                Some(allocate(
                    p,
                    throttle * x_max,
                    steering * p.yaw_authority_nm(),
                ))
            }
            _ => None,
        };
        if !matches!(demand, Demand::Track(_)) || !self.armed {
            self.tracking = false;
            self.nav_ctl.active = false;
            self.nav_ctl.desired_speed = 0.0;
        }
        let (cmd, tau) = alloc.map_or((ActuatorCommand::default(), [0.0; 5]), |a| {
            (a.command.sanitized(), a.tau)
        });
        self.last_cmd = cmd;
        self.last_tau = tau;
        self.nav.set_thrust(tau);
        cmd
    }

    /// Runs the failsafes and takes the action they ask for.
    fn check_failsafes(&mut self, now: f64) {
        let boat = BoatState {
            armed: self.armed,
            mode: self.mode(),
            battery: self.battery,
            nav: self.nav.health(),
        };
        let out = self.failsafe.update(now, boat);
        for (severity, text) in out.texts {
            self.text(severity, text);
        }
        for action in out.actions {
            self.failsafe_action(now, action);
        }
        let home = self.home.and_then(|h| self.to_local(h));
        let pos = self.position();
        let out = self
            .failsafe
            .check_fence(now, self.frame.as_ref(), home, pos, self.armed);
        if out.fence_status_now {
            self.events.push_back(AutopilotEvent::FenceBreached);
        }
        for (severity, text) in out.texts {
            self.text(severity, text);
        }
        for action in out.actions {
            self.failsafe_action(now, action);
        }
    }

    /// The frame the fence is built in: the navigator's, or before the
    /// boat has one a frame at the fence's first item or home.
    fn fence_frame(&self) -> Option<LocalFrame> {
        self.frame.or_else(|| {
            let first = self
                .failsafe
                .fence_plan()
                .items
                .iter()
                .find_map(|it| it.global_position());
            first.or(self.home).map(LocalFrame::new)
        })
    }

    /// The fence as it stands now (FENCE_ENABLE 1), in [`Self::fence_frame`].
    pub fn fence(&self) -> Option<failsafe::Fence> {
        let frame = self.fence_frame()?;
        let home = self.home.map(|h| {
            let n = frame.to_ned(h);
            Vector2::new(n.north, n.east)
        });
        self.failsafe.build_fence(&frame, home)
    }

    /// Where `plan` (a mission) leaves the enabled fence or comes within
    /// FENCE_MARGIN of it.
    pub fn mission_leaves_fence(&self, plan: &MissionPlan) -> Option<failsafe::fence::Leaves> {
        let fence = self.fence()?;
        let frame = self.fence_frame()?;
        fence.mission_leaves(plan, &frame, self.failsafe.settings.fence.margin_m)
    }

    /// A fence plan was accepted, cleared or restored. A stored mission
    /// that leaves the new fence is kept (the fence is never refused for
    /// it) and told; AUTO will not start it while it does.
    pub fn set_fence(&mut self, plan: MissionPlan) {
        self.failsafe.set_fence_plan(plan);
        let mission = self.executor.plan().clone();
        if let Some(l) = self.mission_leaves_fence(&mission) {
            self.text(Severity::Warning, format!("Fence: mission {l}"));
        }
    }

    /// Takes a failsafe action as Rover does: the first of its modes that
    /// will enter (RTL, else HOLD), or disarm for Terminate.
    fn failsafe_action(&mut self, now: f64, action: FsAction) {
        if action == FsAction::Terminate {
            let _ = self.disarm(now, true);
            return;
        }
        for &m in action.modes() {
            if self.mode() == m || self.set_mode(now, m).is_ok() {
                return;
            }
        }
    }

    /// A HEARTBEAT from system `sysid` heard at `now` (the GCS failsafe
    /// counts SYSID_MYGCS's).
    pub fn handle_heartbeat(&mut self, now: f64, sysid: u8) {
        self.failsafe.heard_heartbeat(now, sysid);
    }

    /// The failsafes' state.
    pub fn failsafe(&self) -> &Failsafes {
        &self.failsafe
    }

    /// What the active mode demands on this step, with everything a mode
    /// may read or drive lent to it.
    fn mode_demand(&mut self, now: f64, nav: Option<NavState>) -> Demand {
        let mut texts = std::mem::take(&mut self.mode_texts);
        let mut cx = ModeContext::new(
            now,
            nav,
            &self.settings,
            self.frame.as_ref(),
            self.home,
            self.guided_speed,
            &self.manual,
            &mut self.executor,
            &mut self.formation,
            &mut texts,
        );
        let d = self.mode.demand(&mut cx);
        for (severity, text) in texts.drain(..) {
            self.text(severity, text);
        }
        self.mode_texts = texts;
        self.drain_exec_events();
        d
    }

    fn drain_exec_events(&mut self) {
        while let Some(e) = self.executor.poll_event() {
            match e {
                ExecEvent::Current(seq) => {
                    self.events.push_back(AutopilotEvent::MissionCurrent(seq))
                }
                ExecEvent::Reached(seq) => {
                    self.events
                        .push_back(AutopilotEvent::MissionItemReached(seq));
                    self.text(Severity::Info, format!("Reached waypoint #{seq}"));
                }
                ExecEvent::Finished => {
                    self.events.push_back(AutopilotEvent::MissionFinished);
                    self.text(Severity::Info, "Mission complete");
                }
                ExecEvent::HomeSet(g) => self.set_home(g),
                ExecEvent::SpeedChanged(v) => {
                    self.text(Severity::Info, format!("Speed {v:.2} m/s"))
                }
                ExecEvent::Warning(w) => self.text(Severity::Warning, w),
            }
        }
    }

    /// Arms after the pre-arm checks (skipped with `force`). Home is set at
    /// arming if it was not set yet.
    pub fn arm(&mut self, _now: f64, force: bool) -> Result<(), Refusal> {
        if self.armed {
            return Ok(());
        }
        if !force {
            let h = self.nav.health();
            if !h.attitude_ok {
                return Err(self.refuse("PreArm: attitude not settled"));
            }
            if self.mode.mode().needs_position() && self.nav_state().is_none() {
                return Err(self.refuse("PreArm: position estimate not usable"));
            }
            if let Some(reason) = self.prearm_failsafes(_now) {
                return Err(self.refuse(&reason));
            }
        }
        if self.home.is_none() {
            if let (Some(_), Some(g)) = (self.nav_state(), self.nav.estimate().geo) {
                self.set_home(g);
            }
        }
        self.armed = true;
        self.tracking = false;
        self.text(Severity::Info, "Armed");
        Ok(())
    }

    /// The pre-arm checks of the failsafes: what would fail safe at once
    /// once armed refuses arming, with ArduPilot's words.
    fn prearm_failsafes(&self, now: f64) -> Option<String> {
        let s = &self.failsafe.settings;
        if let Some(b) = &self.battery {
            let levels = self.failsafe.battery_levels();
            for (i, bank) in b.banks.iter().enumerate() {
                let crit = levels[i] == failsafe::BatteryLevel::Critical
                    || failsafe::battery::below(bank, s.battery.critical_v);
                let low = levels[i] != failsafe::BatteryLevel::Ok
                    || failsafe::battery::below(bank, s.battery.low_v);
                if crit || low {
                    let what = if crit { "critical" } else { "low" };
                    return Some(format!("PreArm: Battery {} {what} voltage failsafe", i + 1));
                }
            }
        }
        if let Some(reason) = self.prearm_fence() {
            return Some(format!("PreArm: {reason}"));
        }
        let ekf_on = s.ekf.action != failsafe::ekf::EkfAction::Disabled && s.ekf.thresh > 0.0;
        if ekf_on {
            let fix = self
                .gps
                .filter(|g| now - g.t <= crate::vehicle::boat::GPS_STALE_S)
                .is_some_and(|g| g.fix >= crate::sensors::FixType::Fix3d);
            if !fix {
                return Some("PreArm: GPS 1: Bad fix".to_string());
            }
        }
        None
    }

    /// The fence's pre-arm check, in AC_Fence's words and order.
    fn prearm_fence(&self) -> Option<String> {
        let s = &self.failsafe.settings.fence;
        if !s.enabled {
            return None;
        }
        if self.failsafe.fence_present() == 0 {
            return Some("Fences enabled, but none selected".into());
        }
        let (Some(pos), Some(fence)) = (self.position(), self.fence()) else {
            return Some("Fence requires position".into());
        };
        if s.types & failsafe::fence::TYPE_CIRCLE != 0 && fence.circle.is_none() {
            return Some("Fence requires position".into());
        }
        let small_circle = fence.plan.iter().any(|z| {
            matches!(z, failsafe::fence::Zone::Circle { inclusion: true, radius_m, .. }
                if *radius_m < s.margin_m)
        });
        if small_circle {
            return Some("Polygon fence margin is greater than inclusion circle radius".into());
        }
        let breached = fence.breaches(pos);
        if breached != 0 {
            return Some(format!(
                "Vehicle breaching {}",
                failsafe::fence::fence_names(breached)
            ));
        }
        None
    }

    /// Disarms: always allowed on a boat, stopping the propellers is the
    /// safe action (`force` is accepted for the MAVLink command's sake).
    pub fn disarm(&mut self, _now: f64, _force: bool) -> Result<(), Refusal> {
        if self.armed {
            self.armed = false;
            self.text(Severity::Info, "Disarmed");
        }
        Ok(())
    }

    pub fn armed(&self) -> bool {
        self.armed
    }

    fn refuse(&mut self, reason: &str) -> Refusal {
        self.text(Severity::Warning, reason);
        Refusal::new(reason)
    }

    fn enter(&mut self, state: Box<dyn ModeBehaviour>) {
        let mode = state.mode();
        let changed = self.mode.mode() != mode;
        self.mode = state;
        self.tracking = false;
        self.guidance.reset();
        if changed {
            self.events.push_back(AutopilotEvent::ModeChanged(mode));
        }
    }

    /// Changes mode; a mode whose needs are unmet refuses with a reason.
    pub fn set_mode(&mut self, now: f64, mode: Mode) -> Result<(), Refusal> {
        let pos = self.position();
        let def = mode.def();
        if def.needs_position && pos.is_none() {
            return Err(self.refuse(&format!("{mode}: position estimate not usable")));
        }
        if mode == Mode::Auto && self.mode() != Mode::Auto {
            self.auto_inside_fence()?;
        }
        let home = self.home.and_then(|h| self.to_local(h));
        let mut cx = EntryContext {
            now,
            pos,
            settings: &self.settings,
            home,
            executor: &mut self.executor,
            manual: &mut self.manual,
            formation: &mut self.formation,
        };
        match (def.enter)(&mut cx) {
            Ok(state) => {
                self.enter(state);
                Ok(())
            }
            Err(r) => Err(self.refuse(&r.reason)),
        }
    }

    pub fn mode(&self) -> Mode {
        self.mode.mode()
    }

    /// AUTO does not start a mission that leaves the enabled fence (a
    /// fence or FENCE_ENABLE newer than the mission).
    fn auto_inside_fence(&mut self) -> Result<(), Refusal> {
        let mission = self.executor.plan().clone();
        match self.mission_leaves_fence(&mission) {
            Some(l) => Err(self.refuse(&format!("AUTO: mission {l}"))),
            None => Ok(()),
        }
    }

    /// MANUAL input: throttle -1..1 (astern..ahead), steering -1..1
    /// (port..starboard). Kept until the next input.
    pub fn manual_input(&mut self, throttle: f64, steering: f64) {
        self.manual.set_input(throttle, steering);
    }

    /// Replaces the mission. In AUTO the new one starts from its first item;
    /// if it cannot be sailed the boat falls back to HOLD.
    pub fn set_mission(&mut self, plan: MissionPlan) {
        let speed = self.executor.speed_override();
        self.executor = MissionExecutor::new(plan);
        if let Some(v) = speed {
            self.executor.set_speed(v);
        }
        if self.mode() == Mode::Auto {
            if self.executor.start().is_ok() {
                self.guidance.reset();
            } else {
                self.enter(Box::new(Hold));
                self.text(
                    Severity::Warning,
                    "New mission has no navigation items: HOLD",
                );
            }
            self.drain_exec_events();
        }
    }

    /// MISSION_START: AUTO from the first item.
    pub fn start_mission(&mut self, _now: f64) -> Result<(), Refusal> {
        if self.position().is_none() {
            return Err(self.refuse("AUTO: position estimate not usable"));
        }
        self.auto_inside_fence()?;
        if self.executor.start().is_err() {
            return Err(self.refuse("AUTO: mission has no navigation items"));
        }
        if self.mode() != Mode::Auto {
            self.enter(Box::new(Auto::default()));
        }
        self.guidance.reset();
        self.drain_exec_events();
        Ok(())
    }

    /// MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT.
    pub fn set_mission_current(&mut self, seq: u16) -> Result<(), Refusal> {
        match self.executor.set_current(seq) {
            Ok(()) => {
                self.guidance.reset();
                self.drain_exec_events();
                Ok(())
            }
            Err(e) => Err(self.refuse(&e.to_string())),
        }
    }

    pub fn mission_current(&self) -> u16 {
        self.executor.current_seq()
    }

    pub fn mission(&self) -> &MissionPlan {
        self.executor.plan()
    }

    /// True once the executor has run the plan to its end (until the mission
    /// is started again, its current item is set, or a new plan arrives).
    pub fn mission_finished(&self) -> bool {
        self.executor.is_finished()
    }

    /// Goes to `target` in GUIDED (switching to GUIDED if needed).
    pub fn guided_goto(&mut self, now: f64, target: Geo) -> Result<(), Refusal> {
        if Geo::checked(target.lat_deg, target.lon_deg, target.alt_m).is_err() {
            return Err(self.refuse("GUIDED: target is not a valid position"));
        }
        if self.mode() != Mode::Guided {
            self.set_mode(now, Mode::Guided)?;
        }
        let (Some(pos), Some(t)) = (self.position(), self.to_local(target)) else {
            return Err(self.refuse("GUIDED: position estimate not usable"));
        };
        if !self.mode.goto(pos, t) {
            return Err(self.refuse("GUIDED: the mode takes no target"));
        }
        self.guidance.reset();
        Ok(())
    }

    /// DO_CHANGE_SPEED from the GCS: the speed of AUTO and GUIDED, m/s.
    pub fn set_speed(&mut self, speed_m_s: f64) -> Result<(), Refusal> {
        let def = self
            .params
            .def(self.params.index_of("WP_SPEED").unwrap_or(usize::MAX));
        let (lo, hi) = def.map_or((0.1, 2.0), |d| (d.min as f64, d.max as f64));
        if !(speed_m_s.is_finite() && (lo..=hi).contains(&speed_m_s)) {
            return Err(self.refuse(&format!("Speed {speed_m_s} m/s outside {lo}..{hi}")));
        }
        self.executor.set_speed(speed_m_s);
        self.guided_speed = Some(speed_m_s);
        Ok(())
    }

    pub fn home(&self) -> Option<Geo> {
        self.home
    }

    pub fn set_home(&mut self, g: Geo) {
        self.home = Some(g);
        self.text(
            Severity::Info,
            format!("Home set to {:.7} {:.7}", g.lat_deg, g.lon_deg),
        );
    }

    pub fn nav_controller(&self) -> NavControllerState {
        self.nav_ctl
    }

    pub fn last_command(&self) -> ActuatorCommand {
        self.last_cmd
    }

    /// The generalised force `[X, Y, K, M, N]` last commanded.
    pub fn last_tau(&self) -> [f64; 5] {
        self.last_tau
    }

    /// The ILOS crab correction held now, rad (positive steers to port).
    pub fn crab_rad(&self) -> f64 {
        self.guidance.crab_rad()
    }

    /// This boat's MAVLink system id (SYSID_THISMAV; 1 when its store does
    /// not carry it).
    pub fn system_id(&self) -> u8 {
        if self.params.index_of("SYSID_THISMAV").is_some() {
            self.params.get("SYSID_THISMAV") as u8
        } else {
            1
        }
    }

    pub fn poll_event(&mut self) -> Option<AutopilotEvent> {
        self.events.pop_front()
    }

    pub fn latest_battery(&self) -> Option<BatterySample> {
        self.battery
    }

    pub fn latest_depth(&self) -> Option<DepthSample> {
        self.depth
    }

    /// Time of the last IMU sample, if one came.
    pub fn last_imu(&self) -> Option<f64> {
        self.last_imu
    }

    pub fn latest_gps(&self) -> Option<GpsFix> {
        self.gps
    }

    /// The formation layer: heard neighbours, this boat's slot, the last step.
    pub fn formation(&self) -> &Formation {
        &self.formation
    }

    /// Another system's position (GLOBAL_POSITION_INT, FOLLOW_TARGET),
    /// heard at `now`.
    pub fn handle_peer(&mut self, now: f64, r: &PeerReport) {
        self.formation.heard(now, r);
    }

    /// A virtual leader's state from `system_id`, heard at `now`.
    pub fn handle_leader_state(&mut self, now: f64, system_id: u8, s: &VirtualLeaderState) {
        self.formation.heard_leader_state(now, system_id, s);
    }

    /// A slot assignment heard on the network: this boat's when `own`
    /// (its `target_system` is this boat), another boat's otherwise.
    pub fn handle_slot_assignment(&mut self, a: SlotAssignment, own: bool) {
        if own {
            self.formation.assign(a);
        } else {
            self.formation.heard_assignment(a);
        }
    }

    /// This boat's formation status at `now`, while FOLLOW runs.
    pub fn formation_status(&self, now: f64) -> Option<FormationStatus> {
        self.formation.status(now)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::thruster::{MAIN_PORT, MAIN_STARBOARD};

    fn events(ap: &mut Autopilot) -> Vec<AutopilotEvent> {
        std::iter::from_fn(|| ap.poll_event()).collect()
    }

    #[test]
    fn starts_disarmed_in_hold_with_the_propellers_stopped() {
        let mut ap = Autopilot::new(Autopilot::default_params());
        assert_eq!(ap.mode(), Mode::Hold);
        assert!(!ap.armed());
        assert_eq!(ap.step(0.0).pwm, [0.0; 4]);
        assert_eq!(ap.step(0.05).pwm, [0.0; 4]);
    }

    #[test]
    fn position_modes_refuse_entry_without_a_position() {
        let mut ap = Autopilot::new(Autopilot::default_params());
        for m in [Mode::Loiter, Mode::Auto, Mode::Rtl, Mode::Guided] {
            let e = ap.set_mode(0.0, m).unwrap_err();
            assert_eq!(e.reason, format!("{m}: position estimate not usable"));
            assert_eq!(ap.mode(), Mode::Hold);
        }
        assert!(ap.start_mission(0.0).is_err());
        assert!(ap.guided_goto(0.0, Geo::new(57.0, 10.0, 0.0)).is_err());
        // The reasons reach the GCS as text.
        let texts = events(&mut ap)
            .into_iter()
            .filter(|e| {
                matches!(
                    e,
                    AutopilotEvent::Text {
                        severity: Severity::Warning,
                        ..
                    }
                )
            })
            .count();
        assert_eq!(texts, 6);
        assert!(ap.set_mode(0.0, Mode::Manual).is_ok());
        assert!(ap.set_mode(0.0, Mode::Hold).is_ok());
    }

    #[test]
    fn prearm_checks_refuse_and_force_skips_them() {
        let mut ap = Autopilot::new(Autopilot::default_params());
        let e = ap.arm(0.0, false).unwrap_err();
        assert!(e.reason.starts_with("PreArm:"), "{}", e.reason);
        assert!(!ap.armed());
        ap.arm(0.0, true).unwrap();
        assert!(ap.armed());
        ap.disarm(0.0, false).unwrap();
        assert!(!ap.armed());
    }

    #[test]
    fn manual_drives_the_propellers_and_hold_stops_them() {
        let mut ap = Autopilot::new(Autopilot::default_params());
        ap.arm(0.0, true).unwrap();
        ap.set_mode(0.0, Mode::Manual).unwrap();
        ap.manual_input(0.5, 0.0);
        let c = ap.step(0.0);
        assert!(c.pwm[MAIN_STARBOARD] > 0.0);
        assert_eq!(c.pwm[MAIN_STARBOARD], c.pwm[MAIN_PORT]);
        ap.manual_input(0.0, 1.0);
        let c = ap.step(0.05);
        assert!(
            c.pwm[MAIN_PORT] > 0.0 && c.pwm[MAIN_STARBOARD] < 0.0,
            "{:?}",
            c.pwm
        );
        assert!(ap.last_tau()[4] > 0.0, "steering +1 turns to starboard");
        ap.set_mode(0.1, Mode::Hold).unwrap();
        assert_eq!(ap.step(0.1).pwm, [0.0; 4]);
        assert!(events(&mut ap).contains(&AutopilotEvent::ModeChanged(Mode::Hold)));
    }

    #[test]
    fn bad_speed_and_parameter_values_are_refused() {
        let mut ap = Autopilot::new(Autopilot::default_params());
        assert!(ap.set_speed(5.0).is_err());
        assert!(ap.set_speed(f64::NAN).is_err());
        assert!(ap.set_speed(0.8).is_ok());
        assert!(ap.set_param("WP_RADIUS", -1.0).is_err());
        assert_eq!(ap.params().get("WP_RADIUS"), 2.0);
        assert_eq!(ap.set_param("LOS_LOOKAHEAD", 10.0), Ok(10.0));
    }

    #[test]
    fn every_parameter_group_builds_one_store() {
        let p = Autopilot::default_params();
        for name in ["WP_RADIUS", "HDG_P", "LOIT_RADIUS", "EK_POS_VAR"] {
            assert!(p.index_of(name).is_some(), "{name}");
        }
    }

    #[test]
    fn the_seed_model_gives_the_seed_autopilot() {
        let mut a = Autopilot::new(Autopilot::default_params());
        let mut b = Autopilot::with_model(Autopilot::default_params(), &VesselModel::aauship());
        assert_eq!(a.control.plant(), b.control.plant());
        assert_eq!(a.nav().model(), b.nav().model());
        for ap in [&mut a, &mut b] {
            ap.arm(0.0, true).unwrap();
            ap.set_mode(0.0, Mode::Manual).unwrap();
            ap.manual_input(0.6, -0.3);
        }
        assert_eq!(a.step(0.0), b.step(0.0));
        assert_eq!(a.step(0.05), b.step(0.05));
        assert_eq!(a.last_tau(), b.last_tau());
    }

    #[test]
    fn a_heavier_hull_gives_a_heavier_plant_and_navigator() {
        let seed = VesselModel::aauship();
        let mut heavy = seed;
        heavy.m[0][0] *= 2.0;
        heavy.m[1][1] *= 2.0;
        heavy.validate().unwrap();
        let a = Autopilot::new(Autopilot::default_params());
        let b = Autopilot::with_model(Autopilot::default_params(), &heavy);
        let (pa, pb) = (a.control.plant(), b.control.plant());
        assert_eq!(pb.mass_kg, 2.0 * pa.mass_kg);
        // The surge time constant m / X_u, which the formation is tuned by, doubles.
        let tau = |p: &Plant| p.mass_kg / p.surge_damping;
        assert!((tau(pb) - 2.0 * tau(pa)).abs() < 1e-12);
        assert_ne!(a.nav().model(), b.nav().model());
        assert_eq!(b.nav().model(), &VesselMatrices::from_model(&heavy));
    }
}
