//! A minimal vehicle for loopback tests and benchmarks: a [`MissionServer`]
//! behind a real MAVLink TCP socket, with a HEARTBEAT once a second. (The
//! boat's own vehicle services live in the autopilot; this is only the
//! mission protocol's wire loop.)

use std::net::TcpListener;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use fleet_link::dialect::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA,
};
use fleet_link::{Addr, Endpoint, EndpointConfig, LinkEvent, Origin, Transport};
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
        let (ready_tx, ready) = std::sync::mpsc::channel();
        let thread = thread::spawn(move || {
            let runtime = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .expect("runtime");
            runtime.block_on(async move {
                let mut config = EndpointConfig::new(Addr::new(1, 1));
                config.transports.push(Transport::TcpIn {
                    listen: format!("127.0.0.1:{port}").parse().unwrap(),
                });
                let endpoint = Endpoint::open(config).await.expect("listen");
                ready_tx.send(()).unwrap();
                serve(
                    endpoint,
                    MissionServer::new(ServerConfig::new(1, 1)),
                    clients,
                    &flag,
                )
                .await
            })
        });
        ready.recv().expect("the vehicle listens");
        Self {
            addr: format!("tcp:127.0.0.1:{port}"),
            stop,
            thread: Some(thread),
        }
    }

    /// Connect the `mission` tool's link.
    #[allow(dead_code)]
    pub fn connect(&self) -> mission::cli::link::Link {
        mission::cli::link::Link::open(&self.addr).expect("open the link")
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

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 4,
        mavtype: MavType::MAV_TYPE_SURFACE_BOAT,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    })
}

/// Serves until `clients` connections have come and gone, or `stop`.
async fn serve(
    mut endpoint: Endpoint,
    mut server: MissionServer,
    clients: usize,
    stop: &AtomicBool,
) -> MissionServer {
    let start = Instant::now();
    let now = || start.elapsed().as_secs_f64();
    let mut next_heartbeat = 0.0;
    let mut gone = 0;
    while !stop.load(Ordering::Relaxed) && gone < clients {
        if now() >= next_heartbeat {
            next_heartbeat = now() + 1.0;
            endpoint.send(&heartbeat());
        }
        let wait = Duration::from_millis(20);
        match tokio::time::timeout(wait, endpoint.event()).await {
            Ok(Some(LinkEvent::Frame(inbound))) => {
                if let Ok(m) = inbound.frame.decode() {
                    let from = Origin::new(inbound.frame.sender(), inbound.link);
                    server.handle(now(), from, &m);
                }
            }
            Ok(Some(LinkEvent::Up { .. })) => next_heartbeat = 0.0,
            Ok(Some(LinkEvent::Down { .. })) => gone += 1,
            Ok(None) => break,
            Err(_) => {}
        }
        let t = now();
        if server.poll_timeout().is_some_and(|at| at <= t) {
            server.handle_timeout(t);
        }
        while server.poll_event().is_some() {}
        while let Some(out) = server.poll_transmit(t) {
            match out.to {
                Some(to) => endpoint.send_to(to.link, &out.msg),
                None => endpoint.send_any(&out.msg),
            }
        }
    }
    server
}
