//! The battery failsafe, as ArduPilot's battery monitor
//! (`AP_BattMonitor::check_failsafes`) runs it, for each bank on its own
//! (BATTERY_STATUS `id` 0 and 1, "Battery 1" and "Battery 2"): a bank is
//! below a threshold when its pack voltage is, or when one of its cells is
//! below the threshold's share per cell (a weak cell in a sound pack). Below
//! BATT_LOW_VOLT for BATT_LOW_TIMER is low, below BATT_CRT_VOLT for as long
//! is critical; a bank's level only ever rises (it is not cleared until the
//! boat restarts), each rise is told once ("Battery 1 is low 13.95V used
//! 1200 mAh") and takes BATT_FS_LOW_ACT or BATT_FS_CRT_ACT. Checked only
//! while armed, as ArduPilot does; a threshold of 0 is off.

use crate::params::{ParamDef, ParamStore};
use crate::sensors::{BatteryBank, BatterySample};

use super::FsAction;

/// Cells in series per bank (4S).
pub const CELLS: usize = 4;

pub const PARAMS: &[ParamDef] = &[
    ParamDef::real(
        "BATT_LOW_VOLT",
        "V",
        0.0,
        30.0,
        14.0,
        "Pack voltage below which a bank is low (4S: 3.5 V per cell; a cell below a quarter of it makes its bank low too); 0: off",
    ),
    ParamDef::real(
        "BATT_CRT_VOLT",
        "V",
        0.0,
        30.0,
        0.0,
        "Pack voltage below which a bank is critical (a cell below a quarter of it too); 0: off",
    ),
    ParamDef::real(
        "BATT_LOW_TIMER",
        "s",
        0.0,
        120.0,
        10.0,
        "How long a bank must stay below a threshold to be low or critical; 0: voltage failsafes off",
    ),
    ParamDef::int(
        "BATT_FS_LOW_ACT",
        0.0,
        5.0,
        0.0,
        "Action when a bank is low: 0 None, 1 RTL, 2 Hold, 3 SmartRTL or RTL, 4 SmartRTL or Hold, 5 Terminate",
    ),
    ParamDef::int(
        "BATT_FS_CRT_ACT",
        0.0,
        5.0,
        0.0,
        "Action when a bank is critical: 0 None, 1 RTL, 2 Hold, 3 SmartRTL or RTL, 4 SmartRTL or Hold, 5 Terminate",
    ),
];

/// A bank's failsafe level, in the order it can only rise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub enum BatteryLevel {
    #[default]
    Ok,
    Low,
    Critical,
}

impl BatteryLevel {
    pub fn name(self) -> &'static str {
        match self {
            BatteryLevel::Ok => "ok",
            BatteryLevel::Low => "low",
            BatteryLevel::Critical => "critical",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatterySettings {
    pub low_v: f64,
    pub critical_v: f64,
    pub timer_s: f64,
    pub low_action: FsAction,
    pub critical_action: FsAction,
}

impl BatterySettings {
    pub fn from_params(p: &ParamStore) -> Self {
        let action = |name| FsAction::from_number(p.get(name)).unwrap_or(FsAction::Nothing);
        Self {
            low_v: f64::from(p.get("BATT_LOW_VOLT")),
            critical_v: f64::from(p.get("BATT_CRT_VOLT")),
            timer_s: f64::from(p.get("BATT_LOW_TIMER")),
            low_action: action("BATT_FS_LOW_ACT"),
            critical_action: action("BATT_FS_CRT_ACT"),
        }
    }
}

/// True when `bank` is below `threshold_v` by its pack or by any cell.
pub fn below(bank: &BatteryBank, threshold_v: f64) -> bool {
    if threshold_v <= 0.0 {
        return false;
    }
    let pack: f64 = bank.cells_v.iter().sum();
    let per_cell = threshold_v / CELLS as f64;
    pack < threshold_v || bank.cells_v.iter().any(|&c| c < per_cell)
}

/// A bank's level rose: tell it and take its action.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatteryEvent {
    /// 0-based (BATTERY_STATUS `id`); told 1-based as ArduPilot does.
    pub bank: usize,
    pub level: BatteryLevel,
    pub pack_v: f64,
    pub consumed_mah: f64,
    pub action: FsAction,
}

impl BatteryEvent {
    pub fn text(&self) -> String {
        format!(
            "Battery {} is {} {:.2}V used {:.0} mAh",
            self.bank + 1,
            self.level.name(),
            self.pack_v,
            self.consumed_mah
        )
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct BankWatch {
    low_since: Option<f64>,
    critical_since: Option<f64>,
    level: BatteryLevel,
}

/// Both banks' failsafe state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BatteryWatch {
    banks: [BankWatch; 2],
}

impl BatteryWatch {
    /// The checks at `now` on the latest `sample`; the events of banks
    /// whose level rose.
    pub fn update(
        &mut self,
        now: f64,
        sample: Option<&BatterySample>,
        armed: bool,
        s: &BatterySettings,
    ) -> Vec<BatteryEvent> {
        let mut out = Vec::new();
        let Some(sample) = sample.filter(|_| armed && s.timer_s > 0.0) else {
            for b in &mut self.banks {
                b.low_since = None;
                b.critical_since = None;
            }
            return out;
        };
        for (i, (w, bank)) in self.banks.iter_mut().zip(&sample.banks).enumerate() {
            let held = |since: &mut Option<f64>, is_below: bool| {
                if !is_below {
                    *since = None;
                    return false;
                }
                let t0 = *since.get_or_insert(now);
                now - t0 > s.timer_s
            };
            let level = if held(&mut w.critical_since, below(bank, s.critical_v)) {
                BatteryLevel::Critical
            } else if held(&mut w.low_since, below(bank, s.low_v)) {
                BatteryLevel::Low
            } else {
                BatteryLevel::Ok
            };
            if level > w.level {
                w.level = level;
                out.push(BatteryEvent {
                    bank: i,
                    level,
                    pack_v: bank.cells_v.iter().sum(),
                    consumed_mah: bank.consumed_mah,
                    action: if level == BatteryLevel::Critical {
                        s.critical_action
                    } else {
                        s.low_action
                    },
                });
            }
        }
        out
    }

    /// Each bank's level.
    pub fn levels(&self) -> [BatteryLevel; 2] {
        [self.banks[0].level, self.banks[1].level]
    }
}
