//! MAVLink framing over raw bytes: find a frame in a byte stream, check it,
//! and keep its bytes.
//!
//! The generated dialect is the codec (payload layouts, CRC_EXTRA, message
//! enum); the framing is ours so that one bad byte never costs more than one
//! candidate frame, every rejection is counted by reason, and the exact bytes
//! of each accepted frame stay available for the tlog and for forwarding
//! unchanged (a signed frame stays valid only byte for byte).
//!
//! Framing and decoding are separate steps. [`FrameDecoder`] yields
//! CRC-checked [`RawFrame`]s of MAVLink 1 and 2; a router forwards them as
//! they are, reading only their target ([`RawFrame::target`]). A vehicle
//! decodes them ([`RawFrame::decode`]); a frame whose fields hold a value
//! the dialect's enums do not know is still readable field by field
//! ([`RawFrame::raw_message`]), so that it can be answered with the
//! protocol's error instead of silence. Signatures are checked and made by
//! [`crate::signing`].
//!
//! [`FrameDecoder`] is sans-IO: bytes go in with [`FrameDecoder::push`],
//! frames and rejections come out of [`FrameDecoder::next_frame`]. A transport
//! calls [`FrameDecoder::finish`] at a datagram's end or after a silence, so
//! that a stray start byte near the end of a burst cannot hold back the real
//! frames behind it.

use std::fmt;

use fleet_dialect::core::calculate_crc;
use fleet_dialect::core::error::ParserError;
use fleet_dialect::layout;
use fleet_dialect::raw::RawMessage;
use fleet_dialect::{MavHeader, MavMessage, MavlinkVersion, Message};

use crate::Addr;

/// Start byte of a MAVLink 2 frame.
pub const STX_V2: u8 = 0xFD;
/// Start byte of a MAVLink 1 frame.
pub const STX_V1: u8 = 0xFE;
/// STX, length, incompat flags, compat flags, sequence, system, component,
/// three bytes of message id.
const V2_HEADER_LEN: usize = 10;
/// STX, length, sequence, system, component, message id.
const V1_HEADER_LEN: usize = 6;
const CRC_LEN: usize = 2;
pub const SIGNATURE_LEN: usize = 13;
/// Incompat flag: the frame carries a 13-byte signature.
pub const IFLAG_SIGNED: u8 = 0x01;
/// Largest MAVLink 2 payload.
pub const MAX_PAYLOAD_LEN: usize = 255;
/// Largest MAVLink 2 frame: header, full payload, CRC, signature.
pub const MAX_FRAME_LEN: usize = V2_HEADER_LEN + MAX_PAYLOAD_LEN + CRC_LEN + SIGNATURE_LEN;

/// One complete MAVLink 1 or 2 frame, byte for byte as on the wire.
///
/// A frame of a message the dialect knows has had its CRC checked; a frame
/// with an unknown message id (kept only by a forwarding decoder) cannot be
/// checked, see [`RawFrame::is_known`].
#[derive(Clone)]
pub struct RawFrame {
    len: u16,
    bytes: [u8; MAX_FRAME_LEN],
}

/// Why a frame's payload did not decode into a [`MavMessage`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The dialect has no message with this id.
    #[error("unknown message id {0}")]
    UnknownMessage(u32),
    /// A field holds a value its enum does not define; the fields are still
    /// readable through [`RawFrame::raw_message`].
    #[error("{enum_type} has no value {value}")]
    InvalidEnum { enum_type: &'static str, value: u64 },
    /// The payload does not fit the message's definition.
    #[error("payload does not fit its message")]
    InvalidPayload,
}

impl RawFrame {
    /// Serialises `msg` as an unsigned MAVLink 2 frame (payload trailing
    /// zeros truncated, as the protocol wants).
    pub fn encode(from: Addr, sequence: u8, msg: &MavMessage) -> Self {
        let mut payload = [0u8; MAX_PAYLOAD_LEN];
        let n = msg.ser(MavlinkVersion::V2, &mut payload);
        Self::from_payload_v2(from, sequence, msg.message_id(), &payload[..n])
    }

    /// Serialises a message given field by field (values the typed structs
    /// cannot hold, such as an unknown command number in COMMAND_ACK).
    pub fn encode_raw(from: Addr, sequence: u8, msg: &RawMessage) -> Self {
        Self::from_payload_v2(from, sequence, msg.id(), msg.payload_v2())
    }

    pub(crate) fn from_payload_v2(from: Addr, sequence: u8, id: u32, payload: &[u8]) -> Self {
        let mut bytes = [0u8; MAX_FRAME_LEN];
        let id_le = id.to_le_bytes();
        bytes[..V2_HEADER_LEN].copy_from_slice(&[
            STX_V2,
            payload.len() as u8,
            0,
            0,
            sequence,
            from.system_id,
            from.component_id,
            id_le[0],
            id_le[1],
            id_le[2],
        ]);
        bytes[V2_HEADER_LEN..V2_HEADER_LEN + payload.len()].copy_from_slice(payload);
        let mut frame = Self {
            len: (V2_HEADER_LEN + payload.len() + CRC_LEN) as u16,
            bytes,
        };
        frame.write_crc();
        frame
    }

    /// This frame as MAVLink 1, for a peer that speaks only MAVLink 1: the
    /// payload without extensions and untruncated. `None` for a message id
    /// past 255 (MAVLink 1 cannot carry it), a signed frame, or a message
    /// the dialect does not know.
    pub fn to_v1(&self) -> Option<Self> {
        if self.version() == MavlinkVersion::V1 {
            return Some(self.clone());
        }
        let id = self.message_id();
        if id > 255 || self.is_signed() {
            return None;
        }
        let base_len = layout::message(id)?.base_len;
        let mut bytes = [0u8; MAX_FRAME_LEN];
        bytes[..V1_HEADER_LEN].copy_from_slice(&[
            STX_V1,
            base_len as u8,
            self.sequence(),
            self.sender().system_id,
            self.sender().component_id,
            id as u8,
        ]);
        let payload = self.payload();
        let n = payload.len().min(base_len);
        bytes[V1_HEADER_LEN..V1_HEADER_LEN + n].copy_from_slice(&payload[..n]);
        let mut frame = Self {
            len: (V1_HEADER_LEN + base_len + CRC_LEN) as u16,
            bytes,
        };
        frame.write_crc();
        Some(frame)
    }

    /// Copies a frame that [`FrameDecoder`] has already bounded.
    fn from_checked(bytes: &[u8]) -> Self {
        let mut out = [0u8; MAX_FRAME_LEN];
        out[..bytes.len()].copy_from_slice(bytes);
        Self {
            len: bytes.len() as u16,
            bytes: out,
        }
    }

    /// The frame as on the wire, STX to the last CRC or signature byte.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes[..usize::from(self.len)]
    }

    pub fn version(&self) -> MavlinkVersion {
        if self.bytes[0] == STX_V1 {
            MavlinkVersion::V1
        } else {
            MavlinkVersion::V2
        }
    }

    fn header_len(&self) -> usize {
        match self.version() {
            MavlinkVersion::V1 => V1_HEADER_LEN,
            MavlinkVersion::V2 => V2_HEADER_LEN,
        }
    }

    pub fn payload_len(&self) -> usize {
        usize::from(self.bytes[1])
    }

    /// MAVLink 2 incompat flags (0 for MAVLink 1).
    pub fn incompat_flags(&self) -> u8 {
        match self.version() {
            MavlinkVersion::V1 => 0,
            MavlinkVersion::V2 => self.bytes[2],
        }
    }

    /// True when the frame carries a signature (checked by
    /// [`crate::signing`], not here).
    pub fn is_signed(&self) -> bool {
        self.incompat_flags() & IFLAG_SIGNED != 0
    }

    /// The signature block of a signed frame, `None` for an unsigned one.
    pub fn signature(&self) -> Option<SignatureBlock<'_>> {
        if !self.is_signed() {
            return None;
        }
        let end = usize::from(self.len);
        let at = end - SIGNATURE_LEN;
        let b = &self.bytes;
        let mut ts = [0u8; 8];
        ts[..6].copy_from_slice(&b[at + 1..at + 7]);
        let mut signature = [0u8; 6];
        signature.copy_from_slice(&b[at + 7..end]);
        Some(SignatureBlock {
            link_id: b[at],
            timestamp: u64::from_le_bytes(ts),
            signature,
            signed_part: &b[..at + 7],
        })
    }

    /// Makes an unsigned MAVLink 2 frame a signed one: sets the incompat
    /// flag, rewrites the CRC, appends link id and timestamp and the
    /// signature `sign` computes over everything before it.
    pub(crate) fn add_signature(
        &mut self,
        link_id: u8,
        timestamp: u64,
        sign: impl FnOnce(&[u8]) -> [u8; 6],
    ) {
        debug_assert!(self.version() == MavlinkVersion::V2 && !self.is_signed());
        self.bytes[2] |= IFLAG_SIGNED;
        self.write_crc();
        let at = usize::from(self.len);
        self.bytes[at] = link_id;
        self.bytes[at + 1..at + 7].copy_from_slice(&timestamp.to_le_bytes()[..6]);
        let sig = sign(&self.bytes[..at + 7]);
        self.bytes[at + 7..at + SIGNATURE_LEN].copy_from_slice(&sig);
        self.len += SIGNATURE_LEN as u16;
    }

    pub fn sequence(&self) -> u8 {
        self.bytes[self.sequence_index()]
    }

    /// Who sent the frame.
    pub fn sender(&self) -> Addr {
        let at = match self.version() {
            MavlinkVersion::V1 => 3,
            MavlinkVersion::V2 => 5,
        };
        Addr::new(self.bytes[at], self.bytes[at + 1])
    }

    pub fn message_id(&self) -> u32 {
        match self.version() {
            MavlinkVersion::V1 => u32::from(self.bytes[5]),
            MavlinkVersion::V2 => {
                u32::from_le_bytes([self.bytes[7], self.bytes[8], self.bytes[9], 0])
            }
        }
    }

    /// True when the dialect knows the message (and so its CRC was checked).
    pub fn is_known(&self) -> bool {
        layout::message(self.message_id()).is_some()
    }

    /// The payload as sent (MAVLink 2 may have cut trailing zeros).
    pub fn payload(&self) -> &[u8] {
        let at = self.header_len();
        &self.bytes[at..at + self.payload_len()]
    }

    /// The header as the codec spells it.
    pub fn header(&self) -> MavHeader {
        let s = self.sender();
        MavHeader {
            system_id: u32::from(s.system_id),
            component_id: s.component_id,
            sequence: self.sequence(),
        }
    }

    /// The system and component the message is addressed to, read from its
    /// payload without decoding it; 0 stands for "all" (and for a message
    /// that has no such field or is not in the dialect).
    pub fn target(&self) -> Addr {
        let Some(m) = layout::message(self.message_id()) else {
            return Addr::BROADCAST;
        };
        let payload = self.payload();
        let byte = |at: Option<usize>| at.and_then(|i| payload.get(i).copied()).unwrap_or(0);
        Addr::new(byte(m.target_system), byte(m.target_component))
    }

    /// Decodes the payload into the dialect's message type.
    pub fn decode(&self) -> Result<MavMessage, DecodeError> {
        MavMessage::parse(self.version(), self.message_id(), self.payload()).map_err(|e| match e {
            ParserError::InvalidEnum { enum_type, value } => {
                DecodeError::InvalidEnum { enum_type, value }
            }
            ParserError::UnknownMessage { id } => DecodeError::UnknownMessage(id),
            ParserError::InvalidPayloadSize { .. } | ParserError::BytesError(_) => {
                DecodeError::InvalidPayload
            }
        })
    }

    /// The payload read field by field (`None` for an unknown message id).
    pub fn raw_message(&self) -> Option<RawMessage> {
        RawMessage::from_payload(self.message_id(), self.payload())
    }

    /// Rewrites the sequence number (and so the CRC) of a frame this
    /// process built. Each link counts its own sequence, so one encoded
    /// message is re-sequenced per link. A signed frame is left unchanged:
    /// its signature covers the sequence number.
    pub fn set_sequence(&mut self, sequence: u8) {
        let at = self.sequence_index();
        if self.is_signed() || self.bytes[at] == sequence {
            return;
        }
        self.bytes[at] = sequence;
        self.write_crc();
    }

    fn sequence_index(&self) -> usize {
        match self.version() {
            MavlinkVersion::V1 => 2,
            MavlinkVersion::V2 => 4,
        }
    }

    fn write_crc(&mut self) {
        let end = self.header_len() + self.payload_len();
        let crc = calculate_crc(
            &self.bytes[1..end],
            MavMessage::extra_crc(self.message_id()),
        );
        self.bytes[end..end + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    }
}

impl fmt::Debug for RawFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("RawFrame")
            .field("msg_id", &self.message_id())
            .field("sender", &self.sender())
            .field("seq", &self.sequence())
            .field("v1", &(self.version() == MavlinkVersion::V1))
            .field("len", &self.len)
            .finish()
    }
}

impl AsRef<[u8]> for RawFrame {
    fn as_ref(&self) -> &[u8] {
        self.bytes()
    }
}

impl PartialEq for RawFrame {
    fn eq(&self, other: &Self) -> bool {
        self.bytes() == other.bytes()
    }
}

impl Eq for RawFrame {}

/// The 13 bytes after a signed frame's CRC, read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SignatureBlock<'a> {
    /// The sender's own number for the link it sent on.
    pub link_id: u8,
    /// 10 µs units since 2015-01-01 00:00 UTC.
    pub timestamp: u64,
    pub signature: [u8; 6],
    /// What the signature covers besides the key: the frame from its
    /// start byte through the timestamp.
    pub signed_part: &'a [u8],
}

/// Why a candidate frame was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reject {
    /// A known message id whose CRC (with its CRC_EXTRA) does not match.
    BadCrc,
    /// A message id this dialect does not know, so its CRC cannot be
    /// checked (a forwarding decoder keeps such frames instead).
    UnknownMessage,
    /// A CRC-valid frame whose payload does not fit its message definition.
    InvalidPayload,
    /// A MAVLink 2 header with incompat flags this layer does not implement.
    UnsupportedFlags,
    /// A frame cut off by the end of a datagram or a stalled stream.
    Truncated,
    /// Signing is on and the frame has no signature, on a link that is not
    /// trusted.
    Unsigned,
    /// Signing is on and the signature is not this key's.
    BadSignature,
    /// Signing is on and the timestamp is not later than its stream's
    /// last (a replay), or a new stream's is more than a minute old.
    Replay,
}

impl Reject {
    /// Every reason, in the order counters print them.
    pub const ALL: [Reject; 8] = [
        Reject::BadCrc,
        Reject::UnknownMessage,
        Reject::InvalidPayload,
        Reject::UnsupportedFlags,
        Reject::Truncated,
        Reject::Unsigned,
        Reject::BadSignature,
        Reject::Replay,
    ];

    /// A short name for log lines and STATUSTEXT.
    pub fn name(self) -> &'static str {
        match self {
            Reject::BadCrc => "crc",
            Reject::UnknownMessage => "id",
            Reject::InvalidPayload => "len",
            Reject::UnsupportedFlags => "flags",
            Reject::Truncated => "cut",
            Reject::Unsigned => "unsigned",
            Reject::BadSignature => "badsig",
            Reject::Replay => "replay",
        }
    }

    pub fn index(self) -> usize {
        self as usize
    }
}

/// A dropped candidate with the message id it claimed (0 when unknown).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rejected {
    pub reason: Reject,
    pub message_id: u32,
}

/// What a decoder does with a frame whose message id the dialect lacks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum UnknownIds {
    /// Count it as [`Reject::UnknownMessage`] (a vehicle: it cannot act on it).
    #[default]
    Reject,
    /// Keep it for forwarding (a router, as mavlink-router does). Its CRC
    /// cannot be checked, so it is kept only when the next byte starts a
    /// frame or the datagram ends there: noise that happens to hold a start
    /// byte rarely passes both tests.
    Forward,
}

/// Incremental frame finder over a byte stream or one datagram.
///
/// Invariant: bytes before `start` are consumed; a rejected candidate
/// advances by one byte only, so a real frame that starts inside a false
/// candidate is still found.
#[derive(Debug, Default)]
pub struct FrameDecoder {
    buf: Vec<u8>,
    start: usize,
    skipped_bytes: u64,
    unknown_ids: UnknownIds,
    /// When set, an incomplete candidate at the front is given up instead of
    /// waited for (see [`FrameDecoder::finish`]).
    flushing: bool,
}

impl FrameDecoder {
    /// A decoder that rejects unknown message ids.
    pub fn new() -> Self {
        Self::default()
    }

    /// A decoder for a router: unknown message ids are kept
    /// ([`UnknownIds::Forward`]).
    pub fn with_unknown_ids(unknown_ids: UnknownIds) -> Self {
        Self {
            unknown_ids,
            ..Self::default()
        }
    }

    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        if self.start > 0 && self.start == self.buf.len() {
            self.buf.clear();
            self.start = 0;
        } else if self.start > 4096 {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
        self.flushing = false;
    }

    /// Bytes that were not part of any candidate frame (noise between frames).
    pub fn skipped_bytes(&self) -> u64 {
        self.skipped_bytes
    }

    /// Bytes held back, waiting for the rest of a frame.
    pub fn pending_len(&self) -> usize {
        self.buf.len() - self.start
    }

    /// Declares that no more bytes follow for now (end of a datagram, or a
    /// silence on a stream): the following calls to [`FrameDecoder::next_frame`]
    /// report an incomplete candidate as [`Reject::Truncated`] and go on
    /// searching the bytes behind its start byte, until the buffer is empty.
    pub fn finish(&mut self) {
        self.flushing = true;
    }

    /// The next frame or rejection, or `None` when more bytes are needed.
    pub fn next_frame(&mut self) -> Option<Result<RawFrame, Rejected>> {
        let rest = &self.buf[self.start..];
        let Some(offset) = rest.iter().position(|&b| b == STX_V2 || b == STX_V1) else {
            self.skipped_bytes += rest.len() as u64;
            self.buf.clear();
            self.start = 0;
            return None;
        };
        self.skipped_bytes += offset as u64;
        self.start += offset;
        match self.candidate() {
            Candidate::Incomplete if self.flushing => {
                self.start += 1;
                Some(Err(Rejected {
                    reason: Reject::Truncated,
                    message_id: 0,
                }))
            }
            Candidate::Incomplete => None,
            Candidate::Reject { rejected, whole } => {
                self.start += whole.unwrap_or(1);
                Some(Err(rejected))
            }
            Candidate::Frame(len) => {
                let frame = RawFrame::from_checked(&self.buf[self.start..self.start + len]);
                self.start += len;
                Some(Ok(frame))
            }
        }
    }

    /// Examines the candidate that starts at `self.start` (a start byte).
    fn candidate(&self) -> Candidate {
        let c = &self.buf[self.start..];
        let v1 = c[0] == STX_V1;
        let (header_len, min_len) = if v1 {
            (V1_HEADER_LEN, 2)
        } else {
            (V2_HEADER_LEN, 3)
        };
        if c.len() < min_len {
            return Candidate::Incomplete;
        }
        let flags = if v1 { 0 } else { c[2] };
        if flags & !IFLAG_SIGNED != 0 {
            return Candidate::reject(Reject::UnsupportedFlags, 0, None);
        }
        let payload_len = usize::from(c[1]);
        let crc_at = header_len + payload_len;
        let signature = if flags & IFLAG_SIGNED != 0 {
            SIGNATURE_LEN
        } else {
            0
        };
        let len = crc_at + CRC_LEN + signature;
        if c.len() < len {
            return Candidate::Incomplete;
        }
        let id = if v1 {
            u32::from(c[5])
        } else {
            u32::from_le_bytes([c[7], c[8], c[9], 0])
        };
        let Some(message) = layout::message(id) else {
            return self.unknown_candidate(c, id, len);
        };
        let crc = u16::from_le_bytes([c[crc_at], c[crc_at + 1]]);
        if calculate_crc(&c[1..crc_at], message.crc_extra) != crc {
            return Candidate::reject(Reject::BadCrc, id, None);
        }
        // A payload longer than the dialect's message is accepted: a newer
        // sender may know more extension fields.
        Candidate::Frame(len)
    }

    /// A frame of an id the dialect lacks: its CRC cannot be checked.
    fn unknown_candidate(&self, c: &[u8], id: u32, len: usize) -> Candidate {
        if self.unknown_ids == UnknownIds::Reject {
            return Candidate::reject(Reject::UnknownMessage, id, None);
        }
        match c.get(len) {
            Some(&b) if b == STX_V1 || b == STX_V2 => Candidate::Frame(len),
            None if self.flushing => Candidate::Frame(len),
            None => Candidate::Incomplete,
            Some(_) => Candidate::reject(Reject::UnknownMessage, id, None),
        }
    }
}

enum Candidate {
    Incomplete,
    /// `whole`: the length to skip when the frame is known to be real.
    Reject {
        rejected: Rejected,
        whole: Option<usize>,
    },
    Frame(usize),
}

impl Candidate {
    fn reject(reason: Reject, message_id: u32, whole: Option<usize>) -> Self {
        Candidate::Reject {
            rejected: Rejected { reason, message_id },
            whole,
        }
    }
}

#[cfg(test)]
mod tests;
