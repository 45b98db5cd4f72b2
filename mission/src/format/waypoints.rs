//! `QGC WPL 110` waypoint files, as MAVProxy (`wp save`), Mission Planner
//! and QGroundControl write them.
//!
//! A header line `QGC WPL 110`, then one line per item with twelve fields
//! separated by tabs: `seq current frame command p1 p2 p3 p4 x y z
//! autocontinue`, where x/y are degrees in global frames. Line 0 is the home
//! position. Every field of a mission item is stored, so a round trip keeps
//! items bit for bit (NaN is written `nan`; numbers in their shortest form
//! that reads back exactly).

use std::fmt::Write as _;

use super::{xy_from_f64, xy_to_f64, FormatError, PlanFile};
use crate::item::{MissionItem, MissionPlan, MissionType};

const HEADER: &str = "QGC WPL 110";

/// Parse a `QGC WPL 110` file.
pub fn from_str(text: &str) -> Result<PlanFile, FormatError> {
    let mut lines = text.lines().enumerate();
    let header = lines
        .by_ref()
        .find(|(_, l)| !l.trim().is_empty())
        .map(|(_, l)| l.trim());
    if header != Some(HEADER) {
        return Err(FormatError::Line {
            line: 1,
            message: format!("expected the header \"{HEADER}\", found {header:?}"),
        });
    }
    let mut items = Vec::new();
    for (n, line) in lines {
        let line_no = n + 1;
        let err = |message: String| FormatError::Line {
            line: line_no,
            message,
        };
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() != 12 {
            return Err(err(format!("expected 12 fields, found {}", f.len())));
        }
        let int = |k: usize, name: &str, max: u64| -> Result<u64, FormatError> {
            f[k].parse::<u64>()
                .ok()
                .filter(|&v| v <= max)
                .ok_or_else(|| {
                    err(format!(
                        "{name} \"{}\" is not a whole number 0..={max}",
                        f[k]
                    ))
                })
        };
        let float = |k: usize, name: &str| -> Result<f64, FormatError> {
            f[k].parse::<f64>()
                .map_err(|_| err(format!("{name} \"{}\" is not a number", f[k])))
        };
        let seq = int(0, "seq", u16::MAX as u64)? as u16;
        if seq as usize != items.len() {
            return Err(err(format!(
                "seq {seq} out of order, expected {}",
                items.len()
            )));
        }
        let frame_no = int(2, "frame", u8::MAX as u64)? as u8;
        let xy = |k: usize, name: &str| -> Result<i32, FormatError> {
            xy_from_f64(float(k, name)?, frame_no, name).map_err(err)
        };
        items.push(MissionItem {
            seq,
            current: int(1, "current", u8::MAX as u64)? as u8,
            frame: frame_no,
            command: int(3, "command", u16::MAX as u64)? as u16,
            param1: float(4, "param1")? as f32,
            param2: float(5, "param2")? as f32,
            param3: float(6, "param3")? as f32,
            param4: float(7, "param4")? as f32,
            x: xy(8, "latitude")?,
            y: xy(9, "longitude")?,
            z: float(10, "altitude")? as f32,
            autocontinue: int(11, "autocontinue", 1)? as u8,
            mission_type: MissionType::Mission,
        });
    }
    Ok(PlanFile {
        mission: MissionPlan::new(items),
        ..PlanFile::default()
    })
}

fn num(v: f32) -> String {
    if v.is_nan() {
        "nan".to_string()
    } else {
        format!("{v}")
    }
}

/// Render a `QGC WPL 110` file of the mission. The format holds mission
/// items only: fence, rally and area are not written (callers that convert
/// say so to the user).
pub fn to_string(p: &PlanFile) -> Result<String, FormatError> {
    let mut s = String::from(HEADER);
    s.push('\n');
    for it in &p.mission.items {
        let _ = writeln!(
            s,
            "{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}",
            it.seq,
            it.current,
            it.frame,
            it.command,
            num(it.param1),
            num(it.param2),
            num(it.param3),
            num(it.param4),
            xy_to_f64(it.x, it.frame),
            xy_to_f64(it.y, it.frame),
            num(it.z),
            it.autocontinue
        );
    }
    Ok(s)
}
