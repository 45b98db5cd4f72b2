//! MAVLink 2 framing over raw bytes: find a frame in a byte stream, check it,
//! decode it, and keep its bytes.
//!
//! The `mavlink` crate is the codec (payload layouts, CRC_EXTRA, message
//! enum); the framing is ours so that one bad byte never costs more than one
//! candidate frame, every rejection is counted by reason, and the exact bytes
//! of each accepted frame stay available for the tlog and for forwarding
//! unchanged (a signed frame stays valid only byte for byte).
//!
//! [`FrameDecoder`] is sans-IO: bytes go in with [`FrameDecoder::push`],
//! frames and rejections come out of [`FrameDecoder::next_frame`]. A transport
//! calls [`FrameDecoder::finish`] at a datagram's end or after a silence, so
//! that a stray start byte near the end of a burst cannot hold back the real
//! frames behind it.

use std::fmt;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::ParserError;
use mavlink::{calculate_crc, MavHeader, MavlinkVersion, Message};

/// Start byte of a MAVLink 2 frame.
pub const STX_V2: u8 = 0xFD;
/// Start byte of a MAVLink 1 frame (recognised, counted and dropped: QGC
/// speaks only MAVLink 2, so neither do we).
pub const STX_V1: u8 = 0xFE;
/// STX, length, incompat flags, compat flags, sequence, system, component,
/// three bytes of message id.
const V2_HEADER_LEN: usize = 10;
/// STX, length, sequence, system, component, message id.
const V1_HEADER_LEN: usize = 6;
const CRC_LEN: usize = 2;
const SIGNATURE_LEN: usize = 13;
/// Incompat flag: the frame carries a 13-byte signature.
pub const IFLAG_SIGNED: u8 = 0x01;
/// Largest MAVLink 2 payload.
pub const MAX_PAYLOAD_LEN: usize = 255;
/// Largest MAVLink 2 frame: header, full payload, CRC, signature.
pub const MAX_FRAME_LEN: usize = V2_HEADER_LEN + MAX_PAYLOAD_LEN + CRC_LEN + SIGNATURE_LEN;

/// The sender fields of a frame header: who speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Sender {
    pub system_id: u8,
    pub component_id: u8,
}

/// One complete, CRC-checked MAVLink 2 frame, byte for byte as on the wire.
#[derive(Clone)]
pub struct RawFrame {
    len: u16,
    bytes: [u8; MAX_FRAME_LEN],
}

impl RawFrame {
    /// Serialises `msg` as an unsigned MAVLink 2 frame (payload trailing
    /// zeros truncated, as the protocol wants).
    pub fn encode(sender: Sender, sequence: u8, msg: &MavMessage) -> Self {
        let mut bytes = [0u8; MAX_FRAME_LEN];
        let payload_len = msg.ser(
            MavlinkVersion::V2,
            &mut bytes[V2_HEADER_LEN..V2_HEADER_LEN + MAX_PAYLOAD_LEN],
        );
        let id = msg.message_id().to_le_bytes();
        bytes[..V2_HEADER_LEN].copy_from_slice(&[
            STX_V2,
            payload_len as u8,
            0,
            0,
            sequence,
            sender.system_id,
            sender.component_id,
            id[0],
            id[1],
            id[2],
        ]);
        let mut frame = Self {
            len: (V2_HEADER_LEN + payload_len + CRC_LEN) as u16,
            bytes,
        };
        frame.write_crc();
        frame
    }

    /// Copies a frame that [`FrameDecoder`] has already bounded and checked.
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

    pub fn payload_len(&self) -> usize {
        usize::from(self.bytes[1])
    }

    pub fn incompat_flags(&self) -> u8 {
        self.bytes[2]
    }

    /// True when the frame carries a signature (which this layer does not
    /// check; signing is a later layer's job).
    pub fn is_signed(&self) -> bool {
        self.incompat_flags() & IFLAG_SIGNED != 0
    }

    pub fn sequence(&self) -> u8 {
        self.bytes[4]
    }

    pub fn sender(&self) -> Sender {
        Sender {
            system_id: self.bytes[5],
            component_id: self.bytes[6],
        }
    }

    pub fn message_id(&self) -> u32 {
        u32::from_le_bytes([self.bytes[7], self.bytes[8], self.bytes[9], 0])
    }

    pub fn payload(&self) -> &[u8] {
        &self.bytes[V2_HEADER_LEN..V2_HEADER_LEN + self.payload_len()]
    }

    /// The header as the `mavlink` crate spells it.
    pub fn header(&self) -> MavHeader {
        let s = self.sender();
        MavHeader {
            system_id: u32::from(s.system_id),
            component_id: s.component_id,
            sequence: self.sequence(),
        }
    }

    /// Rewrites the sequence number (and so the CRC) of a frame this
    /// process built. Each link counts its own sequence, so one encoded
    /// message is re-sequenced per link. A signed frame is left unchanged:
    /// its signature covers the sequence number.
    pub fn set_sequence(&mut self, sequence: u8) {
        if self.is_signed() || self.bytes[4] == sequence {
            return;
        }
        self.bytes[4] = sequence;
        self.write_crc();
    }

    fn write_crc(&mut self) {
        let end = V2_HEADER_LEN + self.payload_len();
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
            .field("len", &self.len)
            .finish()
    }
}

impl PartialEq for RawFrame {
    fn eq(&self, other: &Self) -> bool {
        self.bytes() == other.bytes()
    }
}

impl Eq for RawFrame {}

/// A frame that passed every check, with its decoded message.
#[derive(Debug, Clone)]
pub struct Frame {
    pub raw: RawFrame,
    pub msg: MavMessage,
}

/// Why a candidate frame was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reject {
    /// A known message id whose CRC (with its CRC_EXTRA) does not match.
    BadCrc,
    /// A message id this dialect does not know, so its CRC cannot be checked.
    UnknownMessage,
    /// A CRC-valid frame with an enum field out of range.
    InvalidEnum,
    /// A CRC-valid frame whose payload does not fit its message definition.
    InvalidPayload,
    /// A CRC-valid MAVLink 1 frame.
    MavlinkV1,
    /// A MAVLink 2 header with incompat flags this layer does not implement.
    UnsupportedFlags,
    /// A frame cut off by the end of a datagram or a stalled stream.
    Truncated,
}

impl Reject {
    /// Every reason, in the order counters print them.
    pub const ALL: [Reject; 7] = [
        Reject::BadCrc,
        Reject::UnknownMessage,
        Reject::InvalidEnum,
        Reject::InvalidPayload,
        Reject::MavlinkV1,
        Reject::UnsupportedFlags,
        Reject::Truncated,
    ];

    /// A short name for log lines and STATUSTEXT.
    pub fn name(self) -> &'static str {
        match self {
            Reject::BadCrc => "crc",
            Reject::UnknownMessage => "id",
            Reject::InvalidEnum => "enum",
            Reject::InvalidPayload => "len",
            Reject::MavlinkV1 => "v1",
            Reject::UnsupportedFlags => "flags",
            Reject::Truncated => "cut",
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

/// Is `id` a message of the compiled dialect?
///
/// `extra_crc` answers 0 for unknown ids, and a few real messages have a
/// CRC_EXTRA of 0 too, so only a frame that failed its CRC needs this slower
/// check to tell "corrupted" from "unknown".
fn is_known_message(id: u32) -> bool {
    MavMessage::default_message_from_id(id).is_some()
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
    /// When set, an incomplete candidate at the front is given up instead of
    /// waited for (see [`FrameDecoder::finish`]).
    flushing: bool,
}

impl FrameDecoder {
    pub fn new() -> Self {
        Self::default()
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
    pub fn next_frame(&mut self) -> Option<Result<Frame, Rejected>> {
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
            Candidate::Frame(frame, len) => {
                self.start += len;
                Some(Ok(*frame))
            }
        }
    }

    /// Examines the candidate that starts at `self.start` (a start byte).
    fn candidate(&self) -> Candidate {
        let c = &self.buf[self.start..];
        if c[0] == STX_V1 {
            return v1_candidate(c);
        }
        if c.len() < 3 {
            return Candidate::Incomplete;
        }
        let flags = c[2];
        if flags & !IFLAG_SIGNED != 0 {
            return Candidate::reject(Reject::UnsupportedFlags, 0, None);
        }
        let payload_len = usize::from(c[1]);
        let crc_at = V2_HEADER_LEN + payload_len;
        let signature = if flags & IFLAG_SIGNED != 0 {
            SIGNATURE_LEN
        } else {
            0
        };
        let len = crc_at + CRC_LEN + signature;
        if c.len() < len {
            return Candidate::Incomplete;
        }
        let id = u32::from_le_bytes([c[7], c[8], c[9], 0]);
        let crc = u16::from_le_bytes([c[crc_at], c[crc_at + 1]]);
        if calculate_crc(&c[1..crc_at], MavMessage::extra_crc(id)) != crc {
            let reason = if is_known_message(id) {
                Reject::BadCrc
            } else {
                Reject::UnknownMessage
            };
            return Candidate::reject(reason, id, None);
        }
        // The CRC holds: this is a real frame, so a rejection below skips it whole.
        match MavMessage::parse(MavlinkVersion::V2, id, &c[V2_HEADER_LEN..crc_at]) {
            Ok(msg) => Candidate::Frame(
                Box::new(Frame {
                    raw: RawFrame::from_checked(&c[..len]),
                    msg,
                }),
                len,
            ),
            Err(e) => Candidate::reject(parse_reject(&e), id, Some(len)),
        }
    }
}

fn v1_candidate(c: &[u8]) -> Candidate {
    if c.len() < 2 {
        return Candidate::Incomplete;
    }
    let crc_at = V1_HEADER_LEN + usize::from(c[1]);
    let len = crc_at + CRC_LEN;
    if c.len() < len {
        return Candidate::Incomplete;
    }
    let id = u32::from(c[5]);
    let crc = u16::from_le_bytes([c[crc_at], c[crc_at + 1]]);
    if calculate_crc(&c[1..crc_at], MavMessage::extra_crc(id)) == crc && is_known_message(id) {
        Candidate::reject(Reject::MavlinkV1, id, Some(len))
    } else if is_known_message(id) {
        Candidate::reject(Reject::BadCrc, id, None)
    } else {
        Candidate::reject(Reject::UnknownMessage, id, None)
    }
}

fn parse_reject(e: &ParserError) -> Reject {
    match e {
        ParserError::InvalidEnum { .. } => Reject::InvalidEnum,
        ParserError::UnknownMessage { .. } => Reject::UnknownMessage,
        ParserError::InvalidPayloadSize { .. } | ParserError::BytesError(_) => {
            Reject::InvalidPayload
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
    Frame(Box<Frame>, usize),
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
