//! QGroundControl's Survey pattern on the same area, for comparison.
//!
//! Built the way QGC's Survey complex item lays its transects (its
//! `_rebuildTransectsPhase1`), written anew here: parallel lines at the
//! spacing, across a square around the polygon's bounding box (its larger
//! side plus 2 km), the first line half that width left of the box's
//! centre, turned about the centre to the grid angle (the bearing of the
//! lines); each line clipped to the polygon as the segment between its two
//! farthest-apart crossings with the boundary (so a concave area is
//! crossed over land); every other line reversed (the lawnmower); each
//! transect optionally extended at both ends by the turnaround distance.
//! The vehicle sails straight from one transect's end to the next one's
//! start. QGC's Survey polygon has no holes: the pattern runs over them.
//!
//! Not modelled: entry-point rotation, refly at 90 degrees, camera
//! triggering, hover and capture (none changes the track's coverage).

use super::area::{Area, P2};
use super::path::{Path, Piece, Role};

/// The comparison's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QgcSurvey {
    pub spacing_m: f64,
    /// Grid angle: bearing of the transects, degrees from north.
    pub bearing_deg: f64,
    /// QGC's turnaround distance, m.
    pub turnaround_m: f64,
}

/// The pattern for every polygon's exterior ring (one Survey item each),
/// in the area's local plane.
pub fn pattern(area: &Area, q: &QgcSurvey) -> Path {
    let mut path = Path::default();
    for poly in area.polygons() {
        let mut one = polygon_pattern(&poly.exterior, q);
        if let (Some(end), Some(start)) = (path.end(), one.start()) {
            path.push(
                Piece::Line {
                    a: end.p,
                    b: start.p,
                },
                Role::Transit,
            );
        }
        path.pieces.append(&mut one.pieces);
    }
    path
}

fn polygon_pattern(ring: &[P2], q: &QgcSurvey) -> Path {
    let mut b = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
    for p in ring {
        b[0] = b[0].min(p[0]);
        b[1] = b[1].min(p[1]);
        b[2] = b[2].max(p[0]);
        b[3] = b[3].max(p[1]);
    }
    let centre = [(b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0];
    let width = (b[2] - b[0]).max(b[3] - b[1]) + 2000.0;
    let half = width / 2.0;
    // Lines run north-south before turning: along (0, 1), spaced in x;
    // turned clockwise by the bearing they run along (sin b, cos b).
    let (s, c) = q.bearing_deg.to_radians().sin_cos();
    let turn = |p: P2| {
        let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
        [centre[0] + dx * c + dy * s, centre[1] - dx * s + dy * c]
    };
    let mut transects: Vec<[P2; 2]> = Vec::new();
    let mut x = centre[0] - half;
    while x < centre[0] + half {
        let a = turn([x, centre[1] - half]);
        let bb = turn([x, centre[1] + half]);
        if let Some(t) = clip(a, bb, ring) {
            transects.push(t);
        }
        x += q.spacing_m;
    }
    // All transects the same way as the first, then every other reversed.
    let mut path = Path::default();
    let mut last: Option<P2> = None;
    for (i, t) in transects.iter().enumerate() {
        let [mut a, mut bb] = *t;
        if i % 2 == 1 {
            std::mem::swap(&mut a, &mut bb);
        }
        let l = (bb[0] - a[0]).hypot(bb[1] - a[1]);
        if l > 0.0 && q.turnaround_m > 0.0 {
            let u = [(bb[0] - a[0]) / l, (bb[1] - a[1]) / l];
            a = [a[0] - u[0] * q.turnaround_m, a[1] - u[1] * q.turnaround_m];
            bb = [bb[0] + u[0] * q.turnaround_m, bb[1] + u[1] * q.turnaround_m];
        }
        if let Some(e) = last {
            path.push(Piece::Line { a: e, b: a }, Role::Turn);
        }
        path.push(Piece::Line { a, b: bb }, Role::Run);
        last = Some(bb);
    }
    path
}

/// The segment between the two farthest-apart crossings of line `a`-`b`
/// with the ring, with `a`'s end first.
fn clip(a: P2, b: P2, ring: &[P2]) -> Option<[P2; 2]> {
    let d = [b[0] - a[0], b[1] - a[1]];
    let mut ts: Vec<f64> = Vec::new();
    for i in 0..ring.len() {
        let (p, q) = (ring[i], ring[(i + 1) % ring.len()]);
        let e = [q[0] - p[0], q[1] - p[1]];
        let den = d[0] * e[1] - d[1] * e[0];
        if den.abs() < 1e-12 {
            continue;
        }
        let w = [p[0] - a[0], p[1] - a[1]];
        let t = (w[0] * e[1] - w[1] * e[0]) / den;
        let u = (w[0] * d[1] - w[1] * d[0]) / den;
        if (0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u) {
            ts.push(t);
        }
    }
    if ts.len() < 2 {
        return None;
    }
    let lo = ts.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = ts.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    (hi > lo).then(|| {
        [
            [a[0] + lo * d[0], a[1] + lo * d[1]],
            [a[0] + hi * d[0], a[1] + hi * d[1]],
        ]
    })
}

/// Metres of `path` that lie outside the water (over land or a hole),
/// sampled every `step` metres.
pub fn length_outside(area: &Area, path: &Path, step: f64) -> f64 {
    let mut out = 0.0;
    for (p, _) in &path.pieces {
        let l = p.length();
        let n = (l / step).ceil().max(1.0) as usize;
        for i in 0..n {
            let q = p.at(l * (i as f64 + 0.5) / n as f64).p;
            // On the shore line itself counts as in the water.
            if !area.contains(q) && area.boundary_distance(q) > 1e-6 {
                out += l / n as f64;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::survey::area::Polygon;

    #[test]
    fn a_rectangle_gets_one_transect_per_spacing_across_it() {
        let a = Area::new(vec![Polygon {
            exterior: vec![[0.0, 0.0], [100.0, 0.0], [100.0, 50.0], [0.0, 50.0]],
            holes: vec![],
        }])
        .unwrap();
        let q = QgcSurvey {
            spacing_m: 10.0,
            bearing_deg: 0.0,
            turnaround_m: 0.0,
        };
        let p = pattern(&a, &q);
        let runs: Vec<&Piece> = p
            .pieces
            .iter()
            .filter(|(_, r)| *r == Role::Run)
            .map(|(p, _)| p)
            .collect();
        // North-south lines 10 m apart from (w + 2 km) / 2 west of the
        // box's centre, which is 1 km west of its west side: x = 0, 10,
        // .. 100, the first and last along the shore, each 50 m long.
        assert_eq!(runs.len(), 11);
        assert!(runs[0].start().p[0].abs() < 1e-6);
        for r in &runs {
            assert!((r.length() - 50.0).abs() < 1e-9);
        }
        // Alternating directions.
        assert!(runs[0].start().p[1] < runs[0].end().p[1]);
        assert!(runs[1].start().p[1] > runs[1].end().p[1]);
        assert!(length_outside(&a, &p, 0.5) < 1e-9);
        let q = QgcSurvey {
            turnaround_m: 5.0,
            ..q
        };
        let p = pattern(&a, &q);
        // 5 m past both ends of 11 transects, and the 10 connections
        // between them run out there too.
        assert!((length_outside(&a, &p, 0.1) - (11.0 * 10.0 + 10.0 * 10.0)).abs() < 1.0);
    }
}
