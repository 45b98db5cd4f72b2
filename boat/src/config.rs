//! The boat's configuration file, every field checked, every error naming
//! its field.
//!
//! ```toml
//! [boat]
//! system_id = 1              # MAVLink system id, 1-254
//! state_dir = "state"        # parameters and plans (relative: to this file)
//! vessel = "vessel.toml"     # the hull, a VesselModel in TOML (relative: to
//!                            # this file; `autopilot --print-vessel` writes
//!                            # the seed's to edit); default: the seed's AAUSHIP
//!
//! [gps]                      # GNSS receiver
//! port = "/dev/ttyACM0"
//! baud = 9600
//! latency_ms = 100           # solution to first byte (default 0)
//! protocol = "nmea"          # NMEA 0183 (GGA, RMC, VTG, GSA, GST), the
//!                            # default, or "ubx": u-blox NAV-PVT
//!
//! [echosounder]              # NMEA 0183 sounder (DBT, DPT); no `protocol`
//! port = "/dev/ttyUSB1"
//! baud = 4800
//!
//! [lli]                      # the LLI board: IMU, battery banks, thrusters
//! port = "/dev/ttyAMA0"      # (MAVLink 2, see autopilot::drivers::lli)
//! baud = 115200
//! bank_capacity_mah = 10800  # each battery bank's (default: the seed's)
//!
//! [[link]]                   # MAVLink, one table per endpoint
//! url = "udpout://192.168.1.10:14550"
//! [[link]]
//! url = "serial:///dev/ttyUSB0:57600"
//! ```
//!
//! `[gps]`, `[echosounder]` and `[lli]` may be left out (a boat without
//! one: without the LLI there is no attitude and no thrust); at least one
//! `[[link]]` is needed. The vessel file is read whole with the config and
//! checked by [`VesselModel::validate`]: a missing file, a TOML error, an
//! unknown key or a refused value is an error of `boat.vessel` naming the
//! file (and the model's field).

use std::path::{Path, PathBuf};

use autopilot::model::VesselModel;
use fleet_link::{url, Transport};
use serde::Deserialize;

/// Baud rates a serial port may be set to.
pub const BAUDS: [u32; 9] = [
    4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600,
];

/// Each battery bank's capacity when `[lli]` names none, mAh: the seed's
/// three 3600 mAh packs per bank (app. F).
pub const BANK_CAPACITY_MAH: f64 = 10_800.0;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    boat: BoatSection,
    gps: Option<GpsSection>,
    echosounder: Option<PortSection>,
    #[serde(default)]
    link: Vec<LinkSection>,
    lli: Option<LliSection>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LliSection {
    port: String,
    baud: i64,
    bank_capacity_mah: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct BoatSection {
    system_id: i64,
    state_dir: PathBuf,
    vessel: Option<PathBuf>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PortSection {
    port: String,
    baud: i64,
    latency_ms: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GpsSection {
    port: String,
    baud: i64,
    latency_ms: Option<f64>,
    protocol: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LinkSection {
    url: String,
}

/// A serial port of NMEA sentences.
#[derive(Debug, Clone, PartialEq)]
pub struct PortConfig {
    pub port: String,
    pub baud: u32,
    /// From a reading's time of validity to its first byte on the port, s:
    /// the reading is dated this much before it arrived (a GNSS receiver's
    /// solution takes its time; see its datasheet).
    pub latency_s: f64,
}

/// What the GNSS receiver speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GpsProtocol {
    /// NMEA 0183 sentences ([`autopilot::drivers::nmea`]).
    #[default]
    Nmea,
    /// u-blox UBX NAV-PVT frames ([`autopilot::drivers::ubx`]).
    Ubx,
}

/// The GNSS receiver's port and protocol.
#[derive(Debug, Clone, PartialEq)]
pub struct GpsConfig {
    pub port: PortConfig,
    pub protocol: GpsProtocol,
}

/// The longest latency a sensor section may name, ms.
pub const MAX_LATENCY_MS: f64 = 2000.0;

/// The LLI board's serial port.
#[derive(Debug, Clone, PartialEq)]
pub struct LliConfig {
    pub port: PortConfig,
    /// Each bank's nominal capacity, mAh.
    pub bank_capacity_mah: f64,
}

/// Everything the boat runs with.
#[derive(Debug, Clone, PartialEq)]
pub struct BoatConfig {
    pub system_id: u8,
    /// Absolute, or relative to the working directory (a relative path in
    /// the file is taken relative to the file's directory).
    pub state_dir: PathBuf,
    /// The hull the autopilot's controllers and navigator are built on:
    /// `[boat] vessel`'s file, or the seed's AAUSHIP.
    pub vessel: VesselModel,
    pub gps: Option<GpsConfig>,
    pub echosounder: Option<PortConfig>,
    pub lli: Option<LliConfig>,
    pub links: Vec<Transport>,
}

/// Why the file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: {field}: {message}")]
    Field {
        path: PathBuf,
        field: String,
        message: String,
    },
}

impl BoatConfig {
    /// Reads and checks the file at `path`.
    pub fn read(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.into(),
            source,
        })?;
        let base = path.parent().unwrap_or(Path::new(""));
        Self::parse(&text, base).map_err(|e| match e {
            Problem::Syntax(message) => ConfigError::Parse {
                path: path.into(),
                message,
            },
            Problem::Field(field, message) => ConfigError::Field {
                path: path.into(),
                field,
                message,
            },
        })
    }

    /// Checks `text`; relative paths are taken from `base`.
    fn parse(text: &str, base: &Path) -> Result<Self, Problem> {
        let file: File = toml::from_str(text).map_err(|e| Problem::Syntax(e.to_string()))?;
        let b = &file.boat;
        let system_id = u8::try_from(b.system_id)
            .ok()
            .filter(|id| (1..=254).contains(id))
            .ok_or_else(|| {
                Problem::field(
                    "boat.system_id",
                    format!("must be 1-254, got {}", b.system_id),
                )
            })?;
        if b.state_dir.as_os_str().is_empty() {
            return Err(Problem::field("boat.state_dir", "must not be empty".into()));
        }
        let state_dir = base.join(&b.state_dir);
        let vessel = match &b.vessel {
            None => VesselModel::aauship(),
            Some(p) if p.as_os_str().is_empty() => {
                return Err(Problem::field("boat.vessel", "must not be empty".into()))
            }
            Some(p) => vessel(&base.join(p))?,
        };
        let gps = file.gps.as_ref().map(gps).transpose()?;
        let echosounder = file
            .echosounder
            .as_ref()
            .map(|p| port("echosounder", p))
            .transpose()?;
        let lli = file.lli.as_ref().map(lli).transpose()?;
        if file.link.is_empty() {
            return Err(Problem::field(
                "link",
                "at least one [[link]] is needed, e.g. url = \"udpout://127.0.0.1:14550\"".into(),
            ));
        }
        let mut links = Vec::new();
        for (i, l) in file.link.iter().enumerate() {
            let t = url::parse(&l.url)
                .map_err(|e| Problem::field(&format!("link[{i}].url"), e.to_string()))?;
            if let Transport::Serial(s) = &t {
                if !BAUDS.contains(&s.baud) {
                    return Err(Problem::field(
                        &format!("link[{i}].url"),
                        format!("baud must be one of {}, got {}", bauds(), s.baud),
                    ));
                }
            }
            links.push(t);
        }
        let mut serial = Vec::new();
        serial.extend(gps.iter().map(|g| ("gps.port", g.port.port.as_str())));
        serial.extend(
            echosounder
                .iter()
                .map(|p| ("echosounder.port", p.port.as_str())),
        );
        serial.extend(lli.iter().map(|l| ("lli.port", l.port.port.as_str())));
        for t in &links {
            if let Transport::Serial(s) = t {
                serial.push(("link.url", s.path.as_str()));
            }
        }
        for (i, (field, path)) in serial.iter().enumerate() {
            if let Some((other, _)) = serial[..i].iter().find(|(_, p)| p == path) {
                return Err(Problem::field(
                    field,
                    format!("{path} is already {other}: one port, one device"),
                ));
            }
        }
        Ok(Self {
            system_id,
            state_dir,
            vessel,
            gps,
            echosounder,
            lli,
            links,
        })
    }
}

enum Problem {
    Syntax(String),
    Field(String, String),
}

impl Problem {
    fn field(field: &str, message: String) -> Self {
        Problem::Field(field.into(), message)
    }
}

/// The seed's AAUSHIP as a vessel file: what `autopilot --print-vessel`
/// writes, for a user to edit.
pub fn vessel_template() -> String {
    toml::to_string(&VesselModel::aauship()).expect("a vessel model is TOML")
}

/// Reads and checks the vessel file at `path` (`[boat] vessel`).
fn vessel(path: &Path) -> Result<VesselModel, Problem> {
    let bad = |m: String| Problem::field("boat.vessel", format!("{}: {m}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let model: VesselModel = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
    model.validate().map_err(|e| bad(e.to_string()))?;
    Ok(model)
}

fn bauds() -> String {
    BAUDS.map(|b| b.to_string()).join(", ")
}

fn lli(l: &LliSection) -> Result<LliConfig, Problem> {
    let port = port(
        "lli",
        &PortSection {
            port: l.port.clone(),
            baud: l.baud,
            latency_ms: None,
        },
    )?;
    let bank_capacity_mah = l.bank_capacity_mah.unwrap_or(BANK_CAPACITY_MAH);
    if !(bank_capacity_mah.is_finite() && bank_capacity_mah > 0.0) {
        return Err(Problem::field(
            "lli.bank_capacity_mah",
            format!("must be a capacity above 0 mAh, got {bank_capacity_mah}"),
        ));
    }
    Ok(LliConfig {
        port,
        bank_capacity_mah,
    })
}

fn gps(g: &GpsSection) -> Result<GpsConfig, Problem> {
    let port = port(
        "gps",
        &PortSection {
            port: g.port.clone(),
            baud: g.baud,
            latency_ms: g.latency_ms,
        },
    )?;
    let protocol = match g.protocol.as_deref() {
        None | Some("nmea") => GpsProtocol::Nmea,
        Some("ubx") => GpsProtocol::Ubx,
        Some(other) => {
            return Err(Problem::field(
                "gps.protocol",
                format!("must be \"nmea\" or \"ubx\", got {other:?}"),
            ))
        }
    };
    Ok(GpsConfig { port, protocol })
}

fn port(section: &str, p: &PortSection) -> Result<PortConfig, Problem> {
    if p.port.trim().is_empty() {
        return Err(Problem::field(
            &format!("{section}.port"),
            "must be a device path, e.g. /dev/ttyUSB0".into(),
        ));
    }
    let baud = u32::try_from(p.baud)
        .ok()
        .filter(|b| BAUDS.contains(b))
        .ok_or_else(|| {
            Problem::field(
                &format!("{section}.baud"),
                format!("must be one of {}, got {}", bauds(), p.baud),
            )
        })?;
    let latency_ms = p.latency_ms.unwrap_or(0.0);
    if !(0.0..=MAX_LATENCY_MS).contains(&latency_ms) {
        return Err(Problem::field(
            &format!("{section}.latency_ms"),
            format!("must be 0-{MAX_LATENCY_MS} ms, got {latency_ms}"),
        ));
    }
    Ok(PortConfig {
        port: p.port.clone(),
        baud,
        latency_s: latency_ms / 1000.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
[boat]
system_id = 3
state_dir = "state"

[gps]
port = "/dev/ttyACM0"
baud = 9600
latency_ms = 100

[echosounder]
port = "/dev/ttyUSB1"
baud = 4800

[lli]
port = "/dev/ttyAMA0"
baud = 115200

[[link]]
url = "udpout://127.0.0.1:14550"
[[link]]
url = "serial:///dev/ttyUSB0:57600"
"#;

    fn parse(text: &str) -> Result<BoatConfig, String> {
        BoatConfig::parse(text, Path::new("/boat")).map_err(|e| match e {
            Problem::Syntax(m) => m,
            Problem::Field(f, m) => format!("{f}: {m}"),
        })
    }

    #[test]
    fn a_whole_file_is_read() {
        let c = parse(GOOD).unwrap();
        assert_eq!(c.system_id, 3);
        assert_eq!(c.state_dir, Path::new("/boat/state"));
        assert_eq!(
            c.gps,
            Some(GpsConfig {
                port: PortConfig {
                    port: "/dev/ttyACM0".into(),
                    baud: 9600,
                    latency_s: 0.1,
                },
                protocol: GpsProtocol::Nmea,
            })
        );
        assert_eq!(c.echosounder.as_ref().unwrap().baud, 4800);
        assert_eq!(c.links.len(), 2);
        assert!(matches!(c.links[1], Transport::Serial(_)));
    }

    #[test]
    fn every_bad_value_names_its_field() {
        let cases = [
            ("system_id = 3", "system_id = 0", "boat.system_id: must be 1-254, got 0"),
            ("system_id = 3", "system_id = 255", "boat.system_id: must be 1-254, got 255"),
            ("state_dir = \"state\"", "state_dir = \"\"", "boat.state_dir: must not be empty"),
            ("baud = 9600", "baud = 1234", "gps.baud: must be one of 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600, got 1234"),
            ("baud = 4800", "baud = -1", "echosounder.baud: must be one of"),
            ("port = \"/dev/ttyACM0\"", "port = \"\"", "gps.port: must be a device path"),
            ("udpout://127.0.0.1:14550", "udpup://x:1", "link[0].url: `udpup://x:1`: expected"),
            ("ttyUSB0:57600", "ttyUSB0:1234", "link[1].url: baud must be one of"),
            ("/dev/ttyUSB1", "/dev/ttyACM0", "echosounder.port: /dev/ttyACM0 is already gps.port"),
            ("baud = 9600", "baud = 9600\nparity = 1", "unknown field `parity`"),
            ("system_id = 3", "system_id = \"3\"", "invalid type"),
            ("latency_ms = 100", "latency_ms = -5", "gps.latency_ms: must be 0-2000 ms, got -5"),
            ("baud = 115200", "baud = 115200\nlatency_ms = 5", "unknown field `latency_ms`"),
            ("baud = 115200", "baud = 115200\nbank_capacity_mah = 0", "lli.bank_capacity_mah: must be a capacity above 0 mAh, got 0"),
            ("baud = 115200", "baud = 100", "lli.baud: must be one of"),
            ("/dev/ttyAMA0", "/dev/ttyUSB1", "lli.port: /dev/ttyUSB1 is already echosounder.port"),
            ("latency_ms = 100", "latency_ms = 100\nprotocol = \"sirf\"", "gps.protocol: must be \"nmea\" or \"ubx\", got \"sirf\""),
            ("latency_ms = 100", "latency_ms = 100\nprotocol = \"UBX\"", "gps.protocol: must be \"nmea\" or \"ubx\", got \"UBX\""),
            ("latency_ms = 100", "latency_ms = 100\nprotocol = 2", "invalid type"),
            ("baud = 4800", "baud = 4800\nprotocol = \"nmea\"", "unknown field `protocol`"),
            ("baud = 115200", "baud = 115200\nprotocol = \"ubx\"", "unknown field `protocol`"),
        ];
        for (from, to, want) in cases {
            let text = GOOD.replacen(from, to, 1);
            let err = parse(&text).expect_err(to);
            assert!(err.contains(want), "{to}: {err}");
        }
    }

    #[test]
    fn the_gps_speaks_nmea_unless_told_ubx() {
        let protocol = |text: &str| parse(text).unwrap().gps.unwrap().protocol;
        assert_eq!(protocol(GOOD), GpsProtocol::Nmea);
        let with = |p: &str| {
            GOOD.replace(
                "latency_ms = 100",
                &format!("latency_ms = 100\nprotocol = {p}"),
            )
        };
        assert_eq!(protocol(&with("\"nmea\"")), GpsProtocol::Nmea);
        let c = parse(&with("\"ubx\"")).unwrap();
        let g = c.gps.unwrap();
        assert_eq!(g.protocol, GpsProtocol::Ubx);
        assert_eq!((g.port.baud, g.port.latency_s), (9600, 0.1));
    }

    #[test]
    fn links_are_needed_and_sensors_are_not() {
        let no_links = GOOD.split("[[link]]").next().unwrap();
        assert!(parse(no_links)
            .unwrap_err()
            .starts_with("link: at least one"));
        let bare =
            "[boat]\nsystem_id = 1\nstate_dir = \"/s\"\n[[link]]\nurl = \"tcpin://0.0.0.0:5760\"\n";
        let c = parse(bare).unwrap();
        assert_eq!((c.gps, c.echosounder, c.lli), (None, None, None));
        assert_eq!(c.state_dir, Path::new("/s"));
    }

    #[test]
    fn the_lli_takes_the_seeds_capacity_unless_told() {
        let c = parse(GOOD).unwrap();
        let lli = c.lli.unwrap();
        assert_eq!(
            (lli.port.port.as_str(), lli.port.baud),
            ("/dev/ttyAMA0", 115200)
        );
        assert_eq!(lli.bank_capacity_mah, BANK_CAPACITY_MAH);
        let text = GOOD.replace("baud = 115200", "baud = 115200\nbank_capacity_mah = 5000");
        assert_eq!(parse(&text).unwrap().lli.unwrap().bank_capacity_mah, 5000.0);
    }

    #[test]
    fn errors_from_a_file_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("boat.toml");
        std::fs::write(&path, GOOD.replace("baud = 9600", "baud = 1234")).unwrap();
        let err = BoatConfig::read(&path).unwrap_err().to_string();
        assert!(
            err.starts_with(&format!("{}: gps.baud:", path.display())),
            "{err}"
        );
        let c = {
            std::fs::write(&path, GOOD).unwrap();
            BoatConfig::read(&path).unwrap()
        };
        assert_eq!(c.state_dir, dir.path().join("state"));
    }

    #[test]
    fn the_vessel_is_the_seeds_unless_a_file_names_another() {
        assert_eq!(parse(GOOD).unwrap().vessel, VesselModel::aauship());
        let dir = tempfile::tempdir().unwrap();
        let mut heavy = VesselModel::aauship();
        heavy.m[0][0] = 26.0;
        heavy.m[1][1] = 26.0;
        std::fs::write(
            dir.path().join("hull.toml"),
            toml::to_string(&heavy).unwrap(),
        )
        .unwrap();
        let text = GOOD.replace(
            "state_dir = \"state\"",
            "state_dir = \"state\"\nvessel = \"hull.toml\"",
        );
        let path = dir.path().join("boat.toml");
        std::fs::write(&path, &text).unwrap();
        let c = BoatConfig::read(&path).unwrap();
        assert_eq!(c.vessel, heavy);
        assert_eq!(c.state_dir, dir.path().join("state"));
    }

    #[test]
    fn the_template_reads_back_as_the_seed() {
        let t = vessel_template();
        let m: VesselModel = toml::from_str(&t).unwrap();
        assert_eq!(m, VesselModel::aauship());
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("v.toml"), &t).unwrap();
        assert_eq!(
            vessel(&dir.path().join("v.toml")).ok(),
            Some(VesselModel::aauship())
        );
    }

    #[test]
    fn a_bad_vessel_file_is_an_error_of_boat_vessel_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let with = |v: &str| {
            let path = dir.path().join("boat.toml");
            let text = GOOD.replace(
                "state_dir = \"state\"",
                &format!("state_dir = \"state\"\nvessel = {v}"),
            );
            std::fs::write(&path, text).unwrap();
            BoatConfig::read(&path).unwrap_err().to_string()
        };
        let file = dir.path().join("v.toml");
        let prefix = format!("boat.vessel: {}: ", file.display());
        // Missing.
        let err = with("\"v.toml\"");
        assert!(err.contains(&format!("{prefix}cannot read")), "{err}");
        // Not TOML, and an unknown key.
        std::fs::write(&file, "m = [").unwrap();
        let err = with("\"v.toml\"");
        assert!(err.contains(&prefix), "{err}");
        std::fs::write(&file, format!("{}\nmass = 3\n", vessel_template())).unwrap();
        let err = with("\"v.toml\"");
        assert!(
            err.contains(&prefix) && err.contains("unknown field `mass`"),
            "{err}"
        );
        // A value validate() refuses names the model's field.
        let mut m = VesselModel::aauship();
        m.d[0][0] = -2.86;
        std::fs::write(&file, toml::to_string(&m).unwrap()).unwrap();
        let err = with("\"v.toml\"");
        assert!(
            err.contains(&format!(
                "{prefix}field `d[0][0]`: damping must be positive"
            )),
            "{err}"
        );
        let err = with("\"\"");
        assert!(err.contains("boat.vessel: must not be empty"), "{err}");
    }
}
