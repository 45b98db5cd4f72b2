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

/// A way into a task: where it starts, and which way (a run line) or from
/// which link (a perimeter pass) it is then sailed.
struct Entry {
    pose: Pose,
    from: usize,
}

impl Task {
    fn entries(&self) -> Vec<Entry> {
        match self {
            Task::Run { a, b } => {
                let h = (b[1] - a[1]).atan2(b[0] - a[0]);
                vec![
                    Entry {
                        pose: Pose::new(*a, h),
                        from: 0,
                    },
                    Entry {
                        pose: Pose::new(*b, h + std::f64::consts::PI),
                        from: 1,
                    },
                ]
            }
            Task::Perimeter(p) => {
                // A closed pass is sailed round from any link; an open one
                // from any link to its end, the part before it left as a
                // task of its own.
                (0..p.links.len())
                    .filter_map(|k| {
                        let first = p.links[k].first()?;
                        Some(Entry {
                            pose: first.start(),
                            from: k,
                        })
                    })
                    .collect()
            }
        }
    }

    /// What is sailed when the task is entered at `e`.
    fn sail(&self, e: &Entry, path: &mut Path) {
        match self {
            Task::Run { a, b } => {
                let (p, q) = if e.from == 0 { (*a, *b) } else { (*b, *a) };
                path.push(Piece::Line { a: p, b: q }, Role::Run);
            }
            Task::Perimeter(p) if p.closed => {
                let n = p.links.len();
                for j in 0..n {
                    path.extend(p.links[(e.from + j) % n].iter().copied(), Role::Perimeter);
                }
            }
            Task::Perimeter(p) => {
                for link in &p.links[e.from..] {
                    path.extend(link.iter().copied(), Role::Perimeter);
                }
            }
        }
    }

    /// What is left of the task after entering it at `e`.
    fn rest(&self, e: &Entry) -> Option<Task> {
        match self {
            Task::Perimeter(p) if !p.closed && e.from > 0 => {
                Some(Task::Perimeter(headland::Pass {
                    level: p.level,
                    links: p.links[..e.from].to_vec(),
                    closed: false,
                }))
            }
            _ => None,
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
                let (task, entries) = todo.remove(ti);
                path.extend(transit, Role::Transit);
                task.sail(&entries[ei], &mut path);
                if let Some(rest) = task.rest(&entries[ei]) {
                    let e = rest.entries();
                    todo.push((rest, e));
                }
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
