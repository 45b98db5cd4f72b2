//! Whether what a boat, or every boat of a formation, sails keeps to the
//! water: inside the area and the margin from its boundary (inside turns),
//! or at least clear of the holes grown by the margin (outside turns).

use std::f64::consts::PI;

use super::area::{point_in_ring, point_segment_distance, Area, P2};
use super::dubins;
use super::path::{Piece, Pose};

/// The check, for a set of translations along y (one per boat of a
/// formation of translated copies; `[0.0]` for a single boat), sampled
/// every `step` metres.
#[derive(Debug, Clone)]
pub struct Clearance<'a> {
    pub area: &'a Area,
    pub margin: f64,
    /// Inside turns: the whole path stays in the water. Outside turns:
    /// only holes are kept out of.
    pub inside: bool,
    /// Each boat's copy of a piece is the piece moved by `[0, offset]`.
    pub offsets: Vec<f64>,
    pub step: f64,
}

impl<'a> Clearance<'a> {
    /// The same check for one boat sailing the path itself.
    pub fn single(&self) -> Clearance<'a> {
        Clearance {
            offsets: vec![0.0],
            ..self.clone()
        }
    }

    /// Whether a point is in the water the margin from the shore, with
    /// `slack` metres to spare.
    pub fn point_free(&self, p: P2, slack: f64) -> bool {
        self.area.contains(p) && self.area.clear_by(p, self.margin + slack)
    }

    /// Whether a point is out of every hole and the margin from them.
    pub fn point_clear_of_holes(&self, p: P2, slack: f64) -> bool {
        for poly in self.area.polygons() {
            for h in &poly.holes {
                if point_in_ring(p, h) {
                    return false;
                }
                for i in 0..h.len() {
                    if point_segment_distance(p, h[i], h[(i + 1) % h.len()]) < self.margin + slack {
                        return false;
                    }
                }
            }
        }
        true
    }

    fn point_ok(&self, p: P2, slack: f64) -> bool {
        if self.inside {
            self.point_free(p, slack)
        } else {
            self.point_clear_of_holes(p, slack)
        }
    }

    /// Whether every boat's copy of `pieces` passes. Straight pieces are
    /// checked exactly (their start point, then their distance to the
    /// edges); arcs point by point every `step`.
    pub fn pieces_ok(&self, pieces: &[Piece]) -> bool {
        let slack = self.step / 2.0;
        let mut pts = Vec::new();
        for d in &self.offsets {
            for p in pieces {
                let q = p.translated([0.0, *d]);
                if let Piece::Line { a, b } = q {
                    if !self.point_ok(a, slack)
                        || !self
                            .area
                            .segment_clear_by(a, b, self.margin + slack, !self.inside)
                    {
                        return false;
                    }
                    continue;
                }
                pts.clear();
                q.sample(self.step, &mut pts);
                pts.push(q.end().p);
                if !pts.iter().all(|&pt| self.point_ok(pt, slack)) {
                    return false;
                }
            }
        }
        true
    }

    /// Whether a boat at `p` can turn round on radius `r`: a half turn one
    /// way or the other passes. Where it cannot (a pass that runs into a
    /// corner narrower than the turn), it cannot get out again either.
    pub fn can_turn_round(&self, p: Pose, r: f64) -> bool {
        [PI, -PI]
            .iter()
            .any(|&s| self.pieces_ok(&[Piece::turn_from(p, r, s)]))
    }

    /// The shortest Dubins connection of radius `r` that passes.
    pub fn connect(&self, from: Pose, to: Pose, r: f64) -> Option<Vec<Piece>> {
        dubins::all(from, to, r)
            .into_iter()
            .find(|p| self.pieces_ok(p))
    }
}
