//! What each boat sails on its own after the formation's (or the single
//! boat's) lawnmower: the pieces of run line the lawnmower could not reach
//! (where one boat of a formation met an obstacle, or a turn did not fit)
//! and the perimeter passes. They are visited greedily, nearest entry
//! first, joined by Dubins transits, through the visibility graph where
//! the direct way is blocked. Among several boats ([`share`]) the
//! least-loaded boat takes the task nearest to it next, so that their own
//! work balances; long perimeter rings are cut first ([`cut_long`]).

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
    /// Where a piece of run line entered here ends: short of its far end
    /// where that runs into a corner too narrow to turn round in.
    to: P2,
}

/// Why a task was left out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Why {
    /// No transit into it keeps to the water.
    NoWayIn,
    /// A piece of run line with no room to turn round anywhere along it:
    /// a boat that sailed it could not leave again.
    NoWayOut,
}

impl Task {
    /// The ways into the task; a piece of run line only the ways that let
    /// the boat turn round before its end.
    fn entries(&self, r: f64, clear: &Clearance) -> Vec<Entry> {
        match self {
            Task::Run { a, b } => {
                let h = (b[1] - a[1]).atan2(b[0] - a[0]);
                [(*a, *b, h, 0), (*b, *a, h + std::f64::consts::PI, 1)]
                    .into_iter()
                    .filter_map(|(p, q, h, from)| {
                        let to = run_end(p, q, r, clear)?;
                        Some(Entry {
                            pose: Pose::new(p, h),
                            from,
                            to,
                        })
                    })
                    .collect()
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
                            to: first.start().p,
                        })
                    })
                    .collect()
            }
        }
    }

    /// What is sailed when the task is entered at `e`.
    fn sail(&self, e: &Entry, path: &mut Path) {
        match self {
            Task::Run { .. } => {
                path.push(
                    Piece::Line {
                        a: e.pose.p,
                        b: e.to,
                    },
                    Role::Run,
                );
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

    /// Its length, m: what it sounds.
    pub fn length(&self) -> f64 {
        match self {
            Task::Run { a, b } => dist(*a, *b),
            Task::Perimeter(p) => p.length(),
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

/// The end of a run line from `p` towards `q`: `q`, or pulled back in
/// quarter radius steps to where the boat can turn round (a corner too
/// narrow to turn in is a dead end); none when it can nowhere past `p`.
fn run_end(p: P2, q: P2, r: f64, clear: &Clearance) -> Option<P2> {
    let len = dist(p, q);
    if len < 1e-9 {
        return None;
    }
    let u = [(q[0] - p[0]) / len, (q[1] - p[1]) / len];
    let h = u[1].atan2(u[0]);
    let mut back = 0.0;
    while back < len {
        let e = [q[0] - back * u[0], q[1] - back * u[1]];
        if clear.can_turn_round(Pose::new(e, h), r) {
            return Some(e);
        }
        back += r / 4.0;
    }
    None
}

/// Perimeter passes longer than `max_len` cut into open chains of whole
/// links of about that length, so that several boats can share a long
/// ring; other tasks as they are.
pub fn cut_long(tasks: Vec<Task>, max_len: f64) -> Vec<Task> {
    let mut out = Vec::with_capacity(tasks.len());
    for t in tasks {
        match t {
            Task::Perimeter(p) if max_len > 0.0 && p.length() > 1.5 * max_len => {
                let parts = (p.length() / max_len).round().max(2.0);
                let each = p.length() / parts;
                let mut cur: Vec<Vec<Piece>> = Vec::new();
                let mut len = 0.0;
                for link in p.links {
                    len += link.iter().map(Piece::length).sum::<f64>();
                    cur.push(link);
                    if len >= each {
                        out.push(Task::Perimeter(headland::Pass {
                            level: p.level,
                            links: std::mem::take(&mut cur),
                            closed: false,
                        }));
                        len = 0.0;
                    }
                }
                if !cur.is_empty() {
                    out.push(Task::Perimeter(headland::Pass {
                        level: p.level,
                        links: cur,
                        closed: false,
                    }));
                }
            }
            t => out.push(t),
        }
    }
    out
}

/// The boat's own route over `tasks`, from `start` (or from the first
/// task when there is none). Returns the path and the tasks left out, and
/// why.
pub fn route(
    start: Option<Pose>,
    tasks: Vec<Task>,
    radius: f64,
    margin: f64,
    clear: &Clearance,
    transits: &Transits,
) -> (Path, Vec<(Task, Why)>) {
    let (mut paths, left) = share(&[(start, 0.0)], tasks, radius, margin, clear, transits);
    (paths.pop().unwrap_or_default(), left)
}

/// `tasks` shared among boats, each given as where it starts (`None`:
/// at its first task) and the load it already has (metres it sails
/// before, at the same speed): the least-loaded boat takes the task
/// nearest to it next, so that the boats' work balances. Returns each
/// boat's path and the tasks no boat can sail, and why.
pub fn share(
    boats: &[(Option<Pose>, f64)],
    tasks: Vec<Task>,
    radius: f64,
    margin: f64,
    clear: &Clearance,
    transits: &Transits,
) -> (Vec<Path>, Vec<(Task, Why)>) {
    let mut paths = vec![Path::default(); boats.len()];
    let mut here: Vec<Option<Pose>> = boats.iter().map(|b| b.0).collect();
    let mut load: Vec<f64> = boats.iter().map(|b| b.1).collect();
    let mut left_out = Vec::new();
    let mut todo: Vec<(Task, Vec<Entry>)> = Vec::new();
    for t in tasks {
        let e = t.entries(radius, clear);
        if e.is_empty() {
            left_out.push((t, Why::NoWayOut));
        } else {
            todo.push((t, e));
        }
    }
    if boats.is_empty() {
        left_out.extend(todo.into_iter().map(|(t, _)| (t, Why::NoWayIn)));
        return (paths, left_out);
    }
    while !todo.is_empty() {
        let mut order: Vec<usize> = (0..boats.len()).collect();
        order.sort_by(|&a, &b| load[a].total_cmp(&load[b]).then(a.cmp(&b)));
        let mut chosen = None;
        let mut nearest_of_first = None;
        for &j in &order {
            let (pick, nearest) = pick(here[j], &todo, radius, margin, clear, transits);
            nearest_of_first.get_or_insert(nearest);
            if let Some((ti, ei, transit)) = pick {
                chosen = Some((j, ti, ei, transit));
                break;
            }
        }
        match chosen {
            Some((j, ti, ei, transit)) => {
                let (task, entries) = todo.remove(ti);
                let before = paths[j].length();
                paths[j].extend(transit, Role::Transit);
                task.sail(&entries[ei], &mut paths[j]);
                load[j] += paths[j].length() - before;
                if let Some(rest) = task.rest(&entries[ei]) {
                    let e = rest.entries(radius, clear);
                    todo.push((rest, e));
                }
                here[j] = paths[j].end();
            }
            None => {
                let ti = nearest_of_first.unwrap_or(0);
                left_out.push((todo.remove(ti).0, Why::NoWayIn));
            }
        }
    }
    (paths, left_out)
}

/// The task a boat at `here` sails next: the nearest dozen entries
/// directly, then the nearest entry of the four nearest tasks through the
/// visibility graph. Returns it (task, entry, transit), and the nearest
/// task.
#[allow(clippy::type_complexity)]
fn pick(
    here: Option<Pose>,
    todo: &[(Task, Vec<Entry>)],
    radius: f64,
    margin: f64,
    clear: &Clearance,
    transits: &Transits,
) -> (Option<(usize, usize, Vec<Piece>)>, usize) {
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
    let nearest = options.first().map_or(0, |o| o.1);
    for via_graph in [false, true] {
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
                return (Some((ti, ei, t)), nearest);
            }
        }
    }
    (None, nearest)
}
