//! The serial driver: a telemetry radio's port, kept open.

use std::time::Duration;

use tokio::task::JoinHandle;

use super::stream::{open_stream, serve_stream};
use super::{PeerAddr, SerialConfig, TaskContext};

/// Keeps a serial port open: a radio that is unplugged is retried every
/// second, and its frames resume when it is back.
pub(super) fn open(port: SerialConfig, cx: TaskContext) -> JoinHandle<()> {
    tokio::spawn(keep_open(port, cx))
}

async fn keep_open(port: SerialConfig, cx: TaskContext) {
    use tokio_serial::SerialPortBuilderExt;
    let mut warned = false;
    loop {
        match tokio_serial::new(&port.path, port.baud).open_native_async() {
            Ok(stream) => {
                warned = false;
                let Some((id, queue)) = open_stream(&cx, PeerAddr::Serial(cx.transport)).await
                else {
                    return;
                };
                let (rd, wr) = tokio::io::split(stream);
                serve_stream(rd, wr, queue, id, cx.clone()).await;
                if cx.events.is_closed() {
                    return;
                }
                tracing::warn!(path = %port.path, "link: serial port closed; reopening");
            }
            Err(e) => {
                if !warned {
                    tracing::warn!(path = %port.path, "link: cannot open serial port: {e}; retrying");
                    warned = true;
                }
            }
        }
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
}
