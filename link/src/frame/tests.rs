//! Frame decoder tests in the manner of rust-mavlink's own: every chunk
//! split, adjacent frames, noise between frames, corrupted and truncated
//! frames, and a byte stream captured from pymavlink.

use super::*;
use crate::dialect::{
    MavAutopilot, MavCmd, MavModeFlag, MavState, MavType, COMMAND_LONG_DATA, HEARTBEAT_DATA,
    PARAM_REQUEST_LIST_DATA, SYSTEM_TIME_DATA,
};
use proptest::prelude::*;

const GCS: Addr = Addr::new(255, 190);

/// A frame with its decoded message.
struct Frame {
    raw: RawFrame,
    msg: MavMessage,
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 4,
        mavtype: MavType::MAV_TYPE_SURFACE_BOAT,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    })
}

fn command() -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: 1.0,
        param2: 4.0,
        param3: 0.0,
        param4: 0.0,
        param5: 0.0,
        param6: 0.0,
        param7: 0.0,
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    })
}

fn system_time() -> MavMessage {
    MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
        time_unix_usec: 1_700_000_000_000_000,
        time_boot_ms: 123_456,
    })
}

fn param_list() -> MavMessage {
    MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 0,
    })
}

fn frames() -> Vec<RawFrame> {
    [heartbeat(), command(), system_time(), param_list()]
        .iter()
        .enumerate()
        .map(|(i, m)| RawFrame::encode(GCS, i as u8, m))
        .collect()
}

/// Feeds `input` in chunks of `chunk` bytes, then finishes, and returns
/// everything the decoder produced.
fn decode_chunked(input: &[u8], chunk: usize) -> (Vec<Frame>, Vec<Rejected>, u64) {
    decode_chunked_with(FrameDecoder::new(), input, chunk)
}

fn decode_chunked_with(
    mut d: FrameDecoder,
    input: &[u8],
    chunk: usize,
) -> (Vec<Frame>, Vec<Rejected>, u64) {
    let (mut ok, mut bad) = (Vec::new(), Vec::new());
    let mut drain = |d: &mut FrameDecoder| {
        while let Some(r) = d.next_frame() {
            match r {
                Ok(raw) => {
                    let msg = raw.decode().expect("these tests send decodable frames");
                    ok.push(Frame { raw, msg })
                }
                Err(e) => bad.push(e),
            }
        }
    };
    for part in input.chunks(chunk) {
        d.push(part);
        drain(&mut d);
    }
    d.finish();
    drain(&mut d);
    assert_eq!(d.pending_len(), 0, "finish leaves nothing behind");
    (ok, bad, d.skipped_bytes())
}

fn concat(frames: &[RawFrame]) -> Vec<u8> {
    frames.iter().flat_map(|f| f.bytes().to_vec()).collect()
}

#[test]
fn encode_then_decode_round_trips_header_and_message() {
    let raw = RawFrame::encode(GCS, 42, &heartbeat());
    assert_eq!(raw.bytes()[0], STX_V2);
    assert_eq!(raw.message_id(), 0);
    assert_eq!(raw.sequence(), 42);
    assert_eq!(raw.sender(), GCS);
    let (ok, bad, skipped) = decode_chunked(raw.bytes(), usize::MAX);
    assert!(bad.is_empty());
    assert_eq!(skipped, 0);
    assert_eq!(ok.len(), 1);
    assert_eq!(ok[0].raw, raw);
    assert_eq!(ok[0].msg, heartbeat());
    assert_eq!(ok[0].raw.header().system_id, 255);
}

#[test]
fn payload_trailing_zeros_are_truncated() {
    // PARAM_REQUEST_LIST is 2 bytes; target_component 0 is truncated away.
    let raw = RawFrame::encode(GCS, 0, &param_list());
    assert_eq!(raw.payload_len(), 1);
    assert_eq!(raw.bytes().len(), 10 + 1 + 2);
}

#[test]
fn every_chunk_split_yields_the_same_adjacent_frames() {
    let frames = frames();
    let input = concat(&frames);
    for chunk in 1..=input.len() {
        let (ok, bad, skipped) = decode_chunked(&input, chunk);
        assert!(bad.is_empty(), "chunk {chunk}: {bad:?}");
        assert_eq!(skipped, 0);
        let got: Vec<_> = ok.iter().map(|f| f.raw.clone()).collect();
        assert_eq!(got, frames, "chunk {chunk}");
    }
}

#[test]
fn noise_between_frames_is_skipped_and_counted() {
    let frames = frames();
    let noise = [0x00u8, 0x55, 0xAA, 0x13, 0x37];
    let mut input = noise.to_vec();
    for f in &frames {
        input.extend_from_slice(f.bytes());
        input.extend_from_slice(&noise);
    }
    for chunk in [1, 3, 7, 64, input.len()] {
        let (ok, bad, skipped) = decode_chunked(&input, chunk);
        assert!(bad.is_empty());
        assert_eq!(ok.len(), frames.len());
        assert_eq!(skipped, (noise.len() * (frames.len() + 1)) as u64);
    }
}

#[test]
fn bad_crc_is_counted_and_the_next_frame_still_decodes() {
    let frames = frames();
    let mut corrupted = frames[1].bytes().to_vec();
    corrupted[12] ^= 0x40; // a payload byte of COMMAND_LONG
    let mut input = frames[0].bytes().to_vec();
    input.extend_from_slice(&corrupted);
    input.extend_from_slice(frames[2].bytes());
    let (ok, bad, _) = decode_chunked(&input, usize::MAX);
    assert_eq!(ok.len(), 2);
    assert_eq!(ok[0].msg, heartbeat());
    assert_eq!(ok[1].msg, system_time());
    assert_eq!(
        bad[0],
        Rejected {
            reason: Reject::BadCrc,
            message_id: 76
        }
    );
}

#[test]
fn a_frame_cut_short_waits_on_a_stream_and_is_reported_at_finish() {
    let frames = frames();
    let cut = &frames[1].bytes()[..20];
    let mut d = FrameDecoder::new();
    d.push(frames[0].bytes());
    d.push(cut);
    assert!(matches!(d.next_frame(), Some(Ok(_))));
    assert!(
        d.next_frame().is_none(),
        "an incomplete frame is waited for"
    );
    assert_eq!(d.pending_len(), 20);
    d.finish();
    let mut rejected = Vec::new();
    while let Some(r) = d.next_frame() {
        rejected.push(r.expect_err("no frame in a cut-off frame"));
    }
    assert_eq!(rejected[0].reason, Reject::Truncated);
    assert_eq!(d.pending_len(), 0);
}

#[test]
fn a_stray_start_byte_does_not_hold_back_the_frames_behind_it_after_finish() {
    // 0xFD with a length of 200 claims more bytes than follow.
    let frames = frames();
    let mut input = vec![STX_V2, 200, 0];
    input.extend_from_slice(&concat(&frames));
    let (ok, bad, _) = decode_chunked(&input, usize::MAX);
    assert_eq!(ok.len(), frames.len());
    assert_eq!(bad[0].reason, Reject::Truncated);
}

#[test]
fn a_real_frame_inside_a_false_candidate_is_found() {
    let inner = RawFrame::encode(GCS, 9, &heartbeat());
    let mut input = vec![STX_V2, 40, 0, 0, 1, 2, 3, 0, 0, 0];
    input.extend_from_slice(inner.bytes());
    input.resize(10 + 40 + 2, 0x11);
    let (ok, _, _) = decode_chunked(&input, usize::MAX);
    assert_eq!(ok.len(), 1);
    assert_eq!(ok[0].raw, inner);
}

#[test]
fn unknown_message_id_is_counted_as_such() {
    let mut bytes = vec![STX_V2, 2, 0, 0, 0, 1, 1, 0x56, 0x34, 0x12, 7, 7];
    let crc = calculate_crc(&bytes[1..], 0);
    bytes.extend_from_slice(&(crc ^ 1).to_le_bytes());
    let (ok, bad, _) = decode_chunked(&bytes, usize::MAX);
    assert!(ok.is_empty());
    assert_eq!(
        bad[0],
        Rejected {
            reason: Reject::UnknownMessage,
            message_id: 0x123456
        }
    );
}

#[test]
fn an_enum_value_out_of_range_reaches_the_user_as_raw_fields() {
    let mut raw = RawFrame::encode(GCS, 0, &command());
    // COMMAND_LONG: seven floats, then the u16 command at offset 28.
    raw.bytes[10 + 28..10 + 30].copy_from_slice(&31999u16.to_le_bytes());
    raw.write_crc();
    let mut input = raw.bytes().to_vec();
    input.extend_from_slice(RawFrame::encode(GCS, 1, &heartbeat()).bytes());
    let mut d = FrameDecoder::new();
    d.push(&input);
    let first = d
        .next_frame()
        .unwrap()
        .expect("a CRC-valid frame is a frame");
    assert_eq!(
        first.decode(),
        Err(DecodeError::InvalidEnum {
            enum_type: "MavCmd",
            value: 31999
        })
    );
    let fields = first.raw_message().unwrap();
    assert_eq!(fields.int("command").unwrap(), 31999);
    assert_eq!(fields.float("param1").unwrap(), 1.0);
    assert_eq!(first.target(), Addr::new(1, 1));
    assert_eq!(
        d.next_frame().unwrap().unwrap().decode().unwrap(),
        heartbeat()
    );
}

#[test]
fn a_raw_message_encodes_values_the_typed_structs_cannot_hold() {
    let mut ack = RawMessage::named("COMMAND_ACK").unwrap();
    ack.set_int("command", 11).unwrap();
    ack.set_int("result", 0).unwrap();
    ack.set_int("target_system", 255).unwrap();
    let raw = RawFrame::encode_raw(Addr::new(1, 1), 4, &ack);
    let mut d = FrameDecoder::new();
    d.push(raw.bytes());
    let back = d.next_frame().unwrap().unwrap();
    assert_eq!(back, raw);
    assert_eq!(back.message_id(), 77);
    assert_eq!(back.raw_message().unwrap().int("command").unwrap(), 11);
    assert_eq!(back.target(), Addr::new(255, 0));
}

#[test]
fn a_forwarding_decoder_keeps_unknown_ids_that_are_followed_by_a_frame_or_the_end() {
    let mut unknown = vec![STX_V2, 2, 0, 0, 9, 1, 1, 0x56, 0x34, 0x12, 7, 7, 0xAB, 0xCD];
    let next = RawFrame::encode(GCS, 1, &heartbeat());
    unknown.extend_from_slice(next.bytes());
    let forwarding = || FrameDecoder::with_unknown_ids(UnknownIds::Forward);
    for chunk in [1, 3, unknown.len()] {
        let mut d = forwarding();
        let mut got = Vec::new();
        for part in unknown.chunks(chunk) {
            d.push(part);
            while let Some(r) = d.next_frame() {
                got.push(r.unwrap());
            }
        }
        d.finish();
        while let Some(r) = d.next_frame() {
            got.push(r.unwrap());
        }
        assert_eq!(got.len(), 2, "chunk {chunk}");
        assert_eq!(got[0].message_id(), 0x123456);
        assert!(!got[0].is_known());
        assert_eq!(got[0].bytes(), &unknown[..14], "kept byte for byte");
        assert_eq!(got[0].target(), Addr::BROADCAST);
        assert_eq!(got[0].decode(), Err(DecodeError::UnknownMessage(0x123456)));
        assert_eq!(got[1], next);
    }
    // Alone in a datagram: kept at its end.
    let mut d = forwarding();
    d.push(&unknown[..14]);
    d.finish();
    assert_eq!(d.next_frame().unwrap().unwrap().bytes(), &unknown[..14]);
    // Followed by noise: not trusted.
    let mut noisy = unknown[..14].to_vec();
    noisy.push(0x42);
    let (ok, bad, _) = decode_chunked_with(forwarding(), &noisy, usize::MAX);
    assert!(ok.is_empty());
    assert_eq!(bad[0].reason, Reject::UnknownMessage);
}

#[test]
fn a_payload_longer_than_its_message_is_accepted_as_extensions_from_a_newer_sender() {
    // SYSTEM_TIME is 12 bytes; a newer definition could add extension
    // fields, which MAVLink 2 receivers ignore.
    let mut bytes = vec![STX_V2, 20, 0, 0, 0, 1, 1, 2, 0, 0];
    bytes.extend_from_slice(&4242u64.to_le_bytes());
    bytes.extend_from_slice(&77u32.to_le_bytes());
    bytes.extend_from_slice(&[9u8; 8]);
    let crc = calculate_crc(&bytes[1..], MavMessage::extra_crc(2));
    bytes.extend_from_slice(&crc.to_le_bytes());
    let (ok, bad, _) = decode_chunked(&bytes, usize::MAX);
    assert!(bad.is_empty());
    assert_eq!(
        ok[0].msg,
        MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
            time_unix_usec: 4242,
            time_boot_ms: 77
        })
    );
    assert_eq!(ok[0].raw.bytes(), &bytes[..], "kept whole for forwarding");
}

fn heartbeat_v1() -> Vec<u8> {
    // A MAVLink 1 HEARTBEAT, built by hand: STX, len 9, seq, sys, comp, id 0.
    let raw2 = RawFrame::encode(GCS, 0, &heartbeat());
    let mut v1 = vec![STX_V1, 9, 5, 255, 190, 0];
    let payload = raw2.payload();
    let mut full = [0u8; 9];
    full[..payload.len()].copy_from_slice(payload);
    v1.extend_from_slice(&full);
    let crc = calculate_crc(&v1[1..], MavMessage::extra_crc(0));
    v1.extend_from_slice(&crc.to_le_bytes());
    v1
}

#[test]
fn mavlink1_frames_are_accepted_and_decoded() {
    let v1 = heartbeat_v1();
    let mut input = v1.clone();
    input.extend_from_slice(RawFrame::encode(GCS, 0, &heartbeat()).bytes());
    let (ok, bad, _) = decode_chunked(&input, 3);
    assert!(bad.is_empty(), "{bad:?}");
    assert_eq!(ok.len(), 2);
    assert_eq!(ok[0].raw.version(), MavlinkVersion::V1);
    assert_eq!(ok[0].raw.bytes(), &v1[..]);
    assert_eq!(ok[0].raw.sender(), GCS);
    assert_eq!(ok[0].raw.sequence(), 5);
    assert_eq!(ok[0].msg, heartbeat());
    assert_eq!(ok[1].raw.version(), MavlinkVersion::V2);
}

#[test]
fn a_frame_converts_to_mavlink1_for_a_mavlink1_peer() {
    let v2 = RawFrame::encode(GCS, 5, &heartbeat());
    let v1 = v2.to_v1().unwrap();
    assert_eq!(v1.bytes(), &heartbeat_v1()[..]);
    // Extensions are dropped, the base payload is untruncated.
    let long = RawFrame::encode(GCS, 1, &param_list());
    let long_v1 = long.to_v1().unwrap();
    assert_eq!(long_v1.payload_len(), 2);
    assert_eq!(long_v1.decode().unwrap(), param_list());
    // MAVLink 1 cannot carry ids past 255.
    let big = RawFrame::encode_raw(
        GCS,
        0,
        &RawMessage::named("FLEET_FORMATION_STATUS").unwrap(),
    );
    assert!(big.to_v1().is_none());
    let mut v1_again = v1.clone();
    v1_again.set_sequence(9);
    assert_eq!(v1_again.sequence(), 9);
    assert_eq!(v1_again.decode().unwrap(), heartbeat());
}

#[test]
fn unknown_incompat_flags_are_rejected() {
    let mut raw = RawFrame::encode(GCS, 0, &heartbeat());
    raw.bytes[2] = 0x02;
    let (ok, bad, _) = decode_chunked(raw.bytes(), usize::MAX);
    assert!(ok.is_empty());
    assert_eq!(bad[0].reason, Reject::UnsupportedFlags);
}

#[test]
fn a_signed_frame_is_kept_byte_for_byte_with_its_signature() {
    let mut raw = RawFrame::encode(GCS, 3, &command());
    raw.bytes[2] = IFLAG_SIGNED;
    raw.write_crc();
    let end = usize::from(raw.len);
    raw.bytes[end..end + SIGNATURE_LEN].copy_from_slice(&[7; SIGNATURE_LEN]);
    raw.len += SIGNATURE_LEN as u16;
    let (ok, bad, _) = decode_chunked(raw.bytes(), 5);
    assert!(bad.is_empty());
    assert_eq!(ok[0].raw, raw);
    assert!(ok[0].raw.is_signed());
    let mut copy = ok[0].raw.clone();
    copy.set_sequence(200);
    assert_eq!(copy, raw, "a signed frame is never re-sequenced");
}

#[test]
fn resequencing_rewrites_the_crc() {
    let mut raw = RawFrame::encode(GCS, 0, &system_time());
    raw.set_sequence(77);
    assert_eq!(raw, RawFrame::encode(GCS, 77, &system_time()));
}

/// Bytes that pymavlink 2.4 wrote (`tests/gen_capture.py`): MAVLink 2
/// HEARTBEAT, COMMAND_LONG, PARAM_SET, MISSION_ITEM_INT, SYSTEM_TIME,
/// STATUSTEXT and BATTERY_STATUS frames, a signed HEARTBEAT, and a MAVLink 1
/// HEARTBEAT.
const PYMAVLINK_CAPTURE: &[u8] = include_bytes!("pymavlink_capture.bin");

#[test]
fn a_captured_pymavlink_stream_decodes_in_every_chunking() {
    let expected_ids = [0u32, 76, 23, 73, 2, 253, 147, 0, 0];
    for chunk in [1, 2, 5, 13, 64, 255, PYMAVLINK_CAPTURE.len()] {
        let (ok, bad, skipped) = decode_chunked(PYMAVLINK_CAPTURE, chunk);
        let ids: Vec<u32> = ok.iter().map(|f| f.raw.message_id()).collect();
        assert_eq!(ids, expected_ids, "chunk {chunk}");
        assert!(bad.is_empty(), "{bad:?}");
        assert_eq!(skipped, 0);
        assert!(ok[7].raw.is_signed());
        assert_eq!(ok[8].raw.version(), MavlinkVersion::V1);
        match &ok[1].msg {
            MavMessage::COMMAND_LONG(c) => {
                assert_eq!(c.command, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
                assert_eq!(c.param1, 1.0);
                assert_eq!(c.param2, 21196.0);
            }
            other => panic!("expected COMMAND_LONG, got {other:?}"),
        }
        match &ok[5].msg {
            MavMessage::STATUSTEXT(s) => {
                assert!(s
                    .text
                    .to_str()
                    .unwrap()
                    .starts_with("captured by pymavlink"))
            }
            other => panic!("expected STATUSTEXT, got {other:?}"),
        }
        // Re-encoding an unsigned frame with the crate gives pymavlink's bytes.
        for f in ok
            .iter()
            .filter(|f| !f.raw.is_signed() && f.raw.version() == MavlinkVersion::V2)
        {
            let again = RawFrame::encode(f.raw.sender(), f.raw.sequence(), &f.msg);
            assert_eq!(again, f.raw, "{:?}", f.raw);
        }
    }
}

proptest! {
    #![proptest_config(proptest::test_runner::Config {
        // Seeded: the same cases on every run.
        rng_seed: proptest::test_runner::RngSeed::Fixed(0xf4a3e),
        failure_persistence: None,
        ..proptest::test_runner::Config::default()
    })]
    #[test]
    fn random_bytes_never_panic_and_are_fully_consumed(
        bytes in proptest::collection::vec(any::<u8>(), 0..2000),
        chunk in 1usize..300,
    ) {
        let (_, _, skipped) = decode_chunked(&bytes, chunk);
        prop_assert!(skipped <= bytes.len() as u64);
    }

    #[test]
    fn frames_survive_any_noise_without_start_bytes(
        noise in proptest::collection::vec(
            any::<u8>().prop_filter("no start byte", |b| *b != STX_V1 && *b != STX_V2),
            0..40,
        ),
        chunk in 1usize..120,
    ) {
        let frames = frames();
        let mut input = Vec::new();
        for f in &frames {
            input.extend_from_slice(&noise);
            input.extend_from_slice(f.bytes());
        }
        let (ok, bad, skipped) = decode_chunked(&input, chunk);
        prop_assert!(bad.is_empty());
        prop_assert_eq!(skipped, (noise.len() * frames.len()) as u64);
        let got: Vec<_> = ok.into_iter().map(|f| f.raw).collect();
        prop_assert_eq!(got, frames);
    }
}
