//! An SVG picture of a plan: area (water blue, holes white), run lines,
//! turns, paths and the start point, north up, with a 100 m scale bar.

use std::fmt::Write as _;

use super::layers::Layers;
use super::{FormatError, PlanFile};
use crate::geo::{Geo, LocalFrame};
use crate::survey::area::{to_local, P2};

const WIDTH_PX: f64 = 1000.0;
const MARGIN_PX: f64 = 20.0;
const PATH_COLOURS: [&str; 6] = [
    "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];

/// Render the layers.
pub fn layers_to_string(l: &Layers) -> Result<String, FormatError> {
    let mut all: Vec<Geo> = Vec::new();
    if let Some(a) = &l.area {
        for p in &a.polygons {
            all.extend(&p.exterior);
        }
    }
    all.extend(l.lines.iter().flatten());
    all.extend(l.turns.iter().flatten());
    all.extend(l.paths.iter().flat_map(|(_, p)| p));
    let Some(origin) = all.first().copied() else {
        return Err(FormatError::schema("nothing to draw: no area and no path"));
    };
    let frame = LocalFrame::new(Geo::new(origin.lat_deg, origin.lon_deg, 0.0));
    let pts: Vec<P2> = all.iter().map(|g| to_local(&frame, *g)).collect();
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in &pts {
        x0 = x0.min(p[0]);
        y0 = y0.min(p[1]);
        x1 = x1.max(p[0]);
        y1 = y1.max(p[1]);
    }
    let span = (x1 - x0).max(y1 - y0).max(1.0);
    let scale = (WIDTH_PX - 2.0 * MARGIN_PX) / span;
    let height = (y1 - y0) * scale + 2.0 * MARGIN_PX + 30.0;
    let xy = |g: &Geo| {
        let p = to_local(&frame, *g);
        (
            MARGIN_PX + (p[0] - x0) * scale,
            MARGIN_PX + (y1 - p[1]) * scale,
        )
    };
    let poly = |r: &[Geo]| {
        r.iter()
            .map(|g| {
                let (x, y) = xy(g);
                format!("{x:.2},{y:.2}")
            })
            .collect::<Vec<_>>()
            .join(" ")
    };
    let mut s = String::new();
    let _ = writeln!(
        s,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{WIDTH_PX}\" height=\"{height:.0}\" viewBox=\"0 0 {WIDTH_PX} {height:.0}\">"
    );
    s.push_str("<rect width=\"100%\" height=\"100%\" fill=\"#f4f1e8\"/>\n");
    if let Some(a) = &l.area {
        for p in &a.polygons {
            let mut d = String::new();
            for r in std::iter::once(&p.exterior).chain(&p.holes) {
                let _ = write!(d, "M {} Z ", poly(r).replace(' ', " L "));
            }
            let _ = writeln!(
                s,
                "<path d=\"{d}\" fill=\"#bfe0f5\" fill-rule=\"evenodd\" stroke=\"#1f5f8b\" stroke-width=\"1.5\"/>"
            );
        }
    }
    for [a, b] in &l.lines {
        let ((ax, ay), (bx, by)) = (xy(a), xy(b));
        let _ = writeln!(
            s,
            "<line x1=\"{ax:.2}\" y1=\"{ay:.2}\" x2=\"{bx:.2}\" y2=\"{by:.2}\" stroke=\"#555\" stroke-width=\"0.8\" stroke-dasharray=\"4 3\"/>"
        );
    }
    for t in &l.turns {
        let _ = writeln!(
            s,
            "<polyline points=\"{}\" fill=\"none\" stroke=\"#ff7f0e\" stroke-width=\"1.2\"/>",
            poly(t)
        );
    }
    for (i, (name, p)) in l.paths.iter().enumerate() {
        let _ = writeln!(
            s,
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"1\" opacity=\"0.8\"><title>{}</title></polyline>",
            poly(p),
            PATH_COLOURS[i % PATH_COLOURS.len()],
            name.replace('&', "&amp;").replace('<', "&lt;")
        );
    }
    if let Some(st) = &l.start {
        let (x, y) = xy(st);
        let _ = writeln!(
            s,
            "<circle cx=\"{x:.2}\" cy=\"{y:.2}\" r=\"6\" fill=\"#2ca02c\" stroke=\"#000\"><title>start</title></circle>"
        );
    }
    let bar = 100.0 * scale;
    let yb = height - 15.0;
    let _ = writeln!(
        s,
        "<line x1=\"{MARGIN_PX}\" y1=\"{yb:.1}\" x2=\"{:.1}\" y2=\"{yb:.1}\" stroke=\"#000\" stroke-width=\"3\"/><text x=\"{:.1}\" y=\"{:.1}\" font-size=\"12\" font-family=\"sans-serif\">100 m</text>",
        MARGIN_PX + bar,
        MARGIN_PX + bar + 5.0,
        yb + 4.0
    );
    s.push_str("</svg>\n");
    Ok(s)
}

/// Render a plan file: its area and mission path.
pub fn plan_to_string(p: &PlanFile) -> Result<String, FormatError> {
    layers_to_string(&Layers::from_plan(p))
}
