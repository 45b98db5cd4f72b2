//! The figures a plan is judged by, and the same for QGroundControl's
//! Survey pattern ([`super::qgc`]) on the same area, spacing and bearing.

use super::coverage;
use super::path::Path;
use super::qgc::{self, QgcSurvey};
use super::Survey;

/// One row of the comparison.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Figures {
    /// Fraction of the water (less the margin) within half a spacing of
    /// some boat's path.
    pub coverage: f64,
    /// Metres sailed, all boats together.
    pub path_m: f64,
    /// Time until the last boat is done, s.
    pub time_s: f64,
    /// Metres of path over land or holes.
    pub outside_m: f64,
}

/// The plan's figures, coverage sampled on a grid of `cell_m`.
pub fn plan_figures(s: &Survey, cell_m: f64) -> Figures {
    let boats = s.plan.boat_paths();
    Figures {
        coverage: s.coverage(cell_m).fraction(),
        path_m: boats.iter().map(Path::length).sum(),
        time_s: s.plan.survey_time_s(),
        outside_m: boats
            .iter()
            .map(|b| qgc::length_outside(&s.area, b, 0.5))
            .sum(),
    }
}

/// QGC's pattern at the plan's spacing and bearing, sailed by one vehicle
/// at the plan's cruise speed.
pub fn qgc_figures(s: &Survey, turnaround_m: f64, cell_m: f64) -> Figures {
    let q = QgcSurvey {
        spacing_m: s.plan.spacing_m,
        bearing_deg: s.plan.bearing_deg,
        turnaround_m,
    };
    let path = qgc::pattern(&s.area, &q);
    let c = coverage::coverage(
        &s.area,
        s.margin_m,
        std::slice::from_ref(&path),
        s.plan.spacing_m / 2.0,
        cell_m,
    );
    Figures {
        coverage: c.fraction(),
        path_m: path.length(),
        time_s: path.length() / s.plan.cruise_speed_m_s,
        outside_m: qgc::length_outside(&s.area, &path, 0.5),
    }
}
