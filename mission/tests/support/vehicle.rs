//! A minimal vehicle for loopback tests and benchmarks: a [`MissionServer`]
//! behind a real MAVLink TCP socket, with a HEARTBEAT once a second. (The
//! boat's own vehicle services live in the autopilot; this is only the
//! mission protocol's wire loop.)

use std::net::TcpListener;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::{self, JoinHandle};
use std::time::Instant;

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA,
};
use mavlink::error::MessageReadError;
use mavlink::{MavConnection, MavHeader, MavlinkVersion};
use mission::protocol::{MissionServer, ServerConfig};

pub struct Vehicle {
    /// `tcp:127.0.0.1:PORT`, for the `mission` tool's link.
    pub addr: String,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<MissionServer>>,
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

impl Vehicle {
    /// Listen on a free loopback port; serve one client.
    #[allow(dead_code)]
    pub fn spawn() -> Self {
        Self::spawn_for(1)
    }

    /// Listen on a free loopback port; serve `clients` clients one after the
    /// other, the plans kept from one to the next.
    pub fn spawn_for(clients: usize) -> Self {
        let port = free_port();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = thread::spawn(move || {
            let mut server = MissionServer::new(ServerConfig::new(1, 1));
            for _ in 0..clients {
                let mut conn = mavlink::connect::<MavMessage>(&format!("tcpin:127.0.0.1:{port}"))
                    .expect("listen");
                conn.set_protocol_version(MavlinkVersion::V2);
                server = serve(conn, server, &flag);
                if flag.load(Ordering::Relaxed) {
                    break;
                }
            }
            server
        });
        Self {
            addr: format!("tcp:127.0.0.1:{port}"),
            stop,
            thread: Some(thread),
        }
    }

    /// Connect the `mission` tool's link, retrying while the listener starts.
    #[allow(dead_code)]
    pub fn connect(&self) -> mission::cli::link::Link {
        let start = Instant::now();
        loop {
            match mission::cli::link::Link::open(&self.addr) {
                Ok(l) => return l,
                Err(e) if start.elapsed().as_secs() >= 5 => panic!("{e}"),
                Err(_) => thread::sleep(std::time::Duration::from_millis(10)),
            }
        }
    }

    /// The server once every client has come and gone.
    #[allow(dead_code)]
    pub fn join(mut self) -> MissionServer {
        self.thread.take().unwrap().join().expect("vehicle thread")
    }

    /// Stop serving; the server with the plans it stores.
    #[allow(dead_code)]
    pub fn stop(mut self) -> MissionServer {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().unwrap().join().expect("vehicle thread")
    }
}

fn serve(
    conn: mavlink::Connection<MavMessage>,
    mut server: MissionServer,
    stop: &AtomicBool,
) -> MissionServer {
    // A tcpin socket has no read timeout: read on a thread of its own, so
    // that heartbeats, timers and `stop` do not wait for the client.
    let conn = Arc::new(conn);
    let (tx, rx) = std::sync::mpsc::channel();
    let reader = conn.clone();
    thread::spawn(move || loop {
        match reader.recv() {
            Ok(m) => {
                if tx.send(m).is_err() {
                    return;
                }
            }
            Err(MessageReadError::Parse(_)) => {}
            Err(MessageReadError::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => return,
        }
    });
    let start = Instant::now();
    let now = || start.elapsed().as_secs_f64();
    let header = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    let mut next_heartbeat = 0.0;
    while !stop.load(Ordering::Relaxed) {
        if now() >= next_heartbeat {
            next_heartbeat = now() + 1.0;
            let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 4,
                mavtype: MavType::MAV_TYPE_SURFACE_BOAT,
                autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                system_status: MavState::MAV_STATE_STANDBY,
                mavlink_version: 3,
            });
            if conn.send(&header, &hb).is_err() {
                break;
            }
        }
        match rx.recv_timeout(std::time::Duration::from_millis(20)) {
            Ok((h, m)) => {
                server.handle(now(), (h.system_id as u8, h.component_id), &m);
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
        }
        let t = now();
        if server.poll_timeout().is_some_and(|at| at <= t) {
            server.handle_timeout(t);
        }
        while server.poll_event().is_some() {}
        while let Some(m) = server.poll_transmit(t) {
            if conn.send(&header, &m).is_err() {
                return server;
            }
        }
    }
    server
}
