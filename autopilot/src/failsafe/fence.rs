//! The geofence, as ArduPilot Rover's `AC_Fence` and `AC_PolyFence_loader`
//! with Rover's `fence_check`.
//!
//! The fence is the stored fence plan (mission type 1: inclusion and
//! exclusion polygons, inclusion and exclusion circles, the return point)
//! and, with FENCE_TYPE's circle bit, a circle of FENCE_RADIUS around home,
//! in the boat's local NED frame (`mission::geo`). The boat is inside when
//! it is inside every inclusion zone (their intersection, AC_PolyFence's
//! default) and outside every exclusion zone; the home circle is one more
//! inclusion zone. A boundary line counts as inside.
//!
//! As Rover does it:
//! - The fence is checked at every control step while FENCE_ENABLE is 1,
//!   armed or not: a breach while disarmed clears SYS_STATUS's GEOFENCE
//!   health bit, counts in FENCE_STATUS and refuses arming ("PreArm:
//!   Vehicle breaching Polygon fence"), but takes no action.
//! - A new breach while armed is told ("Fence Breached", NOTICE, as
//!   ArduPilot words it) and takes FENCE_ACTION once, with Rover's fallbacks
//!   (RTL or else HOLD, ...); more than 100 m outside (AC_FENCE_GIVE_UP_DISTANCE)
//!   it is HOLD whatever FENCE_ACTION says. 0 reports only.
//! - The home circle has a backup fence 20 m beyond the distance at which
//!   it was breached: going on past it is a new breach (told and acted on
//!   again). The polygon fence has none.
//! - Recovery: back inside, the breach clears (health bit set again,
//!   FENCE_STATUS `breach_status` 0); no text, and the mode is not given
//!   back.
//! - FENCE_MARGIN is the distance the boat's plans keep from the fence: a
//!   mission whose waypoints or legs come closer than that (or leave it)
//!   is refused at upload, and AUTO does not start it. It does not move the
//!   breach line, as in ArduPilot.
//! - The return point (5000) is kept but not sailed to: Rover's RTL goes
//!   home.

use mission::geo::LocalFrame;
use mission::item::{cmd, MissionPlan};
use mission::protocol::first_item_is_home;
use nalgebra::Vector2;

use super::FsAction;
use crate::params::{ParamDef, ParamStore};

/// FENCE_TYPE's bit for the circle around home.
pub const TYPE_CIRCLE: u8 = 2;
/// FENCE_TYPE's bit for the fence plan's polygons and circles.
pub const TYPE_POLYGON: u8 = 4;

/// A breach further out than this is met with HOLD (Rover's give-up
/// distance), m.
pub const GIVE_UP_DISTANCE_M: f64 = 100.0;
/// The home circle's backup fence lies this far beyond the breach, m.
pub const CIRCLE_BACKUP_M: f64 = 20.0;

pub const PARAMS: &[ParamDef] = &[
    ParamDef::int("FENCE_ENABLE", 0.0, 1.0, 0.0, "Fence: 0 Disabled, 1 Enabled"),
    ParamDef::bitmask(
        "FENCE_TYPE",
        (TYPE_CIRCLE | TYPE_POLYGON) as u32,
        6.0,
        "Fence types (bitmask): 2 Circle centred on home (FENCE_RADIUS), 4 Inclusion/exclusion polygons and circles of the fence plan",
    ),
    ParamDef::int(
        "FENCE_ACTION",
        0.0,
        6.0,
        1.0,
        "Fence breach action: 0 Report only, 1 RTL or Hold, 2 Hold, 3 SmartRTL or RTL or Hold, 4 SmartRTL or Hold, 5 Terminate (disarm), 6 Loiter or Hold",
    ),
    ParamDef::real(
        "FENCE_RADIUS",
        "m",
        30.0,
        10000.0,
        300.0,
        "Radius of the circle fence around home (FENCE_TYPE bit 2)",
    ),
    ParamDef::real(
        "FENCE_MARGIN",
        "m",
        1.0,
        10.0,
        2.0,
        "Distance the boat's plans keep from the fence: missions coming closer are refused",
    ),
];

/// The fence parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FenceSettings {
    pub enabled: bool,
    /// FENCE_TYPE's bits.
    pub types: u8,
    pub action: FsAction,
    pub radius_m: f64,
    pub margin_m: f64,
}

impl FenceSettings {
    pub fn from_params(p: &ParamStore) -> Self {
        Self {
            enabled: p.get("FENCE_ENABLE") != 0.0,
            types: p.get("FENCE_TYPE") as u8,
            action: match p.get("FENCE_ACTION") as i32 {
                6 => FsAction::LoiterOrHold,
                n => FsAction::from_number(n as f32).unwrap_or(FsAction::Rtl),
            },
            radius_m: f64::from(p.get("FENCE_RADIUS")),
            margin_m: f64::from(p.get("FENCE_MARGIN")),
        }
    }
}

/// One zone of the fence, in the local frame (north, east m).
#[derive(Debug, Clone, PartialEq)]
pub enum Zone {
    Polygon {
        inclusion: bool,
        /// The plan item of its first vertex.
        seq: u16,
        vertices: Vec<Vector2<f64>>,
    },
    Circle {
        inclusion: bool,
        /// The plan item (`None`: the home circle of FENCE_RADIUS).
        seq: Option<u16>,
        center: Vector2<f64>,
        radius_m: f64,
    },
}

impl Zone {
    pub fn inclusion(&self) -> bool {
        match self {
            Zone::Polygon { inclusion, .. } | Zone::Circle { inclusion, .. } => *inclusion,
        }
    }

    /// How far `p` is on the wrong side of this zone's boundary, m:
    /// positive outside an inclusion or inside an exclusion (breached),
    /// negative the clearance on the right side.
    pub fn breach_distance(&self, p: Vector2<f64>) -> f64 {
        match self {
            Zone::Polygon {
                inclusion,
                vertices,
                ..
            } => {
                let d = distance_to_boundary(p, vertices);
                let inside = point_in_polygon(p, vertices);
                if inside == *inclusion {
                    -d
                } else {
                    d
                }
            }
            Zone::Circle {
                inclusion,
                center,
                radius_m,
                ..
            } => {
                let r = (p - center).norm();
                if *inclusion {
                    r - radius_m
                } else {
                    radius_m - r
                }
            }
        }
    }

    /// Whether `p` breaches this zone: outside an inclusion or inside an
    /// exclusion (on the boundary line is no breach).
    pub fn breached(&self, p: Vector2<f64>) -> bool {
        match self {
            Zone::Polygon {
                inclusion,
                vertices,
                ..
            } => {
                let on_edge = distance_to_boundary(p, vertices) < 1e-9;
                let inside = on_edge || point_in_polygon(p, vertices);
                if *inclusion {
                    !inside
                } else {
                    inside && !on_edge
                }
            }
            Zone::Circle { .. } => self.breach_distance(p) > 0.0,
        }
    }

    /// The least clearance of the leg `a`-`b` from this zone's boundary, m,
    /// on the right side (negative: some of the leg breaches the zone).
    pub fn leg_clearance(&self, a: Vector2<f64>, b: Vector2<f64>) -> f64 {
        if self.breached(a) || self.breached(b) {
            return -self
                .breach_distance(a)
                .max(self.breach_distance(b))
                .max(0.0);
        }
        match self {
            Zone::Polygon { vertices, .. } => {
                // Both ends on the right side: the leg breaches only by
                // crossing an edge, and then its distance to that edge is 0.
                let n = vertices.len();
                (0..n)
                    .map(|i| segment_distance(a, b, vertices[i], vertices[(i + 1) % n]))
                    .fold(f64::INFINITY, f64::min)
            }
            Zone::Circle {
                inclusion,
                center,
                radius_m,
                ..
            } => {
                if *inclusion {
                    // A disc is convex: the ends are the leg's furthest points.
                    radius_m - (a - center).norm().max((b - center).norm())
                } else {
                    point_segment_distance(*center, a, b) - radius_m
                }
            }
        }
    }
}

/// Crossing-number test (the boundary is undecided: see [`Zone::breached`]).
pub fn point_in_polygon(p: Vector2<f64>, v: &[Vector2<f64>]) -> bool {
    let n = v.len();
    let mut inside = false;
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        let (a, b) = (v[i], v[j]);
        if (a.y > p.y) != (b.y > p.y) {
            let x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
            if p.x < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

fn point_segment_distance(p: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    (nearest_on_segment(p, a, b) - p).norm()
}

fn distance_to_boundary(p: Vector2<f64>, v: &[Vector2<f64>]) -> f64 {
    let n = v.len();
    (0..n)
        .map(|i| point_segment_distance(p, v[i], v[(i + 1) % n]))
        .fold(f64::INFINITY, f64::min)
}

fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

fn segments_intersect(a: Vector2<f64>, b: Vector2<f64>, c: Vector2<f64>, d: Vector2<f64>) -> bool {
    let d1 = cross(b - a, c - a);
    let d2 = cross(b - a, d - a);
    let d3 = cross(d - c, a - c);
    let d4 = cross(d - c, b - c);
    (d1 * d2 < 0.0) && (d3 * d4 < 0.0)
}

/// Distance between the segments `a`-`b` and `c`-`d` (0 when they cross).
fn segment_distance(a: Vector2<f64>, b: Vector2<f64>, c: Vector2<f64>, d: Vector2<f64>) -> f64 {
    if segments_intersect(a, b, c, d) {
        return 0.0;
    }
    point_segment_distance(a, c, d)
        .min(point_segment_distance(b, c, d))
        .min(point_segment_distance(c, a, b))
        .min(point_segment_distance(d, a, b))
}

/// The zones of a fence plan in `frame` (items already validated by the
/// mission protocol: polygons whole, radii positive), and its return point.
pub fn plan_zones(plan: &MissionPlan, frame: &LocalFrame) -> (Vec<Zone>, Option<Vector2<f64>>) {
    let local = |it: &mission::item::MissionItem| {
        let n = it
            .global_position()
            .map(|g| frame.to_ned(g))
            .unwrap_or_default();
        Vector2::new(n.north, n.east)
    };
    let mut zones = Vec::new();
    let mut ret = None;
    let items = &plan.items;
    let mut i = 0;
    while i < items.len() {
        let it = &items[i];
        match it.command {
            cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION | cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION => {
                let n = (it.param1.max(1.0) as usize).min(items.len() - i);
                zones.push(Zone::Polygon {
                    inclusion: it.command == cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                    seq: it.seq,
                    vertices: items[i..i + n].iter().map(local).collect(),
                });
                i += n;
                continue;
            }
            cmd::NAV_FENCE_CIRCLE_INCLUSION | cmd::NAV_FENCE_CIRCLE_EXCLUSION => {
                zones.push(Zone::Circle {
                    inclusion: it.command == cmd::NAV_FENCE_CIRCLE_INCLUSION,
                    seq: Some(it.seq),
                    center: local(it),
                    radius_m: f64::from(it.param1),
                })
            }
            cmd::NAV_FENCE_RETURN_POINT => ret = Some(local(it)),
            _ => {}
        }
        i += 1;
    }
    (zones, ret)
}

/// A point of the fence's boundary near the boat: what keeping clear of
/// another boat must not push it through ([`Fence::walls_near`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wall {
    /// Unit vector from the wall towards the water the boat may sail
    /// (north, east).
    pub inward: Vector2<f64>,
    /// Distance from the boat to the wall, m (negative: breached by that
    /// much).
    pub clearance_m: f64,
}

/// The point of the segment `a`-`b` nearest to `p`.
fn nearest_on_segment(p: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>) -> Vector2<f64> {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(&ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    a + ab * t
}

impl Zone {
    /// The boundary's points nearest to `p` within `range_m`: one per
    /// polygon edge, one for a circle.
    fn walls_near(&self, p: Vector2<f64>, range_m: f64, out: &mut Vec<Wall>) {
        let breached = self.breached(p);
        let mut push = |q: Vector2<f64>| {
            let rel = p - q;
            let d = rel.norm();
            if d > range_m || d < 1e-9 {
                return;
            }
            let toward_p = rel / d;
            out.push(if breached {
                Wall {
                    inward: -toward_p,
                    clearance_m: -d,
                }
            } else {
                Wall {
                    inward: toward_p,
                    clearance_m: d,
                }
            });
        };
        match self {
            Zone::Polygon { vertices, .. } => {
                let n = vertices.len();
                for i in 0..n {
                    push(nearest_on_segment(p, vertices[i], vertices[(i + 1) % n]));
                }
            }
            Zone::Circle {
                center, radius_m, ..
            } => {
                let rel = p - center;
                let r = rel.norm();
                if r > 1e-9 {
                    push(center + rel * (radius_m / r));
                }
            }
        }
    }
}

/// The fence as it stands: the enabled zones in the local frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Fence {
    /// FENCE_TYPE bits whose zones are here (ArduPilot's `present()`).
    pub present: u8,
    /// The plan's zones (with FENCE_TYPE's polygon bit).
    pub plan: Vec<Zone>,
    /// The home circle (with FENCE_TYPE's circle bit, once home is known).
    pub circle: Option<Zone>,
    pub return_point: Option<Vector2<f64>>,
}

impl Fence {
    /// The fence of `plan` and `home` under `s`, in `frame`.
    pub fn build(
        plan: &MissionPlan,
        frame: &LocalFrame,
        home: Option<Vector2<f64>>,
        s: &FenceSettings,
    ) -> Self {
        let (zones, return_point) = plan_zones(plan, frame);
        let mut f = Fence {
            return_point,
            ..Fence::default()
        };
        if s.types & TYPE_POLYGON != 0 && !zones.is_empty() {
            f.present |= TYPE_POLYGON;
            f.plan = zones;
        }
        if s.types & TYPE_CIRCLE != 0 {
            f.present |= TYPE_CIRCLE;
            f.circle = home.map(|center| Zone::Circle {
                inclusion: true,
                seq: None,
                center,
                radius_m: s.radius_m,
            });
        }
        f
    }

    /// The FENCE_TYPE bits `p` breaches.
    pub fn breaches(&self, p: Vector2<f64>) -> u8 {
        let mut b = 0;
        if self.plan.iter().any(|z| z.breached(p)) {
            b |= TYPE_POLYGON;
        }
        if self.circle.as_ref().is_some_and(|z| z.breached(p)) {
            b |= TYPE_CIRCLE;
        }
        b
    }

    /// The greatest distance `p` is outside the fences of `types`, m
    /// (negative: inside by that much).
    pub fn breach_distance(&self, p: Vector2<f64>, types: u8) -> f64 {
        let mut zones: Vec<&Zone> = Vec::new();
        if types & TYPE_POLYGON != 0 {
            zones.extend(self.plan.iter());
        }
        if types & TYPE_CIRCLE != 0 {
            zones.extend(self.circle.iter());
        }
        zones
            .iter()
            .map(|z| z.breach_distance(p))
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// The walls of every zone within `range_m` of `p` (see [`Wall`]),
    /// into `out` (cleared first).
    pub fn walls_near(&self, p: Vector2<f64>, range_m: f64, out: &mut Vec<Wall>) {
        out.clear();
        for z in self.zones() {
            z.walls_near(p, range_m, out);
        }
    }

    fn zones(&self) -> impl Iterator<Item = &Zone> {
        self.plan.iter().chain(self.circle.iter())
    }

    /// The first place where a mission (type 0) leaves the fence or comes
    /// within `margin_m` of it: its navigation items with a position, in
    /// order (a home item 0 left out: the boat does not sail to it), and
    /// the legs between consecutive ones. Jumps, the leg from wherever the
    /// boat is to the first item and RTL's way home are not checked.
    pub fn mission_leaves(
        &self,
        mission: &MissionPlan,
        frame: &LocalFrame,
        margin_m: f64,
    ) -> Option<Leaves> {
        let skip = usize::from(first_item_is_home(mission));
        let points: Vec<(u16, Vector2<f64>)> = mission
            .items
            .iter()
            .skip(skip)
            .filter(|it| {
                matches!(
                    it.command,
                    cmd::NAV_WAYPOINT
                        | cmd::NAV_LOITER_UNLIM
                        | cmd::NAV_LOITER_TURNS
                        | cmd::NAV_LOITER_TIME
                )
            })
            .filter_map(|it| {
                let n = frame.to_ned(it.global_position()?);
                Some((it.seq, Vector2::new(n.north, n.east)))
            })
            .collect();
        for &(seq, p) in &points {
            let worst = self
                .zones()
                .map(|z| z.breach_distance(p))
                .fold(f64::NEG_INFINITY, f64::max);
            if self.zones().any(|z| z.breached(p)) {
                return Some(Leaves::Item { seq, margin: false });
            }
            if worst > -margin_m {
                return Some(Leaves::Item { seq, margin: true });
            }
        }
        for w in points.windows(2) {
            let ((from, a), (to, b)) = (w[0], w[1]);
            let clearance = self
                .zones()
                .map(|z| z.leg_clearance(a, b))
                .fold(f64::INFINITY, f64::min);
            if clearance <= 0.0 {
                return Some(Leaves::Leg {
                    from,
                    to,
                    margin: false,
                });
            }
            if clearance < margin_m {
                return Some(Leaves::Leg {
                    from,
                    to,
                    margin: true,
                });
            }
        }
        None
    }
}

/// Where a mission leaves the fence (`margin`: it stays inside, but closer
/// than FENCE_MARGIN).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Leaves {
    Item { seq: u16, margin: bool },
    Leg { from: u16, to: u16, margin: bool },
}

impl std::fmt::Display for Leaves {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let how = |margin: bool, outside: &'static str| {
            if margin {
                "within fence margin"
            } else {
                outside
            }
        };
        match *self {
            Leaves::Item { seq, margin } => {
                write!(f, "item {seq} {}", how(margin, "outside fence"))
            }
            Leaves::Leg { from, to, margin } => {
                write!(f, "leg {from}-{to} {}", how(margin, "crosses fence"))
            }
        }
    }
}

/// ArduPilot's names of the fence types in `bits` ("Circle and Polygon
/// fences").
pub fn fence_names(bits: u8) -> String {
    let names: Vec<&str> = [(TYPE_CIRCLE, "Circle"), (TYPE_POLYGON, "Polygon")]
        .iter()
        .filter(|(b, _)| bits & b != 0)
        .map(|(_, n)| *n)
        .collect();
    let plural = if names.len() > 1 { "s" } else { "" };
    format!("{} fence{plural}", names.join(" and "))
}

/// A new breach the caller must tell and act on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewBreach {
    /// The FENCE_TYPE bits newly breached.
    pub types: u8,
    /// How far outside those fences, m.
    pub distance_m: f64,
    /// The boat is armed: tell it and take the action.
    pub armed: bool,
}

/// The breach state of the fence (AC_Fence's bookkeeping).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FenceWatch {
    /// FENCE_TYPE bits breached now.
    breaches: u8,
    /// Breaches so far (at most 65500, as ArduPilot counts).
    count: u16,
    /// When the current (or last) breach began, s.
    breach_t: Option<f64>,
    /// The home circle's backup radius after a breach (0: none).
    circle_backup_m: f64,
}

impl FenceWatch {
    /// Checks `pos` at `now` against `fence` (`None`: FENCE_ENABLE 0 or no
    /// frame yet, which clears every breach). Without a position the
    /// breach state is kept.
    pub fn update(
        &mut self,
        now: f64,
        fence: Option<&Fence>,
        pos: Option<Vector2<f64>>,
        armed: bool,
    ) -> Option<NewBreach> {
        let Some(fence) = fence else {
            self.breaches = 0;
            self.circle_backup_m = 0.0;
            return None;
        };
        let p = pos?;
        let now_breached = fence.breaches(p);
        let mut new = now_breached & !self.breaches;
        if now_breached & TYPE_CIRCLE != 0 {
            let home_d = fence
                .circle
                .as_ref()
                .map_or(0.0, |z| z.breach_distance(p) + circle_radius(z));
            if new & TYPE_CIRCLE != 0 {
                self.circle_backup_m = home_d + CIRCLE_BACKUP_M;
            } else if self.circle_backup_m > 0.0 && home_d >= self.circle_backup_m {
                new |= TYPE_CIRCLE;
                self.circle_backup_m = home_d + CIRCLE_BACKUP_M;
            }
        } else {
            self.circle_backup_m = 0.0;
        }
        if new != 0 {
            if self.breaches == 0 {
                self.breach_t = Some(now);
            }
            self.count = self.count.saturating_add(1).min(65500);
        }
        self.breaches = now_breached;
        (new != 0).then(|| NewBreach {
            types: new,
            distance_m: fence.breach_distance(p, new),
            armed,
        })
    }

    /// The FENCE_TYPE bits breached now.
    pub fn breaches(&self) -> u8 {
        self.breaches
    }

    pub fn count(&self) -> u16 {
        self.count
    }

    /// When the current or last breach began.
    pub fn breach_time(&self) -> Option<f64> {
        self.breach_t
    }
}

fn circle_radius(z: &Zone) -> f64 {
    match z {
        Zone::Circle { radius_m, .. } => *radius_m,
        Zone::Polygon { .. } => 0.0,
    }
}

#[cfg(test)]
mod tests;
