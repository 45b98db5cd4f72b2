//! The MAVLink routing rules as a sans-IO table, in the shape mavlink-router
//! and ArduPilot give them.
//!
//! - Every link remembers the systems and components heard on it
//!   ([`Router::heard`]), with the time, which is an argument: entries not
//!   heard for [`Router::new`]'s `forget_after_s` stop counting.
//! - A message with a target system goes only to the links behind which
//!   that target was heard: the exact system and component when some link
//!   has it, else every link behind which the system was heard (a component
//!   that has not spoken yet sits behind its system's links). Target
//!   component 0 means any component of the system.
//! - Target system 0 (or a message without a target) is a broadcast: every
//!   link but the one it came from.
//! - Never back to the link it came from, never twice to one link.
//! - A target heard nowhere is not forwarded ([`Route::Nowhere`]), as the
//!   MAVLink routing rules say; a client retries once the target speaks.
//!
//! The table knows links only by the [`LinkId`]s it is told; which links
//! exist is the endpoint's business, so a broadcast is expressed as
//! "everyone but this one" ([`Route::AllBut`]).

use std::collections::HashMap;

use crate::{Addr, LinkId};

/// Where a frame goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Route<'a> {
    /// Every link except its source.
    AllBut(LinkId),
    /// These links only (never the source, no link twice).
    Links(&'a [LinkId]),
    /// A target heard on no other link.
    Nowhere,
}

#[derive(Debug, Clone, Copy)]
struct Seen {
    link: LinkId,
    at: f64,
}

/// See the module documentation.
#[derive(Debug)]
pub struct Router {
    /// (system, component) to the links it was heard on.
    seen: HashMap<Addr, Vec<Seen>>,
    forget_after_s: f64,
    scratch: Vec<LinkId>,
}

impl Router {
    /// A table whose entries count for `forget_after_s` after they were
    /// last heard.
    pub fn new(forget_after_s: f64) -> Self {
        Self {
            seen: HashMap::new(),
            forget_after_s,
            scratch: Vec::new(),
        }
    }

    /// Learns that `sender` speaks on `link` at `now` (s).
    pub fn heard(&mut self, now: f64, link: LinkId, sender: Addr) {
        let links = self.seen.entry(sender).or_default();
        match links.iter_mut().find(|s| s.link == link) {
            Some(s) => s.at = now,
            None => links.push(Seen { link, at: now }),
        }
    }

    /// Forgets a link that closed.
    pub fn link_closed(&mut self, link: LinkId) {
        self.seen.retain(|_, links| {
            links.retain(|s| s.link != link);
            !links.is_empty()
        });
    }

    /// The links `sender` was heard on lately.
    pub fn links_of(&self, now: f64, sender: Addr) -> Vec<LinkId> {
        self.seen
            .get(&sender)
            .into_iter()
            .flatten()
            .filter(|s| now - s.at <= self.forget_after_s)
            .map(|s| s.link)
            .collect()
    }

    /// Every (system, component) heard lately, with its links.
    pub fn table(&self, now: f64) -> Vec<(Addr, Vec<LinkId>)> {
        let mut t: Vec<(Addr, Vec<LinkId>)> = self
            .seen
            .keys()
            .map(|a| (*a, self.links_of(now, *a)))
            .filter(|(_, l)| !l.is_empty())
            .collect();
        t.sort();
        t
    }

    /// Where a frame from `from` addressed to `target` goes at `now`.
    pub fn route(&mut self, now: f64, from: LinkId, target: Addr) -> Route<'_> {
        if target.system_id == 0 {
            return Route::AllBut(from);
        }
        self.scratch.clear();
        let fresh = |s: &&Seen| now - s.at <= self.forget_after_s && s.link != from;
        if target.component_id != 0 {
            if let Some(links) = self.seen.get(&target) {
                self.scratch
                    .extend(links.iter().filter(fresh).map(|s| s.link));
            }
        }
        if self.scratch.is_empty() {
            for (addr, links) in &self.seen {
                if addr.system_id == target.system_id {
                    self.scratch
                        .extend(links.iter().filter(fresh).map(|s| s.link));
                }
            }
        }
        if self.scratch.is_empty() {
            return Route::Nowhere;
        }
        self.scratch.sort_unstable();
        self.scratch.dedup();
        Route::Links(&self.scratch)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GCS: Addr = Addr::new(255, 190);
    const BOAT1: Addr = Addr::new(1, 1);
    const BOAT2: Addr = Addr::new(2, 1);

    #[test]
    fn broadcasts_go_everywhere_but_back() {
        let mut r = Router::new(60.0);
        r.heard(0.0, 7, GCS);
        assert_eq!(r.route(0.0, 7, Addr::BROADCAST), Route::AllBut(7));
        assert_eq!(r.route(0.0, 7, Addr::new(0, 1)), Route::AllBut(7));
    }

    #[test]
    fn a_target_goes_only_to_the_links_it_was_heard_on() {
        let mut r = Router::new(60.0);
        r.heard(0.0, 1, BOAT1);
        r.heard(0.0, 2, BOAT2);
        r.heard(0.0, 3, BOAT2); // a second radio
        r.heard(0.0, 9, GCS);
        assert_eq!(r.route(1.0, 9, BOAT1), Route::Links(&[1]));
        assert_eq!(r.route(1.0, 9, BOAT2), Route::Links(&[2, 3]));
        assert_eq!(
            r.route(1.0, 9, Addr::new(2, 0)),
            Route::Links(&[2, 3]),
            "any component"
        );
        assert_eq!(
            r.route(1.0, 2, BOAT2),
            Route::Links(&[3]),
            "never back to the source"
        );
        assert_eq!(r.route(1.0, 9, Addr::new(3, 1)), Route::Nowhere);
    }

    #[test]
    fn a_silent_component_sits_behind_its_system() {
        let mut r = Router::new(60.0);
        r.heard(0.0, 1, BOAT1);
        r.heard(0.0, 1, Addr::new(1, 100)); // its camera
        r.heard(0.0, 4, Addr::new(1, 100)); // the camera also on another link
        assert_eq!(r.route(0.0, 9, Addr::new(1, 100)), Route::Links(&[1, 4]));
        assert_eq!(
            r.route(0.0, 9, Addr::new(1, 190)),
            Route::Links(&[1, 4]),
            "system's links"
        );
        assert_eq!(
            r.route(0.0, 9, BOAT1),
            Route::Links(&[1]),
            "exact component wins"
        );
    }

    #[test]
    fn entries_are_forgotten_after_their_time_and_with_their_link() {
        let mut r = Router::new(10.0);
        r.heard(0.0, 1, BOAT1);
        r.heard(5.0, 2, BOAT1);
        assert_eq!(r.route(9.0, 9, BOAT1), Route::Links(&[1, 2]));
        assert_eq!(r.route(12.0, 9, BOAT1), Route::Links(&[2]));
        r.heard(12.0, 1, BOAT1);
        r.link_closed(2);
        assert_eq!(r.route(12.0, 9, BOAT1), Route::Links(&[1]));
        assert_eq!(r.table(12.0), vec![(BOAT1, vec![1])]);
        r.link_closed(1);
        assert!(r.table(12.0).is_empty());
        assert_eq!(r.route(12.0, 9, BOAT1), Route::Nowhere);
    }
}
