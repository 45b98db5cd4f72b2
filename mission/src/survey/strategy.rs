//! How a fleet shares a survey: in formation, split into parts, or a mix
//! of both; each estimated over bearings and perimeter levels, and the
//! fastest chosen.

use std::fmt;

use super::area::Area;
use super::coverage;
use super::planner::{self, Angle, Params, Plan, PlanError};

/// How the fleet shares the work.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    /// Every boat in formation sweeps the bands; the perimeter passes and
    /// leftovers are shared among the boats after the formation.
    Formation,
    /// The area partitioned: each boat its own part, perimeter included.
    Split,
    /// `in_formation` boats in formation sweep the bands; the others sail
    /// every perimeter pass and leftover from the start. 0: every number
    /// from 1 to the fleet's less one is tried.
    Mix { in_formation: usize },
    /// Every strategy estimated, the fastest chosen.
    Auto,
}

impl Strategy {
    /// `auto`, `formation`, `split`, `mix` or `mix:K`.
    pub fn parse(s: &str) -> Result<Strategy, String> {
        let t = s.trim().to_ascii_lowercase();
        match t.as_str() {
            "auto" => Ok(Strategy::Auto),
            "formation" => Ok(Strategy::Formation),
            "split" => Ok(Strategy::Split),
            "mix" => Ok(Strategy::Mix { in_formation: 0 }),
            _ => {
                let Some(k) = t.strip_prefix("mix:") else {
                    return Err(format!(
                        "strategy \"{s}\": expected auto, formation, split, mix or mix:K"
                    ));
                };
                match k.trim().parse::<usize>() {
                    Ok(k) if k >= 1 => Ok(Strategy::Mix { in_formation: k }),
                    _ => Err(format!(
                        "strategy \"{s}\": mix:K needs K, the boats in formation, a whole number of at least 1"
                    )),
                }
            }
        }
    }
}

impl fmt::Display for Strategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Strategy::Formation => write!(f, "formation"),
            Strategy::Split => write!(f, "split"),
            Strategy::Mix { in_formation: 0 } => write!(f, "mix"),
            Strategy::Mix { in_formation: k } => write!(f, "mix:{k}"),
            Strategy::Auto => write!(f, "auto"),
        }
    }
}

/// What one strategy was estimated at: its best bearing and perimeter
/// levels, the fleet's time (the slowest boat's) and the water it leaves
/// out.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub strategy: Strategy,
    pub bearing_deg: f64,
    pub levels: usize,
    pub time_s: f64,
    pub left_out_m: f64,
}

/// Water left out is ranked in steps of this, m.
const LEFT_OUT_STEP_M: f64 = 5.0;

impl Estimate {
    fn of(strategy: Strategy, plan: &Plan) -> Estimate {
        Estimate {
            strategy,
            bearing_deg: plan.bearing_deg,
            levels: plan.perimeter_levels,
            time_s: plan.survey_time_s(),
            left_out_m: plan.left_out_m,
        }
    }

    /// A plan that leaves out more water (rounded up to 5 m) ranks after
    /// one that leaves out less, then by time.
    pub fn better_than(&self, other: &Estimate) -> bool {
        let r = |e: &Estimate| (e.left_out_m / LEFT_OUT_STEP_M - 1e-9).ceil().max(0.0);
        match r(self).total_cmp(&r(other)) {
            std::cmp::Ordering::Less => true,
            std::cmp::Ordering::Greater => false,
            std::cmp::Ordering::Equal => self.time_s < other.time_s,
        }
    }
}

/// The strategies `strategy` stands for with a fleet of `ships`.
pub fn candidates(strategy: Strategy, ships: usize) -> Result<Vec<Strategy>, PlanError> {
    if ships == 1 {
        // One boat: every strategy is the boat's own lawnmower.
        return match strategy {
            Strategy::Mix { in_formation: k } if k > 0 => Err(PlanError::Strategy(format!(
                "mix:{k}: a mix needs at least two boats"
            ))),
            _ => Ok(vec![Strategy::Formation]),
        };
    }
    let mixes = (1..ships).map(|k| Strategy::Mix { in_formation: k });
    match strategy {
        Strategy::Auto => Ok([Strategy::Formation, Strategy::Split]
            .into_iter()
            .chain(mixes)
            .collect()),
        Strategy::Mix { in_formation: 0 } => Ok(mixes.collect()),
        Strategy::Mix { in_formation: k } if k >= ships => Err(PlanError::Strategy(format!(
            "mix:{k}: a mix keeps 1 to {} of the {ships} boats in formation",
            ships - 1
        ))),
        s => Ok(vec![s]),
    }
}

/// The plan of `params.strategy` and the estimate of every strategy it
/// stands for (for [`Strategy::Auto`]: formation, split and every mix),
/// each estimated in its own thread; the best ranked is planned.
pub fn choose(area: &Area, params: &Params) -> Result<(Plan, Vec<Estimate>), PlanError> {
    params.validate()?;
    let cands = candidates(params.strategy, params.ships)?;
    let results: Vec<Result<(Plan, Estimate), PlanError>> = std::thread::scope(|s| {
        let handles: Vec<_> = cands
            .iter()
            .map(|&c| s.spawn(move || best_for(area, params, c)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a strategy's estimate panicked"))
            .collect()
    });
    let mut best: Option<(Plan, Estimate)> = None;
    let mut estimates = Vec::new();
    let mut first_err = None;
    for r in results {
        match r {
            Ok((plan, e)) => {
                estimates.push(e.clone());
                if best.as_ref().is_none_or(|(_, b)| e.better_than(b)) {
                    best = Some((plan, e));
                }
            }
            Err(e) => {
                first_err.get_or_insert(e);
            }
        }
    }
    match best {
        Some((plan, _)) => Ok((plan, estimates)),
        None => Err(first_err.unwrap_or(PlanError::NothingToSurvey)),
    }
}

/// Bearings tried first: every 15 degrees and the fewest-passes bearing.
const COARSE_STEP_DEG: f64 = 15.0;
/// Then this either side of the best, a degree apart.
const REFINE_DEG: i32 = 7;

/// The best plan of one strategy over bearings and perimeter levels.
fn best_for(
    area: &Area,
    params: &Params,
    strategy: Strategy,
) -> Result<(Plan, Estimate), PlanError> {
    let width = match strategy {
        Strategy::Formation | Strategy::Auto => params.ships,
        Strategy::Mix { in_formation } => in_formation,
        Strategy::Split => 1,
    };
    let sized = Params {
        ships: width,
        ..params.clone()
    };
    let min_levels = planner::perimeter_levels(&sized);
    let levels: Vec<usize> = if min_levels == 0 {
        vec![0]
    } else {
        (min_levels..=min_levels + 2).collect()
    };
    let mut best: Option<(Plan, Estimate)> = None;
    let mut first_err = None;
    let mut tried: Vec<(f64, usize)> = Vec::new();
    let mut try_one = |bearing: f64, lv: usize, best: &mut Option<(Plan, Estimate)>| {
        let b = bearing.rem_euclid(180.0);
        if tried.iter().any(|&(t, l)| l == lv && (t - b).abs() < 1e-9) {
            return;
        }
        tried.push((b, lv));
        match planner::plan_with(area, params, strategy, b, lv) {
            Ok(mut plan) => {
                plan.strategy = strategy;
                let e = Estimate::of(strategy, &plan);
                if best.as_ref().is_none_or(|(_, x)| e.better_than(x)) {
                    *best = Some((plan, e));
                }
            }
            Err(e) => {
                first_err.get_or_insert(e);
            }
        }
    };
    match params.angle {
        Angle::Bearing(b) => try_one(b, levels[0], &mut best),
        Angle::Auto => {
            let lv = levels[0];
            let mut coarse: Vec<f64> = (0..12).map(|i| i as f64 * COARSE_STEP_DEG).collect();
            coarse.push(planner::best_bearing(area, &sized));
            for b in coarse {
                try_one(b, lv, &mut best);
            }
            if let Some((_, e)) = &best {
                let b0 = e.bearing_deg;
                for d in (-REFINE_DEG..=REFINE_DEG).filter(|&d| d != 0) {
                    try_one(b0 + d as f64, lv, &mut best);
                }
            }
        }
    }
    // More perimeter levels may be faster (less lawnmower in corners),
    // but their inner passes cut the corners the lawnmower no longer
    // reaches: one is taken only where it leaves no more unsounded. Part
    // of the bearing search: a bearing given keeps the fewest levels.
    let searched = params.angle == Angle::Auto;
    if let Some((plan, _)) = best.as_ref().filter(|_| searched) {
        let b0 = plan.bearing_deg;
        let unsounded = |p: &Plan| {
            let cell = (params.spacing_m / 8.0).clamp(0.25, 2.0);
            let c = coverage::coverage(area, params.margin_m, &p.boats, p.spacing_m / 2.0, cell);
            (1.0 - c.fraction()) * c.area_m2
        };
        let base = unsounded(plan);
        for &lv in &levels[1..] {
            let mut alt = None;
            try_one(b0, lv, &mut alt);
            if let Some((p, e)) = alt {
                let better = best.as_ref().is_none_or(|(_, x)| e.better_than(x));
                if better && unsounded(&p) <= base + 1e-6 {
                    best = Some((p, e));
                }
            }
        }
    }
    best.ok_or_else(|| first_err.unwrap_or(PlanError::NothingToSurvey))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_names_and_errors() {
        assert_eq!(Strategy::parse("auto"), Ok(Strategy::Auto));
        assert_eq!(Strategy::parse("Formation"), Ok(Strategy::Formation));
        assert_eq!(Strategy::parse("split"), Ok(Strategy::Split));
        assert_eq!(
            Strategy::parse("mix"),
            Ok(Strategy::Mix { in_formation: 0 })
        );
        assert_eq!(
            Strategy::parse("mix:3"),
            Ok(Strategy::Mix { in_formation: 3 })
        );
        let e = Strategy::parse("swarm").unwrap_err();
        assert!(
            e.contains("expected auto, formation, split, mix or mix:K"),
            "{e}"
        );
        for bad in ["mix:0", "mix:x", "mix:", "mix:-1"] {
            let e = Strategy::parse(bad).unwrap_err();
            assert!(e.contains("whole number of at least 1"), "{bad}: {e}");
        }
        for s in ["auto", "formation", "split", "mix", "mix:2"] {
            assert_eq!(Strategy::parse(s).unwrap().to_string(), s);
        }
    }

    #[test]
    fn candidates_and_their_errors() {
        assert_eq!(
            candidates(Strategy::Auto, 3).unwrap(),
            vec![
                Strategy::Formation,
                Strategy::Split,
                Strategy::Mix { in_formation: 1 },
                Strategy::Mix { in_formation: 2 }
            ]
        );
        assert_eq!(
            candidates(Strategy::Auto, 1).unwrap(),
            vec![Strategy::Formation]
        );
        let e = candidates(Strategy::Mix { in_formation: 4 }, 4).unwrap_err();
        assert!(e.to_string().contains("1 to 3 of the 4 boats"), "{e}");
        assert!(candidates(Strategy::Mix { in_formation: 1 }, 1).is_err());
    }

    #[test]
    fn more_water_left_out_ranks_after_less_then_time() {
        let e = |t: f64, l: f64| Estimate {
            strategy: Strategy::Formation,
            bearing_deg: 0.0,
            levels: 1,
            time_s: t,
            left_out_m: l,
        };
        assert!(e(100.0, 0.0).better_than(&e(50.0, 6.0)));
        // Within the same 5 m step, time decides.
        assert!(e(50.0, 4.0).better_than(&e(100.0, 1.0)));
        assert!(e(50.0, 0.0).better_than(&e(100.0, 0.0)));
    }
}
