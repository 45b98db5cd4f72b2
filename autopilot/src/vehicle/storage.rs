//! A boat's state directory: its parameters (`params.txt`) and accepted
//! plans (`mission.json`, `fence.json`, `rally.json`), both written
//! atomically. This is the only file I/O of the vehicle, and it runs in the
//! host, between protocol steps: the services themselves only emit
//! [`VehicleEvent`]s.
//!
//! Host loop: `let (mut v, problems) = storage.open_boat(Some(sysid), now)?;`
//! then after every `handle`/step, `while let Some(e) = v.poll_event() {
//! storage.persist(&v, &e) }` before draining `poll_transmit`.

use std::path::{Path, PathBuf};

use mission::item::{MissionPlan, MissionType};
use mission::store::PlanStore;

use crate::autopilot::Autopilot;
use crate::params::{self, ParamStore, PARAM_FILE};

use super::backend::{Severity, VehicleBackend};
use super::boat::{boat_vehicle, param_defs};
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
    #[error(transparent)]
    Plan(#[from] mission::store::StoreError),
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
}

/// What was found when opening: the store to run with, the plans, and the
/// problems to tell the operator (each already sent as STATUSTEXT by
/// [`BoatStorage::open_boat`]).
#[derive(Debug)]
pub struct Opened {
    pub params: ParamStore,
    pub plans: Vec<(MissionType, MissionPlan)>,
    pub problems: Vec<String>,
}

impl BoatStorage {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        let dir = dir.into();
        Self {
            plans: PlanStore::new(dir.clone()),
            dir,
        }
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn params_path(&self) -> PathBuf {
        self.dir.join(PARAM_FILE)
    }

    /// Reads the saved state. A corrupt parameter file is set aside
    /// (`params.txt.corrupt`) and the defaults are used; unknown names are
    /// kept and reported; an unreadable plan file gives an empty plan.
    /// `sysid` overrides `SYSID_THISMAV` (the simulator numbers its boats).
    pub fn open(&self, sysid: Option<u8>) -> Opened {
        let mut params = ParamStore::new(param_defs());
        let mut problems = Vec::new();
        let path = self.params_path();
        match params.load(&path) {
            Ok(r) => {
                for (name, v) in &r.unknown {
                    problems.push(format!("Param file: unknown {name} = {v} kept"));
                }
                for (name, why) in &r.rejected {
                    problems.push(format!("Param file: {name} refused ({why}), default used"));
                }
            }
            Err(e) => {
                let aside = params::set_aside(&path)
                    .map(|p| format!(", moved to {}", p.display()))
                    .unwrap_or_default();
                problems.push(format!("Param file unusable: {e}{aside}; defaults used"));
            }
        }
        if let Some(id) = sysid {
            if let Err(e) = params.set("SYSID_THISMAV", f32::from(id)) {
                problems.push(format!("SYSID_THISMAV {id}: {e}"));
            }
        }
        let report = self.plans.load_all();
        for (t, e) in &report.problems {
            problems.push(format!("{} file unusable: {e}", t.name()));
        }
        let plans = [MissionType::Mission, MissionType::Fence, MissionType::Rally]
            .into_iter()
            .zip(report.plans)
            .filter(|(_, p)| !p.is_empty())
            .collect();
        Opened {
            params,
            plans,
            problems,
        }
    }

    /// A boat vehicle from the saved state; the problems found are told to
    /// the operator as warnings and returned.
    pub fn open_boat(&self, sysid: Option<u8>, now: f64) -> (Vehicle<Autopilot>, Vec<String>) {
        let o = self.open(sysid);
        let mut v = boat_vehicle(o.params, o.plans, now);
        for p in &o.problems {
            v.text(Severity::Warning, p);
        }
        (v, o.problems)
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
        }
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
        let storage = BoatStorage::new(&dir);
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

    #[test]
    fn a_corrupt_parameter_file_is_set_aside_and_told() {
        let dir = temp_dir("corrupt");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join(PARAM_FILE),
            "# survey-boat parameters v1\nWP_SPEED fast\n# end 1\n",
        )
        .unwrap();
        let storage = BoatStorage::new(&dir);
        let (mut v, problems) = storage.open_boat(Some(1), 0.0);
        assert_eq!(problems.len(), 1);
        assert!(problems[0].contains("line 2"), "{}", problems[0]);
        assert!(dir.join("params.txt.corrupt").exists());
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
}
