//! A message as its payload bytes, read and written field by field through
//! its [`layout`](crate::layout).
//!
//! The typed decoder refuses a payload whose enum field holds a value the
//! dialect does not define (a command number 31999, a mission frame 99). Such
//! a request still deserves the protocol's error answer, and the answer must
//! echo the unknown value (COMMAND_ACK's `command`, MISSION_ACK's
//! `mission_type`), which the typed structs cannot hold. [`RawMessage`] can.

use std::fmt;

use crate::layout::{self, Field, MessageLayout, Scalar};

/// Largest MAVLink 2 payload.
pub const MAX_PAYLOAD_LEN: usize = 255;

/// A message of the dialect as bytes. The payload is held zero-extended to
/// the message's full length, as MAVLink 2's trailing-zero truncation asks
/// a receiver to read it.
#[derive(Clone, PartialEq, Eq)]
pub struct RawMessage {
    layout: &'static MessageLayout,
    payload: [u8; MAX_PAYLOAD_LEN],
}

/// A field name that the message does not have.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NoSuchField {
    pub message: &'static str,
    pub field: String,
}

impl fmt::Display for NoSuchField {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} has no field `{}`", self.message, self.field)
    }
}

impl std::error::Error for NoSuchField {}

impl RawMessage {
    /// Every field zero.
    pub fn zeroed(id: u32) -> Option<Self> {
        Some(Self {
            layout: layout::message(id)?,
            payload: [0; MAX_PAYLOAD_LEN],
        })
    }

    /// Every field zero, by message name (`"COMMAND_ACK"`).
    pub fn named(name: &str) -> Option<Self> {
        Self::zeroed(layout::message_by_name(name)?.id)
    }

    /// The message `id` read from a received payload (shorter than the
    /// message when trailing zeros were truncated, or a MAVLink 1 payload
    /// without extensions). Bytes past the message's length are ignored.
    pub fn from_payload(id: u32, bytes: &[u8]) -> Option<Self> {
        let mut m = Self::zeroed(id)?;
        let n = bytes.len().min(m.layout.len);
        m.payload[..n].copy_from_slice(&bytes[..n]);
        Some(m)
    }

    pub fn id(&self) -> u32 {
        self.layout.id
    }

    pub fn name(&self) -> &'static str {
        self.layout.name
    }

    pub fn layout(&self) -> &'static MessageLayout {
        self.layout
    }

    /// The full payload (untruncated).
    pub fn payload(&self) -> &[u8] {
        &self.payload[..self.layout.len]
    }

    /// The payload as MAVLink 2 sends it: trailing zeros cut, at least one
    /// byte.
    pub fn payload_v2(&self) -> &[u8] {
        let full = self.payload();
        let n = full.iter().rposition(|&b| b != 0).map_or(1, |i| i + 1);
        &full[..n]
    }

    fn field(&self, name: &str) -> Result<&'static Field, NoSuchField> {
        self.layout.field(name).ok_or_else(|| NoSuchField {
            message: self.layout.name,
            field: name.into(),
        })
    }

    fn bytes(&self, f: &Field, index: usize) -> [u8; 8] {
        let at = f.offset + index * f.scalar.size();
        let mut b = [0u8; 8];
        b[..f.scalar.size()].copy_from_slice(&self.payload[at..at + f.scalar.size()]);
        b
    }

    /// An integer field (element 0 of an array) as i64; a float field is
    /// truncated toward zero.
    pub fn int(&self, name: &str) -> Result<i64, NoSuchField> {
        let f = self.field(name)?;
        Ok(scalar_i64(f.scalar, self.bytes(f, 0)))
    }

    /// A numeric field as f64.
    pub fn float(&self, name: &str) -> Result<f64, NoSuchField> {
        let f = self.field(name)?;
        Ok(scalar_f64(f.scalar, self.bytes(f, 0)))
    }

    /// A `char[N]` field up to its first NUL.
    pub fn text(&self, name: &str) -> Result<String, NoSuchField> {
        let f = self.field(name)?;
        let raw = &self.payload[f.offset..f.offset + f.count];
        let end = raw.iter().position(|&b| b == 0).unwrap_or(raw.len());
        Ok(String::from_utf8_lossy(&raw[..end]).into_owned())
    }

    /// Sets an integer field (truncated to its width; a float field gets
    /// the value as a float).
    pub fn set_int(&mut self, name: &str, value: i64) -> Result<&mut Self, NoSuchField> {
        let f = self.field(name)?;
        let le = match f.scalar {
            Scalar::F32 => u64::from((value as f32).to_bits()).to_le_bytes(),
            Scalar::F64 => (value as f64).to_bits().to_le_bytes(),
            _ => (value as u64).to_le_bytes(),
        };
        self.put(f, &le);
        Ok(self)
    }

    /// Sets a numeric field from a float (rounded toward zero for integers).
    pub fn set_float(&mut self, name: &str, value: f64) -> Result<&mut Self, NoSuchField> {
        let f = self.field(name)?;
        let le = match f.scalar {
            Scalar::F32 => u64::from((value as f32).to_bits()).to_le_bytes(),
            Scalar::F64 => value.to_bits().to_le_bytes(),
            _ => (value as i64 as u64).to_le_bytes(),
        };
        self.put(f, &le);
        Ok(self)
    }

    fn put(&mut self, f: &Field, le: &[u8; 8]) {
        let n = f.scalar.size();
        self.payload[f.offset..f.offset + n].copy_from_slice(&le[..n]);
    }
}

fn scalar_i64(s: Scalar, b: [u8; 8]) -> i64 {
    match s {
        Scalar::U8 | Scalar::Char => i64::from(b[0]),
        Scalar::I8 => i64::from(b[0] as i8),
        Scalar::U16 => i64::from(u16::from_le_bytes([b[0], b[1]])),
        Scalar::I16 => i64::from(i16::from_le_bytes([b[0], b[1]])),
        Scalar::U32 => i64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        Scalar::I32 => i64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        Scalar::U64 => u64::from_le_bytes(b) as i64,
        Scalar::I64 => i64::from_le_bytes(b),
        Scalar::F32 | Scalar::F64 => scalar_f64(s, b) as i64,
    }
}

fn scalar_f64(s: Scalar, b: [u8; 8]) -> f64 {
    match s {
        Scalar::F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        Scalar::F64 => f64::from_le_bytes(b),
        Scalar::U64 => u64::from_le_bytes(b) as f64,
        _ => scalar_i64(s, b) as f64,
    }
}

impl fmt::Debug for RawMessage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut d = f.debug_struct(self.layout.name);
        for field in self.layout.fields {
            match field.scalar {
                Scalar::Char if field.count > 1 => {
                    d.field(field.name, &self.text(field.name).unwrap_or_default());
                }
                Scalar::F32 | Scalar::F64 => {
                    d.field(field.name, &scalar_f64(field.scalar, self.bytes(field, 0)));
                }
                _ => {
                    d.field(field.name, &scalar_i64(field.scalar, self.bytes(field, 0)));
                }
            }
        }
        d.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{MavCmd, MavMessage, MavlinkVersion, Message, COMMAND_LONG_DATA};

    fn command_long() -> COMMAND_LONG_DATA {
        COMMAND_LONG_DATA {
            param1: 1.5,
            param2: -2.0,
            param7: 7.25,
            command: MavCmd::MAV_CMD_DO_SET_MODE,
            target_system: 3,
            target_component: 1,
            confirmation: 2,
            ..COMMAND_LONG_DATA::default()
        }
    }

    #[test]
    fn reads_what_the_typed_encoder_wrote() {
        let msg = MavMessage::COMMAND_LONG(command_long());
        let mut buf = [0u8; 255];
        let n = msg.ser(MavlinkVersion::V2, &mut buf);
        let raw = RawMessage::from_payload(76, &buf[..n]).unwrap();
        assert_eq!(raw.name(), "COMMAND_LONG");
        assert_eq!(raw.float("param1").unwrap(), 1.5);
        assert_eq!(raw.float("param2").unwrap(), -2.0);
        assert_eq!(raw.float("param7").unwrap(), 7.25);
        assert_eq!(raw.int("command").unwrap(), 176);
        assert_eq!(raw.int("target_system").unwrap(), 3);
        assert_eq!(raw.int("target_component").unwrap(), 1);
        assert_eq!(raw.int("confirmation").unwrap(), 2);
        assert!(raw.int("no_such").is_err());
    }

    #[test]
    fn writes_what_the_typed_decoder_reads_and_values_it_cannot() {
        let mut raw = RawMessage::named("COMMAND_LONG").unwrap();
        raw.set_float("param1", 1.5).unwrap();
        raw.set_float("param2", -2.0).unwrap();
        raw.set_float("param7", 7.25).unwrap();
        raw.set_int("command", 176).unwrap();
        raw.set_int("target_system", 3).unwrap();
        raw.set_int("target_component", 1).unwrap();
        raw.set_int("confirmation", 2).unwrap();
        let back = MavMessage::parse(MavlinkVersion::V2, 76, raw.payload_v2()).unwrap();
        assert_eq!(back, MavMessage::COMMAND_LONG(command_long()));

        raw.set_int("command", 31999).unwrap();
        assert!(MavMessage::parse(MavlinkVersion::V2, 76, raw.payload()).is_err());
        assert_eq!(raw.int("command").unwrap(), 31999);
    }

    #[test]
    fn a_truncated_payload_reads_as_zero_extended_and_text_fields_stop_at_nul() {
        let mut raw = RawMessage::named("PARAM_SET").unwrap();
        raw.set_float("param_value", 3.0).unwrap();
        let id = raw.layout().field("param_id").unwrap();
        raw.payload[id.offset..id.offset + 4].copy_from_slice(b"ABCD");
        let short = raw.payload_v2().to_vec();
        assert!(short.len() < raw.layout().len);
        let back = RawMessage::from_payload(raw.id(), &short).unwrap();
        assert_eq!(back.text("param_id").unwrap(), "ABCD");
        assert_eq!(back.int("param_type").unwrap(), 0);
        assert_eq!(back, raw);
        assert!(format!("{back:?}").contains("ABCD"));
    }

    #[test]
    fn an_unknown_id_has_no_raw_message() {
        assert!(RawMessage::zeroed(44444).is_none());
        assert!(RawMessage::named("NOT_A_MESSAGE").is_none());
    }
}
