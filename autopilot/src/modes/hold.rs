//! HOLD (4): both propellers stopped. The boat drifts; this is also what the
//! autopilot falls back to when a mode loses its position estimate.

use super::{Demand, EntryContext, Mode, ModeBehaviour, ModeContext, ModeDef, Refusal};

pub const DEF: ModeDef = ModeDef {
    mode: Mode::Hold,
    name: "HOLD",
    needs_position: false,
    enter,
};

fn enter(_: &mut EntryContext<'_>) -> Result<Box<dyn ModeBehaviour>, Refusal> {
    Ok(Box::new(Hold))
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Hold;

impl ModeBehaviour for Hold {
    fn mode(&self) -> Mode {
        Mode::Hold
    }

    fn demand(&mut self, _: &mut ModeContext<'_>) -> Demand {
        Demand::Stop
    }
}
