//! Entry points of the fuzz targets (the `fuzz/` directory, a workspace of
//! its own run with cargo-fuzz), here so that the corpus regression tests
//! run the same code on the stable toolchain.
//!
//! [`frame_decoder`] feeds arbitrary bytes to the framing and decoding.
//! [`frames`] turns arbitrary bytes into a sequence of frames *with valid
//! CRCs* (so that a fuzzer reaches the code behind the framing instead of
//! spending its time guessing checksums): the input for the targets that
//! drive a vehicle or a protocol service.
//!
//! Input layout of [`frames`], repeated to the end of the data: a flags
//! byte (bit 0 trusted link, bits 1-2 link id, bit 3 MAVLink 1), the time
//! step in 10 ms units, a message selector (two bytes, little endian: a
//! candidate id as it is, anything else taken modulo the number of
//! candidates), the sender's system and component, the
//! payload length and the payload (cut short by the end of the data).

use fleet_dialect::layout;
use fleet_dialect::{MavMessage, Message};

use crate::frame::{FrameDecoder, RawFrame, STX_V1};
use crate::Addr;

/// One frame of a fuzz input, with what the host would know beside it.
#[derive(Debug, Clone)]
pub struct FuzzFrame {
    /// Seconds since the previous frame.
    pub dt: f64,
    pub link: u32,
    pub trusted: bool,
    pub frame: RawFrame,
}

/// Every message id of the dialect, ascending.
pub fn all_ids() -> Vec<u32> {
    layout::MESSAGES.iter().map(|m| m.id).collect()
}

/// Pushes `data` through a [`FrameDecoder`] in pieces whose sizes the data
/// itself chooses, decodes every frame it yields in every way the code
/// offers, and checks what must hold of any accepted frame.
pub fn frame_decoder(data: &[u8]) {
    let Some((&split, rest)) = data.split_first() else {
        return;
    };
    for unknown in [crate::UnknownIds::Reject, crate::UnknownIds::Forward] {
        let mut d = FrameDecoder::with_unknown_ids(unknown);
        let chunk = usize::from(split % 64) + 1;
        for piece in rest.chunks(chunk) {
            d.push(piece);
            drain(&mut d);
        }
        d.finish();
        drain(&mut d);
        assert_eq!(d.pending_len(), 0, "finish() gives up every candidate");
    }
}

fn drain(d: &mut FrameDecoder) {
    while let Some(r) = d.next_frame() {
        let Ok(f) = r else { continue };
        let bytes = f.bytes();
        assert!(bytes.len() <= crate::frame::MAX_FRAME_LEN);
        let _ = (
            f.sender(),
            f.target(),
            f.sequence(),
            f.header(),
            f.signature(),
        );
        let _ = f.raw_message();
        if let Ok(msg) = f.decode() {
            // A decoded message encodes again to a frame that decodes to it.
            let again = RawFrame::encode(f.sender(), f.sequence(), &msg);
            let back = again.decode().expect("a frame we encoded decodes");
            assert_eq!(back.message_id(), msg.message_id());
        }
        if let Some(v1) = f.to_v1() {
            let _ = v1.decode();
        }
        // The bytes of an accepted frame are accepted again, alone.
        let mut one = FrameDecoder::with_unknown_ids(crate::UnknownIds::Forward);
        one.push(bytes);
        one.finish();
        let again = one.next_frame();
        assert!(
            matches!(&again, Some(Ok(g)) if g.bytes() == bytes),
            "an accepted frame is accepted again: {again:?}"
        );
    }
}

/// Frames with valid CRCs from arbitrary bytes (see the module docs);
/// `ids` are the candidate message ids, ascending (empty: every id of the
/// dialect).
pub fn frames(data: &[u8], ids: &[u32]) -> Vec<FuzzFrame> {
    let all;
    let ids = if ids.is_empty() {
        all = all_ids();
        &all[..]
    } else {
        ids
    };
    let mut out = Vec::new();
    let mut rest = data;
    let mut seq = 0u8;
    while rest.len() >= 7 {
        let (head, tail) = rest.split_at(7);
        let flags = head[0];
        let dt = f64::from(head[1]) * 0.01;
        let sel = u16::from_le_bytes([head[2], head[3]]);
        let id = match ids.binary_search(&u32::from(sel)) {
            Ok(_) => u32::from(sel),
            Err(_) => ids[usize::from(sel) % ids.len()],
        };
        let from = Addr::new(head[4], head[5]);
        let n = usize::from(head[6]).min(tail.len());
        let (payload, tail) = tail.split_at(n);
        rest = tail;
        seq = seq.wrapping_add(1);
        let v1 = flags & 0x08 != 0 && id < 256;
        let bytes = if v1 {
            v1_bytes(from, seq, id as u8, payload)
        } else {
            RawFrame::from_payload_v2(from, seq, id, payload)
                .bytes()
                .to_vec()
        };
        // Through the real decoder, as a transport would hand it over.
        let mut d = FrameDecoder::new();
        d.push(&bytes);
        d.finish();
        while let Some(r) = d.next_frame() {
            if let Ok(frame) = r {
                out.push(FuzzFrame {
                    dt,
                    link: u32::from((flags >> 1) & 0x03),
                    trusted: flags & 0x01 != 0,
                    frame,
                });
            }
        }
    }
    out
}

fn v1_bytes(from: Addr, seq: u8, id: u8, payload: &[u8]) -> Vec<u8> {
    let mut b = vec![
        STX_V1,
        payload.len() as u8,
        seq,
        from.system_id,
        from.component_id,
        id,
    ];
    b.extend_from_slice(payload);
    let crc = fleet_dialect::core::calculate_crc(&b[1..], MavMessage::extra_crc(u32::from(id)));
    b.extend_from_slice(&crc.to_le_bytes());
    b
}

/// The files of one target's committed corpus (`fuzz/seeds/TARGET/`), for
/// the regression tests of the crates that hold the entry points.
pub fn corpus(target: &str) -> Vec<(String, Vec<u8>)> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../fuzz/seeds")
        .join(target);
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "{}: no seed files", dir.display());
    files
        .into_iter()
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&p).unwrap())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_frame_decoder_corpus_runs_clean() {
        for (name, data) in corpus("frame_decoder") {
            eprintln!("{name}");
            frame_decoder(&data);
        }
    }

    #[test]
    fn frames_have_valid_crcs_and_the_chosen_ids() {
        // HEARTBEAT (0) with a full payload, then PARAM_SET as MAVLink 1.
        let mut data = vec![0, 10, 0, 0, 255, 190, 9];
        data.extend_from_slice(&[0, 0, 0, 0, 6, 8, 0, 0, 3]);
        data.extend_from_slice(&[0x09, 0, 1, 0, 1, 1, 23]);
        data.extend_from_slice(&[0; 23]);
        let f = frames(&data, &[0, 23]);
        assert_eq!(f.len(), 2);
        assert_eq!(f[0].frame.message_id(), 0);
        assert!(f[0].frame.decode().is_ok());
        assert_eq!(f[1].frame.message_id(), 23);
        assert_eq!(f[1].frame.version(), fleet_dialect::MavlinkVersion::V1);
        assert!(f[1].trusted);
        assert!((f[0].dt - 0.1).abs() < 1e-12);
    }
}
