//! Echosounder sentences (DBT, DPT) into [`DepthSample`]s.
//!
//! - DBT (depth below transducer): feet `f`, metres `M`, fathoms `F`; the
//!   metres are taken, else the feet, else the fathoms.
//! - DPT: depth below the transducer (m), the transducer's offset (m:
//!   positive the distance from the transducer to the waterline, negative
//!   to the keel) and, from NMEA 3.0, the maximum range of the scale in
//!   use. The sample is the transducer-relative depth; the offset is
//!   beside it in [`DepthReading`], for whoever reduces the sounding.
//! - An empty depth field is a ping without bottom echo: `depth_m: None`.
//!
//! Many sounders (Garmin) send DPT and DBT for the same ping: once a DPT
//! has been read from a talker, that talker's DBT is ignored
//! (`Handled::Used`, no sample), so each ping gives one sample.

use std::collections::VecDeque;

use super::sentence::{BadField, Fields, Sentence};
use super::Handled;
use crate::sensors::DepthSample;

const FOOT_M: f64 = 0.3048;
const FATHOM_M: f64 = 1.8288;

/// Which sentence a sample came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DepthSource {
    Dbt,
    Dpt,
}

/// One sounding as the sounder reported it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthReading {
    /// `t` is the host time the sentence arrived.
    pub sample: DepthSample,
    /// DPT's transducer offset, m (positive: transducer to waterline,
    /// negative: transducer to keel).
    pub offset_m: Option<f64>,
    /// DPT's maximum range of the scale in use, m.
    pub max_range_m: Option<f64>,
    pub source: DepthSource,
    pub talker: [u8; 2],
}

/// DBT and DPT of any talker into [`DepthReading`]s.
#[derive(Debug, Clone, Default)]
pub struct DepthAssembler {
    /// The talkers that sent a DPT (at most 26 x 26).
    dpt_talkers: Vec<[u8; 2]>,
    out: VecDeque<DepthReading>,
}

impl DepthAssembler {
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes one sentence that arrived at host time `now`.
    pub fn handle(&mut self, now: f64, s: &Sentence) -> Handled {
        let f = Fields(s.fields());
        let r = match s.kind() {
            "DBT" => dbt(&f).map(|d| (d, None, None, DepthSource::Dbt)),
            "DPT" => dpt(&f).map(|(d, o, m)| (d, o, m, DepthSource::Dpt)),
            _ => return Handled::NotMine,
        };
        let Ok((depth_m, offset_m, max_range_m, source)) = r else {
            return Handled::BadFields;
        };
        let t = s.talker().as_bytes();
        let talker = [t[0], t[1]];
        let dpt_seen = self.dpt_talkers.contains(&talker);
        match source {
            DepthSource::Dpt if !dpt_seen => self.dpt_talkers.push(talker),
            DepthSource::Dbt if dpt_seen => return Handled::Used,
            _ => {}
        }
        self.out.push_back(DepthReading {
            sample: DepthSample { t: now, depth_m },
            offset_m,
            max_range_m,
            source,
            talker,
        });
        Handled::Used
    }

    /// The next sounding.
    pub fn poll(&mut self) -> Option<DepthReading> {
        self.out.pop_front()
    }
}

fn depth(v: Option<f64>) -> Result<Option<f64>, BadField> {
    match v {
        Some(d) if d < 0.0 => Err(BadField),
        v => Ok(v),
    }
}

fn dbt(f: &Fields) -> Result<Option<f64>, BadField> {
    let mut by_unit = [None; 3];
    for i in 0..3 {
        let v = depth(f.num(2 * i)?)?;
        let unit = f.char(2 * i + 1)?;
        let k = match unit {
            Some('f') => 0,
            Some('M') => 1,
            Some('F') => 2,
            None if v.is_none() => continue,
            _ => return Err(BadField),
        };
        if v.is_some() {
            by_unit[k] = v;
        }
    }
    Ok(by_unit[1]
        .or(by_unit[0].map(|ft| ft * FOOT_M))
        .or(by_unit[2].map(|fa| fa * FATHOM_M)))
}

type Dpt = (Option<f64>, Option<f64>, Option<f64>);

fn dpt(f: &Fields) -> Result<Dpt, BadField> {
    Ok((depth(f.num(0)?)?, f.num(1)?, depth(f.num(2)?)?))
}
