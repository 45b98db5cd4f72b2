//! What each boat sails on its own after the formation's (or the single
//! boat's) lawnmower: the pieces of run line the lawnmower could not reach
//! (where one boat of a formation met an obstacle, or a turn did not fit)
//! and the perimeter passes. They are visited greedily, nearest entry
//! first, joined by Dubins transits, through the visibility graph where
//! the direct way is blocked.

use super::area::{dist, P2};
use super::clearance::Clearance;
use super::headland;
use super::path::{Path, Piece, Pose, Role};
use super::transit::Transits;

/// One thing a boat must sail.
#[derive(Debug, Clone, PartialEq)]
pub enum Task {
    /// A piece of run line, sailed either way.
    Run { a: P2, b: P2 },
    /// A perimeter pass.
    Perimeter(headland::Pass),
}

/// A way into a task: where it starts and what is then sailed.
struct Entry {
    pose: Pose,
    pieces: Vec<Piece>,
    role: Role,
}

impl Task {
    fn entries(&self) -> Vec<Entry> {
        match self {
            Task::Run { a, b } => {
                let h = (b[1] - a[1]).atan2(b[0] - a[0]);
                vec![
                    Entry {
                        pose: Pose::new(*a, h),
                        pieces: vec![Piece::Line { a: *a, b: *b }],
                        role: Role::Run,
                    },
                    Entry {
                        pose: Pose::new(*b, h + std::f64::consts::PI),
                        pieces: vec![Piece::Line { a: *b, b: *a }],
                        role: Role::Run,
                    },
                ]
            }
            Task::Perimeter(p) if p.closed => (0..p.links.len())
                .filter_map(|k| {
                    let first = p.links[k].first()?;
                    let pieces: Vec<Piece> = (0..p.links.len())
                        .flat_map(|j| p.links[(k + j) % p.links.len()].iter().copied())
                        .collect();
                    Some(Entry {
                        pose: first.start(),
                        pieces,
                        role: Role::Perimeter,
                    })
                })
                .collect(),
            Task::Perimeter(p) => {
                let pieces: Vec<Piece> = p.links.iter().flatten().copied().collect();
                match pieces.first() {
                    Some(f) => vec![Entry {
                        pose: f.start(),
                        pieces,
                        role: Role::Perimeter,
                    }],
                    None => vec![],
                }
            }
        }
    }

    /// A point of the task, for messages.
    pub fn somewhere(&self) -> P2 {
        match self {
            Task::Run { a, .. } => *a,
            Task::Perimeter(p) => p
                .links
                .first()
                .and_then(|l| l.first())
                .map(|x| x.start().p)
                .unwrap_or([0.0, 0.0]),
        }
    }
}

/// The boat's own route over `tasks`, from `start` (or from the first
/// task when there is none). Returns the path and the tasks that could not
/// be reached.
pub fn route(
    start: Option<Pose>,
    tasks: Vec<Task>,
    radius: f64,
    margin: f64,
    clear: &Clearance,
    transits: &Transits,
) -> (Path, Vec<Task>) {
    let mut path = Path::default();
    let mut left_out = Vec::new();
    let mut todo: Vec<(Task, Vec<Entry>)> = tasks
        .into_iter()
        .map(|t| {
            let e = t.entries();
            (t, e)
        })
        .collect();
    let mut here = start;
    while !todo.is_empty() {
        // Nearest entries first; each task's best entry only, then the
        // others.
        let mut options: Vec<(f64, usize, usize)> = Vec::new();
        for (ti, (_, entries)) in todo.iter().enumerate() {
            for (ei, e) in entries.iter().enumerate() {
                let d = match here {
                    Some(h) => dist(h.p, e.pose.p),
                    None => e.pose.p[1] * 1e-6 + e.pose.p[0] * 1e-9,
                };
                options.push((d, ti, ei));
            }
        }
        options.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut chosen = None;
        // The nearest dozen entries directly, then the nearest entry of
        // the four nearest tasks through the visibility graph.
        'search: for via_graph in [false, true] {
            let mut seen = vec![false; todo.len()];
            let mut tried = 0;
            for &(_, ti, ei) in &options {
                if via_graph && seen[ti] {
                    continue;
                }
                seen[ti] = true;
                tried += 1;
                if tried > if via_graph { 4 } else { 12 } {
                    break;
                }
                let e = &todo[ti].1[ei];
                let transit = match here {
                    None => Some(Vec::new()),
                    Some(h) if !via_graph => clear.connect(h, e.pose, radius),
                    Some(h) => transits.route(h, e.pose, radius, margin, clear),
                };
                if let Some(t) = transit {
                    chosen = Some((ti, ei, t));
                    break 'search;
                }
            }
        }
        match chosen {
            Some((ti, ei, transit)) => {
                let (_, entries) = todo.remove(ti);
                let e = &entries[ei];
                path.extend(transit, Role::Transit);
                path.extend(e.pieces.iter().copied(), e.role);
                here = path.end();
            }
            None => {
                let (_, ti, _) = options[0];
                left_out.push(todo.remove(ti).0);
            }
        }
    }
    (path, left_out)
}
