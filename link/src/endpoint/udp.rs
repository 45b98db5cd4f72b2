//! The UDP driver: a socket's receive task, reading a batch of datagrams
//! per system call and handing them to the endpoint as they came.

use std::io;
use std::net::SocketAddr;
use std::ops::Range;
use std::time::{Duration, Instant};

use tokio::io::Interest;
use tokio::net::UdpSocket;
use tokio::task::JoinHandle;

use super::{Event, LinkError, TaskContext};
use crate::udp_batch::{self, RecvBatch};

/// Kernel receive buffer asked for each UDP socket (a cap, not an
/// allocation: the kernel charges only the datagrams waiting). A router
/// forwarding 200 000 small datagrams a second fills 1 MiB in a few
/// milliseconds of being scheduled out; 4 MiB (Linux doubles it, as far as
/// `net.core.rmem_max` allows) rides out a busy machine's longer gaps.
const UDP_RECV_BUFFER: usize = 4 << 20;

/// Datagrams read per system call.
pub(super) const UDP_RECV_BATCH: usize = 32;

/// The datagrams of one read, with their senders, in arrival order: their
/// bytes end to end in one buffer.
pub(super) struct Datagrams {
    bytes: Vec<u8>,
    datagrams: std::vec::IntoIter<(SocketAddr, Range<usize>)>,
}

impl Datagrams {
    /// A copy of what `batch` holds (a sender of an address family other
    /// than IPv4 and IPv6, which an IP socket never hears, is left out).
    fn copy(batch: &RecvBatch) -> Self {
        let mut bytes = Vec::with_capacity(batch.iter().map(|(b, _)| b.len()).sum());
        let mut datagrams = Vec::with_capacity(batch.len());
        for (b, addr) in batch.iter() {
            let Some(addr) = addr else { continue };
            let start = bytes.len();
            bytes.extend_from_slice(b);
            datagrams.push((addr, start..bytes.len()));
        }
        Self {
            bytes,
            datagrams: datagrams.into_iter(),
        }
    }

    fn is_empty(&self) -> bool {
        self.datagrams.len() == 0
    }

    /// The next datagram and its sender.
    pub(super) fn next(&mut self) -> Option<(SocketAddr, &[u8])> {
        let (addr, range) = self.datagrams.next()?;
        Some((addr, &self.bytes[range]))
    }
}

/// Binds a socket at `addr` and starts its receive task; the sending
/// handle and the bound address come back.
pub(super) fn open(
    addr: SocketAddr,
    cx: TaskContext,
) -> Result<(std::net::UdpSocket, Option<SocketAddr>, JoinHandle<()>), LinkError> {
    // Sending goes through a non-blocking std handle of the same socket:
    // tokio's `try_send_to` answers WouldBlock until its reactor has seen
    // the socket writable once, which would drop the first frames.
    let bound = std::net::UdpSocket::bind(addr)
        .and_then(|s| s.set_nonblocking(true).map(|()| s))
        .map_err(|source| LinkError::UdpBind { addr, source })?;
    // Room for a burst (a router under load, a fleet's telemetry arriving
    // at once); the system may cap it.
    let _ = socket2::SockRef::from(&bound).set_recv_buffer_size(UDP_RECV_BUFFER);
    let sending = bound
        .try_clone()
        .map_err(|source| LinkError::UdpBind { addr, source })?;
    // Batched reads go through a handle of their own too; the reactor
    // watches the socket's readiness.
    let reading = bound
        .try_clone()
        .map_err(|source| LinkError::UdpBind { addr, source })?;
    let socket =
        UdpSocket::from_std(bound).map_err(|source| LinkError::UdpBind { addr, source })?;
    let local = socket.local_addr().ok();
    let task = tokio::spawn(receive(socket, reading, cx));
    Ok((sending, local, task))
}

/// A wake-up reads what the kernel holds, a batch of datagrams per system
/// call (a router under load then pays one reactor round and a few calls
/// per burst, not a call per datagram). `reading` is a handle of the same
/// socket as `socket`, whose readiness the reactor tracks.
async fn receive(socket: UdpSocket, reading: std::net::UdpSocket, cx: TaskContext) {
    let mut batch = RecvBatch::new(UDP_RECV_BATCH);
    loop {
        let read = match socket.readable().await {
            Ok(()) => socket.try_io(Interest::READABLE, || udp_batch::recv(&reading, &mut batch)),
            Err(e) => Err(e),
        };
        match read {
            Ok(_) => {
                let at = Instant::now();
                let datagrams = Datagrams::copy(&batch);
                if datagrams.is_empty() {
                    continue;
                }
                let event = Event::Datagrams {
                    transport: cx.transport,
                    at,
                    datagrams,
                };
                if !cx.send(event).await {
                    return;
                }
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {}
            // ICMP "port unreachable" from a destination nobody listens
            // on comes back as an error on some systems: not ours to
            // stop for.
            Err(e) => {
                tracing::trace!("link: UDP receive error: {e}");
                if !matches!(
                    e.kind(),
                    io::ErrorKind::ConnectionRefused | io::ErrorKind::ConnectionReset
                ) {
                    tokio::time::sleep(Duration::from_millis(10)).await;
                }
            }
        }
    }
}
