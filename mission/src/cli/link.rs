//! The one place the `mission` tool touches a socket: a blocking MAVLink
//! connection whose messages are fed, with real time, to a sans-IO
//! [`MissionClient`].

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::thread;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA,
};
use mavlink::error::MessageReadError;
use mavlink::{MavConnection, MavHeader, MavlinkVersion};

use crate::protocol::server::Address;
use crate::protocol::{ClientEvent, MissionClient, Timing};

/// This tool's MAVLink identity: a ground station (255) with the mission
/// planner component id (190), as QGC uses.
pub const OWN_ADDRESS: Address = (255, 190);

/// Why talking to a vehicle failed.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("address {0:?}: use tcp:HOST:PORT, udp:HOST:PORT (listen), udpout:HOST:PORT or a mavlink connection string (tcpout:, tcpin:, udpin:, udpout:)")]
    BadAddress(String),
    #[error("cannot connect to {addr}: {source}")]
    Connect {
        addr: String,
        #[source]
        source: std::io::Error,
    },
    #[error("no vehicle heard on {addr} within {waited_s} s")]
    NoVehicle { addr: String, waited_s: f64 },
    #[error("the connection closed")]
    Closed,
    #[error("sending failed: {0}")]
    Send(String),
}

/// Map a user address to a mavlink connection string: `tcp:H:P` connects
/// out, `udp:H:P` listens (as MAVProxy and pymavlink read it), `udpout:H:P`
/// sends to a vehicle that listens.
pub fn connection_string(addr: &str) -> Result<String, LinkError> {
    let (scheme, rest) = addr
        .split_once(':')
        .ok_or_else(|| LinkError::BadAddress(addr.into()))?;
    let valid_rest = rest
        .rsplit_once(':')
        .is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok());
    if !valid_rest {
        return Err(LinkError::BadAddress(addr.into()));
    }
    let scheme = match scheme {
        "tcp" | "tcpout" => "tcpout",
        "tcpin" => "tcpin",
        "udp" | "udpin" => "udpin",
        "udpout" => "udpout",
        _ => return Err(LinkError::BadAddress(addr.into())),
    };
    Ok(format!("{scheme}:{rest}"))
}

type Conn = Arc<dyn MavConnection<MavMessage> + Send + Sync>;

/// A connection to one vehicle.
pub struct Link {
    addr: String,
    conn: Conn,
    rx: Receiver<(MavHeader, MavMessage)>,
    start: Instant,
    last_heartbeat: Option<Instant>,
    /// Tells the receive thread to let go of the connection (so that a TCP
    /// socket closes when the link is dropped).
    closed: Arc<AtomicBool>,
}

impl Drop for Link {
    fn drop(&mut self) {
        self.closed.store(true, Ordering::Relaxed);
    }
}

impl Link {
    /// Connect (the receive loop runs on its own thread).
    pub fn open(addr: &str) -> Result<Self, LinkError> {
        let cs = connection_string(addr)?;
        let mut conn =
            mavlink::connect::<MavMessage>(&cs).map_err(|source| LinkError::Connect {
                addr: addr.into(),
                source,
            })?;
        conn.set_protocol_version(MavlinkVersion::V2);
        let conn: Conn = Arc::new(conn);
        let (tx, rx) = mpsc::channel();
        let reader = conn.clone();
        let closed = Arc::new(AtomicBool::new(false));
        let stop = closed.clone();
        thread::spawn(move || loop {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            match reader.recv() {
                Ok(m) => {
                    if tx.send(m).is_err() {
                        return;
                    }
                }
                Err(MessageReadError::Io(e))
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock
                            | std::io::ErrorKind::TimedOut
                            | std::io::ErrorKind::Interrupted
                    ) => {}
                // A message this dialect cannot decode: the stream goes on.
                Err(MessageReadError::Parse(_)) => {}
                Err(_) => return, // closed: the sender drops and the link reports it
            }
        });
        Ok(Self {
            addr: addr.into(),
            conn,
            rx,
            start: Instant::now(),
            last_heartbeat: None,
            closed,
        })
    }

    /// Seconds since the link opened: the clock the state machines get.
    pub fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    pub fn send(&self, msg: &MavMessage) -> Result<(), LinkError> {
        let header = MavHeader {
            system_id: OWN_ADDRESS.0 as _,
            component_id: OWN_ADDRESS.1,
            sequence: 0,
        };
        self.conn
            .send(&header, msg)
            .map(|_| ())
            .map_err(|e| LinkError::Send(e.to_string()))
    }

    /// Our own ground-station HEARTBEAT once a second (a `udpout` vehicle
    /// learns our address from it; routers learn our ids).
    fn heartbeat(&mut self) -> Result<(), LinkError> {
        if self
            .last_heartbeat
            .is_some_and(|t| t.elapsed() < Duration::from_secs(1))
        {
            return Ok(());
        }
        self.last_heartbeat = Some(Instant::now());
        self.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }))
    }

    /// Wait for a vehicle's HEARTBEAT (system `want`, or any that is not a
    /// ground station); returns its address.
    pub fn wait_vehicle(&mut self, want: Option<u8>, wait_s: f64) -> Result<Address, LinkError> {
        let until = self.now() + wait_s;
        loop {
            self.heartbeat()?;
            let left = until - self.now();
            if left <= 0.0 {
                return Err(LinkError::NoVehicle {
                    addr: self.addr.clone(),
                    waited_s: wait_s,
                });
            }
            match self.rx.recv_timeout(Duration::from_secs_f64(left.min(0.5))) {
                Ok((h, MavMessage::HEARTBEAT(hb))) => {
                    let sys = h.system_id as u8;
                    let vehicle = hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
                        && hb.mavtype != MavType::MAV_TYPE_GCS;
                    if vehicle && want.is_none_or(|w| w == sys) {
                        return Ok((sys, h.component_id));
                    }
                }
                Ok(_) | Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return Err(LinkError::Closed),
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
                self.send(&m)?;
            }
            while let Some(ev) = client.poll_event() {
                on_event(&ev);
            }
            if client.is_idle() {
                return Ok(());
            }
            self.heartbeat()?;
            let wake = client.poll_timeout().unwrap_or(now + 1.0).min(now + 1.0);
            let wait = Duration::from_secs_f64((wake - now).max(0.0));
            match self.rx.recv_timeout(wait) {
                Ok((h, m)) => {
                    let now = self.now();
                    client.handle(now, (h.system_id as u8, h.component_id), &m);
                    // Drain what else has arrived before sending.
                    while let Ok((h, m)) = self.rx.try_recv() {
                        client.handle(now, (h.system_id as u8, h.component_id), &m);
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return Err(LinkError::Closed),
            }
            let now = self.now();
            if client.poll_timeout().is_some_and(|t| t <= now) {
                client.handle_timeout(now);
            }
        }
    }

    /// A client for the vehicle at `target`.
    pub fn client(&self, target: Address) -> MissionClient {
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
    fn addresses_map_to_connection_strings() {
        assert_eq!(
            connection_string("tcp:127.0.0.1:5760").unwrap(),
            "tcpout:127.0.0.1:5760"
        );
        assert_eq!(
            connection_string("udp:0.0.0.0:14550").unwrap(),
            "udpin:0.0.0.0:14550"
        );
        assert_eq!(
            connection_string("udpout:10.0.0.2:14555").unwrap(),
            "udpout:10.0.0.2:14555"
        );
        assert_eq!(
            connection_string("tcpin:0.0.0.0:5760").unwrap(),
            "tcpin:0.0.0.0:5760"
        );
        for bad in [
            "127.0.0.1:5760",
            "serial:/dev/ttyUSB0:57600",
            "tcp:host",
            "tcp::1",
            "tcp:h:99999",
        ] {
            assert!(
                matches!(connection_string(bad), Err(LinkError::BadAddress(_))),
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
