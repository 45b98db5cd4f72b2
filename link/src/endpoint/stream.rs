//! A stream link's reading and writing, for TCP connections and serial
//! ports alike.

use std::future::poll_fn;
use std::sync::atomic::Ordering;
use std::task::Poll;
use std::time::Instant;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};

use super::state::{lock, SharedQueue, StreamQueue};
use super::{Event, PeerAddr, Source, TaskContext};
use crate::dialect::MavlinkVersion;
use crate::frame::{FrameDecoder, MAX_FRAME_LEN};
use crate::LinkId;

/// Bytes a stream link's writer takes from its queue for one write at
/// most (a frame more): a HEARTBEAT queued meanwhile waits behind no more
/// than this, as behind a buffered writer's buffer.
const WRITE_BATCH: usize = 8 * 1024;

/// Announces a new stream link; its id and queue come back.
pub(super) async fn open_stream(cx: &TaskContext, addr: PeerAddr) -> Option<(LinkId, SharedQueue)> {
    let id = cx.next_link.fetch_add(1, Ordering::Relaxed);
    let queue = StreamQueue::shared(cx.queue);
    let opened = Event::StreamOpened {
        id,
        transport: cx.transport,
        addr,
        queue: queue.clone(),
    };
    cx.send(opened).await.then_some((id, queue))
}

/// Moves decoder output to the endpoint; false once the endpoint is gone.
async fn drain(decoder: &mut FrameDecoder, from: Source, at: Instant, cx: &TaskContext) -> bool {
    let skipped_before = decoder.skipped_bytes();
    while let Some(result) = decoder.next_frame() {
        match result {
            Ok(frame) => {
                cx.stats.frame_in(frame.version() == MavlinkVersion::V1);
                if !cx.send(Event::Frame { from, frame, at }).await {
                    return false;
                }
            }
            Err(rejected) => {
                cx.stats.rejected(rejected.reason);
                tracing::debug!(?rejected, ?from, "link: frame rejected");
            }
        }
    }
    cx.stats.noise(decoder.skipped_bytes() - skipped_before);
    true
}

/// Reads and writes one stream link until either side ends, then reports
/// it closed.
pub(super) async fn serve_stream<R, W>(
    rd: R,
    wr: W,
    queue: SharedQueue,
    id: LinkId,
    cx: TaskContext,
) where
    R: AsyncRead + Unpin,
    W: AsyncWrite + Unpin,
{
    tokio::select! {
        _ = stream_reader(rd, id, &cx) => {}
        _ = stream_writer(wr, &queue) => {}
    }
    let _ = cx.send(Event::StreamClosed { id }).await;
}

async fn stream_reader<R: AsyncRead + Unpin>(mut rd: R, id: LinkId, cx: &TaskContext) {
    let mut buf = vec![0u8; 4096];
    let mut decoder = cx.decoder();
    let from = Source::Stream(id);
    loop {
        let read = if decoder.pending_len() > 0 {
            match tokio::time::timeout(cx.idle, rd.read(&mut buf)).await {
                Ok(r) => r,
                Err(_) => {
                    // Silence with a partial frame pending: give it up.
                    decoder.finish();
                    if !drain(&mut decoder, from, Instant::now(), cx).await {
                        return;
                    }
                    continue;
                }
            }
        } else {
            rd.read(&mut buf).await
        };
        match read {
            Ok(0) | Err(_) => {
                decoder.finish();
                drain(&mut decoder, from, Instant::now(), cx).await;
                return;
            }
            Ok(n) => {
                cx.stats.bytes_in(n);
                decoder.push(&buf[..n]);
                if !drain(&mut decoder, from, Instant::now(), cx).await {
                    return;
                }
            }
        }
    }
}

/// Writes queued frames, HEARTBEATs first, whatever is queued (up to
/// [`WRITE_BATCH`] bytes) in one write.
async fn stream_writer<W: AsyncWrite + Unpin>(mut wr: W, queue: &SharedQueue) {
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
