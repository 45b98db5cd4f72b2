//! The true bottom the echosounder sees, as water depth below the surface (m,
//! positive down) at a position of the local frame (m north, east of home).
//!
//! Two kinds: a built-in synthetic harbour (analytic, no file needed) and a
//! depth grid read from an ESRI ASCII grid file (`.asc`), interpolated
//! bilinearly. In the grid, x is east and y is north of home, m; values are
//! depths in m, positive down. NODATA cells are land (depth 0); outside the
//! grid the nearest edge value holds.

use std::path::Path;

/// The bottom of the simulated world.
#[derive(Debug, Clone, PartialEq)]
pub enum Seabed {
    Harbour(Harbour),
    Grid(DepthGrid),
}

impl Seabed {
    /// The built-in synthetic harbour.
    pub fn harbour() -> Self {
        Seabed::Harbour(Harbour::default())
    }

    /// Water depth at a local position, m (>= 0).
    pub fn depth_at(&self, north: f64, east: f64) -> f64 {
        match self {
            Seabed::Harbour(h) => h.depth_at(north, east),
            Seabed::Grid(g) => g.depth_at(north, east),
        }
    }
}

/// A synthetic harbour basin: a beach to the south shoaling to 0.5 m, a
/// sloping floor, a dredged fairway running east-west, a quay to the north
/// with dredged water along it, sand waves, and one wreck-like mound.
/// Everything is an analytic function of position, so a survey can be scored
/// exactly against it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Harbour {
    /// Depth at the beach line `north = beach_north_m`, m.
    pub beach_depth_m: f64,
    pub beach_north_m: f64,
    /// Floor depth reached at `north = 0`, m.
    pub floor_depth_m: f64,
    /// Fairway centre line (north, m), half width (m) and extra depth (m).
    pub fairway_north_m: f64,
    pub fairway_half_width_m: f64,
    pub fairway_extra_m: f64,
    /// Sand-wave amplitude (m) and wavelength along east (m).
    pub sand_wave_m: f64,
    pub sand_wave_length_m: f64,
    /// Mound centre (north, east), radius and height, m.
    pub mound: [f64; 4],
}

impl Default for Harbour {
    fn default() -> Self {
        Self {
            beach_depth_m: 0.5,
            beach_north_m: -300.0,
            floor_depth_m: 6.0,
            fairway_north_m: 80.0,
            fairway_half_width_m: 40.0,
            fairway_extra_m: 4.0,
            sand_wave_m: 0.15,
            sand_wave_length_m: 25.0,
            mound: [40.0, 60.0, 8.0, 2.0],
        }
    }
}

impl Harbour {
    pub fn depth_at(&self, north: f64, east: f64) -> f64 {
        // Linear slope from the beach to the floor, flat beyond.
        let s = ((north - self.beach_north_m) / (0.0 - self.beach_north_m)).clamp(0.0, 1.0);
        let mut d = self.beach_depth_m + s * (self.floor_depth_m - self.beach_depth_m);
        // Fairway: a smooth cos^2 trough.
        let f = (north - self.fairway_north_m) / self.fairway_half_width_m;
        if f.abs() < 1.0 {
            let c = (f * std::f64::consts::FRAC_PI_2).cos();
            d += self.fairway_extra_m * c * c;
        }
        d += self.sand_wave_m * (std::f64::consts::TAU * east / self.sand_wave_length_m).sin() * s;
        let [mn, me, r, h] = self.mound;
        let rr = ((north - mn).powi(2) + (east - me).powi(2)) / (r * r);
        if rr < 1.0 {
            d -= h * (1.0 - rr);
        }
        d.max(0.0)
    }
}

/// Largest grid accepted, cells (400 MB of depths).
pub const MAX_CELLS: usize = 50_000_000;

/// A regular depth grid.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthGrid {
    ncols: usize,
    nrows: usize,
    /// South-west corner of the south-west cell (east, north), m.
    xll: f64,
    yll: f64,
    cell: f64,
    /// Depths, row 0 is the SOUTH row (flipped from the file's north-first order).
    depth: Vec<f64>,
}

/// Why a depth grid file was refused.
#[derive(Debug, thiserror::Error)]
pub enum GridError {
    #[error("{path}: {err}")]
    Io { path: String, err: std::io::Error },
    #[error("{path}: line {line}: {reason}")]
    Format {
        path: String,
        line: usize,
        reason: String,
    },
}

impl DepthGrid {
    pub fn load(path: &Path) -> Result<Self, GridError> {
        let text = std::fs::read_to_string(path).map_err(|err| GridError::Io {
            path: path.display().to_string(),
            err,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses ESRI ASCII grid text: header keys `ncols`, `nrows`,
    /// `xllcorner` (or `xllcenter`), `yllcorner` (or `yllcenter`), `cellsize`,
    /// optional `NODATA_value`, then `nrows` lines of `ncols` depths, north row
    /// first.
    pub fn parse(text: &str, name: &str) -> Result<Self, GridError> {
        let err = |line: usize, reason: String| GridError::Format {
            path: name.to_string(),
            line,
            reason,
        };
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let mut hdr: [Option<f64>; 6] = [None; 6];
        let mut centre = false;
        let mut first_data: Option<(usize, &str)> = None;
        for (i, l) in lines.by_ref() {
            let mut it = l.split_whitespace();
            let key = it.next().unwrap_or("").to_ascii_lowercase();
            let slot = match key.as_str() {
                "ncols" => 0,
                "nrows" => 1,
                "xllcorner" => 2,
                "yllcorner" => 3,
                "xllcenter" => {
                    centre = true;
                    2
                }
                "yllcenter" => {
                    centre = true;
                    3
                }
                "cellsize" => 4,
                "nodata_value" => 5,
                _ => {
                    first_data = Some((i, l));
                    break;
                }
            };
            let v: f64 = it
                .next()
                .and_then(|s| s.parse().ok())
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| err(i + 1, format!("header `{key}` needs a number")))?;
            hdr[slot] = Some(v);
        }
        let names = ["ncols", "nrows", "xllcorner", "yllcorner", "cellsize"];
        for (k, n) in names.iter().enumerate() {
            if hdr[k].is_none() {
                return Err(err(1, format!("missing header `{n}`")));
            }
        }
        let count = |v: f64, n: &str| {
            if v >= 2.0 && v.fract() == 0.0 && v <= 100_000.0 {
                Ok(v as usize)
            } else {
                Err(err(
                    1,
                    format!("`{n}` must be a whole number 2..100000, got {v}"),
                ))
            }
        };
        let ncols = count(hdr[0].unwrap(), "ncols")?;
        let nrows = count(hdr[1].unwrap(), "nrows")?;
        if ncols * nrows > MAX_CELLS {
            return Err(err(
                1,
                format!("{ncols} x {nrows} cells is more than the {MAX_CELLS} allowed"),
            ));
        }
        let cell = hdr[4].unwrap();
        if cell <= 0.0 {
            return Err(err(1, format!("`cellsize` must be positive, got {cell}")));
        }
        let half = if centre { cell / 2.0 } else { 0.0 };
        let nodata = hdr[5];
        let mut depth = vec![0.0; ncols * nrows];
        let mut row = 0usize;
        let data = first_data.into_iter().chain(lines);
        for (i, l) in data {
            if row >= nrows {
                return Err(err(i + 1, format!("more than {nrows} data rows")));
            }
            let r = nrows - 1 - row;
            let mut n = 0;
            for tok in l.split_whitespace() {
                if n >= ncols {
                    return Err(err(i + 1, format!("expected {ncols} values, got more")));
                }
                let v: f64 = tok
                    .parse()
                    .ok()
                    .filter(|v: &f64| v.is_finite())
                    .ok_or_else(|| err(i + 1, format!("`{tok}` is not a number")))?;
                let v = if Some(v) == nodata { 0.0 } else { v };
                if v < 0.0 {
                    return Err(err(
                        i + 1,
                        format!("negative depth {v} (depths are positive down)"),
                    ));
                }
                depth[r * ncols + n] = v;
                n += 1;
            }
            if n != ncols {
                return Err(err(
                    i + 1,
                    format!("expected {ncols} values, got {n} (truncated row?)"),
                ));
            }
            row += 1;
        }
        if row != nrows {
            return Err(err(
                text.lines().count(),
                format!("file ends after {row} of {nrows} data rows (truncated?)"),
            ));
        }
        Ok(Self {
            ncols,
            nrows,
            xll: hdr[2].unwrap() - half,
            yll: hdr[3].unwrap() - half,
            cell,
            depth,
        })
    }

    /// Bilinear interpolation between cell centres; the edge value outside.
    pub fn depth_at(&self, north: f64, east: f64) -> f64 {
        let fx = ((east - self.xll) / self.cell - 0.5).clamp(0.0, (self.ncols - 1) as f64);
        let fy = ((north - self.yll) / self.cell - 0.5).clamp(0.0, (self.nrows - 1) as f64);
        if !(fx.is_finite() && fy.is_finite()) {
            return 0.0;
        }
        let (i0, j0) = (fx.floor() as usize, fy.floor() as usize);
        let i1 = (i0 + 1).min(self.ncols - 1);
        let j1 = (j0 + 1).min(self.nrows - 1);
        let (tx, ty) = (fx - i0 as f64, fy - j0 as f64);
        let at = |i: usize, j: usize| self.depth[j * self.ncols + i];
        let south = at(i0, j0) * (1.0 - tx) + at(i1, j0) * tx;
        let north_v = at(i0, j1) * (1.0 - tx) + at(i1, j1) * tx;
        south * (1.0 - ty) + north_v * ty
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(proptest::test_runner::Config {
            // Seeded: the same cases on every run.
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eabed),
            failure_persistence: None,
            ..proptest::test_runner::Config::default()
        })]
        /// Whatever the text, parsing returns and never panics; what it
        /// accepts interpolates to finite, non-negative depths.
        #[test]
        fn parsing_never_panics(cut in 0usize..GRID.len(), junk in "[ -~\n]{0,40}") {
            let text = format!("{}{}", &GRID[..cut], junk);
            if let Ok(g) = DepthGrid::parse(&text, "p.asc") {
                let d = g.depth_at(7.0, 3.0);
                prop_assert!(d.is_finite() && d >= 0.0);
            }
        }
    }

    #[test]
    fn a_huge_header_is_refused_before_allocating() {
        let e = DepthGrid::parse(
            "ncols 100000\nnrows 100000\nxllcorner 0\nyllcorner 0\ncellsize 1\n",
            "big.asc",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("more than"), "{e}");
    }

    const GRID: &str =
        "ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 10\nNODATA_value -9999\n\
                        4 5 6\n1 2 -9999\n";

    #[test]
    fn grid_is_read_north_row_first_and_interpolated() {
        let g = DepthGrid::parse(GRID, "g.asc").unwrap();
        // Cell centres: south row at north = 5 m: 1 2 0(land); north row at 15 m: 4 5 6.
        assert_eq!(g.depth_at(5.0, 5.0), 1.0);
        assert_eq!(g.depth_at(15.0, 25.0), 6.0);
        assert_eq!(g.depth_at(5.0, 25.0), 0.0);
        assert!((g.depth_at(10.0, 10.0) - 3.0).abs() < 1e-12);
        // Outside: the edge holds.
        assert_eq!(g.depth_at(-100.0, -100.0), 1.0);
    }

    #[test]
    fn a_truncated_file_is_refused_clearly() {
        let cut = &GRID[..GRID.len() - 9];
        let e = DepthGrid::parse(cut, "g.asc").unwrap_err().to_string();
        assert!(
            e.starts_with("g.asc: line 8:") && e.contains("truncated"),
            "{e}"
        );
        let e = DepthGrid::parse(&GRID[..GRID.len() - 10], "g.asc")
            .unwrap_err()
            .to_string();
        assert!(e.contains("ends after 1 of 2 data rows"), "{e}");
        let e = DepthGrid::parse("ncols 3\nnrows 2\n", "g.asc")
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing header `xllcorner`"), "{e}");
        let e = DepthGrid::parse(&GRID.replace("4 5 6", "4 x 6"), "g.asc")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 7") && e.contains("`x` is not a number"),
            "{e}"
        );
    }

    #[test]
    fn harbour_has_a_beach_a_fairway_and_a_mound() {
        let h = Harbour::default();
        assert!((h.depth_at(-300.0, 0.0) - 0.5).abs() < 1e-9);
        assert!((h.depth_at(80.0, 0.0) - 10.0).abs() < 1e-9);
        assert!(h.depth_at(40.0, 60.0) < h.depth_at(40.0, 75.0) - 1.5);
        assert!(h.depth_at(-1000.0, 0.0) >= 0.0);
    }
}
