//! Accepted plans on disk, one JSON file per mission type in the boat's state
//! directory (`mission.json`, `fence.json`, `rally.json`).
//!
//! Writes are atomic ([`crate::atomic::write`]): a crash or kill -9 leaves
//! either the old plan or the new one, never a mix. Every float is kept bit for bit (QGC's
//! NaN yaw included), and the file carries the plan's opaque id, which is a
//! CRC of its content: a file that was truncated or edited by hand fails to
//! load with a clear error instead of giving the boat a different mission.
//! Loading never panics; [`PlanStore::load_all`] starts a vehicle with empty
//! plans for files it cannot read and reports why.

use std::fs;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::item::{MissionItem, MissionPlan, MissionType};
use crate::protocol::plan_id;

/// The `format` field of a plan file.
pub const FORMAT: &str = "mission-plan";
/// The current `version` field; older versions are converted on load.
pub const VERSION: u32 = 1;

/// Why a plan could not be stored or loaded.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a readable plan file ({reason})")]
    Corrupt { path: String, reason: String },
    #[error("{path}: plan file version {found} is newer than this software reads ({VERSION})")]
    Version { path: String, found: u32 },
}

/// An f32 that survives JSON bit for bit: finite values as numbers (the
/// shortest decimal that reads back to the same f64, hence the same f32),
/// the rest as strings: "NaN" (the canonical quiet NaN), "nan:0x7fc00001"
/// (any other NaN), "inf", "-inf".
#[derive(Debug, Clone, Copy)]
struct ExactF32(f32);

const CANONICAL_NAN: u32 = 0x7FC0_0000;

impl Serialize for ExactF32 {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let v = self.0;
        if v.is_finite() {
            s.serialize_f64(v as f64)
        } else if v.is_nan() && v.to_bits() == CANONICAL_NAN {
            s.serialize_str("NaN")
        } else if v.is_nan() {
            s.serialize_str(&format!("nan:{:#010x}", v.to_bits()))
        } else if v > 0.0 {
            s.serialize_str("inf")
        } else {
            s.serialize_str("-inf")
        }
    }
}

impl<'de> Deserialize<'de> for ExactF32 {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Repr {
            Num(f64),
            Text(String),
        }
        use serde::de::Error;
        match Repr::deserialize(d)? {
            Repr::Num(v) => {
                let f = v as f32;
                if f as f64 != v {
                    return Err(D::Error::custom(format!("{v} is not an f32")));
                }
                Ok(Self(f))
            }
            Repr::Text(t) => match t.as_str() {
                "NaN" => Ok(Self(f32::from_bits(CANONICAL_NAN))),
                "inf" => Ok(Self(f32::INFINITY)),
                "-inf" => Ok(Self(f32::NEG_INFINITY)),
                other => other
                    .strip_prefix("nan:0x")
                    .and_then(|h| u32::from_str_radix(h, 16).ok())
                    .map(f32::from_bits)
                    .filter(|v| v.is_nan())
                    .map(Self)
                    .ok_or_else(|| D::Error::custom(format!("{other:?} is not a number"))),
            },
        }
    }
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StoredItem {
    seq: u16,
    frame: u8,
    command: u16,
    current: u8,
    autocontinue: u8,
    params: [ExactF32; 4],
    x: i32,
    y: i32,
    z: ExactF32,
}

#[derive(Debug, Serialize, Deserialize)]
struct StoredPlan {
    format: String,
    version: u32,
    mission_type: String,
    /// The plan id ([`plan_id`]); checked on load.
    opaque_id: u32,
    items: Vec<StoredItem>,
}

/// What [`PlanStore::load_all`] found.
#[derive(Debug, Default)]
pub struct LoadReport {
    /// The plans, indexed by `MissionType as usize`; empty where none was
    /// stored or the file could not be read.
    pub plans: [MissionPlan; 3],
    /// Files that could not be read (the vehicle starts with an empty plan of
    /// that type and should say so).
    pub problems: Vec<(MissionType, StoreError)>,
}

/// The plans of one vehicle in a state directory.
#[derive(Debug, Clone)]
pub struct PlanStore {
    dir: PathBuf,
}

impl PlanStore {
    /// A store in `dir` (created on the first save).
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into() }
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The file of a mission type.
    pub fn path(&self, t: MissionType) -> PathBuf {
        self.dir.join(format!("{}.json", t.name()))
    }

    /// Store `plan` as the plan of type `t`, atomically.
    pub fn save(&self, t: MissionType, plan: &MissionPlan) -> Result<(), StoreError> {
        let path = self.path(t);
        let io = |source| StoreError::Io {
            path: path.display().to_string(),
            source,
        };
        let stored = StoredPlan {
            format: FORMAT.into(),
            version: VERSION,
            mission_type: t.name().into(),
            opaque_id: plan_id(t, plan),
            items: plan
                .items
                .iter()
                .map(|it| StoredItem {
                    seq: it.seq,
                    frame: it.frame,
                    command: it.command,
                    current: it.current,
                    autocontinue: it.autocontinue,
                    params: [it.param1, it.param2, it.param3, it.param4].map(ExactF32),
                    x: it.x,
                    y: it.y,
                    z: ExactF32(it.z),
                })
                .collect(),
        };
        let mut text = serde_json::to_vec_pretty(&stored).expect("plans always serialise");
        text.push(b'\n');
        fs::create_dir_all(&self.dir).map_err(io)?;
        crate::atomic::write(&path, &text).map_err(io)
    }

    /// Load the plan of type `t`; `Ok(None)` when none was ever stored.
    pub fn load(&self, t: MissionType) -> Result<Option<MissionPlan>, StoreError> {
        let path = self.path(t);
        let p = || path.display().to_string();
        let bytes = match fs::read(&path) {
            Ok(b) => b,
            // No file, or no directory for it: nothing stored yet.
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::NotFound | std::io::ErrorKind::NotADirectory
                ) =>
            {
                return Ok(None)
            }
            Err(source) => return Err(StoreError::Io { path: p(), source }),
        };
        decode(t, &bytes, &p()).map(Some)
    }

    /// Load every mission type; unreadable files become empty plans and are
    /// listed in the report.
    pub fn load_all(&self) -> LoadReport {
        let mut r = LoadReport::default();
        for t in crate::protocol::wire::ALL_TYPES {
            match self.load(t) {
                Ok(Some(p)) => r.plans[t as usize] = p,
                Ok(None) => {}
                Err(e) => r.problems.push((t, e)),
            }
        }
        r
    }
}

/// The plan of type `t` in the bytes of a plan file ([`PlanStore::save`]'s);
/// `path` names the file in errors.
pub fn decode(t: MissionType, bytes: &[u8], path: &str) -> Result<MissionPlan, StoreError> {
    let p = || path.to_string();
    let corrupt = |reason: String| StoreError::Corrupt { path: p(), reason };
    let stored: StoredPlan = serde_json::from_slice(bytes).map_err(|e| corrupt(e.to_string()))?;
    if stored.format != FORMAT {
        return Err(corrupt(format!("format {:?}", stored.format)));
    }
    if stored.version > VERSION {
        return Err(StoreError::Version {
            path: p(),
            found: stored.version,
        });
    }
    if stored.mission_type != t.name() {
        return Err(corrupt(format!("holds a {} plan", stored.mission_type)));
    }
    let mut items = Vec::with_capacity(stored.items.len());
    for (i, s) in stored.items.iter().enumerate() {
        if s.seq as usize != i {
            return Err(corrupt(format!("item {i} has seq {}", s.seq)));
        }
        items.push(MissionItem {
            seq: s.seq,
            frame: s.frame,
            command: s.command,
            current: s.current,
            autocontinue: s.autocontinue,
            param1: s.params[0].0,
            param2: s.params[1].0,
            param3: s.params[2].0,
            param4: s.params[3].0,
            x: s.x,
            y: s.y,
            z: s.z.0,
            mission_type: t,
        });
    }
    let plan = MissionPlan::new(items);
    let id = plan_id(t, &plan);
    if id != stored.opaque_id {
        return Err(corrupt(format!(
            "content does not match its id ({id:#x} != {:#x})",
            stored.opaque_id
        )));
    }
    Ok(plan)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::Geo;
    use crate::item::cmd;
    use std::sync::atomic::{AtomicU32, Ordering};

    fn temp_dir() -> PathBuf {
        static N: AtomicU32 = AtomicU32::new(0);
        let d = std::env::temp_dir().join(format!(
            "plan-store-test-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = fs::remove_dir_all(&d);
        d
    }

    fn plan() -> MissionPlan {
        let mut odd = MissionItem::command(2, cmd::DO_CHANGE_SPEED, [1.0, 1.5, -1.0, 0.0]);
        odd.param2 = -0.0;
        odd.param3 = f32::from_bits(0x7FC0_0001);
        odd.param4 = f32::NEG_INFINITY;
        odd.z = 1e-45; // subnormal
        MissionPlan::new(vec![
            MissionItem::waypoint(0, Geo::new(57.0480123, 9.9180456, 0.0)),
            MissionItem::waypoint(1, Geo::new(-33.8688, 151.2093, 2.25)),
            odd,
        ])
    }

    #[test]
    fn saves_and_loads_bit_for_bit() {
        let s = PlanStore::new(temp_dir());
        assert!(s.load(MissionType::Mission).unwrap().is_none());
        let p = plan();
        s.save(MissionType::Mission, &p).unwrap();
        let back = s.load(MissionType::Mission).unwrap().unwrap();
        assert!(back.same_bits(&p));
        // Replacing keeps one file and no temporary.
        s.save(MissionType::Mission, &MissionPlan::default())
            .unwrap();
        assert!(s.load(MissionType::Mission).unwrap().unwrap().is_empty());
        let names: Vec<_> = fs::read_dir(s.dir())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("mission.json")]);
        fs::remove_dir_all(s.dir()).unwrap();
    }

    #[test]
    fn every_f32_comes_back_bit_for_bit_the_ordinary_ones_too() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(10_400);
        // The values users type (a hold time of 10.4 s came back as
        // "10.399999618530272 is not an f32" once), then any bit pattern.
        let mut values: Vec<f32> = vec![10.4, 9.1, 3.9, 57.123, 0.1, 1.0 / 3.0, 1e-7, 3.4e38];
        while values.len() < 10_000 {
            values.push(f32::from_bits(rng.gen()));
        }
        let items: Vec<MissionItem> = values
            .chunks(5)
            .enumerate()
            .map(|(i, v)| {
                let mut it = MissionItem::command(i as u16, cmd::DO_CHANGE_SPEED, [0.0; 4]);
                let v = |k: usize| v.get(k).copied().unwrap_or(0.0);
                (it.param1, it.param2, it.param3, it.param4, it.z) = (v(0), v(1), v(2), v(3), v(4));
                it
            })
            .collect();
        let p = MissionPlan::new(items);
        let s = PlanStore::new(temp_dir());
        s.save(MissionType::Mission, &p).unwrap();
        let back = s.load(MissionType::Mission).unwrap().unwrap();
        for (a, b) in p.items.iter().zip(&back.items) {
            for (x, y) in [
                (a.param1, b.param1),
                (a.param2, b.param2),
                (a.param3, b.param3),
                (a.param4, b.param4),
                (a.z, b.z),
            ] {
                assert_eq!(x.to_bits(), y.to_bits(), "{x:?} came back as {y:?}");
            }
        }
        fs::remove_dir_all(s.dir()).unwrap();
    }

    #[test]
    fn a_truncated_or_edited_file_is_a_clear_error_and_load_all_goes_on() {
        let s = PlanStore::new(temp_dir());
        let mut rally = plan();
        rally.items.truncate(2);
        for it in &mut rally.items {
            it.command = cmd::NAV_RALLY_POINT;
            it.mission_type = MissionType::Rally;
        }
        s.save(MissionType::Mission, &plan()).unwrap();
        s.save(MissionType::Rally, &rally).unwrap();
        let path = s.path(MissionType::Mission);
        let text = fs::read_to_string(&path).unwrap();
        fs::write(&path, &text[..text.len() / 2]).unwrap();
        let e = s.load(MissionType::Mission).unwrap_err();
        assert!(matches!(e, StoreError::Corrupt { .. }), "{e}");
        assert!(e.to_string().contains("mission.json"));

        // A changed coordinate no longer matches the stored id.
        fs::write(&path, text.replace("570480123", "570480124")).unwrap();
        let e = s.load(MissionType::Mission).unwrap_err();
        assert!(e.to_string().contains("does not match"), "{e}");

        let r = s.load_all();
        assert!(r.plans[0].is_empty());
        assert!(r.plans[2].same_bits(&rally), "the other plans still load");
        assert_eq!(r.problems.len(), 1);
        assert_eq!(r.problems[0].0, MissionType::Mission);
        fs::remove_dir_all(s.dir()).unwrap();
    }

    #[test]
    fn newer_versions_and_wrong_types_are_refused() {
        let s = PlanStore::new(temp_dir());
        s.save(MissionType::Fence, &MissionPlan::default()).unwrap();
        let path = s.path(MissionType::Fence);
        let text = fs::read_to_string(&path).unwrap();
        fs::write(&path, text.replace("\"version\": 1", "\"version\": 7")).unwrap();
        assert!(matches!(
            s.load(MissionType::Fence),
            Err(StoreError::Version { found: 7, .. })
        ));
        fs::copy(&path, s.path(MissionType::Rally)).unwrap();
        fs::write(&path, &text).unwrap();
        fs::copy(&path, s.path(MissionType::Rally)).unwrap();
        let e = s.load(MissionType::Rally).unwrap_err();
        assert!(e.to_string().contains("holds a fence plan"), "{e}");
        fs::write(&path, b"\0\0\0").unwrap();
        assert!(s.load(MissionType::Fence).is_err());
        fs::remove_dir_all(s.dir()).unwrap();
    }

    #[test]
    fn an_unwritable_directory_is_an_io_error() {
        let d = temp_dir();
        fs::write(&d, b"a file, not a directory").unwrap();
        let s = PlanStore::new(&d);
        let e = s.save(MissionType::Mission, &plan()).unwrap_err();
        assert!(matches!(e, StoreError::Io { .. }), "{e}");
        fs::remove_file(&d).unwrap();
    }
}
