//! Telemetry messages built from a [`VehicleSnapshot`], one function per
//! message, with MAVLink's units and "unknown" markers. Bit-flag fields are
//! always set explicitly: the generated `Default`s of the bitflags types are
//! their first flag, not empty.

use fleet_link::dialect::*;

use super::backend::{MissionRunState, Subsystem, VehicleSnapshot};
use super::identity::{self, Identity};
use super::modes;

/// Message ids the vehicle can produce (streamed or on request).
pub mod id {
    pub const HEARTBEAT: u32 = 0;
    pub const SYS_STATUS: u32 = 1;
    pub const SYSTEM_TIME: u32 = 2;
    pub const GPS_RAW_INT: u32 = 24;
    pub const ATTITUDE: u32 = 30;
    pub const GLOBAL_POSITION_INT: u32 = 33;
    pub const MISSION_CURRENT: u32 = 42;
    pub const NAV_CONTROLLER_OUTPUT: u32 = 62;
    pub const VFR_HUD: u32 = 74;
    pub const DISTANCE_SENSOR: u32 = 132;
    pub const BATTERY_STATUS: u32 = 147;
    pub const AUTOPILOT_VERSION: u32 = 148;
    pub const FENCE_STATUS: u32 = 162;
    pub const EKF_STATUS_REPORT: u32 = 193;
    pub const HOME_POSITION: u32 = 242;
    pub const EXTENDED_SYS_STATE: u32 = 245;
    pub const PROTOCOL_VERSION: u32 = 300;
    pub const WATER_DEPTH: u32 = 11038;
}

/// What message builders need beside the snapshot.
#[derive(Debug, Clone, Copy)]
pub struct Context<'a> {
    pub identity: &'a Identity,
    /// Milliseconds since the vehicle started.
    pub time_boot_ms: u32,
    /// Pack voltage below which a bank is reported LOW, V.
    pub batt_low_volt: f64,
}

/// Builds message `msg_id` now; empty when the vehicle cannot produce it.
/// BATTERY_STATUS yields one message per bank.
pub fn build(msg_id: u32, s: &VehicleSnapshot, cx: &Context) -> Vec<MavMessage> {
    match msg_id {
        id::HEARTBEAT => vec![cx.identity.heartbeat(s)],
        id::SYS_STATUS => vec![sys_status(s)],
        id::SYSTEM_TIME => vec![system_time(s, cx)],
        id::GPS_RAW_INT => vec![gps_raw_int(s)],
        id::ATTITUDE => vec![attitude(s, cx)],
        id::GLOBAL_POSITION_INT => vec![global_position_int(s, cx)],
        id::MISSION_CURRENT => vec![mission_current(s)],
        id::NAV_CONTROLLER_OUTPUT => vec![nav_controller_output(s)],
        id::VFR_HUD => vec![vfr_hud(s)],
        id::DISTANCE_SENSOR => distance_sensor(s, cx).into_iter().collect(),
        id::BATTERY_STATUS => battery_status(s, cx),
        id::AUTOPILOT_VERSION => vec![cx.identity.autopilot_version()],
        id::EKF_STATUS_REPORT => ekf_status_report(s).into_iter().collect(),
        id::FENCE_STATUS => fence_status(s, cx).into_iter().collect(),
        id::HOME_POSITION => home_position(s).into_iter().collect(),
        id::EXTENDED_SYS_STATE => vec![extended_sys_state(s)],
        id::PROTOCOL_VERSION => vec![identity::protocol_version()],
        id::WATER_DEPTH => water_depth(s, cx).into_iter().collect(),
        _ => Vec::new(),
    }
}

/// True when [`build`] knows message `msg_id` (whether or not it has data now).
pub fn is_known(msg_id: u32) -> bool {
    matches!(
        msg_id,
        id::HEARTBEAT
            | id::SYS_STATUS
            | id::SYSTEM_TIME
            | id::GPS_RAW_INT
            | id::ATTITUDE
            | id::GLOBAL_POSITION_INT
            | id::MISSION_CURRENT
            | id::NAV_CONTROLLER_OUTPUT
            | id::VFR_HUD
            | id::DISTANCE_SENSOR
            | id::BATTERY_STATUS
            | id::AUTOPILOT_VERSION
            | id::EKF_STATUS_REPORT
            | id::FENCE_STATUS
            | id::HOME_POSITION
            | id::EXTENDED_SYS_STATE
            | id::PROTOCOL_VERSION
            | id::WATER_DEPTH
    )
}

fn deg_e7(deg: f64) -> i32 {
    (deg * 1e7).round() as i32
}

/// Heading in centidegrees 0..35999 from radians.
fn cdeg_0_360(rad: f64) -> u16 {
    let d = rad.to_degrees().rem_euclid(360.0);
    ((d * 100.0).round() as u32 % 36000) as u16
}

fn sat_i16(v: f64) -> i16 {
    v.round().clamp(i16::MIN as f64, i16::MAX as f64) as i16
}

fn sat_u16(v: f64) -> u16 {
    v.round().clamp(0.0, u16::MAX as f64) as u16
}

fn sensor_bits(s: &VehicleSnapshot) -> [MavSysStatusSensor; 3] {
    let h = &s.health;
    let parts: [(Subsystem, MavSysStatusSensor); 9] = [
        (h.gyro, MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO),
        (h.accel, MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL),
        (h.mag, MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG),
        (h.gps, MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS),
        (h.ahrs, MavSysStatusSensor::MAV_SYS_STATUS_AHRS),
        (h.battery, MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_BATTERY),
        (
            h.depth,
            MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_LASER_POSITION,
        ),
        (
            h.motors,
            MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS,
        ),
        (h.prearm, MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK),
    ];
    let mut out = [MavSysStatusSensor::empty(); 3];
    let fence = MavSysStatusSensor::MAV_SYS_STATUS_GEOFENCE;
    if h.fence.present {
        out[0] |= fence;
    }
    if h.fence.enabled {
        out[1] |= fence;
    }
    if !h.fence.breached {
        out[2] |= fence;
    }
    for (sub, bit) in parts {
        if sub.present {
            out[0] |= bit;
        }
        if sub.enabled {
            out[1] |= bit;
        }
        if sub.healthy {
            out[2] |= bit;
        }
    }
    out
}

pub fn sys_status(s: &VehicleSnapshot) -> MavMessage {
    let [present, enabled, health] = sensor_bits(s);
    // One battery for SYS_STATUS (MAVProxy's status line, most scripts):
    // the weakest bank's voltage and charge, every bank's current.
    let (voltage_battery, current_battery, battery_remaining) = match &s.battery {
        Some(b) => {
            let pack_v = |bank: &crate::sensors::BatteryBank| bank.cells_v.iter().sum::<f64>();
            let weakest_v = b.banks.iter().map(pack_v).fold(f64::INFINITY, f64::min);
            let current: f64 = b.banks.iter().map(|bank| bank.current_a).sum();
            let remaining = b
                .banks
                .iter()
                .map(|bank| remaining_pct(bank.consumed_mah, bank.capacity_mah))
                .filter(|r| *r >= 0)
                .min()
                .unwrap_or(-1);
            (
                sat_u16(weakest_v * 1000.0),
                sat_i16(current * 100.0),
                remaining,
            )
        }
        None => (u16::MAX, -1, -1),
    };
    MavMessage::SYS_STATUS(SYS_STATUS_DATA {
        onboard_control_sensors_present: present,
        onboard_control_sensors_enabled: enabled,
        onboard_control_sensors_health: health,
        load: 0,
        voltage_battery,
        current_battery,
        drop_rate_comm: 0,
        errors_comm: 0,
        errors_count1: 0,
        errors_count2: 0,
        errors_count3: 0,
        errors_count4: 0,
        battery_remaining,
        onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
    })
}

fn remaining_pct(consumed_mah: f64, capacity_mah: f64) -> i8 {
    if capacity_mah > 0.0 && consumed_mah.is_finite() {
        (100.0 * (1.0 - consumed_mah / capacity_mah))
            .clamp(0.0, 100.0)
            .round() as i8
    } else {
        -1
    }
}

/// FENCE_STATUS, while a fence is enabled (ArduPilot sends none otherwise).
pub fn fence_status(s: &VehicleSnapshot, cx: &Context) -> Option<MavMessage> {
    let f = s.fence?;
    let breach_time = f.breach_age_s.map_or(0, |age| {
        cx.time_boot_ms
            .saturating_sub((age.max(0.0) * 1000.0).round() as u32)
    });
    Some(MavMessage::FENCE_STATUS(FENCE_STATUS_DATA {
        breach_time,
        breach_count: f.breach_count,
        breach_status: u8::from(f.breached),
        breach_type: if f.boundary {
            FenceBreach::FENCE_BREACH_BOUNDARY
        } else {
            FenceBreach::FENCE_BREACH_NONE
        },
        // No avoidance slows the boat before the fence.
        breach_mitigation: FenceMitigate::FENCE_MITIGATE_NONE,
    }))
}

pub fn system_time(s: &VehicleSnapshot, cx: &Context) -> MavMessage {
    MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
        time_unix_usec: s.unix_time_us.unwrap_or(0),
        time_boot_ms: cx.time_boot_ms,
    })
}

pub fn gps_raw_int(s: &VehicleSnapshot) -> MavMessage {
    let d = match &s.gps {
        Some(g) => {
            let fix_type = match g.fix as u8 {
                0 => GpsFixType::GPS_FIX_TYPE_NO_GPS,
                1 => GpsFixType::GPS_FIX_TYPE_NO_FIX,
                2 => GpsFixType::GPS_FIX_TYPE_2D_FIX,
                3 => GpsFixType::GPS_FIX_TYPE_3D_FIX,
                4 => GpsFixType::GPS_FIX_TYPE_DGPS,
                5 => GpsFixType::GPS_FIX_TYPE_RTK_FLOAT,
                _ => GpsFixType::GPS_FIX_TYPE_RTK_FIXED,
            };
            GPS_RAW_INT_DATA {
                time_usec: (g.t.max(0.0) * 1e6) as u64,
                lat: deg_e7(g.lat_deg),
                lon: deg_e7(g.lon_deg),
                alt: (g.alt_m * 1000.0).round() as i32,
                eph: sat_u16(g.hdop * 100.0),
                epv: u16::MAX,
                vel: sat_u16(g.sog * 100.0),
                cog: cdeg_0_360(g.cog),
                fix_type,
                satellites_visible: g.satellites,
                alt_ellipsoid: (g.alt_m * 1000.0).round() as i32,
                h_acc: (g.h_acc.max(0.0) * 1000.0) as u32,
                v_acc: (g.v_acc.max(0.0) * 1000.0) as u32,
                vel_acc: (g.speed_acc.max(0.0) * 1000.0) as u32,
                hdg_acc: 0,
                yaw: 0,
            }
        }
        None => GPS_RAW_INT_DATA {
            fix_type: GpsFixType::GPS_FIX_TYPE_NO_GPS,
            eph: u16::MAX,
            epv: u16::MAX,
            vel: u16::MAX,
            cog: u16::MAX,
            satellites_visible: u8::MAX,
            ..GPS_RAW_INT_DATA::DEFAULT
        },
    };
    MavMessage::GPS_RAW_INT(d)
}

pub fn attitude(s: &VehicleSnapshot, cx: &Context) -> MavMessage {
    let a = s.attitude.unwrap_or_default();
    MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: cx.time_boot_ms,
        roll: a.roll as f32,
        pitch: a.pitch as f32,
        yaw: a.yaw as f32,
        rollspeed: a.roll_rate as f32,
        pitchspeed: a.pitch_rate as f32,
        yawspeed: a.yaw_rate as f32,
    })
}

pub fn global_position_int(s: &VehicleSnapshot, cx: &Context) -> MavMessage {
    let hdg = s.attitude.map(|a| cdeg_0_360(a.yaw)).unwrap_or(u16::MAX);
    let d = match &s.position {
        Some(p) => {
            let home_alt = s.home.map(|h| h.alt_m).unwrap_or(p.geo.alt_m);
            GLOBAL_POSITION_INT_DATA {
                time_boot_ms: cx.time_boot_ms,
                lat: deg_e7(p.geo.lat_deg),
                lon: deg_e7(p.geo.lon_deg),
                alt: (p.geo.alt_m * 1000.0).round() as i32,
                relative_alt: ((p.geo.alt_m - home_alt) * 1000.0).round() as i32,
                vx: sat_i16(p.vel_ned[0] * 100.0),
                vy: sat_i16(p.vel_ned[1] * 100.0),
                vz: sat_i16(p.vel_ned[2] * 100.0),
                hdg,
            }
        }
        None => GLOBAL_POSITION_INT_DATA {
            time_boot_ms: cx.time_boot_ms,
            hdg,
            ..GLOBAL_POSITION_INT_DATA::DEFAULT
        },
    };
    MavMessage::GLOBAL_POSITION_INT(d)
}

/// `MISSION_STATE` of a run state.
pub fn mission_state(run: MissionRunState) -> MissionState {
    match run {
        MissionRunState::NoMission => MissionState::MISSION_STATE_NO_MISSION,
        MissionRunState::NotStarted => MissionState::MISSION_STATE_NOT_STARTED,
        MissionRunState::Active => MissionState::MISSION_STATE_ACTIVE,
        MissionRunState::Paused => MissionState::MISSION_STATE_PAUSED,
        MissionRunState::Complete => MissionState::MISSION_STATE_COMPLETE,
    }
}

pub fn mission_current(s: &VehicleSnapshot) -> MavMessage {
    let m = &s.mission;
    let mission_state = mission_state(m.state);
    MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
        seq: m.current,
        total: if m.count == 0 { u16::MAX } else { m.count },
        mission_state,
        mission_mode: u8::from(s.custom_mode == modes::AUTO),
        mission_id: m.mission_id,
        fence_id: m.fence_id,
        rally_points_id: m.rally_id,
    })
}

pub fn nav_controller_output(s: &VehicleSnapshot) -> MavMessage {
    let n = s.nav.unwrap_or_default();
    MavMessage::NAV_CONTROLLER_OUTPUT(NAV_CONTROLLER_OUTPUT_DATA {
        nav_roll: 0.0,
        nav_pitch: 0.0,
        alt_error: 0.0,
        aspd_error: n.speed_error_m_s as f32,
        xtrack_error: n.xtrack_m as f32,
        nav_bearing: sat_i16(n.nav_bearing_deg),
        target_bearing: sat_i16(n.target_bearing_deg),
        wp_dist: sat_u16(n.wp_dist_m),
    })
}

pub fn vfr_hud(s: &VehicleSnapshot) -> MavMessage {
    let speed = s
        .position
        .map(|p| p.vel_ned[0].hypot(p.vel_ned[1]))
        .or(s.gps.map(|g| g.sog))
        .unwrap_or(0.0);
    let heading = s
        .attitude
        .map(|a| a.yaw.to_degrees().rem_euclid(360.0).round() as i16 % 360)
        .unwrap_or(0);
    MavMessage::VFR_HUD(VFR_HUD_DATA {
        // A boat has no airspeed sensor; ArduPilot Rover reports its speed.
        airspeed: speed as f32,
        groundspeed: speed as f32,
        alt: s.position.map(|p| p.geo.alt_m as f32).unwrap_or(0.0),
        climb: s.position.map(|p| -p.vel_ned[2] as f32).unwrap_or(0.0),
        heading,
        throttle: s.throttle_pct.clamp(0.0, 100.0).round() as u16,
    })
}

pub fn battery_status(s: &VehicleSnapshot, cx: &Context) -> Vec<MavMessage> {
    let Some(b) = &s.battery else {
        return Vec::new();
    };
    b.banks
        .iter()
        .enumerate()
        .map(|(i, bank)| {
            let mut voltages = [u16::MAX; 10];
            for (slot, v) in voltages.iter_mut().zip(bank.cells_v.iter()) {
                *slot = sat_u16(v * 1000.0).min(u16::MAX - 1);
            }
            let pack_v: f64 = bank.cells_v.iter().sum();
            let charge_state = match s.battery_levels[i] {
                crate::failsafe::BatteryLevel::Critical => {
                    MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_CRITICAL
                }
                crate::failsafe::BatteryLevel::Low => {
                    MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_LOW
                }
                crate::failsafe::BatteryLevel::Ok if pack_v < cx.batt_low_volt => {
                    MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_LOW
                }
                crate::failsafe::BatteryLevel::Ok => {
                    MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_OK
                }
            };
            MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
                current_consumed: bank.consumed_mah.round() as i32,
                energy_consumed: -1,
                temperature: i16::MAX,
                voltages,
                current_battery: sat_i16(bank.current_a * 100.0),
                id: i as u8,
                battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
                mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
                battery_remaining: remaining_pct(bank.consumed_mah, bank.capacity_mah),
                time_remaining: 0,
                charge_state,
                voltages_ext: [0; 4],
                mode: MavBatteryMode::MAV_BATTERY_MODE_UNKNOWN,
                fault_bitmask: MavBatteryFault::empty(),
            })
        })
        .collect()
}

pub fn ekf_status_report(s: &VehicleSnapshot) -> Option<MavMessage> {
    let e = s.ekf?;
    let mut flags = EkfStatusFlags::empty();
    if e.attitude_ok {
        flags |= EkfStatusFlags::EKF_ATTITUDE;
    }
    if e.velocity_ok {
        flags |= EkfStatusFlags::EKF_VELOCITY_HORIZ;
    }
    if e.pos_horiz_ok {
        flags |= EkfStatusFlags::EKF_POS_HORIZ_REL
            | EkfStatusFlags::EKF_POS_HORIZ_ABS
            | EkfStatusFlags::EKF_PRED_POS_HORIZ_REL
            | EkfStatusFlags::EKF_PRED_POS_HORIZ_ABS;
    }
    if !(e.attitude_ok || e.velocity_ok || e.pos_horiz_ok) {
        flags |= EkfStatusFlags::EKF_UNINITIALIZED;
    }
    Some(MavMessage::EKF_STATUS_REPORT(EKF_STATUS_REPORT_DATA {
        velocity_variance: e.velocity_ratio as f32,
        pos_horiz_variance: e.pos_horiz_ratio as f32,
        pos_vert_variance: e.pos_vert_ratio as f32,
        compass_variance: e.compass_ratio as f32,
        terrain_alt_variance: 0.0,
        flags,
        airspeed_variance: 0.0,
    }))
}

pub fn home_position(s: &VehicleSnapshot) -> Option<MavMessage> {
    let h = s.home?;
    Some(MavMessage::HOME_POSITION(HOME_POSITION_DATA {
        latitude: deg_e7(h.lat_deg),
        longitude: deg_e7(h.lon_deg),
        altitude: (h.alt_m * 1000.0).round() as i32,
        x: 0.0,
        y: 0.0,
        z: 0.0,
        q: [1.0, 0.0, 0.0, 0.0],
        approach_x: 0.0,
        approach_y: 0.0,
        approach_z: 0.0,
        time_usec: s.unix_time_us.unwrap_or(0),
    }))
}

pub fn extended_sys_state(s: &VehicleSnapshot) -> MavMessage {
    MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
        vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
        landed_state: if s.underway {
            MavLandedState::MAV_LANDED_STATE_IN_AIR
        } else {
            MavLandedState::MAV_LANDED_STATE_ON_GROUND
        },
    })
}

pub fn distance_sensor(s: &VehicleSnapshot, cx: &Context) -> Option<MavMessage> {
    let d = s.depth?;
    Some(MavMessage::DISTANCE_SENSOR(DISTANCE_SENSOR_DATA {
        time_boot_ms: cx.time_boot_ms,
        min_distance: sat_u16(d.min_m * 100.0),
        max_distance: sat_u16(d.max_m * 100.0),
        current_distance: d
            .sample
            .depth_m
            .map(|m| sat_u16(m * 100.0).min(u16::MAX - 1))
            .unwrap_or(u16::MAX),
        mavtype: MavDistanceSensor::MAV_DISTANCE_SENSOR_ULTRASOUND,
        id: 0,
        orientation: MavSensorOrientation::MAV_SENSOR_ROTATION_PITCH_270,
        covariance: u8::MAX,
        horizontal_fov: 0.0,
        vertical_fov: 0.0,
        quaternion: [0.0; 4],
        signal_quality: 0,
    }))
}

pub fn water_depth(s: &VehicleSnapshot, cx: &Context) -> Option<MavMessage> {
    let d = s.depth?;
    let p = s.position;
    let a = s.attitude.unwrap_or_default();
    Some(MavMessage::WATER_DEPTH(WATER_DEPTH_DATA {
        time_boot_ms: cx.time_boot_ms,
        lat: p.map(|p| deg_e7(p.geo.lat_deg)).unwrap_or(0),
        lng: p.map(|p| deg_e7(p.geo.lon_deg)).unwrap_or(0),
        alt: p.map(|p| p.geo.alt_m as f32).unwrap_or(0.0),
        roll: a.roll as f32,
        pitch: a.pitch as f32,
        yaw: a.yaw as f32,
        distance: d.sample.depth_m.unwrap_or(0.0) as f32,
        temperature: 0.0,
        id: 0,
        // An echo from the bottom at a position the navigation trusts: a
        // sounding a chart can use.
        healthy: u8::from(d.sample.depth_m.is_some() && p.is_some()),
    }))
}
