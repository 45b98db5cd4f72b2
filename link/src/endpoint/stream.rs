//! A stream link's reading and writing, for TCP connections and serial
//! ports alike.

use std::sync::atomic::Ordering;
use std::time::Instant;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, BufWriter};
use tokio::sync::mpsc;

use super::{Event, PeerAddr, Source, TaskContext};
use crate::dialect::MavlinkVersion;
use crate::frame::{FrameDecoder, RawFrame};
use crate::LinkId;

/// The two queues of a stream link: HEARTBEATs ahead of everything else.
#[derive(Debug, Clone)]
pub(super) struct Queues {
    pub(super) bulk: mpsc::Sender<RawFrame>,
    pub(super) priority: mpsc::Sender<RawFrame>,
}

/// Room for HEARTBEATs queued ahead of a stream link's other frames.
const PRIORITY_QUEUE: usize = 16;

/// Announces a new stream link; its queues' receiving ends come back.
pub(super) async fn open_stream(
    cx: &TaskContext,
    addr: PeerAddr,
) -> Option<(LinkId, mpsc::Receiver<RawFrame>, mpsc::Receiver<RawFrame>)> {
    let id = cx.next_link.fetch_add(1, Ordering::Relaxed);
    let (bulk, bulk_rx) = mpsc::channel(cx.queue.max(1));
    let (priority, priority_rx) = mpsc::channel(PRIORITY_QUEUE);
    let opened = Event::StreamOpened {
        id,
        transport: cx.transport,
        addr,
        queues: Queues { bulk, priority },
    };
    cx.send(opened).await.then_some((id, bulk_rx, priority_rx))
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
    bulk: mpsc::Receiver<RawFrame>,
    priority: mpsc::Receiver<RawFrame>,
    id: LinkId,
    cx: TaskContext,
) where
    R: AsyncRead + Unpin,
    W: AsyncWrite + Unpin,
{
    tokio::select! {
        _ = stream_reader(rd, id, &cx) => {}
        _ = stream_writer(wr, bulk, priority) => {}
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

/// Writes queued frames, HEARTBEATs first, batching whatever is queued into
/// one flush.
async fn stream_writer<W: AsyncWrite + Unpin>(
    wr: W,
    mut bulk: mpsc::Receiver<RawFrame>,
    mut priority: mpsc::Receiver<RawFrame>,
) {
    let mut out = BufWriter::new(wr);
    loop {
        let frame = tokio::select! {
            biased;
            f = priority.recv() => f,
            f = bulk.recv() => f,
        };
        let Some(frame) = frame else { return };
        if out.write_all(frame.bytes()).await.is_err() {
            return;
        }
        loop {
            let next = match priority.try_recv() {
                Ok(f) => f,
                Err(_) => match bulk.try_recv() {
                    Ok(f) => f,
                    Err(_) => break,
                },
            };
            if out.write_all(next.bytes()).await.is_err() {
                return;
            }
        }
        if out.flush().await.is_err() {
            return;
        }
    }
}
