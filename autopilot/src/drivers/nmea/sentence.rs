//! NMEA 0183 framing: bytes in, checked sentences out, and the field
//! readers the assemblers share.
//!
//! A sentence is `$` (or `!`, the encapsulation sentences) + a two-letter
//! talker + a three-character type + `,fields` + an optional `*HH`
//! checksum + CR LF. The reader takes a bare LF or a bare CR as the end of
//! a line too. It is sans-IO: [`NmeaReader::push`] takes bytes as a serial
//! port delivers them (any chunking), [`NmeaReader::next_sentence`] gives
//! what they completed.
//!
//! What it refuses, counted by reason in [`Counts`]:
//! - a wrong checksum (XOR of the bytes between the start and `*`), or a
//!   `*` not followed by exactly two hex digits: `bad_checksum`;
//! - a line longer than [`MAX_LEN`] (the standard's 82 with room for
//!   receivers that overrun it; a baud-rate mismatch makes long runs of
//!   garbage): `too_long`, the rest of the line skipped;
//! - a start byte inside a sentence (a line cut by a reconnect): `partial`,
//!   and the new sentence starts there;
//! - bytes outside a sentence, or a sentence holding a byte that is not
//!   printable ASCII (all its bytes): `garbage_bytes`;
//! - an address that is not two uppercase letters and three uppercase
//!   letters or digits (proprietary `$PUBX`, for instance): `unknown_type`.
//!
//! A sentence without checksum is taken (many sounders omit it) and
//! counted in `no_checksum`. Memory is bounded: one line of at most
//! [`MAX_LEN`] bytes, and the queue of what one `push` completed.

use std::collections::VecDeque;

/// The longest line taken, from the start byte to the checksum's last
/// digit. NMEA 0183 says 82 with CR LF; some receivers send longer GSV and
/// proprietary sentences.
pub const MAX_LEN: usize = 120;

/// What the reader and the assemblers refused or noted, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Sentences framed and checked (with or without a checksum).
    pub sentences: u64,
    pub bad_checksum: u64,
    pub too_long: u64,
    /// Bytes outside any sentence, and every byte of a sentence holding a
    /// byte that is not printable ASCII. CR and LF between lines are not
    /// counted.
    pub garbage_bytes: u64,
    /// Sentences cut by a new start byte.
    pub partial: u64,
    /// Sentences no assembler reads (GSV, GLL, proprietary ones...), and
    /// lines whose address is not talker + type.
    pub unknown_type: u64,
    /// Sentences of a known type whose fields do not parse.
    pub bad_fields: u64,
    /// Sentences taken without a checksum.
    pub no_checksum: u64,
}

/// One framed sentence: its address and the fields after it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Sentence {
    start: u8,
    talker: [u8; 2],
    kind: [u8; 3],
    /// Everything after the address's comma, without the checksum.
    body: String,
    has_fields: bool,
    checksum: Option<u8>,
}

impl Sentence {
    /// `$`, or `!` for the encapsulation sentences.
    pub fn start(&self) -> char {
        self.start as char
    }

    /// The talker id: `GP`, `GN`, `SD`, `II`..., any two uppercase letters.
    pub fn talker(&self) -> &str {
        std::str::from_utf8(&self.talker).unwrap_or("")
    }

    /// The sentence type: `GGA`, `RMC`, `DBT`...
    pub fn kind(&self) -> &str {
        std::str::from_utf8(&self.kind).unwrap_or("")
    }

    /// The checksum the sentence carried (already verified), if any.
    pub fn checksum(&self) -> Option<u8> {
        self.checksum
    }

    /// The fields after the address, empty ones included.
    pub fn fields(&self) -> Vec<&str> {
        if self.has_fields {
            self.body.split(',').collect()
        } else {
            Vec::new()
        }
    }

    /// Reads one line (start byte to checksum, no line ending), as the
    /// reader does, without counting.
    pub fn parse(line: &[u8]) -> Result<Sentence, Refused> {
        let (&start, rest) = line.split_first().ok_or(Refused::Garbage)?;
        if start != b'$' && start != b'!' {
            return Err(Refused::Garbage);
        }
        if line.len() > MAX_LEN {
            return Err(Refused::TooLong);
        }
        if !line.iter().all(|b| (0x20..=0x7e).contains(b)) {
            return Err(Refused::Garbage);
        }
        let (payload, checksum) = match rest.iter().position(|&b| b == b'*') {
            Some(i) => {
                let hex = &rest[i + 1..];
                let sum = match hex {
                    [h, l] => hex_digit(*h).zip(hex_digit(*l)).map(|(h, l)| h << 4 | l),
                    _ => None,
                };
                let sum = sum.ok_or(Refused::BadChecksum)?;
                let payload = &rest[..i];
                if payload.iter().fold(0u8, |a, b| a ^ b) != sum {
                    return Err(Refused::BadChecksum);
                }
                (payload, Some(sum))
            }
            None => (rest, None),
        };
        let (address, body, has_fields) = match payload.iter().position(|&b| b == b',') {
            Some(i) => (&payload[..i], &payload[i + 1..], true),
            None => (payload, &payload[payload.len()..], false),
        };
        let ok = address.len() == 5
            && address[..2].iter().all(u8::is_ascii_uppercase)
            && address[2..]
                .iter()
                .all(|b| b.is_ascii_uppercase() || b.is_ascii_digit());
        if !ok {
            return Err(Refused::Address);
        }
        Ok(Sentence {
            start,
            talker: [address[0], address[1]],
            kind: [address[2], address[3], address[4]],
            // Printable ASCII, checked above.
            body: String::from_utf8_lossy(body).into_owned(),
            has_fields,
            checksum,
        })
    }
}

/// Why [`Sentence::parse`] refused a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refused {
    Garbage,
    TooLong,
    BadChecksum,
    Address,
}

fn hex_digit(b: u8) -> Option<u8> {
    (b as char).to_digit(16).map(|d| d as u8)
}

/// The XOR checksum of `payload` (the bytes between the start byte and
/// `*`), as two uppercase hex digits.
pub fn checksum_hex(payload: &str) -> String {
    format!("{:02X}", payload.bytes().fold(0u8, |a, b| a ^ b))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    /// Between sentences: bytes other than CR/LF are garbage.
    Idle,
    /// Inside a sentence (the line buffer holds it).
    Line,
    /// The rest of a line already counted (too long or garbage).
    Skip,
}

/// The sans-IO framer: bytes in any chunking, sentences out.
#[derive(Debug, Clone)]
pub struct NmeaReader {
    state: State,
    line: Vec<u8>,
    out: VecDeque<Sentence>,
    counts: Counts,
}

impl Default for NmeaReader {
    fn default() -> Self {
        Self::new()
    }
}

impl NmeaReader {
    pub fn new() -> Self {
        Self {
            state: State::Idle,
            line: Vec::with_capacity(MAX_LEN + 1),
            out: VecDeque::new(),
            counts: Counts::default(),
        }
    }

    /// Takes bytes as they came off the port.
    pub fn push(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.byte(b);
        }
    }

    /// The next sentence the bytes pushed so far completed.
    pub fn next_sentence(&mut self) -> Option<Sentence> {
        self.out.pop_front()
    }

    /// The framing counts (`unknown_type` for bad addresses only: the
    /// sentence types are the assemblers' business).
    pub fn counts(&self) -> Counts {
        self.counts
    }

    /// Bytes of the sentence under way (not yet ended by CR or LF).
    pub fn buffered(&self) -> usize {
        self.line.len()
    }

    fn byte(&mut self, b: u8) {
        let end = b == b'\r' || b == b'\n';
        let start = b == b'$' || b == b'!';
        match self.state {
            State::Idle => {
                if start {
                    self.begin(b);
                } else if !end {
                    self.counts.garbage_bytes += 1;
                }
            }
            State::Skip => {
                if start {
                    self.begin(b);
                } else if end {
                    self.state = State::Idle;
                }
            }
            State::Line => {
                if start {
                    self.counts.partial += 1;
                    self.begin(b);
                } else if end {
                    self.finish();
                } else if !(0x20..=0x7e).contains(&b) {
                    self.counts.garbage_bytes += self.line.len() as u64 + 1;
                    self.line.clear();
                    self.state = State::Skip;
                } else if self.line.len() >= MAX_LEN {
                    self.counts.too_long += 1;
                    self.line.clear();
                    self.state = State::Skip;
                } else {
                    self.line.push(b);
                }
            }
        }
    }

    fn begin(&mut self, b: u8) {
        self.line.clear();
        self.line.push(b);
        self.state = State::Line;
    }

    fn finish(&mut self) {
        self.state = State::Idle;
        let r = Sentence::parse(&self.line);
        let c = &mut self.counts;
        match r {
            Ok(s) => {
                c.sentences += 1;
                if s.checksum.is_none() {
                    c.no_checksum += 1;
                }
                self.out.push_back(s);
            }
            Err(Refused::BadChecksum) => c.bad_checksum += 1,
            Err(Refused::TooLong) => c.too_long += 1,
            Err(Refused::Address) => c.unknown_type += 1,
            Err(Refused::Garbage) => c.garbage_bytes += self.line.len() as u64,
        }
        self.line.clear();
    }
}

/// A field that does not parse.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BadField;

/// The fields of one sentence, read by index: a missing trailing field
/// reads as an empty one.
pub(crate) struct Fields<'a>(pub Vec<&'a str>);

impl<'a> Fields<'a> {
    pub fn get(&self, i: usize) -> &'a str {
        self.0.get(i).copied().unwrap_or("")
    }

    /// A decimal number (`-12.5`, `003`): empty is `None`; exponents,
    /// `inf`, `nan` and anything else are refused.
    pub fn num(&self, i: usize) -> Result<Option<f64>, BadField> {
        number(self.get(i))
    }

    /// One character (`A`, `N`...), empty is `None`.
    pub fn char(&self, i: usize) -> Result<Option<char>, BadField> {
        let f = self.get(i);
        let mut c = f.chars();
        match (c.next(), c.next()) {
            (None, _) => Ok(None),
            (Some(ch), None) => Ok(Some(ch)),
            _ => Err(BadField),
        }
    }

    /// A latitude (`i`: `ddmm.mmmm`, `i + 1`: `N`/`S`) or longitude
    /// (`dddmm.mmmm`, `E`/`W`), in degrees; either field empty is `None`.
    pub fn angle(&self, i: usize, lon: bool) -> Result<Option<f64>, BadField> {
        let (v, h) = (self.get(i), self.get(i + 1));
        if v.is_empty() || h.is_empty() {
            return Ok(None);
        }
        let deg_digits = if lon { 3 } else { 2 };
        let dot = v.find('.').unwrap_or(v.len());
        if dot != deg_digits + 2 {
            return Err(BadField);
        }
        let deg = number(&v[..deg_digits])?.ok_or(BadField)?;
        let min = number(&v[deg_digits..])?.ok_or(BadField)?;
        if min >= 60.0 {
            return Err(BadField);
        }
        let a = deg + min / 60.0;
        let (pos, neg, max) = if lon {
            ("E", "W", 180.0)
        } else {
            ("N", "S", 90.0)
        };
        if a > max {
            return Err(BadField);
        }
        match h {
            _ if h == pos => Ok(Some(a)),
            _ if h == neg => Ok(Some(-a)),
            _ => Err(BadField),
        }
    }

    /// A UTC time of day `hhmmss[.s...]`, in microseconds; empty is `None`.
    pub fn time(&self, i: usize) -> Result<Option<u64>, BadField> {
        let f = self.get(i);
        if f.is_empty() {
            return Ok(None);
        }
        let dot = f.find('.').unwrap_or(f.len());
        if dot != 6 || !f[..6].bytes().all(|b| b.is_ascii_digit()) {
            return Err(BadField);
        }
        let h: u64 = f[0..2].parse().map_err(|_| BadField)?;
        let m: u64 = f[2..4].parse().map_err(|_| BadField)?;
        let s = number(&f[4..])?.ok_or(BadField)?;
        // 60 for a leap second.
        if h > 23 || m > 59 || s >= 61.0 {
            return Err(BadField);
        }
        Ok(Some(
            (h * 3600 + m * 60) * 1_000_000 + (s * 1e6).round() as u64,
        ))
    }

    /// A date `ddmmyy`; empty is `None`. Two-digit years 80-99 are 19xx.
    pub fn date(&self, i: usize) -> Result<Option<super::gps::Date>, BadField> {
        let f = self.get(i);
        if f.is_empty() {
            return Ok(None);
        }
        if f.len() != 6 || !f.bytes().all(|b| b.is_ascii_digit()) {
            return Err(BadField);
        }
        let day: u8 = f[0..2].parse().map_err(|_| BadField)?;
        let month: u8 = f[2..4].parse().map_err(|_| BadField)?;
        let yy: u16 = f[4..6].parse().map_err(|_| BadField)?;
        let year = if yy >= 80 { 1900 + yy } else { 2000 + yy };
        let date = super::gps::Date { year, month, day };
        if !date.is_valid() {
            return Err(BadField);
        }
        Ok(Some(date))
    }
}

fn number(f: &str) -> Result<Option<f64>, BadField> {
    if f.is_empty() {
        return Ok(None);
    }
    let digits = f.strip_prefix(['-', '+']).unwrap_or(f);
    let mut dots = 0;
    let mut any = false;
    for b in digits.bytes() {
        match b {
            b'.' => dots += 1,
            b'0'..=b'9' => any = true,
            _ => return Err(BadField),
        }
    }
    if !any || dots > 1 {
        return Err(BadField);
    }
    f.parse().map(Some).map_err(|_| BadField)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(payload: &str) -> String {
        format!("${payload}*{}\r\n", checksum_hex(payload))
    }

    fn read(bytes: &[u8]) -> (Vec<Sentence>, Counts) {
        let mut r = NmeaReader::new();
        r.push(bytes);
        let v = std::iter::from_fn(|| r.next_sentence()).collect();
        (v, r.counts())
    }

    #[test]
    fn the_standard_example_checks() {
        // The checksum of NMEA's own GGA example.
        let s = "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n";
        let (v, c) = read(s.as_bytes());
        assert_eq!(v.len(), 1);
        assert_eq!((v[0].talker(), v[0].kind()), ("GP", "GGA"));
        assert_eq!(v[0].checksum(), Some(0x47));
        assert_eq!(v[0].fields().len(), 14);
        assert_eq!(v[0].fields()[1], "4807.038");
        assert_eq!(c.sentences, 1);
        assert_eq!(
            c,
            Counts {
                sentences: 1,
                ..Counts::default()
            }
        );
        // The empty no-fix GGA of many receivers.
        let (v, _) = read(b"$GPGGA,,,,,,0,00,99.99,,,,,,*48\n");
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].fields()[5], "0");
    }

    #[test]
    fn wrong_or_malformed_checksums_are_refused() {
        let good = line("SDDBT,12.1,f,3.7,M,2.0,F");
        let bad = good.replace("3.7", "3.8");
        let lower = good.to_lowercase().replace("sddbt", "SDDBT");
        let (v, c) = read(format!("{bad}{good}$SDDBT,1,f*1\r\n$SDDBT,1*XY\r\n{lower}").as_bytes());
        assert_eq!(v.len(), 2, "lowercase hex digits are taken");
        assert_eq!(c.bad_checksum, 3);
        assert_eq!(c.sentences, 2);
    }

    #[test]
    fn no_checksum_is_taken_and_counted() {
        let (v, c) = read(b"$IIDBT,10.0,f,3.05,M,1.67,F\r\n");
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].checksum(), None);
        assert_eq!(c.no_checksum, 1);
    }

    #[test]
    fn line_endings_cr_lf_and_bare_ones() {
        let p = "GPVTG,,T,,M,0.1,N,0.2,K,A";
        let s = format!("${p}*{0}\n${p}*{0}\r${p}*{0}\r\n\r\n", checksum_hex(p));
        let (v, c) = read(s.as_bytes());
        assert_eq!(v.len(), 3);
        assert_eq!(c.garbage_bytes, 0);
    }

    #[test]
    fn a_start_inside_a_sentence_restarts() {
        let good = line("GPGGA,,,,,,0,00,99.99,,,,,,");
        let s = format!("$GPRMC,1234{good}");
        let (v, c) = read(s.as_bytes());
        assert_eq!(v.len(), 1);
        assert_eq!(c.partial, 1);
    }

    #[test]
    fn long_lines_are_refused_and_the_next_is_read() {
        let long = format!("$GPGSV,{}\r\n", "1".repeat(200));
        let good = line("GPGGA,,,,,,0,00,99.99,,,,,,");
        let (v, c) = read(format!("{long}{good}").as_bytes());
        assert_eq!(v.len(), 1);
        assert_eq!(c.too_long, 1);
        assert_eq!(c.garbage_bytes, 0);
        // Exactly MAX_LEN is taken.
        let payload = format!("GPTXT,{}", "A".repeat(MAX_LEN - 10));
        let l = line(&payload);
        assert_eq!(l.len(), MAX_LEN + 2);
        assert_eq!(read(l.as_bytes()).0.len(), 1);
    }

    #[test]
    fn control_and_high_bytes_make_garbage() {
        let good = line("SDDPT,3.4,0.5");
        let (v, c) = read(format!("$SDDPT,3\u{1}.4,0.5*00\r\n\u{ff}xx{good}").as_bytes());
        assert_eq!(v.len(), 1);
        // "$SDDPT,3" + the control byte, then the two bytes of U+00FF and "xx".
        assert_eq!(c.garbage_bytes, 9 + 2 + 2);
    }

    #[test]
    fn addresses_must_be_talker_and_type() {
        let (v, c) = read(format!("{}{}", line("PUBX,00,1"), line("GPgga,1")).as_bytes());
        assert!(v.is_empty());
        assert_eq!(c.unknown_type, 2);
        // Any two uppercase letters are a talker; proprietary Garmin reads
        // as talker PG (the assemblers do not know its type).
        let (v, _) = read(line("PGRME,15.0,M,45.0,M,25.0,M").as_bytes());
        assert_eq!((v[0].talker(), v[0].kind()), ("PG", "RME"));
        let p = "AIVDM,1,1,,A,13aEOK?P00PD2wVMdLDRhgvL289?,0";
        let (v, _) = read(format!("!{p}*{}\r\n", checksum_hex(p)).as_bytes());
        assert_eq!((v[0].start(), v[0].kind()), ('!', "VDM"));
    }

    #[test]
    fn field_readers() {
        let f = Fields(vec![
            "4807.038",
            "N",
            "01131.000",
            "W",
            "",
            "x",
            "123519.50",
        ]);
        let lat = f.angle(0, false).unwrap().unwrap();
        assert!((lat - (48.0 + 7.038 / 60.0)).abs() < 1e-12);
        assert!(f.angle(2, true).unwrap().unwrap() < 0.0);
        assert_eq!(f.angle(4, false), Ok(None));
        assert_eq!(f.angle(5, false), Err(BadField));
        assert_eq!(f.num(4), Ok(None));
        assert_eq!(f.num(5), Err(BadField));
        assert_eq!(f.num(40), Ok(None));
        assert_eq!(f.time(6), Ok(Some(45_319_500_000)));
        for bad in ["1e5", "inf", "NaN", "-", ".", "1.2.3", "0x1"] {
            assert_eq!(number(bad), Err(BadField), "{bad}");
        }
        assert_eq!(number("-0.5"), Ok(Some(-0.5)));
        let g = Fields(vec!["9100.000", "N", "250000", "010125", "310225", "123"]);
        assert_eq!(g.angle(0, false), Err(BadField));
        assert_eq!(g.time(2), Err(BadField));
        assert!(g.date(3).unwrap().is_some());
        assert_eq!(g.date(4), Err(BadField));
        assert_eq!(g.date(5), Err(BadField));
    }
}
