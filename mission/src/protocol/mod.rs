//! The MAVLink mission protocol (mission, fence and rally plans) as sans-IO
//! state machines.
//!
//! Both sides are driven the same way, after quinn-proto: feed received
//! messages with `handle(now, from, msg)` and expired timers with
//! `handle_timeout(now)`; drain `poll_transmit(now)` (messages to send, with
//! their target system/component filled in), `poll_event()` and
//! `poll_timeout()` (the next time `handle_timeout` wants to run). Time is
//! `now`, seconds on any monotonic clock the caller chooses. Nothing here
//! opens a socket or reads a clock, so a lossy link is simulated in virtual
//! time ([`sim`]) and a 1000-item upload runs in microseconds.
//!
//! - [`server::MissionServer`]: the vehicle side. One store per mission type,
//!   uploads validated item by item ([`validate`]), the old plan kept until
//!   a new one is complete and accepted, downloads, clear, set current.
//! - [`client::MissionClient`]: the ground side (our CLI, later the swarm
//!   coordinator): upload, download and clear of any mission type.
//! - [`home`]: whether item 0 is the home position or a MAVSDK user's first
//!   waypoint.
//! - [`plan_id`]: the opaque plan id that changes with every accepted plan.
//! - [`wire`]: items to and from `MISSION_ITEM_INT` / `MISSION_ITEM`.
//! - [`sim`]: a seeded lossy, duplicating, reordering link for tests and
//!   benchmarks.

// MISSION_REQUEST, MISSION_ITEM and MISSION_SET_CURRENT are deprecated in
// the dialect but real clients still send them: both sides speak them.
#[allow(deprecated)]
pub mod client;
pub mod home;
pub mod plan_id;
#[allow(deprecated)]
pub mod server;
pub mod sim;
pub mod validate;
#[allow(deprecated)]
pub mod wire;

pub use client::{ClientEvent, MissionClient, TransferError};
pub use home::{first_item_is_home, first_planned_item};
pub use plan_id::plan_id;
pub use server::{MissionEvent, MissionServer, ServerConfig};

/// Retransmission timing, shared by both sides.
///
/// The protocol's recommended values are a 1500 ms default timeout, 250 ms
/// for mission items and at most 5 retries. Requests inside a transfer
/// (COUNT, REQUEST_LIST and every item request) are re-sent every
/// `item_timeout_s`; a transfer is abandoned when nothing has moved it forward
/// for `retries` default timeouts (7.5 s, close to ArduPilot's 8 s upload
/// timeout). Counting 5 retries per item instead (1.5 s) would abandon 1.8 %
/// of the items on a link that loses 30 % each way (0.51^6), i.e. nearly every
/// long upload; with the budget in time, each item gets 30 tries.
/// Stand-alone requests (CLEAR_ALL) are re-sent every `timeout_s`, at most
/// `retries` times.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Default timeout, seconds.
    pub timeout_s: f64,
    /// Item re-request interval, seconds.
    pub item_timeout_s: f64,
    /// Maximum retries of a default timeout.
    pub retries: u32,
}

impl Default for Timing {
    fn default() -> Self {
        Self {
            timeout_s: 1.5,
            item_timeout_s: 0.25,
            retries: 5,
        }
    }
}

impl Timing {
    /// How long a transfer may go without progress before it is abandoned.
    pub fn give_up_s(&self) -> f64 {
        self.timeout_s * self.retries as f64
    }
}
