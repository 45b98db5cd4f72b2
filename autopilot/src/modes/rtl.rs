//! RTL (11): sail the line from where the mode was entered to home at
//! RTL_SPEED, then keep station at home within LOIT_RADIUS.

use super::loiter::StationKeeper;
use super::{
    Demand, EntryContext, Mode, ModeBehaviour, ModeContext, ModeDef, ModeSettings, Refusal,
};
use crate::autopilot::Severity;
use crate::guidance::{switching, Target};
use nalgebra::Vector2;

pub const DEF: ModeDef = ModeDef {
    mode: Mode::Rtl,
    name: "RTL",
    needs_position: true,
    enter,
};

fn enter(cx: &mut EntryContext<'_>) -> Result<Box<dyn ModeBehaviour>, Refusal> {
    let Some(home) = cx.home else {
        return Err(Refusal::new("RTL: home position not set"));
    };
    let p = cx.pos.unwrap_or_else(Vector2::zeros);
    Ok(Box::new(Rtl::new(p, home)))
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Returning { from: Vector2<f64> },
    AtHome(StationKeeper),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rtl {
    home: Vector2<f64>,
    phase: Phase,
}

impl Rtl {
    pub fn new(pos: Vector2<f64>, home: Vector2<f64>) -> Self {
        Self {
            home,
            phase: Phase::Returning { from: pos },
        }
    }

    pub fn home(&self) -> Vector2<f64> {
        self.home
    }

    pub fn at_home(&self) -> bool {
        matches!(self.phase, Phase::AtHome(_))
    }

    /// The demand now, and true on the step home is reached.
    pub fn demand(&mut self, pos: Vector2<f64>, s: &ModeSettings) -> (Demand, bool) {
        let mut reached_now = false;
        if let Phase::Returning { from } = self.phase {
            if switching::reached(from, self.home, pos, s.wp_radius_m).is_some() {
                self.phase = Phase::AtHome(StationKeeper::new(
                    self.home,
                    s.loiter_radius_m,
                    s.loiter_speed,
                ));
                reached_now = true;
            }
        }
        let d = match &mut self.phase {
            Phase::Returning { from } => Demand::Track(Target::Line {
                from: *from,
                to: self.home,
                speed: s.rtl_speed,
            }),
            Phase::AtHome(k) => k.update(pos),
        };
        (d, reached_now)
    }
}

impl ModeBehaviour for Rtl {
    fn mode(&self) -> Mode {
        Mode::Rtl
    }

    fn demand(&mut self, cx: &mut ModeContext<'_>) -> Demand {
        let Some(p) = cx.pos() else {
            return Demand::Stop;
        };
        let (d, reached) = Rtl::demand(self, p, cx.settings);
        if reached {
            cx.text(Severity::Info, "Reached home");
        }
        d
    }
}
