//! Sounding CSVs and MAVLink `.tlog`s read into what a report is made of.
//!
//! A `.csv` is a sounding log ([`crate::sounding`]). A `.tlog` is read
//! frame by frame: every WATER_DEPTH is a sounding of its sender's system
//! (from any component: a companion computer may carry the echosounder);
//! the boats are the systems with soundings, and of their autopilot
//! (component 1) only: GLOBAL_POSITION_INT gives the track and the distance
//! sailed; NAV_CONTROLLER_OUTPUT's `xtrack_error` the cross-track figures,
//! taken only while the last HEARTBEAT said AUTO (custom mode 10);
//! FLEET_FORMATION_STATUS the formation error (the length of
//! `error_x`, `error_y`); BATTERY_STATUS the energy (`energy_consumed` in
//! hJ, else `current_consumed` times the pack voltage; the last value per
//! battery, summed over batteries). FLEET_FORMATION_SLOT's `safety_radius`
//! is the fleet's. FENCE_STATUS's highest `breach_count` is the boat's
//! fence breaches (none heard: not known, as when no fence was enabled;
//! how far a boat was outside the area is not read from its own
//! estimate). The closest approach of two boats pairs their
//! GLOBAL_POSITION_INTs by `time_boot_ms` (the nearest within 0.25 s; the
//! boats of a fleet share one clock). Without GLOBAL_POSITION_INT a boat's
//! track is its soundings' positions.
//!
//! The same sounding seen twice (a boat's CSV and its tlog both given) is
//! kept once: soundings are unique by (system id, time_boot_ms).

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use fleet_link::dialect::MavMessage;
use fleet_link::tlog::read_tlog;

use super::{BoatFigures, FleetFigures};
use crate::geo::Geo;
use crate::sounding::{read_soundings, Sounding, SoundingLogError};

/// ArduPilot Rover's AUTO.
pub const ROVER_AUTO: u32 = 10;
/// Position reports of two boats further apart in time are not paired.
pub const PAIR_WINDOW_MS: u32 = 250;

/// Why the logs could not be read.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("{0}: no such file")]
    Missing(String),
    #[error("{0}: unknown kind of log (give .csv sounding logs or .tlog MAVLink logs)")]
    Extension(String),
    #[error("{0}: empty file")]
    Empty(String),
    #[error("{path}: {err}")]
    Io { path: String, err: std::io::Error },
    #[error(transparent)]
    Csv(#[from] SoundingLogError),
    #[error("{0}: no MAVLink frame could be read: not a tlog")]
    NotTlog(String),
    #[error("no soundings in LOGS: nothing to map ({0})")]
    NoSoundings(String),
}

/// What the logs hold: the soundings (unique, by boat and time), the
/// boats' figures, the fleet's, and warnings for the operator.
pub type Logs = (Vec<Sounding>, Vec<BoatFigures>, FleetFigures, Vec<String>);

/// Per system, what its tlog messages said.
#[derive(Debug, Default)]
struct Telemetry {
    /// (time_boot_ms, lat_e7, lon_e7)
    positions: Vec<(u32, i32, i32)>,
    xtrack: Vec<f64>,
    formation: Vec<f64>,
    /// Per battery id: the last energy, Wh.
    energy: BTreeMap<u8, f64>,
    auto: bool,
    /// The highest FENCE_STATUS `breach_count` heard.
    fence_breaches: Option<u16>,
}

/// Reads every log; see the module docs.
pub fn load_logs(paths: &[PathBuf]) -> Result<Logs, LogError> {
    let mut soundings = Vec::new();
    let mut warnings = Vec::new();
    let mut tele: BTreeMap<u8, Telemetry> = BTreeMap::new();
    let mut fleet = FleetFigures::default();
    let mut wall: Option<(u64, u64)> = None;
    for p in paths {
        let name = p.display().to_string();
        let meta = std::fs::metadata(p).map_err(|err| {
            if err.kind() == std::io::ErrorKind::NotFound {
                LogError::Missing(name.clone())
            } else {
                LogError::Io {
                    path: name.clone(),
                    err,
                }
            }
        })?;
        let ext = p
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        if !matches!(ext.as_deref(), Some("csv" | "tlog")) {
            return Err(LogError::Extension(name));
        }
        if meta.len() == 0 {
            return Err(LogError::Empty(name));
        }
        if ext.as_deref() == Some("csv") {
            let log = read_soundings(p)?;
            if log.bad_count > 0 {
                let first: Vec<String> = log
                    .bad_lines
                    .iter()
                    .take(3)
                    .map(|(l, why)| format!("line {l}: {why}"))
                    .collect();
                warnings.push(format!(
                    "{name}: {} lines skipped ({})",
                    log.bad_count,
                    first.join("; ")
                ));
            }
            soundings.extend(log.soundings);
            continue;
        }
        let (records, bad) = read_tlog(p).map_err(|err| LogError::Io {
            path: name.clone(),
            err,
        })?;
        if records.is_empty() {
            return Err(LogError::NotTlog(name));
        }
        if bad > 0 {
            warnings.push(format!(
                "{name}: cut short after {} records: the rest is not read",
                records.len()
            ));
        }
        let (t0, t1) = (
            records.first().map_or(0, |r| r.time_unix_us),
            records.last().map_or(0, |r| r.time_unix_us),
        );
        wall = Some(match wall {
            None => (t0, t1),
            Some((a, b)) => (a.min(t0), b.max(t1)),
        });
        let mut undecoded = 0usize;
        for r in &records {
            let from = r.frame.sender();
            let Ok(msg) = r.frame.decode() else {
                undecoded += 1;
                continue;
            };
            if let MavMessage::WATER_DEPTH(m) = &msg {
                soundings.push(Sounding::from_water_depth(from.system_id, m));
                continue;
            }
            if let MavMessage::FLEET_FORMATION_SLOT(m) = &msg {
                if m.safety_radius.is_finite() && m.safety_radius > 0.0 {
                    fleet.safety_radius_m = Some(f64::from(m.safety_radius));
                }
                continue;
            }
            if from.component_id != 1 {
                continue;
            }
            let t = tele.entry(from.system_id).or_default();
            match &msg {
                MavMessage::HEARTBEAT(h) => t.auto = h.custom_mode == ROVER_AUTO,
                MavMessage::GLOBAL_POSITION_INT(g) if g.lat != 0 || g.lon != 0 => {
                    t.positions.push((g.time_boot_ms, g.lat, g.lon));
                }
                MavMessage::NAV_CONTROLLER_OUTPUT(n) if t.auto && n.xtrack_error.is_finite() => {
                    t.xtrack.push(f64::from(n.xtrack_error));
                }
                MavMessage::FLEET_FORMATION_STATUS(f) => {
                    let e = f64::from(f.error_x).hypot(f64::from(f.error_y));
                    if e.is_finite() {
                        t.formation.push(e);
                    }
                }
                MavMessage::FENCE_STATUS(f) => {
                    t.fence_breaches = Some(t.fence_breaches.unwrap_or(0).max(f.breach_count));
                }
                MavMessage::BATTERY_STATUS(b) => {
                    let wh = if b.energy_consumed >= 0 {
                        Some(f64::from(b.energy_consumed) * 100.0 / 3600.0)
                    } else if b.current_consumed >= 0 {
                        let mv: f64 = b
                            .voltages
                            .iter()
                            .filter(|&&v| v != u16::MAX)
                            .map(|&v| f64::from(v))
                            .sum();
                        (mv > 0.0).then(|| f64::from(b.current_consumed) * mv / 1e6)
                    } else {
                        None
                    };
                    if let Some(wh) = wh {
                        t.energy.insert(b.id, wh);
                    }
                }
                _ => {}
            }
        }
        if undecoded > 0 {
            warnings.push(format!(
                "{name}: {undecoded} frames of messages this dialect does not decode, skipped"
            ));
        }
    }
    let (soundings, conflicts) = dedup(soundings);
    if conflicts > 0 {
        warnings.push(format!(
            "{conflicts} soundings share a boat and time with another of different values: the first kept"
        ));
    }
    if soundings.is_empty() {
        let names: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
        return Err(LogError::NoSoundings(names.join(", ")));
    }
    let boat_ids: BTreeSet<u8> = soundings.iter().map(|s| s.system_id).collect();
    let mut boats = Vec::new();
    let mut tracks: BTreeMap<u8, Vec<(u32, Geo)>> = BTreeMap::new();
    let (mut xt_all, mut form_all) = (Vec::new(), Vec::new());
    for &id in &boat_ids {
        let t = tele.remove(&id).unwrap_or_default();
        let mut pos: Vec<(u32, Geo)> = t
            .positions
            .iter()
            .map(|&(ms, la, lo)| (ms, Geo::from_e7(la, lo, 0.0)))
            .collect();
        if pos.is_empty() {
            pos = soundings
                .iter()
                .filter(|s| s.system_id == id && s.healthy)
                .map(|s| (s.time_boot_ms, Geo::from_e7(s.lat_e7, s.lon_e7, 0.0)))
                .collect();
        }
        pos.sort_by_key(|p| p.0);
        pos.dedup_by_key(|p| p.0);
        let distance_m = pos.windows(2).map(|w| flat_distance(w[0].1, w[1].1)).sum();
        let (xr, xm) = rms_max(&t.xtrack);
        let mut form = t.formation.clone();
        form.sort_by(f64::total_cmp);
        xt_all.extend(&t.xtrack);
        form_all.extend(&t.formation);
        boats.push(BoatFigures {
            system_id: id,
            track: pos
                .iter()
                .map(|&(ms, g)| (f64::from(ms) / 1000.0, g))
                .collect(),
            distance_m,
            energy_wh: (!t.energy.is_empty()).then(|| t.energy.values().sum()),
            cross_track_rms_m: xr,
            cross_track_max_m: xm,
            formation_rms_m: rms_max(&form).0,
            formation_p95_m: (!form.is_empty()).then(|| super::grid::percentile(&form, 0.95)),
            // The logs hold the boats' own estimates, not the truth the
            // distance outside the area is measured on.
            outside_max_m: None,
            outside_share: None,
            fence_breaches: t.fence_breaches.map(u32::from),
        });
        if let Some(n) = t.fence_breaches {
            *fleet.fence_breaches.get_or_insert(0) += u32::from(n);
        }
        tracks.insert(id, pos);
    }
    fleet.cross_track_rms_m = rms_max(&xt_all).0;
    fleet.formation_rms_m = rms_max(&form_all).0;
    fleet.min_separation_m = min_separation(&tracks);
    fleet.wall_time_s = wall.map(|(a, b)| (b - a) as f64 / 1e6);
    // The survey's time on the boats' clock: first to last sounding.
    let (lo, hi) = soundings.iter().fold((u32::MAX, 0), |(a, b), s| {
        (a.min(s.time_boot_ms), b.max(s.time_boot_ms))
    });
    fleet.sim_time_s = Some(f64::from(hi - lo) / 1000.0);
    Ok((soundings, boats, fleet, warnings))
}

/// Sorted by (system id, time), one per key; how many dropped copies
/// differed from the one kept.
pub fn dedup(mut s: Vec<Sounding>) -> (Vec<Sounding>, usize) {
    s.sort_by_key(|x| (x.system_id, x.time_boot_ms));
    let mut out: Vec<Sounding> = Vec::with_capacity(s.len());
    let mut conflicts = 0;
    for x in s {
        match out.last() {
            Some(l) if (l.system_id, l.time_boot_ms) == (x.system_id, x.time_boot_ms) => {
                if *l != x {
                    conflicts += 1;
                }
            }
            _ => out.push(x),
        }
    }
    (out, conflicts)
}

fn rms_max(v: &[f64]) -> (Option<f64>, Option<f64>) {
    if v.is_empty() {
        return (None, None);
    }
    let rms = (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let max = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    (Some(rms), Some(max))
}

/// Distance between two close points (a few km at most), m: the WGS84
/// radii of curvature at their mean latitude.
pub fn flat_distance(a: Geo, b: Geo) -> f64 {
    use crate::geo::{WGS84_A, WGS84_E2};
    let lat = ((a.lat_deg + b.lat_deg) / 2.0).to_radians();
    let s2 = lat.sin().powi(2);
    let n = WGS84_A / (1.0 - WGS84_E2 * s2).sqrt();
    let m = WGS84_A * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s2).powf(1.5);
    let dn = (b.lat_deg - a.lat_deg).to_radians() * m;
    let de = (b.lon_deg - a.lon_deg).to_radians() * n * lat.cos();
    dn.hypot(de)
}

/// The closest two boats came, pairing reports by time (nearest within
/// [`PAIR_WINDOW_MS`]).
fn min_separation(tracks: &BTreeMap<u8, Vec<(u32, Geo)>>) -> Option<f64> {
    let ids: Vec<&u8> = tracks.keys().collect();
    let mut best: Option<f64> = None;
    for (i, a) in ids.iter().enumerate() {
        for b in &ids[i + 1..] {
            let (ta, tb) = (&tracks[*a], &tracks[*b]);
            for &(t, g) in ta {
                let k = tb.partition_point(|p| p.0 < t);
                let near = [k.checked_sub(1), Some(k)]
                    .into_iter()
                    .flatten()
                    .filter_map(|j| tb.get(j))
                    .filter(|p| p.0.abs_diff(t) <= PAIR_WINDOW_MS)
                    .min_by_key(|p| p.0.abs_diff(t));
                if let Some(&(_, h)) = near {
                    let d = flat_distance(g, h);
                    best = Some(best.map_or(d, |x: f64| x.min(d)));
                }
            }
        }
    }
    best
}
