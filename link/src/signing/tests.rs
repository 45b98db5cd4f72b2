use super::*;
use crate::dialect::{MavCmd, MavMessage, COMMAND_LONG_DATA};
use crate::frame::FrameDecoder;
use crate::Addr;

/// pymavlink 2.4.50 signing this COMMAND_LONG (DO_SET_MODE 1, 4) from
/// 255/190, sequence 5, key 00 01 .. 1f, link id 7, timestamp
/// 0x0123456789ab:
/// `mav.signing.secret_key = bytes(range(32)); mav.signing.link_id = 7;
/// mav.signing.timestamp = 0x0123456789AB; mav.signing.sign_outgoing = True;
/// mav.seq = 5; msg.pack(mav).hex()`.
const PYMAVLINK_SIGNED: &str = "fd20010005ffbe4c00000000803f000080400000000000000000000000000000000000000000b00001019e6407ab8967452301ae8b83c71d89";
const KAT_TS: u64 = 0x0123_4567_89ab;

fn key() -> SecretKey {
    SecretKey::new(std::array::from_fn(|i| i as u8))
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len() / 2)
        .map(|i| u8::from_str_radix(&s[2 * i..2 * i + 2], 16).unwrap())
        .collect()
}

fn set_mode(from: Addr, seq: u8) -> RawFrame {
    RawFrame::encode(
        from,
        seq,
        &MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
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
        }),
    )
}

fn decode(bytes: &[u8]) -> RawFrame {
    let mut d = FrameDecoder::new();
    d.push(bytes);
    d.finish();
    d.next_frame().unwrap().unwrap()
}

#[test]
fn we_sign_exactly_as_pymavlink_does() {
    let mut s = Signing::new(key(), KAT_TS - 1);
    let mut f = set_mode(Addr::new(255, 190), 5);
    assert!(s.sign(&mut f, 7, 0));
    assert_eq!(f.bytes(), &hex(PYMAVLINK_SIGNED)[..]);
    assert_eq!(s.timestamp(), KAT_TS);
    // And the frame still passes the framing layer's CRC check.
    assert_eq!(decode(f.bytes()), f);
}

#[test]
fn a_pymavlink_signed_frame_is_accepted_once_then_refused_as_a_replay() {
    let f = decode(&hex(PYMAVLINK_SIGNED));
    let sig = f.signature().unwrap();
    assert_eq!((sig.link_id, sig.timestamp), (7, KAT_TS));
    let clock = KAT_TS - 10;
    let mut s = Signing::new(key(), clock);
    assert_eq!(s.check(&f, clock), Ok(()));
    assert_eq!(s.timestamp(), KAT_TS, "ours follows what we accepted");
    assert_eq!(s.check(&f, 0), Err(SigningReject::Replay));
    assert_eq!(s.accept_untrusted(&f, 0), Err(SigningReject::Replay));
}

#[test]
fn a_wrong_key_a_changed_byte_and_no_signature_are_refused() {
    let f = decode(&hex(PYMAVLINK_SIGNED));
    let mut other = Signing::new(SecretKey::from_passphrase("not the key"), 0);
    assert_eq!(other.check(&f, 0), Err(SigningReject::BadSignature));
    // One bit of the signature changed.
    let mut forged = set_mode(Addr::new(255, 190), 5);
    let mut s = Signing::new(key(), 0);
    s.sign(&mut forged, 7, KAT_TS);
    let mut tampered = forged.bytes().to_vec();
    let last = tampered.len() - 1;
    tampered[last] ^= 1;
    let t = decode(&tampered);
    let mut fresh = Signing::new(key(), 0);
    assert_eq!(fresh.check(&t, 0), Err(SigningReject::BadSignature));
    assert_eq!(fresh.check(&forged, 0), Ok(()), "the untouched one passes");
    // A refused frame does not claim its stream: the genuine frame with
    // the same timestamp still passes after a forged one.
    let mut s2 = Signing::new(key(), 0);
    assert_eq!(s2.check(&t, 0), Err(SigningReject::BadSignature));
    assert_eq!(s2.check(&forged, 0), Ok(()));
    let unsigned = set_mode(Addr::new(255, 190), 5);
    assert_eq!(fresh.check(&unsigned, 0), Err(SigningReject::Unsigned));
    assert_eq!(
        fresh.accept_untrusted(&unsigned, 0),
        Err(SigningReject::Unsigned)
    );
}

#[test]
fn radio_status_is_taken_unsigned() {
    let radio = RawFrame::encode(
        Addr::new(51, 68),
        0,
        &MavMessage::RADIO_STATUS(crate::dialect::RADIO_STATUS_DATA::default()),
    );
    let mut s = Signing::new(key(), 0);
    assert_eq!(s.accept_untrusted(&radio, 0), Ok(()));
    // Not in MAVLink 1, which cannot be signed: refused whatever it is.
    let v1 = radio.to_v1().unwrap();
    assert_eq!(s.accept_untrusted(&v1, 0), Err(SigningReject::Unsigned));
}

#[test]
fn a_timestamp_far_ahead_of_the_clock_is_checked_but_never_becomes_ours() {
    let now = 1000 * TICKS_PER_S;
    let year = 365 * 86_400 * TICKS_PER_S;
    let signed_at = |link: u8, ts: u64| {
        let mut f = set_mode(Addr::new(255, 190), 0);
        Signing::new(key(), ts - 1).sign(&mut f, link, 0);
        f
    };
    let mut vehicle = Signing::new(key(), now);
    let ahead = signed_at(1, now + year);
    assert_eq!(vehicle.check(&ahead, now), Ok(()), "a valid new stream");
    assert_eq!(vehicle.timestamp(), now, "not adopted");
    // Its stream still refuses what is not later than it.
    let again = signed_at(1, now + year);
    assert_eq!(vehicle.check(&again, now), Err(SigningReject::Replay));
    // A station's clock a little ahead is followed, up to MAX_AHEAD.
    assert_eq!(vehicle.check(&signed_at(2, now + MAX_AHEAD), now), Ok(()));
    assert_eq!(vehicle.timestamp(), now + MAX_AHEAD);
    assert_eq!(
        vehicle.check(&signed_at(3, now + 2 * MAX_AHEAD), now),
        Ok(())
    );
    assert_eq!(vehicle.timestamp(), now + MAX_AHEAD);
    // SETUP_SIGNING's initial timestamp likewise.
    assert_eq!(Signing::set_up(key(), 0, now + year, now).timestamp(), now);
    assert_eq!(Signing::set_up(key(), 0, now + 7, now).timestamp(), now + 7);
    assert_eq!(
        Signing::set_up(key(), now + 9, 0, now).timestamp(),
        now + 9,
        "never behind the last key's"
    );
}

#[test]
fn streams_are_per_link_id_system_and_component_and_new_ones_get_a_minute() {
    let now = 1000 * TICKS_PER_S;
    let mut gcs = Signing::new(key(), 0);
    let mut vehicle = Signing::new(key(), now);
    let frame = |s: &mut Signing, from: Addr, link: u8, ts: u64| {
        let mut f = set_mode(from, 0);
        // Each signing state stamps max(last + 1, now): start it just before.
        *s = Signing::new(key(), ts - 1);
        s.sign(&mut f, link, 0);
        f
    };
    let a = frame(&mut gcs, Addr::new(255, 190), 0, now - 30 * TICKS_PER_S);
    assert_eq!(vehicle.check(&a, now), Ok(()), "30 s behind: a new stream");
    let b = frame(&mut gcs, Addr::new(255, 190), 1, now - 61 * TICKS_PER_S);
    assert_eq!(
        vehicle.check(&b, now),
        Err(SigningReject::Replay),
        "a new stream more than a minute behind"
    );
    let c = frame(&mut gcs, Addr::new(255, 191), 0, now - 59 * TICKS_PER_S);
    assert_eq!(
        vehicle.check(&c, now),
        Ok(()),
        "another component: its own stream"
    );
    let older = frame(&mut gcs, Addr::new(255, 190), 0, now - 40 * TICKS_PER_S);
    assert_eq!(
        vehicle.check(&older, now),
        Err(SigningReject::Replay),
        "older than its stream's last"
    );
    let later = frame(&mut gcs, Addr::new(255, 190), 0, now + 5);
    assert_eq!(vehicle.check(&later, now), Ok(()));
    assert_eq!(vehicle.timestamp(), now + 5);
}

#[test]
fn our_timestamp_never_goes_backwards() {
    let mut s = Signing::new(key(), 500);
    let mut stamps = Vec::new();
    for now in [1000, 400, 400, 0, 2000, 1500] {
        let mut f = set_mode(Addr::new(1, 1), 0);
        s.sign(&mut f, 0, now);
        stamps.push(f.signature().unwrap().timestamp);
    }
    assert_eq!(stamps, vec![1000, 1001, 1002, 1003, 2000, 2001]);
    // What is stored is the last timestamp used, asked for every
    // SAVE_EVERY; a restart starts one past it, or from the clock.
    let stored = 2001;
    assert_eq!(s.to_store(stored), None);
    s.advance_to(stored + SAVE_EVERY - 1);
    assert_eq!(s.to_store(stored), None);
    s.advance_to(stored + SAVE_EVERY);
    assert_eq!(s.to_store(stored), Some(stored + SAVE_EVERY));
    assert_eq!(Signing::restart(key(), stored, 0).timestamp(), stored + 1);
    assert_eq!(
        Signing::restart(key(), stored, 10 * SAVE_EVERY).timestamp(),
        10 * SAVE_EVERY
    );
    // A signed frame is not signed again, and MAVLink 1 cannot be signed.
    let mut f = set_mode(Addr::new(1, 1), 0);
    assert!(s.sign(&mut f, 0, 0));
    let copy = f.clone();
    assert!(!s.sign(&mut f, 0, 0));
    assert_eq!(f, copy);
    let mut v1 = set_mode(Addr::new(1, 1), 0).to_v1().unwrap();
    assert!(!s.sign(&mut v1, 0, 0));
    assert!(!v1.is_signed());
}

#[test]
fn timestamps_count_10_us_from_2015() {
    assert_eq!(timestamp_from_unix(Duration::from_secs(EPOCH_UNIX_S)), 0);
    assert_eq!(
        timestamp_from_unix(Duration::from_secs(EPOCH_UNIX_S + 1)),
        TICKS_PER_S
    );
    assert_eq!(
        timestamp_from_unix(Duration::from_secs(0)),
        0,
        "before 2015"
    );
    assert_eq!(
        timestamp_from_unix(Duration::from_micros(EPOCH_UNIX_S * 1_000_000 + 25)),
        2
    );
}

#[test]
fn keys_from_hex_and_passphrases_and_the_zero_key() {
    let k = key();
    assert_eq!(SecretKey::from_hex(&k.to_hex()), Ok(k));
    assert_eq!(SecretKey::from_hex("abc"), Err(KeyError::Length(3)));
    let mut bad = k.to_hex();
    bad.replace_range(0..1, "g");
    assert_eq!(SecretKey::from_hex(&bad), Err(KeyError::NotHex('g')));
    // MAVProxy: `signing setup survey` uses SHA-256 of the passphrase.
    assert_eq!(
        SecretKey::from_passphrase("survey").to_hex(),
        "811f2a14b9850c9d9c7562f29228754bfabbd03407fb41f00994180bd9de98f2"
    );
    assert!(SecretKey::ZERO.is_zero() && !k.is_zero());
    assert_eq!(format!("{k:?}"), "SecretKey(..)", "never printed");
}
