//! When is a waypoint reached? Inside its acceptance radius, or once the boat
//! has passed the line through the waypoint normal to the path (the along-track
//! distance exceeds the path length). The second rule is what keeps a boat
//! that misses the circle from turning back to circle the waypoint forever.

use super::los::path_errors;
use nalgebra::Vector2;

/// Why a waypoint counts as reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reached {
    /// Within the acceptance radius.
    Radius,
    /// Past the waypoint's normal.
    PassedNormal,
}

/// Decides whether the boat at `p` has reached `to` on the path from `from`
/// (north, east m) with acceptance radius `radius_m`.
pub fn reached(
    from: Vector2<f64>,
    to: Vector2<f64>,
    p: Vector2<f64>,
    radius_m: f64,
) -> Option<Reached> {
    if (p - to).norm() <= radius_m {
        return Some(Reached::Radius);
    }
    let pe = path_errors(from, to, p);
    if pe.length_m > 1e-3 && pe.along_m >= pe.length_m {
        return Some(Reached::PassedNormal);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(n: f64, e: f64) -> Vector2<f64> {
        Vector2::new(n, e)
    }

    #[test]
    fn inside_the_radius() {
        let r = reached(v(0.0, 0.0), v(100.0, 0.0), v(98.5, 0.5), 2.0);
        assert_eq!(r, Some(Reached::Radius));
    }

    #[test]
    fn past_the_normal_though_far_to_the_side() {
        let r = reached(v(0.0, 0.0), v(100.0, 0.0), v(100.1, 15.0), 2.0);
        assert_eq!(r, Some(Reached::PassedNormal));
    }

    #[test]
    fn short_of_the_waypoint_and_outside_the_radius() {
        assert_eq!(reached(v(0.0, 0.0), v(100.0, 0.0), v(97.0, 0.0), 2.0), None);
        assert_eq!(reached(v(0.0, 0.0), v(100.0, 0.0), v(99.9, 5.0), 2.0), None);
    }

    #[test]
    fn a_zero_length_path_is_reached_by_radius_only() {
        assert_eq!(reached(v(5.0, 5.0), v(5.0, 5.0), v(50.0, 5.0), 2.0), None);
        assert_eq!(
            reached(v(5.0, 5.0), v(5.0, 5.0), v(6.0, 5.0), 2.0),
            Some(Reached::Radius)
        );
    }
}
