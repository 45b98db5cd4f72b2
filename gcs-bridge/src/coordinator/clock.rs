//! The fleet's clock, taken from the boats: what moves the fleet (the
//! virtual leader, a silent boat's timeout, the 1 Hz slot and command
//! rounds) runs on the boats' time, never on the host's wall clock, so
//! that a fleet simulated at four times real time (`sitl run --speedup 4`)
//! is driven exactly as a real one.
//!
//! Each boat stamps its telemetry with `time_boot_ms` (GLOBAL_POSITION_INT,
//! ATTITUDE, SYSTEM_TIME, FLEET_FORMATION_STATUS). A boat's clock is lined
//! up with the fleet's when it is first heard (a boat that booted later
//! starts at the fleet's time, not at zero), and the fleet's time is the
//! latest of the boats' lined-up clocks: it advances as fast as the boats'
//! own time does, stands still while no boat is heard, and never goes back.
//! A boat whose clock jumps back (it rebooted) is lined up again.

use std::collections::BTreeMap;

/// A boat's clock going back by more than this is a reboot, s.
const REBOOT_JUMP_S: f64 = 1.0;

/// See the module documentation.
#[derive(Debug, Clone, Default)]
pub struct FleetClock {
    now: Option<f64>,
    /// Per boat: its last `time_boot` (s) and its offset to fleet time.
    boats: BTreeMap<u8, (f64, f64)>,
}

impl FleetClock {
    /// Fleet time, s; `None` until a boat's time has been heard.
    pub fn now(&self) -> Option<f64> {
        self.now
    }

    /// Boat `system_id` said its time since boot is `boot_s`; returns the
    /// fleet time after it.
    pub fn observe(&mut self, system_id: u8, boot_s: f64) -> f64 {
        if !boot_s.is_finite() {
            return self.now.unwrap_or(0.0);
        }
        let now = self.now;
        let entry = self
            .boats
            .entry(system_id)
            .or_insert((boot_s, now.map_or(0.0, |t| t - boot_s)));
        if boot_s < entry.0 - REBOOT_JUMP_S {
            *entry = (boot_s, now.map_or(0.0, |t| t - boot_s));
        }
        entry.0 = entry.0.max(boot_s);
        let t = entry.0 + entry.1;
        let fleet = now.map_or(t, |n| n.max(t));
        self.now = Some(fleet);
        fleet
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fleet_time_follows_the_boats_lines_up_late_boots_and_never_goes_back() {
        let mut c = FleetClock::default();
        assert_eq!(c.now(), None);
        assert_eq!(c.observe(1, 10.0), 10.0);
        assert_eq!(c.observe(2, 10.0), 10.0);
        assert_eq!(c.observe(1, 10.5), 10.5);
        // A message of boat 2 that was delayed does not move time back.
        assert_eq!(c.observe(2, 10.2), 10.5);
        // A boat booted an hour later starts at fleet time.
        assert_eq!(c.observe(3, 2.0), 10.5);
        assert_eq!(c.observe(3, 3.0), 11.5);
        // Boat 1 rebooted: lined up again, time goes on.
        assert_eq!(c.observe(1, 0.1), 11.5);
        assert_eq!(c.observe(1, 0.6), 12.0);
        // Four times real time is four times as fast: only the boats count.
        let mut fast = FleetClock::default();
        for k in 0..=40 {
            fast.observe(1, f64::from(k) * 0.25);
        }
        assert_eq!(fast.now(), Some(10.0));
    }
}
