//! The boat's loop.
//!
//! Clock: this is a real boat, so the host's monotonic clock is its clock.
//! `now` is the seconds since the process started on
//! [`std::time::Instant`] (never stepped by NTP or the operator); every
//! byte from a sensor port is stamped with it as it is read, the autopilot
//! steps on it at 20 Hz, and the vehicle's `time_boot_ms` counts it. UTC
//! comes from the GNSS receiver's own sentences.
//!
//! Each wake-up does one of: bytes from the GPS or the echosounder port
//! (NMEA 0183 through [`Nmea`], or a u-blox GPS's UBX NAV-PVT through
//! [`Ubx`], into [`Measurement`]s for the autopilot),
//! frames from the links (to the vehicle), or the control tick (the
//! autopilot steps, the vehicle's events are saved and its messages sent).
//! A sensor port that is missing or unplugged is told to the ground
//! stations (STATUSTEXT) and the log, and retried every second by its
//! [`SerialDevice`]; the autopilot goes on without it (its GPS health
//! drops after [`GPS_STALE_S`](autopilot::vehicle::boat::GPS_STALE_S) without a fix).
//!
//! The LLI board (its serial MAVLink link, [`autopilot::drivers::lli`])
//! brings the IMU and the battery banks, and takes the thruster command of
//! every control tick. Without it there is no attitude and no thrust; an
//! LLI lost mid-run is told as a sensor port is, and the board's own
//! watchdog stops the thrusters.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use autopilot::autopilot::Autopilot;
use autopilot::drivers::lli::{self, LliReader};
use autopilot::drivers::nmea::{Counts, Nmea};
use autopilot::drivers::ubx::Ubx;
use autopilot::sensors::Measurement;
use autopilot::vehicle::backend::Severity;
use autopilot::vehicle::storage::BoatStorage;
use autopilot::vehicle::{Vehicle, VehicleEvent};
use fleet_link::device::{DeviceEvent, SerialDevice};
use fleet_link::dialect::MavMessage;
use fleet_link::{
    Addr, DecodeError, Endpoint, EndpointConfig, FrameDecoder, RawFrame, RejectReporter,
};
use mission::sounding::{Sounding, SoundingWriter};
use tokio::sync::Notify;

use crate::config::{BoatConfig, GpsProtocol, LliConfig, PortConfig};

/// The control period, s (the seed's 20 Hz loop).
pub const CONTROL_DT: f64 = 0.05;
/// How often grown counts of bad NMEA (or UBX) are logged, s.
pub const NMEA_REPORT_DT: f64 = 60.0;
/// A GNSS receiver quiet this long has finished its epoch, s: it is
/// emitted rather than waiting for the next one to close it.
pub const GPS_QUIET_S: f64 = 0.2;
/// How often rejected MAVLink frames may be reported, s.
const REJECT_REPORT_DT: f64 = 5.0;

/// Where a sensor port stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PortState {
    Starting,
    Open,
    Lost,
}

/// A device port's openings and losses, told to the operator.
struct Watch {
    /// "GPS", "Echosounder", "LLI": how the operator is told about it.
    name: &'static str,
    state: PortState,
}

impl Watch {
    fn new(name: &'static str) -> Self {
        Self {
            name,
            state: PortState::Starting,
        }
    }

    fn opened(&mut self, path: &str, vehicle: &mut Vehicle<Autopilot>) {
        let name = self.name;
        if self.state == PortState::Lost {
            tracing::info!("{name}: {path} back");
            vehicle.text(Severity::Info, &format!("{name}: {path} back"));
        } else {
            tracing::info!("{name}: {path} open");
        }
        self.state = PortState::Open;
    }

    fn lost(&mut self, path: &str, why: &str, vehicle: &mut Vehicle<Autopilot>) {
        let name = self.name;
        let what = if self.state == PortState::Open {
            "lost"
        } else {
            "missing"
        };
        tracing::warn!("{name}: {path} {what} ({why}); retrying every second");
        vehicle.text(Severity::Warning, &format!("{name}: {path} {what}"));
        self.state = PortState::Lost;
    }
}

/// What a sensor port's bytes go through: both readers take
/// `push(now, bytes)` and give readings on `poll()`.
enum Reader {
    Nmea(Box<Nmea>),
    Ubx(Ubx),
}

impl Reader {
    fn for_gps(protocol: GpsProtocol) -> Self {
        match protocol {
            GpsProtocol::Nmea => Reader::Nmea(Box::new(Nmea::new())),
            GpsProtocol::Ubx => Reader::Ubx(Ubx::new()),
        }
    }

    fn push(&mut self, now: f64, bytes: &[u8]) {
        match self {
            Reader::Nmea(n) => n.push(now, bytes),
            Reader::Ubx(u) => u.push(now, bytes),
        }
    }

    fn poll(&mut self) -> Option<Measurement> {
        match self {
            Reader::Nmea(n) => n.poll().map(|o| o.measurement()),
            Reader::Ubx(u) => u.poll().map(|r| Measurement::Gps(r.fix)),
        }
    }

    /// Emits the NMEA epoch under way (a UBX frame is a whole epoch).
    fn flush(&mut self) {
        if let Reader::Nmea(n) = self {
            n.flush();
        }
    }

    /// The bad input so far, and its account for the log.
    fn bad(&self) -> (u64, String) {
        match self {
            Reader::Nmea(n) => {
                let c = n.counts();
                (
                    bad(&c),
                    format!(
                        "bad NMEA so far: {} bad checksums, {} too long, {} garbage bytes, \
                         {} cut, {} bad fields ({} sentences read, {} of types not read)",
                        c.bad_checksum,
                        c.too_long,
                        c.garbage_bytes,
                        c.partial,
                        c.bad_fields,
                        c.sentences,
                        c.unknown_type
                    ),
                )
            }
            Reader::Ubx(u) => {
                let c = u.counts();
                (
                    c.bad(),
                    format!(
                        "bad UBX so far: {} bad checksums, {} too long, {} garbage bytes, \
                         {} unknown classes, {} NAV-PVT of a bad length, {} bad fields \
                         ({} frames read, {} NAV-PVT, {} of messages not read)",
                        c.bad_checksum,
                        c.too_long,
                        c.garbage_bytes,
                        c.unknown_class,
                        c.bad_length,
                        c.bad_fields,
                        c.frames,
                        c.nav_pvt,
                        c.unknown_message
                    ),
                )
            }
        }
    }
}

/// One sensor on its serial port.
struct Sensor {
    name: &'static str,
    device: SerialDevice,
    reader: Reader,
    watch: Watch,
    /// How much before its first sentence a reading was valid, s.
    latency_s: f64,
    /// When bytes last came, and whether the GNSS epoch since was emitted.
    last_bytes: Option<f64>,
    flushed: bool,
    /// The bad counts last logged.
    logged_bad: u64,
}

impl Sensor {
    fn open(name: &'static str, port: &PortConfig, reader: Reader) -> Self {
        let what = match reader {
            Reader::Nmea(_) => "NMEA",
            Reader::Ubx(_) => "UBX",
        };
        tracing::info!("{name}: {} at {} baud, {what}", port.port, port.baud);
        Self {
            name,
            device: SerialDevice::open(&port.port, port.baud),
            reader,
            watch: Watch::new(name),
            latency_s: port.latency_s,
            last_bytes: None,
            flushed: true,
            logged_bad: 0,
        }
    }

    /// Takes one event of its device.
    fn handle(&mut self, now: f64, event: DeviceEvent, vehicle: &mut Vehicle<Autopilot>) {
        match event {
            DeviceEvent::Bytes(b) => {
                self.last_bytes = Some(now);
                self.flushed = false;
                self.reader.push(now, &b);
                self.deliver(vehicle);
            }
            DeviceEvent::Opened => self.watch.opened(self.device.path(), vehicle),
            DeviceEvent::Lost(why) => {
                self.watch.lost(self.device.path(), &why, vehicle);
                // What the receiver held of its epoch is all there will be.
                self.flush(vehicle);
            }
        }
    }

    fn deliver(&mut self, vehicle: &mut Vehicle<Autopilot>) {
        while let Some(m) = self.reader.poll() {
            let m = dated(m, self.latency_s);
            vehicle.backend_mut().handle_measurement(&m);
        }
    }

    fn flush(&mut self, vehicle: &mut Vehicle<Autopilot>) {
        if !self.flushed {
            self.flushed = true;
            self.reader.flush();
            self.deliver(vehicle);
        }
    }

    /// Emits a GNSS epoch once the receiver has gone quiet.
    fn tick(&mut self, now: f64, vehicle: &mut Vehicle<Autopilot>) {
        if self.last_bytes.is_some_and(|t| now - t >= GPS_QUIET_S) {
            self.flush(vehicle);
        }
    }

    /// Logs the refusals of its reader if they grew.
    fn report(&mut self) {
        let (bad, account) = self.reader.bad();
        if bad > self.logged_bad {
            self.logged_bad = bad;
            tracing::warn!("{}: {} {account}", self.name, bad);
        }
    }
}

/// A reading dated at its time of validity: `latency_s` before its first
/// sentence arrived.
fn dated(m: Measurement, latency_s: f64) -> Measurement {
    match m {
        Measurement::Gps(mut g) => {
            g.t -= latency_s;
            Measurement::Gps(g)
        }
        Measurement::Depth(mut d) => {
            d.t -= latency_s;
            Measurement::Depth(d)
        }
        other => other,
    }
}

/// The LLI board on its serial MAVLink link.
struct Lli {
    device: SerialDevice,
    decoder: FrameDecoder,
    reader: LliReader,
    watch: Watch,
    me: Addr,
    sequence: u8,
    /// Frames refused, messages not decoded, and commands dropped, and
    /// what of them was last logged.
    bad_frames: u64,
    dropped: u64,
    logged: (u64, u64, u64, u64),
}

impl Lli {
    fn open(cfg: &LliConfig, me: Addr) -> Self {
        let p = &cfg.port;
        tracing::info!("LLI: {} at {} baud", p.port, p.baud);
        Self {
            device: SerialDevice::open(&p.port, p.baud),
            decoder: FrameDecoder::new(),
            reader: LliReader::new(cfg.bank_capacity_mah),
            watch: Watch::new("LLI"),
            me,
            sequence: 0,
            bad_frames: 0,
            dropped: 0,
            logged: (0, 0, 0, 0),
        }
    }

    fn handle(&mut self, now: f64, event: DeviceEvent, vehicle: &mut Vehicle<Autopilot>) {
        match event {
            DeviceEvent::Bytes(b) => {
                self.decoder.push(&b);
                while let Some(r) = self.decoder.next_frame() {
                    let msg = match r.map(|f| f.decode()) {
                        Ok(Ok(msg)) => msg,
                        Ok(Err(_)) | Err(_) => {
                            self.bad_frames += 1;
                            continue;
                        }
                    };
                    if let Some(m) = self.reader.take(now, &msg) {
                        vehicle.backend_mut().handle_measurement(&m);
                    }
                }
            }
            DeviceEvent::Opened => self.watch.opened(self.device.path(), vehicle),
            DeviceEvent::Lost(why) => {
                self.watch.lost(self.device.path(), &why, vehicle);
                // A frame cut by the unplugging is not finished by the next port.
                self.decoder = FrameDecoder::new();
            }
        }
    }

    /// Sends the thruster command of this tick.
    fn command(&mut self, now: f64, command: &autopilot::sensors::ActuatorCommand) {
        if self.watch.state != PortState::Open {
            return;
        }
        let ms = (now * 1000.0) as u32;
        let frame = RawFrame::encode(
            self.me,
            self.sequence,
            &lli::propellers_message(command, ms),
        );
        self.sequence = self.sequence.wrapping_add(1);
        if !self.device.send(frame.bytes().to_vec()) {
            self.dropped += 1;
        }
    }

    /// Logs the refusals if they grew.
    fn report(&mut self) {
        let c = self.reader.counts();
        let now = (self.bad_frames, c.bad_imu, c.bad_battery, self.dropped);
        if now != self.logged {
            self.logged = now;
            tracing::warn!(
                "LLI: {} bad frames, {} bad IMU samples, {} bad battery readings, \
                 {} commands dropped so far ({} IMU samples, {} battery messages read)",
                now.0,
                now.1,
                now.2,
                now.3,
                c.imu,
                c.battery
            );
        }
    }
}

/// What counts as bad input (sentence types not read are not).
fn bad(c: &Counts) -> u64 {
    c.bad_checksum + c.too_long + c.garbage_bytes + c.partial + c.bad_fields
}

/// The next event of an optional device (never, without one).
async fn next_event(device: Option<&mut SerialDevice>) -> DeviceEvent {
    match device {
        Some(d) => d.recv().await,
        None => std::future::pending().await,
    }
}

/// Runs the boat until interrupted (Ctrl-C).
pub async fn run(config: BoatConfig) -> anyhow::Result<()> {
    let start = Instant::now();
    let clock = move || start.elapsed().as_secs_f64();
    let sysid = config.system_id;
    std::fs::create_dir_all(&config.state_dir).with_context(|| {
        format!(
            "cannot create state directory {}",
            config.state_dir.display()
        )
    })?;
    // Parameters and plans of the last run; SYSID_THISMAV is the file's.
    let mut storage = BoatStorage::new(&config.state_dir);
    let (mut vehicle, signing, problems) =
        storage.open_boat_signed_with(&config.vessel, Some(sysid), clock());
    for p in problems {
        tracing::warn!(sysid, "{p}");
    }
    if signing.is_some_and(|s| !s.key.is_zero()) {
        // Not silently unsigned: say so where it matters.
        tracing::warn!(
            sysid,
            "a signing key is stored but this build does not sign"
        );
        vehicle.notice(Severity::Warning, "Signing not supported: links unsigned");
    }
    let wake = Arc::new(Notify::new());
    let mut endpoint_config = EndpointConfig::new(Addr::new(sysid, 1));
    endpoint_config.transports = config.links.clone();
    endpoint_config.wake = Some(wake.clone());
    let mut endpoint = Endpoint::open(endpoint_config)
        .await
        .context("cannot open the links")?;
    for t in &config.links {
        tracing::info!(sysid, "link {t}");
    }
    let mut gps = config
        .gps
        .as_ref()
        .map(|g| Sensor::open("GPS", &g.port, Reader::for_gps(g.protocol)));
    let mut sounder = config
        .echosounder
        .as_ref()
        .map(|p| Sensor::open("Echosounder", p, Reader::Nmea(Box::new(Nmea::new()))));
    if gps.is_none() {
        tracing::warn!(sysid, "no [gps] configured: no position");
    }
    let mut board = config
        .lli
        .as_ref()
        .map(|l| Lli::open(l, Addr::new(sysid, 1)));
    if board.is_none() {
        tracing::warn!(
            sysid,
            "no [lli] configured: no attitude, and thruster commands are not sent"
        );
    }
    tracing::info!(sysid, "state in {}", config.state_dir.display());
    // Every sounding the boat sends (its WATER_DEPTH), a new numbered log
    // per start in the state directory, as a simulated boat's.
    let log_path = fleet_link::tlog::next_numbered(
        &config.state_dir,
        &format!("sys{sysid:03}"),
        ".soundings.csv",
    );
    let mut soundings = match SoundingWriter::create(&log_path) {
        Ok(w) => {
            tracing::info!(sysid, "soundings to {}", log_path.display());
            Some(w)
        }
        Err(e) => {
            tracing::error!(sysid, "no sounding log {}: {e}", log_path.display());
            vehicle.notice(Severity::Error, "Sounding log not written");
            None
        }
    };

    let mut rejects = RejectReporter::new(REJECT_REPORT_DT);
    let mut tick = tokio::time::interval(Duration::from_secs_f64(CONTROL_DT));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut next_reject_check = 1.0;
    let mut next_nmea_report = NMEA_REPORT_DT;
    let mut texts = TextLog::default();
    loop {
        tokio::select! {
            _ = tick.tick() => {
                let now = clock();
                for s in [&mut gps, &mut sounder].into_iter().flatten() {
                    s.tick(now, &mut vehicle);
                }
                let command = vehicle.backend_mut().step(now);
                if let Some(b) = board.as_mut() {
                    b.command(now, &command);
                }
                if now >= next_reject_check {
                    next_reject_check += 1.0;
                    let counts = endpoint.counts();
                    if let Some(text) = rejects.poll(now, &counts) {
                        tracing::warn!(sysid, "{text} ({counts})");
                        vehicle.text(Severity::Warning, &text);
                    }
                }
                if now >= next_nmea_report {
                    next_nmea_report += NMEA_REPORT_DT;
                    for s in [&mut gps, &mut sounder].into_iter().flatten() {
                        s.report();
                    }
                    if let Some(b) = board.as_mut() {
                        b.report();
                    }
                }
            }
            e = next_event(gps.as_mut().map(|s| &mut s.device)) => {
                if let Some(s) = gps.as_mut() {
                    s.handle(clock(), e, &mut vehicle);
                }
            }
            e = next_event(sounder.as_mut().map(|s| &mut s.device)) => {
                if let Some(s) = sounder.as_mut() {
                    s.handle(clock(), e, &mut vehicle);
                }
            }
            e = next_event(board.as_mut().map(|b| &mut b.device)) => {
                if let Some(b) = board.as_mut() {
                    b.handle(clock(), e, &mut vehicle);
                }
            }
            _ = wake.notified() => {}
            r = tokio::signal::ctrl_c() => {
                r.context("cannot wait for Ctrl-C")?;
                tracing::info!(sysid, "interrupted; stopping");
                endpoint.flush();
                return Ok(());
            }
        }
        let now = clock();
        receive(now, &mut endpoint, &mut vehicle);
        transmit(
            now,
            &mut endpoint,
            &mut vehicle,
            &storage,
            &mut texts,
            &mut soundings,
        );
    }
}

/// Hands the vehicle what the links brought.
fn receive(now: f64, endpoint: &mut Endpoint, vehicle: &mut Vehicle<Autopilot>) {
    while let Some(inbound) = endpoint.try_recv() {
        match vehicle.handle_frame_on(now, inbound.link, inbound.trusted, &inbound.frame) {
            Ok(()) | Err(DecodeError::InvalidEnum { .. }) => {}
            Err(e) => {
                tracing::debug!("frame not decoded: {e}");
                endpoint.count_undecodable(inbound.transport);
            }
        }
    }
}

/// Saves what the vehicle asks to keep, then sends what it has to send (in
/// that order, so a plan is on disk before its MISSION_ACK leaves), as the
/// simulator's boats do.
fn transmit(
    now: f64,
    endpoint: &mut Endpoint,
    vehicle: &mut Vehicle<Autopilot>,
    storage: &BoatStorage,
    texts: &mut TextLog,
    soundings: &mut Option<SoundingWriter>,
) {
    while let Some(event) = vehicle.poll_event() {
        match event {
            VehicleEvent::SigningKey { .. } => {
                vehicle.signing_applied(Err("signing is not supported by this build yet".into()))
            }
            e => persist(now, vehicle, storage, &e),
        }
    }
    while let Some(out) = vehicle.poll_transmit(now) {
        if let Some(MavMessage::STATUSTEXT(st)) = out.msg.typed() {
            texts.feed(st);
        }
        if let (Some(MavMessage::WATER_DEPTH(w)), Some(log)) = (out.msg.typed(), soundings.as_mut())
        {
            let s = Sounding::from_water_depth(endpoint.me().system_id, w);
            // Flushed at once: a boat may lose power at any moment.
            if let Err(e) = log.write(&s).and_then(|()| log.flush()) {
                tracing::error!("sounding log closed: {e}");
                *soundings = None;
            }
        }
        match out.to {
            None => endpoint.send_any(&out.msg),
            Some(to) => endpoint.send_to(to.link, &out.msg),
        }
    }
}

fn persist(
    now: f64,
    vehicle: &mut Vehicle<Autopilot>,
    storage: &BoatStorage,
    event: &VehicleEvent,
) {
    if let Err(e) = storage.persist(vehicle, event) {
        tracing::error!("state not saved: {e}");
        vehicle.text(Severity::Error, &format!("State not saved: {e}"));
        if let VehicleEvent::MissionChanged { mission_type, .. } = event {
            vehicle.plan_not_saved(now, *mission_type);
        }
    } else if let VehicleEvent::MissionChanged { mission_type, plan } = event {
        tracing::info!(
            ?mission_type,
            items = plan.items.len(),
            "plan accepted and saved"
        );
    }
}

/// The autopilot's own warnings (NOTICE and worse) go to the log too, put
/// together from their STATUSTEXT chunks; the device texts were logged
/// where they were made, with the reason.
#[derive(Debug, Default)]
struct TextLog {
    /// The chunk id and the text so far of a long text under way.
    partial: Option<(u16, String)>,
}

impl TextLog {
    fn feed(&mut self, st: &fleet_link::dialect::STATUSTEXT_DATA) {
        use fleet_link::dialect::MavSeverity;
        if (st.severity as u8) > MavSeverity::MAV_SEVERITY_NOTICE as u8 {
            return;
        }
        let chunk = st.text.to_str().unwrap_or("(not UTF-8)");
        let text = if st.id == 0 {
            chunk.to_owned()
        } else {
            let mut so_far = match self.partial.take() {
                Some((id, t)) if id == st.id => t,
                _ => String::new(),
            };
            so_far.push_str(chunk);
            if chunk.len() == st.text.len() {
                // A full chunk: more follow.
                self.partial = Some((st.id, so_far));
                return;
            }
            so_far
        };
        if ["GPS: ", "Echosounder: ", "LLI: "]
            .iter()
            .any(|p| text.starts_with(p))
        {
            return;
        }
        match st.severity {
            MavSeverity::MAV_SEVERITY_NOTICE => tracing::info!("{text}"),
            MavSeverity::MAV_SEVERITY_WARNING => tracing::warn!("{text}"),
            _ => tracing::error!(severity = ?st.severity, "{text}"),
        }
    }
}
