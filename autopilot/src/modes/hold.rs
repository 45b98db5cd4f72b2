//! HOLD (4): both propellers stopped. The boat drifts; this is also what the
//! autopilot falls back to when a mode loses its position estimate.

use super::Demand;

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Hold;

impl Hold {
    pub fn demand(&self) -> Demand {
        Demand::Stop
    }
}
