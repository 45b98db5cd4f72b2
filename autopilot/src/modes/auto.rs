//! AUTO (10): run the mission. The [`MissionExecutor`] decides what to do;
//! this mode turns its demand into guidance targets, and keeps station for
//! loiter items, for hold times and after the mission (MIS_DONE_BEHAVE).

use super::loiter::StationKeeper;
use super::{Demand, ModeSettings};
use crate::exec::{ExecContext, MissionExecutor, NavDemand};
use crate::guidance::Target;
use nalgebra::Vector2;

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Auto {
    keeper: Option<StationKeeper>,
}

impl Auto {
    pub fn demand(
        &mut self,
        exec: &mut MissionExecutor,
        ctx: &ExecContext,
        s: &ModeSettings,
    ) -> Demand {
        match exec.step(ctx) {
            NavDemand::Line {
                from, to, speed, ..
            } => {
                self.keeper = None;
                Demand::Track(Target::Line { from, to, speed })
            }
            NavDemand::Loiter { center, radius_m } => self.keep(center, radius_m, s, ctx.pos),
            NavDemand::Finished if s.done_loiter => {
                let center = self.keeper.map_or(ctx.pos, |k| k.center);
                self.keep(center, s.loiter_radius_m, s, ctx.pos)
            }
            NavDemand::Finished => Demand::Stop,
        }
    }

    fn keep(
        &mut self,
        center: Vector2<f64>,
        radius_m: f64,
        s: &ModeSettings,
        pos: Vector2<f64>,
    ) -> Demand {
        let same = matches!(self.keeper, Some(k) if (k.center - center).norm() < 1e-6 && k.radius_m == radius_m);
        if !same {
            self.keeper = Some(StationKeeper::new(center, radius_m, s.loiter_speed));
        }
        self.keeper.as_mut().map_or(Demand::Stop, |k| k.update(pos))
    }
}
