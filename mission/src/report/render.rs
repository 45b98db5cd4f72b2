//! The report's files as bytes: the ESRI ASCII grid, the XYZ CSV, the
//! soundings, metrics.json, the SVG pictures (written by hand: cells merged
//! into runs per row and one path per colour, so 60 000 cells stay well
//! under a megabyte) and index.html. Every number is printed with fixed
//! decimals, so the same inputs give the same bytes.

use std::fmt::Write;

use super::grid::{DepthGrid, Lattice};
use super::{Computed, ReportInput, Summary};
use crate::survey::area::{to_geo, to_local, Area, P2};

/// NODATA in the ASCII grid.
pub const NODATA: &str = "-9999";

/// Every file of the report, by name.
pub fn files(input: &ReportInput, c: &Computed) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = Vec::new();
    let mut add = |name: &str, text: String| out.push((name.to_string(), text.into_bytes()));
    let has_area = c.area.is_some();
    add("depth.asc", asc(&c.grid, has_area));
    add("depth.xyz.csv", xyz(c, has_area));
    add("soundings.csv", soundings(input));
    add("depth.svg", depth_svg(input, c));
    add("coverage.svg", coverage_svg(c));
    if let Some(e) = &c.errors {
        add("error.svg", error_svg(c, e));
        add("error-histogram.svg", histogram_svg(e));
    }
    let json = serde_json::to_string_pretty(&c.summary).expect("a summary serialises") + "\n";
    add("metrics.json", json);
    let names: Vec<String> = out.iter().map(|(n, _)| n.clone()).collect();
    out.push((
        "index.html".to_string(),
        html(input, c, &names).into_bytes(),
    ));
    out
}

/// The ESRI ASCII grid: north row first, NODATA where unsounded or outside
/// the area.
pub fn asc(g: &DepthGrid, has_area: bool) -> String {
    let l = &g.lattice;
    let mut s = String::with_capacity(l.len() * 8 + 200);
    let _ = writeln!(s, "ncols {}", l.cols);
    let _ = writeln!(s, "nrows {}", l.rows);
    let _ = writeln!(s, "xllcorner {:.3}", l.xll);
    let _ = writeln!(s, "yllcorner {:.3}", l.yll);
    let _ = writeln!(s, "cellsize {:.3}", l.cell);
    let _ = writeln!(s, "NODATA_value {NODATA}");
    for row in (0..l.rows).rev() {
        for col in 0..l.cols {
            if col > 0 {
                s.push(' ');
            }
            match g.shown(row * l.cols + col, has_area) {
                Some(d) => {
                    let _ = write!(s, "{d:.3}");
                }
                None => s.push_str(NODATA),
            }
        }
        s.push('\n');
    }
    s
}

/// `lat,lon,depth_m` per sounded cell centre, south row first.
pub fn xyz(c: &Computed, has_area: bool) -> String {
    let g = &c.grid;
    let mut s = String::from("lat,lon,depth_m\n");
    for i in 0..g.lattice.len() {
        if let Some(d) = g.shown(i, has_area) {
            let p = to_geo(&c.frame, g.lattice.centre_of(i));
            let _ = writeln!(s, "{:.7},{:.7},{d:.3}", p.lat_deg, p.lon_deg);
        }
    }
    s
}

/// The soundings mapped, in the sounding log's format.
fn soundings(input: &ReportInput) -> String {
    let mut s = String::with_capacity(input.soundings.len() * 64);
    s.push_str(crate::sounding::HEADER);
    s.push('\n');
    for x in &input.soundings {
        s.push_str(&x.to_line());
        s.push('\n');
    }
    s
}

/// Colours of the boats' tracks.
const BOAT_COLOURS: [&str; 8] = [
    "#e6194b", "#111111", "#f58231", "#911eb4", "#3cb44b", "#f032e6", "#800000", "#000075",
];

/// A ramp through `stops` at `t` in 0..1, as `#rrggbb`.
fn ramp(stops: &[[u8; 3]], t: f64) -> String {
    let t = t.clamp(0.0, 1.0) * (stops.len() - 1) as f64;
    let i = (t.floor() as usize).min(stops.len() - 2);
    let f = t - i as f64;
    let c: Vec<u8> = (0..3)
        .map(|k| {
            let a = f64::from(stops[i][k]);
            let b = f64::from(stops[i + 1][k]);
            (a + (b - a) * f).round() as u8
        })
        .collect();
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

/// Shallow (light) to deep (dark blue).
const DEPTH_STOPS: [[u8; 3]; 5] = [
    [253, 231, 37],
    [94, 201, 98],
    [33, 145, 140],
    [59, 82, 139],
    [68, 1, 84],
];
/// Negative (blue) through zero (white) to positive (red).
const ERROR_STOPS: [[u8; 3]; 3] = [[33, 102, 172], [247, 247, 247], [178, 24, 43]];

/// How many colour classes a map has.
const CLASSES: usize = 32;

/// The scale of a map picture: pixels per cell.
fn px_per_cell(l: &Lattice) -> f64 {
    let s = 760.0 / (l.cols.max(l.rows) as f64);
    // Quantised so that the picture's numbers are short.
    (s * 100.0).floor().clamp(10.0, 1200.0) / 100.0
}

/// A map picture: `class_of` gives each cell its colour index in
/// `colours` (None: not drawn), `overlay` is drawn on top in cell units
/// (x right, y down from the north-west corner), `legend` to the right.
struct MapPicture<'a> {
    lattice: &'a Lattice,
    colours: Vec<String>,
    overlay: String,
    legend: String,
    title: String,
}

impl MapPicture<'_> {
    fn render(&self, class_of: impl Fn(usize) -> Option<usize>) -> String {
        let l = self.lattice;
        let s = px_per_cell(l);
        let (w, h) = (l.cols as f64 * s, l.rows as f64 * s);
        let legend_w = 230.0;
        let total_w = w + legend_w + 20.0;
        let total_h = (h + 40.0).max(360.0);
        let mut paths: Vec<String> = vec![String::new(); self.colours.len()];
        for row_from_top in 0..l.rows {
            let row = l.rows - 1 - row_from_top;
            let mut col = 0;
            while col < l.cols {
                let k = class_of(row * l.cols + col);
                let start = col;
                while col < l.cols && class_of(row * l.cols + col) == k {
                    col += 1;
                }
                if let Some(k) = k {
                    let _ = write!(
                        paths[k],
                        "M{start} {row_from_top}h{}v1h-{}z",
                        col - start,
                        col - start
                    );
                }
            }
        }
        let mut out = String::new();
        let _ = writeln!(
            out,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{total_w:.0}\" height=\"{total_h:.0}\" \
             viewBox=\"0 0 {total_w:.0} {total_h:.0}\" font-family=\"sans-serif\" font-size=\"12\">"
        );
        let _ = writeln!(out, "<title>{}</title>", esc(&self.title));
        let _ = writeln!(
            out,
            "<rect x=\"0\" y=\"0\" width=\"{total_w:.0}\" height=\"{total_h:.0}\" fill=\"#ffffff\"/>"
        );
        let _ = writeln!(
            out,
            "<g transform=\"translate(10 30) scale({s})\" shape-rendering=\"crispEdges\">"
        );
        let _ = writeln!(
            out,
            "<rect x=\"0\" y=\"0\" width=\"{}\" height=\"{}\" fill=\"#eeeeee\"/>",
            l.cols, l.rows
        );
        for (k, p) in paths.iter().enumerate() {
            if !p.is_empty() {
                let _ = writeln!(out, "<path fill=\"{}\" d=\"{p}\"/>", self.colours[k]);
            }
        }
        out.push_str("</g>\n");
        // Tracks and outlines beyond the grid are cut at its edge.
        let _ = writeln!(
            out,
            "<clipPath id=\"grid\"><rect x=\"0\" y=\"0\" width=\"{}\" height=\"{}\"/></clipPath>",
            l.cols, l.rows
        );
        let _ = writeln!(
            out,
            "<g transform=\"translate(10 30) scale({s})\" fill=\"none\" stroke-linejoin=\"round\">\n\
             <g clip-path=\"url(#grid)\">"
        );
        out.push_str(&self.overlay);
        out.push_str("</g>\n</g>\n");
        let _ = writeln!(
            out,
            "<text x=\"10\" y=\"18\" font-size=\"14\">{}</text>",
            esc(&self.title)
        );
        let _ = writeln!(out, "<g transform=\"translate({:.0} 30)\">", w + 30.0);
        out.push_str(&self.legend);
        out.push_str("</g>\n</svg>\n");
        out
    }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A local point in a picture's cell units.
fn to_pic(l: &Lattice, p: P2) -> (f64, f64) {
    (
        (p[0] - l.xll) / l.cell,
        l.rows as f64 - (p[1] - l.yll) / l.cell,
    )
}

fn ring_path(l: &Lattice, r: &[P2]) -> String {
    let mut d = String::new();
    for (k, p) in r.iter().enumerate() {
        let (x, y) = to_pic(l, *p);
        let _ = write!(d, "{}{x:.2} {y:.2}", if k == 0 { "M" } else { "L" });
    }
    d.push('z');
    d
}

/// The area's outline, holes included.
fn outline(l: &Lattice, area: Option<&Area>) -> String {
    let Some(a) = area else {
        return String::new();
    };
    let mut d = String::new();
    for p in a.polygons() {
        d.push_str(&ring_path(l, &p.exterior));
        for h in &p.holes {
            d.push_str(&ring_path(l, h));
        }
    }
    format!(
        "<path d=\"{d}\" stroke=\"#000000\" stroke-width=\"2\" vector-effect=\"non-scaling-stroke\"/>\n"
    )
}

/// A colour bar from `lo` to `hi` with five labels.
fn colour_bar(title: &str, colours: &[String], lo: f64, hi: f64, unit: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "<text x=\"0\" y=\"10\">{}</text>", esc(title));
    let n = colours.len();
    let bar_h = 200.0;
    for (k, c) in colours.iter().enumerate() {
        let y = 20.0 + bar_h * k as f64 / n as f64;
        let _ = writeln!(
            s,
            "<rect x=\"0\" y=\"{y:.2}\" width=\"20\" height=\"{:.2}\" fill=\"{c}\"/>",
            bar_h / n as f64 + 0.5
        );
    }
    for j in 0..=4 {
        let t = j as f64 / 4.0;
        let v = lo + (hi - lo) * t;
        let _ = writeln!(
            s,
            "<text x=\"26\" y=\"{:.1}\">{v:.2} {unit}</text>",
            20.0 + bar_h * t + 4.0
        );
    }
    s
}

fn depth_svg(input: &ReportInput, c: &Computed) -> String {
    let l = &c.grid.lattice;
    let has_area = c.area.is_some();
    let lo = c.summary.depth_min_m.unwrap_or(0.0);
    let hi = c.summary.depth_max_m.unwrap_or(1.0).max(lo + 1e-3);
    let colours: Vec<String> = (0..CLASSES)
        .map(|k| ramp(&DEPTH_STOPS, (k as f64 + 0.5) / CLASSES as f64))
        .collect();
    let mut overlay = outline(l, c.area.as_ref());
    let mut legend = colour_bar("depth", &colours, lo, hi, "m");
    let mut boats: Vec<&super::BoatFigures> =
        input.boats.iter().filter(|b| b.track.len() > 1).collect();
    boats.sort_by_key(|b| b.system_id);
    for (k, b) in boats.iter().enumerate() {
        let colour = BOAT_COLOURS[k % BOAT_COLOURS.len()];
        let mut pts = String::new();
        let mut last = (f64::NAN, f64::NAN);
        for (_, g) in &b.track {
            let (x, y) = to_pic(l, to_local(&c.frame, *g));
            // Points closer than a cell add nothing to the picture.
            if (x - last.0).hypot(y - last.1) < 1.0 {
                continue;
            }
            last = (x, y);
            let _ = write!(pts, "{x:.2},{y:.2} ");
        }
        let _ = writeln!(
            overlay,
            "<polyline points=\"{}\" stroke=\"{colour}\" stroke-width=\"1\" \
             vector-effect=\"non-scaling-stroke\" opacity=\"0.6\"/>",
            pts.trim_end()
        );
        let y = 260.0 + 18.0 * k as f64;
        let _ = writeln!(
            legend,
            "<line x1=\"0\" y1=\"{y:.0}\" x2=\"20\" y2=\"{y:.0}\" stroke=\"{colour}\" stroke-width=\"3\"/>\
             <text x=\"26\" y=\"{:.0}\">boat {}</text>",
            y + 4.0,
            b.system_id
        );
    }
    let pic = MapPicture {
        lattice: l,
        colours,
        overlay,
        legend,
        title: format!("Depth, {:.2} m cells", l.cell),
    };
    pic.render(|i| {
        let d = c.grid.shown(i, has_area)?;
        let t = (d - lo) / (hi - lo);
        Some(((t * CLASSES as f64) as usize).min(CLASSES - 1))
    })
}

fn coverage_svg(c: &Computed) -> String {
    let l = &c.grid.lattice;
    let cov = &c.coverage;
    let colours = vec![
        "#7fbf7b".to_string(),
        "#d7191c".to_string(),
        "#8c0008".to_string(),
    ];
    let mut overlay = outline(l, c.area.as_ref());
    if let Some(centre) = super::grid::cells_centre(l, &c.frame, &cov.largest) {
        let (x, y) = to_pic(l, to_local(&c.frame, centre));
        let _ = writeln!(
            overlay,
            "<circle cx=\"{x:.2}\" cy=\"{y:.2}\" r=\"{:.2}\" stroke=\"#0000ff\" stroke-width=\"2\" \
             vector-effect=\"non-scaling-stroke\"/>",
            4.0_f64.max((cov.largest.len() as f64).sqrt())
        );
    }
    let mut legend = String::new();
    let rows = [(0, "sounded"), (1, "gap"), (2, "largest gap (circled)")];
    for (k, (ci, name)) in rows.iter().enumerate() {
        let y = 20.0 * k as f64;
        let _ = writeln!(
            legend,
            "<rect x=\"0\" y=\"{y:.0}\" width=\"16\" height=\"16\" fill=\"{}\"/>\
             <text x=\"22\" y=\"{:.0}\">{name}</text>",
            colours[*ci],
            y + 12.0
        );
    }
    let _ = writeln!(
        legend,
        "<text x=\"0\" y=\"80\">coverage {:.2} % of the {}</text>\
         <text x=\"0\" y=\"98\">{} gap cells, {:.0} m²</text>",
        c.summary.coverage_percent, c.summary.coverage_of, cov.gap_cells, c.summary.gap_area_m2
    );
    let largest: std::collections::HashSet<usize> = cov.largest.iter().copied().collect();
    let pic = MapPicture {
        lattice: l,
        colours,
        overlay,
        legend,
        title: "Coverage: cells within half a swath of a sounding".to_string(),
    };
    pic.render(|i| {
        if largest.contains(&i) {
            Some(2)
        } else if cov.gap[i] {
            Some(1)
        } else if c.grid.inside[i] && c.grid.depth[i].is_some() {
            Some(0)
        } else {
            None
        }
    })
}

/// The symmetric range of an error picture: the largest |e|, rounded up.
fn error_range(e: &super::grid::Errors) -> f64 {
    let m = if e.max_abs.is_finite() {
        e.max_abs
    } else {
        0.0
    };
    ((m * 100.0).ceil() / 100.0).max(0.01)
}

fn error_svg(c: &Computed, e: &super::grid::Errors) -> String {
    let l = &c.grid.lattice;
    let r = error_range(e);
    let n = 17;
    let colours: Vec<String> = (0..n)
        .map(|k| ramp(&ERROR_STOPS, (k as f64 + 0.5) / n as f64))
        .collect();
    let legend = colour_bar("grid - truth", &colours, -r, r, "m");
    let pic = MapPicture {
        lattice: l,
        colours,
        overlay: outline(l, c.area.as_ref()),
        legend,
        title: format!("Depth error against the truth: RMS {:.3} m", e.rms),
    };
    pic.render(|i| {
        let v = e.per_cell[i]?;
        let t = (v + r) / (2.0 * r);
        Some(((t * n as f64) as usize).min(n - 1))
    })
}

fn histogram_svg(e: &super::grid::Errors) -> String {
    let r = error_range(e);
    let bins = 40;
    let mut counts = vec![0usize; bins];
    for v in e.per_cell.iter().flatten() {
        let k = (((v + r) / (2.0 * r)) * bins as f64) as isize;
        counts[k.clamp(0, bins as isize - 1) as usize] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(0).max(1);
    let (w, h, x0, y0) = (600.0, 300.0, 60.0, 30.0);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{:.0}\" height=\"{:.0}\" \
         viewBox=\"0 0 {:.0} {:.0}\" font-family=\"sans-serif\" font-size=\"12\">",
        w + x0 + 20.0,
        h + y0 + 50.0,
        w + x0 + 20.0,
        h + y0 + 50.0
    );
    let _ = writeln!(s, "<title>Depth error histogram</title>");
    let _ = writeln!(
        s,
        "<rect x=\"0\" y=\"0\" width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>"
    );
    let _ = writeln!(
        s,
        "<text x=\"{x0}\" y=\"18\" font-size=\"14\">Grid minus truth, {} cells: RMS {:.3} m, p95 {:.3} m, mean {:.3} m</text>",
        e.count, e.rms, e.p95_abs, e.mean
    );
    let bw = w / bins as f64;
    for (k, &n) in counts.iter().enumerate() {
        let bh = h * n as f64 / top as f64;
        let _ = writeln!(
            s,
            "<rect x=\"{:.2}\" y=\"{:.2}\" width=\"{:.2}\" height=\"{bh:.2}\" fill=\"#4575b4\"/>",
            x0 + k as f64 * bw,
            y0 + h - bh,
            bw - 1.0
        );
    }
    let _ = writeln!(
        s,
        "<line x1=\"{x0}\" y1=\"{:.0}\" x2=\"{:.0}\" y2=\"{:.0}\" stroke=\"#000000\"/>",
        y0 + h,
        x0 + w,
        y0 + h
    );
    for j in 0..=4 {
        let t = j as f64 / 4.0;
        let _ = writeln!(
            s,
            "<text x=\"{:.1}\" y=\"{:.0}\" text-anchor=\"middle\">{:.3}</text>",
            x0 + w * t,
            y0 + h + 16.0,
            -r + 2.0 * r * t
        );
    }
    let _ = writeln!(
        s,
        "<text x=\"{:.0}\" y=\"{:.0}\" text-anchor=\"middle\">error, m</text>\
         <text x=\"4\" y=\"{:.0}\">{top}</text><text x=\"4\" y=\"{:.0}\">0</text>",
        x0 + w / 2.0,
        y0 + h + 36.0,
        y0 + 10.0,
        y0 + h
    );
    s.push_str("</svg>\n");
    s
}

fn opt(v: Option<f64>, decimals: usize, unit: &str) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.decimals$}{unit}"),
        _ => "—".to_string(),
    }
}

/// A share 0..1 as a percentage.
fn percent(v: Option<f64>) -> String {
    opt(v.map(|x| 100.0 * x), 2, " %")
}

fn headline_rows(s: &Summary) -> Vec<(&'static str, String)> {
    let yes_no = |b: Option<bool>| match b {
        Some(true) => "yes".to_string(),
        Some(false) => "no".to_string(),
        None => "—".to_string(),
    };
    vec![
        ("boats", s.boats.to_string()),
        (
            "soundings (healthy)",
            format!("{} ({})", s.soundings, s.soundings_healthy),
        ),
        (
            "coverage",
            format!("{:.2} % of the {}", s.coverage_percent, s.coverage_of),
        ),
        (
            "gaps",
            format!("{} cells, {:.0} m²", s.gap_cells, s.gap_area_m2),
        ),
        (
            "largest gap",
            match (s.largest_gap_lat, s.largest_gap_lon) {
                (Some(la), Some(lo)) => format!(
                    "{} cells, {:.0} m², centre {la:.7}, {lo:.7}",
                    s.largest_gap_cells, s.largest_gap_area_m2
                ),
                _ => "—".to_string(),
            },
        ),
        ("area", opt(s.area_m2, 0, " m²")),
        (
            "depth range",
            match (s.depth_min_m, s.depth_max_m) {
                (Some(a), Some(b)) => format!("{a:.2} – {b:.2} m"),
                _ => "—".to_string(),
            },
        ),
        ("depth RMS error", opt(s.depth_rms_error_m, 3, " m")),
        ("depth p95 |error|", opt(s.depth_p95_error_m, 3, " m")),
        ("depth max |error|", opt(s.depth_max_error_m, 3, " m")),
        (
            "depth mean error (bias)",
            opt(s.depth_mean_error_m, 3, " m"),
        ),
        ("formation RMS error", opt(s.formation_rms_m, 2, " m")),
        (
            "closest approach of two boats",
            opt(s.min_separation_m, 2, " m"),
        ),
        ("safety radius", opt(s.safety_radius_m, 2, " m")),
        ("cross-track RMS", opt(s.cross_track_rms_m, 2, " m")),
        (
            "farthest outside the area (truth)",
            opt(s.outside_max_m, 2, " m"),
        ),
        ("time outside the area (truth)", percent(s.outside_share)),
        (
            "fence breaches",
            s.fence_breaches.map_or("—".to_string(), |n| n.to_string()),
        ),
        ("survey time (boats' clock)", opt(s.sim_time_s, 1, " s")),
        ("wall time", opt(s.wall_time_s, 1, " s")),
        ("completed", yes_no(s.completed)),
        (
            "grid",
            format!(
                "{} × {} cells of {:.2} m (swath {:.2} m / 4), draft {:.2} m",
                s.grid_cols, s.grid_rows, s.cell_m, s.swath_m, s.draft_m
            ),
        ),
        (
            "frame origin",
            format!(
                "{:.7}, {:.7} (x east, y north, m; lower left corner {:.3}, {:.3})",
                s.origin_lat, s.origin_lon, s.xllcorner, s.yllcorner
            ),
        ),
    ]
}

fn html(input: &ReportInput, c: &Computed, names: &[String]) -> String {
    let s = &c.summary;
    let mut h = String::new();
    h.push_str(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <title>Survey report</title>\n<style>\n\
         body { font-family: sans-serif; margin: 2em; color: #222; max-width: 1100px; }\n\
         table { border-collapse: collapse; margin: 1em 0; }\n\
         th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: left; }\n\
         td.n { text-align: right; font-variant-numeric: tabular-nums; }\n\
         img { max-width: 100%; border: 1px solid #ddd; margin: 0.5em 0; }\n\
         .note { color: #555; }\n pre { background: #f4f4f4; padding: 0.5em; white-space: pre-wrap; }\n\
         </style>\n</head>\n<body>\n<h1>Survey report</h1>\n",
    );
    let _ = writeln!(h, "<h2>Source</h2>\n<pre>{}</pre>", esc(&input.source));
    if c.area.is_none() {
        h.push_str(
            "<p class=\"note\">No area was given: the grid covers the soundings' extent, and \
             coverage is the share of the soundings' bounding box that is sounded, not of a \
             surveyed area.</p>\n",
        );
    }
    h.push_str("<h2>Figures</h2>\n<table>\n");
    for (k, v) in headline_rows(s) {
        let _ = writeln!(h, "<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(&v));
    }
    h.push_str("</table>\n");
    h.push_str(
        "<h2>Boats</h2>\n<table>\n<tr><th>system id</th><th>soundings</th><th>healthy</th>\
                <th>track points</th><th>distance</th><th>energy</th><th>cross-track RMS</th>\
                <th>cross-track max</th><th>formation RMS</th><th>formation p95</th>\
                <th>farthest outside</th><th>time outside</th><th>fence breaches</th></tr>\n",
    );
    for b in &s.per_boat {
        let _ = writeln!(
            h,
            "<tr><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td>\
             <td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td>\
             <td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td>\
             <td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td>\
             <td class=\"n\">{}</td></tr>",
            b.system_id,
            b.soundings,
            b.soundings_healthy,
            b.track_points,
            opt(b.distance_m, 0, " m"),
            opt(b.energy_wh, 1, " Wh"),
            opt(b.cross_track_rms_m, 2, " m"),
            opt(b.cross_track_max_m, 2, " m"),
            opt(b.formation_rms_m, 2, " m"),
            opt(b.formation_p95_m, 2, " m"),
            opt(b.outside_max_m, 2, " m"),
            percent(b.outside_share),
            b.fence_breaches.map_or("—".to_string(), |n| n.to_string()),
        );
    }
    h.push_str("</table>\n<h2>Pictures</h2>\n");
    let pictures = [
        ("depth.svg", "Depth map with the boats' tracks"),
        ("coverage.svg", "Coverage and gaps"),
        ("error.svg", "Depth error against the truth"),
        ("error-histogram.svg", "Histogram of the depth error"),
    ];
    for (file, alt) in pictures {
        if names.iter().any(|n| n == file) {
            let _ = writeln!(
                h,
                "<figure><img src=\"{file}\" alt=\"{alt}\"><figcaption>{alt}</figcaption></figure>"
            );
        }
    }
    h.push_str("<h2>Files</h2>\n<ul>\n");
    let about = |n: &str| {
        match n {
        "depth.asc" => "depth grid, ESRI ASCII, local frame metres (x east, y north of the origin above), NODATA -9999",
        "depth.xyz.csv" => "lat, lon, depth per sounded cell centre",
        "soundings.csv" => "the soundings mapped (sounding log format)",
        "metrics.json" => "the figures above, machine-readable (null: not known)",
        "depth.svg" => "depth map",
        "coverage.svg" => "coverage map",
        "error.svg" => "error map",
        "error-histogram.svg" => "error histogram",
        _ => "",
    }
    };
    for n in names {
        let _ = writeln!(h, "<li><a href=\"{n}\">{n}</a>: {}</li>", esc(about(n)));
    }
    h.push_str("</ul>\n");
    let _ = writeln!(
        h,
        "<p class=\"note\">A cell is sounded when a healthy sounding lies within half a swath \
         of its centre; its depth is a weighted plane fit of the reduced depths within one \
         swath. Frame origin {:.7}, {:.7}.</p>",
        s.origin_lat, s.origin_lon
    );
    h.push_str("</body>\n</html>\n");
    h
}
