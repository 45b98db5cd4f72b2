//! Mission items and plans, kept exactly as they travel in `MISSION_ITEM_INT`.
//!
//! Items keep their raw `frame` and `command` numbers so that whatever a
//! client uploaded is stored and echoed back bit for bit (QGC sends frame 3,
//! MAVSDK frame 6, and both expect to download what they sent). Meaning is
//! given by the typed views ([`MissionItem::nav_target`], [`Cmd`]), never by
//! rewriting the stored item.

use crate::geo::Geo;

/// `MAV_MISSION_TYPE`: each type has its own store on the vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum MissionType {
    Mission = 0,
    Fence = 1,
    Rally = 2,
}

impl MissionType {
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            0 => Some(Self::Mission),
            1 => Some(Self::Fence),
            2 => Some(Self::Rally),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Mission => "mission",
            Self::Fence => "fence",
            Self::Rally => "rally",
        }
    }
}

/// `MAV_FRAME` numbers used by mission items.
pub mod frame {
    pub const GLOBAL: u8 = 0;
    pub const LOCAL_NED: u8 = 1;
    pub const MISSION: u8 = 2;
    pub const GLOBAL_RELATIVE_ALT: u8 = 3;
    pub const LOCAL_ENU: u8 = 4;
    pub const GLOBAL_INT: u8 = 5;
    pub const GLOBAL_RELATIVE_ALT_INT: u8 = 6;
    pub const GLOBAL_TERRAIN_ALT: u8 = 10;
    pub const GLOBAL_TERRAIN_ALT_INT: u8 = 11;

    /// Frames whose x/y are latitude/longitude in degrees * 1e7.
    pub fn is_global(f: u8) -> bool {
        matches!(
            f,
            GLOBAL
                | GLOBAL_RELATIVE_ALT
                | GLOBAL_INT
                | GLOBAL_RELATIVE_ALT_INT
                | GLOBAL_TERRAIN_ALT
                | GLOBAL_TERRAIN_ALT_INT
        )
    }
}

/// `MAV_CMD` numbers of the commands a survey boat's missions use.
pub mod cmd {
    pub const NAV_WAYPOINT: u16 = 16;
    pub const NAV_LOITER_UNLIM: u16 = 17;
    pub const NAV_LOITER_TURNS: u16 = 18;
    pub const NAV_LOITER_TIME: u16 = 19;
    pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
    pub const NAV_LAND: u16 = 21;
    pub const NAV_TAKEOFF: u16 = 22;
    pub const CONDITION_DELAY: u16 = 112;
    pub const CONDITION_DISTANCE: u16 = 114;
    pub const DO_JUMP: u16 = 177;
    pub const DO_CHANGE_SPEED: u16 = 178;
    pub const DO_SET_HOME: u16 = 179;
    pub const NAV_FENCE_RETURN_POINT: u16 = 5000;
    pub const NAV_FENCE_POLYGON_VERTEX_INCLUSION: u16 = 5001;
    pub const NAV_FENCE_POLYGON_VERTEX_EXCLUSION: u16 = 5002;
    pub const NAV_FENCE_CIRCLE_INCLUSION: u16 = 5003;
    pub const NAV_FENCE_CIRCLE_EXCLUSION: u16 = 5004;
    pub const NAV_RALLY_POINT: u16 = 5100;
}

/// One mission item, field for field as in `MISSION_ITEM_INT` (without the
/// addressing). `x`/`y` are latitude/longitude * 1e7 in global frames and
/// metres * 1e4 in local ones, as the message defines.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionItem {
    pub seq: u16,
    pub frame: u8,
    pub command: u16,
    pub current: u8,
    pub autocontinue: u8,
    pub param1: f32,
    pub param2: f32,
    pub param3: f32,
    pub param4: f32,
    pub x: i32,
    pub y: i32,
    pub z: f32,
    pub mission_type: MissionType,
}

impl MissionItem {
    /// A navigation waypoint at a global position (frame 3, relative altitude).
    pub fn waypoint(seq: u16, at: Geo) -> Self {
        let (x, y) = at.to_e7();
        Self {
            seq,
            frame: frame::GLOBAL_RELATIVE_ALT,
            command: cmd::NAV_WAYPOINT,
            current: 0,
            autocontinue: 1,
            param1: 0.0,
            param2: 0.0,
            param3: 0.0,
            param4: f32::NAN,
            x,
            y,
            z: at.alt_m as f32,
            mission_type: MissionType::Mission,
        }
    }

    /// A command item with no position (frame 2, MISSION).
    pub fn command(seq: u16, command: u16, params: [f32; 4]) -> Self {
        Self {
            seq,
            frame: frame::MISSION,
            command,
            current: 0,
            autocontinue: 1,
            param1: params[0],
            param2: params[1],
            param3: params[2],
            param4: params[3],
            x: 0,
            y: 0,
            z: 0.0,
            mission_type: MissionType::Mission,
        }
    }

    /// The item's position when its frame is global.
    pub fn global_position(&self) -> Option<Geo> {
        frame::is_global(self.frame).then(|| Geo::from_e7(self.x, self.y, self.z as f64))
    }

    /// Bitwise equality, so that NaN parameters (QGC sends yaw = NaN) compare
    /// equal to themselves: the check a round trip must pass.
    pub fn same_bits(&self, other: &Self) -> bool {
        self.seq == other.seq
            && self.frame == other.frame
            && self.command == other.command
            && self.current == other.current
            && self.autocontinue == other.autocontinue
            && self.param1.to_bits() == other.param1.to_bits()
            && self.param2.to_bits() == other.param2.to_bits()
            && self.param3.to_bits() == other.param3.to_bits()
            && self.param4.to_bits() == other.param4.to_bits()
            && self.x == other.x
            && self.y == other.y
            && self.z.to_bits() == other.z.to_bits()
            && self.mission_type == other.mission_type
    }
}

/// A complete plan of one mission type, items numbered 0..n.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MissionPlan {
    pub items: Vec<MissionItem>,
}

impl MissionPlan {
    pub fn new(items: Vec<MissionItem>) -> Self {
        Self { items }
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Renumber `seq` 0..n in order.
    pub fn renumber(&mut self) {
        for (i, it) in self.items.iter_mut().enumerate() {
            it.seq = i as u16;
        }
    }

    /// Bitwise equality of every item (see [`MissionItem::same_bits`]).
    pub fn same_bits(&self, other: &Self) -> bool {
        self.items.len() == other.items.len()
            && self
                .items
                .iter()
                .zip(&other.items)
                .all(|(a, b)| a.same_bits(b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn waypoint_keeps_position_to_1e7() {
        let g = Geo::new(57.0501234, 9.9209876, 0.0);
        let it = MissionItem::waypoint(3, g);
        let back = it.global_position().unwrap();
        assert!((back.lat_deg - g.lat_deg).abs() < 1e-7);
        assert!((back.lon_deg - g.lon_deg).abs() < 1e-7);
        assert_eq!(it.seq, 3);
    }

    #[test]
    fn nan_params_compare_equal_bitwise_only() {
        let a = MissionItem::waypoint(0, Geo::new(1.0, 2.0, 0.0));
        assert_ne!(a, a, "NaN yaw makes PartialEq false");
        assert!(a.same_bits(&a));
    }

    #[test]
    fn command_items_have_no_position() {
        let it = MissionItem::command(1, cmd::DO_CHANGE_SPEED, [1.0, 2.0, -1.0, 0.0]);
        assert!(it.global_position().is_none());
    }

    #[test]
    fn renumber_orders_seq() {
        let mut p = MissionPlan::new(vec![
            MissionItem::command(7, cmd::DO_JUMP, [0.0; 4]),
            MissionItem::command(9, cmd::DO_JUMP, [0.0; 4]),
        ]);
        p.renumber();
        assert_eq!(
            p.items.iter().map(|i| i.seq).collect::<Vec<_>>(),
            vec![0, 1]
        );
        assert!(MissionType::from_u8(3).is_none());
    }
}
