//! When is a waypoint reached? Inside its acceptance radius, or once the boat
//! has passed the line through the waypoint normal to the path (the along-track
//! distance exceeds the path length). The second rule is what keeps a boat
//! that misses the circle from turning back to circle the waypoint forever.
//!
//! On a path that turns at the waypoint ([`reached_on_path`]) a third rule
//! holds: the boat has passed the corner's bisector, the line through the
//! waypoint halfway between the two legs. A boat sailing inside a sharp
//! corner (the fillet guidance sails) crosses it in the middle of its turn,
//! though it never comes within the radius nor past the first leg's normal.

use super::los::path_errors;
use nalgebra::Vector2;

/// Why a waypoint counts as reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reached {
    /// Within the acceptance radius.
    Radius,
    /// Past the waypoint's normal.
    PassedNormal,
    /// Past the bisector of the corner at the waypoint.
    PassedBisector,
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

/// [`reached`], or, with the waypoint after `to` known (`next`, the boat
/// going on without stopping), past the bisector of the corner at `to`
/// once on the second half of the leg `from -> to` (not at a reversal,
/// a turn of more than [`super::path::REVERSAL_RAD`]).
pub fn reached_on_path(
    from: Vector2<f64>,
    to: Vector2<f64>,
    next: Option<Vector2<f64>>,
    p: Vector2<f64>,
    radius_m: f64,
) -> Option<Reached> {
    if let Some(r) = reached(from, to, p, radius_m) {
        return Some(r);
    }
    let next = next?;
    let (leg, out) = (to - from, next - to);
    if leg.norm() < 1e-3 || out.norm() < 1e-3 {
        return None;
    }
    // A reversal has no inside: the boat goes to the waypoint itself.
    let turn = (leg.x * out.y - leg.y * out.x).atan2(leg.dot(&out)).abs();
    if turn > super::path::REVERSAL_RAD {
        return None;
    }
    let mean = leg.normalize() + out.normalize();
    let pe = path_errors(from, to, p);
    if pe.along_m >= 0.5 * pe.length_m && (p - to).dot(&mean) >= 0.0 {
        return Some(Reached::PassedBisector);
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

    #[test]
    fn inside_a_sharp_corner_past_its_bisector() {
        let (from, to) = (v(0.0, 0.0), v(40.0, 0.0));
        let b = 150f64.to_radians();
        let next = v(40.0 + 40.0 * b.cos(), 40.0 * b.sin());
        // 7 m inside the vertex on the bisector's far side: neither within
        // the radius nor past the first leg's normal.
        let inside = v(34.0, 6.0);
        assert_eq!(reached(from, to, inside, 2.0), None);
        assert_eq!(
            reached_on_path(from, to, Some(next), inside, 2.0),
            Some(Reached::PassedBisector)
        );
        // Still on the first leg, short of the bisector: not reached.
        assert_eq!(
            reached_on_path(from, to, Some(next), v(30.0, 0.5), 2.0),
            None
        );
        // Without a next waypoint, or on the first half of the leg, the
        // bisector does not count.
        assert_eq!(reached_on_path(from, to, None, inside, 2.0), None);
        assert_eq!(
            reached_on_path(from, to, Some(next), v(10.0, 30.0), 2.0),
            None
        );
        // A reversal is reached by the radius or the normal only.
        assert_eq!(
            reached_on_path(from, to, Some(v(0.0, 1.0)), v(30.0, 0.5), 2.0),
            None
        );
        // A straight continuation is the normal rule.
        assert_eq!(
            reached_on_path(from, to, Some(v(80.0, 0.0)), v(40.1, 3.0), 2.0),
            Some(Reached::PassedNormal)
        );
    }
}
