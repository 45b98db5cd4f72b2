//! `mission convert IN OUT`: between plan and area formats.

use std::error::Error;
use std::path::PathBuf;

use crate::format::{self, layers::Layers, Format};

/// Convert a plan or area file.
#[derive(Debug, Clone, clap::Args)]
pub struct ConvertArgs {
    /// .plan, .waypoints, .geojson or .kml.
    pub input: PathBuf,
    /// .plan, .waypoints, .geojson, .kml or .svg.
    pub output: PathBuf,
}

pub fn run(a: &ConvertArgs) -> Result<(), Box<dyn Error>> {
    let out_format = Format::from_path(&a.output)?;
    let p = format::read_any(&a.input)?;
    let text = match out_format {
        Format::GeoJson => format::geojson::layers_to_string(&Layers::from_plan(&p))?,
        Format::Kml => format::kml::layers_to_string(&Layers::from_plan(&p))?,
        _ => format::render(out_format, &p)?,
    };
    if out_format == Format::Waypoints && (!p.fence.is_empty() || !p.rally.is_empty()) {
        eprintln!(
            "note: {} fence and {} rally items are not part of a .waypoints file and were not written",
            p.fence.len(),
            p.rally.len()
        );
    }
    format::write_text(&a.output, &text)?;
    crate::say!(
        "wrote {} ({} mission items{})",
        a.output.display(),
        p.mission.len(),
        if p.area.is_some() { ", area" } else { "" }
    );
    Ok(())
}
