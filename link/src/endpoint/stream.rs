//! A stream link's driver, for TCP connections and serial ports alike: a
//! reader handing the endpoint what each read brings, and a writer
//! emptying the link's queue.

use std::future::poll_fn;
use std::task::Poll;
use std::time::Instant;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::sync::oneshot;

use super::state::{lock, SharedQueue};
use super::{Event, PeerAddr, TaskContext};
use crate::frame::MAX_FRAME_LEN;
use crate::LinkId;

/// Bytes a stream link's writer takes from its queue for one write at
/// most (a frame more): a HEARTBEAT queued meanwhile waits behind no more
/// than this, as behind a buffered writer's buffer.
const WRITE_BATCH: usize = 8 * 1024;

/// Bytes read at most per read.
const READ_BUFFER: usize = 4096;

/// Announces a stream link connected at `addr`, serves it until either
/// side ends, then reports it closed. False when the endpoint is gone.
pub(super) async fn serve<R, W>(rd: R, wr: W, addr: PeerAddr, cx: &TaskContext) -> bool
where
    R: AsyncRead + Unpin,
    W: AsyncWrite + Unpin,
{
    let (reply, opened) = oneshot::channel();
    let event = Event::StreamOpened {
        transport: cx.transport,
        addr,
        reply,
    };
    if !cx.send(event).await {
        return false;
    }
    let Ok((link, queue)) = opened.await else {
        return false;
    };
    tokio::select! {
        _ = read(rd, link, cx) => {}
        _ = write(wr, &queue) => {}
    }
    let closed = Event::StreamClosed {
        link,
        at: Instant::now(),
    };
    cx.send(closed).await
}

async fn read<R: AsyncRead + Unpin>(mut rd: R, link: LinkId, cx: &TaskContext) {
    let mut buf = vec![0u8; READ_BUFFER];
    loop {
        let n = match rd.read(&mut buf).await {
            Ok(0) | Err(_) => return,
            Ok(n) => n,
        };
        let event = Event::StreamBytes {
            link,
            at: Instant::now(),
            bytes: buf[..n].to_vec(),
        };
        if !cx.send(event).await {
            return;
        }
    }
}

/// Writes queued frames, HEARTBEATs first, whatever is queued (up to
/// [`WRITE_BATCH`] bytes) in one write.
async fn write<W: AsyncWrite + Unpin>(mut wr: W, queue: &SharedQueue) {
    let mut batch = Vec::with_capacity(WRITE_BATCH + MAX_FRAME_LEN);
    loop {
        batch.clear();
        poll_fn(|cx| {
            let mut q = lock(queue);
            let Poll::Ready(first) = q.poll_pop(cx) else {
                return Poll::Pending;
            };
            batch.extend_from_slice(first.bytes());
            while batch.len() < WRITE_BATCH {
                let Some(f) = q.pop() else { break };
                batch.extend_from_slice(f.bytes());
            }
            Poll::Ready(())
        })
        .await;
        if wr.write_all(&batch).await.is_err() || wr.flush().await.is_err() {
            return;
        }
    }
}
