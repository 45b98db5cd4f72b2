//! The coordinator's live coverage grid: which parts of the survey area the
//! fleet has sounded, from the WATER_DEPTH messages it hears over the links
//! (not from any simulator's truth).
//!
//! The area is the coordinator's geofence (MISSION_TYPE_FENCE, as a ground
//! station uploads it): inside some inclusion zone and outside every
//! exclusion zone. It is cut into square cells a quarter swath wide; a cell
//! is in the grid when its centre is in the area. A healthy sounding marks
//! every cell whose centre lies within half a swath of it as sounded (the
//! footprint of one ping, as the survey report counts it). A gap is a
//! connected (8-neighbour) set of unsounded cells. Sans-IO: positions in,
//! figures out.

use std::collections::VecDeque;

use autopilot::failsafe::fence::{plan_zones, Zone};
use mission::geo::{Geo, LocalFrame, Ned};
use mission::item::MissionPlan;
use mission::survey::area::{Area, Polygon};
use nalgebra::Vector2;

/// The most cells a grid may have (an area far too large for its swath).
pub const MAX_CELLS: usize = 4_000_000;

/// The survey area: the fence's zones in a local frame.
#[derive(Debug, Clone)]
pub struct FenceArea {
    frame: LocalFrame,
    inclusions: Vec<Zone>,
    exclusions: Vec<Zone>,
    /// The polygons as the survey planner's area (local east/north), for
    /// transits that keep to the water; `None` when a zone is a circle or
    /// the polygons do not make a valid area.
    water: Option<Area>,
}

impl FenceArea {
    /// The area of a fence plan; `None` when it has no inclusion zone (no
    /// area to survey).
    pub fn from_fence(plan: &MissionPlan) -> Option<Self> {
        // The frame of `mission report --area` over the same polygons: the
        // mean of the inclusion polygons' vertices (else of every item), so
        // that the two grids' cells are the same cells.
        let vertices: Vec<Geo> = plan
            .items
            .iter()
            .filter(|i| i.command == mission::item::cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION)
            .filter_map(|i| i.global_position())
            .collect();
        let vertices = if vertices.is_empty() {
            plan.items
                .iter()
                .filter_map(|i| i.global_position())
                .collect()
        } else {
            vertices
        };
        if vertices.is_empty() {
            return None;
        }
        let n = vertices.len() as f64;
        let frame = LocalFrame::new(Geo::new(
            vertices.iter().map(|g| g.lat_deg).sum::<f64>() / n,
            vertices.iter().map(|g| g.lon_deg).sum::<f64>() / n,
            0.0,
        ));
        let (zones, _) = plan_zones(plan, &frame);
        let (inclusions, exclusions): (Vec<Zone>, Vec<Zone>) =
            zones.into_iter().partition(|z| z.inclusion());
        let water = water_of(&inclusions, &exclusions);
        (!inclusions.is_empty()).then_some(Self {
            frame,
            inclusions,
            exclusions,
            water,
        })
    }

    /// Whether a corner of the water narrower than `max_angle` (rad: the
    /// interior angle at a vertex of an inclusion polygon) lies within `r`
    /// of `p` (local north/east): a place where a boat has walls on both
    /// sides to turn between.
    pub fn acute_corner_near(&self, p: Vector2<f64>, r: f64, max_angle: f64) -> bool {
        self.inclusions.iter().any(|z| {
            let Zone::Polygon { vertices: v, .. } = z else {
                return false;
            };
            let n = v.len();
            (0..n).any(|i| {
                let (a, b, c) = (v[(i + n - 1) % n], v[i], v[(i + 1) % n]);
                if (b - p).norm() > r {
                    return false;
                }
                let (u, w) = (a - b, c - b);
                if u.norm() < 1e-9 || w.norm() < 1e-9 {
                    return false;
                }
                // The interior angle is the one the water fills: at a
                // vertex where the ring turns the other way it is reflex.
                let inside = u.angle(&w);
                let mid = b + (u.normalize() + w.normalize()) * 0.01;
                inside < max_angle && autopilot::failsafe::fence::point_in_polygon(mid, v)
            })
        })
    }

    /// The area as the survey planner's [`Area`] (local east/north, as
    /// `mission::survey` has it), if its zones are polygons that make one.
    pub fn water(&self) -> Option<&Area> {
        self.water.as_ref()
    }

    pub fn frame(&self) -> &LocalFrame {
        &self.frame
    }

    /// How far `p` (local, north/east) is inside the area, m: the distance
    /// to the nearest edge, negative outside.
    pub fn clearance(&self, p: Vector2<f64>) -> f64 {
        let inc = self
            .inclusions
            .iter()
            .map(|z| -z.breach_distance(p))
            .fold(f64::NEG_INFINITY, f64::max);
        let exc = self
            .exclusions
            .iter()
            .map(|z| -z.breach_distance(p))
            .fold(f64::INFINITY, f64::min);
        inc.min(exc)
    }

    pub fn to_local(&self, g: Geo) -> Vector2<f64> {
        let n = self.frame.to_ned(g);
        Vector2::new(n.north, n.east)
    }

    pub fn to_geo(&self, p: Vector2<f64>) -> Geo {
        self.frame.to_geo(Ned {
            north: p.x,
            east: p.y,
            down: 0.0,
        })
    }

    /// North/east bounds of the inclusion zones: [min_n, min_e, max_n, max_e].
    fn bounds(&self) -> [f64; 4] {
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut add = |p: Vector2<f64>, r: f64| {
            b[0] = b[0].min(p.x - r);
            b[1] = b[1].min(p.y - r);
            b[2] = b[2].max(p.x + r);
            b[3] = b[3].max(p.y + r);
        };
        for z in &self.inclusions {
            match z {
                Zone::Polygon { vertices, .. } => vertices.iter().for_each(|v| add(*v, 0.0)),
                Zone::Circle {
                    center, radius_m, ..
                } => add(*center, *radius_m),
            }
        }
        b
    }
}

/// The planner's area of polygon zones: each exclusion polygon a hole of
/// the inclusion polygon that holds its first vertex.
fn water_of(inclusions: &[Zone], exclusions: &[Zone]) -> Option<Area> {
    let ring = |v: &[Vector2<f64>]| v.iter().map(|p| [p.y, p.x]).collect::<Vec<_>>();
    let mut polygons = Vec::with_capacity(inclusions.len());
    let mut outer = Vec::with_capacity(inclusions.len());
    for z in inclusions {
        let Zone::Polygon { vertices, .. } = z else {
            return None;
        };
        polygons.push(Polygon {
            exterior: ring(vertices),
            holes: Vec::new(),
        });
        outer.push(vertices.as_slice());
    }
    for z in exclusions {
        let Zone::Polygon { vertices, .. } = z else {
            return None;
        };
        let first = *vertices.first()?;
        let k = outer
            .iter()
            .position(|o| autopilot::failsafe::fence::point_in_polygon(first, o))?;
        polygons[k].holes.push(ring(vertices));
    }
    Area::new(polygons).ok()
}

/// A connected set of unsounded cells.
#[derive(Debug, Clone, PartialEq)]
pub struct Gap {
    /// Its cells (grid indices).
    pub cells: Vec<usize>,
    /// The mean of their centres (local).
    pub centroid: Vector2<f64>,
}

/// See the module documentation.
#[derive(Debug, Clone)]
pub struct CoverageGrid {
    area: FenceArea,
    swath: f64,
    cell: f64,
    /// Centre of cell (0, 0), local north/east.
    origin: Vector2<f64>,
    /// Cells along north and east.
    nn: usize,
    ne: usize,
    inside: Vec<bool>,
    sounded: Vec<bool>,
    inside_count: usize,
    sounded_count: usize,
}

impl CoverageGrid {
    /// The grid of `area` for a swath of `swath` m (cells a quarter of it).
    pub fn new(area: FenceArea, swath: f64) -> Result<Self, String> {
        if !(swath.is_finite() && swath > 0.0) {
            return Err(format!(
                "coverage grid: swath must be positive, got {swath}"
            ));
        }
        let cell = swath / 4.0;
        let b = area.bounds();
        // Cell edges on multiples of the cell in the area's frame, as the
        // survey report's lattice has them.
        let (n0, e0) = ((b[0] / cell).floor(), (b[1] / cell).floor());
        let nn = ((b[2] / cell).ceil() - n0).max(1.0) as usize;
        let ne = ((b[3] / cell).ceil() - e0).max(1.0) as usize;
        if nn.saturating_mul(ne) > MAX_CELLS {
            return Err(format!(
                "coverage grid: the fence's area ({:.0} m by {:.0} m) needs more than {MAX_CELLS} cells of {cell} m",
                b[2] - b[0],
                b[3] - b[1]
            ));
        }
        let origin = Vector2::new((n0 + 0.5) * cell, (e0 + 0.5) * cell);
        let mut inside = vec![false; nn * ne];
        for i in 0..nn {
            for j in 0..ne {
                let c = origin + Vector2::new(i as f64 * cell, j as f64 * cell);
                inside[i * ne + j] = area.clearance(c) >= 0.0;
            }
        }
        let inside_count = inside.iter().filter(|b| **b).count();
        Ok(Self {
            area,
            swath,
            cell,
            origin,
            nn,
            ne,
            sounded: vec![false; nn * ne],
            inside,
            inside_count,
            sounded_count: 0,
        })
    }

    pub fn area(&self) -> &FenceArea {
        &self.area
    }

    pub fn swath(&self) -> f64 {
        self.swath
    }

    pub fn cell_size(&self) -> f64 {
        self.cell
    }

    pub fn len(&self) -> usize {
        self.inside.len()
    }

    pub fn is_empty(&self) -> bool {
        self.inside_count == 0
    }

    /// The centre of cell `k` (local).
    pub fn centre(&self, k: usize) -> Vector2<f64> {
        let (i, j) = (k / self.ne, k % self.ne);
        self.origin + Vector2::new(i as f64 * self.cell, j as f64 * self.cell)
    }

    pub fn is_inside(&self, k: usize) -> bool {
        self.inside[k]
    }

    pub fn is_sounded(&self, k: usize) -> bool {
        self.sounded[k]
    }

    /// A healthy sounding at `g`.
    pub fn mark(&mut self, g: Geo) {
        let p = self.area.to_local(g);
        self.mark_local(p);
    }

    /// A healthy sounding at local `p`: the cells within half a swath.
    pub fn mark_local(&mut self, p: Vector2<f64>) {
        let r = self.swath / 2.0;
        let lo = (p - self.origin).map(|v| ((v - r) / self.cell).ceil());
        let hi = (p - self.origin).map(|v| ((v + r) / self.cell).floor());
        let i0 = lo.x.max(0.0) as usize;
        let j0 = lo.y.max(0.0) as usize;
        if hi.x < 0.0 || hi.y < 0.0 {
            return;
        }
        let i1 = (hi.x as usize).min(self.nn.saturating_sub(1));
        let j1 = (hi.y as usize).min(self.ne.saturating_sub(1));
        for i in i0..=i1 {
            for j in j0..=j1 {
                let k = i * self.ne + j;
                if self.inside[k] && !self.sounded[k] && (self.centre(k) - p).norm() <= r {
                    self.sounded[k] = true;
                    self.sounded_count += 1;
                }
            }
        }
    }

    /// The share of the area's cells sounded, percent (100 for an area
    /// with no cell).
    pub fn coverage_percent(&self) -> f64 {
        if self.inside_count == 0 {
            100.0
        } else {
            100.0 * self.sounded_count as f64 / self.inside_count as f64
        }
    }

    /// Area of one cell, m².
    pub fn cell_area(&self) -> f64 {
        self.cell * self.cell
    }

    /// The gaps of more than one cell, largest first, for which `keep`
    /// (per cell) holds for some cell.
    pub fn gaps(&self, keep: impl Fn(usize) -> bool) -> Vec<Gap> {
        self.gaps_of(2, keep)
    }

    /// The gaps of at least `min_cells` cells, largest first, for which
    /// `keep` holds for some cell.
    pub fn gaps_of(&self, min_cells: usize, keep: impl Fn(usize) -> bool) -> Vec<Gap> {
        let open = |k: usize| self.inside[k] && !self.sounded[k];
        let mut seen = vec![false; self.len()];
        let mut out = Vec::new();
        let mut queue = VecDeque::new();
        for start in 0..self.len() {
            if seen[start] || !open(start) {
                continue;
            }
            seen[start] = true;
            queue.push_back(start);
            let mut cells = Vec::new();
            while let Some(k) = queue.pop_front() {
                cells.push(k);
                let (i, j) = ((k / self.ne) as i64, (k % self.ne) as i64);
                for di in -1..=1i64 {
                    for dj in -1..=1i64 {
                        let (a, b) = (i + di, j + dj);
                        if a < 0 || b < 0 || a >= self.nn as i64 || b >= self.ne as i64 {
                            continue;
                        }
                        let n = a as usize * self.ne + b as usize;
                        if !seen[n] && open(n) {
                            seen[n] = true;
                            queue.push_back(n);
                        }
                    }
                }
            }
            if cells.len() >= min_cells && cells.iter().any(|k| keep(*k)) {
                let centroid = cells
                    .iter()
                    .map(|k| self.centre(*k))
                    .fold(Vector2::zeros(), |a, c| a + c)
                    / cells.len() as f64;
                out.push(Gap { cells, centroid });
            }
        }
        out.sort_by_key(|g| std::cmp::Reverse(g.cells.len()));
        out
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use mission::item::{cmd, MissionItem};

    pub const ORIGIN: Geo = Geo::new(57.05, 9.92, 0.0);

    pub fn at(north: f64, east: f64) -> Geo {
        LocalFrame::new(ORIGIN).to_geo(Ned {
            north,
            east,
            down: 0.0,
        })
    }

    fn polygon(command: u16, corners: &[(f64, f64)]) -> Vec<MissionItem> {
        corners
            .iter()
            .map(|(n, e)| {
                let mut i = MissionItem::waypoint(0, at(*n, *e));
                i.command = command;
                i.param1 = corners.len() as f32;
                i
            })
            .collect()
    }

    /// A fence: a `w` (east) by `h` (north) rectangle at the origin, and
    /// optionally a square hole of `hole` m at its centre.
    pub fn fence(h: f64, w: f64, hole: Option<f64>) -> MissionPlan {
        let mut items = polygon(
            cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            &[(0.0, 0.0), (h, 0.0), (h, w), (0.0, w)],
        );
        if let Some(s) = hole {
            let (cn, ce) = (h / 2.0, w / 2.0);
            let d = s / 2.0;
            items.extend(polygon(
                cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
                &[
                    (cn - d, ce - d),
                    (cn + d, ce - d),
                    (cn + d, ce + d),
                    (cn - d, ce + d),
                ],
            ));
        }
        let mut p = MissionPlan::new(items);
        p.renumber();
        p
    }

    #[test]
    fn a_sounding_marks_the_cells_within_half_a_swath_and_only_inside_the_area() {
        let area = FenceArea::from_fence(&fence(40.0, 20.0, Some(8.0))).unwrap();
        let mut g = CoverageGrid::new(area, 8.0).unwrap();
        assert_eq!(g.cell_size(), 2.0);
        // 20 x 10 cells less the 4 x 4 of the hole (the frame is the
        // corners' mean: cell edges on multiples of 2 m from it).
        assert_eq!(g.inside_count, 200 - 16);
        assert_eq!(g.coverage_percent(), 0.0);
        g.mark(at(4.6, 5.3));
        // Centres (on the 1, 3, 5, ... m lattice) within 4 m of it.
        let marked: Vec<usize> = (0..g.len()).filter(|k| g.is_sounded(*k)).collect();
        let p = g.area().to_local(at(4.6, 5.3));
        assert!(marked
            .iter()
            .all(|k| (g.centre(*k) - p).norm() <= 4.0 + 0.01));
        assert_eq!(marked.len(), 12);
        // Again: nothing new.
        g.mark(at(4.6, 5.3));
        assert_eq!((0..g.len()).filter(|k| g.is_sounded(*k)).count(), 12);
        // Next to the hole: its cells are not the area's.
        g.mark(at(20.0, 10.0));
        assert!((0..g.len()).all(|k| !g.is_sounded(k) || g.is_inside(k)));
        // Far outside: nothing, no panic.
        g.mark(at(-500.0, 900.0));
        // A line of soundings along the middle of each 8 m strip covers all.
        for e in [4.0, 12.0, 16.0] {
            for n in 0..=80 {
                g.mark(at(f64::from(n) * 0.5, e));
            }
        }
        assert_eq!(g.coverage_percent(), 100.0);
        assert!(g.gaps(|_| true).is_empty());
    }

    #[test]
    fn gaps_are_clusters_of_unsounded_cells_and_a_single_cell_is_ignored() {
        let area = FenceArea::from_fence(&fence(40.0, 16.0, None)).unwrap();
        let mut g = CoverageGrid::new(area, 8.0).unwrap();
        // Two lines 8 m apart leave the 4 m strips at each side of... none:
        // sound everything but a 10 m stretch of the east strip and one
        // cell.
        let corner = g.area().to_local(ORIGIN);
        for k in 0..g.len() {
            if !g.is_inside(k) {
                continue;
            }
            let c = g.centre(k) - corner;
            let in_gap = c.y > 8.0 && (10.0..20.0).contains(&c.x);
            let lone = (c - Vector2::new(33.0, 3.0)).norm() < 0.1;
            if !in_gap && !lone {
                g.sounded[k] = true;
                g.sounded_count += 1;
            }
        }
        let gaps = g.gaps(|_| true);
        assert_eq!(gaps.len(), 1, "{gaps:?}");
        assert_eq!(gaps[0].cells.len(), 5 * 4);
        assert!((gaps[0].centroid - corner - Vector2::new(15.0, 12.0)).norm() < 0.01);
        let cover = 100.0 * (g.inside_count - 21) as f64 / g.inside_count as f64;
        assert!((g.coverage_percent() - cover).abs() < 1e-9);
        // `keep` filters whole gaps.
        assert!(g.gaps(|k| (g.centre(k) - corner).x > 30.0).is_empty());
        // Single cells too, when asked.
        let all = g.gaps_of(1, |_| true);
        assert_eq!(all.len(), 2);
        assert!((all[1].centroid - corner - Vector2::new(33.0, 3.0)).norm() < 0.01);
    }

    #[test]
    fn a_fence_without_an_inclusion_is_no_area_and_a_huge_one_is_refused() {
        assert!(FenceArea::from_fence(&MissionPlan::default()).is_none());
        let mut only_hole = fence(10.0, 10.0, Some(2.0));
        only_hole.items.drain(..4);
        assert!(FenceArea::from_fence(&only_hole).is_none());
        let big = FenceArea::from_fence(&fence(50_000.0, 50_000.0, None)).unwrap();
        let e = CoverageGrid::new(big, 8.0).unwrap_err();
        assert!(e.contains("more than"), "{e}");
        let small = FenceArea::from_fence(&fence(10.0, 10.0, None)).unwrap();
        assert!(CoverageGrid::new(small, 0.0).is_err());
    }

    #[test]
    fn an_acute_corner_of_the_water_is_found_and_a_right_angle_is_not() {
        // A 60 m wide basin whose west end closes in a 30-degree wedge.
        let apex = (0.0, 0.0);
        let corners = [apex, (60.0 * 30f64.to_radians().tan(), 60.0), (0.0, 60.0)];
        let plan = MissionPlan::new(polygon(cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION, &corners));
        let a = FenceArea::from_fence(&plan).unwrap();
        let local = |n: f64, e: f64| a.to_local(at(n, e));
        let acute = 75f64.to_radians();
        assert!(
            a.acute_corner_near(local(1.0, 8.0), 10.0, acute),
            "by the 30-degree apex"
        );
        assert!(
            !a.acute_corner_near(local(1.0, 30.0), 10.0, acute),
            "far from it"
        );
        // The right angle at the south-east corner is not acute.
        assert!(!a.acute_corner_near(local(1.0, 58.0), 10.0, acute));
        assert!(a.acute_corner_near(local(1.0, 58.0), 10.0, 100f64.to_radians()));
        // A hole's corners are never the water's.
        let box_with_hole = fence(100.0, 100.0, Some(20.0));
        let b = FenceArea::from_fence(&box_with_hole).unwrap();
        assert!(!b.acute_corner_near(b.to_local(at(39.0, 39.0)), 5.0, 100f64.to_radians()));
    }
}
