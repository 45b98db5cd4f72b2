//! The UDP driver: a socket's receive task, and its sends a batch per
//! system call.

use std::io;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

use tokio::io::Interest;
use tokio::net::UdpSocket;
use tokio::task::JoinHandle;

use super::{Event, LinkError, TaskContext, UdpPeers};
use crate::dialect::MavlinkVersion;
use crate::frame::RawFrame;
use crate::stats::LinkStats;
use crate::udp_batch;

/// Kernel receive buffer asked for each UDP socket (a cap, not an
/// allocation: the kernel charges only the datagrams waiting). A router
/// forwarding 200 000 small datagrams a second fills 1 MiB in a few
/// milliseconds of being scheduled out; 4 MiB (Linux doubles it, as far as
/// `net.core.rmem_max` allows) rides out a busy machine's longer gaps.
const UDP_RECV_BUFFER: usize = 4 << 20;

/// Datagrams read per system call.
pub(super) const UDP_RECV_BATCH: usize = 32;

/// A UDP transport: the socket's sending handle, its peers, and the
/// datagrams waiting to go out in one batch.
pub(super) struct UdpTransport {
    pub(super) index: usize,
    pub(super) socket: std::net::UdpSocket,
    pub(super) peers: UdpPeers,
    pub(super) outbox: Vec<(SocketAddr, RawFrame)>,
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

/// Sends what waits in a UDP transport's outbox, a batch per system call,
/// counting each datagram as the single sends would.
pub(super) fn flush_outbox(
    socket: &std::net::UdpSocket,
    outbox: &mut Vec<(SocketAddr, RawFrame)>,
    stats: &LinkStats,
) {
    if outbox.is_empty() {
        return;
    }
    let (mut frames, mut bytes) = (0, 0);
    udp_batch::send(socket, outbox, |_, result| match result {
        Ok(n) => {
            frames += 1;
            bytes += n;
        }
        Err(e) if e.kind() == io::ErrorKind::WouldBlock => stats.send_dropped(),
        Err(_) => stats.send_error(),
    });
    stats.frames_out(frames, bytes);
    outbox.clear();
}

/// One datagram is one unit: a frame never spans two datagrams. A wake-up
/// reads what the kernel holds, a batch of datagrams per system call (a
/// router under load then pays one reactor round and a few calls per
/// burst, not a call per datagram). `reading` is a handle of the same
/// socket as `socket`, whose readiness the reactor tracks.
async fn receive(socket: UdpSocket, reading: std::net::UdpSocket, cx: TaskContext) {
    let mut batch = udp_batch::RecvBatch::new(UDP_RECV_BATCH);
    let mut decoder = cx.decoder();
    loop {
        let read = match socket.readable().await {
            Ok(()) => socket.try_io(Interest::READABLE, || udp_batch::recv(&reading, &mut batch)),
            Err(e) => Err(e),
        };
        match read {
            Ok(_) => {
                let at = Instant::now();
                let mut frames = Vec::with_capacity(batch.len());
                let (mut bytes_in, mut v1_in) = (0, 0);
                let skipped_before = decoder.skipped_bytes();
                for (bytes, addr) in batch.iter() {
                    bytes_in += bytes.len();
                    let Some(addr) = addr else { continue };
                    decoder.push(bytes);
                    decoder.finish();
                    while let Some(result) = decoder.next_frame() {
                        match result {
                            Ok(frame) => {
                                v1_in += u64::from(frame.version() == MavlinkVersion::V1);
                                frames.push((addr, frame));
                            }
                            Err(rejected) => {
                                cx.stats.rejected(rejected.reason);
                                tracing::debug!(?rejected, %addr, "link: frame rejected");
                            }
                        }
                    }
                }
                cx.stats.bytes_in(bytes_in);
                cx.stats.frames_in(frames.len() as u64, v1_in);
                cx.stats.noise(decoder.skipped_bytes() - skipped_before);
                if !frames.is_empty() {
                    let event = Event::UdpFrames {
                        transport: cx.transport,
                        at,
                        frames,
                    };
                    if !cx.send(event).await {
                        return;
                    }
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
