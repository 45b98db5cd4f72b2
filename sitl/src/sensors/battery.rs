//! The battery (plant) and its monitor (sensor), app. F.
//!
//! The seed's boat carries six 3600 mAh 4S1P LiPo packs in two banks; the
//! monitor reads the four series cells of each bank. Here each bank is three
//! packs in parallel: four series cell groups of 3 x 3600 = 10800 mAh. Each
//! cell group has its own state of charge, capacity and resistance (a small
//! seeded imbalance). Its voltage is the open-circuit voltage of its state
//! of charge (3.6 V empty, the minimum allowed, to 4.2 V full) minus the drop
//! over a series resistance and one RC polarisation branch: under load the
//! voltage sags at once and then slowly, and at rest it recovers a little.
//!
//! Load: each bank feeds one main propeller and one bow thruster (bank 0:
//! starboard main and fore bow; bank 1: port main and aft bow) and half the
//! hotel load. Electrical power of a propeller is the momentum-theory power
//! `T (u_a + v_i) / eta`, `v_i` the induced velocity of an actuator disk.

use autopilot::sensors::thruster::{BOW_AFT, BOW_FORE, MAIN_PORT, MAIN_STARBOARD};
use autopilot::sensors::{BatteryBank, BatterySample};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::{check_non_negative, check_rate, Schedule};
use crate::boat::Truth;

/// Open-circuit voltage of a LiPo cell at state of charge 0, 0.1, .., 1, V.
const OCV: [f64; 11] = [
    3.60, 3.68, 3.73, 3.77, 3.80, 3.84, 3.88, 3.94, 4.01, 4.10, 4.20,
];

/// Open-circuit voltage of a cell, V, at state of charge `soc` (0..1).
pub fn ocv(soc: f64) -> f64 {
    let x = soc.clamp(0.0, 1.0) * 10.0;
    let i = (x.floor() as usize).min(9);
    let t = x - i as f64;
    OCV[i] + t * (OCV[i + 1] - OCV[i])
}

/// Battery and monitor settings.
#[derive(Debug, Clone, PartialEq)]
pub struct BatteryConfig {
    /// Monitor readings per second.
    pub rate_hz: f64,
    /// Capacity of one bank (each series cell group), mAh.
    pub capacity_mah: f64,
    /// State of charge at start, 0..1.
    pub initial_soc: f64,
    /// Series resistance of a cell group, ohm.
    pub r0_ohm: f64,
    /// Polarisation branch: resistance (ohm) and time constant (s).
    pub r1_ohm: f64,
    pub rc_time_s: f64,
    /// Electronics (computer, radio, GNSS, sounder), W, shared by the banks.
    pub hotel_w: f64,
    /// Propeller disk area (m^2) and motor-propeller efficiency (0..1].
    pub prop_area_m2: f64,
    pub prop_efficiency: f64,
    /// Cell-to-cell spread (1 sigma): state of charge, capacity fraction,
    /// resistance fraction.
    pub imbalance_soc: f64,
    pub imbalance_capacity: f64,
    pub imbalance_resistance: f64,
    /// Monitor noise: cell voltage (V) and current (A), 1 sigma.
    pub cell_noise_v: f64,
    pub current_noise_a: f64,
}

impl Default for BatteryConfig {
    fn default() -> Self {
        Self {
            rate_hz: 2.0,
            capacity_mah: 10_800.0,
            initial_soc: 1.0,
            r0_ohm: 0.010,
            r1_ohm: 0.008,
            rc_time_s: 30.0,
            hotel_w: 6.0,
            prop_area_m2: 1.26e-3,
            prop_efficiency: 0.35,
            imbalance_soc: 0.01,
            imbalance_capacity: 0.02,
            imbalance_resistance: 0.1,
            cell_noise_v: 0.002,
            current_noise_a: 0.02,
        }
    }
}

impl BatteryConfig {
    pub fn validate(&self, dt: f64) -> Result<(), String> {
        check_rate("battery.rate_hz", self.rate_hz, 0.1, 100.0, dt)?;
        for (name, v) in [
            ("battery.capacity_mah", self.capacity_mah),
            ("battery.rc_time_s", self.rc_time_s),
            ("battery.prop_area_m2", self.prop_area_m2),
            ("battery.prop_efficiency", self.prop_efficiency),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name}: must be positive, got {v}"));
            }
        }
        if self.prop_efficiency > 1.0 {
            return Err(format!(
                "battery.prop_efficiency: at most 1, got {}",
                self.prop_efficiency
            ));
        }
        if !(0.0..=1.0).contains(&self.initial_soc) {
            return Err(format!(
                "battery.initial_soc: must be 0..1, got {}",
                self.initial_soc
            ));
        }
        for (name, v) in [
            ("battery.r0_ohm", self.r0_ohm),
            ("battery.r1_ohm", self.r1_ohm),
            ("battery.hotel_w", self.hotel_w),
            ("battery.imbalance_soc", self.imbalance_soc),
            ("battery.imbalance_capacity", self.imbalance_capacity),
            ("battery.imbalance_resistance", self.imbalance_resistance),
            ("battery.cell_noise_v", self.cell_noise_v),
            ("battery.current_noise_a", self.current_noise_a),
        ] {
            check_non_negative(name, v)?;
        }
        if self.imbalance_capacity > 0.2 || self.imbalance_resistance > 0.5 {
            return Err(
                "battery.imbalance_*: capacity spread at most 0.2, resistance at most 0.5".into(),
            );
        }
        Ok(())
    }
}

/// True state of one bank.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BankTruth {
    /// Terminal voltage of each series cell group, V.
    pub cells_v: [f64; 4],
    /// State of charge of each cell group, 0..1.
    pub cell_soc: [f64; 4],
    /// Current out of the bank, A.
    pub current_a: f64,
    /// Charge drawn since start, mAh.
    pub consumed_mah: f64,
    /// Nominal capacity, mAh.
    pub capacity_mah: f64,
}

impl BankTruth {
    /// The lowest cell's state of charge, 0..1: what limits the bank.
    pub fn soc(&self) -> f64 {
        self.cell_soc.iter().copied().fold(1.0, f64::min)
    }
}

#[derive(Debug, Clone, Copy)]
struct Cell {
    soc: f64,
    capacity_as: f64,
    r0: f64,
    v_rc: f64,
}

/// Both banks.
#[derive(Debug, Clone)]
pub struct BatteryPack {
    cfg: BatteryConfig,
    cells: [[Cell; 4]; 2],
    banks: [BankTruth; 2],
    /// Discretisation of the RC branch for step `rc_dt`.
    rc_dt: f64,
    rc_k: f64,
}

impl BatteryPack {
    /// Draws the cell-to-cell imbalance from `rng`.
    pub fn new(cfg: BatteryConfig, rng: &mut ChaCha8Rng) -> Self {
        let mut n = || rng.sample::<f64, _>(StandardNormal);
        let mut cells = [[Cell {
            soc: 0.0,
            capacity_as: 0.0,
            r0: 0.0,
            v_rc: 0.0,
        }; 4]; 2];
        for bank in &mut cells {
            for c in bank.iter_mut() {
                c.soc = (cfg.initial_soc - (cfg.imbalance_soc * n()).abs()).clamp(0.0, 1.0);
                c.capacity_as = cfg.capacity_mah * 3.6 * (1.0 + cfg.imbalance_capacity * n());
                c.r0 = cfg.r0_ohm * (1.0 + cfg.imbalance_resistance * n()).max(0.1);
            }
        }
        let mut pack = Self {
            banks: [BankTruth {
                cells_v: [0.0; 4],
                cell_soc: [0.0; 4],
                current_a: 0.0,
                consumed_mah: 0.0,
                capacity_mah: cfg.capacity_mah,
            }; 2],
            cfg,
            cells,
            rc_dt: f64::NAN,
            rc_k: 0.0,
        };
        pack.update_truth([0.0; 2]);
        pack
    }

    fn update_truth(&mut self, current: [f64; 2]) {
        for (b, bank) in self.banks.iter_mut().enumerate() {
            bank.current_a = current[b];
            for (k, c) in self.cells[b].iter().enumerate() {
                bank.cell_soc[k] = c.soc;
                bank.cells_v[k] = ocv(c.soc) - current[b] * c.r0 - c.v_rc;
            }
        }
    }

    /// Electrical power of one thruster giving `thrust_n` N with the boat at
    /// surge speed `u` m/s, W.
    pub fn thruster_power_w(&self, thrust_n: f64, u: f64) -> f64 {
        let t = thrust_n.abs();
        if t == 0.0 {
            return 0.0;
        }
        let ua = (u * thrust_n.signum()).max(0.0);
        let disk = 2.0 * t / (1000.0 * self.cfg.prop_area_m2);
        let vi = 0.5 * (-ua + (ua * ua + disk).sqrt());
        t * (ua + vi) / self.cfg.prop_efficiency
    }

    /// Advances by `dt` s with the delivered thrust per thruster (N) at surge
    /// speed `u` (m/s).
    pub fn step(&mut self, dt: f64, thrust_n: &[f64; 4], u: f64) {
        let hotel = 0.5 * self.cfg.hotel_w;
        let p = [
            hotel
                + self.thruster_power_w(thrust_n[MAIN_STARBOARD], u)
                + self.thruster_power_w(thrust_n[BOW_FORE], 0.0),
            hotel
                + self.thruster_power_w(thrust_n[MAIN_PORT], u)
                + self.thruster_power_w(thrust_n[BOW_AFT], 0.0),
        ];
        if dt != self.rc_dt {
            self.rc_dt = dt;
            self.rc_k = 1.0 - (-dt / self.cfg.rc_time_s).exp();
        }
        let k = self.rc_k;
        let mut current = [0.0; 2];
        for b in 0..2 {
            let v_bank: f64 = self.banks[b].cells_v.iter().sum::<f64>().max(1.0);
            let i = p[b] / v_bank;
            current[b] = i;
            for c in &mut self.cells[b] {
                c.soc = (c.soc - i * dt / c.capacity_as).max(0.0);
                c.v_rc += k * (i * self.cfg.r1_ohm - c.v_rc);
            }
            self.banks[b].consumed_mah += i * dt / 3.6;
        }
        self.update_truth(current);
    }

    pub fn truth(&self) -> [BankTruth; 2] {
        self.banks
    }
}

/// The battery monitor: ADC readings of each cell and the bank current.
#[derive(Debug, Clone)]
pub struct BatteryMonitor {
    pub cfg: BatteryConfig,
    schedule: Schedule,
    rng: ChaCha8Rng,
}

impl BatteryMonitor {
    pub fn new(cfg: BatteryConfig, rng: ChaCha8Rng) -> Self {
        Self {
            schedule: Schedule::new(cfg.rate_hz),
            cfg,
            rng,
        }
    }

    /// A reading if one is due at `truth.t`.
    pub fn sample(&mut self, truth: &Truth) -> Option<BatterySample> {
        if !self.schedule.due(truth.t) {
            return None;
        }
        let mut banks = [BatteryBank {
            cells_v: [0.0; 4],
            current_a: 0.0,
            consumed_mah: 0.0,
            capacity_mah: 0.0,
        }; 2];
        for (out, tb) in banks.iter_mut().zip(&truth.battery) {
            for (v, tv) in out.cells_v.iter_mut().zip(&tb.cells_v) {
                *v = tv + self.cfg.cell_noise_v * self.rng.sample::<f64, _>(StandardNormal);
            }
            out.current_a =
                tb.current_a + self.cfg.current_noise_a * self.rng.sample::<f64, _>(StandardNormal);
            out.consumed_mah = tb.consumed_mah;
            out.capacity_mah = tb.capacity_mah;
        }
        Some(BatterySample { t: truth.t, banks })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn ocv_spans_the_seeds_range() {
        assert_eq!(ocv(0.0), 3.6);
        assert_eq!(ocv(1.0), 4.2);
        assert!((ocv(0.55) - 3.86).abs() < 1e-12);
        for i in 0..100 {
            assert!(ocv(f64::from(i + 1) / 100.0) > ocv(f64::from(i) / 100.0));
        }
    }

    #[test]
    fn propeller_power_is_plausible() {
        let pack = BatteryPack::new(BatteryConfig::default(), &mut ChaCha8Rng::seed_from_u64(1));
        let bollard = pack.thruster_power_w(2.65, 0.0);
        let cruise = pack.thruster_power_w(2.65, 1.84);
        assert!(bollard > 5.0 && bollard < 15.0, "{bollard}");
        assert!(cruise > bollard && cruise < 30.0, "{cruise}");
        assert_eq!(pack.thruster_power_w(0.0, 1.0), 0.0);
    }
}
