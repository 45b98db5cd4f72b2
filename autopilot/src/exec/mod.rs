//! Mission execution: what the boat should do now, given the stored plan and
//! where it is. Storage and transfer live elsewhere (`mission`); this module
//! only reads a [`MissionPlan`].
//!
//! Supported items: NAV_WAYPOINT (param1 hold time s, param2 acceptance
//! radius m, 0 = WP_RADIUS), NAV_LOITER_UNLIM and NAV_LOITER_TIME (param1
//! time s, param3 radius m, 0 = LOIT_RADIUS), NAV_RETURN_TO_LAUNCH,
//! DO_CHANGE_SPEED (param2 m/s; -1 no change, -2 back to WP_SPEED),
//! DO_JUMP (param1 target seq, param2 repeat count, -1 forever), DO_SET_HOME
//! (param1 = 1 here, else the item's position) and CONDITION_DELAY (param1 s,
//! holding position at the last waypoint meanwhile; items run in sequence,
//! not in parallel with a navigation item as in ArduPilot). Anything else is
//! skipped with a warning: an unknown item never stalls a mission.
//!
//! Item 0 is home unless [`first_item_is_home`] (the mission protocol's
//! decision, shared with storage) says it is a MAVSDK first waypoint.

use crate::guidance::switching;
use mission::geo::{Geo, LocalFrame, Ned};
use mission::item::{cmd, MissionItem, MissionPlan};
use mission::protocol::first_item_is_home;
use nalgebra::Vector2;
use std::collections::VecDeque;

/// How many non-navigation items one step may run through before yielding:
/// a plan of jumps between command items cannot hang the control loop.
const MAX_ITEMS_PER_STEP: usize = 64;

/// How far along the path [`MissionExecutor::waypoints_after`] looks, m:
/// beyond the slowdown from cruise speed and the widest corner.
pub const AHEAD_MAX_M: f64 = 60.0;

/// Defaults the items fall back to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExecDefaults {
    /// WP_RADIUS, m.
    pub wp_radius_m: f64,
    /// WP_SPEED, m/s.
    pub wp_speed_m_s: f64,
    /// LOIT_RADIUS, m.
    pub loiter_radius_m: f64,
}

/// What the executor asks of the boat now (NED metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NavDemand {
    /// Sail the line `from -> to` at `speed` m/s.
    Line {
        from: Vector2<f64>,
        to: Vector2<f64>,
        radius_m: f64,
        speed: f64,
    },
    /// Keep station inside `radius_m` of `center`.
    Loiter { center: Vector2<f64>, radius_m: f64 },
    /// The mission is over (or not started).
    Finished,
}

/// Progress, for the MAVLink layer and the log.
#[derive(Debug, Clone, PartialEq)]
pub enum ExecEvent {
    /// The current item changed (MISSION_CURRENT).
    Current(u16),
    /// A navigation item was reached (MISSION_ITEM_REACHED).
    Reached(u16),
    /// The last item is done.
    Finished,
    /// DO_SET_HOME ran.
    HomeSet(Geo),
    /// DO_CHANGE_SPEED ran: the new speed, m/s.
    SpeedChanged(f64),
    /// An item could not be executed and was skipped.
    Warning(String),
}

/// Why a mission request was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ExecError {
    #[error("Mission has no navigation items")]
    NoNavItems,
    #[error("Mission item {seq} does not exist (mission has {len})")]
    NoSuchItem { seq: u16, len: usize },
}

/// Where the boat is and what the executor may need, for one step.
#[derive(Debug, Clone, Copy)]
pub struct ExecContext<'a> {
    pub now: f64,
    pub frame: &'a LocalFrame,
    /// Boat position north, east, m.
    pub pos: Vector2<f64>,
    pub home: Option<Geo>,
    pub defaults: ExecDefaults,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Arrive {
    /// Then hold position for the given seconds (0: go on at once).
    Waypoint {
        hold_s: f64,
    },
    LoiterUnlim {
        radius_m: f64,
    },
    LoiterTime {
        time_s: f64,
        radius_m: f64,
    },
    /// Home reached: go on with the next item.
    Home,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// The current item has not been started.
    Begin,
    Sailing {
        from: Vector2<f64>,
        to: Vector2<f64>,
        radius_m: f64,
        then: Arrive,
    },
    /// Keep station until `until` (forever if None), then go on.
    Station {
        center: Vector2<f64>,
        radius_m: f64,
        until: Option<f64>,
    },
    /// CONDITION_DELAY: keep station where the last waypoint was.
    Delay {
        until: f64,
    },
    Done,
}

/// Runs one mission plan.
#[derive(Debug, Clone)]
pub struct MissionExecutor {
    plan: MissionPlan,
    first: usize,
    current: usize,
    phase: Phase,
    jumps_done: Vec<u32>,
    speed_override: Option<f64>,
    /// The last waypoint reached: the start of the next line.
    last_wp: Option<Vector2<f64>>,
    /// After MISSION_SET_CURRENT: the previous navigation item, where the
    /// next line starts (the frame converts it on the next step).
    resume_from: Option<Geo>,
    events: VecDeque<ExecEvent>,
}

impl Default for MissionExecutor {
    fn default() -> Self {
        Self::new(MissionPlan::default())
    }
}

fn to_vec(frame: &LocalFrame, g: Geo) -> Vector2<f64> {
    let n = frame.to_ned(g);
    Vector2::new(n.north, n.east)
}

fn positive_or(v: f32, default: f64) -> f64 {
    if v.is_finite() && v > 0.0 {
        v as f64
    } else {
        default
    }
}

impl MissionExecutor {
    pub fn new(plan: MissionPlan) -> Self {
        let first = usize::from(first_item_is_home(&plan));
        let n = plan.items.len();
        Self {
            plan,
            first,
            current: first,
            phase: Phase::Done,
            jumps_done: vec![0; n],
            speed_override: None,
            last_wp: None,
            resume_from: None,
            events: VecDeque::new(),
        }
    }

    pub fn plan(&self) -> &MissionPlan {
        &self.plan
    }

    /// The seq of the first executable item (1 when item 0 is home).
    pub fn first_seq(&self) -> u16 {
        self.first as u16
    }

    /// The current item's seq (MISSION_CURRENT).
    pub fn current_seq(&self) -> u16 {
        self.current as u16
    }

    pub fn is_finished(&self) -> bool {
        self.phase == Phase::Done
    }

    /// The speed set by DO_CHANGE_SPEED, if any.
    pub fn speed_override(&self) -> Option<f64> {
        self.speed_override
    }

    /// Overrides the mission speed (MAV_CMD_DO_CHANGE_SPEED from the GCS).
    pub fn set_speed(&mut self, speed_m_s: f64) {
        self.speed_override = Some(speed_m_s);
    }

    /// True when the plan holds at least one item the boat can sail to.
    pub fn has_nav_items(&self) -> bool {
        self.plan.items[self.first.min(self.plan.items.len())..]
            .iter()
            .any(|it| {
                is_nav(it.command)
                    && (it.global_position().is_some() || it.command == cmd::NAV_RETURN_TO_LAUNCH)
            })
    }

    /// Starts (or restarts) the mission at its first item, jump counters
    /// cleared.
    pub fn start(&mut self) -> Result<(), ExecError> {
        if !self.has_nav_items() {
            return Err(ExecError::NoNavItems);
        }
        self.jumps_done.iter_mut().for_each(|j| *j = 0);
        self.last_wp = None;
        self.resume_from = None;
        self.goto_item(self.first);
        Ok(())
    }

    /// Continues from the current item, sailing to it from wherever the boat
    /// is (re-entering AUTO).
    pub fn resume(&mut self) -> Result<(), ExecError> {
        if !self.has_nav_items() {
            return Err(ExecError::NoNavItems);
        }
        if self.phase == Phase::Done {
            return self.start();
        }
        self.last_wp = None;
        self.resume_from = None;
        self.phase = Phase::Begin;
        Ok(())
    }

    /// Makes `seq` the current item (MISSION_SET_CURRENT). Seq 0 of a plan
    /// whose item 0 is home means its first real item, as in ArduPilot.
    ///
    /// The line to the new item starts at the navigation item before it in
    /// the plan, when there is one: a survey resumed at a line's end sails
    /// on that line rather than on a diagonal from wherever the boat is.
    pub fn set_current(&mut self, seq: u16) -> Result<(), ExecError> {
        let len = self.plan.items.len();
        if seq as usize >= len {
            return Err(ExecError::NoSuchItem { seq, len });
        }
        let i = (seq as usize).max(self.first);
        self.last_wp = None;
        self.resume_from = self.plan.items[self.first..i]
            .iter()
            .rev()
            .find(|it| is_nav(it.command))
            .and_then(|it| it.global_position());
        self.goto_item(i);
        Ok(())
    }

    pub fn poll_event(&mut self) -> Option<ExecEvent> {
        self.events.pop_front()
    }

    fn goto_item(&mut self, i: usize) {
        self.current = i;
        self.phase = Phase::Begin;
        self.events.push_back(ExecEvent::Current(i as u16));
    }

    fn advance(&mut self) {
        self.goto_item(self.current + 1);
    }

    fn finish(&mut self) {
        if self.phase != Phase::Done {
            self.phase = Phase::Done;
            self.events.push_back(ExecEvent::Finished);
        }
    }

    fn speed(&self, d: &ExecDefaults) -> f64 {
        self.speed_override.unwrap_or(d.wp_speed_m_s)
    }

    fn warn(&mut self, text: String) {
        self.events.push_back(ExecEvent::Warning(text));
    }

    /// One step: advances through reached items and returns what to do now.
    pub fn step(&mut self, ctx: &ExecContext) -> NavDemand {
        for _ in 0..MAX_ITEMS_PER_STEP {
            match self.phase {
                Phase::Done => return NavDemand::Finished,
                Phase::Begin => self.begin_item(ctx),
                Phase::Sailing {
                    from,
                    to,
                    radius_m,
                    then,
                } => {
                    let next = self.waypoints_after(ctx.frame, 1).first().copied();
                    if switching::reached_on_path(from, to, next, ctx.pos, radius_m).is_none() {
                        return NavDemand::Line {
                            from,
                            to,
                            radius_m,
                            speed: self.speed(&ctx.defaults),
                        };
                    }
                    self.events
                        .push_back(ExecEvent::Reached(self.current as u16));
                    self.last_wp = Some(to);
                    match then {
                        Arrive::Waypoint { hold_s } if hold_s > 0.0 => {
                            self.phase = Phase::Station {
                                center: to,
                                radius_m: ctx.defaults.loiter_radius_m,
                                until: Some(ctx.now + hold_s),
                            }
                        }
                        Arrive::Waypoint { .. } | Arrive::Home => self.advance(),
                        Arrive::LoiterUnlim { radius_m } => {
                            self.phase = Phase::Station {
                                center: to,
                                radius_m,
                                until: None,
                            }
                        }
                        Arrive::LoiterTime { time_s, radius_m } => {
                            self.phase = Phase::Station {
                                center: to,
                                radius_m,
                                until: Some(ctx.now + time_s),
                            }
                        }
                    }
                }
                Phase::Station {
                    center,
                    radius_m,
                    until,
                } => {
                    if until.is_some_and(|u| ctx.now >= u) {
                        self.advance();
                    } else {
                        return NavDemand::Loiter { center, radius_m };
                    }
                }
                Phase::Delay { until } => {
                    if ctx.now >= until {
                        self.advance();
                    } else {
                        return NavDemand::Loiter {
                            center: self.last_wp.unwrap_or(ctx.pos),
                            radius_m: ctx.defaults.loiter_radius_m,
                        };
                    }
                }
            }
        }
        // Too many command items in one step: keep station and go on next step.
        NavDemand::Loiter {
            center: self.last_wp.unwrap_or(ctx.pos),
            radius_m: ctx.defaults.loiter_radius_m,
        }
    }

    /// The waypoints the boat sails through, without stopping, after the end
    /// of the line it sails now (NED m), at most `max` of them and no
    /// further than [`AHEAD_MAX_M`] along the path: the navigation items
    /// that follow the current one, command items that change no course
    /// (DO_CHANGE_SPEED, DO_SET_HOME, unsupported ones) passed over. The
    /// list ends at a waypoint with a hold time, a loiter (both included),
    /// a return to launch, a jump or a delay (excluded). Empty unless the
    /// boat sails to a waypoint it goes on from at once.
    pub fn waypoints_after(&self, frame: &LocalFrame, max: usize) -> Vec<Vector2<f64>> {
        self.path_ahead(frame, max).0
    }

    /// [`Self::waypoints_after`], and whether the boat stops at the last
    /// point of it (the current waypoint when the list is empty): the
    /// mission's end, a hold time, a loiter or a delay. A path cut short by
    /// `max` or [`AHEAD_MAX_M`], or ending at a jump or a return to launch,
    /// does not stop there.
    pub fn path_ahead(&self, frame: &LocalFrame, max: usize) -> (Vec<Vector2<f64>>, bool) {
        let mut out = Vec::new();
        let Phase::Sailing {
            to,
            then: Arrive::Waypoint { hold_s },
            ..
        } = self.phase
        else {
            return (out, false);
        };
        if hold_s > 0.0 {
            return (out, true);
        }
        if max == 0 {
            return (out, false);
        }
        let (mut last, mut dist) = (to, 0.0);
        for item in self.plan.items.iter().skip(self.current + 1) {
            let stop_after = match item.command {
                cmd::NAV_WAYPOINT => positive_or(item.param1, 0.0) > 0.0,
                cmd::NAV_LOITER_UNLIM | cmd::NAV_LOITER_TIME => true,
                cmd::CONDITION_DELAY => return (out, true),
                cmd::NAV_RETURN_TO_LAUNCH | cmd::DO_JUMP => return (out, false),
                _ => continue,
            };
            // A waypoint in a frame the executor cannot use is skipped by it.
            let Some(p) = item.global_position().map(|g| to_vec(frame, g)) else {
                continue;
            };
            dist += (p - last).norm();
            out.push(p);
            last = p;
            if stop_after {
                return (out, true);
            }
            if out.len() >= max || dist >= AHEAD_MAX_M {
                return (out, false);
            }
        }
        // The mission ends there.
        (out, true)
    }

    /// Starts the current item: a navigation item sets a phase, a command
    /// item runs at once and moves on.
    fn begin_item(&mut self, ctx: &ExecContext) {
        let Some(item) = self.plan.items.get(self.current).copied() else {
            self.finish();
            return;
        };
        let d = ctx.defaults;
        let seq = item.seq;
        let nav_target = |it: &MissionItem| it.global_position().map(|g| to_vec(ctx.frame, g));
        let from = self
            .last_wp
            .or_else(|| self.resume_from.take().map(|g| to_vec(ctx.frame, g)))
            .unwrap_or(ctx.pos);
        match item.command {
            cmd::NAV_WAYPOINT | cmd::NAV_LOITER_UNLIM | cmd::NAV_LOITER_TIME => {
                let Some(to) = nav_target(&item) else {
                    self.warn(format!(
                        "Mission item {seq}: frame {} is not supported, skipped",
                        item.frame
                    ));
                    self.advance();
                    return;
                };
                let then = match item.command {
                    cmd::NAV_WAYPOINT => Arrive::Waypoint {
                        hold_s: positive_or(item.param1, 0.0),
                    },
                    cmd::NAV_LOITER_UNLIM => Arrive::LoiterUnlim {
                        radius_m: positive_or(item.param3.abs(), d.loiter_radius_m),
                    },
                    _ => Arrive::LoiterTime {
                        time_s: positive_or(item.param1, 0.0),
                        radius_m: positive_or(item.param3.abs(), d.loiter_radius_m),
                    },
                };
                let radius_m = if item.command == cmd::NAV_WAYPOINT {
                    positive_or(item.param2, d.wp_radius_m)
                } else {
                    d.wp_radius_m
                };
                self.phase = Phase::Sailing {
                    from,
                    to,
                    radius_m,
                    then,
                };
            }
            cmd::NAV_RETURN_TO_LAUNCH => {
                let Some(home) = ctx.home else {
                    self.warn(format!(
                        "Mission item {seq}: RTL without a home position, skipped"
                    ));
                    self.advance();
                    return;
                };
                self.phase = Phase::Sailing {
                    from,
                    to: to_vec(ctx.frame, home),
                    radius_m: d.wp_radius_m,
                    then: Arrive::Home,
                };
            }
            cmd::DO_CHANGE_SPEED => {
                let s = item.param2;
                if s.is_finite() && s > 0.0 {
                    self.speed_override = Some(s as f64);
                    self.events.push_back(ExecEvent::SpeedChanged(s as f64));
                } else if s == -2.0 {
                    self.speed_override = None;
                    self.events
                        .push_back(ExecEvent::SpeedChanged(d.wp_speed_m_s));
                } else if s != -1.0 {
                    self.warn(format!("Mission item {seq}: speed {s} m/s ignored"));
                }
                self.advance();
            }
            cmd::DO_JUMP => self.jump(&item),
            cmd::DO_SET_HOME => {
                let home = if item.param1 == 1.0 {
                    Some(ctx.frame.to_geo(Ned {
                        north: ctx.pos.x,
                        east: ctx.pos.y,
                        down: 0.0,
                    }))
                } else {
                    item.global_position()
                };
                match home {
                    Some(g) => self.events.push_back(ExecEvent::HomeSet(g)),
                    None => self.warn(format!(
                        "Mission item {seq}: DO_SET_HOME without a position, skipped"
                    )),
                }
                self.advance();
            }
            cmd::CONDITION_DELAY => {
                self.phase = Phase::Delay {
                    until: ctx.now + positive_or(item.param1, 0.0),
                };
            }
            other => {
                self.warn(format!(
                    "Mission item {seq}: command {other} not supported, skipped"
                ));
                self.advance();
            }
        }
    }

    fn jump(&mut self, item: &MissionItem) {
        let i = self.current;
        let target = item.param1;
        let repeat = item.param2;
        let len = self.plan.items.len();
        let valid = target.is_finite()
            && target >= self.first as f32
            && (target as usize) < len
            && target.fract() == 0.0;
        if !valid {
            self.warn(format!(
                "Mission item {}: DO_JUMP to {target} is outside the mission, skipped",
                item.seq
            ));
            self.advance();
            return;
        }
        let forever = repeat < 0.0;
        if forever || (self.jumps_done[i] as f32) < repeat {
            self.jumps_done[i] = self.jumps_done[i].saturating_add(1);
            self.goto_item(target as usize);
        } else {
            self.advance();
        }
    }
}

/// Commands that move the boat.
fn is_nav(command: u16) -> bool {
    matches!(
        command,
        cmd::NAV_WAYPOINT
            | cmd::NAV_LOITER_UNLIM
            | cmd::NAV_LOITER_TIME
            | cmd::NAV_RETURN_TO_LAUNCH
    )
}

#[cfg(test)]
mod tests;
