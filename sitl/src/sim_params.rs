//! Simulator parameters, ArduPilot SITL style: SIM_* parameters in each
//! boat's own parameter list (set from any ground station, kept in its
//! state directory like the others), read by the fleet at every step to
//! inject faults into what the simulated sensors deliver.

use autopilot::params::{ParamDef, ParamStore};
use autopilot::sensors::Measurement;

/// The simulator's parameters, added to each boat's store.
pub const PARAMS: &[ParamDef] = &[
    ParamDef::int(
        "SIM_GPS_DISABLE",
        0.0,
        1.0,
        0.0,
        "Simulator: 1 cuts the GPS (no fix reaches the autopilot)",
    ),
    ParamDef::real(
        "SIM_BATT_WEAK_V",
        "V",
        0.0,
        4.2,
        0.0,
        "Simulator: cell 1 of battery bank 1 reads this much below its true voltage (a weak cell)",
    ),
    ParamDef::int(
        "SIM_SONAR_FAIL",
        0.0,
        1.0,
        0.0,
        "Simulator: 1 fails the echosounder (no ping reaches the autopilot: no WATER_DEPTH, no sounding logged) until set back to 0",
    ),
];

/// The faults the SIM_* parameters ask for.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SimFaults {
    pub gps_disabled: bool,
    pub weak_cell_v: f64,
    pub sonar_failed: bool,
}

impl SimFaults {
    pub fn from_params(p: &ParamStore) -> Self {
        Self {
            gps_disabled: p.get("SIM_GPS_DISABLE") >= 1.0,
            weak_cell_v: f64::from(p.get("SIM_BATT_WEAK_V")),
            sonar_failed: p.get("SIM_SONAR_FAIL") >= 1.0,
        }
    }

    /// Applies the faults to one measurement; false when it is lost.
    pub fn apply(&self, m: &mut Measurement) -> bool {
        match m {
            Measurement::Gps(_) => !self.gps_disabled,
            Measurement::Depth(_) => !self.sonar_failed,
            Measurement::Battery(b) => {
                let c = &mut b.banks[0].cells_v[0];
                *c = (*c - self.weak_cell_v).max(0.0);
                true
            }
            _ => true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use autopilot::sensors::{BatteryBank, BatterySample, DepthSample};

    #[test]
    fn faults_follow_the_parameters_and_bad_values_are_refused() {
        let mut p = ParamStore::new([PARAMS]);
        assert_eq!(SimFaults::from_params(&p), SimFaults::default());
        assert!(p.set("SIM_GPS_DISABLE", 2.0).is_err());
        assert!(p.set("SIM_BATT_WEAK_V", -0.1).is_err());
        p.set("SIM_BATT_WEAK_V", 0.6).unwrap();
        p.set("SIM_GPS_DISABLE", 1.0).unwrap();
        let f = SimFaults::from_params(&p);
        let bank = BatteryBank {
            cells_v: [4.0; 4],
            current_a: 1.0,
            consumed_mah: 0.0,
            capacity_mah: 10_800.0,
        };
        let mut m = Measurement::Battery(BatterySample {
            t: 1.0,
            banks: [bank; 2],
        });
        assert!(f.apply(&mut m));
        let Measurement::Battery(b) = m else {
            unreachable!()
        };
        assert!((b.banks[0].cells_v[0] - 3.4).abs() < 1e-6);
        assert_eq!(b.banks[0].cells_v[1], 4.0);
        assert_eq!(b.banks[1].cells_v, [4.0; 4]);
    }

    #[test]
    fn sim_sonar_fail_drops_every_ping_until_it_is_set_back_to_zero() {
        let mut p = ParamStore::new([PARAMS]);
        let ping = Measurement::Depth(DepthSample {
            t: 3.0,
            depth_m: Some(4.2),
        });
        assert!(SimFaults::from_params(&p).apply(&mut ping.clone()));
        assert!(p.set("SIM_SONAR_FAIL", 2.0).is_err());
        p.set("SIM_SONAR_FAIL", 1.0).unwrap();
        let f = SimFaults::from_params(&p);
        assert!(f.sonar_failed);
        assert!(!f.apply(&mut ping.clone()));
        // The other sensors are not touched.
        let mut fix = Measurement::Battery(BatterySample {
            t: 3.0,
            banks: [BatteryBank {
                cells_v: [4.0; 4],
                current_a: 1.0,
                consumed_mah: 0.0,
                capacity_mah: 10_800.0,
            }; 2],
        });
        assert!(f.apply(&mut fix));
        p.set("SIM_SONAR_FAIL", 0.0).unwrap();
        assert!(SimFaults::from_params(&p).apply(&mut ping.clone()));
    }
}
