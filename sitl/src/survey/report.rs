//! The survey's report: `mission::report` fed the soundings the fleet
//! sent, the figures measured from the truth, and the simulator's seabed
//! as the truth the depth grid is scored against.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;
use mission::geo::{Geo, LocalFrame};
use mission::report::{BoatFigures, FleetFigures, ReportInput, Summary, MARKER};
use mission::survey::area::{to_geo, GeoArea};

use super::figures::Figures;
use super::job::{Job, Phase};
use super::{Outcome, SurveyArgs};
use crate::seabed::Seabed;

/// The transducer's depth below the waterline, m: the simulated
/// echosounder's ([`crate::sensors::echosounder::EchosounderConfig`]).
fn draft_m() -> f64 {
    crate::sensors::echosounder::EchosounderConfig::default().transducer_depth_m
}

/// Refuses, before anything sails, a report directory that the report
/// could not replace: a file, or a directory holding something other than
/// an earlier report.
pub fn check_out_dir(out: &Path) -> anyhow::Result<()> {
    if !out.exists() {
        return Ok(());
    }
    anyhow::ensure!(
        out.is_dir(),
        "--out {}: exists and is not a directory",
        out.display()
    );
    let empty = std::fs::read_dir(out)
        .with_context(|| format!("--out {}", out.display()))?
        .next()
        .is_none();
    anyhow::ensure!(
        empty || out.join(MARKER).exists(),
        "--out {}: holds files that are not a survey report (no {MARKER}); not replaced",
        out.display()
    );
    Ok(())
}

fn rms(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt())
}

fn quantile(v: &[f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut w: Vec<f64> = v.iter().map(|x| x.abs()).collect();
    w.sort_by(f64::total_cmp);
    Some(w[((w.len() - 1) as f64 * q).round() as usize])
}

/// Writes the report into `args.out`; returns the lines to print.
#[allow(clippy::too_many_arguments)]
pub fn write(
    args: &SurveyArgs,
    area: &GeoArea,
    seabed: &Arc<Seabed>,
    seabed_origin: Geo,
    figures: Figures,
    job: &Job,
    outcome: &Outcome,
    area_log: &Path,
    tlogs: &[PathBuf],
) -> anyhow::Result<String> {
    let boats: Vec<BoatFigures> = figures
        .boats
        .iter()
        .map(|b| BoatFigures {
            system_id: b.system_id,
            track: b.track.clone(),
            distance_m: b.distance_m,
            energy_wh: Some(b.energy_wh),
            cross_track_rms_m: rms(&b.cross_track),
            cross_track_max_m: quantile(&b.cross_track, 1.0),
            formation_rms_m: rms(&b.formation),
            formation_p95_m: quantile(&b.formation, 0.95),
            outside_max_m: b.outside.share().map(|_| b.outside.max_m),
            outside_share: b.outside.share(),
            fence_breaches: Some(job.breaches.count(b.system_id)),
        })
        .collect();
    let outside = figures.fleet_outside();
    let all = |f: fn(&super::figures::BoatTruth) -> &Vec<f64>| -> Vec<f64> {
        figures
            .boats
            .iter()
            .flat_map(|b| f(b).iter().copied())
            .collect()
    };
    let formation = all(|b| &b.formation);
    let cross = all(|b| &b.cross_track);
    let completed = matches!(outcome.phase, Phase::Done) && !outcome.interrupted;
    let fleet = FleetFigures {
        sim_time_s: Some(outcome.sim_time_s),
        wall_time_s: Some(outcome.wall_time_s),
        formation_rms_m: rms(&formation),
        min_separation_m: figures
            .min_separation_m
            .is_finite()
            .then_some(figures.min_separation_m),
        cross_track_rms_m: rms(&cross),
        safety_radius_m: Some(SAFETY_RADIUS_M),
        completed: Some(completed),
        outside_max_m: outside.share().map(|_| outside.max_m),
        outside_share: outside.share(),
        fence_breaches: Some(job.breaches.total()),
    };
    for b in &figures.boats {
        if let Some((t, p)) = b.outside.farthest {
            let g = to_geo(figures.frame(), p);
            tracing::warn!(
                "boat {} left the area's water: {:.2} m outside at its farthest, at {t:.1} s of fleet time, \
                 at {:.7}, {:.7}; {:.2} % of its samples outside, {} fence breaches",
                b.system_id,
                b.outside.max_m,
                g.lat_deg,
                g.lon_deg,
                100.0 * b.outside.share().unwrap_or(0.0),
                job.breaches.count(b.system_id)
            );
        }
    }
    let (t, a, b) = figures.min_separation_at;
    tracing::info!(
        "closest boats: {a} and {b}, {:.2} m apart at {t:.1} s of fleet time",
        figures.min_separation_m
    );
    let frame = LocalFrame::new(seabed_origin);
    let bottom = seabed.clone();
    let truth = Box::new(move |g: Geo| {
        let n = frame.to_ned(Geo::new(g.lat_deg, g.lon_deg, 0.0));
        bottom.depth_at(n.north, n.east)
    });
    let logs: Vec<String> = tlogs.iter().map(|p| p.display().to_string()).collect();
    let how = match (&outcome.phase, outcome.interrupted) {
        (_, true) => "interrupted (Ctrl-C): the report of what was gathered".to_string(),
        (Phase::Failed(why), _) => format!("not finished: {why}"),
        _ => "sailed to the end".to_string(),
    };
    let source = format!(
        "sitl survey: {} boats in formation (FORM_SHAPE {}) under the swarm coordinator, seed {}, \
         swath {} m, lines {:.2} m apart; {how}. The truth is the simulator's seabed. The same grid again from the \
         boats' logs: mission report --area {} {}",
        args.ships,
        args.shape,
        args.seed,
        args.swath,
        args.spacing(),
        area_log.display(),
        logs.join(" ")
    );
    let input = ReportInput {
        soundings: figures.soundings,
        area: Some(area.clone()),
        swath_m: args.swath,
        draft_m: draft_m(),
        boats,
        fleet,
        truth: Some(truth),
        source,
    };
    let summary = mission::report::write_report(&input, &args.out)
        .with_context(|| format!("report not written to {}", args.out.display()))?;
    Ok(headline(&summary, job, args, area_log, tlogs))
}

/// The coordinator's FORM_R_MIN default: the separation the fleet keeps, m.
pub const SAFETY_RADIUS_M: f64 = 3.0;

fn headline(
    s: &Summary,
    job: &Job,
    args: &SurveyArgs,
    area_log: &Path,
    tlogs: &[PathBuf],
) -> String {
    let m = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
    let mut out = format!(
        "sitl survey: coverage {:.2} % of the area, depth error RMS {} m (max {}, p95 {}) over {} cells, \
         formation RMS {} m, cross-track RMS {} m, closest boats {} m, {} soundings\n",
        s.coverage_percent,
        m(s.depth_rms_error_m),
        m(s.depth_max_error_m),
        m(s.depth_p95_error_m),
        s.error_cells.unwrap_or(0),
        m(s.formation_rms_m),
        m(s.cross_track_rms_m),
        m(s.min_separation_m),
        s.soundings,
    );
    out += &format!(
        "sitl survey: outside the area's water (truth) {} m at the farthest, {} of the samples; {} fence breaches\n",
        m(s.outside_max_m),
        s.outside_share
            .map_or("-".to_string(), |v| format!("{:.2} %", 100.0 * v)),
        s.fence_breaches.map_or("-".to_string(), |n| n.to_string()),
    );
    for b in &s.per_boat {
        out += &format!(
            "  boat {}: outside {} m at the farthest, {} of its samples, {} fence breaches; cross-track RMS {} m, formation RMS {} m\n",
            b.system_id,
            m(b.outside_max_m),
            b.outside_share
                .map_or("-".to_string(), |v| format!("{:.2} %", 100.0 * v)),
            b.fence_breaches.map_or("-".to_string(), |n| n.to_string()),
            m(b.cross_track_rms_m),
            m(b.formation_rms_m),
        );
    }
    for (t, id, text) in job
        .texts
        .iter()
        .filter(|(_, _, x)| !x.starts_with("Reached"))
    {
        out += &format!("  t {t:.0} s, system {id}: {text}\n");
    }
    out += &format!(
        "sitl survey: wrote {}/index.html; the grid again from the logs: mission report --swath {} --area {} {} --out OTHER",
        args.out.display(),
        args.swath,
        area_log.display(),
        tlogs
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(" ")
    );
    out
}
