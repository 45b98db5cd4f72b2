//! A boat's state directory: its parameters (`params.txt`), accepted
//! plans (`mission.json`, `fence.json`, `rally.json`) and signing key
//! (`signing.key`: the key and the last timestamp used, mode 0600), all
//! written with [`mission::atomic`]. This is the only file I/O of the vehicle, and
//! it runs in the host, between protocol steps: the services themselves only
//! emit [`VehicleEvent`]s.
//!
//! What is found at start, and told (STATUSTEXT at start and again to every
//! ground station that connects later, and the log):
//! - temporary files left by a killed writer are removed;
//! - a file that is corrupt or truncated is renamed aside
//!   (`NAME.corrupt-N`, never overwriting an earlier one) and the defaults
//!   (or an empty plan) are used;
//! - a file that exists but cannot be read (permissions) is left where it is,
//!   and for parameters nothing is saved over it while the boat runs (the
//!   user's tuning is not replaced by defaults);
//! - a directory that cannot be written is said at once: changes will not
//!   survive a restart (uploads are then answered `MAV_MISSION_ERROR`).
//!
//! Host loop: `let (mut v, problems) = storage.open_boat(Some(sysid), now);`
//! then after every `handle`/step, `while let Some(e) = v.poll_event() {
//! storage.persist(&v, &e) }` (and [`Vehicle::plan_not_saved`] when a plan
//! could not be saved) before draining `poll_transmit`.

use std::path::{Path, PathBuf};

use mission::atomic;
use mission::item::{MissionPlan, MissionType};
use mission::store::{PlanStore, StoreError};

use fleet_link::signing::{wall_clock_timestamp, Signing};
use fleet_link::SecretKey;

use crate::autopilot::Autopilot;
use crate::model::VesselModel;
use crate::params::{ParamDef, ParamStore, PersistError, PARAM_FILE};

use super::backend::{Severity, VehicleBackend};
use super::boat::{boat_vehicle_with, param_defs};
use super::{Vehicle, VehicleEvent};

/// Why the state could not be written.
#[derive(Debug, thiserror::Error)]
pub enum StorageError {
    #[error("cannot save parameters to {path}: {source}")]
    Params {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "parameters not saved: {path} could not be read at start ({reason}) and is kept as it is"
    )]
    ParamsKept { path: String, reason: String },
    #[error(transparent)]
    Plan(#[from] StoreError),
    #[error("cannot save the signing key to {path}: {source}")]
    Signing {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "signing key not saved: {path} could not be read at start ({reason}) and is kept as it is"
    )]
    SigningKept { path: String, reason: String },
    #[error("cannot create state directory {path}: {source}")]
    Dir {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// One boat's state directory.
#[derive(Debug, Clone)]
pub struct BoatStorage {
    dir: PathBuf,
    plans: PlanStore,
    /// Why the parameter file must not be written over (it could not be
    /// read at start), if so.
    params_kept: Option<String>,
    /// The same for the signing file.
    signing_kept: Option<String>,
    /// Parameter groups the host adds to the boat's (the simulator's SIM_*).
    extra_params: Vec<&'static [ParamDef]>,
}

/// The signing state kept in the state directory: the key (all zeros:
/// signing off) and the last timestamp used
/// ([`fleet_link::Signing::to_store`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StoredSigning {
    pub key: SecretKey,
    pub timestamp: u64,
}

/// The signing file's name in the state directory.
pub const SIGNING_FILE: &str = "signing.key";
const SIGNING_HEADER: &str = "# survey-boat signing v1";

impl StoredSigning {
    fn to_text(self) -> String {
        format!(
            "{SIGNING_HEADER}\nkey {}\ntimestamp {}\n",
            self.key.to_hex(),
            self.timestamp
        )
    }

    fn parse(text: &str) -> Result<Self, String> {
        let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
        if lines.next() != Some(SIGNING_HEADER) {
            return Err(format!("the first line is not `{SIGNING_HEADER}`"));
        }
        let mut key = None;
        let mut timestamp = None;
        for (n, line) in lines.enumerate() {
            match line.split_once(' ') {
                Some(("key", v)) => key = Some(SecretKey::from_hex(v).map_err(|e| e.to_string())?),
                Some(("timestamp", v)) => {
                    timestamp = Some(
                        v.trim()
                            .parse::<u64>()
                            .map_err(|_| format!("timestamp `{v}` is not a whole number"))?,
                    )
                }
                _ => return Err(format!("line {}: `{line}` is not understood", n + 2)),
            }
        }
        Ok(Self {
            key: key.ok_or("no key line")?,
            timestamp: timestamp.ok_or("no timestamp line")?,
        })
    }
}

/// What was found when opening: the store to run with, the plans, and the
/// problems to tell the operator.
#[derive(Debug)]
pub struct Opened {
    pub params: ParamStore,
    pub plans: Vec<(MissionType, MissionPlan)>,
    /// The stored signing key and last timestamp, if any.
    pub signing: Option<StoredSigning>,
    pub problems: Vec<String>,
}

impl BoatStorage {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        let dir = dir.into();
        Self {
            plans: PlanStore::new(dir.clone()),
            dir,
            params_kept: None,
            signing_kept: None,
            extra_params: Vec::new(),
        }
    }

    /// Adds parameter groups of the host's to every store this opens.
    pub fn with_params(mut self, groups: impl IntoIterator<Item = &'static [ParamDef]>) -> Self {
        self.extra_params.extend(groups);
        self
    }

    pub fn signing_path(&self) -> PathBuf {
        self.dir.join(SIGNING_FILE)
    }

    /// Reads the signing file: `None` when there is none; a file that
    /// cannot be used is set aside, one that cannot be read is kept and
    /// never saved over; both are told in `problems` and leave signing off.
    fn load_signing(&mut self, problems: &mut Vec<String>) -> Option<StoredSigning> {
        let path = self.signing_path();
        self.signing_kept = None;
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            // No file, or no directory (told already as not writable).
            Err(e) if e.kind() == std::io::ErrorKind::NotFound || !self.dir.is_dir() => {
                return None
            }
            Err(e) => {
                problems.push(format!(
                    "Signing file unreadable ({e}): signing off, the file is kept"
                ));
                self.signing_kept = Some(e.to_string());
                return None;
            }
        };
        match StoredSigning::parse(&text) {
            Ok(s) => {
                #[cfg(unix)]
                {
                    use std::os::unix::fs::PermissionsExt;
                    let private = std::fs::Permissions::from_mode(0o600);
                    if let Ok(m) = std::fs::metadata(&path) {
                        if m.permissions().mode() & 0o077 != 0
                            && std::fs::set_permissions(&path, private).is_ok()
                        {
                            problems.push(format!(
                                "Signing file was readable by others: {} is now 0600",
                                path.display()
                            ));
                        }
                    }
                }
                Some(s)
            }
            Err(e) => {
                problems.push(format!(
                    "Signing file unusable: {e}{}; signing off",
                    moved_aside(&path)
                ));
                None
            }
        }
    }

    /// Saves the signing key and timestamp (mode 0600).
    pub fn save_signing(&self, s: StoredSigning) -> Result<(), StorageError> {
        let path = self.signing_path();
        if let Some(reason) = &self.signing_kept {
            return Err(StorageError::SigningKept {
                path: path.display().to_string(),
                reason: reason.clone(),
            });
        }
        std::fs::create_dir_all(&self.dir).map_err(|source| StorageError::Dir {
            path: self.dir.display().to_string(),
            source,
        })?;
        atomic::write_private(&path, s.to_text().as_bytes()).map_err(|source| {
            StorageError::Signing {
                path: path.display().to_string(),
                source,
            }
        })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn params_path(&self) -> PathBuf {
        self.dir.join(PARAM_FILE)
    }

    /// Reads the saved state (see the module docs for what happens to files
    /// that cannot be used). `sysid` overrides `SYSID_THISMAV` (the
    /// simulator numbers its boats).
    pub fn open(&mut self, sysid: Option<u8>) -> Opened {
        self.open_with(sysid, param_defs())
    }

    /// [`Self::open`] for a vehicle whose parameters are `groups` (the
    /// swarm coordinator's, not a boat's); `sysid` sets `SYSID_THISMAV`
    /// when the store has it.
    pub fn open_with(&mut self, sysid: Option<u8>, groups: Vec<&'static [ParamDef]>) -> Opened {
        let mut problems = Vec::new();
        for stale in atomic::clean_stale(&self.dir) {
            tracing::info!("removed {}, left by an interrupted write", stale.display());
        }
        if let Err(e) = atomic::check_writable(&self.dir) {
            problems.push(format!(
                "State dir {} not writable ({e}): changes will not be kept",
                self.dir.display()
            ));
        }
        let mut params =
            ParamStore::new(groups.into_iter().chain(self.extra_params.iter().copied()));
        let path = self.params_path();
        self.params_kept = None;
        match params.load(&path) {
            Ok(r) => {
                for (name, v) in &r.unknown {
                    problems.push(format!("Param file: unknown {name} = {v} kept"));
                }
                for (name, why) in &r.rejected {
                    problems.push(format!("Param file: {name} refused ({why}), default used"));
                }
            }
            Err(PersistError::Io(e)) => {
                problems.push(format!(
                    "Param file unreadable ({e}): defaults used, the file is kept"
                ));
                self.params_kept = Some(e.to_string());
            }
            Err(e) => problems.push(format!(
                "Param file unusable: {e}{}; defaults used",
                moved_aside(&path)
            )),
        }
        if let Some(id) = sysid {
            if let Err(e) = params.set("SYSID_THISMAV", f32::from(id)) {
                problems.push(format!("SYSID_THISMAV {id}: {e}"));
            }
        }
        let report = self.plans.load_all();
        for (t, e) in &report.problems {
            let aside = match e {
                StoreError::Corrupt { .. } | StoreError::Version { .. } => {
                    moved_aside(&self.plans.path(*t))
                }
                StoreError::Io { .. } => String::new(),
            };
            problems.push(format!("{} file unusable: {e}{aside}", t.name()));
        }
        let plans = [MissionType::Mission, MissionType::Fence, MissionType::Rally]
            .into_iter()
            .zip(report.plans)
            .filter(|(_, p)| !p.is_empty())
            .collect();
        let signing = self.load_signing(&mut problems);
        Opened {
            params,
            plans,
            signing,
            problems,
        }
    }

    /// A boat vehicle from the saved state; the problems found are standing
    /// notices of the vehicle (told now, and to every ground station that
    /// connects later) and returned.
    pub fn open_boat(&mut self, sysid: Option<u8>, now: f64) -> (Vehicle<Autopilot>, Vec<String>) {
        let (v, _, problems) = self.open_boat_signed(sysid, now);
        (v, problems)
    }

    /// [`Self::open_boat`], and the stored signing state for the host's
    /// links.
    pub fn open_boat_signed(
        &mut self,
        sysid: Option<u8>,
        now: f64,
    ) -> (Vehicle<Autopilot>, Option<StoredSigning>, Vec<String>) {
        self.open_boat_signed_with(&VesselModel::aauship(), sysid, now)
    }

    /// [`Self::open_boat_signed`] for the hull `model` instead of the seed's.
    pub fn open_boat_signed_with(
        &mut self,
        model: &VesselModel,
        sysid: Option<u8>,
        now: f64,
    ) -> (Vehicle<Autopilot>, Option<StoredSigning>, Vec<String>) {
        let o = self.open(sysid);
        let mut v = boat_vehicle_with(model, o.params, o.plans, now);
        for p in &o.problems {
            v.notice(Severity::Warning, p);
        }
        (v, o.signing, o.problems)
    }

    /// Saves what `event` says changed.
    pub fn persist<B: VehicleBackend>(
        &self,
        vehicle: &Vehicle<B>,
        event: &VehicleEvent,
    ) -> Result<(), StorageError> {
        std::fs::create_dir_all(&self.dir).map_err(|source| StorageError::Dir {
            path: self.dir.display().to_string(),
            source,
        })?;
        match event {
            VehicleEvent::ParamsChanged => {
                let path = self.params_path();
                if let Some(reason) = &self.params_kept {
                    return Err(StorageError::ParamsKept {
                        path: path.display().to_string(),
                        reason: reason.clone(),
                    });
                }
                vehicle
                    .backend()
                    .params()
                    .save(&path)
                    .map_err(|source| StorageError::Params {
                        path: path.display().to_string(),
                        source,
                    })
            }
            VehicleEvent::MissionChanged { mission_type, plan } => {
                Ok(self.plans.save(*mission_type, plan)?)
            }
            // A host whose links sign keeps its own timestamp and calls
            // `save_signing` with it; this is the timestamp for one that
            // has no other (the ground station's, unless it is ahead of
            // the clock).
            VehicleEvent::SigningKey {
                key,
                initial_timestamp,
            } => self.save_signing(StoredSigning {
                key: *key,
                timestamp: Signing::set_up(*key, 0, *initial_timestamp, wall_clock_timestamp())
                    .timestamp(),
            }),
        }
    }
}

/// Sets `path` aside; the text to append to the problem.
fn moved_aside(path: &Path) -> String {
    match atomic::set_aside(path) {
        Ok(to) => format!(", moved to {}", to.display()),
        Err(e) => format!(" (could not be moved aside: {e})"),
    }
}

#[cfg(test)]
mod tests {
    use fleet_link::dialect::*;

    use super::*;
    use crate::params::encode_param_id;
    use fleet_link::Origin;

    fn temp_dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("boat-storage-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn set(v: &mut Vehicle<Autopilot>, name: &str, value: f32) {
        v.handle(
            1.0,
            Origin::local(255, 190),
            &MavMessage::PARAM_SET(PARAM_SET_DATA {
                param_value: value,
                target_system: 0,
                target_component: 0,
                param_id: encode_param_id(name).into(),
                param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
            }),
        );
    }

    #[test]
    fn a_parameter_set_survives_a_restart() {
        let dir = temp_dir("restart");
        let mut storage = BoatStorage::new(&dir);
        let (mut v, problems) = storage.open_boat(Some(2), 0.0);
        assert!(problems.is_empty(), "{problems:?}");
        set(&mut v, "WP_SPEED", 1.25);
        set(&mut v, "WP_RADIUS", 1000.0); // refused: nothing to save
        while let Some(e) = v.poll_event() {
            storage.persist(&v, &e).unwrap();
        }
        let (v2, problems) = storage.open_boat(Some(2), 0.0);
        assert!(problems.is_empty(), "{problems:?}");
        assert_eq!(v2.backend().params().get("WP_SPEED"), 1.25);
        assert_eq!(v2.identity().system_id, 2);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The values users type, the edges of the format, then seeded random
    /// bit patterns (NaN payloads and infinities among them): 10 000 in all.
    fn awkward_f32s(seed: u64) -> Vec<f32> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut v = vec![
            10.4f32,
            9.1,
            3.9,
            57.123,
            0.1,
            1.0 / 3.0,
            0.0,
            -0.0,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            f32::from_bits(1),
            f32::from_bits(0x8000_0001),
            f32::from_bits(0x007F_FFFF),
            f32::MAX,
            f32::MIN,
            f32::EPSILON,
            1.0 + f32::EPSILON,
            16_777_217.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::NAN,
            f32::from_bits(0x7F80_0001),
            f32::from_bits(0xFFFF_FFFF),
        ];
        while v.len() < 10_000 {
            // Half subnormal or near the edges, half any pattern.
            let bits: u32 = rng.gen();
            v.push(f32::from_bits(match rng.gen_range(0..4) {
                0 => bits & 0x807F_FFFF,
                1 => bits | 0x7F00_0000,
                _ => bits,
            }));
        }
        v
    }

    fn persist_all(storage: &BoatStorage, v: &mut Vehicle<Autopilot>) {
        while let Some(e) = v.poll_event() {
            storage.persist(v, &e).unwrap();
        }
    }

    /// Uploads `items` through the vehicle's mission server as a client
    /// would (COUNT, then every requested item), persisting what the
    /// vehicle asks for before its answers leave; the final result.
    fn upload(
        storage: &BoatStorage,
        v: &mut Vehicle<Autopilot>,
        items: &[mission::item::MissionItem],
    ) -> MavMissionResult {
        let gcs = Origin::local(255, 190);
        v.handle(
            1.0,
            gcs,
            &MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count: items.len() as u16,
                target_system: 1,
                target_component: 1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                opaque_id: 0,
            }),
        );
        loop {
            persist_all(storage, v);
            let mut answered = false;
            while let Some(o) = v.poll_transmit(1.0) {
                match o.msg.typed() {
                    Some(MavMessage::MISSION_REQUEST_INT(r)) => {
                        let it = &items[r.seq as usize];
                        let m = mission::protocol::wire::int_msg(it, fleet_link::Addr::new(1, 1))
                            .unwrap();
                        v.handle(1.0, gcs, &MavMessage::MISSION_ITEM_INT(m));
                        answered = true;
                        break;
                    }
                    Some(MavMessage::MISSION_ACK(a)) => return a.mavtype,
                    _ => {}
                }
            }
            assert!(answered, "the upload stalled");
        }
    }

    /// Downloads the mission through the vehicle (REQUEST_LIST, then
    /// REQUEST_INT for every item), as the MISSION_ITEM_INTs it sends.
    fn download(v: &mut Vehicle<Autopilot>) -> Vec<MISSION_ITEM_INT_DATA> {
        let gcs = Origin::local(255, 190);
        let mt = MavMissionType::MAV_MISSION_TYPE_MISSION;
        v.handle(
            2.0,
            gcs,
            &MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 1,
                mission_type: mt,
            }),
        );
        let mut count = None;
        while let Some(o) = v.poll_transmit(2.0) {
            if let Some(MavMessage::MISSION_COUNT(c)) = o.msg.typed() {
                count = Some(c.count);
            }
        }
        let mut out = Vec::new();
        for seq in 0..count.expect("MISSION_COUNT") {
            v.handle(
                2.0,
                gcs,
                &MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                    seq,
                    target_system: 1,
                    target_component: 1,
                    mission_type: mt,
                }),
            );
            while let Some(o) = v.poll_transmit(2.0) {
                if let Some(MavMessage::MISSION_ITEM_INT(m)) = o.msg.typed() {
                    assert_eq!(m.seq, seq);
                    out.push(m.clone());
                }
            }
        }
        out
    }

    #[test]
    fn ten_thousand_awkward_f32s_in_a_plan_come_back_bit_for_bit_after_a_restart() {
        use mission::item::{cmd, MissionItem};
        // DO_CHANGE_SPEED in the mission frame: no parameter is validated,
        // so every bit pattern (NaN is legitimate in MAVLink mission
        // parameters, QGC's "no yaw") must be kept as it came.
        let values = awkward_f32s(10_400);
        let items: Vec<MissionItem> = values
            .chunks(5)
            .enumerate()
            .map(|(i, v)| {
                let mut it = MissionItem::command(i as u16, cmd::DO_CHANGE_SPEED, [0.0; 4]);
                (it.param1, it.param2, it.param3, it.param4, it.z) = (v[0], v[1], v[2], v[3], v[4]);
                it
            })
            .collect();
        let dir = temp_dir("plan-f32");
        let mut storage = BoatStorage::new(&dir);
        let (mut v, _) = storage.open_boat(Some(1), 0.0);
        assert_eq!(
            upload(&storage, &mut v, &items),
            MavMissionResult::MAV_MISSION_ACCEPTED
        );
        drop(v);
        let (mut v, problems) = BoatStorage::new(&dir).open_boat(Some(1), 0.0);
        assert!(problems.is_empty(), "{problems:?}");
        let back = download(&mut v);
        assert_eq!(back.len(), items.len());
        for (a, b) in items.iter().zip(&back) {
            for (k, x, y) in [
                ("param1", a.param1, b.param1),
                ("param2", a.param2, b.param2),
                ("param3", a.param3, b.param3),
                ("param4", a.param4, b.param4),
                ("z", a.z, b.z),
            ] {
                assert_eq!(
                    x.to_bits(),
                    y.to_bits(),
                    "seq {} {k}: {x:?} ({:#010x}) came back as {y:?} ({:#010x})",
                    a.seq,
                    x.to_bits(),
                    y.to_bits()
                );
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn ten_thousand_awkward_f32s_as_parameters_come_back_bit_for_bit_or_are_refused() {
        // A hundred parameters that take any finite value, set over the
        // vehicle's PARAM_SET in a hundred rounds, each round saved and the
        // state directory opened again. NaN and the infinities are refused
        // (the old value answers and stays, in memory and in the file).
        const N: usize = 100;
        let defs: Vec<ParamDef> = (0..N)
            .map(|i| {
                let name: &'static str = Box::leak(format!("RT_{i:03}").into_boxed_str());
                ParamDef::real(name, "", f32::MIN, f32::MAX, 0.0, "any finite value")
            })
            .collect();
        let group: &'static [ParamDef] = Box::leak(defs.into_boxed_slice());
        let values = awkward_f32s(91);
        let dir = temp_dir("param-f32");
        let mut expected = [0.0f32; N];
        let (mut refused, mut kept) = (0, 0);
        for round in values.chunks(N) {
            let mut storage = BoatStorage::new(&dir).with_params([group]);
            let (mut v, problems) = storage.open_boat(Some(1), 0.0);
            assert!(problems.is_empty(), "{problems:?}");
            for (i, d) in group.iter().enumerate() {
                let got = v.backend().params().get(d.name);
                assert_eq!(
                    got.to_bits(),
                    expected[i].to_bits(),
                    "{}: {:?} came back as {got:?}",
                    d.name,
                    expected[i]
                );
                kept += 1;
            }
            for (i, (d, &x)) in group.iter().zip(round).enumerate() {
                set(&mut v, d.name, x);
                if x.is_finite() {
                    expected[i] = x;
                } else {
                    refused += 1;
                }
                let answer = std::iter::from_fn(|| v.poll_transmit(1.0))
                    .find_map(|o| match o.msg.typed() {
                        Some(MavMessage::PARAM_VALUE(p)) => Some(p.param_value),
                        _ => None,
                    })
                    .expect("PARAM_VALUE answers every PARAM_SET");
                assert_eq!(answer.to_bits(), expected[i].to_bits(), "{}", d.name);
            }
            persist_all(&storage, &mut v);
        }
        assert_eq!(kept, 10_000);
        assert!(refused > 50, "{refused} non-finite values tried");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_negative_zero_set_alone_is_saved() {
        // -0.0 == 0.0 as numbers; the change is one of bits and must be
        // saved all the same (it was not, when compared as numbers).
        const G: &[ParamDef] = &[ParamDef::real("RT_ZERO", "", -1.0, 1.0, 0.0, "")];
        let dir = temp_dir("neg-zero");
        let mut storage = BoatStorage::new(&dir).with_params([G]);
        let (mut v, _) = storage.open_boat(Some(1), 0.0);
        set(&mut v, "RT_ZERO", -0.0);
        persist_all(&storage, &mut v);
        let (v, _) = BoatStorage::new(&dir)
            .with_params([G])
            .open_boat(Some(1), 0.0);
        assert_eq!(
            v.backend().params().get("RT_ZERO").to_bits(),
            (-0.0f32).to_bits()
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_hand_written_nan_in_the_parameter_file_is_refused_and_told() {
        let dir = temp_dir("param-nan");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join(PARAM_FILE),
            "# survey-boat parameters v1\nWP_SPEED NaN\nWP_RADIUS inf\n# end 2\n",
        )
        .unwrap();
        let (v, problems) = BoatStorage::new(&dir).open_boat(Some(1), 0.0);
        assert_eq!(problems.len(), 2, "{problems:?}");
        assert!(
            problems.iter().all(|p| p.contains("finite")),
            "{problems:?}"
        );
        let defaults = ParamStore::new(param_defs());
        for name in ["WP_SPEED", "WP_RADIUS"] {
            assert_eq!(v.backend().params().get(name), defaults.get(name));
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_signing_key_and_timestamp_survive_a_restart_in_an_owner_only_file() {
        let dir = temp_dir("signing");
        let mut storage = BoatStorage::new(&dir);
        let (_, none, problems) = storage.open_boat_signed(Some(1), 0.0);
        assert!(none.is_none() && problems.is_empty(), "{problems:?}");
        let stored = StoredSigning {
            key: SecretKey::from_passphrase("survey"),
            timestamp: 123_456_789,
        };
        storage.save_signing(stored).unwrap();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(storage.signing_path())
                .unwrap()
                .permissions()
                .mode();
            assert_eq!(mode & 0o777, 0o600);
        }
        let text = std::fs::read_to_string(storage.signing_path()).unwrap();
        assert!(text.starts_with(SIGNING_HEADER), "{text}");
        let (_, back, problems) = storage.open_boat_signed(Some(1), 0.0);
        assert!(problems.is_empty(), "{problems:?}");
        assert_eq!(back, Some(stored));
        // The zero key is kept too (signing off, the timestamp goes on).
        let off = StoredSigning {
            key: SecretKey::ZERO,
            timestamp: 223_456_789,
        };
        storage.save_signing(off).unwrap();
        assert_eq!(storage.open_boat_signed(Some(1), 0.0).1, Some(off));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn a_signing_file_readable_by_others_is_made_private_and_told() {
        use std::os::unix::fs::PermissionsExt;
        let dir = temp_dir("signing-open");
        let mut storage = BoatStorage::new(&dir);
        let stored = StoredSigning {
            key: SecretKey::from_passphrase("survey"),
            timestamp: 5,
        };
        storage.save_signing(stored).unwrap();
        let path = storage.signing_path();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        let (_, back, problems) = storage.open_boat_signed(Some(1), 0.0);
        assert_eq!(back, Some(stored));
        assert!(problems[0].contains("readable by others"), "{problems:?}");
        let mode = std::fs::metadata(&path).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_corrupt_signing_file_is_set_aside_and_signing_stays_off() {
        let dir = temp_dir("signing-corrupt");
        std::fs::create_dir_all(&dir).unwrap();
        for (n, text) in [
            (1, "key abc\n".to_string()),
            (2, format!("{SIGNING_HEADER}\nkey {}\n", "0".repeat(64))),
            (
                3,
                format!("{SIGNING_HEADER}\nkey {}\ntimestamp soon\n", "0".repeat(64)),
            ),
        ] {
            std::fs::write(dir.join(SIGNING_FILE), &text).unwrap();
            let mut storage = BoatStorage::new(&dir);
            let (_, signing, problems) = storage.open_boat_signed(Some(1), 0.0);
            assert_eq!(signing, None);
            assert_eq!(problems.len(), 1, "{problems:?}");
            assert!(
                problems[0].starts_with("Signing file unusable"),
                "{problems:?}"
            );
            let kept = dir.join(format!("{SIGNING_FILE}.corrupt-{n}"));
            assert_eq!(std::fs::read_to_string(kept).unwrap(), text);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_corrupt_parameter_file_is_set_aside_and_told() {
        let dir = temp_dir("corrupt");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join(PARAM_FILE),
            "# survey-boat parameters v1\nWP_SPEED fast\n# end 1\n",
        )
        .unwrap();
        let mut storage = BoatStorage::new(&dir);
        let (mut v, problems) = storage.open_boat(Some(1), 0.0);
        assert_eq!(problems.len(), 1);
        assert!(problems[0].contains("line 2"), "{}", problems[0]);
        assert!(dir.join("params.txt.corrupt-1").exists());
        assert_eq!(
            v.backend().params().get("WP_SPEED"),
            ParamStore::new(param_defs()).get("WP_SPEED")
        );
        let mut texts = Vec::new();
        while let Some(o) = v.poll_transmit(0.0) {
            if let Some(MavMessage::STATUSTEXT(s)) = o.msg.typed() {
                texts.push(s.severity);
            }
        }
        assert!(texts.contains(&MavSeverity::MAV_SEVERITY_WARNING));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn texts(v: &mut Vehicle<Autopilot>, now: f64) -> Vec<String> {
        let mut out = Vec::new();
        while let Some(o) = v.poll_transmit(now) {
            if let Some(MavMessage::STATUSTEXT(s)) = o.msg.typed() {
                out.push(s.text.to_str().unwrap_or("").to_string());
            }
        }
        out
    }

    #[test]
    fn a_second_corrupt_file_does_not_overwrite_the_first_copy() {
        let dir = temp_dir("corrupt-twice");
        std::fs::create_dir_all(&dir).unwrap();
        for (n, text) in [(1, "first bad\n"), (2, "second bad\n")] {
            std::fs::write(dir.join(PARAM_FILE), text).unwrap();
            std::fs::write(dir.join("mission.json"), text).unwrap();
            let mut storage = BoatStorage::new(&dir);
            let (_, problems) = storage.open_boat(Some(1), 0.0);
            assert_eq!(problems.len(), 2, "{problems:?}");
            let kept =
                std::fs::read_to_string(dir.join(format!("params.txt.corrupt-{n}"))).unwrap();
            assert_eq!(kept, text);
            assert!(dir.join(format!("mission.json.corrupt-{n}")).exists());
        }
        assert!(
            !dir.join("mission.json").exists(),
            "the next upload writes a fresh file"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_parameter_file_that_cannot_be_read_is_kept_and_never_saved_over() {
        // A directory where the file should be: it exists, and reading it
        // fails with an I/O error, as a file without read permission does.
        let dir = temp_dir("unreadable");
        std::fs::create_dir_all(dir.join(PARAM_FILE)).unwrap();
        let mut storage = BoatStorage::new(&dir);
        let (mut v, problems) = storage.open_boat(Some(1), 0.0);
        assert!(problems[0].contains("unreadable"), "{problems:?}");
        set(&mut v, "WP_SPEED", 1.25);
        let e = v.poll_event().expect("a change to save");
        let err = storage.persist(&v, &e).unwrap_err().to_string();
        assert!(err.contains("could not be read at start"), "{err}");
        assert!(dir.join(PARAM_FILE).is_dir(), "left as it was");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn leftovers_of_a_killed_write_are_removed_at_start() {
        let dir = temp_dir("stale");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(".mission.json.AbCd12.tmp"), "half a plan").unwrap();
        let mut storage = BoatStorage::new(&dir);
        let (_, problems) = storage.open_boat(Some(1), 0.0);
        assert!(problems.is_empty(), "{problems:?}");
        assert!(!dir.join(".mission.json.AbCd12.tmp").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_unwritable_state_dir_is_told_at_start_and_to_a_gcs_that_comes_later() {
        let dir = temp_dir("not-a-dir");
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("plain-file");
        std::fs::write(&file, "x").unwrap();
        let mut storage = BoatStorage::new(file.join("sys001"));
        let (mut v, problems) = storage.open_boat(Some(1), 0.0);
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert!(problems[0].contains("not writable"), "{}", problems[0]);
        assert!(texts(&mut v, 0.0)
            .iter()
            .any(|t| t.contains("not writable")));
        // A ground station connects a minute later and is told too.
        v.handle(
            60.0,
            Origin::local(255, 190),
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: MavType::MAV_TYPE_GCS,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }),
        );
        let later = texts(&mut v, 60.0);
        assert!(
            later.iter().any(|t| t.contains("not writable")),
            "{later:?}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
