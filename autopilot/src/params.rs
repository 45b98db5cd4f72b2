//! Parameters: every tunable of the autopilot, declared next to the code that
//! owns it with a stable name, unit, range and default.
//!
//! A subsystem declares `pub const PARAMS: &[ParamDef]` in its own module and
//! reads its values from a [`ParamStore`]. Names are at most 16 characters
//! (the MAVLink `param_id` limit) and, once published, are never reused for
//! another meaning.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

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
    /// For a bitmask, the bits that mean something (0: not a bitmask); a
    /// value with any other bit set is refused.
    pub bits: u32,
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
            bits: 0,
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
            bits: 0,
        }
    }

    /// A bitmask of which only `bits` mean something (sent as an integer).
    pub const fn bitmask(name: &'static str, bits: u32, default: f32, doc: &'static str) -> Self {
        Self {
            name,
            unit: "",
            min: 0.0,
            max: bits as f32,
            default,
            integer: true,
            doc,
            bits,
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
        if self.bits != 0 && (value as u32) & !self.bits != 0 {
            return Err(ParamError::UndefinedBits {
                name: self.name,
                value,
                bits: self.bits,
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
    #[error("{name} = {value} sets a bit outside {bits}")]
    UndefinedBits {
        name: &'static str,
        value: f32,
        bits: u32,
    },
}

/// The current values of a set of parameter definitions, in a stable order
/// (the order of declaration, which gives the MAVLink `param_index`).
#[derive(Debug, Clone)]
pub struct ParamStore {
    defs: Vec<ParamDef>,
    values: Vec<f32>,
    index: BTreeMap<&'static str, usize>,
    /// Values read from a saved file whose names no declaration claims (a
    /// parameter of a newer or older build): kept and written back on save,
    /// so that nothing the user set is lost by running another version.
    unknown: BTreeMap<String, f32>,
    /// Which parameters code has read ([`ParamStore::get`]), shared by the
    /// clones of a store: a parameter shown to users that nothing reads is
    /// a lie, and [`ParamStore::unread`] finds it.
    read: Arc<[AtomicBool]>,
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
        let read = defs.iter().map(|_| AtomicBool::new(false)).collect();
        Self {
            defs,
            values,
            index,
            unknown: BTreeMap::new(),
            read,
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
            Some(i) => {
                self.read[i].store(true, Ordering::Relaxed);
                self.values[i]
            }
            None => panic!("parameter {name} is not declared"),
        }
    }

    /// The declared parameters no code has read with [`ParamStore::get`]
    /// since this store (or the store it was cloned from) was built.
    pub fn unread(&self) -> Vec<&'static str> {
        self.defs
            .iter()
            .zip(self.read.iter())
            .filter(|(_, r)| !r.load(Ordering::Relaxed))
            .map(|(d, _)| d.name)
            .collect()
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

/// File name of the saved parameters inside a state directory.
pub const PARAM_FILE: &str = "params.txt";

const FILE_HEADER: &str = "# survey-boat parameters v1";
const FILE_END: &str = "# end ";

/// Why saved parameters could not be read. The store is left unchanged.
#[derive(Debug, thiserror::Error)]
pub enum PersistError {
    #[error("cannot read or write parameters: {0}")]
    Io(#[from] std::io::Error),
    #[error("parameter file line {line}: {reason}")]
    Corrupt { line: usize, reason: String },
    #[error("parameter file is truncated (no end marker with the entry count)")]
    Truncated,
}

/// What a load found besides the values it applied.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoadReport {
    /// No file existed: every value is at its default.
    pub missing: bool,
    /// Declared parameters set from the file.
    pub applied: usize,
    /// Names no declaration claims, with their values (kept, and saved back).
    pub unknown: Vec<(String, f32)>,
    /// Declared parameters whose saved value the declaration now refuses
    /// (left at their default), with the reason.
    pub rejected: Vec<(String, String)>,
}

impl ParamStore {
    /// Values from a saved file that no declaration claims.
    pub fn unknown(&self) -> &BTreeMap<String, f32> {
        &self.unknown
    }

    /// Writes every value (and the unknown ones kept from the last load) to
    /// `path` atomically ([`mission::atomic::write`]): a crash leaves either
    /// the old file or the new one, never a mix.
    pub fn save(&self, path: &std::path::Path) -> std::io::Result<()> {
        mission::atomic::write(path, self.to_text().as_bytes())
    }

    /// The text [`ParamStore::save`] writes.
    pub fn to_text(&self) -> String {
        let mut text = String::new();
        text.push_str(FILE_HEADER);
        text.push('\n');
        let mut n = 0usize;
        for (d, v) in self.iter() {
            text.push_str(&format!("{} {}\n", d.name, v));
            n += 1;
        }
        for (name, v) in &self.unknown {
            text.push_str(&format!("{name} {v}\n"));
            n += 1;
        }
        text.push_str(&format!("{FILE_END}{n}\n"));
        text
    }

    /// Reads values saved by [`ParamStore::save`]. A missing file is not an
    /// error (defaults stay). A corrupt or truncated file changes nothing and
    /// returns an error; the caller keeps the defaults and should set the file
    /// aside ([`mission::atomic::set_aside`]) before the next save overwrites it.
    pub fn load(&mut self, path: &std::path::Path) -> Result<LoadReport, PersistError> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            // No file, or no directory for it: nothing saved yet.
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::NotFound | std::io::ErrorKind::NotADirectory
                ) =>
            {
                return Ok(LoadReport {
                    missing: true,
                    ..LoadReport::default()
                })
            }
            Err(e) if e.kind() == std::io::ErrorKind::InvalidData => {
                return Err(PersistError::Corrupt {
                    line: 0,
                    reason: "not UTF-8 text".into(),
                })
            }
            Err(e) => return Err(e.into()),
        };
        self.load_text(&text)
    }

    /// [`ParamStore::load`] of a file's text.
    pub fn load_text(&mut self, text: &str) -> Result<LoadReport, PersistError> {
        let entries = parse_param_file(text)?;
        let mut report = LoadReport::default();
        let mut values = self.values.clone();
        let mut unknown = BTreeMap::new();
        for (name, v) in entries {
            match self.index_of(&name) {
                Some(i) => match self.defs[i].check(v) {
                    Ok(v) => {
                        values[i] = v;
                        report.applied += 1;
                    }
                    Err(e) => report.rejected.push((name, e.to_string())),
                },
                None => {
                    unknown.insert(name.clone(), v);
                    report.unknown.push((name, v));
                }
            }
        }
        self.values = values;
        self.unknown = unknown;
        Ok(report)
    }
}

fn parse_param_file(text: &str) -> Result<Vec<(String, f32)>, PersistError> {
    // A write cut short loses the end marker: say "truncated", not "corrupt".
    let last = text.lines().rev().find(|l| !l.trim().is_empty());
    if !last.is_some_and(|l| l.trim().starts_with(FILE_END)) {
        return Err(PersistError::Truncated);
    }
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, l)) if l.trim_end() == FILE_HEADER => {}
        Some(_) => {
            return Err(PersistError::Corrupt {
                line: 1,
                reason: format!("expected the header {FILE_HEADER:?}"),
            })
        }
        None => return Err(PersistError::Truncated),
    }
    let mut entries = Vec::new();
    for (i, raw) in lines {
        let line = raw.trim();
        if let Some(count) = line.strip_prefix(FILE_END) {
            let n: usize = count.trim().parse().map_err(|_| PersistError::Corrupt {
                line: i + 1,
                reason: format!("bad entry count {count:?}"),
            })?;
            if n != entries.len() {
                return Err(PersistError::Corrupt {
                    line: i + 1,
                    reason: format!("end marker says {n} entries, file has {}", entries.len()),
                });
            }
            return Ok(entries);
        }
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut parts = line.split_whitespace();
        let (Some(name), Some(value), None) = (parts.next(), parts.next(), parts.next()) else {
            return Err(PersistError::Corrupt {
                line: i + 1,
                reason: format!("expected `NAME VALUE`, got {line:?}"),
            });
        };
        if name.len() > 16 || !name.is_ascii() {
            return Err(PersistError::Corrupt {
                line: i + 1,
                reason: format!("{name:?} is not a parameter name"),
            });
        }
        let v: f32 = value.parse().map_err(|_| PersistError::Corrupt {
            line: i + 1,
            reason: format!("{value:?} is not a number"),
        })?;
        entries.push((name.to_string(), v));
    }
    Err(PersistError::Truncated)
}

/// MAVLink `param_id` bytes for a name: ASCII, NUL-padded, not
/// NUL-terminated when it is exactly 16 characters long.
pub fn encode_param_id(name: &str) -> [u8; 16] {
    let mut id = [0u8; 16];
    let b = name.as_bytes();
    let n = b.len().min(16);
    id[..n].copy_from_slice(&b[..n]);
    id
}

/// The name in MAVLink `param_id` bytes (up to the first NUL), or `None`
/// when it is empty or not ASCII.
pub fn decode_param_id(id: &[u8; 16]) -> Option<&str> {
    let n = id.iter().position(|&b| b == 0).unwrap_or(16);
    let s = std::str::from_utf8(&id[..n]).ok()?;
    (!s.is_empty() && s.is_ascii()).then_some(s)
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

    fn temp_dir(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("params-test-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn save_then_load_round_trips_and_keeps_unknown_names() {
        let dir = temp_dir("roundtrip");
        let path = dir.join(PARAM_FILE);
        let mut s = ParamStore::new([A, B]);
        s.set("WP_RADIUS", 3.25).unwrap();
        s.set("SYSID_THISMAV", 7.0).unwrap();
        s.save(&path).unwrap();
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name())
            .collect();
        assert_eq!(
            names,
            vec![std::ffi::OsString::from(PARAM_FILE)],
            "no temporary left"
        );

        // An older build that knows only group A.
        let mut older = ParamStore::new([A]);
        let r = older.load(&path).unwrap();
        assert_eq!(r.applied, 2);
        assert_eq!(r.unknown, vec![("WP_SPEED".to_string(), 1.0)]);
        assert_eq!(older.get("WP_RADIUS"), 3.25);
        assert_eq!(older.get("SYSID_THISMAV"), 7.0);
        // It saves the unknown value back, so the newer build still finds it.
        older.save(&path).unwrap();
        let mut newer = ParamStore::new([A, B]);
        newer.set("WP_SPEED", 1.5).unwrap();
        let r = newer.load(&path).unwrap();
        assert!(r.unknown.is_empty());
        assert_eq!(newer.get("WP_SPEED"), 1.0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn missing_file_means_defaults() {
        let dir = temp_dir("missing");
        let mut s = ParamStore::new([A]);
        let r = s.load(&dir.join(PARAM_FILE)).unwrap();
        assert!(r.missing);
        assert_eq!(s.get("WP_RADIUS"), 2.0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn corrupt_or_truncated_files_are_errors_and_change_nothing() {
        let dir = temp_dir("corrupt");
        let path = dir.join(PARAM_FILE);
        let mut s = ParamStore::new([A, B]);
        s.set("WP_RADIUS", 9.0).unwrap();
        s.save(&path).unwrap();
        let full = std::fs::read_to_string(&path).unwrap();

        type Expect = fn(&PersistError) -> bool;
        let cases: Vec<(String, Expect)> = vec![
            (full[..full.len() / 2].to_string(), |e| {
                matches!(e, PersistError::Truncated)
            }),
            (String::new(), |e| matches!(e, PersistError::Truncated)),
            (full.replace("9", "nine"), |e| {
                matches!(e, PersistError::Corrupt { .. })
            }),
            (full.replace("# end 3", "# end 4"), |e| {
                matches!(e, PersistError::Corrupt { .. })
            }),
            ("garbage\n# end 0\n".to_string(), |e| {
                matches!(e, PersistError::Corrupt { line: 1, .. })
            }),
        ];
        for (text, is_expected) in cases {
            std::fs::write(&path, &text).unwrap();
            let mut fresh = ParamStore::new([A, B]);
            let err = fresh.load(&path).unwrap_err();
            assert!(is_expected(&err), "{text:?} gave {err}");
            assert_eq!(fresh.get("WP_RADIUS"), 2.0);
        }
        std::fs::write(&path, [0xff, 0xfe, 0x00]).unwrap();
        assert!(ParamStore::new([A]).load(&path).is_err());
        let aside = mission::atomic::set_aside(&path).unwrap();
        assert!(aside.exists() && !path.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn any_value_a_parameter_takes_comes_back_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        const WIDE: ParamDef = ParamDef::real("X", "", -1e30, 1e30, 0.0, "any value");
        const GROUP: &[ParamDef] = &[WIDE];
        let dir = temp_dir("f32");
        let path = dir.join(PARAM_FILE);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(91);
        let mut values = vec![10.4f32, 9.1, 3.9, 57.123, -0.0, 1e-45];
        while values.len() < 10_000 {
            let v = f32::from_bits(rng.gen());
            if v.is_finite() && v.abs() <= 1e30 {
                values.push(v);
            }
        }
        for v in values {
            let mut s = ParamStore::new([GROUP]);
            s.set("X", v).unwrap();
            s.save(&path).unwrap();
            let mut back = ParamStore::new([GROUP]);
            back.load(&path).unwrap();
            assert_eq!(back.get("X").to_bits(), v.to_bits(), "{v:?}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn out_of_range_saved_values_are_reported_and_not_applied() {
        let dir = temp_dir("range");
        let path = dir.join(PARAM_FILE);
        std::fs::write(
            &path,
            format!("{FILE_HEADER}\nWP_RADIUS 500\nSYSID_THISMAV 4\n# end 2\n"),
        )
        .unwrap();
        let mut s = ParamStore::new([A]);
        let r = s.load(&path).unwrap();
        assert_eq!(r.applied, 1);
        assert_eq!(r.rejected.len(), 1);
        assert_eq!(s.get("WP_RADIUS"), 2.0);
        assert_eq!(s.get("SYSID_THISMAV"), 4.0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn param_ids_encode_and_decode() {
        let id = encode_param_id("SYSID_THISMAV");
        assert_eq!(decode_param_id(&id), Some("SYSID_THISMAV"));
        let full = encode_param_id("ABCDEFGHIJKLMNOP");
        assert_eq!(decode_param_id(&full), Some("ABCDEFGHIJKLMNOP"));
        assert_eq!(decode_param_id(&[0; 16]), None);
        let mut bad = [0u8; 16];
        bad[0] = 0xC3;
        assert_eq!(decode_param_id(&bad), None);
    }
}
