//! Telemetry logs (`.tlog`), the format QGC, MAVProxy and pymavlink write
//! and read: each record is an 8-byte big-endian timestamp in microseconds
//! since the Unix epoch, then one raw MAVLink frame. There is no file header,
//! so a log cut short by a crash is still readable up to its last record.

use std::fs::File;
use std::io::{self, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use crate::frame::{FrameDecoder, RawFrame, UnknownIds};

/// The path of a new log `DIR/STEM-NNNN.tlog`, NNNN one past the highest
/// number already there: one file per start, so that a restart never
/// truncates the log of the run before it (the one that crashed).
pub fn next_path(dir: &Path, stem: &str) -> PathBuf {
    next_numbered(dir, stem, ".tlog")
}

/// [`next_path`] for a log of another kind: `DIR/STEM-NNNN{suffix}`
/// (e.g. `.soundings.csv`).
pub fn next_numbered(dir: &Path, stem: &str, suffix: &str) -> PathBuf {
    let prefix = format!("{stem}-");
    let last = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.strip_prefix(&prefix)?
                .strip_suffix(suffix)?
                .parse::<u32>()
                .ok()
        })
        .max()
        .unwrap_or(0);
    dir.join(format!("{stem}-{:04}{suffix}", last + 1))
}

/// Appends records to a tlog file, buffered, up to a size cap.
#[derive(Debug)]
pub struct TlogWriter {
    out: BufWriter<File>,
    records: u64,
    bytes: u64,
    max_bytes: u64,
}

/// What [`TlogWriter::write`] did with a record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Written {
    Yes,
    /// The file reached its cap with this record: nothing more is written
    /// (say so once).
    CapReached,
    /// The cap was reached before.
    Full,
}

impl TlogWriter {
    /// Creates the file (a new one: an existing file is an error, never
    /// truncated); its parent directory must exist. At most `max_bytes` are
    /// written.
    pub fn create(path: &Path, max_bytes: u64) -> io::Result<Self> {
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)?;
        Ok(Self {
            out: BufWriter::with_capacity(64 * 1024, file),
            records: 0,
            bytes: 0,
            max_bytes,
        })
    }

    /// Writes one record, unless the cap is reached.
    pub fn write(&mut self, time_unix_us: u64, frame: &RawFrame) -> io::Result<Written> {
        let len = 8 + frame.bytes().len() as u64;
        if self.bytes + len > self.max_bytes {
            let first = self.bytes < self.max_bytes;
            self.bytes = self.max_bytes;
            return Ok(if first {
                Written::CapReached
            } else {
                Written::Full
            });
        }
        self.out.write_all(&time_unix_us.to_be_bytes())?;
        self.out.write_all(frame.bytes())?;
        self.records += 1;
        self.bytes += len;
        Ok(Written::Yes)
    }

    /// Records written so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Pushes buffered records to the operating system.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

impl Drop for TlogWriter {
    fn drop(&mut self) {
        // Nothing sensible to do with an error while dropping; `flush` is
        // the place to see one.
        let _ = self.out.flush();
    }
}

/// One record read back.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlogRecord {
    pub time_unix_us: u64,
    pub frame: RawFrame,
}

/// Reads a whole tlog, frames of unknown message ids included (a router's
/// log holds them). Reading stops at the first record that is not a frame
/// (a log cut short by a crash): the second value counts it.
pub fn read_tlog(path: &Path) -> io::Result<(Vec<TlogRecord>, usize)> {
    let mut bytes = Vec::new();
    File::open(path)?.read_to_end(&mut bytes)?;
    let mut records = Vec::new();
    let mut bad = 0;
    let mut at = 0;
    while at + 8 < bytes.len() {
        let time_unix_us = u64::from_be_bytes(bytes[at..at + 8].try_into().expect("8 bytes"));
        let mut decoder = FrameDecoder::with_unknown_ids(UnknownIds::Forward);
        // At most one frame follows; give the decoder the longest possible.
        let end = (at + 8 + super::frame::MAX_FRAME_LEN).min(bytes.len());
        decoder.push(&bytes[at + 8..end]);
        decoder.finish();
        match decoder.next_frame() {
            Some(Ok(f)) if decoder.skipped_bytes() == 0 => {
                at += 8 + f.bytes().len();
                records.push(TlogRecord {
                    time_unix_us,
                    frame: f,
                });
            }
            _ => {
                // Lost sync: stop, the rest cannot be trusted.
                bad += 1;
                break;
            }
        }
    }
    Ok((records, bad))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dialect::{MavMessage, SYSTEM_TIME_DATA};
    use crate::Addr;

    #[test]
    fn records_round_trip_with_big_endian_timestamps() {
        let dir = std::env::temp_dir().join(format!("tlog-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.tlog");
        let s = Addr::new(1, 1);
        let frames: Vec<RawFrame> = (0..5u8)
            .map(|i| {
                RawFrame::encode(
                    s,
                    i,
                    &MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
                        time_unix_usec: u64::from(i),
                        time_boot_ms: u32::from(i) * 10,
                    }),
                )
            })
            .collect();
        {
            let mut w = TlogWriter::create(&path, u64::MAX).unwrap();
            for (i, f) in frames.iter().enumerate() {
                assert_eq!(
                    w.write(1_700_000_000_000_000 + i as u64, f).unwrap(),
                    Written::Yes
                );
            }
            assert_eq!(w.records(), 5);
        }
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], &1_700_000_000_000_000u64.to_be_bytes());
        assert_eq!(bytes[8], 0xFD);
        let (records, bad) = read_tlog(&path).unwrap();
        assert_eq!(bad, 0);
        assert_eq!(records.len(), 5);
        for (i, r) in records.iter().enumerate() {
            assert_eq!(r.time_unix_us, 1_700_000_000_000_000 + i as u64);
            assert_eq!(r.frame, frames[i]);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn each_start_gets_a_new_file_and_a_file_stops_at_its_cap() {
        let dir = std::env::temp_dir().join(format!("tlog-next-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let first = next_path(&dir, "sys001");
        assert_eq!(first, dir.join("sys001-0001.tlog"));
        let frame = RawFrame::encode(
            Addr::new(1, 1),
            0,
            &MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA::default()),
        );
        let per = 8 + frame.bytes().len() as u64;
        {
            let mut w = TlogWriter::create(&first, 2 * per + 1).unwrap();
            assert_eq!(w.write(1, &frame).unwrap(), Written::Yes);
            assert_eq!(w.write(2, &frame).unwrap(), Written::Yes);
            assert_eq!(w.write(3, &frame).unwrap(), Written::CapReached);
            assert_eq!(w.write(4, &frame).unwrap(), Written::Full);
        }
        assert_eq!(std::fs::metadata(&first).unwrap().len(), 2 * per);
        assert!(TlogWriter::create(&first, 100).is_err(), "never truncated");
        std::fs::write(dir.join("sys001-0009.tlog"), b"").unwrap();
        std::fs::write(dir.join("sys002-0042.tlog"), b"").unwrap();
        assert_eq!(next_path(&dir, "sys001"), dir.join("sys001-0010.tlog"));
        assert_eq!(next_path(&dir, "sys003"), dir.join("sys003-0001.tlog"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
