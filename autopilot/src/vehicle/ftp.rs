//! MAVLink FTP, refused at once.
//!
//! MAVProxy and QGC first try to fetch `@PARAM/param.pck` by FTP and fall
//! back to PARAM_REQUEST_LIST only after a NAK or a timeout: a quick NAK saves
//! every connect several seconds. This vehicle has no file system to serve.

use fleet_link::dialect::{MavMessage, FILE_TRANSFER_PROTOCOL_DATA};

use fleet_link::Addr;

/// FTP opcode of a negative answer.
pub const OP_NAK: u8 = 129;
/// FTP opcode of an acknowledgement (never sent: nothing is served).
pub const OP_ACK: u8 = 128;
/// FTP error: the file does not exist (for open and list requests).
pub const ERR_FILE_NOT_FOUND: u8 = 10;
/// FTP error: the operation is not implemented.
pub const ERR_UNKNOWN_COMMAND: u8 = 7;

const OP_TERMINATE_SESSION: u8 = 1;
const OP_RESET_SESSIONS: u8 = 2;
const OP_LIST_DIRECTORY: u8 = 3;
const OP_OPEN_FILE_RO: u8 = 4;

/// The answer to one FTP request, or `None` for a frame that is itself an
/// answer (ACK/NAK from someone else's server).
pub fn answer(from: Addr, req: &FILE_TRANSFER_PROTOCOL_DATA) -> Option<MavMessage> {
    let p = &req.payload;
    let seq = u16::from_le_bytes([p[0], p[1]]);
    let session = p[2];
    let opcode = p[3];
    if opcode == OP_ACK || opcode == OP_NAK {
        return None;
    }
    let error = match opcode {
        OP_LIST_DIRECTORY | OP_OPEN_FILE_RO => ERR_FILE_NOT_FOUND,
        OP_TERMINATE_SESSION | OP_RESET_SESSIONS => ERR_UNKNOWN_COMMAND,
        _ => ERR_UNKNOWN_COMMAND,
    };
    let mut payload = [0u8; 251];
    payload[..2].copy_from_slice(&seq.wrapping_add(1).to_le_bytes());
    payload[2] = session;
    payload[3] = OP_NAK;
    payload[4] = 1; // size of the data: the error code
    payload[5] = opcode; // req_opcode
    payload[12] = error;
    Some(MavMessage::FILE_TRANSFER_PROTOCOL(
        FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system: from.system_id,
            target_component: from.component_id,
            payload,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_of_param_pck_is_nakked_with_file_not_found() {
        let mut payload = [0u8; 251];
        payload[..2].copy_from_slice(&41u16.to_le_bytes());
        payload[3] = OP_OPEN_FILE_RO;
        let path = b"@PARAM/param.pck";
        payload[4] = path.len() as u8;
        payload[12..12 + path.len()].copy_from_slice(path);
        let req = FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system: 1,
            target_component: 1,
            payload,
        };
        let Some(MavMessage::FILE_TRANSFER_PROTOCOL(a)) = answer(Addr::new(255, 190), &req) else {
            panic!("no answer")
        };
        assert_eq!(u16::from_le_bytes([a.payload[0], a.payload[1]]), 42);
        assert_eq!(a.payload[3], OP_NAK);
        assert_eq!(a.payload[5], OP_OPEN_FILE_RO);
        assert_eq!(a.payload[12], ERR_FILE_NOT_FOUND);
        assert_eq!((a.target_system, a.target_component), (255, 190));
        let mut nak = req;
        nak.payload[3] = OP_NAK;
        assert!(answer(Addr::new(255, 190), &nak).is_none());
    }
}
