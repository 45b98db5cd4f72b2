//! AUTO (10): run the mission. The [`MissionExecutor`] decides what to do;
//! this mode turns its demand into guidance targets (the line being sailed
//! and the waypoints after it, a path guidance follows through its
//! corners), and keeps station for
//! loiter items, for hold times and after the mission (MIS_DONE_BEHAVE).

use super::loiter::StationKeeper;
use super::{
    Demand, EntryContext, Mode, ModeBehaviour, ModeContext, ModeDef, ModeSettings, Refusal,
};
use crate::exec::{ExecContext, ExecDefaults, MissionExecutor, NavDemand};
use crate::guidance::path::MAX_AHEAD;
use crate::guidance::Target;
use nalgebra::Vector2;

pub const DEF: ModeDef = ModeDef {
    mode: Mode::Auto,
    name: "AUTO",
    needs_position: true,
    enter,
};

/// Entering AUTO resumes the mission where it was.
fn enter(cx: &mut EntryContext<'_>) -> Result<Box<dyn ModeBehaviour>, Refusal> {
    if cx.executor.resume().is_err() {
        return Err(Refusal::new("AUTO: mission has no navigation items"));
    }
    Ok(Box::new(Auto::default()))
}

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
                let mut ahead = [to; MAX_AHEAD];
                let (after, stop) = exec.path_ahead(ctx.frame, MAX_AHEAD - 1);
                ahead[1..=after.len()].copy_from_slice(&after);
                Demand::Track(Target::Path {
                    from,
                    ahead,
                    count: 1 + after.len(),
                    speed,
                    stop,
                })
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

impl ModeBehaviour for Auto {
    fn mode(&self) -> Mode {
        Mode::Auto
    }

    fn demand(&mut self, cx: &mut ModeContext<'_>) -> Demand {
        let (Some(p), Some(frame)) = (cx.pos(), cx.frame) else {
            return Demand::Stop;
        };
        let s = cx.settings;
        let ecx = ExecContext {
            now: cx.now,
            frame,
            pos: p,
            home: cx.home,
            defaults: ExecDefaults {
                wp_radius_m: s.wp_radius_m,
                wp_speed_m_s: s.wp_speed,
                loiter_radius_m: s.loiter_radius_m,
            },
        };
        Auto::demand(self, cx.executor, &ecx, s)
    }
}
