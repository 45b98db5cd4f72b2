//! Parameters: every tunable of the autopilot, declared next to the code that
//! owns it with a stable name, unit, range and default.
//!
//! A subsystem declares `pub const PARAMS: &[ParamDef]` in its own module and
//! reads its values from a [`ParamStore`]. Names are at most 16 characters
//! (the MAVLink `param_id` limit) and, once published, are never reused for
//! another meaning.

use std::collections::BTreeMap;

/// One parameter's declaration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamDef {
    /// MAVLink `param_id`, ASCII, at most 16 characters.
    pub name: &'static str,
    /// Unit, as shown to the user ("m", "m/s", "deg", "s", "" for none).
    pub unit: &'static str,
    pub min: f32,
    pub max: f32,
    pub default: f32,
    /// True when only whole numbers are meaningful (sent as `MAV_PARAM_TYPE_INT32`).
    pub integer: bool,
    /// One line for the user.
    pub doc: &'static str,
}

impl ParamDef {
    /// A real-valued parameter.
    pub const fn real(
        name: &'static str,
        unit: &'static str,
        min: f32,
        max: f32,
        default: f32,
        doc: &'static str,
    ) -> Self {
        Self {
            name,
            unit,
            min,
            max,
            default,
            integer: false,
            doc,
        }
    }

    /// An integer-valued parameter (an enumeration, a count, a system id).
    pub const fn int(
        name: &'static str,
        min: f32,
        max: f32,
        default: f32,
        doc: &'static str,
    ) -> Self {
        Self {
            name,
            unit: "",
            min,
            max,
            default,
            integer: true,
            doc,
        }
    }

    /// Checks a candidate value against this definition.
    pub fn check(&self, value: f32) -> Result<f32, ParamError> {
        if !value.is_finite() {
            return Err(ParamError::NotFinite { name: self.name });
        }
        if value < self.min || value > self.max {
            return Err(ParamError::OutOfRange {
                name: self.name,
                value,
                min: self.min,
                max: self.max,
            });
        }
        if self.integer && value.fract() != 0.0 {
            return Err(ParamError::NotInteger {
                name: self.name,
                value,
            });
        }
        Ok(value)
    }
}

/// Why a parameter value was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("unknown parameter {0:?}")]
    Unknown(String),
    #[error("{name} = {value} is outside {min}..{max}")]
    OutOfRange {
        name: &'static str,
        value: f32,
        min: f32,
        max: f32,
    },
    #[error("{name} must be a whole number, got {value}")]
    NotInteger { name: &'static str, value: f32 },
    #[error("{name} must be a finite number")]
    NotFinite { name: &'static str },
}

/// The current values of a set of parameter definitions, in a stable order
/// (the order of declaration, which gives the MAVLink `param_index`).
#[derive(Debug, Clone)]
pub struct ParamStore {
    defs: Vec<ParamDef>,
    values: Vec<f32>,
    index: BTreeMap<&'static str, usize>,
}

impl ParamStore {
    /// Builds a store from groups of definitions, every value at its default.
    ///
    /// # Panics
    /// On a duplicate name, a name longer than 16 characters or a default
    /// outside its own range: these are programming errors in a declaration.
    pub fn new<'a>(groups: impl IntoIterator<Item = &'a [ParamDef]>) -> Self {
        let mut defs = Vec::new();
        let mut index = BTreeMap::new();
        for group in groups {
            for d in group {
                assert!(
                    d.name.len() <= 16 && d.name.is_ascii(),
                    "parameter name {:?} is not 1..16 ASCII chars",
                    d.name
                );
                assert!(
                    d.check(d.default).is_ok(),
                    "parameter {} has a default outside its range",
                    d.name
                );
                let prev = index.insert(d.name, defs.len());
                assert!(prev.is_none(), "parameter {} declared twice", d.name);
                defs.push(*d);
            }
        }
        let values = defs.iter().map(|d| d.default).collect();
        Self {
            defs,
            values,
            index,
        }
    }

    pub fn len(&self) -> usize {
        self.defs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.defs.is_empty()
    }

    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.index.get(name).copied()
    }

    pub fn def(&self, index: usize) -> Option<&ParamDef> {
        self.defs.get(index)
    }

    /// The value of a declared parameter.
    ///
    /// # Panics
    /// If `name` was never declared: reading an undeclared parameter is a
    /// programming error, caught by the first test that runs that code.
    pub fn get(&self, name: &str) -> f32 {
        match self.index_of(name) {
            Some(i) => self.values[i],
            None => panic!("parameter {name} is not declared"),
        }
    }

    pub fn get_index(&self, index: usize) -> Option<(&ParamDef, f32)> {
        Some((self.defs.get(index)?, self.values[index]))
    }

    /// Sets a value after checking it; on error nothing changes.
    pub fn set(&mut self, name: &str, value: f32) -> Result<f32, ParamError> {
        let i = self
            .index_of(name)
            .ok_or_else(|| ParamError::Unknown(name.to_string()))?;
        let v = self.defs[i].check(value)?;
        self.values[i] = v;
        Ok(v)
    }

    /// Every (definition, value) in index order.
    pub fn iter(&self) -> impl Iterator<Item = (&ParamDef, f32)> {
        self.defs.iter().zip(self.values.iter().copied())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const A: &[ParamDef] = &[
        ParamDef::real(
            "WP_RADIUS",
            "m",
            0.5,
            100.0,
            2.0,
            "waypoint acceptance radius",
        ),
        ParamDef::int("SYSID_THISMAV", 1.0, 254.0, 1.0, "MAVLink system id"),
    ];
    const B: &[ParamDef] = &[ParamDef::real(
        "WP_SPEED",
        "m/s",
        0.0,
        2.0,
        1.0,
        "cruise speed",
    )];

    #[test]
    fn defaults_in_declaration_order() {
        let s = ParamStore::new([A, B]);
        assert_eq!(s.len(), 3);
        assert_eq!(s.get("WP_SPEED"), 1.0);
        assert_eq!(s.get_index(1).unwrap().0.name, "SYSID_THISMAV");
    }

    #[test]
    fn bad_values_are_refused_and_change_nothing() {
        let mut s = ParamStore::new([A, B]);
        assert!(matches!(
            s.set("WP_RADIUS", 500.0),
            Err(ParamError::OutOfRange { .. })
        ));
        assert!(matches!(
            s.set("WP_RADIUS", f32::NAN),
            Err(ParamError::NotFinite { .. })
        ));
        assert!(matches!(
            s.set("SYSID_THISMAV", 2.5),
            Err(ParamError::NotInteger { .. })
        ));
        assert!(matches!(s.set("NOPE", 1.0), Err(ParamError::Unknown(_))));
        assert_eq!(s.get("WP_RADIUS"), 2.0);
        assert_eq!(s.set("WP_RADIUS", 3.0), Ok(3.0));
        assert_eq!(s.get("WP_RADIUS"), 3.0);
    }

    #[test]
    #[should_panic(expected = "declared twice")]
    fn duplicate_names_are_a_programming_error() {
        ParamStore::new([A, A]);
    }
}
