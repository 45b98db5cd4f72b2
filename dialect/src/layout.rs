//! The wire layout of every message of the dialect, generated from the
//! same XML as the types.
//!
//! Fields are in wire order (the MAVLink 1 fields sorted by type size, then
//! the extensions as declared); field names are the generated structs'
//! (`type` is spelled `mavtype`).

/// The scalar type of a field (of each element, for arrays).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scalar {
    U8,
    I8,
    Char,
    U16,
    I16,
    U32,
    I32,
    F32,
    U64,
    I64,
    F64,
}

impl Scalar {
    /// Bytes on the wire.
    pub const fn size(self) -> usize {
        match self {
            Scalar::U8 | Scalar::I8 | Scalar::Char => 1,
            Scalar::U16 | Scalar::I16 => 2,
            Scalar::U32 | Scalar::I32 | Scalar::F32 => 4,
            Scalar::U64 | Scalar::I64 | Scalar::F64 => 8,
        }
    }
}

/// One field of a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    pub name: &'static str,
    pub scalar: Scalar,
    /// Byte offset in the (untruncated) payload.
    pub offset: usize,
    /// Elements: 1 for a scalar, N for an array or `char[N]`.
    pub count: usize,
    /// The MAVLink enum the values belong to, if any.
    pub enum_name: Option<&'static str>,
    /// True when the enum is a bit mask (unknown bits are kept by the
    /// typed decoder, so such a field never makes it fail).
    pub bitmask: bool,
    pub extension: bool,
}

/// One message of the dialect.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageLayout {
    pub id: u32,
    pub name: &'static str,
    pub crc_extra: u8,
    /// Payload bytes without the extension fields (a MAVLink 1 payload).
    pub base_len: usize,
    /// Payload bytes with every extension field.
    pub len: usize,
    /// Offset of the `target_system` field, if the message has one.
    pub target_system: Option<usize>,
    /// Offset of the `target_component` field, if the message has one.
    pub target_component: Option<usize>,
    pub fields: &'static [Field],
}

impl MessageLayout {
    /// The field called `name` (the generated struct's spelling).
    pub fn field(&self, name: &str) -> Option<&'static Field> {
        self.fields.iter().find(|f| f.name == name)
    }
}

include!(concat!(env!("OUT_DIR"), "/layout.rs"));

/// The layout of message `id`, if the dialect has it.
pub fn message(id: u32) -> Option<&'static MessageLayout> {
    MESSAGES
        .binary_search_by_key(&id, |m| m.id)
        .ok()
        .map(|i| &MESSAGES[i])
}

/// The layout of the message called `name` (e.g. `"COMMAND_LONG"`).
pub fn message_by_name(name: &str) -> Option<&'static MessageLayout> {
    MESSAGES.iter().find(|m| m.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{MavMessage, Message};

    #[test]
    fn every_message_of_the_types_has_a_layout_with_the_same_crc_extra_and_length() {
        let mut n = 0;
        for m in MESSAGES {
            let typed = MavMessage::default_message_from_id(m.id)
                .unwrap_or_else(|| panic!("{} ({}) has no type", m.name, m.id));
            assert_eq!(MavMessage::extra_crc(m.id), m.crc_extra, "{}", m.name);
            assert_eq!(typed.message_name(), m.name);
            // Contiguous, in wire order, ending at the payload's length.
            let mut at = 0;
            for f in m.fields {
                assert_eq!(f.offset, at, "{}.{}", m.name, f.name);
                at += f.count * f.scalar.size();
            }
            assert_eq!(at, m.len, "{}", m.name);
            n += 1;
        }
        assert!(
            n > 300,
            "ardupilotmega alone has more than 300 messages, got {n}"
        );
    }

    #[test]
    fn command_long_is_laid_out_as_the_mavlink_spec_says() {
        let m = message_by_name("COMMAND_LONG").unwrap();
        assert_eq!(m.id, 76);
        assert_eq!(m.crc_extra, 152);
        assert_eq!(m.len, 33);
        assert_eq!(m.field("param1").unwrap().offset, 0);
        let cmd = m.field("command").unwrap();
        assert_eq!(
            (cmd.offset, cmd.scalar, cmd.enum_name),
            (28, Scalar::U16, Some("MavCmd"))
        );
        assert_eq!(m.target_system, Some(30));
        assert_eq!(m.target_component, Some(31));
        assert_eq!(m.field("confirmation").unwrap().offset, 32);
    }

    #[test]
    fn extensions_follow_the_base_fields() {
        let m = message_by_name("MISSION_ITEM_INT").unwrap();
        assert_eq!(m.base_len, 37);
        let t = m.field("mission_type").unwrap();
        assert!(t.extension);
        assert_eq!(t.offset, 37);
        assert!(m.len > m.base_len);
    }

    #[test]
    fn the_fleet_messages_are_in_the_dialect() {
        for name in [
            "FLEET_FORMATION_SLOT",
            "FLEET_VIRTUAL_LEADER",
            "FLEET_FORMATION_STATUS",
            "FLEET_LLI_PROPELLERS",
        ] {
            let m = message_by_name(name).unwrap();
            assert!((43000..43100).contains(&m.id), "{name}: {}", m.id);
            assert_eq!(message(m.id).unwrap().name, name);
        }
        assert!(message(44444).is_none());
    }
}
