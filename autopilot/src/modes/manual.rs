//! MANUAL (0): the operator's throttle and steering go straight to the
//! allocation, as fractions of the surge force and yaw moment available.
//! Input outside -1..1 is clamped; NaN counts as 0.

use super::{Demand, EntryContext, Mode, ModeBehaviour, ModeContext, ModeDef, Refusal};

pub const DEF: ModeDef = ModeDef {
    mode: Mode::Manual,
    name: "MANUAL",
    needs_position: false,
    enter,
};

/// Entering MANUAL forgets the last stick input: the boat starts stopped.
fn enter(cx: &mut EntryContext<'_>) -> Result<Box<dyn ModeBehaviour>, Refusal> {
    *cx.manual = Manual::default();
    Ok(Box::new(ManualMode))
}

/// MANUAL as a mode: the facade keeps the stick input ([`Manual`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ManualMode;

impl ModeBehaviour for ManualMode {
    fn mode(&self) -> Mode {
        Mode::Manual
    }

    fn demand(&mut self, cx: &mut ModeContext<'_>) -> Demand {
        cx.manual.demand()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Manual {
    throttle: f64,
    steering: f64,
}

fn unit(x: f64) -> f64 {
    if x.is_nan() {
        0.0
    } else {
        x.clamp(-1.0, 1.0)
    }
}

impl Manual {
    /// Throttle (-1 full astern .. 1 full ahead) and steering (-1 port .. 1
    /// starboard).
    pub fn set_input(&mut self, throttle: f64, steering: f64) {
        self.throttle = unit(throttle);
        self.steering = unit(steering);
    }

    pub fn demand(&self) -> Demand {
        Demand::Direct {
            throttle: self.throttle,
            steering: self.steering,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn input_is_clamped_and_nan_is_zero() {
        let mut m = Manual::default();
        m.set_input(3.0, f64::NAN);
        assert_eq!(
            m.demand(),
            Demand::Direct {
                throttle: 1.0,
                steering: 0.0
            }
        );
    }
}
