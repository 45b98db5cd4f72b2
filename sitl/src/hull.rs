//! A hull: the vessel model the autopilot also knows ([`VesselModel`]) plus
//! what only the plant needs (motor lag, windage), loaded from a TOML file so
//! another boat needs no code change.
//!
//! The TOML layout is that of `sitl/hulls/aauship.toml`. Every key is checked:
//! a missing, misspelt or malformed field gives an error that names it, e.g.
//! ``aauship.toml: field `dynamics.damping` row 2: expected 5 numbers, got 4``.

use std::path::Path;

use autopilot::model::{
    BollardFit, BollardMap, Mat5, Thruster, ThrusterKind, VesselModel, DOF, THRUSTERS,
};
use toml::Value;

/// Wind load on the part of the boat above water. The seed gives no windage;
/// the defaults are an estimate for a 1.1 m hull with a low superstructure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Windage {
    /// Area seen from ahead, m^2.
    pub frontal_area_m2: f64,
    /// Area seen from the side, m^2.
    pub lateral_area_m2: f64,
    /// Drag coefficients ahead and abeam (dimensionless).
    pub cx: f64,
    pub cy: f64,
    /// Centre of pressure in the body frame: ahead of the origin (m) and
    /// height as body z (m, negative is above the origin).
    pub x_cp_m: f64,
    pub z_cp_m: f64,
}

impl Windage {
    pub const AAUSHIP: Windage = Windage {
        frontal_area_m2: 0.04,
        lateral_area_m2: 0.12,
        cx: 0.9,
        cy: 1.0,
        x_cp_m: 0.05,
        z_cp_m: -0.1,
    };
}

/// Everything the simulator needs to know about one boat's body.
#[derive(Debug, Clone, PartialEq)]
pub struct Hull {
    pub name: String,
    pub model: VesselModel,
    /// First-order time constant from commanded to delivered thrust, s. The
    /// seed does not give one; 0.15 s is typical of small brushed motors.
    pub motor_lag_s: f64,
    pub windage: Windage,
}

/// Why a hull file was refused.
#[derive(Debug, thiserror::Error)]
pub enum HullError {
    #[error("{source_name}: {err}")]
    Io {
        source_name: String,
        err: std::io::Error,
    },
    #[error("{source_name}: not valid TOML: {message}")]
    Syntax {
        source_name: String,
        message: String,
    },
    #[error("{source_name}: field `{field}`{detail}: {reason}")]
    Field {
        source_name: String,
        field: String,
        /// e.g. " row 2"; empty when the whole field is bad.
        detail: String,
        reason: String,
    },
}

impl HullError {
    /// The name of the bad field, when the error is about one.
    pub fn field(&self) -> Option<&str> {
        match self {
            HullError::Field { field, .. } => Some(field),
            _ => None,
        }
    }
}

impl Hull {
    /// The seed's AAUSHIP; equal to `sitl/hulls/aauship.toml`.
    pub fn aauship() -> Self {
        Self {
            name: "aauship".into(),
            model: VesselModel::aauship(),
            motor_lag_s: 0.15,
            windage: Windage::AAUSHIP,
        }
    }

    /// Reads and checks a hull file.
    pub fn load(path: &Path) -> Result<Self, HullError> {
        let source_name = path
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| path.display().to_string());
        let text = std::fs::read_to_string(path).map_err(|err| HullError::Io {
            source_name: path.display().to_string(),
            err,
        })?;
        Self::from_toml_str(&text, &source_name)
    }

    /// Parses and checks a hull description; `source_name` is used in errors.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self, HullError> {
        let root: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| HullError::Syntax {
                source_name: source_name.into(),
                message: e.to_string(),
            })?;
        let r = Reader { src: source_name };
        let mut top = r.table(&root, "")?;
        let name = top.string("name")?;
        let motor_lag_s = top.positive("motor_lag_s")?;
        let valid_surge_mps = top.positive("valid_surge_mps")?;

        let mut dy = top.sub("dynamics")?;
        let m = dy.mat5("mass")?;
        let d = dy.mat5("damping")?;
        let g = dy.mat5("restoring")?;
        dy.finish()?;

        let mut bo = top.sub("bollard")?;
        let forward = bo.fit("forward")?;
        let backward = bo.fit("backward")?;
        let propellers_in_fit = bo.positive("propellers_in_fit")?;
        if propellers_in_fit.fract() != 0.0 || propellers_in_fit > 16.0 {
            return Err(r.field(
                "bollard.propellers_in_fit",
                "",
                "must be a whole number 1..16",
            ));
        }
        bo.finish()?;

        let thrusters = top.thrusters("thruster")?;

        let mut wi = top.sub("windage")?;
        let windage = Windage {
            frontal_area_m2: wi.non_negative("frontal_area_m2")?,
            lateral_area_m2: wi.non_negative("lateral_area_m2")?,
            cx: wi.non_negative("cx")?,
            cy: wi.non_negative("cy")?,
            x_cp_m: wi.number("x_cp_m")?,
            z_cp_m: wi.number("z_cp_m")?,
        };
        wi.finish()?;
        top.finish()?;

        let model = VesselModel {
            m,
            d,
            g,
            thrusters,
            bollard: BollardMap {
                forward,
                backward,
                propellers_in_fit: propellers_in_fit as u32,
            },
            valid_surge_mps,
        };
        model.validate().map_err(|e| {
            let field = translate_model_field(&e.field);
            r.field(&field, "", &e.reason)
        })?;
        Ok(Self {
            name,
            model,
            motor_lag_s,
            windage,
        })
    }
}

/// Maps a [`VesselModel`] field path to the TOML key that holds it.
fn translate_model_field(field: &str) -> String {
    let (head, rest) = field.split_at(field.find('[').unwrap_or(field.len()));
    match head {
        "m" => format!("dynamics.mass{rest}"),
        "d" => format!("dynamics.damping{rest}"),
        "g" => format!("dynamics.restoring{rest}"),
        "thrusters" => format!("thruster{rest}"),
        _ => field.to_string(),
    }
}

struct Reader<'a> {
    src: &'a str,
}

impl<'a> Reader<'a> {
    fn field(&self, field: &str, detail: &str, reason: &str) -> HullError {
        HullError::Field {
            source_name: self.src.into(),
            field: field.into(),
            detail: detail.into(),
            reason: reason.into(),
        }
    }

    fn table<'t>(&'t self, t: &'t toml::Table, prefix: &str) -> Result<Fields<'t>, HullError> {
        Ok(Fields {
            r: self,
            t,
            prefix: prefix.to_string(),
            used: Vec::new(),
        })
    }
}

/// A TOML table being read: remembers which keys were used so that unknown
/// keys (typos) are refused by [`Fields::finish`].
struct Fields<'t> {
    r: &'t Reader<'t>,
    t: &'t toml::Table,
    prefix: String,
    used: Vec<&'static str>,
}

impl<'t> Fields<'t> {
    fn path(&self, key: &str) -> String {
        if self.prefix.is_empty() {
            key.to_string()
        } else {
            format!("{}.{key}", self.prefix)
        }
    }

    fn err(&self, key: &str, detail: &str, reason: &str) -> HullError {
        self.r.field(&self.path(key), detail, reason)
    }

    fn get(&mut self, key: &'static str) -> Result<&'t Value, HullError> {
        self.used.push(key);
        self.t.get(key).ok_or_else(|| self.err(key, "", "missing"))
    }

    fn sub(&mut self, key: &'static str) -> Result<Fields<'t>, HullError> {
        let v = self.get(key)?;
        let t = v
            .as_table()
            .ok_or_else(|| self.err(key, "", "expected a table"))?;
        Ok(Fields {
            r: self.r,
            t,
            prefix: self.path(key),
            used: Vec::new(),
        })
    }

    fn string(&mut self, key: &'static str) -> Result<String, HullError> {
        let v = self.get(key)?;
        v.as_str()
            .map(str::to_string)
            .ok_or_else(|| self.err(key, "", "expected a string"))
    }

    fn number(&mut self, key: &'static str) -> Result<f64, HullError> {
        let v = self.get(key)?;
        as_number(v)
            .filter(|x| x.is_finite())
            .ok_or_else(|| self.err(key, "", "expected a finite number"))
    }

    fn positive(&mut self, key: &'static str) -> Result<f64, HullError> {
        let x = self.number(key)?;
        if x > 0.0 {
            Ok(x)
        } else {
            Err(self.err(key, "", &format!("must be positive, got {x}")))
        }
    }

    fn non_negative(&mut self, key: &'static str) -> Result<f64, HullError> {
        let x = self.number(key)?;
        if x >= 0.0 {
            Ok(x)
        } else {
            Err(self.err(key, "", &format!("must be >= 0, got {x}")))
        }
    }

    fn numbers<const N: usize>(
        &self,
        key: &str,
        v: &Value,
        detail: &str,
    ) -> Result<[f64; N], HullError> {
        let a = v
            .as_array()
            .ok_or_else(|| self.err(key, detail, &format!("expected an array of {N} numbers")))?;
        if a.len() != N {
            return Err(self.err(
                key,
                detail,
                &format!("expected {N} numbers, got {}", a.len()),
            ));
        }
        let mut out = [0.0; N];
        for (i, (o, x)) in out.iter_mut().zip(a).enumerate() {
            *o = as_number(x).filter(|x| x.is_finite()).ok_or_else(|| {
                self.err(
                    key,
                    detail,
                    &format!("element {i} is not a finite number: {x}"),
                )
            })?;
        }
        Ok(out)
    }

    fn vec3(&mut self, key: &'static str) -> Result<[f64; 3], HullError> {
        let v = self.get(key)?;
        self.numbers::<3>(key, v, "")
    }

    fn mat5(&mut self, key: &'static str) -> Result<Mat5, HullError> {
        let v = self.get(key)?;
        let rows = v
            .as_array()
            .ok_or_else(|| self.err(key, "", "expected an array of 5 rows"))?;
        if rows.len() != DOF {
            return Err(self.err(key, "", &format!("expected 5 rows, got {}", rows.len())));
        }
        let mut m = [[0.0; DOF]; DOF];
        for (i, row) in rows.iter().enumerate() {
            m[i] = self.numbers::<DOF>(key, row, &format!(" row {i}"))?;
        }
        Ok(m)
    }

    fn fit(&mut self, key: &'static str) -> Result<BollardFit, HullError> {
        let mut f = self.sub(key)?;
        let fit = BollardFit {
            slope: f.number("slope")?,
            offset: f.number("offset")?,
        };
        f.finish()?;
        Ok(fit)
    }

    fn thrusters(&mut self, key: &'static str) -> Result<[Thruster; THRUSTERS], HullError> {
        let v = self.get(key)?;
        let arr = v
            .as_array()
            .ok_or_else(|| self.err(key, "", "expected [[thruster]] tables"))?;
        if arr.len() != THRUSTERS {
            return Err(self.err(
                key,
                "",
                &format!(
                    "expected {THRUSTERS} thrusters (bow fore, bow aft, main starboard, main port), got {}",
                    arr.len()
                ),
            ));
        }
        let mut out = [VesselModel::aauship().thrusters[0]; THRUSTERS];
        for (i, (o, tv)) in out.iter_mut().zip(arr).enumerate() {
            let prefix = self.path(&format!("{key}[{i}]"));
            let t = tv
                .as_table()
                .ok_or_else(|| self.r.field(&prefix, "", "expected a table"))?;
            let mut f = Fields {
                r: self.r,
                t,
                prefix,
                used: Vec::new(),
            };
            let kind = match f.string("kind")?.as_str() {
                "bow" => ThrusterKind::Bow,
                "main" => ThrusterKind::Main,
                other => {
                    return Err(f.err(
                        "kind",
                        "",
                        &format!("expected \"bow\" or \"main\", got \"{other}\""),
                    ))
                }
            };
            *o = Thruster {
                kind,
                arm_m: f.vec3("arm_m")?,
                direction: f.vec3("direction")?,
                max_forward_n: f.positive("max_forward_n")?,
                max_backward_n: f.positive("max_backward_n")?,
            };
            f.finish()?;
        }
        Ok(out)
    }

    /// Refuses keys that were never read.
    fn finish(self) -> Result<(), HullError> {
        for k in self.t.keys() {
            if !self.used.iter().any(|u| u == k) {
                return Err(self.err(k, "", "unknown field"));
            }
        }
        Ok(())
    }
}

fn as_number(v: &Value) -> Option<f64> {
    match v {
        Value::Float(x) => Some(*x),
        Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(proptest::test_runner::Config {
            // Seeded: the same cases on every run.
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x4e11),
            failure_persistence: None,
            ..proptest::test_runner::Config::default()
        })]
        /// A hull file cut anywhere, or with any line replaced, gives a hull
        /// or an error, never a panic.
        #[test]
        fn damaged_files_never_panic(cut in 0usize..FILE.len(), line in 0usize..90, junk in "[ -~]{0,30}") {
            let cut = (0..=cut).rev().find(|&i| FILE.is_char_boundary(i)).unwrap_or(0);
            let _ = Hull::from_toml_str(&FILE[..cut], "cut.toml");
            let replaced: Vec<&str> = FILE
                .lines()
                .enumerate()
                .map(|(i, l)| if i == line { junk.as_str() } else { l })
                .collect();
            let _ = Hull::from_toml_str(&replaced.join("\n"), "junk.toml");
        }
    }

    const FILE: &str = include_str!("../hulls/aauship.toml");

    #[test]
    fn the_shipped_file_is_the_seed_hull() {
        let h = Hull::from_toml_str(FILE, "aauship.toml").unwrap();
        assert_eq!(h, Hull::aauship());
    }

    fn broken(from: &str, to: &str) -> HullError {
        assert!(FILE.contains(from), "{from}");
        Hull::from_toml_str(&FILE.replacen(from, to, 1), "hull.toml").unwrap_err()
    }

    #[test]
    fn a_short_damping_row_names_field_and_row() {
        let e = broken(
            "[0.0, -0.975, 0.1094, 0.0, 0.01273]",
            "[0.0, -0.975, 0.1094, 0.0]",
        );
        assert_eq!(
            e.to_string(),
            "hull.toml: field `dynamics.damping` row 2: expected 5 numbers, got 4"
        );
    }

    #[test]
    fn errors_name_the_field() {
        assert_eq!(
            broken("motor_lag_s = 0.15", "motor_lag_s = -1").field(),
            Some("motor_lag_s")
        );
        assert_eq!(
            broken("motor_lag_s = 0.15", "motor_lagg_s = 0.15").field(),
            Some("motor_lag_s")
        );
        assert_eq!(
            broken("cx = 0.9", "cx = 0.9\ncz = 1").field(),
            Some("windage.cz")
        );
        assert_eq!(
            broken("kind = \"bow\"", "kind = \"stern\"").field(),
            Some("thruster[0].kind")
        );
        assert_eq!(
            broken("propellers_in_fit = 2", "propellers_in_fit = 2.5").field(),
            Some("bollard.propellers_in_fit")
        );
        // Caught by the model's own validation, translated to the TOML key.
        assert_eq!(
            broken("[2.86, 0.0, 0.0, 0.0, 0.0]", "[-2.86, 0.0, 0.0, 0.0, 0.0]").field(),
            Some("dynamics.damping[0][0]")
        );
        assert!(matches!(
            Hull::from_toml_str("name = ", "x.toml"),
            Err(HullError::Syntax { .. })
        ));
    }

    #[test]
    fn a_missing_file_is_an_io_error() {
        let e = Hull::load(Path::new("no/such/hull.toml")).unwrap_err();
        assert!(matches!(e, HullError::Io { .. }), "{e}");
    }
}
