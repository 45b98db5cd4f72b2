//! The narrow interface between the MAVLink vehicle services and whatever
//! they speak for: a boat's autopilot, or the swarm coordinator (in
//! `gcs-bridge`).
//!
//! The services read the vehicle only through a [`VehicleSnapshot`] (plain
//! data, copied once per telemetry tick) and change it only through the
//! operations of [`VehicleBackend`]. Nothing here knows MAVLink framing.

use fleet_link::dialect::MavMessage;
use fleet_link::Addr;
use mission::geo::Geo;
use mission::item::{MissionPlan, MissionType};

use crate::formation::{FormationStatus, PeerReport};
use crate::params::{ParamError, ParamStore};
use crate::sensors::{BatterySample, DepthSample, GpsFix};

/// Why the vehicle refused an operation, and how to report it.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    pub kind: RefusalKind,
    /// One line for the operator (sent as STATUSTEXT), e.g. "GPS has no fix".
    pub reason: String,
}

/// The `MAV_RESULT` a refusal maps to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RefusalKind {
    /// Not allowed in the current state (e.g. a mode change while in failsafe).
    Denied,
    /// Tried and failed (e.g. pre-arm checks; ArduPilot answers FAILED there).
    Failed,
    /// Busy now, retry later.
    TemporarilyRejected,
    /// This vehicle does not implement it (e.g. a mode it does not have).
    Unsupported,
}

impl Refusal {
    pub fn new(kind: RefusalKind, reason: impl Into<String>) -> Self {
        Self {
            kind,
            reason: reason.into(),
        }
    }
    pub fn denied(reason: impl Into<String>) -> Self {
        Self::new(RefusalKind::Denied, reason)
    }
    pub fn failed(reason: impl Into<String>) -> Self {
        Self::new(RefusalKind::Failed, reason)
    }
}

/// Severity of an operator message, numbered as `MAV_SEVERITY`: one type
/// for the autopilot's events and the vehicle's STATUSTEXT.
pub use crate::autopilot::Severity;

/// Something the backend wants told to the ground.
#[derive(Debug, Clone, PartialEq)]
pub enum BackendEvent {
    /// A line for the operator (mode changes, failsafes, refusals of its own).
    StatusText { severity: Severity, text: String },
    /// A mission item was reached (sent as MISSION_ITEM_REACHED).
    MissionItemReached { seq: u16 },
    /// A message of the backend's own, sent from this vehicle's address on
    /// every link (the coordinator's commands to its boats, slot
    /// assignments and the virtual leader's state).
    Send(Box<MavMessage>),
    /// Send telemetry message `msg_id` now, built from the snapshot
    /// (FENCE_STATUS when a breach begins, as ArduPilot's
    /// `GCS_SEND_MESSAGE`).
    SendNow(u32),
}

/// Attitude estimate, radians and rad/s (roll, pitch, yaw from north).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Attitude {
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
    pub roll_rate: f64,
    pub pitch_rate: f64,
    pub yaw_rate: f64,
}

/// Position and velocity estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionEstimate {
    pub geo: Geo,
    /// Velocity over ground, m/s north, east, down.
    pub vel_ned: [f64; 3],
}

/// An echosounder reading with the sensor's working range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthReading {
    pub sample: DepthSample,
    pub min_m: f64,
    pub max_m: f64,
}

/// Output of the guidance layer (NAV_CONTROLLER_OUTPUT).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NavOutput {
    /// Line-of-sight cross-track error, m (positive: right of the track).
    pub xtrack_m: f64,
    /// Distance to the active waypoint, m.
    pub wp_dist_m: f64,
    /// Bearing the controller is steering, deg from north.
    pub nav_bearing_deg: f64,
    /// Bearing to the active waypoint, deg from north.
    pub target_bearing_deg: f64,
    /// Desired minus actual speed, m/s.
    pub speed_error_m_s: f64,
}

/// Mission progress (MISSION_CURRENT).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MissionStatus {
    /// Sequence number of the current item.
    pub current: u16,
    /// Items stored (0: no mission).
    pub count: u16,
    pub state: MissionRunState,
    /// Opaque plan id (changes whenever the stored plan changes).
    pub mission_id: u32,
    pub fence_id: u32,
    pub rally_id: u32,
}

/// `MISSION_STATE`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MissionRunState {
    #[default]
    NoMission,
    NotStarted,
    Active,
    Paused,
    Complete,
}

/// One subsystem's state as SYS_STATUS reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Subsystem {
    pub present: bool,
    pub enabled: bool,
    pub healthy: bool,
}

impl Subsystem {
    /// Present and enabled, with the given health.
    pub const fn fitted(healthy: bool) -> Self {
        Self {
            present: true,
            enabled: true,
            healthy,
        }
    }
    pub const ABSENT: Self = Self {
        present: false,
        enabled: false,
        healthy: false,
    };
}

/// The health bits of SYS_STATUS. Each must tell the truth: MAVSDK's
/// `is_global_position_ok` is read straight from `gps`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Health {
    pub gyro: Subsystem,
    pub accel: Subsystem,
    pub mag: Subsystem,
    pub gps: Subsystem,
    /// The attitude/position estimator.
    pub ahrs: Subsystem,
    pub battery: Subsystem,
    /// The echosounder (reported with the range-finder bit).
    pub depth: Subsystem,
    pub motors: Subsystem,
    /// Pre-arm checks: healthy when they pass.
    pub prearm: Subsystem,
    /// The geofence.
    pub fence: FenceHealth,
}

/// The GEOFENCE bits of SYS_STATUS, as ArduPilot sets them: present when a
/// configured fence has its zones, enabled when it is also on and acts
/// (FENCE_ENABLE 1, FENCE_ACTION not report-only), and the health bit set
/// whenever no fence is breached, fence or no fence (MAVProxy announces
/// "fence breach" when the bit drops).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FenceHealth {
    pub present: bool,
    pub enabled: bool,
    pub breached: bool,
}

/// FENCE_STATUS's figures, while the fence is enabled.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FenceReport {
    /// A fence is breached now.
    pub breached: bool,
    /// Breaches so far.
    pub breach_count: u16,
    /// The fence breached is a boundary (circle or polygon), not an
    /// altitude (FENCE_BREACH_BOUNDARY, else FENCE_BREACH_NONE).
    pub boundary: bool,
    /// How long ago the current or last breach began, s.
    pub breach_age_s: Option<f64>,
}

/// What the estimator can say about itself (EKF_STATUS_REPORT); variances are
/// test ratios (1.0 = at the rejection gate), as ArduPilot reports them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EkfReport {
    pub velocity_ratio: f64,
    pub pos_horiz_ratio: f64,
    pub pos_vert_ratio: f64,
    pub compass_ratio: f64,
    pub attitude_ok: bool,
    pub velocity_ok: bool,
    pub pos_horiz_ok: bool,
}

/// Everything telemetry reports, read at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleSnapshot {
    /// Rover mode number ([`super::modes`]).
    pub custom_mode: u32,
    pub armed: bool,
    /// Moving under its own power (armed and not holding): reported as
    /// EXTENDED_SYS_STATE IN_AIR, which QGC needs to offer RTL and Pause.
    pub underway: bool,
    /// A failsafe is active (HEARTBEAT system_status CRITICAL).
    pub failsafe: bool,
    pub attitude: Option<Attitude>,
    pub position: Option<PositionEstimate>,
    pub gps: Option<GpsFix>,
    pub battery: Option<BatterySample>,
    /// Each bank's battery failsafe level (BATTERY_STATUS charge_state).
    pub battery_levels: [crate::failsafe::BatteryLevel; 2],
    pub depth: Option<DepthReading>,
    pub home: Option<Geo>,
    pub nav: Option<NavOutput>,
    pub mission: MissionStatus,
    pub health: Health,
    pub ekf: Option<EkfReport>,
    /// FENCE_STATUS (`None`: no fence enabled, and none is sent).
    pub fence: Option<FenceReport>,
    /// Mean forward thrust demand, percent 0..100 (VFR_HUD throttle).
    pub throttle_pct: f64,
    /// UNIX time, us, when the vehicle knows it (from GNSS); `None` otherwise.
    pub unix_time_us: Option<u64>,
}

impl VehicleSnapshot {
    /// A vehicle that knows nothing yet: disarmed in `mode`, no estimate.
    pub fn empty(custom_mode: u32) -> Self {
        Self {
            custom_mode,
            armed: false,
            underway: false,
            failsafe: false,
            attitude: None,
            position: None,
            gps: None,
            battery: None,
            battery_levels: Default::default(),
            depth: None,
            home: None,
            nav: None,
            mission: MissionStatus::default(),
            health: Health::default(),
            ekf: None,
            fence: None,
            throttle_pct: 0.0,
            unix_time_us: None,
        }
    }
}

/// The operations the command and parameter services need. Every method
/// takes the vehicle's time `now` (s) and does no I/O; a refusal comes back
/// with the reason the operator will read.
pub trait VehicleBackend {
    /// The state telemetry reports, at `now`.
    fn snapshot(&self, now: f64) -> VehicleSnapshot;
    /// Arms; `force` skips the pre-arm checks (ArduPilot's magic 21196).
    fn arm(&mut self, now: f64, force: bool) -> Result<(), Refusal>;
    fn disarm(&mut self, now: f64, force: bool) -> Result<(), Refusal>;
    /// Changes to a Rover mode number.
    fn set_mode(&mut self, now: f64, custom_mode: u32) -> Result<(), Refusal>;
    /// Starts the stored mission (AUTO), optionally from item `first`.
    fn start_mission(&mut self, now: f64, first: Option<u16>) -> Result<(), Refusal>;
    fn set_mission_current(&mut self, now: f64, seq: u16) -> Result<(), Refusal>;
    /// Sets the cruise speed over ground, m/s.
    fn set_speed(&mut self, now: f64, speed_m_s: f64) -> Result<(), Refusal>;
    /// Sets home to `home`, or to the current position when `None`.
    fn set_home(&mut self, now: f64, home: Option<Geo>) -> Result<(), Refusal>;
    /// Goes to `target` in GUIDED, at `speed_m_s` when given.
    fn guided_goto(&mut self, now: f64, target: Geo, speed_m_s: Option<f64>)
        -> Result<(), Refusal>;
    fn params(&self) -> &ParamStore;
    /// Sets one parameter after checking it; on error nothing changes.
    fn set_param(&mut self, now: f64, name: &str, value: f32) -> Result<f32, ParamError>;
    /// The next thing the backend wants told to the ground.
    fn poll_event(&mut self) -> Option<BackendEvent>;
    /// Another system's position (its GLOBAL_POSITION_INT or
    /// FOLLOW_TARGET), heard at `now`: the formation layer's input.
    fn heard_peer(&mut self, _now: f64, _report: &PeerReport) {}
    /// A HEARTBEAT from system `system_id` (any component, any type),
    /// heard at `now`: the GCS failsafe's input.
    fn heard_heartbeat(&mut self, _now: f64, _system_id: u8) {}
    /// Any message another system sent, heard at `now`, whoever it was
    /// addressed to (the formation messages, a boat's HEARTBEAT, a
    /// COMMAND_ACK for the coordinator's own commands); `to_me`: its target
    /// system is this vehicle's.
    fn heard_message(&mut self, _now: f64, _from: Addr, _to_me: bool, _msg: &MavMessage) {}
    /// This vehicle's formation status at `now`, while it keeps a slot:
    /// the vehicle broadcasts it as FLEET_FORMATION_STATUS at
    /// [`super::FORMATION_STATUS_HZ`].
    fn formation_status(&self, _now: f64) -> Option<FormationStatus> {
        None
    }
}

/// What the mission protocol's vehicle side needs of whatever executes the
/// plan: a boat's mission executor, or the coordinator's virtual leader.
pub trait MissionHost {
    /// An accepted (or restored, or cleared: empty) mission plan.
    fn set_mission(&mut self, plan: MissionPlan);
    /// An accepted (or cleared: empty) fence plan.
    fn set_fence(&mut self, _plan: MissionPlan) {}
    /// The host's last word on a complete upload of `mission_type` that
    /// passed the protocol's checks, before it replaces the stored plan:
    /// an error refuses it with that MISSION_ACK result and reason.
    fn check_plan(
        &self,
        _mission_type: MissionType,
        _plan: &MissionPlan,
    ) -> Result<(), mission::protocol::server::PlanRefusal> {
        Ok(())
    }
    /// MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT; the error is told to
    /// the operator.
    fn set_mission_current(&mut self, seq: u16) -> Result<(), String>;
    /// The item being sailed to.
    fn mission_current(&self) -> u16;
    fn mission_run_state(&self) -> MissionRunState;
    /// The vehicle is in AUTO (MISSION_CURRENT's `mission_mode`).
    fn in_auto(&self) -> bool;
}
