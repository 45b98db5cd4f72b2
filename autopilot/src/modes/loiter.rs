//! LOITER (5): keep position inside a radius. An under-actuated boat cannot
//! hold a point against the wind or a current without circling it, so it
//! station-keeps the way a skipper does: propellers stopped while it drifts
//! near the point, and once it has drifted [`DEPART_FRACTION`] of the radius
//! away, sail back towards the point until well inside again
//! ([`ARRIVE_FRACTION`] of the radius), slowing on the way in. Starting back
//! before the edge leaves room for turning round while the drift goes on.

use super::{Demand, EntryContext, Mode, ModeBehaviour, ModeContext, ModeDef, Refusal};
use crate::guidance::Target;
use nalgebra::Vector2;

pub const DEF: ModeDef = ModeDef {
    mode: Mode::Loiter,
    name: "LOITER",
    needs_position: true,
    enter,
};

fn enter(cx: &mut EntryContext<'_>) -> Result<Box<dyn ModeBehaviour>, Refusal> {
    let p = cx.pos.unwrap_or_else(Vector2::zeros);
    let s = cx.settings;
    Ok(Box::new(Loiter::new(p, s.loiter_radius_m, s.loiter_speed)))
}

/// Sailing back stops this close to the point, as a fraction of the radius
/// (the hysteresis that keeps the boat from hunting at the edge).
pub const ARRIVE_FRACTION: f64 = 0.3;

/// Sailing back starts this far from the point, as a fraction of the radius.
pub const DEPART_FRACTION: f64 = 0.5;

/// Station keeping around one point; also used by GUIDED, RTL and AUTO's
/// loiter items.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StationKeeper {
    /// The point, north, east m.
    pub center: Vector2<f64>,
    pub radius_m: f64,
    /// Speed to sail back at, m/s.
    pub speed: f64,
    sailing: bool,
}

impl StationKeeper {
    pub fn new(center: Vector2<f64>, radius_m: f64, speed: f64) -> Self {
        Self {
            center,
            radius_m,
            speed,
            sailing: false,
        }
    }

    /// True while sailing back to the point.
    pub fn is_sailing(&self) -> bool {
        self.sailing
    }

    pub fn update(&mut self, pos: Vector2<f64>) -> Demand {
        let d = (pos - self.center).norm();
        if d > DEPART_FRACTION * self.radius_m {
            self.sailing = true;
        } else if d < ARRIVE_FRACTION * self.radius_m {
            self.sailing = false;
        }
        if self.sailing {
            Demand::Track(Target::Point {
                at: self.center,
                velocity: Vector2::zeros(),
                speed: self.speed,
            })
        } else {
            Demand::Stop
        }
    }
}

/// LOITER keeps station where the boat was when it entered the mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Loiter {
    pub keeper: StationKeeper,
}

impl Loiter {
    pub fn new(pos: Vector2<f64>, radius_m: f64, speed: f64) -> Self {
        Self {
            keeper: StationKeeper::new(pos, radius_m, speed),
        }
    }

    pub fn demand(&mut self, pos: Vector2<f64>) -> Demand {
        self.keeper.update(pos)
    }
}

impl ModeBehaviour for Loiter {
    fn mode(&self) -> Mode {
        Mode::Loiter
    }

    fn demand(&mut self, cx: &mut ModeContext<'_>) -> Demand {
        cx.pos().map_or(Demand::Stop, |p| self.keeper.update(p))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drifts_inside_sails_back_outside_with_hysteresis() {
        let mut k = StationKeeper::new(Vector2::zeros(), 3.0, 0.5);
        assert_eq!(k.update(Vector2::new(1.5, 0.0)), Demand::Stop);
        let d = k.update(Vector2::new(2.0, 0.0));
        assert!(matches!(d, Demand::Track(Target::Point { .. })));
        // Closer but not yet near the point: keep sailing.
        assert!(matches!(k.update(Vector2::new(1.5, 0.0)), Demand::Track(_)));
        assert_eq!(k.update(Vector2::new(0.5, 0.0)), Demand::Stop);
        assert!(!k.is_sailing());
    }
}
