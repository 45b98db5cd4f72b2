//! Speeds in turns. A formation that turns as a rigid body about one centre
//! moves each slot at `v_slot = v_leader (R + d) / R`, `R` the leader's
//! radius and `d` how far outside the leader's track the slot lies (seed
//! sec. 2.1.3). The outer boats must go faster; when that is more than a
//! boat can give, the leader goes slower: [`leader_speed_limit`].

/// The speed of a slot `outside_m` outside the leader's track (negative:
/// inside) when the leader sails at `v` m/s on a radius of `radius_m`.
/// Inside the centre of the turn the slot moves backwards: the result is
/// then negative.
pub fn slot_speed(v: f64, radius_m: f64, outside_m: f64) -> f64 {
    if !(radius_m.is_finite() && radius_m > 0.0) {
        return v;
    }
    v * (radius_m + outside_m) / radius_m
}

/// The fastest the leader may sail on a radius of `radius_m` so that a
/// slot `outside_m` outside its track needs at most `boat_max_m_s`.
pub fn leader_speed_limit(radius_m: f64, outside_m: f64, boat_max_m_s: f64) -> f64 {
    if outside_m <= 0.0 || !(radius_m.is_finite() && radius_m > 0.0) {
        return boat_max_m_s;
    }
    boat_max_m_s * radius_m / (radius_m + outside_m)
}

/// How far outside a turn the outermost of `lateral` offsets (m to
/// starboard of the track) lies, for a turn to starboard when `starboard`
/// (port otherwise), m; zero when every slot is inside.
pub fn outermost(lateral: impl IntoIterator<Item = f64>, starboard: bool) -> f64 {
    lateral
        .into_iter()
        .map(|y| if starboard { -y } else { y })
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_planners_four_boat_turn() {
        // The planner's leader radius for 4 boats 8 m apart with speeds
        // 0.5..1.7 m/s: R = 12 (1.7 + 0.5) / (1.7 - 0.5) = 22 m.
        let r = 22.0;
        let v = leader_speed_limit(r, 12.0, 1.7);
        assert!((v - 1.1).abs() < 1e-12, "{v}");
        assert!((slot_speed(v, r, 12.0) - 1.7).abs() < 1e-12);
        assert!((slot_speed(v, r, -12.0) - 0.5).abs() < 1e-12);
        // A starboard turn: port slots are outside.
        assert_eq!(outermost([-12.0, -4.0, 4.0, 12.0], true), 12.0);
        assert_eq!(outermost([4.0, 12.0], false), 12.0);
        assert_eq!(outermost([4.0, 12.0], true), 0.0);
        assert_eq!(leader_speed_limit(r, 0.0, 1.7), 1.7);
        assert_eq!(slot_speed(1.0, f64::INFINITY, 5.0), 1.0);
    }
}
