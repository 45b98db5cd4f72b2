//! GUIDED (15): go to a commanded point along the line from where the boat
//! was when it got the command (so ILOS cancels a current on the way), then
//! keep station there. Without a point it keeps station where it entered.

use super::loiter::StationKeeper;
use super::{
    Demand, EntryContext, Mode, ModeBehaviour, ModeContext, ModeDef, ModeSettings, Refusal,
};
use crate::autopilot::Severity;
use crate::guidance::{switching, Target};
use nalgebra::Vector2;

pub const DEF: ModeDef = ModeDef {
    mode: Mode::Guided,
    name: "GUIDED",
    needs_position: true,
    enter,
};

fn enter(cx: &mut EntryContext<'_>) -> Result<Box<dyn ModeBehaviour>, Refusal> {
    let p = cx.pos.unwrap_or_else(Vector2::zeros);
    Ok(Box::new(Guided::new(p, cx.settings)))
}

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

impl ModeBehaviour for Guided {
    fn mode(&self) -> Mode {
        Mode::Guided
    }

    fn demand(&mut self, cx: &mut ModeContext<'_>) -> Demand {
        let Some(p) = cx.pos() else {
            return Demand::Stop;
        };
        let speed = cx.guided_speed.unwrap_or(cx.settings.wp_speed);
        let (d, reached) = Guided::demand(self, p, speed, cx.settings);
        if reached {
            cx.text(Severity::Info, "Reached destination");
        }
        d
    }

    fn goto(&mut self, from: Vector2<f64>, to: Vector2<f64>) -> bool {
        Guided::goto(self, from, to);
        true
    }
}
