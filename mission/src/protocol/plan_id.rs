//! The opaque plan id (`MISSION_ACK.opaque_id`, `MISSION_COUNT.opaque_id`,
//! `MISSION_CURRENT.mission_id/fence_id/rally_points_id`).
//!
//! A CRC-32 (IEEE) over the mission type and every stored field of every
//! item, bit for bit, as ArduPilot and PX4 derive theirs from the plan's
//! content: any change to the plan changes the id, re-uploading the same plan
//! gives the same id (clients cache plans by it), and the id survives a
//! restart without being stored. 0 means "no plan", as the protocol defines;
//! a non-empty plan whose CRC happens to be 0 gets 1.

use crate::item::{MissionPlan, MissionType};

const POLY: u32 = 0xEDB8_8320;

const fn table() -> [u32; 256] {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { POLY ^ (c >> 1) } else { c >> 1 };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}

static TABLE: [u32; 256] = table();

/// Running CRC-32 (IEEE 802.3, reflected, as zlib).
#[derive(Debug, Clone, Copy)]
pub struct Crc32(u32);

impl Default for Crc32 {
    fn default() -> Self {
        Self(0xFFFF_FFFF)
    }
}

impl Crc32 {
    pub fn update(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = TABLE[((self.0 ^ b as u32) & 0xFF) as usize] ^ (self.0 >> 8);
        }
    }

    pub fn finish(self) -> u32 {
        !self.0
    }
}

/// The id of a plan of type `t` (0 for an empty plan).
pub fn plan_id(t: MissionType, plan: &MissionPlan) -> u32 {
    if plan.is_empty() {
        return 0;
    }
    let mut c = Crc32::default();
    c.update(&[t as u8]);
    for it in &plan.items {
        c.update(&it.seq.to_le_bytes());
        c.update(&[it.frame]);
        c.update(&it.command.to_le_bytes());
        c.update(&[it.current, it.autocontinue]);
        for p in [it.param1, it.param2, it.param3, it.param4, it.z] {
            c.update(&p.to_bits().to_le_bytes());
        }
        c.update(&it.x.to_le_bytes());
        c.update(&it.y.to_le_bytes());
    }
    c.finish().max(1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::Geo;
    use crate::item::MissionItem;

    #[test]
    fn crc32_matches_the_standard_check_value() {
        let mut c = Crc32::default();
        c.update(b"123456789");
        assert_eq!(c.finish(), 0xCBF4_3926);
    }

    #[test]
    fn id_changes_with_any_field_and_type() {
        let p = MissionPlan::new(vec![
            MissionItem::waypoint(0, Geo::new(57.0, 9.9, 0.0)),
            MissionItem::waypoint(1, Geo::new(57.001, 9.9, 0.0)),
        ]);
        let a = plan_id(MissionType::Mission, &p);
        assert_ne!(a, 0);
        assert_eq!(a, plan_id(MissionType::Mission, &p.clone()));
        let mut q = p.clone();
        q.items[1].y += 1;
        assert_ne!(a, plan_id(MissionType::Mission, &q));
        let mut q = p.clone();
        q.items[0].param4 = 0.0;
        assert_ne!(a, plan_id(MissionType::Mission, &q));
        assert_ne!(a, plan_id(MissionType::Rally, &p));
        assert_eq!(plan_id(MissionType::Mission, &MissionPlan::default()), 0);
    }
}
