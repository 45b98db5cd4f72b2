//! A raw serial byte device: a GNSS receiver or an echosounder speaking
//! NMEA 0183 (not MAVLink, so not a [`Transport::Serial`](crate::Transport)).
//!
//! [`SerialDevice::open`] spawns a tokio task that keeps the port open and
//! hands what it reads to a channel as [`DeviceEvent`]s: `Opened` each
//! time the port opens, `Bytes` as they come, `Lost` when it cannot be
//! opened (told once until it opens again) or when a read fails (a USB
//! adapter unplugged). A missing or failed port is retried every
//! [`RETRY`]; the task never gives up, and ends only when the
//! [`SerialDevice`] (the receiver) is dropped.
//!
//! [`SerialDevice::send`] writes to the port while it is open (the LLI
//! board's thruster commands). What is sent while it is not is dropped,
//! never held for later: a command is worth its moment only.

use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::mpsc;

/// How long a missing or failed port waits before it is opened again.
pub const RETRY: Duration = Duration::from_secs(1);

/// What the device's task reports.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DeviceEvent {
    /// The port opened (at start, or again after it was lost).
    Opened,
    /// Bytes read, in arrival order.
    Bytes(Vec<u8>),
    /// The port could not be opened, or failed while open; why.
    Lost(String),
}

/// One serial port read by a task of its own.
#[derive(Debug)]
pub struct SerialDevice {
    path: String,
    events: mpsc::Receiver<DeviceEvent>,
    outgoing: mpsc::Sender<Vec<u8>>,
    task: tokio::task::JoinHandle<()>,
}

/// Writes waiting for the port at most; more are dropped.
const OUTGOING: usize = 16;

impl SerialDevice {
    /// Starts reading `path` at `baud` (on the current tokio runtime). It
    /// does not fail: a port that is missing now is reported `Lost` and
    /// retried.
    pub fn open(path: &str, baud: u32) -> Self {
        let (tx, events) = mpsc::channel(256);
        let (outgoing, out_rx) = mpsc::channel(OUTGOING);
        let task = tokio::spawn(keep_open(path.to_owned(), baud, tx, out_rx));
        Self {
            path: path.to_owned(),
            events,
            outgoing,
            task,
        }
    }

    /// Queues `bytes` to be written; false when they were dropped (the
    /// port is behind by [`OUTGOING`] writes). While the port is not open
    /// they are dropped by its task.
    pub fn send(&self, bytes: Vec<u8>) -> bool {
        self.outgoing.try_send(bytes).is_ok()
    }

    pub fn path(&self) -> &str {
        &self.path
    }

    /// The next event, waiting for it.
    pub async fn recv(&mut self) -> DeviceEvent {
        // The task holds the sender as long as the receiver lives.
        self.events
            .recv()
            .await
            .unwrap_or_else(|| DeviceEvent::Lost("device task ended".into()))
    }

    /// The next event if one is there.
    pub fn try_recv(&mut self) -> Option<DeviceEvent> {
        self.events.try_recv().ok()
    }
}

impl Drop for SerialDevice {
    fn drop(&mut self) {
        self.task.abort();
    }
}

async fn keep_open(
    path: String,
    baud: u32,
    tx: mpsc::Sender<DeviceEvent>,
    mut outgoing: mpsc::Receiver<Vec<u8>>,
) {
    use tokio_serial::SerialPortBuilderExt;
    // Whether the last thing told was `Lost` (a missing port is told once,
    // not every second).
    let mut lost_told = false;
    let mut buf = vec![0u8; 1024];
    loop {
        let why = match tokio_serial::new(&path, baud).open_native_async() {
            Ok(mut port) => {
                lost_told = false;
                // What was sent while it was closed is stale.
                while outgoing.try_recv().is_ok() {}
                if tx.send(DeviceEvent::Opened).await.is_err() {
                    return;
                }
                loop {
                    tokio::select! {
                        r = port.read(&mut buf) => match r {
                            Ok(0) => break "end of file".to_owned(),
                            Ok(n) => {
                                if tx
                                    .send(DeviceEvent::Bytes(buf[..n].to_vec()))
                                    .await
                                    .is_err()
                                {
                                    return;
                                }
                            }
                            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                            Err(e) => break e.to_string(),
                        },
                        Some(bytes) = outgoing.recv() => {
                            if let Err(e) = port.write_all(&bytes).await {
                                break e.to_string();
                            }
                        }
                    }
                }
            }
            Err(e) => e.to_string(),
        };
        if !lost_told {
            lost_told = true;
            if tx.send(DeviceEvent::Lost(why)).await.is_err() {
                return;
            }
        }
        if tx.is_closed() {
            return;
        }
        tokio::time::sleep(RETRY).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nix::pty::{openpty, OpenptyResult};
    use nix::sys::termios::{cfmakeraw, tcgetattr, tcsetattr, SetArg};
    use std::io::Write;
    use std::path::Path;

    /// A pseudo-terminal whose master (the far end: the GPS) sees raw
    /// bytes, and its slave's name linked at `link`.
    fn pty_at(link: &Path) -> OpenptyResult {
        let pty = openpty(None, None).expect("openpty");
        let mut t = tcgetattr(&pty.master).unwrap();
        cfmakeraw(&mut t);
        tcsetattr(&pty.master, SetArg::TCSANOW, &t).unwrap();
        let name = nix::unistd::ttyname(&pty.slave).expect("ttyname");
        let _ = std::fs::remove_file(link);
        std::os::unix::fs::symlink(name, link).unwrap();
        pty
    }

    async fn next(dev: &mut SerialDevice) -> DeviceEvent {
        tokio::time::timeout(Duration::from_secs(5), dev.recv())
            .await
            .expect("an event within 5 s")
    }

    /// Reads until `want` bytes came.
    async fn bytes(dev: &mut SerialDevice, want: usize) -> Vec<u8> {
        let mut got = Vec::new();
        while got.len() < want {
            match next(dev).await {
                DeviceEvent::Bytes(b) => got.extend(b),
                e => panic!("expected bytes, got {e:?}"),
            }
        }
        got
    }

    #[tokio::test]
    async fn bytes_arrive_a_closed_port_is_lost_and_a_new_one_opens() {
        let dir = tempfile::tempdir().unwrap();
        let link = dir.path().join("gps");
        let pty = pty_at(&link);
        let mut dev = SerialDevice::open(link.to_str().unwrap(), 9600);
        assert_eq!(next(&mut dev).await, DeviceEvent::Opened);
        let mut gps = std::fs::File::from(pty.master);
        gps.write_all(b"$GPGGA,1*00\r\n").unwrap();
        assert_eq!(bytes(&mut dev, 13).await, b"$GPGGA,1*00\r\n");

        // Unplugged: the master closes, the read fails.
        drop(gps);
        drop(pty.slave);
        match next(&mut dev).await {
            DeviceEvent::Lost(why) => assert!(!why.is_empty()),
            e => panic!("expected Lost, got {e:?}"),
        }

        // Plugged in again under another pty name, the same link.
        let pty = pty_at(&link);
        assert_eq!(next(&mut dev).await, DeviceEvent::Opened);
        let mut gps = std::fs::File::from(pty.master);
        gps.write_all(b"again").unwrap();
        assert_eq!(bytes(&mut dev, 5).await, b"again");
    }

    #[tokio::test]
    async fn a_missing_port_is_lost_once_and_opens_when_it_appears() {
        let dir = tempfile::tempdir().unwrap();
        let link = dir.path().join("sounder");
        let mut dev = SerialDevice::open(link.to_str().unwrap(), 4800);
        match next(&mut dev).await {
            DeviceEvent::Lost(_) => {}
            e => panic!("expected Lost, got {e:?}"),
        }
        // Retried every second without telling again.
        tokio::time::sleep(Duration::from_millis(2500)).await;
        assert_eq!(dev.try_recv(), None);
        let _pty = pty_at(&link);
        assert_eq!(next(&mut dev).await, DeviceEvent::Opened);
    }

    // Two workers: the test reads the far end with a blocking read while
    // the device's task writes.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn bytes_sent_reach_the_far_end_and_none_sent_while_missing_arrive_later() {
        use std::io::Read;
        let dir = tempfile::tempdir().unwrap();
        let link = dir.path().join("lli");
        let mut dev = SerialDevice::open(link.to_str().unwrap(), 115200);
        match next(&mut dev).await {
            DeviceEvent::Lost(_) => {}
            e => panic!("expected Lost, got {e:?}"),
        }
        // Sent while there is no port: dropped, never written later.
        for _ in 0..3 {
            dev.send(b"stale".to_vec());
        }
        let pty = pty_at(&link);
        assert_eq!(next(&mut dev).await, DeviceEvent::Opened);
        assert!(dev.send(b"fresh".to_vec()));
        let mut board = std::fs::File::from(pty.master);
        let mut got = [0u8; 5];
        board.read_exact(&mut got).unwrap();
        assert_eq!(&got, b"fresh");
        // Reading goes on beside writing.
        board.write_all(b"imu").unwrap();
        assert_eq!(bytes(&mut dev, 3).await, b"imu");
    }
}
