//! Service tests on virtual time: each client's connect sequence replayed as
//! messages, the parameter protocol, command answers and stream rates.
//!
//! The backend is a small kinematic boat that keeps the rules the real
//! autopilot keeps (pre-arm needs a GPS fix, AUTO needs a mission, RTL needs
//! home, GUIDED sails to its target at the set speed).

use std::collections::VecDeque;

use fleet_link::dialect::*;
use mission::geo::{haversine_m, Geo, LocalFrame, Ned};

use super::backend::*;
use super::identity::Identity;
use super::telemetry::id;
use super::*;
use crate::params::{encode_param_id, ParamDef, ParamError, ParamStore};
use crate::sensors::{BatteryBank, BatterySample, DepthSample, FixType, GpsFix};

const GCS: Origin = Origin::local(255, 190);
const SCRIPT: Origin = Origin::local(255, 0);
const HARBOUR: Geo = Geo::new(57.05, 9.92, 0.0);

const BOAT_PARAMS: &[ParamDef] = &[
    ParamDef::real("WP_SPEED", "m/s", 0.0, 3.0, 1.0, "cruise speed"),
    ParamDef::real("WP_RADIUS", "m", 0.5, 100.0, 2.0, "acceptance radius"),
];

/// A small boat: kinematic motion in GUIDED, ArduPilot-like mode rules.
struct TestBoat {
    params: ParamStore,
    armed: bool,
    mode: u32,
    pos: Geo,
    vel_ned: [f64; 3],
    yaw: f64,
    target: Option<Geo>,
    home: Option<Geo>,
    gps_fix: bool,
    speed: f64,
    mission_count: u16,
    current: u16,
    events: VecDeque<BackendEvent>,
    /// Calls of operations that change state, to see retries not re-run.
    operations: usize,
}

impl TestBoat {
    fn new() -> Self {
        let mut groups: Vec<&[ParamDef]> = PARAM_GROUPS.to_vec();
        groups.push(BOAT_PARAMS);
        Self {
            params: ParamStore::new(groups),
            armed: false,
            mode: modes::HOLD,
            pos: HARBOUR,
            vel_ned: [0.0; 3],
            yaw: 0.0,
            target: None,
            home: None,
            gps_fix: false,
            speed: 1.0,
            mission_count: 0,
            current: 0,
            events: VecDeque::new(),
            operations: 0,
        }
    }

    fn gps_acquired(&mut self) {
        self.gps_fix = true;
        if self.home.is_none() {
            self.home = Some(self.pos);
        }
    }

    fn step(&mut self, dt: f64) {
        self.vel_ned = [0.0; 3];
        let Some(target) = self
            .target
            .filter(|_| self.armed && self.mode == modes::GUIDED)
        else {
            return;
        };
        let frame = LocalFrame::new(self.pos);
        let d = frame.to_ned(target);
        let dist = d.north.hypot(d.east);
        if dist < 0.05 {
            return;
        }
        let step = (self.speed * dt).min(dist);
        self.yaw = d.east.atan2(d.north);
        self.pos = frame.to_geo(Ned {
            north: d.north / dist * step,
            east: d.east / dist * step,
            down: 0.0,
        });
        self.vel_ned = [d.north / dist * self.speed, d.east / dist * self.speed, 0.0];
    }
}

impl VehicleBackend for TestBoat {
    fn snapshot(&self, now: f64) -> VehicleSnapshot {
        let mut s = VehicleSnapshot::empty(self.mode);
        s.armed = self.armed;
        s.underway = self.armed && self.mode != modes::HOLD;
        s.attitude = Some(Attitude {
            yaw: self.yaw,
            ..Attitude::default()
        });
        if self.gps_fix {
            s.position = Some(PositionEstimate {
                geo: self.pos,
                vel_ned: self.vel_ned,
            });
            s.gps = Some(GpsFix {
                t: now,
                fix: FixType::Fix3d,
                lat_deg: self.pos.lat_deg,
                lon_deg: self.pos.lon_deg,
                alt_m: self.pos.alt_m,
                sog: self.vel_ned[0].hypot(self.vel_ned[1]),
                cog: self.yaw.rem_euclid(std::f64::consts::TAU),
                satellites: 12,
                hdop: 0.8,
                h_acc: 1.5,
                v_acc: 3.0,
                speed_acc: 0.1,
            });
        }
        let bank = |consumed| BatteryBank {
            cells_v: [4.05, 4.04, 4.06, 4.03],
            current_a: 3.2,
            consumed_mah: consumed,
            capacity_mah: 5000.0,
        };
        s.battery = Some(BatterySample {
            t: now,
            banks: [bank(500.0), bank(750.0)],
        });
        s.depth = Some(DepthReading {
            sample: DepthSample {
                t: now,
                depth_m: Some(7.25),
            },
            min_m: 0.3,
            max_m: 100.0,
        });
        s.home = self.home;
        s.mission = MissionStatus {
            current: self.current,
            count: self.mission_count,
            state: if self.mission_count == 0 {
                MissionRunState::NoMission
            } else {
                MissionRunState::NotStarted
            },
            ..MissionStatus::default()
        };
        s.health = Health {
            gyro: Subsystem::fitted(true),
            accel: Subsystem::fitted(true),
            mag: Subsystem::fitted(true),
            gps: Subsystem::fitted(self.gps_fix),
            ahrs: Subsystem::fitted(true),
            battery: Subsystem::fitted(true),
            depth: Subsystem::fitted(true),
            motors: Subsystem {
                present: true,
                enabled: self.armed,
                healthy: true,
            },
            prearm: Subsystem::fitted(self.gps_fix),
            fence: FenceHealth::default(),
        };
        s
    }

    fn arm(&mut self, _now: f64, force: bool) -> Result<(), Refusal> {
        self.operations += 1;
        if !self.gps_fix && !force {
            return Err(Refusal::failed("GPS has no 3D fix"));
        }
        self.armed = true;
        Ok(())
    }

    fn disarm(&mut self, _now: f64, _force: bool) -> Result<(), Refusal> {
        self.operations += 1;
        self.armed = false;
        Ok(())
    }

    fn set_mode(&mut self, _now: f64, mode: u32) -> Result<(), Refusal> {
        self.operations += 1;
        match mode {
            modes::MANUAL | modes::HOLD | modes::GUIDED | modes::LOITER => {}
            modes::AUTO if self.mission_count == 0 => {
                return Err(Refusal::failed("no mission"));
            }
            modes::AUTO => {}
            modes::RTL if self.home.is_none() => return Err(Refusal::failed("no home")),
            modes::RTL => {}
            _ => return Err(Refusal::new(RefusalKind::Failed, "mode not available")),
        }
        self.mode = mode;
        self.events.push_back(BackendEvent::StatusText {
            severity: Severity::Info,
            text: format!("Mode {}", modes::name(mode).unwrap_or("?")),
        });
        Ok(())
    }

    fn start_mission(&mut self, now: f64, first: Option<u16>) -> Result<(), Refusal> {
        if let Some(f) = first {
            self.set_mission_current(now, f)?;
        }
        self.set_mode(now, modes::AUTO)
    }

    fn set_mission_current(&mut self, _now: f64, seq: u16) -> Result<(), Refusal> {
        if seq >= self.mission_count {
            return Err(Refusal::denied(format!("no item {seq}")));
        }
        self.current = seq;
        Ok(())
    }

    fn set_speed(&mut self, _now: f64, speed_m_s: f64) -> Result<(), Refusal> {
        if speed_m_s > 3.0 {
            return Err(Refusal::denied("faster than 3 m/s"));
        }
        self.speed = speed_m_s;
        Ok(())
    }

    fn set_home(&mut self, _now: f64, home: Option<Geo>) -> Result<(), Refusal> {
        let h = match home {
            Some(h) => h,
            None if self.gps_fix => self.pos,
            None => return Err(Refusal::failed("no position")),
        };
        self.home = Some(h);
        Ok(())
    }

    fn guided_goto(&mut self, now: f64, target: Geo, speed: Option<f64>) -> Result<(), Refusal> {
        if self.mode != modes::GUIDED {
            return Err(Refusal::denied("not in GUIDED"));
        }
        if let Some(s) = speed {
            self.set_speed(now, s)?;
        }
        self.target = Some(target);
        Ok(())
    }

    fn params(&self) -> &ParamStore {
        &self.params
    }

    fn set_param(&mut self, _now: f64, name: &str, value: f32) -> Result<f32, ParamError> {
        self.params.set(name, value)
    }

    fn poll_event(&mut self) -> Option<BackendEvent> {
        self.events.pop_front()
    }
}

/// A vehicle and the messages it sent, stepped on virtual time.
struct Sim {
    v: Vehicle<TestBoat>,
    t: f64,
    sent: Vec<(f64, Outgoing)>,
}

impl Sim {
    fn new() -> Self {
        Self {
            v: Vehicle::new(Identity::survey_boat(1), TestBoat::new(), 0.0),
            t: 0.0,
            sent: Vec::new(),
        }
    }

    fn drain(&mut self) {
        while let Some(o) = self.v.poll_transmit(self.t) {
            self.sent.push((self.t, o));
        }
    }

    /// Runs until `t_end`, waking at the vehicle's own timeouts and at least
    /// every 50 ms for the boat's motion.
    fn run_until(&mut self, t_end: f64) {
        self.drain();
        while self.t < t_end {
            let wake = self.v.poll_timeout().unwrap_or(t_end);
            let next = wake.clamp(self.t, self.t + 0.05).min(t_end);
            let dt = next - self.t;
            self.v.backend_mut().step(dt);
            self.t = next;
            self.drain();
            if dt == 0.0 && self.v.poll_timeout().is_some_and(|w| w <= self.t) {
                // Everything due was drained; nudge past the instant.
                self.t += 1e-6;
            }
        }
    }

    fn send(&mut self, from: Origin, msg: MavMessage) {
        let start = self.sent.len();
        self.v.handle(self.t, from, &msg);
        self.drain();
        let _ = start;
    }

    fn since(&self, t0: f64) -> impl Iterator<Item = &Outgoing> {
        self.sent
            .iter()
            .filter(move |(t, _)| *t >= t0)
            .map(|(_, o)| o)
    }

    fn clear(&mut self) {
        self.sent.clear();
    }

    /// The COMMAND_ACKs sent (typed or raw: the command number may be one
    /// the dialect lacks), with their target.
    fn acks(&self) -> Vec<(Ack, Option<Origin>)> {
        self.sent
            .iter()
            .filter(|(_, o)| o.msg.message_id() == 77)
            .map(|(_, o)| {
                let raw = o.msg.to_raw();
                let f = |n: &str| raw.int(n).unwrap();
                let ack = Ack {
                    command: f("command") as u16,
                    result: num_traits::FromPrimitive::from_i64(f("result")).unwrap(),
                    target_system: f("target_system") as u8,
                    target_component: f("target_component") as u8,
                };
                (ack, o.to)
            })
            .collect()
    }

    fn texts(&self) -> Vec<String> {
        self.sent
            .iter()
            .filter_map(|(_, o)| match o.msg.typed()? {
                MavMessage::STATUSTEXT(s) => Some(s.text.to_str().unwrap_or("").to_string()),
                _ => None,
            })
            .collect()
    }

    fn count(&self, msg_id: u32) -> usize {
        self.sent
            .iter()
            .filter(|(_, o)| o.msg.message_id() == msg_id)
            .count()
    }
}

fn long(command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    })
}

fn request_message(msg_id: u32) -> MavMessage {
    long(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [msg_id as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// A COMMAND_ACK as sent.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Ack {
    command: u16,
    result: MavResult,
    target_system: u8,
    target_component: u8,
}

fn last_ack(s: &Sim) -> Ack {
    s.acks().last().expect("no COMMAND_ACK").0
}

#[test]
fn banner_first_then_heartbeat_with_rover_identity_at_1_hz() {
    let mut s = Sim::new();
    s.run_until(9.5);
    match s.sent[0].1.msg.typed().unwrap() {
        MavMessage::STATUSTEXT(t) => {
            assert!(t
                .text
                .to_str()
                .unwrap()
                .starts_with(identity::SOFTWARE_NAME))
        }
        m => panic!("first message is {m:?}"),
    }
    let hbs: Vec<_> = s
        .sent
        .iter()
        .filter_map(|(t, o)| match o.msg.typed()? {
            MavMessage::HEARTBEAT(h) => Some((*t, h.clone())),
            _ => None,
        })
        .collect();
    assert_eq!(hbs.len(), 10);
    for (t, h) in &hbs {
        assert_eq!(h.mavtype, MavType::MAV_TYPE_SURFACE_BOAT);
        assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
        assert_eq!(h.custom_mode, modes::HOLD);
        assert_eq!(h.system_status, MavState::MAV_STATE_STANDBY);
        assert!(!h
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
        assert!((t - t.round()).abs() < 1e-6, "heartbeat at {t}");
    }
}

#[test]
fn every_minimal_and_expected_message_arrives_within_5_s() {
    let mut s = Sim::new();
    s.v.backend_mut().gps_acquired();
    s.run_until(4.9);
    for msg_id in [
        id::HEARTBEAT,
        id::SYS_STATUS,
        id::ATTITUDE,
        id::GLOBAL_POSITION_INT,
        id::GPS_RAW_INT,
        id::VFR_HUD,
        id::BATTERY_STATUS,
        id::HOME_POSITION,
        id::MISSION_CURRENT,
        id::NAV_CONTROLLER_OUTPUT,
        id::EXTENDED_SYS_STATE,
        id::SYSTEM_TIME,
        id::DISTANCE_SENSOR,
        253, // STATUSTEXT
    ] {
        assert!(s.count(msg_id) > 0, "message {msg_id} missing");
    }
    // Default rates: 4 Hz position, 1 Hz battery (two banks each time).
    assert_eq!(s.count(id::GLOBAL_POSITION_INT), 20);
    assert_eq!(s.count(id::BATTERY_STATUS), 10);
    assert!(s
        .sent
        .iter()
        .all(|(_, o)| o.to.is_none() || matches!(o.msg.typed(), Some(MavMessage::STATUSTEXT(_)))));
}

#[test]
fn battery_status_one_per_bank_with_four_cells() {
    let mut s = Sim::new();
    s.run_until(0.5);
    let banks: Vec<BATTERY_STATUS_DATA> = s
        .sent
        .iter()
        .filter_map(|(_, o)| match o.msg.typed()? {
            MavMessage::BATTERY_STATUS(b) => Some(b.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(banks.iter().map(|b| b.id).collect::<Vec<_>>(), vec![0, 1]);
    for b in &banks {
        assert_eq!(&b.voltages[..4], &[4050, 4040, 4060, 4030]);
        assert!(b.voltages[4..].iter().all(|&v| v == u16::MAX));
        assert_eq!(b.voltages_ext, [0; 4]);
        assert_eq!(b.current_battery, 320);
        assert!(b.fault_bitmask.is_empty());
        assert_eq!(
            b.charge_state,
            MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_OK
        );
    }
    assert_eq!(banks[0].battery_remaining, 90);
    assert_eq!(banks[1].battery_remaining, 85);
    assert_eq!(banks[1].current_consumed, 750);
}

#[test]
fn echosounder_as_distance_sensor_down_and_water_depth() {
    let mut s = Sim::new();
    s.v.backend_mut().gps_acquired();
    s.run_until(0.5);
    assert_eq!(
        s.count(id::WATER_DEPTH),
        0,
        "WATER_DEPTH is not a stream: it goes out once per ping"
    );
    // A ping: the backend asks for its sounding to go out now.
    s.v.backend_mut()
        .events
        .push_back(BackendEvent::SendNow(id::WATER_DEPTH));
    s.run_until(0.6);
    assert_eq!(s.count(id::WATER_DEPTH), 1);
    let d = s
        .sent
        .iter()
        .find_map(|(_, o)| match o.msg.typed()? {
            MavMessage::DISTANCE_SENSOR(d) => Some(d.clone()),
            _ => None,
        })
        .unwrap();
    assert_eq!(
        d.orientation,
        MavSensorOrientation::MAV_SENSOR_ROTATION_PITCH_270
    );
    assert_eq!(d.orientation as u8, 25);
    assert_eq!(d.current_distance, 725);
    assert_eq!((d.min_distance, d.max_distance), (30, 10000));
    let w = s
        .sent
        .iter()
        .find_map(|(_, o)| match o.msg.typed()? {
            MavMessage::WATER_DEPTH(w) => Some(w.clone()),
            _ => None,
        })
        .unwrap();
    assert_eq!(w.distance, 7.25);
    assert_eq!(w.healthy, 1);
    assert_eq!(w.lat, 570_500_000);
}

#[test]
fn sys_status_gps_bits_tell_the_truth() {
    let mut s = Sim::new();
    s.run_until(0.1);
    let status = |s: &Sim| {
        s.sent
            .iter()
            .rev()
            .find_map(|(_, o)| match o.msg.typed()? {
                MavMessage::SYS_STATUS(x) => Some(x.clone()),
                _ => None,
            })
            .unwrap()
    };
    let gps = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS;
    let prearm = MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
    let st = status(&s);
    assert!(st.onboard_control_sensors_present.contains(gps));
    assert!(!st.onboard_control_sensors_health.contains(gps));
    assert!(!st.onboard_control_sensors_health.contains(prearm));
    assert_eq!(st.voltage_battery, 16180);
    s.v.backend_mut().gps_acquired();
    s.run_until(1.1);
    let st = status(&s);
    assert!(st.onboard_control_sensors_health.contains(gps | prearm));
    assert!(st.onboard_control_sensors_enabled.contains(gps));
}

#[test]
fn qgc_connect_sequence() {
    let mut s = Sim::new();
    s.run_until(0.2);
    s.clear();
    s.send(GCS, gcs_heartbeat());
    // The banner again, now that a ground station listens.
    assert!(s
        .texts()
        .iter()
        .any(|t| t.starts_with(identity::SOFTWARE_NAME)));
    s.send(GCS, request_message(id::AUTOPILOT_VERSION));
    let a = last_ack(&s);
    assert_eq!(a.command, MavCmd::MAV_CMD_REQUEST_MESSAGE as u16);
    assert_eq!(a.result, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!((a.target_system, a.target_component), (255, 190));
    assert!(s.sent.iter().any(|(_, o)| matches!(o.msg.typed(), Some(MavMessage::AUTOPILOT_VERSION(v)) if v.capabilities.contains(
            MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT))
        && o.to == Some(GCS)));
    // AVAILABLE_MODES (435) and COMPONENT_METADATA (397): UNSUPPORTED at once.
    for unsupported in [435, 397] {
        s.send(GCS, request_message(unsupported));
        assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_UNSUPPORTED);
    }
    // FTP for @PARAM/param.pck first: a NAK, not silence.
    let mut payload = [0u8; 251];
    payload[3] = 4;
    s.send(
        GCS,
        MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system: 1,
            target_component: 1,
            payload,
        }),
    );
    assert!(s.sent.iter().any(|(_, o)| matches!(o.msg.typed(), Some(MavMessage::FILE_TRANSFER_PROTOCOL(f)) if f.payload[3] == ftp::OP_NAK)));
    // PARAM_REQUEST_LIST to component 0: every index 0..count-1, to QGC.
    let t0 = s.t;
    s.send(
        GCS,
        MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 0,
        }),
    );
    s.run_until(t0 + 1.0);
    let values: Vec<PARAM_VALUE_DATA> = s
        .since(t0)
        .filter_map(|o| match o.msg.typed()? {
            MavMessage::PARAM_VALUE(p) if o.to == Some(GCS) => Some(p.clone()),
            _ => None,
        })
        .collect();
    let count = s.v.backend().params().len();
    assert_eq!(values.len(), count);
    assert!(values.iter().all(|p| p.param_count as usize == count));
    let mut idx: Vec<u16> = values.iter().map(|p| p.param_index).collect();
    idx.sort();
    assert_eq!(idx, (0..count as u16).collect::<Vec<_>>());
    // Mission download with no mission endpoint: refused, not ignored.
    s.send(
        GCS,
        MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }),
    );
    assert!(s
        .sent
        .iter()
        .any(|(_, o)| matches!(o.msg.typed(), Some(MavMessage::MISSION_ACK(_)))));
}

#[test]
fn mavsdk_connect_sequence() {
    let mut s = Sim::new();
    s.run_until(0.1);
    let mavsdk = Origin::local(245, 190);
    // Asked every 2 s until answered; home is not known before a GPS fix.
    s.send(mavsdk, request_message(id::HOME_POSITION));
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_FAILED);
    s.send(mavsdk, request_message(id::AUTOPILOT_VERSION));
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);
    s.v.backend_mut().gps_acquired();
    s.run_until(2.1);
    s.send(mavsdk, request_message(id::HOME_POSITION));
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);
    let home = s
        .sent
        .iter()
        .rev()
        .find_map(|(_, o)| match o.msg.typed()? {
            MavMessage::HOME_POSITION(h) if o.to == Some(mavsdk) => Some(h.clone()),
            _ => None,
        })
        .unwrap();
    assert_eq!((home.latitude, home.longitude), (570_500_000, 99_200_000));
    // MAVSDK's ArduPilot path: set rates, then arm and mission items.
    s.send(
        mavsdk,
        long(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [
                id::GLOBAL_POSITION_INT as f32,
                100_000.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
            ],
        ),
    );
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);
    let t0 = s.t;
    s.run_until(t0 + 1.0);
    let n = s
        .since(t0)
        .filter(|o| matches!(o.msg.typed(), Some(MavMessage::GLOBAL_POSITION_INT(_))))
        .count();
    assert!((10..=11).contains(&n), "{n} positions in 1 s at 10 Hz");
    s.send(
        mavsdk,
        long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);
    assert!(s.v.backend().armed);
}

#[test]
fn pymavlink_script_with_target_component_0_and_request_data_stream() {
    let mut s = Sim::new();
    s.v.backend_mut().gps_acquired();
    s.run_until(0.1);
    // pymavlink keeps target_component 0 after wait_heartbeat.
    let mut m = long(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, modes::GUIDED as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    if let MavMessage::COMMAND_LONG(c) = &mut m {
        c.target_component = 0;
    }
    s.send(SCRIPT, m);
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(s.v.backend().mode, modes::GUIDED);
    // MAVProxy-style REQUEST_DATA_STREAM: all streams at 10 Hz.
    s.send(
        SCRIPT,
        MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
            req_message_rate: 10,
            target_system: 1,
            target_component: 0,
            req_stream_id: MavDataStream::MAV_DATA_STREAM_ALL,
            start_stop: 1,
        }),
    );
    let t0 = s.t;
    s.run_until(t0 + 2.0);
    let n = |msg_id| s.since(t0).filter(|o| o.msg.message_id() == msg_id).count();
    for msg_id in [id::ATTITUDE, id::VFR_HUD, id::SYS_STATUS, id::SYSTEM_TIME] {
        assert!((20..=21).contains(&n(msg_id)), "{msg_id}: {}", n(msg_id));
    }
    assert_eq!(n(id::HEARTBEAT), 2);
    // Addressed to boat 2: ignored.
    s.clear();
    let mut other = long(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, modes::MANUAL as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    if let MavMessage::COMMAND_LONG(c) = &mut other {
        c.target_system = 2;
    }
    s.send(SCRIPT, other);
    assert!(s.acks().is_empty());
    assert_eq!(s.v.backend().mode, modes::GUIDED);
}

#[test]
fn mavproxy_mode_switch_by_set_mode_message() {
    let mut s = Sim::new();
    s.send(
        SCRIPT,
        MavMessage::SET_MODE(SET_MODE_DATA {
            custom_mode: modes::MANUAL,
            target_system: 1,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        }),
    );
    let a = last_ack(&s);
    assert_eq!(
        a.command, 11,
        "ArduPilot acknowledges SET_MODE as command 11"
    );
    assert_eq!(a.result, MavResult::MAV_RESULT_ACCEPTED);
    s.run_until(1.1);
    let hb = s
        .sent
        .iter()
        .rev()
        .find_map(|(_, o)| match o.msg.typed()? {
            MavMessage::HEARTBEAT(h) => Some(h.clone()),
            _ => None,
        })
        .unwrap();
    assert_eq!(hb.custom_mode, modes::MANUAL);
    assert!(hb
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED));
    assert!(s.texts().iter().any(|t| t == "Mode MANUAL"));
}

#[test]
fn arming_refused_with_a_reason_then_forced() {
    let mut s = Sim::new();
    let arm = |p2| {
        long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, p2, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    };
    s.send(GCS, arm(0.0));
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_FAILED);
    assert!(s.texts().iter().any(|t| t == "PreArm: GPS has no 3D fix"));
    assert!(!s.v.backend().armed);
    s.send(GCS, arm(commands::FORCE_MAGIC));
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);
    assert!(s.v.backend().armed);
    s.run_until(1.1);
    let hb = s
        .sent
        .iter()
        .rev()
        .find_map(|(_, o)| match o.msg.typed()? {
            MavMessage::HEARTBEAT(h) => Some(h.clone()),
            _ => None,
        })
        .unwrap();
    assert!(hb
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
    assert_eq!(hb.system_status, MavState::MAV_STATE_ACTIVE);
    s.send(GCS, long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7]));
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);
    assert!(!s.v.backend().armed);
}

#[test]
fn do_set_mode_to_each_rover_mode() {
    let mut s = Sim::new();
    s.v.backend_mut().gps_acquired();
    s.v.backend_mut().mission_count = 3;
    for &mode in modes::ALL {
        s.clear();
        s.send(
            GCS,
            long(
                MavCmd::MAV_CMD_DO_SET_MODE,
                [1.0, mode as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
        );
        let a = last_ack(&s);
        let available = matches!(
            mode,
            modes::MANUAL | modes::HOLD | modes::GUIDED | modes::LOITER | modes::AUTO | modes::RTL
        );
        if available {
            assert_eq!(a.result, MavResult::MAV_RESULT_ACCEPTED, "mode {mode}");
            assert_eq!(s.v.backend().mode, mode);
        } else {
            assert_eq!(a.result, MavResult::MAV_RESULT_FAILED, "mode {mode}");
            let name = modes::name(mode).unwrap();
            assert!(
                s.texts().iter().any(|t| t.contains(name)),
                "{:?}",
                s.texts()
            );
        }
    }
    // A number that is no Rover mode, and base mode without the custom flag.
    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_FAILED);
    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [0.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_UNSUPPORTED);
}

#[test]
fn unknown_command_is_unsupported() {
    let mut s = Sim::new();
    s.send(GCS, long(MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0; 7]));
    let a = last_ack(&s);
    assert_eq!(a.command, MavCmd::MAV_CMD_NAV_TAKEOFF as u16);
    assert_eq!(a.result, MavResult::MAV_RESULT_UNSUPPORTED);
    s.send(GCS, long(MavCmd::MAV_CMD_DO_SET_RELAY, [0.0; 7]));
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_UNSUPPORTED);
}

#[test]
fn a_retry_with_confirmation_is_answered_from_the_cache() {
    let mut s = Sim::new();
    s.v.backend_mut().gps_acquired();
    let mut m = long(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, modes::GUIDED as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    s.send(GCS, m.clone());
    let ops = s.v.backend().operations;
    if let MavMessage::COMMAND_LONG(c) = &mut m {
        c.confirmation = 1;
    }
    s.send(GCS, m.clone());
    assert_eq!(s.acks().len(), 2);
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(
        s.v.backend().operations,
        ops,
        "the retry ran the command again"
    );
    // After the window, it is a new command.
    s.run_until(s.t + commands::RETRY_WINDOW_S + 0.5);
    s.v.backend_mut().mode = modes::HOLD;
    s.send(GCS, m);
    assert_eq!(s.v.backend().mode, modes::GUIDED);
}

#[test]
fn guided_reposition_by_command_int_sails_there() {
    let mut s = Sim::new();
    s.v.backend_mut().gps_acquired();
    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    let target = LocalFrame::new(HARBOUR).to_geo(Ned {
        north: 30.0,
        east: 40.0,
        down: 0.0,
    });
    let (x, y) = target.to_e7();
    let reposition = |flags: f32| {
        MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            param1: 2.0,
            param2: flags,
            param3: 0.0,
            param4: f32::NAN,
            x,
            y,
            z: 0.0,
            command: MavCmd::MAV_CMD_DO_REPOSITION,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            current: 0,
            autocontinue: 0,
        })
    };
    // In HOLD without the change-mode flag: denied.
    s.send(GCS, reposition(0.0));
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_DENIED);
    s.send(GCS, reposition(1.0));
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(s.v.backend().mode, modes::GUIDED);
    s.run_until(s.t + 30.0);
    assert!(haversine_m(s.v.backend().pos, target) < 0.1);
    // NAV_CONTROLLER_OUTPUT and EXTENDED_SYS_STATE follow the boat underway.
    assert!(s.sent.iter().any(|(_, o)| matches!(o.msg.typed(), Some(MavMessage::EXTENDED_SYS_STATE(e)) if e.landed_state == MavLandedState::MAV_LANDED_STATE_IN_AIR)));
}

#[test]
fn home_speed_mission_current_and_rtl_commands() {
    let mut s = Sim::new();
    // Set home to the current position before a fix: refused with a reason.
    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_DO_SET_HOME,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_FAILED);
    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_DO_SET_HOME,
            [0.0, 0.0, 0.0, 0.0, 57.1, 9.9, 1.0],
        ),
    );
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);
    assert!(s.sent.iter().any(|(_, o)| matches!(o.msg.typed(), Some(MavMessage::HOME_POSITION(h)) if (h.latitude - 571_000_000).abs() < 100)));
    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_DO_SET_HOME,
            [0.0, 0.0, 0.0, 0.0, 95.0, 9.9, 1.0],
        ),
    );
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_DENIED);
    s.send(GCS, long(MavCmd::MAV_CMD_GET_HOME_POSITION, [0.0; 7]));
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);

    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_DO_CHANGE_SPEED,
            [1.0, 2.5, -1.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(s.v.backend().speed, 2.5);
    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_DO_CHANGE_SPEED,
            [1.0, 9.0, -1.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_DENIED);
    assert!(s.texts().iter().any(|t| t.contains("faster than 3 m/s")));

    s.v.backend_mut().mission_count = 5;
    s.clear();
    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
            [3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);
    // The ACK comes first, then MISSION_CURRENT with the new seq.
    assert!(matches!(
        s.sent[0].1.msg.typed(),
        Some(MavMessage::COMMAND_ACK(_))
    ));
    assert!(
        matches!(s.sent[1].1.msg.typed(), Some(MavMessage::MISSION_CURRENT(m)) if m.seq == 3 && m.total == 5)
    );
    s.send(
        GCS,
        MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
            seq: 1,
            target_system: 1,
            target_component: 1,
        }),
    );
    assert!(s
        .sent
        .iter()
        .any(|(_, o)| matches!(o.msg.typed(), Some(MavMessage::MISSION_CURRENT(m)) if m.seq == 1)));
    s.send(GCS, long(MavCmd::MAV_CMD_MISSION_START, [0.0; 7]));
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(s.v.backend().mode, modes::AUTO);
    s.send(GCS, long(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7]));
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(s.v.backend().mode, modes::RTL);
}

#[test]
fn parameter_set_read_and_refusal() {
    let mut s = Sim::new();
    let set = |name: &str, v: f32| {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: v,
            target_system: 1,
            target_component: 1,
            param_id: encode_param_id(name).into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    };
    let last_value = |s: &Sim| {
        s.sent
            .iter()
            .rev()
            .find_map(|(_, o)| match o.msg.typed()? {
                MavMessage::PARAM_VALUE(p) => Some((p.clone(), o.to)),
                _ => None,
            })
            .unwrap()
    };
    s.send(GCS, set("WP_SPEED", 2.0));
    let (v, target) = last_value(&s);
    assert_eq!(
        (v.param_id.to_str().unwrap(), v.param_value),
        ("WP_SPEED", 2.0)
    );
    assert_eq!(target, None, "an accepted set is broadcast");
    assert_eq!(s.v.poll_event(), Some(VehicleEvent::ParamsChanged));
    assert_eq!(s.v.poll_event(), None);

    s.send(GCS, set("WP_SPEED", 50.0));
    let (v, target) = last_value(&s);
    assert_eq!(v.param_value, 2.0, "the old value comes back");
    assert_eq!(target, Some(GCS));
    assert!(s
        .texts()
        .iter()
        .any(|t| t.contains("WP_SPEED") && t.contains("outside")));
    assert_eq!(s.v.poll_event(), None);

    s.send(GCS, set("SYSID_THISMAV", 2.5));
    assert_eq!(last_value(&s).0.param_value, 1.0);
    assert_eq!(
        last_value(&s).0.param_type,
        MavParamType::MAV_PARAM_TYPE_INT32
    );

    s.clear();
    s.send(GCS, set("NO_SUCH_PARAM", 1.0));
    assert!(s
        .texts()
        .iter()
        .any(|t| t.contains("unknown parameter NO_SUCH_PARAM")));

    s.send(
        GCS,
        MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: 1,
            target_component: 0,
            param_id: encode_param_id("WP_RADIUS").into(),
        }),
    );
    assert_eq!(last_value(&s).0.param_value, 2.0);
    s.send(
        GCS,
        MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: 0,
            target_system: 1,
            target_component: 0,
            param_id: [0; 16].into(),
        }),
    );
    assert_eq!(last_value(&s).0.param_id.to_str().unwrap(), "SYSID_THISMAV");

    // PREFLIGHT_STORAGE 2: every parameter back to its default.
    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_PREFLIGHT_STORAGE,
            [2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(s.v.backend().params().get("WP_SPEED"), 1.0);
    assert_eq!(s.v.poll_event(), Some(VehicleEvent::ParamsChanged));
}

#[test]
fn stream_rates_by_command_and_message_interval_query() {
    let mut s = Sim::new();
    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [id::ATTITUDE as f32, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);
    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL,
            [id::ATTITUDE as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert!(s.sent.iter().any(|(_, o)| matches!(o.msg.typed(), Some(MavMessage::MESSAGE_INTERVAL(m)) if m.message_id == 30 && m.interval_us == -1)));
    let t0 = s.t;
    s.run_until(t0 + 2.0);
    assert_eq!(
        s.since(t0)
            .filter(|o| matches!(o.msg.typed(), Some(MavMessage::ATTITUDE(_))))
            .count(),
        0
    );
    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [id::ATTITUDE as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL,
            [id::ATTITUDE as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert!(s.sent.iter().any(|(_, o)| matches!(o.msg.typed(), Some(MavMessage::MESSAGE_INTERVAL(m)) if m.message_id == 30 && m.interval_us == 250_000)));
    // A message the vehicle does not stream.
    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [105.0, 1e5, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_UNSUPPORTED);
    // The SR0 parameter sets the group's default rate.
    s.send(
        GCS,
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: 2.0,
            target_system: 1,
            target_component: 1,
            param_id: encode_param_id("SR0_EXTRA1").into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }),
    );
    let t0 = s.t;
    s.run_until(t0 + 2.0);
    let n = s
        .since(t0)
        .filter(|o| matches!(o.msg.typed(), Some(MavMessage::ATTITUDE(_))))
        .count();
    assert!((4..=5).contains(&n), "{n}");
}

#[test]
fn ping_timesync_and_protocol_version_are_answered() {
    let mut s = Sim::new();
    s.run_until(1.5);
    s.clear();
    s.send(
        GCS,
        MavMessage::PING(PING_DATA {
            time_usec: 123,
            seq: 9,
            target_system: 0,
            target_component: 0,
        }),
    );
    assert!(matches!(s.sent[0].1.msg.typed(),
        Some(MavMessage::PING(p)) if p.seq == 9 && p.time_usec == 123 && p.target_system == 255));
    s.send(
        GCS,
        MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: 0,
            ts1: 777,
            target_system: 0,
            target_component: 0,
        }),
    );
    assert!(s.sent.iter().any(|(_, o)| matches!(o.msg.typed(), Some(MavMessage::TIMESYNC(t)) if t.ts1 == 777 && t.tc1 == 1_500_000_000)));
    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(last_ack(&s).result, MavResult::MAV_RESULT_ACCEPTED);
    assert!(s.sent.iter().any(
        |(_, o)| matches!(o.msg.typed(), Some(MavMessage::PROTOCOL_VERSION(p)) if p.version == 200)
    ));
    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert!(s
        .sent
        .iter()
        .any(|(_, o)| matches!(o.msg.typed(), Some(MavMessage::AUTOPILOT_VERSION(_)))));
}

#[test]
fn other_systems_are_tabled() {
    let mut s = Sim::new();
    let boat2 = Origin::local(2, 1);
    s.v.handle(
        1.0,
        boat2,
        &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: modes::AUTO,
            mavtype: MavType::MAV_TYPE_SURFACE_BOAT,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }),
    );
    s.v.handle(
        1.2,
        boat2,
        &MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms: 0,
            lat: 570_500_100,
            lon: 99_200_000,
            alt: 0,
            relative_alt: 0,
            vx: 150,
            vy: 0,
            vz: 0,
            hdg: 9000,
        }),
    );
    s.v.handle(1.5, GCS, &gcs_heartbeat());
    let b = s.v.systems().get(2).unwrap();
    assert_eq!(b.custom_mode, modes::AUTO);
    let p = b.position.unwrap();
    assert_eq!(p.vel_ned[0], 1.5);
    assert!((p.heading.unwrap() - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    assert_eq!(s.v.systems().last_gcs_heartbeat(), Some(1.5));
}

#[test]
fn poll_timeout_never_lies() {
    // Whenever poll_timeout says "not before t", nothing comes out earlier.
    let mut s = Sim::new();
    s.drain();
    for _ in 0..200 {
        let wake = s.v.poll_timeout().unwrap();
        assert!(wake > s.t);
        let just_before = wake - 1e-4;
        if just_before > s.t {
            assert!(s.v.poll_transmit(just_before).is_none());
        }
        s.t = wake;
        s.drain();
    }
}

impl Sim {
    /// Feeds `msg` as a frame from `from` on `link`, with `field` set to a
    /// value the typed decoder refuses.
    fn send_undecodable(&mut self, from: Origin, msg: &MavMessage, field: &str, value: i64) {
        let mut raw = fleet_link::RawFrame::encode(from.addr, 0, msg)
            .raw_message()
            .unwrap();
        raw.set_int(field, value).unwrap();
        let frame = fleet_link::RawFrame::encode_raw(from.addr, 0, &raw);
        assert!(matches!(
            self.v.handle_frame(self.t, from.link, &frame),
            Err(fleet_link::DecodeError::InvalidEnum { .. })
        ));
        self.drain();
    }
}

#[test]
fn a_command_number_outside_the_dialect_is_acked_unsupported_with_that_number() {
    let mut s = Sim::new();
    let on_link_7 = Origin::new(GCS.addr, 7);
    let cmd = long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0; 7]);
    s.send_undecodable(on_link_7, &cmd, "command", 31999);
    let (a, to) = *s.acks().last().expect("an answer");
    assert_eq!(a.command, 31999);
    assert_eq!(a.result, MavResult::MAV_RESULT_UNSUPPORTED);
    assert_eq!((a.target_system, a.target_component), (255, 190));
    assert_eq!(to, Some(on_link_7), "answered on the link that asked");

    let int = MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        command: MavCmd::MAV_CMD_DO_REPOSITION,
        target_system: 1,
        target_component: 1,
        ..COMMAND_INT_DATA::default()
    });
    s.send_undecodable(on_link_7, &int, "command", 40000);
    assert_eq!(s.acks().last().unwrap().0.command, 40000);
    // A COMMAND_INT with an undefined frame is still a known command.
    s.send_undecodable(on_link_7, &int, "frame", 99);
    let a = s.acks().last().unwrap().0;
    assert_eq!(a.command, MavCmd::MAV_CMD_DO_REPOSITION as u16);
}

#[test]
fn a_raw_command_for_another_system_is_not_answered() {
    let mut s = Sim::new();
    let cmd = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        target_system: 9,
        target_component: 1,
        ..COMMAND_LONG_DATA::default()
    });
    s.send_undecodable(GCS, &cmd, "command", 31999);
    assert!(s.acks().is_empty());
}

#[test]
fn a_param_set_with_an_undefined_type_sets_the_value() {
    let mut s = Sim::new();
    let set = MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: 2.5,
        target_system: 1,
        target_component: 1,
        param_id: encode_param_id("WP_SPEED").into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    });
    s.send_undecodable(GCS, &set, "param_type", 77);
    assert_eq!(s.v.backend().params().get("WP_SPEED"), 2.5);
    assert!(s.sent.iter().any(|(_, o)| matches!(o.msg.typed(),
        Some(MavMessage::PARAM_VALUE(p)) if p.param_value == 2.5)));
}

#[test]
fn a_heartbeat_with_an_undefined_type_still_makes_its_sender_known() {
    let mut s = Sim::new();
    s.send_undecodable(Origin::local(42, 1), &gcs_heartbeat(), "mavtype", 200);
    let seen = s.v.systems().get(42).expect("system 42 is known");
    assert_eq!(seen.mav_type, 200);
    assert_eq!(seen.last_heartbeat, s.t);
}

#[test]
fn two_clients_with_the_same_ids_get_their_own_answers() {
    // Two pymavlink scripts are both 255/0; each asks on its own link.
    let mut s = Sim::new();
    let a = Origin::new(SCRIPT.addr, 1);
    let b = Origin::new(SCRIPT.addr, 2);
    s.send(a, gcs_heartbeat());
    s.send(b, request_message(id::AUTOPILOT_VERSION));
    let (_, to) = *s.acks().last().unwrap();
    assert_eq!(to, Some(b));
    let version_to = s.sent.iter().rev().find_map(|(_, o)| match o.msg.typed()? {
        MavMessage::AUTOPILOT_VERSION(_) => Some(o.to),
        _ => None,
    });
    assert_eq!(version_to, Some(Some(b)));
    s.send(a, request_message(id::AUTOPILOT_VERSION));
    assert_eq!(s.acks().last().unwrap().1, Some(a));
}

fn setup_signing(key: [u8; 32]) -> fleet_link::RawFrame {
    fleet_link::RawFrame::encode(
        GCS.addr,
        0,
        &MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
            initial_timestamp: 12_345,
            target_system: 1,
            target_component: 1,
            secret_key: key,
        }),
    )
}

#[test]
fn setup_signing_is_taken_only_from_a_trusted_link_and_never_while_armed() {
    let mut s = Sim::new();
    s.run_until(1.0);
    s.clear();
    s.v.handle_frame_on(s.t, 3, false, &setup_signing([7; 32]))
        .unwrap();
    s.drain();
    assert_eq!(s.v.poll_event(), None, "untrusted: nothing to store");
    assert!(
        s.texts().iter().any(|t| t.contains("not a trusted link")),
        "{:?}",
        s.texts()
    );
    // A plain `handle_frame` does not know its link: untrusted.
    s.v.handle_frame(s.t, 3, &setup_signing([7; 32])).unwrap();
    assert_eq!(s.v.poll_event(), None);

    s.v.handle_frame_on(s.t, 1, true, &setup_signing([7; 32]))
        .unwrap();
    assert_eq!(
        s.v.poll_event(),
        Some(VehicleEvent::SigningKey {
            key: fleet_link::SecretKey::new([7; 32]),
            initial_timestamp: 12_345
        })
    );
    s.clear();
    s.v.signing_applied(Ok(true));
    s.v.signing_applied(Err("disk full".into()));
    s.drain();
    let texts = s.texts();
    assert!(
        texts.iter().any(|t| t.starts_with("Signing on")),
        "{texts:?}"
    );
    assert!(texts.iter().any(|t| t.contains("not saved")), "{texts:?}");

    // Armed: refused even on the trusted link.
    s.v.backend_mut().gps_fix = true;
    s.send(
        GCS,
        long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert!(s.v.backend().armed);
    s.clear();
    s.v.handle_frame_on(s.t, 1, true, &setup_signing([0; 32]))
        .unwrap();
    s.drain();
    assert_eq!(s.v.poll_event(), None);
    assert!(
        s.texts().iter().any(|t| t.contains("armed")),
        "{:?}",
        s.texts()
    );
}
