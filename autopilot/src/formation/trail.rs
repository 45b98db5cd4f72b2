//! Duckling: follow the boat ahead at a distance along its track. The
//! follower keeps a breadcrumb trail of the leader's positions and aims at
//! the point of the trail that distance behind the leader, so that it
//! sails where the leader sailed (round the leader's turns, not across
//! them, which is what a direct pursuit does: the seed's "cutting corners",
//! sec. 4.3.1.1).

use std::collections::VecDeque;

use nalgebra::Vector2;

/// A point on the trail: where, which way the leader went there, and how
/// far behind the leader along the trail it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrailPoint {
    pub pos: Vector2<f64>,
    /// Unit vector of the leader's direction of travel there.
    pub tangent: Vector2<f64>,
    pub behind_m: f64,
}

/// The leader's track, oldest crumb first.
#[derive(Debug, Clone, PartialEq)]
pub struct Trail {
    crumbs: VecDeque<Vector2<f64>>,
    /// A crumb is dropped every this many metres, m.
    spacing_m: f64,
    /// Crumbs farther behind the leader than this are forgotten, m.
    keep_m: f64,
}

impl Trail {
    /// A trail that starts with the straight line from `from` (the
    /// follower) to `leader`, so that a follower that enters behind its
    /// leader has a track to sail at once.
    pub fn new(from: Vector2<f64>, leader: Vector2<f64>, spacing_m: f64, keep_m: f64) -> Self {
        let spacing_m = spacing_m.max(0.05);
        let mut crumbs = VecDeque::new();
        let d = leader - from;
        let n = (d.norm() / spacing_m).floor() as usize;
        for k in 0..=n {
            crumbs.push_back(from + d * (k as f64 * spacing_m / d.norm().max(1e-9)).min(1.0));
        }
        let mut t = Self {
            crumbs,
            spacing_m,
            keep_m: keep_m.max(spacing_m),
        };
        t.push(leader);
        t
    }

    /// Adds the leader's position `p` (dropped unless it is a crumb's
    /// spacing from the last one), and forgets what is too far behind.
    pub fn push(&mut self, p: Vector2<f64>) {
        if self
            .crumbs
            .back()
            .is_some_and(|b| (p - b).norm() < self.spacing_m)
        {
            return;
        }
        self.crumbs.push_back(p);
        let mut len = 0.0;
        let mut cut = None;
        for i in (1..self.crumbs.len()).rev() {
            len += (self.crumbs[i] - self.crumbs[i - 1]).norm();
            if len > self.keep_m {
                cut = Some(i - 1);
                break;
            }
        }
        if let Some(c) = cut {
            self.crumbs.drain(..c);
        }
    }

    pub fn len(&self) -> usize {
        self.crumbs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.crumbs.is_empty()
    }

    /// The point `behind_m` behind `head` (the leader's position now)
    /// along the trail; the trail's oldest crumb when it is shorter.
    pub fn point_behind(&self, head: Vector2<f64>, behind_m: f64) -> Option<TrailPoint> {
        let mut prev = head;
        let mut walked = 0.0;
        let mut last_tangent = None;
        for c in self.crumbs.iter().rev() {
            let seg = prev - *c;
            let l = seg.norm();
            if l < 1e-9 {
                continue;
            }
            let tangent = seg / l;
            last_tangent = Some(tangent);
            if walked + l >= behind_m {
                let s = behind_m - walked;
                return Some(TrailPoint {
                    pos: prev - tangent * s,
                    tangent,
                    behind_m,
                });
            }
            walked += l;
            prev = *c;
        }
        last_tangent.map(|tangent| TrailPoint {
            pos: prev,
            tangent,
            behind_m: walked,
        })
    }

    /// How far behind `head` along the trail the point of the trail
    /// nearest to `p` is, m, and `p`'s distance from the trail, m.
    pub fn project(&self, head: Vector2<f64>, p: Vector2<f64>) -> Option<(f64, f64)> {
        let mut prev = head;
        let mut walked = 0.0;
        let mut best: Option<(f64, f64)> = None;
        for c in self.crumbs.iter().rev() {
            let seg = *c - prev;
            let l2 = seg.norm_squared();
            let t = if l2 > 1e-18 {
                ((p - prev).dot(&seg) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let q = prev + seg * t;
            let d = (p - q).norm();
            let along = walked + t * l2.sqrt();
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some((along, d));
            }
            walked += l2.sqrt();
            prev = *c;
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_point_behind_follows_the_leaders_turn() {
        // The leader went north 20 m, then east 20 m.
        let mut t = Trail::new(Vector2::new(-10.0, 0.0), Vector2::new(0.0, 0.0), 0.5, 100.0);
        for k in 1..=40 {
            t.push(Vector2::new(0.5 * k as f64, 0.0));
        }
        for k in 1..=40 {
            t.push(Vector2::new(20.0, 0.5 * k as f64));
        }
        let head = Vector2::new(20.0, 20.0);
        // 10 m behind: on the eastward leg, heading east.
        let p = t.point_behind(head, 10.0).unwrap();
        assert!(
            (p.pos - Vector2::new(20.0, 10.0)).norm() < 1e-9,
            "{}",
            p.pos
        );
        assert!((p.tangent - Vector2::new(0.0, 1.0)).norm() < 1e-9);
        // 30 m behind: round the corner, on the northward leg (not across it).
        let p = t.point_behind(head, 30.0).unwrap();
        assert!((p.pos - Vector2::new(10.0, 0.0)).norm() < 1e-9, "{}", p.pos);
        assert!((p.tangent - Vector2::new(1.0, 0.0)).norm() < 1e-9);
        // Projection of a point beside the northward leg.
        let (along, d) = t.project(head, Vector2::new(10.0, -1.0)).unwrap();
        assert!((along - 30.0).abs() < 1e-9 && (d - 1.0).abs() < 1e-9);
    }

    #[test]
    fn an_old_trail_is_forgotten_and_a_short_one_ends_at_its_start() {
        let mut t = Trail::new(Vector2::zeros(), Vector2::new(1.0, 0.0), 1.0, 20.0);
        for k in 2..=200 {
            t.push(Vector2::new(k as f64, 0.0));
        }
        assert!(t.len() <= 23, "{}", t.len());
        let head = Vector2::new(200.0, 0.0);
        let p = t.point_behind(head, 500.0).unwrap();
        assert!(p.behind_m >= 20.0 && p.behind_m < 23.0, "{}", p.behind_m);
        // Crumbs closer than the spacing are not kept.
        let mut s = Trail::new(Vector2::zeros(), Vector2::new(0.0, 0.0), 1.0, 20.0);
        let n = s.len();
        s.push(Vector2::new(0.3, 0.0));
        assert_eq!(s.len(), n);
    }
}
