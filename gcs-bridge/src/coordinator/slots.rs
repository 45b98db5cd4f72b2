//! The formation's shape (FORM_SHAPE, FORM_SPACING) as slot assignments.
//!
//! Slots are numbered across the swath from port to starboard, in the order
//! of the boats' system ids. With FORM_OFS_TYPE 0 (the default) they are
//! fixed in the plane, laid across the plan's first leg: every boat sails
//! the leader's path translated by its offset, so that on a lawnmower each
//! boat sails its own line of every band, turns on the leader's radius and
//! keeps its distance to the others through the turn. With FORM_OFS_TYPE 1
//! they turn with the virtual leader (offsets in its frame), as a rigid
//! body: the outer boat of a turn sails farther and faster.

use autopilot::formation::{Offset, OffsetFrame, SlotAssignment, Strategy};

/// FORM_SHAPE.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// 0: abreast at FORM_SPACING, each boat a fixed offset from the leader.
    LineAbreast,
    /// 1: abreast spacing, each boat FORM_SPACING further back than the one
    /// to port of it.
    Echelon,
    /// 2: in line astern: the first boat on the leader, each next one
    /// FORM_SPACING behind the boat ahead, along its track.
    Duckling,
    /// 3: abreast offsets held by the seed's potential field.
    PotentialField,
}

impl Shape {
    pub fn from_param(v: f32) -> Self {
        match v as i32 {
            0 => Shape::LineAbreast,
            1 => Shape::Echelon,
            2 => Shape::Duckling,
            _ => Shape::PotentialField,
        }
    }
}

/// How the slots lie in the plane (FORM_OFS_TYPE).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SlotFrame {
    /// 0: fixed north/east, across a line of this bearing (rad from north):
    /// "ahead" and "to starboard" are those of a boat sailing it.
    Ned { bearing_rad: f64 },
    /// 1: turning with the leader's course.
    Heading,
}

impl SlotFrame {
    /// FORM_OFS_TYPE, with the bearing of the plan's first leg.
    pub fn from_param(v: f32, bearing_rad: f64) -> Self {
        match v as i32 {
            0 => SlotFrame::Ned { bearing_rad },
            _ => SlotFrame::Heading,
        }
    }

    /// An offset `forward` m ahead and `starboard` m to starboard.
    fn offset(&self, forward: f64, starboard: f64) -> (f64, f64, OffsetFrame) {
        match *self {
            SlotFrame::Ned { bearing_rad: b } => (
                forward * b.cos() - starboard * b.sin(),
                forward * b.sin() + starboard * b.cos(),
                OffsetFrame::Ned,
            ),
            SlotFrame::Heading => (forward, starboard, OffsetFrame::Heading),
        }
    }
}

/// Where slot `k` of `n` lies across the swath, m to starboard of the
/// leader.
pub fn lateral(k: usize, n: usize, spacing: f64) -> f64 {
    (k as f64 - (n as f64 - 1.0) / 2.0) * spacing
}

/// The slots of `boats` (system ids, in slot order; `None`: a slot kept
/// empty), around the virtual leader `leader_system`, laid out in `frame`
/// (a duckling line follows its track whatever the frame).
pub fn assign(
    shape: Shape,
    spacing: f64,
    frame: SlotFrame,
    formation_id: u8,
    leader_system: u8,
    boats: &[Option<u8>],
) -> Vec<SlotAssignment> {
    let n = boats.len();
    let mut out = Vec::with_capacity(n);
    let mut ahead = leader_system;
    for (k, id) in boats.iter().enumerate() {
        let Some(id) = *id else { continue };
        let y = lateral(k, n, spacing);
        let (strategy, x, y, leader) = match shape {
            Shape::LineAbreast => (Strategy::Echelon, 0.0, y, leader_system),
            Shape::PotentialField => (Strategy::PotentialField, 0.0, y, leader_system),
            Shape::Echelon => (Strategy::Echelon, -(k as f64) * spacing, y, leader_system),
            Shape::Duckling if ahead == leader_system => (Strategy::Echelon, 0.0, 0.0, ahead),
            Shape::Duckling => (Strategy::Duckling, -spacing, 0.0, ahead),
        };
        let (x, y, offset_frame) = match strategy {
            Strategy::Duckling => (x, y, OffsetFrame::Heading),
            _ => frame.offset(x, y),
        };
        out.push(SlotAssignment {
            target_system: id,
            formation_id,
            strategy,
            slot: k as u8,
            offset_x: x as f32,
            offset_y: y as f32,
            offset_frame,
            leader_system: leader,
        });
        ahead = id;
    }
    out
}

/// The offsets from the virtual leader the boats will keep, for its speed
/// limit in turns (a duckling line is as wide as one boat).
pub fn offsets(a: &[SlotAssignment]) -> Vec<Offset> {
    a.iter()
        .map(|s| match s.strategy {
            Strategy::Duckling => Offset::heading(0.0, 0.0),
            _ => s.offset(),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn four_boats_abreast_at_eight_metres_and_the_other_shapes() {
        let boats = [Some(1), Some(2), Some(3), Some(4)];
        let h = SlotFrame::Heading;
        let a = assign(Shape::PotentialField, 8.0, h, 1, 250, &boats);
        let ys: Vec<f32> = a.iter().map(|s| s.offset_y).collect();
        assert_eq!(ys, vec![-12.0, -4.0, 4.0, 12.0]);
        assert!(a.iter().all(|s| s.strategy == Strategy::PotentialField));
        assert!(a.iter().all(|s| s.offset_frame == OffsetFrame::Heading));
        let e = assign(Shape::Echelon, 8.0, h, 1, 250, &boats);
        assert_eq!((e[3].offset_x, e[3].offset_y), (-24.0, 12.0));
        let d = assign(Shape::Duckling, 5.0, h, 1, 250, &boats);
        assert_eq!(d[0].leader_system, 250);
        assert_eq!((d[2].strategy, d[2].leader_system), (Strategy::Duckling, 2));
        // An empty slot keeps the others where they were.
        let gap = assign(
            Shape::LineAbreast,
            8.0,
            h,
            1,
            250,
            &[Some(1), None, Some(3)],
        );
        assert_eq!(gap.len(), 2);
        assert_eq!((gap[1].slot, gap[1].offset_y), (2, 8.0));
    }

    #[test]
    fn fixed_slots_lie_across_the_first_leg() {
        let boats = [Some(1), Some(2)];
        // A first leg to the east: starboard is south.
        let east = SlotFrame::from_param(0.0, std::f64::consts::FRAC_PI_2);
        let a = assign(Shape::LineAbreast, 8.0, east, 1, 250, &boats);
        assert!(a.iter().all(|s| s.offset_frame == OffsetFrame::Ned));
        assert!((a[0].offset_x - 4.0).abs() < 1e-6 && a[0].offset_y.abs() < 1e-6);
        assert!((a[1].offset_x + 4.0).abs() < 1e-6 && a[1].offset_y.abs() < 1e-6);
        // A first leg to the north: the heading frame's numbers.
        let north = SlotFrame::from_param(0.0, 0.0);
        let n = assign(Shape::Echelon, 8.0, north, 1, 250, &boats);
        assert_eq!((n[1].offset_x, n[1].offset_y), (-8.0, 4.0));
        assert_eq!(SlotFrame::from_param(1.0, 0.3), SlotFrame::Heading);
        // Duckling follows the track in either frame (its first boat sits
        // on the leader).
        let d = assign(Shape::Duckling, 5.0, east, 1, 250, &boats);
        assert_eq!((d[0].offset_x, d[0].offset_y), (0.0, 0.0));
        assert_eq!(d[1].offset_frame, OffsetFrame::Heading);
    }
}
