//! The TCP drivers: a server whose every client is a link, and a client
//! that reconnects while its server is away.

use std::net::SocketAddr;
use std::time::Duration;

use tokio::net::{TcpListener, TcpStream};
use tokio::task::{JoinHandle, JoinSet};

use super::stream;
use super::{LinkError, PeerAddr, TaskContext};

/// Kernel send buffer of a TCP link (Linux doubles it). The default grows
/// to megabytes, behind which a slow client would see our HEARTBEATs only
/// after minutes; with a small one the backlog waits in our own queue,
/// where HEARTBEATs overtake and the rest is dropped when it is full.
const TCP_SEND_BUFFER: usize = 32 * 1024;

fn tune(stream: &TcpStream) {
    let _ = stream.set_nodelay(true);
    let _ = socket2::SockRef::from(stream).set_send_buffer_size(TCP_SEND_BUFFER);
}

/// Listens at `addr` and serves every client; the bound address comes back.
pub(super) async fn listen(
    addr: SocketAddr,
    cx: TaskContext,
) -> Result<(Option<SocketAddr>, JoinHandle<()>), LinkError> {
    let listener = TcpListener::bind(addr)
        .await
        .map_err(|source| LinkError::TcpListen { addr, source })?;
    let local = listener.local_addr().ok();
    Ok((local, tokio::spawn(accept(listener, cx))))
}

async fn accept(listener: TcpListener, cx: TaskContext) {
    // Client tasks live in this set, so aborting this task ends them all.
    let mut clients = JoinSet::new();
    loop {
        tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((conn, addr)) => {
                    tune(&conn);
                    let cx = cx.clone();
                    clients.spawn(async move {
                        let (rd, wr) = conn.into_split();
                        stream::serve(rd, wr, PeerAddr::Tcp(addr), &cx).await
                    });
                }
                Err(e) => {
                    // Out of file descriptors, mostly: wait and go on.
                    tracing::warn!("link: TCP accept failed: {e}");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            },
            Some(served) = clients.join_next(), if !clients.is_empty() => {
                if matches!(served, Ok(false)) {
                    return; // the endpoint is gone
                }
            }
        }
    }
}

/// Connects to a TCP server and keeps reconnecting, every second, while it
/// is away.
pub(super) fn connect(addr: SocketAddr, cx: TaskContext) -> JoinHandle<()> {
    tokio::spawn(keep_connected(addr, cx))
}

async fn keep_connected(addr: SocketAddr, cx: TaskContext) {
    let mut warned = false;
    loop {
        match TcpStream::connect(addr).await {
            Ok(conn) => {
                warned = false;
                tune(&conn);
                let (rd, wr) = conn.into_split();
                if !stream::serve(rd, wr, PeerAddr::Tcp(addr), &cx).await {
                    return;
                }
            }
            Err(e) => {
                if !warned {
                    tracing::warn!(%addr, "link: cannot connect: {e}; retrying every second");
                    warned = true;
                }
            }
        }
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
}
