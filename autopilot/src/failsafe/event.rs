//! Rover's failsafe event (`Rover::failsafe_trigger`), as a value: each
//! source sets or clears its bit every step; when a bit is first set the
//! clock starts; once some bit has stood for longer than FS_TIMEOUT, and
//! the boat is neither in RTL nor in HOLD, the event triggers once (the
//! caller takes the action) and stays triggered until every bit clears,
//! which is told as "Cleared". The mode is not given back on recovery.

use super::FailsafeSettings;
use crate::modes::Mode;

/// What sets a bit of the event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// No heartbeat from SYSID_MYGCS for FS_GCS_TIMEOUT.
    Gcs,
}

impl Source {
    fn bit(self) -> u8 {
        match self {
            Source::Gcs => 1,
        }
    }

    /// The name in the operator's texts ("GCS Failsafe").
    pub fn name(self) -> &'static str {
        match self {
            Source::Gcs => "GCS",
        }
    }
}

/// A change the caller must act on or tell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transition {
    /// Take the failsafe action now.
    Triggered { name: &'static str },
    /// Every condition has ended after the event had triggered.
    Cleared { name: &'static str },
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FailsafeEvent {
    bits: u8,
    triggered: u8,
    /// When the first bit of the current event was set, s.
    start: f64,
}

impl FailsafeEvent {
    /// Sets (`on`) or clears `source`'s bit at `now`, in `mode`.
    pub fn update(
        &mut self,
        now: f64,
        source: Source,
        on: bool,
        mode: Mode,
        s: &FailsafeSettings,
    ) -> Option<Transition> {
        let old = self.bits;
        if on {
            self.bits |= source.bit();
        } else {
            self.bits &= !source.bit();
        }
        if old == 0 && self.bits != 0 {
            self.start = now;
        }
        let mut t = None;
        if self.triggered != 0 && self.bits == 0 {
            t = Some(Transition::Cleared {
                name: source.name(),
            });
        }
        self.triggered &= self.bits;
        if self.triggered == 0
            && self.bits != 0
            && now - self.start > s.timeout_s
            && mode != Mode::Rtl
            && mode != Mode::Hold
        {
            self.triggered = self.bits;
            t = Some(Transition::Triggered {
                name: source.name(),
            });
        }
        t
    }

    /// Some condition holds now.
    pub fn active(&self) -> bool {
        self.bits != 0
    }

    pub fn triggered(&self, source: Source) -> bool {
        self.triggered & source.bit() != 0
    }
}
