//! How far a track leaves the water it was given: outside the area's
//! outer ring, or inside one of its holes (a pier, a pontoon).
//!
//! [`outside_m`] is the distance of one point from the water (0 inside);
//! [`Outside`] counts a track's samples, the share of them outside and
//! the farthest one out, with its time and place.

use crate::survey::area::{Area, P2};

/// How far `p` (`[east, north]`, m, in the area's plane) is outside the
/// area's water, m: its distance to the nearest boundary edge when it is
/// outside every outer ring or inside a hole, 0 inside (a point on the
/// boundary is 0 either way).
pub fn outside_m(area: &Area, p: P2) -> f64 {
    if area.contains(p) {
        0.0
    } else {
        area.boundary_distance(p)
    }
}

/// A track's samples against an area.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Outside {
    /// Samples taken.
    pub samples: usize,
    /// Samples outside the water (farther out than 0).
    pub outside: usize,
    /// The farthest any sample was outside, m (0 when none was).
    pub max_m: f64,
    /// The farthest sample outside: (time s, `[east, north]`); `None` when
    /// none was.
    pub farthest: Option<(f64, P2)>,
}

impl Outside {
    /// Counts the sample `p` at time `t`; returns how far it is outside, m.
    pub fn add(&mut self, area: &Area, t: f64, p: P2) -> f64 {
        let d = outside_m(area, p);
        self.samples += 1;
        if d > 0.0 {
            self.outside += 1;
            if d > self.max_m {
                self.max_m = d;
                self.farthest = Some((t, p));
            }
        }
        d
    }

    /// The share of the samples outside, 0..1 (`None` before any sample).
    pub fn share(&self) -> Option<f64> {
        (self.samples > 0).then(|| self.outside as f64 / self.samples as f64)
    }

    /// These samples and `other`'s together (a fleet's from its boats').
    pub fn merge(&mut self, other: &Outside) {
        self.samples += other.samples;
        self.outside += other.outside;
        if other.max_m > self.max_m {
            self.max_m = other.max_m;
            self.farthest = other.farthest;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::survey::area::Polygon;

    /// A 100 m square basin with a 20 m square pier in its middle.
    fn basin() -> Area {
        Area::new(vec![Polygon {
            exterior: vec![[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]],
            holes: vec![vec![[40.0, 40.0], [60.0, 40.0], [60.0, 60.0], [40.0, 60.0]]],
        }])
        .expect("a valid area")
    }

    #[test]
    fn inside_the_water_is_zero_outside_is_the_distance_to_the_edge() {
        let a = basin();
        assert_eq!(outside_m(&a, [10.0, 10.0]), 0.0);
        assert_eq!(
            outside_m(&a, [50.0, 20.0]),
            0.0,
            "between the wall and the pier"
        );
        assert!(
            (outside_m(&a, [103.5, 50.0]) - 3.5).abs() < 1e-9,
            "past the east wall"
        );
        assert!(
            (outside_m(&a, [-3.0, -4.0]) - 5.0).abs() < 1e-9,
            "past the south-west corner"
        );
        assert!(
            (outside_m(&a, [50.0, 42.0]) - 2.0).abs() < 1e-9,
            "on the pier, 2 m in"
        );
        assert!(
            (outside_m(&a, [50.0, 50.0]) - 10.0).abs() < 1e-9,
            "the pier's middle"
        );
        assert_eq!(outside_m(&a, [100.0, 50.0]), 0.0, "on the wall");
    }

    #[test]
    fn a_track_crossing_the_wall_by_a_known_distance() {
        let a = basin();
        let mut o = Outside::default();
        // East at 1 m/s along north 20 m from x = 90 to x = 106 and back:
        // out past x = 100 by up to 6 m.
        let mut t = 0.0;
        let xs: Vec<f64> = (0..=16)
            .chain((0..16).rev())
            .map(|i| 90.0 + f64::from(i))
            .collect();
        for x in &xs {
            o.add(&a, t, [*x, 20.0]);
            t += 1.0;
        }
        assert_eq!(o.samples, 33);
        // x = 101..=106 out, then 105..=101 on the way back.
        assert_eq!(o.outside, 11);
        assert!((o.max_m - 6.0).abs() < 1e-9, "{}", o.max_m);
        let (tf, pf) = o.farthest.expect("went out");
        assert_eq!(tf, 16.0);
        assert_eq!(pf, [106.0, 20.0]);
        assert!((o.share().unwrap() - 11.0 / 33.0).abs() < 1e-12);
    }

    #[test]
    fn a_track_into_the_hole() {
        let a = basin();
        let mut o = Outside::default();
        // North along east 45 m from y = 30 to y = 50: onto the pier from
        // y = 40, 5 m from its west edge at the most.
        for (k, y) in (30..=50).enumerate() {
            o.add(&a, k as f64 * 0.1, [45.0, f64::from(y)]);
        }
        assert_eq!(o.samples, 21);
        // y = 41..=50 is on the pier (40 is its edge).
        assert_eq!(o.outside, 10);
        assert!((o.max_m - 5.0).abs() < 1e-9, "{}", o.max_m);
        // The first sample 5 m in (y = 45) is the farthest kept.
        let (tf, pf) = o.farthest.unwrap();
        assert!((tf - 1.5).abs() < 1e-9);
        assert_eq!(pf, [45.0, 45.0]);
    }

    #[test]
    fn a_track_that_stays_in_is_never_outside_and_fleets_merge() {
        let a = basin();
        let mut inside = Outside::default();
        assert_eq!(inside.share(), None);
        for i in 0..10 {
            inside.add(&a, f64::from(i), [5.0 + f64::from(i), 5.0]);
        }
        assert_eq!(
            (inside.outside, inside.max_m, inside.farthest),
            (0, 0.0, None)
        );
        assert_eq!(inside.share(), Some(0.0));
        let mut out = Outside::default();
        out.add(&a, 3.0, [50.0, 101.0]);
        out.add(&a, 4.0, [50.0, 50.0]);
        let mut fleet = inside.clone();
        fleet.merge(&out);
        assert_eq!((fleet.samples, fleet.outside), (12, 2));
        assert!((fleet.max_m - 10.0).abs() < 1e-9);
        assert_eq!(fleet.farthest, Some((4.0, [50.0, 50.0])));
    }
}
