//! Plan and area files: QGroundControl `.plan`, `QGC WPL 110` `.waypoints`,
//! GeoJSON, KML, and an SVG picture.
//!
//! Every reader returns a [`PlanFile`]; [`read_any`] and [`write_any`] pick
//! the format from the file name's extension. The mission in a `PlanFile`
//! is the list a vehicle stores: item 0 is the home position (the ArduPilot
//! convention, which QGC follows when it uploads), items 1.. are the plan.
//! Fence and rally plans hold the items of mission types 1 and 2.

pub mod geojson;
pub mod kml;
pub mod layers;
pub mod plan;
pub mod svg;
pub mod waypoints;

use std::path::Path;

use crate::geo::Geo;
use crate::item::{cmd, frame, MissionItem, MissionPlan, MissionType};
use crate::survey::area::{AreaError, GeoArea};

/// Everything one plan file holds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlanFile {
    /// Mission type 0, item 0 the home position when the file has one.
    pub mission: MissionPlan,
    /// Mission type 1: fence polygons, circles and the breach return point.
    pub fence: MissionPlan,
    /// Mission type 2: rally points.
    pub rally: MissionPlan,
    /// The survey area, when the file describes one (a GeoJSON or KML
    /// polygon, a QGC Survey item's polygon, or the `.plan` geofence).
    pub area: Option<GeoArea>,
    /// Planned cruise speed, m/s (QGC's `cruiseSpeed`), when known.
    pub cruise_speed_m_s: Option<f64>,
}

impl PlanFile {
    /// The home position (item 0), when there is a mission.
    pub fn home(&self) -> Option<Geo> {
        self.mission.items.first().and_then(|i| i.global_position())
    }

    /// A mission whose item 0 is `home` followed by `items` (renumbered).
    pub fn with_home(home: Geo, items: Vec<MissionItem>) -> MissionPlan {
        let mut all = Vec::with_capacity(items.len() + 1);
        all.push(home_item(home));
        all.extend(items);
        let mut plan = MissionPlan::new(all);
        plan.renumber();
        plan
    }
}

/// The home item as ArduPilot stores it: a waypoint in the global frame
/// with an absolute altitude and zero parameters.
pub fn home_item(home: Geo) -> MissionItem {
    let (x, y) = home.to_e7();
    MissionItem {
        seq: 0,
        frame: frame::GLOBAL,
        command: cmd::NAV_WAYPOINT,
        current: 0,
        autocontinue: 1,
        param1: 0.0,
        param2: 0.0,
        param3: 0.0,
        param4: 0.0,
        x,
        y,
        z: home.alt_m as f32,
        mission_type: MissionType::Mission,
    }
}

/// Fence items for an area: each exterior ring an inclusion polygon, each
/// hole an exclusion polygon (`param1` = vertex count, frame GLOBAL).
pub fn fence_from_area(area: &GeoArea) -> MissionPlan {
    let mut items = Vec::new();
    let mut ring = |r: &[Geo], command: u16| {
        for g in r {
            let (x, y) = g.to_e7();
            items.push(MissionItem {
                seq: 0,
                frame: frame::GLOBAL,
                command,
                current: 0,
                autocontinue: 1,
                param1: r.len() as f32,
                param2: 0.0,
                param3: 0.0,
                param4: 0.0,
                x,
                y,
                z: 0.0,
                mission_type: MissionType::Fence,
            });
        }
    };
    for p in &area.polygons {
        ring(&p.exterior, cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION);
        for h in &p.holes {
            ring(h, cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION);
        }
    }
    let mut plan = MissionPlan::new(items);
    plan.renumber();
    plan
}

/// Why a file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "{0}: unknown file format (known: .plan, .waypoints, .txt, .geojson, .json, .kml, .svg)"
    )]
    UnknownFormat(String),
    #[error("{format} files cannot be {action}")]
    Unsupported {
        format: &'static str,
        action: &'static str,
    },
    #[error("invalid JSON at line {line}, column {column}: {message}")]
    Json {
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{0}")]
    Schema(String),
    #[error("line {line}: {message}")]
    Line { line: usize, message: String },
    #[error("invalid XML: {0}")]
    Xml(String),
    #[error("area: {0}")]
    Area(#[from] AreaError),
}

impl FormatError {
    pub(crate) fn schema(msg: impl Into<String>) -> Self {
        Self::Schema(msg.into())
    }
}

impl From<serde_json::Error> for FormatError {
    fn from(e: serde_json::Error) -> Self {
        let message = e.to_string();
        // serde_json appends " at line L column C"; keep the bare reason.
        let message = match message.rfind(" at line ") {
            Some(i) => message[..i].to_string(),
            None => message,
        };
        Self::Json {
            line: e.line(),
            column: e.column(),
            message,
        }
    }
}

/// File formats, chosen by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Plan,
    Waypoints,
    GeoJson,
    Kml,
    Svg,
}

impl Format {
    pub fn from_path(path: &Path) -> Result<Self, FormatError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("plan") => Ok(Self::Plan),
            Some("waypoints") | Some("txt") => Ok(Self::Waypoints),
            Some("geojson") | Some("json") => Ok(Self::GeoJson),
            Some("kml") => Ok(Self::Kml),
            Some("svg") => Ok(Self::Svg),
            _ => Err(FormatError::UnknownFormat(path.display().to_string())),
        }
    }
}

/// Parse file contents of a known format.
pub fn parse(format: Format, text: &str) -> Result<PlanFile, FormatError> {
    match format {
        Format::Plan => plan::from_str(text),
        Format::Waypoints => waypoints::from_str(text),
        Format::GeoJson => geojson::from_str(text),
        Format::Kml => kml::from_str(text),
        Format::Svg => Err(FormatError::Unsupported {
            format: "SVG",
            action: "read",
        }),
    }
}

/// Render a plan in a known format.
pub fn render(format: Format, plan: &PlanFile) -> Result<String, FormatError> {
    match format {
        Format::Plan => plan::to_string(plan),
        Format::Waypoints => waypoints::to_string(plan),
        Format::GeoJson => geojson::to_string(plan),
        Format::Kml => kml::to_string(plan),
        Format::Svg => svg::plan_to_string(plan),
    }
}

/// Read a plan or area file, the format chosen by the extension.
pub fn read_any(path: impl AsRef<Path>) -> Result<PlanFile, FormatError> {
    let path = path.as_ref();
    let format = Format::from_path(path)?;
    let text = std::fs::read_to_string(path).map_err(|source| FormatError::Io {
        path: path.display().to_string(),
        source,
    })?;
    parse(format, &text)
}

/// Write a plan file, the format chosen by the extension. The text is
/// rendered completely before the file is touched, so a refused plan leaves
/// any existing file as it was.
pub fn write_any(path: impl AsRef<Path>, plan: &PlanFile) -> Result<(), FormatError> {
    let path = path.as_ref();
    let text = render(Format::from_path(path)?, plan)?;
    write_text(path, &text)
}

/// Write a file whole or not at all ([`crate::atomic::write`]): a full disk,
/// a kill or a crash leaves the old file (or none), never a truncated one.
pub fn write_text(path: &Path, text: &str) -> Result<(), FormatError> {
    crate::atomic::write(path, text.as_bytes()).map_err(|source| FormatError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Coordinate scaling of `MISSION_ITEM_INT` x/y by frame: degrees * 1e7 in
/// global frames, metres * 1e4 in local ones, the raw integer otherwise.
pub(crate) fn xy_scale(frame_no: u8) -> f64 {
    if frame::is_global(frame_no) {
        1e7
    } else if frame_no == frame::LOCAL_NED || frame_no == frame::LOCAL_ENU {
        1e4
    } else {
        1.0
    }
}

/// x or y of an item as the number files store.
pub(crate) fn xy_to_f64(v: i32, frame_no: u8) -> f64 {
    v as f64 / xy_scale(frame_no)
}

/// A stored x/y number back to the item's integer, refusing what does not fit.
pub(crate) fn xy_from_f64(v: f64, frame_no: u8, what: &str) -> Result<i32, String> {
    if !v.is_finite() {
        return Err(format!("{what} is not a finite number"));
    }
    if frame::is_global(frame_no) {
        let limit = if what.starts_with("lat") { 90.0 } else { 180.0 };
        if v.abs() > limit {
            return Err(format!("{what} {v} is outside -{limit}..{limit}"));
        }
    }
    let scaled = (v * xy_scale(frame_no)).round();
    if scaled < i32::MIN as f64 || scaled > i32::MAX as f64 {
        return Err(format!("{what} {v} does not fit the item's integer field"));
    }
    Ok(scaled as i32)
}

/// An `f32` as the shortest decimal `f64` that reads back to the same bits,
/// so files show `0.1` rather than `0.10000000149011612`.
pub(crate) fn f32_to_json(v: f32) -> f64 {
    let short: f64 = format!("{v}").parse().unwrap_or(v as f64);
    if (short as f32).to_bits() == v.to_bits() {
        short
    } else {
        v as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_from_extension() {
        assert_eq!(
            Format::from_path(Path::new("a.PLAN")).unwrap(),
            Format::Plan
        );
        assert_eq!(
            Format::from_path(Path::new("a.waypoints")).unwrap(),
            Format::Waypoints
        );
        assert_eq!(
            Format::from_path(Path::new("a.geojson")).unwrap(),
            Format::GeoJson
        );
        assert!(matches!(
            Format::from_path(Path::new("a.docx")),
            Err(FormatError::UnknownFormat(_))
        ));
        assert!(matches!(
            Format::from_path(Path::new("noext")),
            Err(FormatError::UnknownFormat(_))
        ));
    }

    #[test]
    fn write_text_is_whole_or_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.plan");
        write_text(&path, "old").unwrap();
        write_text(&path, "new text").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new text");
        // A write that cannot complete (the target is a directory) fails,
        // leaves no temporary file and does not touch the directory.
        let sub = dir.path().join("sub.plan");
        std::fs::create_dir(&sub).unwrap();
        assert!(matches!(write_text(&sub, "x"), Err(FormatError::Io { .. })));
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names.len(), 2, "{names:?}");
        assert!(sub.is_dir());
        // A missing directory is an error naming the file.
        let missing = dir.path().join("nope").join("b.plan");
        let e = write_text(&missing, "x").unwrap_err();
        assert!(e.to_string().contains("b.plan"), "{e}");
    }

    #[test]
    fn f32_shortest_is_exact() {
        for v in [0.1f32, 1.0 / 3.0, 1e-30, 3.4e38, -7.25, 0.0, -0.0] {
            assert_eq!((f32_to_json(v) as f32).to_bits(), v.to_bits());
        }
    }

    #[test]
    fn lat_lon_scaling_is_exact() {
        for x in [i32::MAX - 1, 570_512_345, -899_999_999, 1, 0] {
            let f = xy_to_f64(x, frame::GLOBAL_RELATIVE_ALT);
            if f.abs() <= 90.0 {
                assert_eq!(
                    xy_from_f64(f, frame::GLOBAL_RELATIVE_ALT, "lat").unwrap(),
                    x
                );
            }
        }
        assert!(xy_from_f64(91.0, frame::GLOBAL, "latitude").is_err());
    }
}
