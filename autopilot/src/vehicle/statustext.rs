//! STATUSTEXT, split into MAVLink 2 chunks when longer than 50 bytes.

use fleet_link::dialect::{MavMessage, MavSeverity, STATUSTEXT_DATA};

use super::backend::Severity;

/// Longest text sent, bytes; longer texts are cut (four chunks).
pub const MAX_TEXT: usize = 200;

pub fn mav_severity(s: Severity) -> MavSeverity {
    match s {
        Severity::Emergency => MavSeverity::MAV_SEVERITY_EMERGENCY,
        Severity::Alert => MavSeverity::MAV_SEVERITY_ALERT,
        Severity::Critical => MavSeverity::MAV_SEVERITY_CRITICAL,
        Severity::Error => MavSeverity::MAV_SEVERITY_ERROR,
        Severity::Warning => MavSeverity::MAV_SEVERITY_WARNING,
        Severity::Notice => MavSeverity::MAV_SEVERITY_NOTICE,
        Severity::Info => MavSeverity::MAV_SEVERITY_INFO,
        Severity::Debug => MavSeverity::MAV_SEVERITY_DEBUG,
    }
}

/// The STATUSTEXT messages carrying `text`. A text of at most 50 bytes is one
/// message with `id` 0; a longer one is sent in 50-byte chunks sharing the
/// non-zero `chunk_id`, `chunk_seq` counting up, the last chunk NUL-terminated
/// (an empty one when the text fills the previous chunk exactly).
pub fn statustext(severity: Severity, text: &str, chunk_id: u16) -> Vec<MavMessage> {
    let mut bytes = text.as_bytes();
    if bytes.len() > MAX_TEXT {
        bytes = &bytes[..MAX_TEXT];
    }
    let one = |chunk: &[u8], id: u16, seq: u8| {
        let mut buf = [0u8; 50];
        buf[..chunk.len()].copy_from_slice(chunk);
        MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity: mav_severity(severity),
            text: buf.into(),
            id,
            chunk_seq: seq,
        })
    };
    if bytes.len() <= 50 {
        return vec![one(bytes, 0, 0)];
    }
    let id = chunk_id.max(1);
    let mut out: Vec<MavMessage> = bytes
        .chunks(50)
        .enumerate()
        .map(|(i, c)| one(c, id, i as u8))
        .collect();
    if bytes.len().is_multiple_of(50) {
        out.push(one(&[], id, out.len() as u8));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn texts(m: &[MavMessage]) -> Vec<(String, u16, u8)> {
        m.iter()
            .map(|m| match m {
                MavMessage::STATUSTEXT(s) => {
                    let n = s.text.iter().position(|&b| b == 0).unwrap_or(50);
                    (
                        String::from_utf8(s.text[..n].to_vec()).unwrap(),
                        s.id,
                        s.chunk_seq,
                    )
                }
                _ => unreachable!(),
            })
            .collect()
    }

    #[test]
    fn short_text_is_one_message() {
        let m = statustext(Severity::Info, "Armed", 7);
        assert_eq!(texts(&m), vec![("Armed".to_string(), 0, 0)]);
    }

    #[test]
    fn long_text_is_chunked_and_reassembles() {
        let long = "x".repeat(120);
        let m = statustext(Severity::Warning, &long, 7);
        let t = texts(&m);
        assert_eq!(t.len(), 3);
        assert!(t.iter().all(|(_, id, _)| *id == 7));
        assert_eq!(
            t.iter().map(|(_, _, s)| *s).collect::<Vec<_>>(),
            vec![0, 1, 2]
        );
        let joined: String = t.iter().map(|(s, _, _)| s.as_str()).collect();
        assert_eq!(joined, long);
        // Exactly 100 bytes: a terminating empty chunk follows.
        assert_eq!(statustext(Severity::Info, &"y".repeat(100), 1).len(), 3);
    }
}
