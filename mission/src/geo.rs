//! WGS84 geodesy: geodetic coordinates to a local north-east-down frame and back.
//!
//! The conversion goes through Earth-centred Earth-fixed (ECEF) coordinates
//! with the full ellipsoid, so it is exact to well under a millimetre at any
//! distance from the origin (no flat-earth approximation). Altitude is height
//! above the ellipsoid; the NED `down` axis is the origin's ellipsoid normal.

/// WGS84 semi-major axis, m.
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// First eccentricity squared.
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// A geodetic position: degrees, degrees, metres above the ellipsoid.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Geo {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

/// A position in a local frame: metres north, east and down of the origin.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ned {
    pub north: f64,
    pub east: f64,
    pub down: f64,
}

/// Why a geodetic coordinate was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum GeoError {
    #[error("latitude {0} deg is outside -90..90")]
    Latitude(f64),
    #[error("longitude {0} deg is outside -180..180")]
    Longitude(f64),
    #[error("coordinate is not a finite number")]
    NotFinite,
}

impl Geo {
    pub const fn new(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Self {
        Self {
            lat_deg,
            lon_deg,
            alt_m,
        }
    }

    /// A checked constructor: latitude within +-90, longitude within +-180, all finite.
    pub fn checked(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Result<Self, GeoError> {
        if !(lat_deg.is_finite() && lon_deg.is_finite() && alt_m.is_finite()) {
            return Err(GeoError::NotFinite);
        }
        if !(-90.0..=90.0).contains(&lat_deg) {
            return Err(GeoError::Latitude(lat_deg));
        }
        if !(-180.0..=180.0).contains(&lon_deg) {
            return Err(GeoError::Longitude(lon_deg));
        }
        Ok(Self::new(lat_deg, lon_deg, alt_m))
    }

    /// From MAVLink's integer degrees * 1e7.
    pub fn from_e7(lat_e7: i32, lon_e7: i32, alt_m: f64) -> Self {
        Self::new(lat_e7 as f64 * 1e-7, lon_e7 as f64 * 1e-7, alt_m)
    }

    /// To MAVLink's integer degrees * 1e7 (rounded to nearest).
    pub fn to_e7(&self) -> (i32, i32) {
        (
            (self.lat_deg * 1e7).round() as i32,
            (self.lon_deg * 1e7).round() as i32,
        )
    }

    /// ECEF coordinates in metres.
    pub fn to_ecef(&self) -> [f64; 3] {
        let (slat, clat) = self.lat_deg.to_radians().sin_cos();
        let (slon, clon) = self.lon_deg.to_radians().sin_cos();
        let n = WGS84_A / (1.0 - WGS84_E2 * slat * slat).sqrt();
        [
            (n + self.alt_m) * clat * clon,
            (n + self.alt_m) * clat * slon,
            (n * (1.0 - WGS84_E2) + self.alt_m) * slat,
        ]
    }

    /// From ECEF coordinates, by Bowring's initial guess refined with Newton
    /// iterations on the latitude (converges to below 1e-12 rad in three steps).
    pub fn from_ecef(p: [f64; 3]) -> Self {
        let [x, y, z] = p;
        let lon = y.atan2(x);
        let r = x.hypot(y);
        let b = WGS84_A * (1.0 - WGS84_F);
        let ep2 = (WGS84_A * WGS84_A - b * b) / (b * b);
        // Bowring's formula as the starting point.
        let theta = (z * WGS84_A).atan2(r * b);
        let (st, ct) = theta.sin_cos();
        let mut lat = (z + ep2 * b * st.powi(3)).atan2(r - WGS84_E2 * WGS84_A * ct.powi(3));
        for _ in 0..3 {
            let s = lat.sin();
            let n = WGS84_A / (1.0 - WGS84_E2 * s * s).sqrt();
            lat = (z + WGS84_E2 * n * s).atan2(r);
        }
        let (slat, clat) = lat.sin_cos();
        let n = WGS84_A / (1.0 - WGS84_E2 * slat * slat).sqrt();
        let alt = if clat.abs() > 1e-9 {
            r / clat - n
        } else {
            z.abs() - n * (1.0 - WGS84_E2)
        };
        Self::new(lat.to_degrees(), lon.to_degrees(), alt)
    }
}

/// A local NED tangent frame anchored at an origin (usually home).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    origin: Geo,
    origin_ecef: [f64; 3],
    /// Rows: north, east, down unit vectors in ECEF.
    rot: [[f64; 3]; 3],
}

impl LocalFrame {
    pub fn new(origin: Geo) -> Self {
        let (slat, clat) = origin.lat_deg.to_radians().sin_cos();
        let (slon, clon) = origin.lon_deg.to_radians().sin_cos();
        let rot = [
            [-slat * clon, -slat * slon, clat],
            [-slon, clon, 0.0],
            [-clat * clon, -clat * slon, -slat],
        ];
        Self {
            origin,
            origin_ecef: origin.to_ecef(),
            rot,
        }
    }

    pub fn origin(&self) -> Geo {
        self.origin
    }

    pub fn to_ned(&self, g: Geo) -> Ned {
        let p = g.to_ecef();
        let d = [
            p[0] - self.origin_ecef[0],
            p[1] - self.origin_ecef[1],
            p[2] - self.origin_ecef[2],
        ];
        let r = &self.rot;
        Ned {
            north: r[0][0] * d[0] + r[0][1] * d[1] + r[0][2] * d[2],
            east: r[1][0] * d[0] + r[1][1] * d[1] + r[1][2] * d[2],
            down: r[2][0] * d[0] + r[2][1] * d[1] + r[2][2] * d[2],
        }
    }

    pub fn to_geo(&self, n: Ned) -> Geo {
        let r = &self.rot;
        let v = [n.north, n.east, n.down];
        let mut p = self.origin_ecef;
        for (i, pi) in p.iter_mut().enumerate() {
            *pi += r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2];
        }
        Geo::from_ecef(p)
    }
}

/// Great-circle distance in metres on a sphere of the WGS84 mean radius
/// (haversine); good to about 0.3 % and meant for display, not navigation.
pub fn haversine_m(a: Geo, b: Geo) -> f64 {
    const R: f64 = 6_371_008.8;
    let (p1, p2) = (a.lat_deg.to_radians(), b.lat_deg.to_radians());
    let dp = p2 - p1;
    let dl = (b.lon_deg - a.lon_deg).to_radians();
    let h = (dp / 2.0).sin().powi(2) + p1.cos() * p2.cos() * (dl / 2.0).sin().powi(2);
    2.0 * R * h.sqrt().asin()
}

#[cfg(test)]
mod tests {
    use super::*;

    const AALBORG: Geo = Geo::new(57.05, 9.92, 0.0);

    #[test]
    fn origin_maps_to_zero() {
        let f = LocalFrame::new(AALBORG);
        let n = f.to_ned(AALBORG);
        assert!(n.north.abs() < 1e-9 && n.east.abs() < 1e-9 && n.down.abs() < 1e-9);
    }

    #[test]
    fn round_trip_within_a_millimetre_over_10_km() {
        let f = LocalFrame::new(AALBORG);
        for &(n, e, d) in &[
            (10_000.0, 0.0, 0.0),
            (0.0, 10_000.0, 0.0),
            (-7_071.0, 7_071.0, -3.0),
            (123.4, -9_876.5, 12.0),
        ] {
            let g = f.to_geo(Ned {
                north: n,
                east: e,
                down: d,
            });
            let back = f.to_ned(g);
            assert!((back.north - n).abs() < 1e-3, "{back:?}");
            assert!((back.east - e).abs() < 1e-3, "{back:?}");
            assert!((back.down - d).abs() < 1e-3, "{back:?}");
        }
    }

    #[test]
    fn one_degree_of_latitude_is_the_meridian_arc() {
        // Meridian arc from 57 to 58 deg N on WGS84 is 111 443.4 m (computed by
        // series expansion of the meridian distance); the chord differs by
        // under 2 m at this length and the NED north axis is tangent, so
        // compare the geodetic round trip and the arc to 0.5 %.
        let f = LocalFrame::new(Geo::new(57.0, 9.92, 0.0));
        let n = f.to_ned(Geo::new(58.0, 9.92, 0.0));
        assert!((n.north - 111_443.4).abs() / 111_443.4 < 5e-3, "{n:?}");
        // Down is positive: the surface curves away below the tangent plane.
        assert!(n.down > 900.0 && n.down < 1000.0, "{n:?}");
    }

    #[test]
    fn ecef_round_trip_at_poles_and_antimeridian() {
        for g in [
            Geo::new(90.0, 0.0, 10.0),
            Geo::new(-90.0, 0.0, -5.0),
            Geo::new(0.0, 180.0, 100.0),
            Geo::new(-33.9, -179.99, 0.0),
        ] {
            let back = Geo::from_ecef(g.to_ecef());
            assert!((back.lat_deg - g.lat_deg).abs() < 1e-9, "{g:?} -> {back:?}");
            assert!((back.alt_m - g.alt_m).abs() < 1e-4, "{g:?} -> {back:?}");
            if g.lat_deg.abs() < 90.0 {
                let dl = (back.lon_deg - g.lon_deg + 540.0) % 360.0 - 180.0;
                assert!(dl.abs() < 1e-9, "{g:?} -> {back:?}");
            }
        }
    }

    #[test]
    fn checked_refuses_out_of_range() {
        assert_eq!(Geo::checked(95.0, 0.0, 0.0), Err(GeoError::Latitude(95.0)));
        assert_eq!(
            Geo::checked(0.0, 181.0, 0.0),
            Err(GeoError::Longitude(181.0))
        );
        assert_eq!(Geo::checked(f64::NAN, 0.0, 0.0), Err(GeoError::NotFinite));
        assert!(Geo::checked(57.0, 9.9, 0.0).is_ok());
    }

    #[test]
    fn e7_round_trip() {
        let g = Geo::new(57.0512345, 9.9212345, 0.0);
        let (la, lo) = g.to_e7();
        let back = Geo::from_e7(la, lo, 0.0);
        assert!((back.lat_deg - g.lat_deg).abs() < 1e-7);
        assert!((back.lon_deg - g.lon_deg).abs() < 1e-7);
    }

    #[test]
    fn haversine_agrees_with_local_frame_at_short_range() {
        let f = LocalFrame::new(AALBORG);
        let g = f.to_geo(Ned {
            north: 300.0,
            east: 400.0,
            down: 0.0,
        });
        let d = haversine_m(AALBORG, g);
        assert!((d - 500.0).abs() < 2.0, "{d}");
    }
}
