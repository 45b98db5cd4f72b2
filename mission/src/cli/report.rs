//! `mission report LOGS...`: the survey report of sounding logs and tlogs.

use std::error::Error;
use std::path::PathBuf;

use crate::format;
use crate::report::{self, logs, ReportInput};

/// Map the soundings of a survey and judge its coverage.
#[derive(Debug, Clone, clap::Args)]
pub struct ReportArgs {
    /// Sounding logs (.csv) and MAVLink logs (.tlog), one or more.
    #[arg(required = true)]
    pub logs: Vec<PathBuf>,
    /// The surveyed area: GeoJSON, KML or .plan (as `mission survey --area`).
    /// Without it the grid and coverage are of the soundings' extent.
    #[arg(long)]
    pub area: Option<PathBuf>,
    /// Footprint of one ping on the bottom, m: the survey's line spacing.
    #[arg(long, allow_negative_numbers = true, default_value_t = report::DEFAULT_SWATH_M)]
    pub swath: f64,
    /// Depth of the transducer below the waterline, m.
    #[arg(long, allow_negative_numbers = true, default_value_t = report::DEFAULT_DRAFT_M)]
    pub draft: f64,
    /// The report directory (replaced if it holds an earlier report).
    #[arg(long, default_value = "survey-report")]
    pub out: PathBuf,
}

fn figure(v: Option<f64>, decimals: usize, unit: &str) -> String {
    match v {
        Some(x) => format!("{x:.decimals$} {unit}"),
        None => "—".to_string(),
    }
}

pub fn run(a: &ReportArgs) -> Result<(), Box<dyn Error>> {
    if !(a.swath.is_finite() && a.swath > 0.0) {
        return Err(format!(
            "--swath must be a positive number of metres, got {}",
            a.swath
        )
        .into());
    }
    if !(a.draft.is_finite() && a.draft >= 0.0) {
        return Err(format!("--draft must be a number of metres >= 0, got {}", a.draft).into());
    }
    let area = match &a.area {
        Some(p) => {
            let f = format::read_any(p).map_err(|e| format!("--area {}: {e}", p.display()))?;
            Some(
                f.area
                    .ok_or_else(|| format!("{}: no polygon in this file", p.display()))?,
            )
        }
        None => None,
    };
    let (soundings, boats, fleet, warnings) = logs::load_logs(&a.logs)?;
    for w in &warnings {
        eprintln!("mission: warning: {w}");
    }
    let names: Vec<String> = a
        .logs
        .iter()
        .map(|p| {
            p.file_name().map_or_else(
                || p.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            )
        })
        .collect();
    let mut source = format!("mission report of {}", names.join(", "));
    if let Some(p) = &a.area {
        if let Some(n) = p.file_name() {
            source.push_str(&format!("\narea {}", n.to_string_lossy()));
        }
    }
    crate::say!(
        "{} soundings from {} boats; gridding at {:.2} m",
        soundings.len(),
        boats.len(),
        a.swath / 4.0
    );
    let input = ReportInput {
        soundings,
        area,
        swath_m: a.swath,
        draft_m: a.draft,
        boats,
        fleet,
        truth: None,
        source,
    };
    let s = report::write_report(&input, &a.out)?;
    crate::say!(
        "coverage {:.2} % of the {} ({} gap cells, {:.0} m2; largest gap {:.0} m2)",
        s.coverage_percent,
        s.coverage_of,
        s.gap_cells,
        s.gap_area_m2,
        s.largest_gap_area_m2
    );
    crate::say!(
        "depth {} to {}, {} sounded cells of {:.2} m",
        figure(s.depth_min_m, 2, "m"),
        figure(s.depth_max_m, 2, "m"),
        s.sounded_cells,
        s.cell_m
    );
    crate::say!(
        "formation RMS {}, closest approach {}, cross-track RMS {}",
        figure(s.formation_rms_m, 2, "m"),
        figure(s.min_separation_m, 2, "m"),
        figure(s.cross_track_rms_m, 2, "m")
    );
    crate::say!("wrote {}", a.out.join("index.html").display());
    Ok(())
}
