//! GeoJSON (RFC 7946, `[longitude, latitude]` order): areas in, areas and
//! paths out.
//!
//! Reading takes every Polygon and MultiPolygon (in a FeatureCollection, a
//! Feature, a GeometryCollection or bare): the first ring of a polygon is
//! its exterior, the others its holes. Other geometries are ignored, so a
//! file this module wrote reads back as its area. Writing produces a
//! FeatureCollection with a `role` property on each feature: `area`,
//! `line`, `turn`, `path`, `start`.

use serde_json::{json, Value};

use super::layers::Layers;
use super::{FormatError, PlanFile};
use crate::geo::Geo;
use crate::survey::area::{open_ring, GeoArea, GeoPolygon};

/// Parse a GeoJSON file into its area.
pub fn from_str(text: &str) -> Result<PlanFile, FormatError> {
    let root: Value = serde_json::from_str(text)?;
    let mut polygons = Vec::new();
    collect(&root, "$", &mut polygons)?;
    Ok(PlanFile {
        area: (!polygons.is_empty()).then_some(GeoArea { polygons }),
        ..PlanFile::default()
    })
}

fn collect(v: &Value, at: &str, out: &mut Vec<GeoPolygon>) -> Result<(), FormatError> {
    let kind = v
        .get("type")
        .and_then(Value::as_str)
        .ok_or_else(|| FormatError::schema(format!("{at}: a GeoJSON object needs a \"type\"")))?;
    let coords = || {
        v.get("coordinates")
            .ok_or_else(|| FormatError::schema(format!("{at}: {kind} without \"coordinates\"")))
    };
    match kind {
        "FeatureCollection" => {
            let features = v
                .get("features")
                .and_then(Value::as_array)
                .ok_or_else(|| FormatError::schema(format!("{at}: no \"features\" array")))?;
            for (i, f) in features.iter().enumerate() {
                collect(f, &format!("{at}.features[{i}]"), out)?;
            }
        }
        "Feature" => match v.get("geometry") {
            Some(Value::Null) | None => {}
            Some(g) => collect(g, &format!("{at}.geometry"), out)?,
        },
        "GeometryCollection" => {
            let gs = v
                .get("geometries")
                .and_then(Value::as_array)
                .ok_or_else(|| FormatError::schema(format!("{at}: no \"geometries\" array")))?;
            for (i, g) in gs.iter().enumerate() {
                collect(g, &format!("{at}.geometries[{i}]"), out)?;
            }
        }
        "Polygon" => out.push(polygon(coords()?, &format!("{at}.coordinates"))?),
        "MultiPolygon" => {
            let ps = coords()?
                .as_array()
                .ok_or_else(|| FormatError::schema(format!("{at}.coordinates: not an array")))?;
            for (i, p) in ps.iter().enumerate() {
                out.push(polygon(p, &format!("{at}.coordinates[{i}]"))?);
            }
        }
        "Point" | "MultiPoint" | "LineString" | "MultiLineString" => {}
        other => {
            return Err(FormatError::schema(format!(
                "{at}: unknown GeoJSON type \"{other}\""
            )))
        }
    }
    Ok(())
}

fn polygon(v: &Value, at: &str) -> Result<GeoPolygon, FormatError> {
    let rings = v
        .as_array()
        .filter(|r| !r.is_empty())
        .ok_or_else(|| FormatError::schema(format!("{at}: a polygon needs at least one ring")))?;
    let mut rings = rings
        .iter()
        .enumerate()
        .map(|(i, r)| ring(r, &format!("{at}[{i}]")));
    let exterior = rings.next().unwrap_or_else(|| Ok(vec![]))?;
    Ok(GeoPolygon {
        exterior,
        holes: rings.collect::<Result<_, _>>()?,
    })
}

fn ring(v: &Value, at: &str) -> Result<Vec<Geo>, FormatError> {
    let pts = v
        .as_array()
        .ok_or_else(|| FormatError::schema(format!("{at}: a ring is an array of positions")))?;
    let ring: Vec<Geo> = pts
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let a = p.as_array().filter(|a| a.len() >= 2);
            let n = |k: usize| a.and_then(|a| a[k].as_f64());
            match (n(0), n(1)) {
                (Some(lon), Some(lat)) => Geo::checked(lat, lon, 0.0)
                    .map_err(|e| FormatError::schema(format!("{at}[{i}]: {e}"))),
                _ => Err(FormatError::schema(format!(
                    "{at}[{i}]: a position is [longitude, latitude]"
                ))),
            }
        })
        .collect::<Result<_, _>>()?;
    // An empty ring is no ring (KML has none to write); one with too few
    // vertices is the area validation's to name, with its place.
    if ring.is_empty() {
        return Err(FormatError::schema(format!("{at}: an empty ring")));
    }
    Ok(open_ring(ring))
}

fn pos(g: &Geo) -> Value {
    json!([g.lon_deg, g.lat_deg])
}

fn closed(r: &[Geo]) -> Vec<Value> {
    let mut v: Vec<Value> = r.iter().map(pos).collect();
    if let Some(first) = r.first() {
        v.push(pos(first));
    }
    v
}

fn feature(role: &str, geometry: Value, name: Option<&str>) -> Value {
    let mut props = json!({ "role": role });
    if let (Some(n), Some(o)) = (name, props.as_object_mut()) {
        o.insert("name".into(), json!(n));
    }
    json!({ "type": "Feature", "properties": props, "geometry": geometry })
}

/// Render the layers as a FeatureCollection.
pub fn layers_to_string(l: &Layers) -> Result<String, FormatError> {
    let mut features = Vec::new();
    if let Some(a) = &l.area {
        for p in &a.polygons {
            let mut rings = vec![closed(&p.exterior)];
            rings.extend(p.holes.iter().map(|h| closed(h)));
            features.push(feature(
                "area",
                json!({ "type": "Polygon", "coordinates": rings }),
                None,
            ));
        }
    }
    if !l.lines.is_empty() {
        let lines: Vec<Value> = l
            .lines
            .iter()
            .map(|[a, b]| json!([pos(a), pos(b)]))
            .collect();
        features.push(feature(
            "line",
            json!({ "type": "MultiLineString", "coordinates": lines }),
            None,
        ));
    }
    if !l.turns.is_empty() {
        let turns: Vec<Value> = l
            .turns
            .iter()
            .map(|t| Value::Array(t.iter().map(pos).collect()))
            .collect();
        features.push(feature(
            "turn",
            json!({ "type": "MultiLineString", "coordinates": turns }),
            None,
        ));
    }
    for (name, path) in &l.paths {
        features.push(feature(
            "path",
            json!({ "type": "LineString", "coordinates": path.iter().map(pos).collect::<Vec<_>>() }),
            Some(name),
        ));
    }
    if let Some(s) = &l.start {
        features.push(feature(
            "start",
            json!({ "type": "Point", "coordinates": pos(s) }),
            None,
        ));
    }
    let fc = json!({ "type": "FeatureCollection", "features": features });
    Ok(serde_json::to_string_pretty(&fc)? + "\n")
}

/// Render a plan file: its area and mission path.
pub fn to_string(p: &PlanFile) -> Result<String, FormatError> {
    layers_to_string(&Layers::from_plan(p))
}
