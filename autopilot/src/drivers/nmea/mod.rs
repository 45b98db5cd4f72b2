//! NMEA 0183 readers for a GNSS receiver and an echosounder.
//!
//! - [`sentence`]: framing and checksums ([`NmeaReader`]: bytes in any
//!   chunking, [`Sentence`]s out, every refusal counted in [`Counts`]).
//! - [`gps`]: GGA, RMC, VTG, GSA, GST into one [`GpsFix`](crate::sensors::GpsFix)
//!   per epoch with the receiver's UTC ([`GpsAssembler`], [`GpsReading`]).
//! - [`depth`]: DBT and DPT into [`DepthSample`](crate::sensors::DepthSample)s
//!   with DPT's transducer offset ([`DepthAssembler`], [`DepthReading`]).
//! - [`Nmea`]: the three together for one port: `push(now, bytes)`, then
//!   `poll()` for what the bytes completed.
//!
//! The talker is data: any two uppercase letters (GP, GN, GL, GA, GB, BD,
//! GQ, SD, II, YX...) are read, the sentence type decides who takes it.
//! Nothing here panics on any input or holds more than one line of bytes
//! plus what the caller has not polled.

pub mod depth;
pub mod gps;
pub mod sentence;

#[cfg(test)]
mod tests;

pub use depth::{DepthAssembler, DepthReading, DepthSource};
pub use gps::{Date, GpsAssembler, GpsReading, Utc};
pub use sentence::{Counts, NmeaReader, Sentence, MAX_LEN};

use crate::sensors::Measurement;

/// What an assembler made of a sentence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Handled {
    /// A type it reads, taken.
    Used,
    /// A type it does not read.
    NotMine,
    /// A type it reads whose fields do not parse; nothing of it is used.
    BadFields,
}

/// What one port's bytes gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NmeaOutput {
    Gps(GpsReading),
    Depth(DepthReading),
}

impl NmeaOutput {
    /// The sample for the autopilot.
    pub fn measurement(&self) -> Measurement {
        match self {
            NmeaOutput::Gps(g) => Measurement::Gps(g.fix),
            NmeaOutput::Depth(d) => Measurement::Depth(d.sample),
        }
    }
}

/// One port (a GNSS receiver, a sounder, or a multiplexer carrying both):
/// the reader and both assemblers, with one set of counts.
#[derive(Debug, Clone, Default)]
pub struct Nmea {
    reader: NmeaReader,
    pub gps: GpsAssembler,
    pub depth: DepthAssembler,
    unknown_type: u64,
    bad_fields: u64,
}

impl Nmea {
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes bytes that arrived at host time `now`; every sentence they
    /// complete goes to the assemblers.
    pub fn push(&mut self, now: f64, bytes: &[u8]) {
        self.reader.push(bytes);
        while let Some(s) = self.reader.next_sentence() {
            self.handle(now, &s);
        }
    }

    /// Takes one framed sentence that arrived at `now`.
    pub fn handle(&mut self, now: f64, s: &Sentence) -> Handled {
        let mut h = self.gps.handle(now, s);
        if h == Handled::NotMine {
            h = self.depth.handle(now, s);
        }
        match h {
            Handled::NotMine => self.unknown_type += 1,
            Handled::BadFields => self.bad_fields += 1,
            Handled::Used => {}
        }
        h
    }

    /// The next fix or sounding, fixes first.
    pub fn poll(&mut self) -> Option<NmeaOutput> {
        self.gps
            .poll()
            .map(NmeaOutput::Gps)
            .or_else(|| self.depth.poll().map(NmeaOutput::Depth))
    }

    /// Emits the GNSS epoch under way (after the receiver went quiet).
    pub fn flush(&mut self) {
        self.gps.flush();
    }

    /// Every count: the reader's framing and the assemblers' refusals.
    pub fn counts(&self) -> Counts {
        let mut c = self.reader.counts();
        c.unknown_type += self.unknown_type;
        c.bad_fields += self.bad_fields;
        c
    }

    /// Bytes of the line under way.
    pub fn buffered(&self) -> usize {
        self.reader.buffered()
    }
}
