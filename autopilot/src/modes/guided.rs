//! GUIDED (15): go to a commanded point along the line from where the boat
//! was when it got the command (so ILOS cancels a current on the way), then
//! keep station there. Without a point it keeps station where it entered.

use super::loiter::StationKeeper;
use super::{Demand, ModeSettings};
use crate::guidance::{switching, Target};
use nalgebra::Vector2;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Going { from: Vector2<f64> },
    Keeping(StationKeeper),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Guided {
    target: Vector2<f64>,
    phase: Phase,
}

impl Guided {
    /// Entry without a target: keep station at `pos`.
    pub fn new(pos: Vector2<f64>, s: &ModeSettings) -> Self {
        Self {
            target: pos,
            phase: Phase::Keeping(StationKeeper::new(pos, s.loiter_radius_m, s.loiter_speed)),
        }
    }

    /// A new point to go to, from `pos`.
    pub fn goto(&mut self, pos: Vector2<f64>, target: Vector2<f64>) {
        self.target = target;
        self.phase = Phase::Going { from: pos };
    }

    pub fn target(&self) -> Vector2<f64> {
        self.target
    }

    /// True once the point has been reached.
    pub fn arrived(&self) -> bool {
        matches!(self.phase, Phase::Keeping(_))
    }

    /// The demand now; `speed` is the speed to sail at, m/s. Returns true as
    /// the second value on the step the point is reached.
    pub fn demand(&mut self, pos: Vector2<f64>, speed: f64, s: &ModeSettings) -> (Demand, bool) {
        let mut reached_now = false;
        if let Phase::Going { from } = self.phase {
            if switching::reached(from, self.target, pos, s.wp_radius_m).is_some() {
                self.phase = Phase::Keeping(StationKeeper::new(
                    self.target,
                    s.loiter_radius_m,
                    s.loiter_speed,
                ));
                reached_now = true;
            }
        }
        let d = match &mut self.phase {
            Phase::Going { from } => Demand::Track(Target::Line {
                from: *from,
                to: self.target,
                speed,
            }),
            Phase::Keeping(k) => k.update(pos),
        };
        (d, reached_now)
    }
}
