//! `mission survey`: plan a lawnmower survey of an area and write it.

use std::error::Error;
use std::path::{Path, PathBuf};

use crate::format::{self, Format};
use crate::geo::Geo;
use crate::survey::{self, footprint, Angle, NarrowTurns, Params, Speeds, Strategy, TurnMode};

/// Where turns go.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TurnsArg {
    /// Beyond the area's edge (lines span the whole area): open water only.
    Outside,
    /// Kept within the area (quay walls): lines end early and perimeter
    /// passes sound the strip where the boats turn.
    Inside,
}

/// What to do when the spacing is under twice the turn radius.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum NarrowArg {
    /// Visit lines in an interleaved order.
    Skip,
    /// Keep the order and sail bulb (omega) turns.
    Bulb,
}

/// Plan a survey.
#[derive(Debug, Clone, clap::Args)]
#[command(group(clap::ArgGroup::new("swath").required(true).args(["spacing", "depth"])))]
pub struct SurveyArgs {
    /// The area: GeoJSON (Polygon/MultiPolygon with holes), KML, or a .plan
    /// (its Survey polygon or geofence).
    #[arg(long)]
    pub area: PathBuf,
    /// Line spacing, m.
    #[arg(long)]
    pub spacing: Option<f64>,
    /// Water depth for the echosounder footprint, m (with --beam, --overlap).
    #[arg(long, requires_all = ["beam", "overlap"])]
    pub depth: Option<f64>,
    /// Echosounder beam angle (full), degrees.
    #[arg(long)]
    pub beam: Option<f64>,
    /// Swath overlap, percent.
    #[arg(long)]
    pub overlap: Option<f64>,
    /// Run line bearing in degrees from north, or "auto".
    #[arg(long, default_value = "auto")]
    pub angle: String,
    /// Minimum turn radius of one boat, m.
    #[arg(long, default_value_t = survey::planner::DEFAULT_TURN_RADIUS_M)]
    pub turn_radius: f64,
    /// Where the boats turn: inside the area (quays, the default) or
    /// beyond its edge (open water).
    #[arg(long, value_enum, default_value_t = TurnsArg::Inside)]
    pub turns: TurnsArg,
    /// With inside turns, leave out the perimeter passes along the shore
    /// and around holes (the strip where the boats turn is then not
    /// sounded).
    #[arg(long)]
    pub no_perimeter: bool,
    #[arg(long, value_enum, default_value_t = NarrowArg::Skip)]
    pub narrow: NarrowArg,
    /// Boats in the fleet.
    #[arg(long, default_value_t = 1)]
    pub ships: usize,
    /// How the boats share the work: auto (the fastest estimated),
    /// formation (all in formation, then each its share of the perimeter
    /// passes and leftovers), split (each boat its own part), mix (K in
    /// formation, the others on the perimeter from the start; mix tries
    /// every K) or mix:K.
    #[arg(long, default_value = "auto")]
    pub strategy: String,
    /// The same as --strategy split.
    #[arg(long)]
    pub split: bool,
    /// Distance kept from the shore and from holes, m.
    #[arg(long, default_value_t = survey::planner::DEFAULT_MARGIN_M)]
    pub margin: f64,
    /// Survey speed, m/s.
    #[arg(long, default_value_t = Speeds::default().cruise)]
    pub speed: f64,
    /// Home position "LAT,LON" (default: the survey's start).
    #[arg(long)]
    pub home: Option<String>,
    /// Output: .plan, .waypoints, .geojson or .kml. With --split, one file
    /// per boat named OUT-boatN.EXT.
    #[arg(long)]
    pub out: PathBuf,
    /// For a formation, also write each boat's offset path as OUT-boatN.EXT.
    #[arg(long)]
    pub boat_plans: bool,
    /// Write an SVG picture of area, lines, turns and start.
    #[arg(long)]
    pub picture: Option<PathBuf>,
    /// Also print the figures of QGroundControl's Survey pattern on the
    /// same area at the same spacing and bearing (one vehicle, straight
    /// lines between transects, holes ignored).
    #[arg(long)]
    pub compare_qgc: bool,
    /// QGC's turnaround distance for --compare-qgc, m.
    #[arg(long, default_value_t = 0.0)]
    pub qgc_turnaround: f64,
}

fn print_comparison(s: &survey::Survey, turnaround_m: f64) {
    use survey::compare::{plan_figures, qgc_figures, Figures};
    let cell = (s.plan.spacing_m / 10.0).clamp(0.25, 5.0);
    let row = |name: &str, f: Figures| {
        crate::say!(
            "{name:<24} coverage {:>6.2} %  path {:>7.0} m  time {:>6.1} min  over land or holes {:>5.0} m",
            100.0 * f.coverage,
            f.path_m,
            f.time_s / 60.0,
            f.outside_m
        )
    };
    row("this plan", plan_figures(s, cell));
    row("QGC Survey pattern", qgc_figures(s, turnaround_m, cell));
}

fn parse_home(s: &str) -> Result<Geo, Box<dyn Error>> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [lat, lon] = parts.as_slice() else {
        return Err(format!("--home \"{s}\": expected LAT,LON").into());
    };
    let lat: f64 = lat
        .parse()
        .map_err(|_| format!("--home: latitude \"{lat}\" is not a number"))?;
    let lon: f64 = lon
        .parse()
        .map_err(|_| format!("--home: longitude \"{lon}\" is not a number"))?;
    Ok(Geo::checked(lat, lon, 0.0).map_err(|e| format!("--home: {e}"))?)
}

/// The planner's parameters from the arguments.
pub fn params(a: &SurveyArgs) -> Result<Params, Box<dyn Error>> {
    let spacing = match (a.spacing, a.depth, a.beam, a.overlap) {
        (Some(s), _, _, _) => s,
        (None, Some(d), Some(b), Some(o)) => footprint::spacing_m(d, b, o)?,
        _ => return Err("give --spacing M, or --depth M --beam DEG --overlap PCT".into()),
    };
    let angle = if a.angle.eq_ignore_ascii_case("auto") {
        Angle::Auto
    } else {
        let deg: f64 = a
            .angle
            .parse()
            .map_err(|_| format!("--angle \"{}\": expected degrees or auto", a.angle))?;
        Angle::Bearing(deg)
    };
    if !(a.speed.is_finite() && a.speed > 0.0) {
        return Err(format!("--speed must be a positive number of m/s, got {}", a.speed).into());
    }
    // Every boat sails a translated copy of the leader's path at the
    // survey speed: no speed limit for turns to keep.
    Ok(Params {
        spacing_m: spacing,
        angle,
        turn_radius_m: a.turn_radius,
        turns: match a.turns {
            TurnsArg::Outside => TurnMode::Outside,
            TurnsArg::Inside => TurnMode::Inside,
        },
        perimeter: !a.no_perimeter,
        narrow: match a.narrow {
            NarrowArg::Skip => NarrowTurns::Skip,
            NarrowArg::Bulb => NarrowTurns::Bulb,
        },
        margin_m: a.margin,
        ships: a.ships,
        speeds: Speeds {
            cruise: a.speed,
            min: a.speed.min(Speeds::default().min),
            max: a.speed.max(Speeds::default().max),
        },
        strategy: strategy(a)?,
    })
}

/// The strategy from `--strategy` and `--split`.
fn strategy(a: &SurveyArgs) -> Result<Strategy, Box<dyn Error>> {
    let s = Strategy::parse(&a.strategy).map_err(|e| format!("--strategy: {e}"))?;
    if a.split {
        if !matches!(s, Strategy::Auto | Strategy::Split) {
            return Err(format!(
                "--split is --strategy split; it cannot go with --strategy {}",
                a.strategy
            )
            .into());
        }
        return Ok(Strategy::Split);
    }
    Ok(s)
}

/// The choice and every estimate, as a table.
fn print_estimates(s: &survey::Survey) {
    let p = &s.plan;
    crate::say!(
        "strategy {} chosen of {} estimated: {:.1} min, bearing {:.0} deg, {} perimeter levels, {} in formation of {} boats",
        p.strategy,
        s.estimates.len(),
        p.survey_time_s() / 60.0,
        p.bearing_deg,
        p.perimeter_levels,
        p.in_formation,
        p.boats.len()
    );
    crate::say!(
        "{:<12} {:>8} {:>7} {:>10} {:>10}",
        "strategy",
        "bearing",
        "levels",
        "time min",
        "left out m"
    );
    for e in &s.estimates {
        crate::say!(
            "{:<12} {:>8.0} {:>7} {:>10.1} {:>10.0}",
            e.strategy.to_string(),
            e.bearing_deg,
            e.levels,
            e.time_s / 60.0,
            e.left_out_m
        );
    }
}

/// `OUT-boatN.EXT`.
pub fn boat_path(out: &Path, i: usize) -> PathBuf {
    let stem = out.file_stem().and_then(|s| s.to_str()).unwrap_or("plan");
    let name = match out.extension().and_then(|e| e.to_str()) {
        Some(ext) => format!("{stem}-boat{}.{ext}", i + 1),
        None => format!("{stem}-boat{}", i + 1),
    };
    out.with_file_name(name)
}

fn write_survey(s: &survey::Survey, out: &Path, home: Option<Geo>) -> Result<(), Box<dyn Error>> {
    let tol = survey::DEFAULT_CHORD_TOLERANCE_M;
    match Format::from_path(out)? {
        Format::Plan | Format::Waypoints => format::write_any(out, &s.plan_file(home, tol))?,
        Format::GeoJson => {
            format::write_text(out, &format::geojson::layers_to_string(&s.layers(tol))?)?
        }
        Format::Kml => format::write_text(out, &format::kml::layers_to_string(&s.layers(tol))?)?,
        Format::Svg => format::write_text(out, &format::svg::layers_to_string(&s.layers(tol))?)?,
    }
    Ok(())
}

fn summary(label: &str, s: &survey::Survey) {
    let p = &s.plan;
    let sounding: f64 = p
        .boats
        .iter()
        .flat_map(|b| &b.pieces)
        .filter(|(_, r)| r.sounds())
        .map(|(x, _)| x.length())
        .sum();
    let total: f64 = p.boats.iter().map(|b| b.length()).sum();
    let c = s.coverage((p.spacing_m / 10.0).clamp(0.25, 5.0));
    crate::say!(
        "{label}{}: bearing {:.0} deg, spacing {:.2} m, {} cells, {} run lines, {} perimeter levels, \
         path {:.0} m ({:.0} m sounding), survey time {:.1} min at {:.2} m/s, \
         leader turn radius {:.1} m at {:.2} m/s, coverage {:.2} %",
        p.strategy,
        p.bearing_deg,
        p.spacing_m,
        p.cells,
        p.run_lines().len(),
        p.perimeter_levels,
        total,
        sounding,
        p.survey_time_s() / 60.0,
        p.cruise_speed_m_s,
        p.leader_radius_m,
        p.turn_speed_m_s,
        100.0 * c.fraction()
    );
    if p.dropped_passes > 0 {
        crate::say!(
            "{label}{} passes left to the boats one by one: no formation turn fits into them",
            p.dropped_passes
        );
    }
    for w in &p.warnings {
        eprintln!("{label}warning: {w}");
    }
}

pub fn run(a: &SurveyArgs) -> Result<(), Box<dyn Error>> {
    let params = params(a)?;
    let home = a.home.as_deref().map(parse_home).transpose()?;
    // Refuse an unknown output format before planning.
    Format::from_path(&a.out)?;
    if let Some(p) = &a.picture {
        if Format::from_path(p)? != Format::Svg {
            return Err(format!("--picture {}: pictures are .svg", p.display()).into());
        }
    }
    let input = format::read_any(&a.area)?;
    let area = input
        .area
        .ok_or_else(|| format!("{}: no polygon in this file", a.area.display()))?;
    let tol = survey::DEFAULT_CHORD_TOLERANCE_M;
    let s = survey::survey(&area, &params)?;
    print_estimates(&s);
    if s.plan.in_formation == 0 {
        // A partition: one plan per boat.
        for i in 0..s.plan.boats.len() {
            let b = s.boat(i);
            let out = boat_path(&a.out, i);
            write_survey(&b, &out, home)?;
            summary(&format!("boat {}: ", i + 1), &b);
            crate::say!("wrote {}", out.display());
        }
        if a.compare_qgc {
            print_comparison(&s, a.qgc_turnaround);
        }
        if let Some(p) = &a.picture {
            format::write_text(p, &format::svg::layers_to_string(&s.layers(tol))?)?;
            crate::say!("wrote {}", p.display());
        }
        return Ok(());
    }
    write_survey(&s, &a.out, home)?;
    summary("", &s);
    if a.compare_qgc {
        print_comparison(&s, a.qgc_turnaround);
    }
    crate::say!("wrote {}", a.out.display());
    let alone = s.plan.boats_sail_alone()
        && matches!(Format::from_path(&a.out)?, Format::Plan | Format::Waypoints);
    if alone && !a.boat_plans {
        crate::say!(
            "the boats also sail passes on their own (perimeter, pieces of run line): \
             writing each boat's whole plan as OUT-boatN"
        );
    }
    if (a.boat_plans || alone) && s.plan.boats.len() > 1 {
        for (i, f) in s.boat_plan_files(home, tol).iter().enumerate() {
            let out = boat_path(&a.out, i);
            match Format::from_path(&out)? {
                Format::Plan | Format::Waypoints => format::write_any(&out, f)?,
                _ => return Err("--boat-plans needs a .plan or .waypoints --out".into()),
            }
            crate::say!("wrote {}", out.display());
        }
    }
    if let Some(p) = &a.picture {
        format::write_text(p, &format::svg::layers_to_string(&s.layers(tol))?)?;
        crate::say!("wrote {}", p.display());
    }
    Ok(())
}
