//! The survey report: from a survey's soundings to a depth grid, its
//! coverage of the area and gaps, its error against a known seabed (in
//! simulation), pictures and one HTML page, written as a directory
//! (`mission report`, and `sitl survey` with its truth).
//!
//! - [`grid`]: the lattice, the plane fit per cell, coverage and gaps, errors.
//! - [`render`]: the files: ESRI ASCII grid, XYZ CSV, SVG pictures, index.html.
//! - [`logs`]: sounding CSVs and `.tlog`s read into soundings and figures.
//! - [`outside`]: how far a track leaves the area's water.
//!
//! The report directory holds `index.html`, `metrics.json` ([`Summary`]),
//! `depth.asc` (ESRI ASCII grid in the local frame's metres: x east, y
//! north of the origin written in metrics.json and index.html),
//! `depth.xyz.csv` (lat, lon, depth per sounded cell), `soundings.csv` (the
//! soundings mapped, in the sounding log format), `depth.svg`,
//! `coverage.svg`, and with a truth `error.svg` and `error-histogram.svg`.
//! The same inputs write the same bytes. It is written whole into a
//! hidden directory beside the target and renamed onto it
//! ([`crate::atomic::write_dir`]). No GeoTIFF: the grid is the ESRI ASCII
//! file, which GDAL and QGIS read.

pub mod grid;
pub mod logs;
pub mod outside;
pub mod render;

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use crate::geo::{Geo, LocalFrame};
use crate::sounding::Sounding;
use crate::survey::area::{Area, AreaError, GeoArea};

/// The name of the file that marks a directory as a report (and lets a
/// later report replace it).
pub const MARKER: &str = "metrics.json";

/// Everything a report is made from.
pub struct ReportInput {
    pub soundings: Vec<Sounding>,
    /// The surveyed area (WGS84). None: the grid covers the soundings'
    /// extent and coverage is of the sounded extent only (the report says so).
    pub area: Option<GeoArea>,
    /// Diameter of one ping's footprint on the bottom, m (the survey's line
    /// spacing: `mission survey --spacing`; default 8). The grid's cell is swath/4.
    pub swath_m: f64,
    /// Transducer depth below the waterline, m (added to every reduced
    /// depth). Default 0.1 (the simulator's).
    pub draft_m: f64,
    /// Per boat: what is known of it (track and figures); may be empty.
    pub boats: Vec<BoatFigures>,
    /// Fleet-level figures a caller measured (the simulator from its
    /// truth, the tlog reader from the boats' own messages). None: not
    /// known, shown as "—" and written as null.
    pub fleet: FleetFigures,
    /// The true depth at a position (the simulator's seabed), m positive
    /// down: enables the error section. None for real boats.
    pub truth: Option<Box<dyn Fn(Geo) -> f64 + Send + Sync>>,
    /// A line or two saying where the input came from (shown in index.html).
    pub source: String,
}

pub const DEFAULT_SWATH_M: f64 = 8.0;
pub const DEFAULT_DRAFT_M: f64 = 0.1;

/// What is known of one boat.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BoatFigures {
    pub system_id: u8,
    /// (time s, position), in time order.
    pub track: Vec<(f64, Geo)>,
    pub distance_m: f64,
    pub energy_wh: Option<f64>,
    pub cross_track_rms_m: Option<f64>,
    pub cross_track_max_m: Option<f64>,
    pub formation_rms_m: Option<f64>,
    pub formation_p95_m: Option<f64>,
    /// The farthest the boat was outside the area's water (outside its
    /// outer ring or inside a hole), m; 0 when never outside.
    pub outside_max_m: Option<f64>,
    /// The share of its position samples outside the water, 0..1.
    pub outside_share: Option<f64>,
    /// Fence breaches the boat reported (FENCE_STATUS).
    pub fence_breaches: Option<u32>,
}

/// Fleet-level figures; None where not known.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct FleetFigures {
    pub sim_time_s: Option<f64>,
    pub wall_time_s: Option<f64>,
    pub formation_rms_m: Option<f64>,
    pub min_separation_m: Option<f64>,
    pub cross_track_rms_m: Option<f64>,
    pub safety_radius_m: Option<f64>,
    pub completed: Option<bool>,
    /// The farthest any boat was outside the area's water, m.
    pub outside_max_m: Option<f64>,
    /// The share of all boats' position samples outside the water, 0..1.
    pub outside_share: Option<f64>,
    /// Fence breaches of all boats.
    pub fence_breaches: Option<u32>,
}

/// One boat's line of the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoatSummary {
    pub system_id: u8,
    pub soundings: usize,
    pub soundings_healthy: usize,
    pub track_points: usize,
    pub distance_m: Option<f64>,
    pub energy_wh: Option<f64>,
    pub cross_track_rms_m: Option<f64>,
    pub cross_track_max_m: Option<f64>,
    pub formation_rms_m: Option<f64>,
    pub formation_p95_m: Option<f64>,
    pub outside_max_m: Option<f64>,
    pub outside_share: Option<f64>,
    pub fence_breaches: Option<u32>,
}

/// The headline numbers of a report: what metrics.json holds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub boats: usize,
    pub sim_time_s: Option<f64>,
    pub wall_time_s: Option<f64>,
    /// Share of the area's cells that are sounded, percent.
    pub coverage_percent: f64,
    /// "area", or "sounded extent" when no area was given (the share of
    /// the soundings' bounding box).
    pub coverage_of: String,
    pub depth_rms_error_m: Option<f64>,
    pub depth_max_error_m: Option<f64>,
    pub depth_p95_error_m: Option<f64>,
    pub depth_mean_error_m: Option<f64>,
    pub error_cells: Option<usize>,
    pub formation_rms_m: Option<f64>,
    pub min_separation_m: Option<f64>,
    pub cross_track_rms_m: Option<f64>,
    pub safety_radius_m: Option<f64>,
    pub completed: Option<bool>,
    /// The farthest any boat was outside the area's water (outside its
    /// outer ring or inside a hole), m, measured on the boats' true
    /// positions (the simulator's); 0 when never outside.
    pub outside_max_m: Option<f64>,
    /// The share of the boats' position samples outside the water, 0..1.
    pub outside_share: Option<f64>,
    /// Geofence breaches the boats reported (FENCE_STATUS), all together.
    pub fence_breaches: Option<u32>,
    pub soundings: usize,
    pub soundings_healthy: usize,
    pub cell_m: f64,
    pub swath_m: f64,
    pub draft_m: f64,
    pub origin_lat: f64,
    pub origin_lon: f64,
    pub grid_cols: usize,
    pub grid_rows: usize,
    /// Lower left corner of the grid in the local frame, m east and north
    /// of the origin.
    pub xllcorner: f64,
    pub yllcorner: f64,
    pub area_m2: Option<f64>,
    pub inside_cells: usize,
    pub sounded_cells: usize,
    pub gap_cells: usize,
    pub gap_area_m2: f64,
    pub largest_gap_cells: usize,
    pub largest_gap_area_m2: f64,
    pub largest_gap_lat: Option<f64>,
    pub largest_gap_lon: Option<f64>,
    pub depth_min_m: Option<f64>,
    pub depth_max_m: Option<f64>,
    pub per_boat: Vec<BoatSummary>,
}

/// Why a report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("swath must be a positive number of metres, got {0}")]
    Swath(f64),
    #[error("draft must be a number of metres >= 0, got {0}")]
    Draft(f64),
    #[error("no soundings: nothing to map")]
    NoSoundings,
    #[error("no healthy soundings ({0} soundings, none with a bottom echo at a trusted position): nothing to map")]
    NoHealthy(usize),
    #[error("the area: {0}")]
    Area(#[from] AreaError),
    #[error("the grid: {0}")]
    Grid(String),
    #[error("{0}")]
    Dir(#[from] crate::atomic::DirError<std::io::Error>),
}

/// Everything computed, before a file is written.
pub struct Computed {
    pub frame: LocalFrame,
    pub area: Option<Area>,
    pub grid: grid::DepthGrid,
    pub coverage: grid::Coverage,
    pub errors: Option<grid::Errors>,
    pub summary: Summary,
}

fn finite(v: Option<f64>) -> Option<f64> {
    v.filter(|x| x.is_finite())
}

/// Computes the grid, coverage, errors and summary (no file touched).
pub fn compute(input: &ReportInput) -> Result<Computed, ReportError> {
    if !(input.swath_m.is_finite() && input.swath_m > 0.0) {
        return Err(ReportError::Swath(input.swath_m));
    }
    if !(input.draft_m.is_finite() && input.draft_m >= 0.0) {
        return Err(ReportError::Draft(input.draft_m));
    }
    if input.soundings.is_empty() {
        return Err(ReportError::NoSoundings);
    }
    let origin = grid::origin(input.area.as_ref(), &input.soundings)
        .ok_or(ReportError::NoHealthy(input.soundings.len()))?;
    let frame = LocalFrame::new(origin);
    let area = input
        .area
        .as_ref()
        .map(|a| a.to_local(&frame))
        .transpose()?;
    let points = grid::reduce(&frame, &input.soundings, input.draft_m);
    if points.is_empty() {
        return Err(ReportError::NoHealthy(input.soundings.len()));
    }
    let g = grid::build(&points, area.as_ref(), input.swath_m).map_err(ReportError::Grid)?;
    let cov = grid::coverage(&g);
    let has_area = area.is_some();
    let errors = input
        .truth
        .as_ref()
        .map(|t| grid::errors(&g, &frame, has_area, t.as_ref()));
    let cell_area = g.lattice.cell * g.lattice.cell;
    let largest_centre = grid::cells_centre(&g.lattice, &frame, &cov.largest);
    let shown: Vec<f64> = (0..g.lattice.len())
        .filter_map(|i| g.shown(i, has_area))
        .collect();
    let per_boat = boat_summaries(input);
    let e = errors.as_ref().filter(|e| e.count > 0);
    let f = &input.fleet;
    let summary = Summary {
        boats: per_boat.len(),
        sim_time_s: finite(f.sim_time_s),
        wall_time_s: finite(f.wall_time_s),
        coverage_percent: cov.percent(),
        coverage_of: if has_area { "area" } else { "sounded extent" }.to_string(),
        depth_rms_error_m: e.map(|e| e.rms),
        depth_max_error_m: e.map(|e| e.max_abs),
        depth_p95_error_m: e.map(|e| e.p95_abs),
        depth_mean_error_m: e.map(|e| e.mean),
        error_cells: errors.as_ref().map(|e| e.count),
        formation_rms_m: finite(f.formation_rms_m),
        min_separation_m: finite(f.min_separation_m),
        cross_track_rms_m: finite(f.cross_track_rms_m),
        safety_radius_m: finite(f.safety_radius_m),
        completed: f.completed,
        outside_max_m: finite(f.outside_max_m),
        outside_share: finite(f.outside_share),
        fence_breaches: f.fence_breaches,
        soundings: input.soundings.len(),
        soundings_healthy: input.soundings.iter().filter(|s| s.healthy).count(),
        cell_m: g.lattice.cell,
        swath_m: input.swath_m,
        draft_m: input.draft_m,
        origin_lat: origin.lat_deg,
        origin_lon: origin.lon_deg,
        grid_cols: g.lattice.cols,
        grid_rows: g.lattice.rows,
        xllcorner: g.lattice.xll,
        yllcorner: g.lattice.yll,
        area_m2: area.as_ref().map(Area::area_m2),
        inside_cells: cov.inside_cells,
        sounded_cells: cov.sounded_cells,
        gap_cells: cov.gap_cells,
        gap_area_m2: cov.gap_cells as f64 * cell_area,
        largest_gap_cells: cov.largest.len(),
        largest_gap_area_m2: cov.largest.len() as f64 * cell_area,
        largest_gap_lat: largest_centre.map(|g| g.lat_deg),
        largest_gap_lon: largest_centre.map(|g| g.lon_deg),
        depth_min_m: shown.iter().copied().reduce(f64::min),
        depth_max_m: shown.iter().copied().reduce(f64::max),
        per_boat,
    };
    Ok(Computed {
        frame,
        area,
        grid: g,
        coverage: cov,
        errors,
        summary,
    })
}

/// One line per boat: every boat with soundings or figures, by system id.
fn boat_summaries(input: &ReportInput) -> Vec<BoatSummary> {
    let mut by: BTreeMap<u8, BoatSummary> = BTreeMap::new();
    let blank = |id| BoatSummary {
        system_id: id,
        soundings: 0,
        soundings_healthy: 0,
        track_points: 0,
        distance_m: None,
        energy_wh: None,
        cross_track_rms_m: None,
        cross_track_max_m: None,
        formation_rms_m: None,
        formation_p95_m: None,
        outside_max_m: None,
        outside_share: None,
        fence_breaches: None,
    };
    for s in &input.soundings {
        let b = by.entry(s.system_id).or_insert_with(|| blank(s.system_id));
        b.soundings += 1;
        b.soundings_healthy += usize::from(s.healthy);
    }
    for f in &input.boats {
        let b = by.entry(f.system_id).or_insert_with(|| blank(f.system_id));
        b.track_points = f.track.len();
        b.distance_m = finite(Some(f.distance_m)).filter(|_| !f.track.is_empty());
        b.energy_wh = finite(f.energy_wh);
        b.cross_track_rms_m = finite(f.cross_track_rms_m);
        b.cross_track_max_m = finite(f.cross_track_max_m);
        b.formation_rms_m = finite(f.formation_rms_m);
        b.formation_p95_m = finite(f.formation_p95_m);
        b.outside_max_m = finite(f.outside_max_m);
        b.outside_share = finite(f.outside_share);
        b.fence_breaches = f.fence_breaches;
    }
    by.into_values().collect()
}

/// Computes the report and writes it as the directory `out_dir`, whole or
/// not at all: an existing report there is replaced, anything else
/// refused (see [`crate::atomic::write_dir`]).
pub fn write_report(input: &ReportInput, out_dir: &Path) -> Result<Summary, ReportError> {
    let c = compute(input)?;
    let files = render::files(input, &c);
    crate::atomic::write_dir(out_dir, MARKER, |dir| -> std::io::Result<()> {
        for (name, bytes) in &files {
            std::fs::write(dir.join(name), bytes)?;
        }
        Ok(())
    })?;
    Ok(c.summary)
}

#[cfg(test)]
mod tests;
