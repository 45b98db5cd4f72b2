//! `mission info PLAN`: what a plan holds, how long it is, how long it
//! takes, and how much of its area it covers.

use std::error::Error;
use std::path::PathBuf;

use crate::format;
use crate::geo::{Geo, LocalFrame};
use crate::survey::area::{to_local, P2};
use crate::survey::coverage::coverage;
use crate::survey::path::{Path, Piece, Role};

/// Describe a plan file.
#[derive(Debug, Clone, clap::Args)]
pub struct InfoArgs {
    /// .plan, .waypoints, .geojson or .kml.
    pub plan: PathBuf,
    /// Speed for the time estimate, m/s (default: the plan's cruise speed, else 1.5).
    #[arg(long)]
    pub speed: Option<f64>,
    /// Swath width for the coverage of the plan's area, m.
    #[arg(long)]
    pub swath: Option<f64>,
}

/// Figures of a plan.
#[derive(Debug, Clone, PartialEq)]
pub struct Info {
    pub mission_items: usize,
    pub waypoints: usize,
    pub length_m: f64,
    pub fence_items: usize,
    pub rally_points: usize,
    pub area_m2: Option<f64>,
    pub coverage: Option<f64>,
}

/// Compute the figures; `swath_m` enables the coverage figure.
pub fn info(p: &format::PlanFile, swath_m: Option<f64>) -> Result<Info, Box<dyn Error>> {
    let pts: Vec<Geo> = p
        .mission
        .items
        .iter()
        .skip(1)
        .filter(|i| crate::item::frame::is_global(i.frame) && (i.x != 0 || i.y != 0))
        .filter_map(|i| i.global_position())
        .collect();
    let origin = pts
        .first()
        .copied()
        .or_else(|| p.area.as_ref().and_then(|a| a.centroid()))
        .unwrap_or_default();
    let frame = LocalFrame::new(Geo::new(origin.lat_deg, origin.lon_deg, 0.0));
    let local: Vec<P2> = pts.iter().map(|g| to_local(&frame, *g)).collect();
    let mut path = Path::default();
    for w in local.windows(2) {
        path.push(Piece::Line { a: w[0], b: w[1] }, Role::Run);
    }
    let (mut area_m2, mut cov) = (None, None);
    if let Some(a) = &p.area {
        let area = a.to_local(&frame)?;
        area_m2 = Some(area.area_m2());
        if let Some(w) = swath_m {
            if !(w.is_finite() && w > 0.0) {
                return Err(format!("--swath must be a positive number of metres, got {w}").into());
            }
            let c = coverage(
                &area,
                0.0,
                &[path.clone()],
                w / 2.0,
                (w / 10.0).clamp(0.1, 5.0),
            );
            cov = Some(c.fraction());
        }
    }
    Ok(Info {
        mission_items: p.mission.len(),
        waypoints: pts.len(),
        length_m: path.length(),
        fence_items: p.fence.len(),
        rally_points: p.rally.len(),
        area_m2,
        coverage: cov,
    })
}

pub fn run(a: &InfoArgs) -> Result<(), Box<dyn Error>> {
    let p = format::read_any(&a.plan)?;
    let speed = a.speed.or(p.cruise_speed_m_s).unwrap_or(1.5);
    if !(speed.is_finite() && speed > 0.0) {
        return Err(format!("--speed must be a positive number of m/s, got {speed}").into());
    }
    let i = info(&p, a.swath)?;
    crate::say!("{}", a.plan.display());
    if let Some(h) = p.home() {
        crate::say!("  home            {:.7}, {:.7}", h.lat_deg, h.lon_deg);
    }
    crate::say!("  mission items   {} (home included)", i.mission_items);
    crate::say!("  waypoints       {}", i.waypoints);
    crate::say!("  length          {:.1} m", i.length_m);
    crate::say!(
        "  time            {:.1} min at {speed:.2} m/s",
        i.length_m / speed / 60.0
    );
    crate::say!("  fence items     {}", i.fence_items);
    crate::say!("  rally points    {}", i.rally_points);
    if let Some(a2) = i.area_m2 {
        crate::say!("  area            {:.0} m2", a2);
    }
    match (i.coverage, &p.area) {
        (Some(c), _) => crate::say!("  coverage        {:.2} % of the area", 100.0 * c),
        (None, Some(_)) => crate::say!("  coverage        give --swath M to compute it"),
        (None, None) => {}
    }
    Ok(())
}
