//! The serial driver: a telemetry radio's port, kept open.

use std::time::Duration;

use tokio::task::JoinHandle;

use super::stream;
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
            Ok(port_stream) => {
                warned = false;
                let (rd, wr) = tokio::io::split(port_stream);
                if !stream::serve(rd, wr, PeerAddr::Serial(cx.transport), &cx).await {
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
