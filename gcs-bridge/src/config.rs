//! What the bridge is told: endpoints on the command line or in a TOML file
//! (`--config`), options from either (the command line wins).
//!
//! ```toml
//! endpoints = ["udpin://0.0.0.0:14550", "tcpout://127.0.0.1:5760"]
//! tlog = "bridge.tlog"     # every frame received: bridge-0001.tlog, ...
//! tlog_max_mb = 512        # the tlog stops growing at this size
//! stats_every = 10         # s between counter lines; 0: only at exit
//! forget_after = 60        # s after which a silent system is not routed to
//! max_udp_peers = 32       # senders kept per udpin endpoint
//! signing_key_file = "fleet.key"   # check signatures (see below)
//! trusted = ["tcpout://127.0.0.1:5760"]
//! coordinator = 250        # run the swarm coordinator as this system id
//! coordinator_state = "coordinator-state"  # its parameters and plans
//! ```
//!
//! Signing: with `signing_key_file` (one line: the passphrase, hashed with
//! SHA-256 as MAVProxy and QGroundControl do, or the key itself as 64
//! hexadecimal digits) the bridge takes only frames signed with that key
//! on every endpoint not listed in `trusted`, and forwards SETUP_SIGNING
//! only from a trusted one. It never signs or re-signs: frames go out
//! byte for byte, signatures intact.

use std::path::{Path, PathBuf};

use fleet_link::{url, SecretKey, Transport};
use serde::Deserialize;

/// The command line.
#[derive(Debug, Clone, clap::Parser)]
#[command(
    name = "gcs-bridge",
    version,
    about = "MAVLink router between boats and ground stations (UDP, TCP, serial)",
    after_help = "ENDPOINTs are written as MAVSDK writes them: udpin://HOST:PORT (listen, \
                  answer each sender), udpout://HOST:PORT, tcpin://HOST:PORT, \
                  tcpout://HOST:PORT (reconnects), serial://DEVICE:BAUD."
)]
pub struct Args {
    /// A TOML file with `endpoints = [...]` and the options below.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write every frame received, as received, into a `.tlog`: `NAME.tlog`
    /// gives `NAME-0001.tlog`, `NAME-0002.tlog`, ... (a new file per start).
    #[arg(long)]
    pub tlog: Option<PathBuf>,
    /// The tlog stops growing at this size (MB) [default: 512].
    #[arg(long)]
    pub tlog_max_mb: Option<u64>,
    /// Seconds between per-endpoint counter lines (0: only at exit) [default: 10].
    #[arg(long)]
    pub stats_every: Option<f64>,
    /// Seconds after which a system not heard is no longer routed to [default: 60].
    #[arg(long)]
    pub forget_after: Option<f64>,
    /// Senders kept per UDP endpoint; more are refused while these speak [default: 32].
    #[arg(long)]
    pub max_udp_peers: Option<usize>,
    /// A file holding the signing passphrase (or the key as 64 hex
    /// digits): frames on endpoints not `--trusted` must be signed with it.
    #[arg(long)]
    pub signing_key_file: Option<PathBuf>,
    /// An endpoint (written as among the ENDPOINTs) that takes unsigned
    /// frames while signing is on; repeatable.
    #[arg(long = "trusted", value_name = "ENDPOINT")]
    pub trusted: Vec<String>,
    /// Run the swarm coordinator inside the bridge as MAVLink system SYSID
    /// (1-254): the fleet's virtual leader, a vehicle of its own.
    #[arg(long, value_name = "SYSID")]
    pub coordinator: Option<u8>,
    /// Where the coordinator keeps its parameters and plans across restarts
    /// [default: ./coordinator-state].
    #[arg(long, value_name = "DIR")]
    pub coordinator_state: Option<PathBuf>,
    /// The endpoints to route between (added to the config file's).
    pub endpoints: Vec<String>,
}

/// The config file, field for field as in the module docs.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default)]
    endpoints: Vec<String>,
    tlog: Option<PathBuf>,
    tlog_max_mb: Option<u64>,
    stats_every: Option<f64>,
    forget_after: Option<f64>,
    max_udp_peers: Option<usize>,
    signing_key_file: Option<PathBuf>,
    #[serde(default)]
    trusted: Vec<String>,
    coordinator: Option<u8>,
    coordinator_state: Option<PathBuf>,
}

/// Everything the bridge runs with.
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeConfig {
    pub endpoints: Vec<Transport>,
    /// The tlog file of this start (numbered from the name given).
    pub tlog: Option<PathBuf>,
    pub tlog_max_bytes: u64,
    pub stats_every_s: f64,
    pub forget_after_s: f64,
    pub max_udp_peers: usize,
    /// The signing key, when frames are to be checked.
    pub signing_key: Option<SecretKey>,
    /// Indices into `endpoints` of the trusted ones.
    pub trusted: Vec<usize>,
    /// The swarm coordinator's system id, when it runs.
    pub coordinator: Option<u8>,
    /// Its state directory (parameters, accepted plans).
    pub coordinator_state: PathBuf,
}

/// Why the configuration was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("endpoint {0}")]
    Endpoint(#[from] url::UrlError),
    #[error("no endpoints: give at least two, e.g. udpin://0.0.0.0:14550 tcpout://127.0.0.1:5760")]
    NoEndpoints,
    #[error("trusted endpoint {0} is not one of the endpoints")]
    NotAnEndpoint(String),
    #[error("signing key file {path}: {message}")]
    SigningKey { path: PathBuf, message: String },
    #[error("{field} must be {want}, got {got}")]
    Value {
        field: &'static str,
        want: &'static str,
        got: String,
    },
}

impl BridgeConfig {
    /// Merges the command line with its config file (if any).
    pub fn from_args(args: &Args) -> Result<Self, ConfigError> {
        let file = match &args.config {
            Some(path) => read_file(path)?,
            None => File::default(),
        };
        let urls = file.endpoints.iter().chain(&args.endpoints);
        let endpoints = urls.map(|u| url::parse(u)).collect::<Result<Vec<_>, _>>()?;
        if endpoints.is_empty() {
            return Err(ConfigError::NoEndpoints);
        }
        let stats_every_s = args.stats_every.or(file.stats_every).unwrap_or(10.0);
        if !(stats_every_s.is_finite() && stats_every_s >= 0.0) {
            return Err(ConfigError::Value {
                field: "stats_every",
                want: "a number of seconds >= 0",
                got: stats_every_s.to_string(),
            });
        }
        let forget_after_s = args.forget_after.or(file.forget_after).unwrap_or(60.0);
        if !(forget_after_s.is_finite() && forget_after_s > 0.0) {
            return Err(ConfigError::Value {
                field: "forget_after",
                want: "a number of seconds > 0",
                got: forget_after_s.to_string(),
            });
        }
        let max_udp_peers = args.max_udp_peers.or(file.max_udp_peers).unwrap_or(32);
        if max_udp_peers == 0 {
            return Err(ConfigError::Value {
                field: "max_udp_peers",
                want: "at least 1",
                got: "0".into(),
            });
        }
        let tlog_max_mb = args.tlog_max_mb.or(file.tlog_max_mb).unwrap_or(512);
        if tlog_max_mb == 0 {
            return Err(ConfigError::Value {
                field: "tlog_max_mb",
                want: "at least 1",
                got: "0".into(),
            });
        }
        let coordinator = args.coordinator.or(file.coordinator);
        if let Some(id) = coordinator {
            if !(1..=254).contains(&id) {
                return Err(ConfigError::Value {
                    field: "coordinator",
                    want: "a system id 1-254",
                    got: id.to_string(),
                });
            }
        }
        let tlog = args.tlog.clone().or(file.tlog).map(|p| {
            let stem = p
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "bridge".into());
            let dir = match p.parent() {
                Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
                _ => PathBuf::from("."),
            };
            fleet_link::tlog::next_path(&dir, &stem)
        });
        let mut trusted = Vec::new();
        for t in file.trusted.iter().chain(&args.trusted) {
            let parsed = url::parse(t)?;
            let i = endpoints
                .iter()
                .position(|e| *e == parsed)
                .ok_or_else(|| ConfigError::NotAnEndpoint(t.clone()))?;
            trusted.push(i);
        }
        let signing_key = match args.signing_key_file.clone().or(file.signing_key_file) {
            Some(path) => Some(read_key(&path)?),
            None => None,
        };
        Ok(Self {
            endpoints,
            signing_key,
            trusted,
            tlog,
            tlog_max_bytes: tlog_max_mb << 20,
            stats_every_s,
            forget_after_s,
            max_udp_peers,
            coordinator,
            coordinator_state: args
                .coordinator_state
                .clone()
                .or(file.coordinator_state)
                .unwrap_or_else(|| PathBuf::from("coordinator-state")),
        })
    }
}

/// A key file: 64 hexadecimal digits are the key, anything else on its
/// first line is a passphrase.
fn read_key(path: &Path) -> Result<SecretKey, ConfigError> {
    let err = |message: String| ConfigError::SigningKey {
        path: path.into(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    let line = text.lines().next().unwrap_or("").trim();
    if line.is_empty() {
        return Err(err(
            "the first line is empty: write the passphrase there".into()
        ));
    }
    let key = match SecretKey::from_hex(line) {
        Ok(k) => k,
        Err(_) => SecretKey::from_passphrase(line),
    };
    if key.is_zero() {
        return Err(err(
            "the all-zero key means no signing: leave the option out".into(),
        ));
    }
    Ok(key)
}

fn read_file(path: &Path) -> Result<File, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.into(),
        source,
    })?;
    toml::from_str(&text).map_err(|e| ConfigError::Parse {
        path: path.into(),
        message: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    fn args(v: &[&str]) -> Args {
        Args::try_parse_from(std::iter::once("gcs-bridge").chain(v.iter().copied())).unwrap()
    }

    #[test]
    fn endpoints_and_defaults_from_the_command_line() {
        let c = BridgeConfig::from_args(&args(&[
            "udpin://127.0.0.1:14550",
            "tcpout://127.0.0.1:5760",
        ]))
        .unwrap();
        assert_eq!(c.endpoints.len(), 2);
        assert_eq!(c.stats_every_s, 10.0);
        assert_eq!(c.forget_after_s, 60.0);
        assert_eq!(c.max_udp_peers, 32);
        assert_eq!(c.tlog, None);
    }

    #[test]
    fn the_file_gives_endpoints_and_options_and_the_command_line_wins() {
        let dir = std::env::temp_dir().join(format!("bridge-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("b.toml");
        std::fs::write(
            &path,
            "endpoints = [\"udpin://127.0.0.1:14550\"]\nstats_every = 2\nmax_udp_peers = 4\ntlog = \"x.tlog\"\n",
        )
        .unwrap();
        let p = path.to_str().unwrap();
        let c = BridgeConfig::from_args(&args(&[
            "--config",
            p,
            "--stats-every",
            "5",
            "tcpin://127.0.0.1:5760",
        ]))
        .unwrap();
        assert_eq!(c.endpoints.len(), 2);
        assert_eq!(c.stats_every_s, 5.0);
        assert_eq!(c.max_udp_peers, 4);
        assert_eq!(c.tlog, Some(PathBuf::from("./x-0001.tlog")));

        std::fs::write(&path, "endpoint = [\"udpin://127.0.0.1:1\"]\n").unwrap();
        let e = BridgeConfig::from_args(&args(&["--config", p]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("endpoint") && e.contains("unknown field"), "{e}");
        std::fs::write(&path, "stats_every = \"often\"\n").unwrap();
        let e = BridgeConfig::from_args(&args(&["--config", p]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("stats_every"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_signing_key_file_and_trusted_endpoints() {
        let dir = std::env::temp_dir().join(format!("bridge-signing-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let key = dir.join("fleet.key");
        std::fs::write(&key, "harbour_survey\n").unwrap();
        let k = key.to_str().unwrap();
        let c = BridgeConfig::from_args(&args(&[
            "--signing-key-file",
            k,
            "--trusted",
            "tcpout://127.0.0.1:5760",
            "udpin://127.0.0.1:14550",
            "tcpout://127.0.0.1:5760",
        ]))
        .unwrap();
        assert_eq!(
            c.signing_key,
            Some(SecretKey::from_passphrase("harbour_survey"))
        );
        assert_eq!(c.trusted, vec![1]);
        let hex = SecretKey::from_passphrase("x").to_hex();
        std::fs::write(&key, &hex).unwrap();
        let c = BridgeConfig::from_args(&args(&["--signing-key-file", k, "udpin://127.0.0.1:1"]))
            .unwrap();
        assert_eq!(
            c.signing_key.unwrap().to_hex(),
            hex,
            "64 hex digits are the key"
        );
        let e = BridgeConfig::from_args(&args(&[
            "--trusted",
            "tcpout://127.0.0.1:9",
            "udpin://127.0.0.1:1",
        ]))
        .unwrap_err()
        .to_string();
        assert!(e.contains("not one of the endpoints"), "{e}");
        std::fs::write(&key, "\n").unwrap();
        let e = BridgeConfig::from_args(&args(&["--signing-key-file", k, "udpin://127.0.0.1:1"]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("empty"), "{e}");
        std::fs::write(&key, "0".repeat(64)).unwrap();
        let e = BridgeConfig::from_args(&args(&["--signing-key-file", k, "udpin://127.0.0.1:1"]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("all-zero"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_values_are_named() {
        let e = BridgeConfig::from_args(&args(&[])).unwrap_err();
        assert!(matches!(e, ConfigError::NoEndpoints));
        let e = BridgeConfig::from_args(&args(&["udpin://127.0.0.1:1", "--forget-after", "0"]))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("forget_after must be"), "{e}");
        let e = BridgeConfig::from_args(&args(&["udpin://127.0.0.1:1", "--coordinator", "0"]))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("coordinator must be"), "{e}");
        let c = BridgeConfig::from_args(&args(&["udpin://127.0.0.1:1", "--coordinator", "250"]))
            .unwrap();
        assert_eq!(c.coordinator, Some(250));
        let e = BridgeConfig::from_args(&args(&["httpx://a:1"]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("httpx://a:1"), "{e}");
        let e = BridgeConfig::from_args(&args(&[
            "--config",
            "/nonexistent/b.toml",
            "udpin://127.0.0.1:1",
        ]))
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("cannot read /nonexistent/b.toml"), "{e}");
    }
}
