//! MAVLink 2 message signing, sans-IO: the spec's rules
//! (<https://mavlink.io/en/guide/message_signing.html>) as ArduPilot and
//! pymavlink apply them.
//!
//! A signed frame has incompat flag 0x01 and 13 more bytes after its CRC:
//! the sender's link id (1 byte), a 48-bit timestamp in 10 µs units since
//! 2015-01-01 00:00 UTC, and the first 48 bits of
//! SHA-256(secret key + header + payload + CRC + link id + timestamp).
//!
//! [`Signing`] holds one key and one timestamp for everything a system
//! sends (every link shares them), and the last timestamp accepted from each
//! stream, a stream being the (link id, system, component) written in the
//! frames. It takes the time as an argument ([`Signing::check`],
//! [`Signing::sign`]: `now` in signing units, see [`timestamp_from_unix`]);
//! the caller decides where the time comes from.
//!
//! The timestamp rules:
//! - what we send is stamped `max(last + 1, now)`: never backwards, even
//!   when the clock steps back;
//! - a frame accepted with a later timestamp moves ours forward to it (as
//!   the spec and the C library do), so that our next frames are not
//!   older than a peer has seen, but only while it is at most
//!   [`MAX_AHEAD`] past the clock: a frame stamped further ahead (a peer's
//!   wrong clock, or a key holder's mistake) is checked and its stream
//!   remembered, but ours stays at the clock;
//! - from a known stream only a later timestamp is accepted (replays and
//!   reordered copies are refused); a new stream is accepted when its
//!   timestamp is at most a minute behind ours;
//! - what is stored is the last timestamp used ([`Signing::to_store`]
//!   asks for it every [`SAVE_EVERY`] of ours, and the host saves it at a
//!   clean stop too), and a restart continues from one past it, or from
//!   the clock if that is later ([`Signing::restart`]). A boat restarted
//!   in quick succession therefore stamps at the clock, never ahead of it.
//!   The price: after a crash (no save at the stop) *and* a clock set
//!   back, up to [`SAVE_EVERY`] of timestamps may be used again, which
//!   ground stations refuse as replays until ours passes them. A bound
//!   stored ahead of ours (what this module did before, and what ArduPilot
//!   does: a minute added at boot) avoids that but moves the boat further
//!   ahead of the clock at every quick restart, until it refuses the
//!   ground stations' new streams as more than a minute old.

use std::collections::HashMap;
use std::fmt;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use sha2::{Digest, Sha256};

use crate::frame::{RawFrame, Reject};

/// Length of a secret key, bytes.
pub const KEY_LEN: usize = 32;
/// Timestamp units per second (one unit is 10 µs).
pub const TICKS_PER_S: u64 = 100_000;
/// The signing epoch, 2015-01-01 00:00:00 UTC, in Unix seconds.
pub const EPOCH_UNIX_S: u64 = 1_420_070_400;
/// How far behind our timestamp a new stream's first frame may be: a minute.
pub const NEW_STREAM_WINDOW: u64 = 60 * TICKS_PER_S;
/// How far past the clock a received timestamp may be and still move ours
/// forward: 5 s.
pub const MAX_AHEAD: u64 = 5 * TICKS_PER_S;
/// How far ours moves past the stored timestamp before a new one is to be
/// stored: 10 s.
pub const SAVE_EVERY: u64 = 10 * TICKS_PER_S;
/// Messages accepted unsigned on every link while signing is on (ArduPilot's
/// list): RADIO_STATUS, which a telemetry radio inserts itself.
pub const ACCEPTED_UNSIGNED: [u32; 1] = [109];
/// Largest 48-bit timestamp.
const MAX_TIMESTAMP: u64 = (1 << 48) - 1;
/// Streams remembered; past this the stalest one is forgotten (it is then
/// a new stream again, held to the one-minute window).
const MAX_STREAMS: usize = 256;

/// The signing timestamp of a moment given as time since the Unix epoch
/// (0 before 2015).
pub fn timestamp_from_unix(since_unix_epoch: Duration) -> u64 {
    let us = since_unix_epoch
        .as_micros()
        .saturating_sub(u128::from(EPOCH_UNIX_S) * 1_000_000);
    u64::try_from(us / 10)
        .unwrap_or(MAX_TIMESTAMP)
        .min(MAX_TIMESTAMP)
}

/// The signing timestamp of the wall clock now (UTC).
pub fn wall_clock_timestamp() -> u64 {
    timestamp_from_unix(
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap_or_default(),
    )
}

/// A 32-byte secret key. All zeros means "no signing" (how SETUP_SIGNING
/// turns it off). Its bytes never appear in `Debug` output.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct SecretKey([u8; KEY_LEN]);

impl fmt::Debug for SecretKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_zero() {
            f.write_str("SecretKey(zero)")
        } else {
            f.write_str("SecretKey(..)")
        }
    }
}

/// Why a key could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    #[error("a key is 64 hexadecimal digits, got {0} characters")]
    Length(usize),
    #[error("a key is 64 hexadecimal digits, `{0}` is not one")]
    NotHex(char),
}

impl SecretKey {
    pub const ZERO: SecretKey = SecretKey([0; KEY_LEN]);

    pub const fn new(bytes: [u8; KEY_LEN]) -> Self {
        Self(bytes)
    }

    /// The key MAVProxy's `signing setup PASSPHRASE` and QGroundControl
    /// make of a passphrase: its SHA-256.
    pub fn from_passphrase(passphrase: &str) -> Self {
        Self(Sha256::digest(passphrase.as_bytes()).into())
    }

    pub fn bytes(&self) -> &[u8; KEY_LEN] {
        &self.0
    }

    /// True for the all-zero key, which means "signing off".
    pub fn is_zero(&self) -> bool {
        self.0 == [0; KEY_LEN]
    }

    /// 64 lowercase hexadecimal digits.
    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    pub fn from_hex(text: &str) -> Result<Self, KeyError> {
        let text = text.trim();
        if text.len() != 2 * KEY_LEN {
            return Err(KeyError::Length(text.chars().count()));
        }
        if let Some(c) = text.chars().find(|c| !c.is_ascii_hexdigit()) {
            return Err(KeyError::NotHex(c));
        }
        let mut out = [0u8; KEY_LEN];
        for (i, b) in out.iter_mut().enumerate() {
            *b = u8::from_str_radix(&text[2 * i..2 * i + 2], 16)
                .map_err(|_| KeyError::NotHex('?'))?;
        }
        Ok(Self(out))
    }
}

/// Why a frame was refused while signing is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SigningReject {
    /// No signature (a MAVLink 1 frame never has one), on a link that is
    /// not trusted.
    #[error("unsigned")]
    Unsigned,
    /// A signature that this key did not make.
    #[error("bad signature")]
    BadSignature,
    /// A timestamp not later than the stream's last, or a new stream more
    /// than a minute behind us: a replay.
    #[error("old timestamp")]
    Replay,
}

impl From<SigningReject> for Reject {
    fn from(r: SigningReject) -> Reject {
        match r {
            SigningReject::Unsigned => Reject::Unsigned,
            SigningReject::BadSignature => Reject::BadSignature,
            SigningReject::Replay => Reject::Replay,
        }
    }
}

/// The 48-bit signature of `signed_part`: a frame from its length byte's
/// start byte through link id and timestamp.
pub fn signature(key: &SecretKey, signed_part: &[u8]) -> [u8; 6] {
    let mut h = Sha256::new();
    h.update(key.0);
    h.update(signed_part);
    let d = h.finalize();
    let mut out = [0u8; 6];
    out.copy_from_slice(&d[..6]);
    out
}

/// One system's signing state; see the module documentation.
#[derive(Debug, Clone)]
pub struct Signing {
    key: SecretKey,
    timestamp: u64,
    /// Last timestamp accepted per (link id, system, component).
    streams: HashMap<(u8, u8, u8), u64>,
}

impl Signing {
    /// Signing with `key`, our timestamp starting at `timestamp`.
    pub fn new(key: SecretKey, timestamp: u64) -> Self {
        Self {
            key,
            timestamp: timestamp.min(MAX_TIMESTAMP),
            streams: HashMap::new(),
        }
    }

    /// Signing after a restart: ours one past the `stored` timestamp (the
    /// last one used, see [`Signing::to_store`]), or `now` if that is
    /// later.
    pub fn restart(key: SecretKey, stored: u64, now: u64) -> Self {
        Self::new(key, stored.saturating_add(1).max(now))
    }

    /// Signing with a new key set by SETUP_SIGNING at `now`: ours never
    /// behind `previous` (the timestamp of the last key) nor the clock, and
    /// moved to the `initial` timestamp the ground station sent only when
    /// that is at most [`MAX_AHEAD`] past the clock.
    pub fn set_up(key: SecretKey, previous: u64, initial: u64, now: u64) -> Self {
        let initial = if initial <= now.saturating_add(MAX_AHEAD) {
            initial
        } else {
            0
        };
        Self::new(key, previous.max(now).max(initial))
    }

    /// The timestamp to store when ours has moved [`SAVE_EVERY`] past the
    /// `stored` one: ours, the last one used.
    pub fn to_store(&self, stored: u64) -> Option<u64> {
        (self.timestamp >= stored.saturating_add(SAVE_EVERY)).then_some(self.timestamp)
    }

    pub fn key(&self) -> &SecretKey {
        &self.key
    }

    /// Our timestamp: the last one sent or accepted (what to store).
    pub fn timestamp(&self) -> u64 {
        self.timestamp
    }

    /// Moves our timestamp forward to `now` (never back).
    pub fn advance_to(&mut self, now: u64) {
        self.timestamp = self.timestamp.max(now.min(MAX_TIMESTAMP));
    }

    /// Signs an unsigned MAVLink 2 frame as sent on our link `link_id`,
    /// stamped `max(last + 1, now)`. A MAVLink 1 frame cannot be signed
    /// and a signed one is not ours to sign again: false, left unchanged.
    pub fn sign(&mut self, frame: &mut RawFrame, link_id: u8, now: u64) -> bool {
        if frame.version() != crate::dialect::MavlinkVersion::V2 || frame.is_signed() {
            return false;
        }
        self.timestamp = (self.timestamp + 1).max(now).min(MAX_TIMESTAMP);
        let key = self.key;
        frame.add_signature(link_id, self.timestamp, |part| signature(&key, part));
        true
    }

    /// Checks a signed frame: the signature first, then its stream's
    /// timestamp. Accepted, it becomes the stream's last and moves ours
    /// forward when it is at most [`MAX_AHEAD`] past `now`. `now` moves
    /// ours forward first.
    pub fn check(&mut self, frame: &RawFrame, now: u64) -> Result<(), SigningReject> {
        self.advance_to(now);
        let Some(s) = frame.signature() else {
            return Err(SigningReject::Unsigned);
        };
        if signature(&self.key, s.signed_part) != s.signature {
            return Err(SigningReject::BadSignature);
        }
        let sender = frame.sender();
        let stream = (s.link_id, sender.system_id, sender.component_id);
        match self.streams.get(&stream) {
            Some(&last) if s.timestamp <= last => return Err(SigningReject::Replay),
            Some(_) => {}
            None if s.timestamp + NEW_STREAM_WINDOW < self.timestamp => {
                return Err(SigningReject::Replay)
            }
            None => {
                if self.streams.len() >= MAX_STREAMS {
                    let stalest = self
                        .streams
                        .iter()
                        .min_by_key(|(_, t)| **t)
                        .map(|(k, _)| *k);
                    if let Some(k) = stalest {
                        self.streams.remove(&k);
                    }
                }
            }
        }
        self.streams.insert(stream, s.timestamp);
        if s.timestamp <= now.saturating_add(MAX_AHEAD) {
            self.timestamp = self.timestamp.max(s.timestamp);
        }
        Ok(())
    }

    /// Whether a frame on a link that is not trusted is taken: signed and
    /// valid, or one of the [`ACCEPTED_UNSIGNED`] messages in MAVLink 2
    /// without a signature. A MAVLink 1 frame, which cannot be signed, is
    /// refused as unsigned whatever its message (the downgrade of
    /// CVE-2020-10283).
    pub fn accept_untrusted(&mut self, frame: &RawFrame, now: u64) -> Result<(), SigningReject> {
        if frame.version() != crate::dialect::MavlinkVersion::V2 {
            return Err(SigningReject::Unsigned);
        }
        if !frame.is_signed() && ACCEPTED_UNSIGNED.contains(&frame.message_id()) {
            return Ok(());
        }
        self.check(frame, now)
    }
}

#[cfg(test)]
mod tests;
