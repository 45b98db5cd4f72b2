//! Soundings: one echosounder reading each, with the boat's time, its
//! estimated position and attitude at the ping, and its quality, as a
//! hydrographer reads them (a CSV file per boat) and as they travel
//! (MAVLink's WATER_DEPTH, one message per ping).
//!
//! A boat sends WATER_DEPTH once per ping; its host writes each one it
//! sends as a line of the sounding log ([`SoundingWriter`]), so the log and
//! the boat's `.tlog` hold the same values bit for bit and the survey
//! report (`mission report`) is the same from either.
//!
//! The range is logged as measured, along the transducer's axis; the depth
//! below the surface is reduced from it with the attitude and the
//! transducer's draft ([`Sounding::depth_m`]), as survey software does.
//!
//! The file:
//!
//! ```text
//! sysid,time_boot_ms,lat_deg,lon_deg,range_m,roll_rad,pitch_rad,yaw_rad,healthy
//! 1,120400,57.0538123,9.9571234,5.8713,0.0123,-0.004,1.5701,1
//! ```
//!
//! Latitude and longitude have seven decimals (WATER_DEPTH's 1e-7 degree);
//! the other numbers are f32 written in their shortest exact form. `healthy`
//! is 1 for an echo from the bottom at a position the navigation trusts.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use fleet_link::dialect::WATER_DEPTH_DATA;

/// The header line of a sounding log.
pub const HEADER: &str =
    "sysid,time_boot_ms,lat_deg,lon_deg,range_m,roll_rad,pitch_rad,yaw_rad,healthy";

/// One echosounder reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sounding {
    /// The boat (its MAVLink system id).
    pub system_id: u8,
    /// The boat's time of the message, ms since its boot.
    pub time_boot_ms: u32,
    /// Estimated position at the ping, 1e-7 degree.
    pub lat_e7: i32,
    pub lon_e7: i32,
    /// Range from the transducer to the bottom along its axis, m, as
    /// measured (no attitude or draft correction); 0 without an echo.
    pub range_m: f32,
    /// Estimated attitude at the ping, rad.
    pub roll_rad: f32,
    pub pitch_rad: f32,
    pub yaw_rad: f32,
    /// An echo from the bottom at a trusted position.
    pub healthy: bool,
}

impl Sounding {
    /// The sounding a boat's WATER_DEPTH carries.
    pub fn from_water_depth(system_id: u8, m: &WATER_DEPTH_DATA) -> Self {
        Self {
            system_id,
            time_boot_ms: m.time_boot_ms,
            lat_e7: m.lat,
            lon_e7: m.lng,
            range_m: m.distance,
            roll_rad: m.roll,
            pitch_rad: m.pitch,
            yaw_rad: m.yaw,
            healthy: m.healthy != 0,
        }
    }

    pub fn lat_deg(&self) -> f64 {
        f64::from(self.lat_e7) * 1e-7
    }

    pub fn lon_deg(&self) -> f64 {
        f64::from(self.lon_e7) * 1e-7
    }

    /// Depth of the bottom below the surface, m: the range turned vertical
    /// by the attitude (a transducer looking down the hull's axis), plus
    /// the transducer's depth below the waterline.
    pub fn depth_m(&self, draft_m: f64) -> f64 {
        let tilt = f64::from(self.roll_rad).cos() * f64::from(self.pitch_rad).cos();
        f64::from(self.range_m) * tilt + draft_m
    }

    /// The sounding as one line of the log (no newline).
    pub fn to_line(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},{},{}",
            self.system_id,
            self.time_boot_ms,
            e7_text(self.lat_e7),
            e7_text(self.lon_e7),
            self.range_m,
            self.roll_rad,
            self.pitch_rad,
            self.yaw_rad,
            u8::from(self.healthy)
        )
    }

    /// Reads one line of the log.
    pub fn parse_line(line: &str) -> Result<Self, String> {
        let f: Vec<&str> = line.trim_end_matches('\r').split(',').collect();
        if f.len() != 9 {
            return Err(format!("{} fields, 9 expected", f.len()));
        }
        let real = |k: usize, name: &str| -> Result<f32, String> {
            f[k].trim()
                .parse::<f32>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("{name}: not a finite number: `{}`", f[k]))
        };
        let system_id = f[0]
            .trim()
            .parse::<u8>()
            .map_err(|_| format!("sysid: not 0..255: `{}`", f[0]))?;
        let time_boot_ms = f[1]
            .trim()
            .parse::<u32>()
            .map_err(|_| format!("time_boot_ms: not a whole number of ms: `{}`", f[1]))?;
        let lat_e7 = parse_e7(f[2], 90).map_err(|e| format!("lat_deg: {e}"))?;
        let lon_e7 = parse_e7(f[3], 180).map_err(|e| format!("lon_deg: {e}"))?;
        let healthy = match f[8].trim() {
            "1" => true,
            "0" => false,
            other => return Err(format!("healthy: 0 or 1, got `{other}`")),
        };
        Ok(Self {
            system_id,
            time_boot_ms,
            lat_e7,
            lon_e7,
            range_m: real(4, "range_m")?,
            roll_rad: real(5, "roll_rad")?,
            pitch_rad: real(6, "pitch_rad")?,
            yaw_rad: real(7, "yaw_rad")?,
            healthy,
        })
    }
}

/// 1e-7 degree as text with seven decimals, exactly.
fn e7_text(v: i32) -> String {
    let sign = if v < 0 { "-" } else { "" };
    let a = i64::from(v).abs();
    format!("{sign}{}.{:07}", a / 10_000_000, a % 10_000_000)
}

/// Degrees with up to seven decimals to 1e-7 degree, exactly (no float on
/// the way).
fn parse_e7(text: &str, limit: i64) -> Result<i32, String> {
    let t = text.trim();
    let bad = || format!("not degrees with at most 7 decimals: `{text}`");
    let (neg, t) = match t.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, t),
    };
    let (int, frac) = t.split_once('.').unwrap_or((t, ""));
    if int.is_empty()
        || frac.len() > 7
        || !int.bytes().all(|b| b.is_ascii_digit())
        || !frac.bytes().all(|b| b.is_ascii_digit())
        || int.len() > 3
    {
        return Err(bad());
    }
    let whole: i64 = int.parse().map_err(|_| bad())?;
    let mut f: i64 = if frac.is_empty() {
        0
    } else {
        frac.parse().map_err(|_| bad())?
    };
    for _ in frac.len()..7 {
        f *= 10;
    }
    let v = whole * 10_000_000 + f;
    if v > limit * 10_000_000 {
        return Err(format!("beyond ±{limit} degrees: `{text}`"));
    }
    Ok(if neg { -v } else { v } as i32)
}

/// A sounding log being written: the header, then one whole line per
/// sounding. Lines are buffered and reach the disk at [`SoundingWriter::flush`]
/// (and when dropped); a reader skips a last line a crash cut short.
pub struct SoundingWriter {
    path: PathBuf,
    out: BufWriter<File>,
    count: u64,
}

impl SoundingWriter {
    /// Creates (or truncates) the log at `path` and writes the header.
    pub fn create(path: &Path) -> io::Result<Self> {
        let mut out = BufWriter::new(File::create(path)?);
        writeln!(out, "{HEADER}")?;
        Ok(Self {
            path: path.to_path_buf(),
            out,
            count: 0,
        })
    }

    pub fn write(&mut self, s: &Sounding) -> io::Result<()> {
        writeln!(self.out, "{}", s.to_line())?;
        self.count += 1;
        Ok(())
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    /// Soundings written so far.
    pub fn count(&self) -> u64 {
        self.count
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// What reading a log gave.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SoundingLog {
    pub soundings: Vec<Sounding>,
    /// Lines that were not soundings: (line number, why), the first 20.
    pub bad_lines: Vec<(usize, String)>,
    /// Every line that was not a sounding.
    pub bad_count: usize,
}

/// Why a sounding log could not be read at all.
#[derive(Debug, thiserror::Error)]
pub enum SoundingLogError {
    #[error("{path}: {err}")]
    Io { path: String, err: io::Error },
    #[error("{path}: empty file (no header, no soundings)")]
    Empty { path: String },
    #[error("{path}: line 1 is not the sounding log header `{HEADER}`")]
    Header { path: String },
}

/// Reads a sounding log. Lines that are not soundings (a line cut short
/// by a crash, a corrupted one) are counted and skipped, never guessed at.
pub fn read_soundings(path: &Path) -> Result<SoundingLog, SoundingLogError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|err| SoundingLogError::Io {
        path: name.clone(),
        err,
    })?;
    parse_soundings(&text, &name)
}

/// [`read_soundings`] on text already read (`name` for the errors).
pub fn parse_soundings(text: &str, name: &str) -> Result<SoundingLog, SoundingLogError> {
    let mut lines = text.split('\n').enumerate();
    let Some((_, first)) = lines.next().filter(|(_, l)| !l.trim().is_empty()) else {
        return Err(SoundingLogError::Empty {
            path: name.to_string(),
        });
    };
    if first.trim_end_matches('\r').trim() != HEADER {
        return Err(SoundingLogError::Header {
            path: name.to_string(),
        });
    }
    let complete = text.ends_with('\n');
    let mut log = SoundingLog::default();
    let all: Vec<(usize, &str)> = lines.collect();
    let n = all.len();
    for (k, (i, line)) in all.into_iter().enumerate() {
        let last = k + 1 == n;
        if last && line.is_empty() {
            break;
        }
        let result = if last && !complete {
            Err("cut short (no end of line)".to_string())
        } else {
            Sounding::parse_line(line)
        };
        match result {
            Ok(s) => log.soundings.push(s),
            Err(why) => {
                log.bad_count += 1;
                if log.bad_lines.len() < 20 {
                    log.bad_lines.push((i + 1, why));
                }
            }
        }
    }
    Ok(log)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Sounding {
        Sounding {
            system_id: 3,
            time_boot_ms: 120_400,
            lat_e7: 570_538_123,
            lon_e7: -99_571_234,
            range_m: 5.871_3,
            roll_rad: 0.012_3,
            pitch_rad: -0.004,
            yaw_rad: 1.570_1,
            healthy: true,
        }
    }

    #[test]
    fn a_line_reads_back_bit_for_bit() {
        let s = sample();
        let line = s.to_line();
        assert_eq!(
            line,
            "3,120400,57.0538123,-9.9571234,5.8713,0.0123,-0.004,1.5701,1"
        );
        assert_eq!(Sounding::parse_line(&line).unwrap(), s);
        let awkward = Sounding {
            lat_e7: -1,
            lon_e7: 1_800_000_000,
            range_m: f32::MIN_POSITIVE / 3.0,
            roll_rad: -0.0,
            pitch_rad: 10.4,
            yaw_rad: f32::MAX,
            healthy: false,
            ..s
        };
        let back = Sounding::parse_line(&awkward.to_line()).unwrap();
        assert_eq!(back.lat_e7, -1);
        assert_eq!(back.range_m.to_bits(), awkward.range_m.to_bits());
        assert_eq!(back.roll_rad.to_bits(), (-0.0f32).to_bits());
        assert_eq!(back, awkward);
    }

    #[test]
    fn the_depth_is_reduced_by_attitude_and_draft() {
        let s = Sounding {
            range_m: 10.0,
            roll_rad: 0.0,
            pitch_rad: 0.0,
            ..sample()
        };
        assert!((s.depth_m(0.1) - 10.1).abs() < 1e-9);
        let tilted = Sounding { roll_rad: 0.2, ..s };
        assert!((tilted.depth_m(0.0) - 10.0 * 0.2f64.cos()).abs() < 1e-6);
    }

    #[test]
    fn bad_lines_are_counted_and_a_cut_last_line_is_skipped() {
        let good = sample().to_line();
        let text = format!(
            "{HEADER}\n{good}\n1,2,3\n{good}\nx,1,57.0,9.0,1,0,0,0,1\n1,5,91.0,9.0,1,0,0,0,1\n1,5,57.0,9.0,nan,0,0,0,1\n{good}"
        );
        let log = parse_soundings(&text, "t.csv").unwrap();
        assert_eq!(log.soundings.len(), 2);
        assert_eq!(log.bad_count, 5);
        let lines: Vec<usize> = log.bad_lines.iter().map(|(l, _)| *l).collect();
        assert_eq!(lines, vec![3, 5, 6, 7, 8]);
        assert!(
            log.bad_lines[4].1.contains("cut short"),
            "{:?}",
            log.bad_lines
        );
        assert!(log.bad_lines[2].1.contains("90"), "{:?}", log.bad_lines);
    }

    #[test]
    fn an_empty_file_or_a_foreign_header_is_an_error() {
        assert!(matches!(
            parse_soundings("", "e.csv"),
            Err(SoundingLogError::Empty { .. })
        ));
        assert!(matches!(
            parse_soundings("a,b,c\n1,2,3\n", "f.csv"),
            Err(SoundingLogError::Header { .. })
        ));
        let only_header = parse_soundings(&format!("{HEADER}\n"), "h.csv").unwrap();
        assert!(only_header.soundings.is_empty() && only_header.bad_count == 0);
    }

    #[test]
    fn the_writer_writes_what_the_reader_reads() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("soundings-sys003.csv");
        let mut w = SoundingWriter::create(&path).unwrap();
        let a = sample();
        let b = Sounding {
            time_boot_ms: 120_600,
            healthy: false,
            range_m: 0.0,
            ..a
        };
        w.write(&a).unwrap();
        w.write(&b).unwrap();
        w.flush().unwrap();
        assert_eq!(w.count(), 2);
        let log = read_soundings(&path).unwrap();
        assert_eq!(log.soundings, vec![a, b]);
    }

    #[test]
    fn water_depth_becomes_a_sounding() {
        let m = WATER_DEPTH_DATA {
            time_boot_ms: 7,
            lat: 570_000_001,
            lng: 99_000_002,
            distance: 4.5,
            roll: 0.1,
            pitch: 0.2,
            yaw: 0.3,
            healthy: 1,
            ..WATER_DEPTH_DATA::DEFAULT
        };
        let s = Sounding::from_water_depth(9, &m);
        assert_eq!(s.system_id, 9);
        assert_eq!(
            (s.lat_e7, s.lon_e7, s.range_m, s.healthy),
            (570_000_001, 99_000_002, 4.5, true)
        );
    }
}
