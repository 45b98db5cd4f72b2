//! The one place the `mission` tool touches a socket: a `fleet-link`
//! endpoint (on a small tokio runtime of its own) whose messages are fed,
//! with real time, to a sans-IO [`MissionClient`].

use std::time::{Duration, Instant};

use fleet_link::dialect::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA,
};
use fleet_link::{url, Addr, AnyMessage, Endpoint, EndpointConfig, LinkId, Transport};

use crate::protocol::{ClientEvent, MissionClient, Timing};

/// This tool's MAVLink identity: a ground station (255) with the mission
/// planner component id (190), as QGC uses.
pub const OWN_ADDRESS: Addr = Addr::new(255, 190);

/// Why talking to a vehicle failed.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("address {0}: use tcp:HOST:PORT, udp:HOST:PORT (listen), udpout:HOST:PORT, or a URL (tcpout://, tcpin://, udpin://, udpout://, serial://DEVICE:BAUD)")]
    BadAddress(String),
    #[error("cannot open {addr}: {source}")]
    Open {
        addr: String,
        #[source]
        source: fleet_link::LinkError,
    },
    #[error("cannot start the network runtime: {0}")]
    Runtime(std::io::Error),
    #[error("no vehicle heard on {addr} within {waited_s} s{why}")]
    NoVehicle {
        addr: String,
        waited_s: f64,
        why: &'static str,
    },
    #[error("the connection closed")]
    Closed,
}

/// The transport a user address names: MAVProxy's `tcp:H:P` connects out,
/// `udp:H:P` listens (as MAVProxy and pymavlink read them); MAVSDK-style
/// URLs are taken as they are.
pub fn transport(addr: &str) -> Result<Transport, LinkError> {
    url::parse(addr).map_err(|_| LinkError::BadAddress(addr.into()))
}

/// A connection to one vehicle.
pub struct Link {
    addr: String,
    endpoint: Endpoint,
    runtime: tokio::runtime::Runtime,
    start: Instant,
    last_heartbeat: Option<Instant>,
    /// The link the vehicle was heard on: answers go there only.
    vehicle_link: Option<LinkId>,
}

impl Link {
    /// Opens the endpoint (its receive tasks run on a runtime thread).
    pub fn open(addr: &str) -> Result<Self, LinkError> {
        let transport = transport(addr)?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .map_err(LinkError::Runtime)?;
        let mut config = EndpointConfig::new(OWN_ADDRESS);
        config.transports.push(transport);
        let endpoint =
            runtime
                .block_on(Endpoint::open(config))
                .map_err(|source| LinkError::Open {
                    addr: addr.into(),
                    source,
                })?;
        Ok(Self {
            addr: addr.into(),
            endpoint,
            runtime,
            start: Instant::now(),
            last_heartbeat: None,
            vehicle_link: None,
        })
    }

    /// Seconds since the link opened: the clock the state machines get.
    pub fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// Sends to the vehicle's link once it is known, else everywhere.
    pub fn send(&mut self, msg: &MavMessage) {
        let msg = AnyMessage::Typed(msg.clone());
        match self.vehicle_link {
            Some(link) => self.endpoint.send_to(link, &msg),
            None => self.endpoint.send_any(&msg),
        }
    }

    /// The next message within `wait`, with its sender and link.
    fn recv(&mut self, wait: Duration) -> Result<Option<(Addr, LinkId, MavMessage)>, LinkError> {
        let endpoint = &mut self.endpoint;
        let got = self
            .runtime
            .block_on(async { tokio::time::timeout(wait, endpoint.recv()).await });
        match got {
            Err(_) => Ok(None),
            Ok(None) => Err(LinkError::Closed),
            // A frame this dialect cannot decode: the stream goes on.
            Ok(Some(inbound)) => Ok(inbound
                .frame
                .decode()
                .ok()
                .map(|m| (inbound.frame.sender(), inbound.link, m))),
        }
    }

    /// Our own ground-station HEARTBEAT once a second (a `udpout` vehicle
    /// learns our address from it; routers learn our ids).
    fn heartbeat(&mut self) {
        if self
            .last_heartbeat
            .is_some_and(|t| t.elapsed() < Duration::from_secs(1))
        {
            return;
        }
        self.last_heartbeat = Some(Instant::now());
        self.endpoint.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }));
    }

    /// Wait for a vehicle's HEARTBEAT (system `want`, or any that is not a
    /// ground station); returns its address.
    pub fn wait_vehicle(&mut self, want: Option<u8>, wait_s: f64) -> Result<Addr, LinkError> {
        let until = self.now() + wait_s;
        loop {
            self.heartbeat();
            let left = until - self.now();
            if left <= 0.0 {
                let why = if self.endpoint.links().is_empty() {
                    " (no connection could be made)"
                } else {
                    ""
                };
                return Err(LinkError::NoVehicle {
                    addr: self.addr.clone(),
                    waited_s: wait_s,
                    why,
                });
            }
            if let Some((from, link, MavMessage::HEARTBEAT(hb))) =
                self.recv(Duration::from_secs_f64(left.min(0.5)))?
            {
                let vehicle = hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
                    && hb.mavtype != MavType::MAV_TYPE_GCS;
                if vehicle && want.is_none_or(|w| w == from.system_id) {
                    self.vehicle_link = Some(link);
                    return Ok(from);
                }
            }
        }
    }

    /// Drive `client` with real time until its operation ends; every event
    /// goes to `on_event`.
    pub fn drive(
        &mut self,
        client: &mut MissionClient,
        mut on_event: impl FnMut(&ClientEvent),
    ) -> Result<(), LinkError> {
        loop {
            let now = self.now();
            while let Some(m) = client.poll_transmit(now) {
                self.send(&m);
            }
            while let Some(ev) = client.poll_event() {
                on_event(&ev);
            }
            if client.is_idle() {
                return Ok(());
            }
            self.heartbeat();
            let wake = client.poll_timeout().unwrap_or(now + 1.0).min(now + 1.0);
            let wait = Duration::from_secs_f64((wake - now).max(0.0));
            if let Some((from, _, m)) = self.recv(wait)? {
                let now = self.now();
                client.handle(now, from, &m);
                // Handle what else has arrived before sending.
                while let Some((from, _, m)) = self.recv(Duration::ZERO)? {
                    client.handle(now, from, &m);
                }
            }
            let now = self.now();
            if client.poll_timeout().is_some_and(|t| t <= now) {
                client.handle_timeout(now);
            }
        }
    }

    /// A client for the vehicle at `target`.
    pub fn client(&self, target: Addr) -> MissionClient {
        MissionClient::new(OWN_ADDRESS, target, Timing::default())
    }
}

/// A one-line progress bar on stderr, redrawn in place on a terminal.
pub struct Progress {
    label: String,
    tty: bool,
    last: Option<(usize, usize)>,
}

impl Progress {
    pub fn new(label: impl Into<String>) -> Self {
        use std::io::IsTerminal;
        Self {
            label: label.into(),
            tty: std::io::stderr().is_terminal(),
            last: None,
        }
    }

    pub fn update(&mut self, done: usize, total: usize) {
        if self.last == Some((done, total)) || !self.tty {
            self.last = Some((done, total));
            return;
        }
        self.last = Some((done, total));
        eprint!("\r{}", bar(&self.label, done, total));
    }

    /// End the line (with the final state).
    pub fn finish(&mut self, note: &str) {
        let (done, total) = self.last.unwrap_or((0, 0));
        if self.tty {
            eprint!("\r");
        }
        eprintln!("{} {note}", bar(&self.label, done, total));
    }
}

/// `label [=========>          ] 45/100`
pub fn bar(label: &str, done: usize, total: usize) -> String {
    const WIDTH: usize = 30;
    let filled = (done.min(total) * WIDTH)
        .checked_div(total)
        .unwrap_or(WIDTH);
    let head = if filled < WIDTH { ">" } else { "" };
    let rest = WIDTH - filled - head.len();
    format!(
        "{label} [{}{head}{}] {done}/{total}",
        "=".repeat(filled),
        " ".repeat(rest)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_map_to_transports() {
        let sa = |s: &str| s.parse().unwrap();
        assert_eq!(
            transport("tcp:127.0.0.1:5760").unwrap(),
            Transport::TcpOut {
                connect: sa("127.0.0.1:5760")
            }
        );
        assert_eq!(
            transport("udp:0.0.0.0:14550").unwrap(),
            Transport::Udp {
                bind: sa("0.0.0.0:14550"),
                destinations: vec![]
            }
        );
        assert_eq!(
            transport("udpout:10.0.0.2:14555").unwrap(),
            Transport::Udp {
                bind: sa("0.0.0.0:0"),
                destinations: vec![sa("10.0.0.2:14555")]
            }
        );
        assert_eq!(
            transport("tcpout://127.0.0.1:5761").unwrap(),
            Transport::TcpOut {
                connect: sa("127.0.0.1:5761")
            }
        );
        for bad in ["127.0.0.1:5760", "tcp:host", "tcp:h:99999", "ftp:h:21"] {
            assert!(
                matches!(transport(bad), Err(LinkError::BadAddress(_))),
                "{bad}"
            );
        }
    }

    #[test]
    fn the_bar_fills_with_progress() {
        assert_eq!(bar("x", 0, 10), format!("x [>{}] 0/10", " ".repeat(29)));
        assert_eq!(
            bar("x", 5, 10),
            format!("x [{}>{}] 5/10", "=".repeat(15), " ".repeat(14))
        );
        assert_eq!(bar("x", 10, 10), format!("x [{}] 10/10", "=".repeat(30)));
        assert_eq!(bar("x", 0, 0), format!("x [{}] 0/0", "=".repeat(30)));
    }
}
