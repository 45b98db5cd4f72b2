//! The parameter protocol, vehicle side.
//!
//! - PARAM_REQUEST_LIST: every PARAM_VALUE with `param_count` and
//!   `param_index`, paced ([`BURST`] values every [`BURST_PERIOD_S`]) so a UDP
//!   link is not flooded; QGC is not ready until it has every index.
//! - PARAM_REQUEST_READ: by name, or by index when `param_index` >= 0.
//! - PARAM_SET: always answered with PARAM_VALUE: the new value, or the old
//!   one with a STATUSTEXT saying why the new one was refused.
//!
//! Values are C-cast encoded (the float carries the value, ArduPilot's
//! scheme); integer parameters are typed INT32 so clients show whole numbers.

use fleet_link::dialect::{MavMessage, MavParamType, PARAM_VALUE_DATA};

use crate::params::{decode_param_id, encode_param_id, ParamDef, ParamStore};

use fleet_link::Origin;

/// Values sent per burst of a list transfer.
pub const BURST: usize = 10;
/// Time between bursts, s (1,000 values/s: a full list in a fraction of a second).
pub const BURST_PERIOD_S: f64 = 0.01;

/// The MAVLink type a parameter is announced with.
pub fn param_type(d: &ParamDef) -> MavParamType {
    if d.integer {
        MavParamType::MAV_PARAM_TYPE_INT32
    } else {
        MavParamType::MAV_PARAM_TYPE_REAL32
    }
}

/// PARAM_VALUE for parameter `index` of `store`.
pub fn param_value(store: &ParamStore, index: usize) -> Option<MavMessage> {
    let (d, v) = store.get_index(index)?;
    Some(MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
        param_value: v,
        param_count: store.len().min(u16::MAX as usize) as u16,
        param_index: index as u16,
        param_id: encode_param_id(d.name).into(),
        param_type: param_type(d),
    }))
}

/// A list transfer in progress for one peer.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ListTransfer {
    peer: Origin,
    next: usize,
}

/// What a request asks of the store, decoded.
#[derive(Debug, Clone, PartialEq)]
pub enum Lookup {
    Found(usize),
    /// No such name or index; the text is for STATUSTEXT.
    NotFound(String),
}

/// Finds the parameter a PARAM_REQUEST_READ names.
pub fn lookup(store: &ParamStore, index: i16, id: &[u8; 16]) -> Lookup {
    if index >= 0 {
        let i = index as usize;
        return if i < store.len() {
            Lookup::Found(i)
        } else {
            Lookup::NotFound(format!("no parameter index {i}"))
        };
    }
    lookup_name(store, id)
}

/// Finds a parameter by its `param_id` bytes.
pub fn lookup_name(store: &ParamStore, id: &[u8; 16]) -> Lookup {
    match decode_param_id(id) {
        None => Lookup::NotFound("parameter id is empty or not ASCII".into()),
        Some(name) => match store.index_of(name) {
            Some(i) => Lookup::Found(i),
            None => Lookup::NotFound(format!("unknown parameter {name}")),
        },
    }
}

/// The pacing of list transfers (the state of the parameter protocol; reads
/// and sets are answered at once by the vehicle).
#[derive(Debug, Clone, Default)]
pub struct ParamLists {
    transfers: Vec<ListTransfer>,
    next_burst_t: f64,
}

impl ParamLists {
    /// Starts (or restarts, for a peer that asks again) a full list.
    pub fn start(&mut self, now: f64, peer: Origin) {
        self.transfers.retain(|t| t.peer != peer);
        self.transfers.push(ListTransfer { peer, next: 0 });
        if self.transfers.len() == 1 {
            self.next_burst_t = now;
        }
    }

    pub fn is_idle(&self) -> bool {
        self.transfers.is_empty()
    }

    /// Appends the values due at `now` to `out`, each addressed to its peer.
    pub fn poll(&mut self, now: f64, store: &ParamStore, out: &mut Vec<(MavMessage, Origin)>) {
        if self.transfers.is_empty() || now < self.next_burst_t {
            return;
        }
        let mut budget = BURST;
        while budget > 0 {
            let Some(t) = self.transfers.first_mut() else {
                break;
            };
            match param_value(store, t.next) {
                Some(m) => {
                    out.push((m, t.peer));
                    t.next += 1;
                    budget -= 1;
                }
                None => {
                    self.transfers.remove(0);
                }
            }
            if self
                .transfers
                .first()
                .is_some_and(|t| t.next >= store.len())
            {
                self.transfers.remove(0);
            }
        }
        self.next_burst_t = now + BURST_PERIOD_S;
    }

    /// When the next burst is due, if a transfer is running.
    pub fn poll_timeout(&self) -> Option<f64> {
        (!self.transfers.is_empty()).then_some(self.next_burst_t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEFS: &[ParamDef] = &[
        ParamDef::int("SYSID_THISMAV", 1.0, 254.0, 1.0, "id"),
        ParamDef::real("WP_SPEED", "m/s", 0.0, 3.0, 1.0, "speed"),
    ];

    #[test]
    fn values_are_c_cast_with_types() {
        let s = ParamStore::new([DEFS]);
        let MavMessage::PARAM_VALUE(v) = param_value(&s, 0).unwrap() else {
            unreachable!()
        };
        assert_eq!(v.param_value, 1.0);
        assert_eq!(v.param_type, MavParamType::MAV_PARAM_TYPE_INT32);
        assert_eq!(v.param_count, 2);
        assert_eq!(v.param_id.to_str().unwrap(), "SYSID_THISMAV");
        assert!(param_value(&s, 2).is_none());
    }

    #[test]
    fn lookup_by_index_and_by_name() {
        let s = ParamStore::new([DEFS]);
        assert_eq!(lookup(&s, 1, &[0; 16]), Lookup::Found(1));
        assert_eq!(
            lookup(&s, -1, &encode_param_id("WP_SPEED")),
            Lookup::Found(1)
        );
        assert!(matches!(lookup(&s, 5, &[0; 16]), Lookup::NotFound(_)));
        assert!(matches!(
            lookup(&s, -1, &encode_param_id("NOPE")),
            Lookup::NotFound(_)
        ));
    }

    #[test]
    fn lists_are_paced_and_complete_per_peer() {
        const MANY: &[ParamDef] = &[
            ParamDef::int("P0", 0.0, 1.0, 0.0, ""),
            ParamDef::int("P1", 0.0, 1.0, 0.0, ""),
            ParamDef::int("P2", 0.0, 1.0, 0.0, ""),
            ParamDef::int("P3", 0.0, 1.0, 0.0, ""),
            ParamDef::int("P4", 0.0, 1.0, 0.0, ""),
            ParamDef::int("P5", 0.0, 1.0, 0.0, ""),
            ParamDef::int("P6", 0.0, 1.0, 0.0, ""),
            ParamDef::int("P7", 0.0, 1.0, 0.0, ""),
            ParamDef::int("P8", 0.0, 1.0, 0.0, ""),
            ParamDef::int("P9", 0.0, 1.0, 0.0, ""),
            ParamDef::int("P10", 0.0, 1.0, 0.0, ""),
            ParamDef::int("P11", 0.0, 1.0, 0.0, ""),
        ];
        let s = ParamStore::new([MANY]);
        let a = Origin::local(255, 190);
        let b = Origin::local(245, 0);
        let mut l = ParamLists::default();
        l.start(0.0, a);
        l.start(0.0, b);
        let mut out = Vec::new();
        l.poll(0.0, &s, &mut out);
        assert_eq!(out.len(), BURST);
        l.poll(0.005, &s, &mut out);
        assert_eq!(out.len(), BURST, "paced: nothing before the next burst");
        let mut t = 0.0;
        while let Some(due) = l.poll_timeout() {
            t = due;
            l.poll(t, &s, &mut out);
        }
        assert!(t < 0.1);
        for peer in [a, b] {
            let idx: Vec<u16> = out
                .iter()
                .filter(|(_, p)| *p == peer)
                .map(|(m, _)| match m {
                    MavMessage::PARAM_VALUE(v) => v.param_index,
                    _ => unreachable!(),
                })
                .collect();
            assert_eq!(idx, (0..12).collect::<Vec<u16>>());
        }
    }
}
