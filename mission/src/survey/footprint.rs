//! Line spacing from the echosounder's footprint.
//!
//! A beam of full angle `beam` at depth `d` insonifies a swath of width
//! `2 d tan(beam / 2)` on a flat seabed; adjacent swaths overlapping by a
//! fraction `overlap` are `width (1 - overlap)` apart.

/// Why a footprint was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FootprintError {
    #[error("depth must be a positive number of metres, got {0}")]
    Depth(f64),
    #[error("beam angle must be between 0 and 180 degrees (exclusive), got {0}")]
    Beam(f64),
    #[error("overlap must be at least 0 % and below 100 %, got {0} %")]
    Overlap(f64),
}

/// Swath width on a flat seabed, m.
pub fn swath_width_m(depth_m: f64, beam_deg: f64) -> Result<f64, FootprintError> {
    if !(depth_m.is_finite() && depth_m > 0.0) {
        return Err(FootprintError::Depth(depth_m));
    }
    if !(beam_deg.is_finite() && beam_deg > 0.0 && beam_deg < 180.0) {
        return Err(FootprintError::Beam(beam_deg));
    }
    Ok(2.0 * depth_m * (beam_deg.to_radians() / 2.0).tan())
}

/// Line spacing for a swath overlap in percent, m.
pub fn spacing_m(depth_m: f64, beam_deg: f64, overlap_pct: f64) -> Result<f64, FootprintError> {
    if !(overlap_pct.is_finite() && (0.0..100.0).contains(&overlap_pct)) {
        return Err(FootprintError::Overlap(overlap_pct));
    }
    Ok(swath_width_m(depth_m, beam_deg)? * (1.0 - overlap_pct / 100.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ninety_degree_beam_sees_twice_the_depth() {
        assert!((swath_width_m(5.0, 90.0).unwrap() - 10.0).abs() < 1e-12);
        assert!((spacing_m(5.0, 90.0, 20.0).unwrap() - 8.0).abs() < 1e-12);
        // 120 degrees at 4 m: 2 * 4 * tan 60 = 13.856 m.
        assert!((swath_width_m(4.0, 120.0).unwrap() - 13.856_406).abs() < 1e-5);
    }

    #[test]
    fn bad_footprints_are_refused() {
        assert_eq!(swath_width_m(0.0, 90.0), Err(FootprintError::Depth(0.0)));
        assert_eq!(swath_width_m(5.0, 180.0), Err(FootprintError::Beam(180.0)));
        assert_eq!(
            spacing_m(5.0, 90.0, 100.0),
            Err(FootprintError::Overlap(100.0))
        );
    }
}
