//! KML (OGC 2.2) polygons: areas in, areas and paths out.
//!
//! Every `<Polygon>` is read: its `<outerBoundaryIs>` ring is the exterior,
//! each `<innerBoundaryIs>` ring a hole. Coordinates are `lon,lat[,alt]`
//! tuples separated by white space.

use std::fmt::Write as _;

use quick_xml::events::Event;
use quick_xml::Reader;

use super::layers::Layers;
use super::{FormatError, PlanFile};
use crate::geo::Geo;
use crate::survey::area::{open_ring, GeoArea, GeoPolygon};

/// Parse a KML file into its area.
pub fn from_str(text: &str) -> Result<PlanFile, FormatError> {
    let mut reader = Reader::from_str(text);
    let mut stack: Vec<Vec<u8>> = Vec::new();
    let mut polygons: Vec<GeoPolygon> = Vec::new();
    let mut current: Option<GeoPolygon> = None;
    let mut coords = String::new();
    loop {
        let pos = reader.buffer_position();
        let ev = reader
            .read_event()
            .map_err(|e| FormatError::Xml(format!("at byte {pos}: {e}")))?;
        match ev {
            Event::Start(e) => {
                let name = e.local_name().as_ref().to_vec();
                if name == b"Polygon" {
                    current = Some(GeoPolygon::default());
                }
                if name == b"coordinates" {
                    coords.clear();
                }
                stack.push(name);
            }
            Event::End(e) => {
                let name = e.local_name().as_ref().to_vec();
                if stack.last() != Some(&name) {
                    return Err(FormatError::Xml(format!(
                        "at byte {pos}: </{}> does not close the open element",
                        String::from_utf8_lossy(&name)
                    )));
                }
                stack.pop();
                if name == b"coordinates" {
                    if let Some(p) = current.as_mut() {
                        let ring = parse_coordinates(&coords)?;
                        let in_ = |tag: &[u8]| stack.iter().any(|s| s.as_slice() == tag);
                        if ring.is_empty() && in_(b"innerBoundaryIs") {
                            return Err(FormatError::schema(
                                "KML innerBoundaryIs ring without coordinates",
                            ));
                        }
                        if in_(b"innerBoundaryIs") {
                            p.holes.push(ring);
                        } else if in_(b"outerBoundaryIs") {
                            p.exterior = ring;
                        }
                    }
                }
                if name == b"Polygon" {
                    if let Some(p) = current.take() {
                        if p.exterior.is_empty() {
                            return Err(FormatError::schema(
                                "KML Polygon without an outerBoundaryIs ring",
                            ));
                        }
                        polygons.push(p);
                    }
                }
            }
            Event::Text(t) if stack.last().map(|s| s.as_slice()) == Some(b"coordinates") => {
                coords.push_str(&String::from_utf8_lossy(&t));
            }
            Event::CData(t) if stack.last().map(|s| s.as_slice()) == Some(b"coordinates") => {
                coords.push_str(&String::from_utf8_lossy(&t));
            }
            Event::Eof => break,
            _ => {}
        }
    }
    if !stack.is_empty() {
        return Err(FormatError::Xml(format!(
            "the file ends inside <{}>",
            String::from_utf8_lossy(stack.last().map(|s| s.as_slice()).unwrap_or_default())
        )));
    }
    Ok(PlanFile {
        area: (!polygons.is_empty()).then_some(GeoArea { polygons }),
        ..PlanFile::default()
    })
}

fn parse_coordinates(text: &str) -> Result<Vec<Geo>, FormatError> {
    let ring: Vec<Geo> = text
        .split_whitespace()
        .map(|tuple| {
            let mut it = tuple.split(',').map(str::parse::<f64>);
            match (it.next(), it.next()) {
                (Some(Ok(lon)), Some(Ok(lat))) => Geo::checked(lat, lon, 0.0)
                    .map_err(|e| FormatError::schema(format!("KML coordinate \"{tuple}\": {e}"))),
                _ => Err(FormatError::schema(format!(
                    "KML coordinate \"{tuple}\" is not lon,lat[,alt]"
                ))),
            }
        })
        .collect::<Result<_, _>>()?;
    Ok(open_ring(ring))
}

fn coord_text(r: &[Geo], close: bool) -> String {
    let mut s = String::new();
    for g in r.iter().chain(r.first().filter(|_| close)) {
        let _ = write!(s, "{},{},0 ", g.lon_deg, g.lat_deg);
    }
    s.trim_end().to_string()
}

/// Render the layers as a KML document.
pub fn layers_to_string(l: &Layers) -> Result<String, FormatError> {
    let mut s = String::from(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<kml xmlns=\"http://www.opengis.net/kml/2.2\">\n<Document>\n",
    );
    if let Some(a) = &l.area {
        for (i, p) in a.polygons.iter().enumerate() {
            let _ = write!(
                s,
                "<Placemark><name>area {i}</name><Polygon><outerBoundaryIs><LinearRing><coordinates>{}</coordinates></LinearRing></outerBoundaryIs>",
                coord_text(&p.exterior, true)
            );
            for h in &p.holes {
                let _ = write!(
                    s,
                    "<innerBoundaryIs><LinearRing><coordinates>{}</coordinates></LinearRing></innerBoundaryIs>",
                    coord_text(h, true)
                );
            }
            s.push_str("</Polygon></Placemark>\n");
        }
    }
    for (name, path) in &l.paths {
        let _ = writeln!(
            s,
            "<Placemark><name>{}</name><LineString><coordinates>{}</coordinates></LineString></Placemark>",
            xml_escape(name),
            coord_text(path, false)
        );
    }
    s.push_str("</Document>\n</kml>\n");
    Ok(s)
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Render a plan file: its area and mission path.
pub fn to_string(p: &PlanFile) -> Result<String, FormatError> {
    layers_to_string(&Layers::from_plan(p))
}
