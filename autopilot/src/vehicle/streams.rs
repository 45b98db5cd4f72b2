//! Which telemetry goes out when.
//!
//! Every streamed message belongs to one of ArduPilot's stream groups, whose
//! default rates are the `SR0_*` parameters (Hz). The old REQUEST_DATA_STREAM
//! (MAVProxy) changes a whole group's rate; MAV_CMD_SET_MESSAGE_INTERVAL changes
//! one message and wins over its group. Rate changes are live only (like
//! ArduPilot, which does not save them); the parameters give the start-up rates.
//!
//! The schedule is shared by every client of the vehicle: a link layer sends
//! the broadcast telemetry to all of its peers.

use crate::params::{ParamDef, ParamStore};

use super::telemetry::id;

/// A stream group, as REQUEST_DATA_STREAM numbers them (`MAV_DATA_STREAM`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Group {
    /// HEARTBEAT: 1 Hz, outside every group.
    Heartbeat,
    /// MAV_DATA_STREAM_EXTENDED_STATUS (2).
    ExtStatus,
    /// MAV_DATA_STREAM_POSITION (6).
    Position,
    /// MAV_DATA_STREAM_EXTRA1 (10).
    Extra1,
    /// MAV_DATA_STREAM_EXTRA2 (11).
    Extra2,
    /// MAV_DATA_STREAM_EXTRA3 (12).
    Extra3,
}

const GROUPS: [Group; 5] = [
    Group::ExtStatus,
    Group::Position,
    Group::Extra1,
    Group::Extra2,
    Group::Extra3,
];

impl Group {
    fn slot(self) -> Option<usize> {
        GROUPS.iter().position(|g| *g == self)
    }

    /// The rate parameter of this group.
    fn param(self) -> Option<&'static str> {
        Some(match self {
            Group::Heartbeat => return None,
            Group::ExtStatus => "SR0_EXT_STAT",
            Group::Position => "SR0_POSITION",
            Group::Extra1 => "SR0_EXTRA1",
            Group::Extra2 => "SR0_EXTRA2",
            Group::Extra3 => "SR0_EXTRA3",
        })
    }

    /// The groups a `MAV_DATA_STREAM` id selects (0 = all); ids whose
    /// messages this vehicle does not produce (raw sensors, RC) select none.
    pub fn from_stream_id(stream: u8) -> &'static [Group] {
        match stream {
            0 => &GROUPS,
            2 => &[Group::ExtStatus],
            6 => &[Group::Position],
            10 => &[Group::Extra1],
            11 => &[Group::Extra2],
            12 => &[Group::Extra3],
            _ => &[],
        }
    }
}

/// The streamed messages, their group, in ArduPilot Rover's grouping.
pub const STREAMED: &[(u32, Group)] = &[
    (id::HEARTBEAT, Group::Heartbeat),
    (id::SYS_STATUS, Group::ExtStatus),
    (id::GPS_RAW_INT, Group::ExtStatus),
    (id::MISSION_CURRENT, Group::ExtStatus),
    (id::NAV_CONTROLLER_OUTPUT, Group::ExtStatus),
    (id::EXTENDED_SYS_STATE, Group::ExtStatus),
    (id::HOME_POSITION, Group::ExtStatus),
    (id::FENCE_STATUS, Group::ExtStatus),
    (id::GLOBAL_POSITION_INT, Group::Position),
    (id::ATTITUDE, Group::Extra1),
    (id::VFR_HUD, Group::Extra2),
    (id::BATTERY_STATUS, Group::Extra3),
    (id::SYSTEM_TIME, Group::Extra3),
    (id::DISTANCE_SENSOR, Group::Extra3),
    (id::EKF_STATUS_REPORT, Group::Extra3),
];

/// Start-up stream rates (Hz; 0 = off), the telemetry port's `SR0_*`.
pub const PARAMS: &[ParamDef] = &[
    ParamDef::real("SR0_EXT_STAT", "Hz", 0.0, 50.0, 1.0, "rate of SYS_STATUS, GPS_RAW_INT, MISSION_CURRENT, NAV_CONTROLLER_OUTPUT, EXTENDED_SYS_STATE, HOME_POSITION, FENCE_STATUS"),
    ParamDef::real("SR0_POSITION", "Hz", 0.0, 50.0, 4.0, "rate of GLOBAL_POSITION_INT"),
    ParamDef::real("SR0_EXTRA1", "Hz", 0.0, 50.0, 4.0, "rate of ATTITUDE"),
    ParamDef::real("SR0_EXTRA2", "Hz", 0.0, 50.0, 4.0, "rate of VFR_HUD"),
    ParamDef::real("SR0_EXTRA3", "Hz", 0.0, 50.0, 1.0, "rate of BATTERY_STATUS, SYSTEM_TIME, DISTANCE_SENSOR, EKF_STATUS_REPORT (WATER_DEPTH goes out once per echosounder ping)"),
];

/// A rate parameter's value, or its declared default when the backend's
/// store does not carry the stream parameters.
fn rate_param(params: &ParamStore, name: &str) -> f64 {
    if params.index_of(name).is_some() {
        return f64::from(params.get(name));
    }
    PARAMS
        .iter()
        .find(|d| d.name == name)
        .map_or(0.0, |d| f64::from(d.default))
}

/// Shortest interval accepted, s (a 100 Hz cap keeps a fleet's link sane).
pub const MIN_INTERVAL_S: f64 = 0.01;

/// One message's rate override.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Override {
    /// Follow the group.
    Default,
    Stopped,
    Every(f64),
}

#[derive(Debug, Clone)]
struct Entry {
    msg_id: u32,
    group: Group,
    rate: Override,
    next_due: f64,
}

/// Why a rate change was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RateError {
    /// The vehicle does not stream this message id.
    NotStreamed,
    /// The interval is not -1, 0 or a positive number of microseconds.
    BadInterval,
}

/// The stream schedule over injected time.
#[derive(Debug, Clone)]
pub struct Streams {
    entries: Vec<Entry>,
    /// REQUEST_DATA_STREAM overrides per group, Hz (0 = stopped).
    group_hz: [Option<f64>; GROUPS.len()],
}

impl Streams {
    /// Every stream due at `now` (HEARTBEAT and the rest go out at once).
    pub fn new(now: f64) -> Self {
        Self {
            entries: STREAMED
                .iter()
                .map(|&(msg_id, group)| Entry {
                    msg_id,
                    group,
                    rate: Override::Default,
                    next_due: now,
                })
                .collect(),
            group_hz: [None; GROUPS.len()],
        }
    }

    fn group_interval(&self, g: Group, params: &ParamStore) -> Option<f64> {
        let hz = match g.slot() {
            None => 1.0,
            Some(slot) => match self.group_hz[slot] {
                Some(hz) => hz,
                None => g.param().map_or(0.0, |name| rate_param(params, name)),
            },
        };
        (hz > 0.0).then(|| (1.0 / hz).max(MIN_INTERVAL_S))
    }

    fn interval(&self, e: &Entry, params: &ParamStore) -> Option<f64> {
        match e.rate {
            Override::Default => self.group_interval(e.group, params),
            Override::Stopped => None,
            Override::Every(s) => Some(s),
        }
    }

    /// The current interval of `msg_id`, s: `Ok(None)` when stopped.
    pub fn interval_of(&self, msg_id: u32, params: &ParamStore) -> Result<Option<f64>, RateError> {
        let e = self
            .entries
            .iter()
            .find(|e| e.msg_id == msg_id)
            .ok_or(RateError::NotStreamed)?;
        Ok(self.interval(e, params))
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL: `interval_us` -1 stops, 0 restores the
    /// default, a positive value sets the interval (at least [`MIN_INTERVAL_S`]).
    pub fn set_interval(
        &mut self,
        now: f64,
        msg_id: u32,
        interval_us: f32,
    ) -> Result<(), RateError> {
        let rate = if interval_us == -1.0 {
            Override::Stopped
        } else if interval_us == 0.0 {
            Override::Default
        } else if interval_us.is_finite() && interval_us > 0.0 {
            Override::Every((f64::from(interval_us) * 1e-6).max(MIN_INTERVAL_S))
        } else {
            return Err(RateError::BadInterval);
        };
        let e = self
            .entries
            .iter_mut()
            .find(|e| e.msg_id == msg_id)
            .ok_or(RateError::NotStreamed)?;
        e.rate = rate;
        e.next_due = now;
        Ok(())
    }

    /// REQUEST_DATA_STREAM: `start` false or `hz` 0 stops the groups of
    /// `stream_id`, otherwise they run at `hz`. Per-message overrides of
    /// those groups are cleared (the newest request wins, as in ArduPilot).
    pub fn request_data_stream(&mut self, now: f64, stream_id: u8, hz: u16, start: bool) {
        let groups = Group::from_stream_id(stream_id);
        let hz = if start { f64::from(hz) } else { 0.0 };
        for g in groups {
            if let Some(slot) = g.slot() {
                self.group_hz[slot] = Some(hz);
            }
        }
        for e in &mut self.entries {
            if groups.contains(&e.group) {
                e.rate = Override::Default;
                e.next_due = now;
            }
        }
    }

    /// Message ids due at `now`, each rescheduled one interval later (or a
    /// full interval from now after a stall, so a late tick sends no burst).
    pub fn take_due(&mut self, now: f64, params: &ParamStore, out: &mut Vec<u32>) {
        for i in 0..self.entries.len() {
            let Some(iv) = self.interval(&self.entries[i], params) else {
                continue;
            };
            let e = &mut self.entries[i];
            if e.next_due <= now {
                out.push(e.msg_id);
                e.next_due += iv;
                if e.next_due <= now {
                    e.next_due = now + iv;
                }
            }
        }
    }

    /// The earliest time any stream is due.
    pub fn poll_timeout(&self, params: &ParamStore) -> Option<f64> {
        self.entries
            .iter()
            .filter(|e| self.interval(e, params).is_some())
            .map(|e| e.next_due)
            .min_by(f64::total_cmp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn store() -> ParamStore {
        ParamStore::new([PARAMS])
    }

    fn count(s: &mut Streams, p: &ParamStore, msg: u32, t0: f64, t1: f64, dt: f64) -> usize {
        let mut n = 0;
        let mut t = t0;
        let mut out = Vec::new();
        while t < t1 {
            out.clear();
            s.take_due(t, p, &mut out);
            n += out.iter().filter(|&&m| m == msg).count();
            t += dt;
        }
        n
    }

    #[test]
    fn default_rates_follow_the_sr0_parameters() {
        let p = store();
        let mut s = Streams::new(0.0);
        assert_eq!(count(&mut s, &p, id::HEARTBEAT, 0.0, 10.0, 0.001), 10);
        let mut s = Streams::new(0.0);
        assert_eq!(
            count(&mut s, &p, id::GLOBAL_POSITION_INT, 0.0, 10.0, 0.001),
            40
        );
        let mut s = Streams::new(0.0);
        assert_eq!(count(&mut s, &p, id::BATTERY_STATUS, 0.0, 10.0, 0.001), 10);
    }

    #[test]
    fn set_message_interval_overrides_stops_and_restores() {
        let p = store();
        let mut s = Streams::new(0.0);
        s.set_interval(0.0, id::ATTITUDE, 50_000.0).unwrap();
        assert_eq!(count(&mut s, &p, id::ATTITUDE, 0.0, 1.0, 0.001), 20);
        s.set_interval(1.0, id::ATTITUDE, -1.0).unwrap();
        assert_eq!(count(&mut s, &p, id::ATTITUDE, 1.0, 2.0, 0.001), 0);
        assert_eq!(s.interval_of(id::ATTITUDE, &p), Ok(None));
        s.set_interval(2.0, id::ATTITUDE, 0.0).unwrap();
        assert_eq!(s.interval_of(id::ATTITUDE, &p), Ok(Some(0.25)));
        assert_eq!(s.set_interval(2.0, 9999, 1e6), Err(RateError::NotStreamed));
        assert_eq!(
            s.set_interval(2.0, id::ATTITUDE, -5.0),
            Err(RateError::BadInterval)
        );
    }

    #[test]
    fn request_data_stream_sets_whole_groups() {
        let p = store();
        let mut s = Streams::new(0.0);
        s.request_data_stream(0.0, 12, 10, true);
        assert_eq!(count(&mut s, &p, id::BATTERY_STATUS, 0.0, 1.0, 0.001), 10);
        assert_eq!(count(&mut s, &p, id::SYSTEM_TIME, 1.0, 2.0, 0.001), 10);
        s.request_data_stream(2.0, 0, 0, false);
        assert_eq!(count(&mut s, &p, id::ATTITUDE, 2.0, 3.0, 0.001), 0);
        // HEARTBEAT belongs to no group and keeps going.
        assert_eq!(count(&mut s, &p, id::HEARTBEAT, 3.0, 5.0, 0.001), 2);
    }

    #[test]
    fn a_stall_does_not_cause_a_burst() {
        let p = store();
        let mut s = Streams::new(0.0);
        let mut out = Vec::new();
        s.take_due(0.0, &p, &mut out);
        out.clear();
        s.take_due(100.0, &p, &mut out);
        assert_eq!(out.iter().filter(|&&m| m == id::HEARTBEAT).count(), 1);
        assert_eq!(s.poll_timeout(&p), Some(100.25));
    }
}
