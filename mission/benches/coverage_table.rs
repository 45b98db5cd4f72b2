//! The coverage table: every test area, one boat and a formation of four,
//! inside and outside turns, beside QGroundControl's Survey pattern on the
//! same area at the same spacing and bearing (see `mission::survey::qgc`
//! for exactly what that pattern is). Prints a Markdown table.
//!
//!     cargo bench -p mission --bench coverage_table

#[path = "../tests/support/coastline.rs"]
mod coastline;

use mission::format;
use mission::survey::compare::{plan_figures, qgc_figures, Figures};
use mission::survey::{self, Angle, Params, TurnMode};

const SPACING_M: f64 = 8.0;
const TURN_RADIUS_M: f64 = 5.0;
const CELL_M: f64 = 0.5;

fn row(area: &str, who: &str, f: Figures, warnings: usize) {
    println!(
        "| {area} | {who} | {:.2} % | {:.0} m | {:.1} min | {:.0} m | {warnings} |",
        100.0 * f.coverage,
        f.path_m,
        f.time_s / 60.0,
        f.outside_m
    );
}

fn main() {
    // `cargo bench` passes `--bench`; nothing to parse.
    let mut areas: Vec<(String, survey::area::GeoArea, Angle)> = Vec::new();
    for name in [
        "harbour.geojson",
        "concave.geojson",
        "pillars.geojson",
        "basin.kml",
    ] {
        let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
        let a = format::read_any(path).unwrap().area.unwrap();
        areas.push((name.to_string(), a, Angle::Auto));
    }
    let big = coastline::harbour();
    areas.push((
        format!("coastline ({} vertices)", coastline::vertex_count(&big)),
        big,
        Angle::Bearing(0.0),
    ));
    println!(
        "spacing {SPACING_M} m, turn radius {TURN_RADIUS_M} m, cruise 1.5 m/s; coverage on a {CELL_M} m grid"
    );
    println!();
    println!("| area | plan | coverage | path (all boats) | survey time | over land or holes | warnings |");
    println!("|---|---|---|---|---|---|---|");
    for (name, a, angle) in &areas {
        let mut qgc_done = Vec::new();
        for ships in [1, 4] {
            for turns in [TurnMode::Inside, TurnMode::Outside] {
                let p = Params {
                    spacing_m: SPACING_M,
                    turn_radius_m: TURN_RADIUS_M,
                    angle: *angle,
                    ships,
                    turns,
                    ..Params::default()
                };
                let s = match survey::survey(a, &p) {
                    Ok(s) => s,
                    Err(e) => {
                        println!("| {name} | {ships} boats, {turns:?} | error: {e} | | | | |");
                        continue;
                    }
                };
                let who = format!(
                    "{ships} boat{}, {} turns, bearing {:.0}",
                    if ships > 1 { "s" } else { "" },
                    if turns == TurnMode::Inside {
                        "inside"
                    } else {
                        "outside"
                    },
                    s.plan.bearing_deg
                );
                row(name, &who, plan_figures(&s, CELL_M), s.plan.warnings.len());
                let b = s.plan.bearing_deg;
                if !qgc_done.contains(&(b as i64)) {
                    qgc_done.push(b as i64);
                    row(
                        name,
                        &format!("QGC Survey, 1 vehicle, bearing {b:.0}"),
                        qgc_figures(&s, 0.0, CELL_M),
                        0,
                    );
                }
            }
        }
    }
}
