//! The command protocol: COMMAND_LONG and COMMAND_INT, each answered with a
//! COMMAND_ACK addressed to the sender, and the SET_MODE / MISSION_SET_CURRENT
//! messages that older clients use instead.
//!
//! Retries: a client that lost our ACK sends the same command again. When it
//! says so (`confirmation` > 0) and the command is identical to one from the
//! same peer within [`RETRY_WINDOW_S`], the cached ACK is sent again without
//! running the command twice. A repeat with `confirmation` 0 runs again; every
//! command here is idempotent, so the answer is the same.

use fleet_link::dialect::{
    MavCmd, MavMessage, MavModeFlag, MavResult, COMMAND_ACK_DATA, COMMAND_INT_DATA,
    COMMAND_LONG_DATA, MESSAGE_INTERVAL_DATA, SET_MODE_DATA,
};
use fleet_link::{AnyMessage, RawMessage};
use mission::geo::Geo;
use num_traits::FromPrimitive;

use super::backend::{Refusal, RefusalKind, Severity, VehicleBackend};
use super::streams::RateError;
use super::telemetry::{self, id};
use super::{modes, Vehicle, VehicleEvent};
use fleet_link::Origin;

/// How long a command's ACK is kept for retries, s.
pub const RETRY_WINDOW_S: f64 = 3.0;
/// ArduPilot's "force" magic number in COMPONENT_ARM_DISARM param 2.
pub const FORCE_MAGIC: f32 = 21196.0;
/// DO_REPOSITION param 2 bit: switch to GUIDED if not already in it.
const REPOSITION_CHANGE_MODE: u32 = 1;

/// ArduPilot acknowledges the SET_MODE message with a COMMAND_ACK whose
/// command is SET_MODE's message id, 11; MAVProxy and pymavlink scripts wait
/// for exactly that.
const SET_MODE_ACK_COMMAND: u16 = 11;

/// A command from either message, normalised. The command number is kept
/// as sent: one the dialect does not define is answered UNSUPPORTED.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Cmd {
    pub command: u16,
    /// param1..param7; for COMMAND_INT, 5 and 6 are x and y as sent.
    pub p: [f32; 7],
    /// COMMAND_INT's x and y (degrees * 1e7 in global frames).
    pub xy_int: Option<(i32, i32)>,
    /// COMMAND_INT's frame number (MAV_FRAME).
    pub frame: Option<u8>,
    pub confirmation: u8,
}

impl Cmd {
    pub fn from_long(c: &COMMAND_LONG_DATA) -> Self {
        Self {
            command: c.command as u16,
            p: [
                c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
            ],
            xy_int: None,
            frame: None,
            confirmation: c.confirmation,
        }
    }

    pub fn from_int(c: &COMMAND_INT_DATA) -> Self {
        Self {
            command: c.command as u16,
            p: [
                c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
            ],
            xy_int: Some((c.x, c.y)),
            frame: Some(c.frame as u8),
            confirmation: 0,
        }
    }

    /// A COMMAND_LONG or COMMAND_INT read field by field (its command or
    /// frame number is one the dialect does not define).
    pub fn from_raw(m: &RawMessage) -> Option<Self> {
        let f = |name: &str| m.float(name).unwrap_or(0.0) as f32;
        let i = |name: &str| m.int(name).unwrap_or(0);
        let command = i("command") as u16;
        match m.name() {
            "COMMAND_LONG" => Some(Self {
                command,
                p: [
                    f("param1"),
                    f("param2"),
                    f("param3"),
                    f("param4"),
                    f("param5"),
                    f("param6"),
                    f("param7"),
                ],
                xy_int: None,
                frame: None,
                confirmation: i("confirmation") as u8,
            }),
            "COMMAND_INT" => {
                let (x, y) = (i("x") as i32, i("y") as i32);
                Some(Self {
                    command,
                    p: [
                        f("param1"),
                        f("param2"),
                        f("param3"),
                        f("param4"),
                        x as f32,
                        y as f32,
                        f("z"),
                    ],
                    xy_int: Some((x, y)),
                    frame: Some(i("frame") as u8),
                    confirmation: 0,
                })
            }
            _ => None,
        }
    }

    /// The location in params 5..7: degrees in COMMAND_LONG, degrees * 1e7 in
    /// COMMAND_INT. `None` when it is not a valid coordinate (or all zero,
    /// which clients send for "no location").
    fn location(&self) -> Option<Geo> {
        let (lat, lon) = match self.xy_int {
            Some((x, y)) => (f64::from(x) * 1e-7, f64::from(y) * 1e-7),
            None => (f64::from(self.p[4]), f64::from(self.p[5])),
        };
        if lat == 0.0 && lon == 0.0 {
            return None;
        }
        let alt = if self.p[6].is_finite() {
            f64::from(self.p[6])
        } else {
            0.0
        };
        Geo::checked(lat, lon, alt).ok()
    }

    fn same_as(&self, other: &Cmd) -> bool {
        self.command == other.command
            && self.xy_int == other.xy_int
            && self
                .p
                .iter()
                .zip(other.p.iter())
                .all(|(a, b)| a.to_bits() == b.to_bits())
    }
}

#[derive(Debug, Clone, Copy)]
struct Answered {
    peer: Origin,
    cmd: Cmd,
    t: f64,
    result: MavResult,
}

/// The recent answers, for retries.
#[derive(Debug, Clone, Default)]
pub(super) struct RetryCache {
    recent: Vec<Answered>,
}

impl RetryCache {
    fn lookup(&mut self, now: f64, peer: Origin, cmd: &Cmd) -> Option<MavResult> {
        self.recent.retain(|a| now - a.t <= RETRY_WINDOW_S);
        self.recent
            .iter()
            .rev()
            .find(|a| a.peer == peer && a.cmd.same_as(cmd))
            .map(|a| a.result)
    }

    fn remember(&mut self, now: f64, peer: Origin, cmd: Cmd, result: MavResult) {
        const KEEP: usize = 32;
        if self.recent.len() >= KEEP {
            self.recent.remove(0);
        }
        self.recent.push(Answered {
            peer,
            cmd,
            t: now,
            result,
        });
    }
}

fn result_of(r: &Refusal) -> MavResult {
    match r.kind {
        RefusalKind::Denied => MavResult::MAV_RESULT_DENIED,
        RefusalKind::Failed => MavResult::MAV_RESULT_FAILED,
        RefusalKind::TemporarilyRejected => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        RefusalKind::Unsupported => MavResult::MAV_RESULT_UNSUPPORTED,
    }
}

/// A float parameter that must hold a whole number in `0..=max`.
fn whole(v: f32, max: u32) -> Option<u32> {
    (v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v <= max as f32).then_some(v as u32)
}

const ACCEPTED: MavResult = MavResult::MAV_RESULT_ACCEPTED;
const DENIED: MavResult = MavResult::MAV_RESULT_DENIED;
const FAILED: MavResult = MavResult::MAV_RESULT_FAILED;
const UNSUPPORTED: MavResult = MavResult::MAV_RESULT_UNSUPPORTED;

impl<B: VehicleBackend> Vehicle<B> {
    /// COMMAND_ACK to the sender, on its link; a command number the
    /// dialect does not define is echoed all the same.
    fn ack(&mut self, from: Origin, command: u16, result: MavResult) {
        let msg: AnyMessage = match MavCmd::from_u16(command) {
            Some(command) => MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command,
                result,
                progress: 0,
                result_param2: 0,
                target_system: from.addr.system_id,
                target_component: from.addr.component_id,
            })
            .into(),
            None => {
                let mut ack =
                    RawMessage::named("COMMAND_ACK").expect("COMMAND_ACK is in the dialect");
                for (name, value) in [
                    ("command", i64::from(command)),
                    ("result", result as i64),
                    ("target_system", i64::from(from.addr.system_id)),
                    ("target_component", i64::from(from.addr.component_id)),
                ] {
                    ack.set_int(name, value)
                        .expect("COMMAND_ACK has these fields");
                }
                ack.into()
            }
        };
        self.send(msg, Some(from));
    }

    /// Reports a refusal to the operator (unless the backend's own text
    /// already gave the reason) and maps it to a result.
    fn refused(&mut self, what: &str, r: &Refusal) -> MavResult {
        self.explain(
            Severity::Warning,
            &format!("{what}: {}", r.reason),
            &r.reason,
        );
        result_of(r)
    }

    fn explain(&mut self, severity: Severity, text: &str, reason: &str) {
        let said = self.drain_backend_events();
        if !said.iter().any(|t| t.contains(reason)) {
            self.text(severity, text);
        }
    }

    pub(super) fn command(&mut self, now: f64, from: Origin, cmd: Cmd) {
        if cmd.confirmation > 0 {
            if let Some(result) = self.commands.lookup(now, from, &cmd) {
                self.ack(from, cmd.command, result);
                return;
            }
        }
        // The ACK goes first; messages the command produces follow it.
        let mark = self.outbox.len();
        let result = self.run(now, from, &cmd);
        self.commands.remember(now, from, cmd, result);
        let produced: Vec<_> = self.outbox.drain(mark..).collect();
        self.ack(from, cmd.command, result);
        self.outbox.extend(produced);
    }

    fn run(&mut self, now: f64, from: Origin, c: &Cmd) -> MavResult {
        use MavCmd::*;
        let Some(command) = MavCmd::from_u16(c.command) else {
            return UNSUPPORTED; // a number no dialect we know defines
        };
        match command {
            MAV_CMD_COMPONENT_ARM_DISARM => self.arm_disarm(now, c),
            MAV_CMD_DO_SET_MODE => {
                if (c.p[0] as u32) & MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as u32
                    == 0
                    || !c.p[0].is_finite()
                {
                    self.text(
                        Severity::Warning,
                        "Mode change refused: only custom (Rover) modes are supported",
                    );
                    return UNSUPPORTED;
                }
                match whole(c.p[1], u32::MAX) {
                    Some(mode) => self.change_mode(now, mode),
                    None => {
                        self.text(
                            Severity::Warning,
                            &format!("Mode {} is not a mode number", c.p[1]),
                        );
                        FAILED
                    }
                }
            }
            MAV_CMD_NAV_RETURN_TO_LAUNCH => self.change_mode(now, modes::RTL),
            MAV_CMD_MISSION_START => {
                let first = whole(c.p[0], u16::MAX as u32)
                    .filter(|&f| f > 0)
                    .map(|f| f as u16);
                match self.backend.start_mission(now, first) {
                    Ok(()) => ACCEPTED,
                    Err(r) => self.refused("Mission start refused", &r),
                }
            }
            MAV_CMD_DO_SET_MISSION_CURRENT => {
                if c.p[0] == -1.0 {
                    return ACCEPTED;
                }
                match whole(c.p[0], u16::MAX as u32) {
                    Some(seq) => self.set_current(now, seq as u16),
                    None => DENIED,
                }
            }
            MAV_CMD_DO_CHANGE_SPEED => {
                let speed = c.p[1];
                if speed == -1.0 || speed == -2.0 {
                    return ACCEPTED; // "no change" / "use default"
                }
                if !(speed.is_finite() && speed >= 0.0) {
                    return DENIED;
                }
                match self.backend.set_speed(now, f64::from(speed)) {
                    Ok(()) => ACCEPTED,
                    Err(r) => self.refused("Speed change refused", &r),
                }
            }
            MAV_CMD_DO_SET_HOME => {
                let target = if c.p[0] == 1.0 {
                    None
                } else {
                    match c.location() {
                        Some(g) => Some(g),
                        None => {
                            self.text(Severity::Warning, "Set home refused: invalid location");
                            return DENIED;
                        }
                    }
                };
                match self.backend.set_home(now, target) {
                    Ok(()) => {
                        self.send_now(now, id::HOME_POSITION, None);
                        ACCEPTED
                    }
                    Err(r) => self.refused("Set home refused", &r),
                }
            }
            MAV_CMD_DO_REPOSITION => self.reposition(now, c),
            MAV_CMD_SET_MESSAGE_INTERVAL => {
                let Some(msg_id) = whole(c.p[0], u32::MAX) else {
                    return DENIED;
                };
                match self.streams.set_interval(now, msg_id, c.p[1]) {
                    Ok(()) => ACCEPTED,
                    Err(RateError::NotStreamed) => UNSUPPORTED,
                    Err(RateError::BadInterval) => DENIED,
                }
            }
            MAV_CMD_GET_MESSAGE_INTERVAL => {
                let Some(msg_id) = whole(c.p[0], u16::MAX as u32) else {
                    return DENIED;
                };
                let interval_us = match self.streams.interval_of(msg_id, self.backend.params()) {
                    Ok(Some(s)) => (s * 1e6).round() as i32,
                    Ok(None) => -1,
                    Err(_) => 0,
                };
                self.send(
                    MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
                        interval_us,
                        message_id: msg_id as u16,
                    }),
                    Some(from),
                );
                ACCEPTED
            }
            MAV_CMD_REQUEST_MESSAGE => {
                let Some(msg_id) = whole(c.p[0], u32::MAX) else {
                    return DENIED;
                };
                if !telemetry::is_known(msg_id) {
                    return UNSUPPORTED;
                }
                if self.send_now(now, msg_id, Some(from)) {
                    ACCEPTED
                } else {
                    FAILED // known, but no data yet (no home, no echosounder)
                }
            }
            MAV_CMD_GET_HOME_POSITION => {
                if self.send_now(now, id::HOME_POSITION, Some(from)) {
                    ACCEPTED
                } else {
                    self.text(Severity::Warning, "Home position is not set yet");
                    FAILED
                }
            }
            MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                self.send_now(now, id::AUTOPILOT_VERSION, Some(from));
                ACCEPTED
            }
            MAV_CMD_REQUEST_PROTOCOL_VERSION => {
                self.send_now(now, id::PROTOCOL_VERSION, Some(from));
                ACCEPTED
            }
            MAV_CMD_PREFLIGHT_STORAGE => self.preflight_storage(now, c),
            _ => UNSUPPORTED,
        }
    }

    /// Sends message `msg_id` built from the state at `now`; false when the
    /// vehicle has no data for it.
    fn send_now(&mut self, now: f64, msg_id: u32, to: Option<Origin>) -> bool {
        let snap = self.backend.snapshot(now);
        let cx = self.context(now);
        let msgs = telemetry::build(msg_id, &snap, &cx);
        let any = !msgs.is_empty();
        for m in msgs {
            self.send(m, to);
        }
        any
    }

    fn arm_disarm(&mut self, now: f64, c: &Cmd) -> MavResult {
        let force = c.p[1] == FORCE_MAGIC;
        let armed = self.backend.snapshot(now).armed;
        if c.p[0] == 1.0 {
            if armed {
                return ACCEPTED;
            }
            match self.backend.arm(now, force) {
                Ok(()) => {
                    self.explain(Severity::Info, "Armed", "Armed");
                    ACCEPTED
                }
                Err(r) => {
                    // ArduPilot's wording, which operators know.
                    let text = if r.reason.starts_with("PreArm") {
                        r.reason.clone()
                    } else {
                        format!("PreArm: {}", r.reason)
                    };
                    self.explain(Severity::Critical, &text, &r.reason);
                    result_of(&r)
                }
            }
        } else if c.p[0] == 0.0 {
            if !armed {
                return ACCEPTED;
            }
            match self.backend.disarm(now, force) {
                Ok(()) => {
                    self.explain(Severity::Info, "Disarmed", "Disarmed");
                    ACCEPTED
                }
                Err(r) => self.refused("Disarm refused", &r),
            }
        } else {
            DENIED
        }
    }

    fn change_mode(&mut self, now: f64, mode: u32) -> MavResult {
        let Some(name) = modes::name(mode) else {
            self.text(Severity::Warning, &format!("Unknown mode {mode}"));
            return FAILED;
        };
        if self.backend.snapshot(now).custom_mode == mode {
            return ACCEPTED;
        }
        match self.backend.set_mode(now, mode) {
            Ok(()) => ACCEPTED,
            Err(r) => self.refused(&format!("Mode change to {name} failed"), &r),
        }
    }

    fn set_current(&mut self, now: f64, seq: u16) -> MavResult {
        match self.backend.set_mission_current(now, seq) {
            Ok(()) => {
                // MAVSDK waits for MISSION_CURRENT with the new seq.
                self.sync_mission(now);
                match self.mission.as_ref().and_then(|m| m.mission_current()) {
                    Some(m) => self.send(m, None),
                    None => {
                        self.send_now(now, id::MISSION_CURRENT, None);
                    }
                }
                ACCEPTED
            }
            Err(r) => self.refused("Set current item refused", &r),
        }
    }

    fn reposition(&mut self, now: f64, c: &Cmd) -> MavResult {
        let Some(mut target) = c.location() else {
            self.text(Severity::Warning, "Reposition refused: invalid location");
            return DENIED;
        };
        let snap = self.backend.snapshot(now);
        if !c.p[6].is_finite() {
            target.alt_m = snap.position.map_or(0.0, |p| p.geo.alt_m);
        }
        if snap.custom_mode != modes::GUIDED {
            let flags = if c.p[1].is_finite() && c.p[1] >= 0.0 {
                c.p[1] as u32
            } else {
                0
            };
            if flags & REPOSITION_CHANGE_MODE == 0 {
                self.text(Severity::Warning, "Reposition refused: not in GUIDED");
                return DENIED;
            }
            if let Err(r) = self.backend.set_mode(now, modes::GUIDED) {
                return self.refused("Mode change to GUIDED failed", &r);
            }
        }
        let speed = (c.p[0].is_finite() && c.p[0] > 0.0).then_some(f64::from(c.p[0]));
        match self.backend.guided_goto(now, target, speed) {
            Ok(()) => ACCEPTED,
            Err(r) => self.refused("Reposition refused", &r),
        }
    }

    fn preflight_storage(&mut self, now: f64, c: &Cmd) -> MavResult {
        match c.p[0] {
            // Read: memory already holds what was last saved.
            0.0 => ACCEPTED,
            // Write: every accepted set is saved already; save again on request.
            1.0 => {
                self.events.push_back(VehicleEvent::ParamsChanged);
                ACCEPTED
            }
            // Reset every parameter to its default.
            2.0 => {
                let defaults: Vec<(&'static str, f32)> = self
                    .backend
                    .params()
                    .iter()
                    .map(|(d, _)| (d.name, d.default))
                    .collect();
                for (name, v) in defaults {
                    if let Err(e) = self.backend.set_param(now, name, v) {
                        self.text(Severity::Error, &format!("Reset of {name} failed: {e}"));
                        return FAILED;
                    }
                }
                self.events.push_back(VehicleEvent::ParamsChanged);
                self.text(Severity::Warning, "All parameters reset to defaults");
                ACCEPTED
            }
            _ => DENIED,
        }
    }

    /// SET_MODE (pymavlink's `set_mode` for ArduPilot): answered, as
    /// ArduPilot does, with a COMMAND_ACK for DO_SET_MODE.
    pub(super) fn set_mode_message(&mut self, now: f64, from: Origin, m: &SET_MODE_DATA) {
        let result = if m
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        {
            self.change_mode(now, m.custom_mode)
        } else {
            self.text(
                Severity::Warning,
                "Mode change refused: only custom (Rover) modes are supported",
            );
            UNSUPPORTED
        };
        self.ack(from, SET_MODE_ACK_COMMAND, result);
    }

    /// MISSION_SET_CURRENT (MAVSDK): no ACK in the protocol; MISSION_CURRENT
    /// with the new seq confirms, a STATUSTEXT explains a refusal.
    pub(super) fn mission_set_current(&mut self, now: f64, _from: Origin, seq: u16) {
        self.set_current(now, seq);
    }
}
