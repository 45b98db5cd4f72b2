//! How much of an area a set of paths covers with a swath.
//!
//! Measured by rasterising: the area's bounding box is sampled on a square
//! grid (cell centres); a sample counts when it is in the area (and at
//! least the margin from its boundary); it is covered when it lies within
//! half the swath of some path piece, by exact point-to-segment and
//! point-to-arc distance. The fraction's error is of the order of
//! perimeter * cell / area.

use super::area::{point_segment_distance, Area, P2};
use super::path::{Path, Piece};
use super::scan::Scanner;

/// Covered and total sampled area.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coverage {
    pub area_m2: f64,
    pub covered_m2: f64,
    /// Sampling grid cell, m.
    pub cell_m: f64,
}

impl Coverage {
    pub fn fraction(&self) -> f64 {
        if self.area_m2 > 0.0 {
            self.covered_m2 / self.area_m2
        } else {
            0.0
        }
    }
}

fn piece_distance(p: &Piece, q: P2) -> f64 {
    match *p {
        Piece::Line { a, b } => point_segment_distance(q, a, b),
        Piece::Arc { c, r, start, sweep } => {
            let ang = (q[1] - c[1]).atan2(q[0] - c[0]);
            // Is the direction of q within the swept angles?
            let rel = if sweep >= 0.0 {
                (ang - start).rem_euclid(std::f64::consts::TAU)
            } else {
                (start - ang).rem_euclid(std::f64::consts::TAU)
            };
            if rel <= sweep.abs() {
                ((q[0] - c[0]).hypot(q[1] - c[1]) - r).abs()
            } else {
                let (s, e) = (p.start().p, p.end().p);
                (q[0] - s[0])
                    .hypot(q[1] - s[1])
                    .min((q[0] - e[0]).hypot(q[1] - e[1]))
            }
        }
    }
}

fn piece_bbox(p: &Piece) -> [f64; 4] {
    match *p {
        Piece::Line { a, b } => [
            a[0].min(b[0]),
            a[1].min(b[1]),
            a[0].max(b[0]),
            a[1].max(b[1]),
        ],
        Piece::Arc { c, r, .. } => [c[0] - r, c[1] - r, c[0] + r, c[1] + r],
    }
}

/// Coverage of `area` (shrunk by `margin_m`) by `paths` buffered by
/// `half_swath_m`, sampled on a grid of `cell_m`.
pub fn coverage(
    area: &Area,
    margin_m: f64,
    paths: &[Path],
    half_swath_m: f64,
    cell_m: f64,
) -> Coverage {
    raster(area, margin_m, paths, half_swath_m, cell_m).0
}

/// The centres of the sampled cells no swath reaches, to show or report
/// where the gaps are.
pub fn gaps(area: &Area, margin_m: f64, paths: &[Path], half_swath_m: f64, cell_m: f64) -> Vec<P2> {
    raster(area, margin_m, paths, half_swath_m, cell_m).1
}

fn raster(
    area: &Area,
    margin_m: f64,
    paths: &[Path],
    half_swath_m: f64,
    cell_m: f64,
) -> (Coverage, Vec<P2>) {
    let bb = area.bbox();
    let nx = (((bb[2] - bb[0]) / cell_m).ceil() as usize).max(1);
    let ny = (((bb[3] - bb[1]) / cell_m).ceil() as usize).max(1);
    let scan = Scanner::new(area, margin_m);
    // In-area mask, one scanline per grid row.
    let mut inside = vec![false; nx * ny];
    for j in 0..ny {
        let y = bb[1] + (j as f64 + 0.5) * cell_m;
        for s in scan.free(y) {
            let i0 = ((s[0] - bb[0]) / cell_m - 0.5).ceil().max(0.0) as usize;
            let i1 = ((s[1] - bb[0]) / cell_m - 0.5).floor();
            if i1 < 0.0 {
                continue;
            }
            for i in i0..=(i1 as usize).min(nx - 1) {
                inside[j * nx + i] = true;
            }
        }
    }
    let mut covered = vec![false; nx * ny];
    for path in paths {
        for (p, _) in &path.pieces {
            let b = piece_bbox(p);
            let i0 = (((b[0] - half_swath_m - bb[0]) / cell_m - 0.5)
                .floor()
                .max(0.0)) as usize;
            let j0 = (((b[1] - half_swath_m - bb[1]) / cell_m - 0.5)
                .floor()
                .max(0.0)) as usize;
            let i1 = (((b[2] + half_swath_m - bb[0]) / cell_m - 0.5)
                .ceil()
                .max(0.0) as usize)
                .min(nx - 1);
            let j1 = (((b[3] + half_swath_m - bb[1]) / cell_m - 0.5)
                .ceil()
                .max(0.0) as usize)
                .min(ny - 1);
            for j in j0..=j1 {
                let y = bb[1] + (j as f64 + 0.5) * cell_m;
                for i in i0..=i1 {
                    let k = j * nx + i;
                    if !inside[k] || covered[k] {
                        continue;
                    }
                    let x = bb[0] + (i as f64 + 0.5) * cell_m;
                    if piece_distance(p, [x, y]) <= half_swath_m + 1e-9 {
                        covered[k] = true;
                    }
                }
            }
        }
    }
    let cell_area = cell_m * cell_m;
    let mut gaps = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let k = j * nx + i;
            if inside[k] && !covered[k] {
                gaps.push([
                    bb[0] + (i as f64 + 0.5) * cell_m,
                    bb[1] + (j as f64 + 0.5) * cell_m,
                ]);
            }
        }
    }
    (
        Coverage {
            area_m2: inside.iter().filter(|b| **b).count() as f64 * cell_area,
            covered_m2: covered.iter().filter(|b| **b).count() as f64 * cell_area,
            cell_m,
        },
        gaps,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::survey::area::Polygon;
    use crate::survey::path::Role;

    #[test]
    fn one_line_covers_its_strip() {
        let a = Area::new(vec![Polygon {
            exterior: vec![[0.0, 0.0], [100.0, 0.0], [100.0, 20.0], [0.0, 20.0]],
            holes: vec![],
        }])
        .unwrap();
        let mut p = Path::default();
        p.push(
            Piece::Line {
                a: [-10.0, 5.0],
                b: [110.0, 5.0],
            },
            Role::Run,
        );
        let c = coverage(&a, 0.0, &[p], 5.0, 0.25);
        assert!((c.area_m2 - 2000.0).abs() < 1.0, "{c:?}");
        assert!((c.fraction() - 0.5).abs() < 0.01, "{c:?}");
    }

    #[test]
    fn arc_distance_is_radial_inside_the_sweep() {
        let arc = Piece::Arc {
            c: [0.0, 0.0],
            r: 10.0,
            start: 0.0,
            sweep: std::f64::consts::FRAC_PI_2,
        };
        assert!((piece_distance(&arc, [0.0, 12.0]) - 2.0).abs() < 1e-12);
        assert!((piece_distance(&arc, [0.0, -10.0]) - (10.0f64.hypot(10.0))).abs() < 1e-9);
    }
}
