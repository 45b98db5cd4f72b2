//! The simulated devices' ports: pseudo-terminals whose slave is linked at
//! a stable path (`DIR/gps`), as udev links a USB device.
//!
//! The simulator holds the master, raw and non-blocking, and keeps the
//! slave open itself, so that a reader may open and close the path at will
//! without the pty going away. A device talks whether or not anyone
//! listens: a write that does not fit is dropped and counted, and what a
//! reader has left unread past [`STALE_BYTES`] is flushed (bytes on a wire
//! nobody reads are lost, not kept for whoever opens the port later).
//! [`Port::unplug`] closes the pty (a reader sees hang-up, as when a USB
//! adapter is pulled) and removes the link; [`Port::plug`] makes a new pty
//! and points the link at it atomically (a link made under a temporary
//! name and renamed over).

use std::fs::File;
use std::io::{ErrorKind, Read, Write};
use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};

use anyhow::Context;
use nix::fcntl::{fcntl, FcntlArg, OFlag};
use nix::pty::openpty;
use nix::sys::termios::{cfmakeraw, tcflush, tcgetattr, tcsetattr, FlushArg, SetArg};

/// Unread bytes on a slave past which nobody is taken to be reading (about
/// a second of the GNSS receiver's output, well over what a reader that
/// reads holds).
pub const STALE_BYTES: u64 = 2048;

/// One open pseudo-terminal.
struct Pty {
    master: File,
    slave: OwnedFd,
}

impl Pty {
    /// A raw pty with a non-blocking master; the slave's device path.
    fn open() -> anyhow::Result<(Self, PathBuf)> {
        let pty = openpty(None, None).context("cannot open a pseudo-terminal")?;
        let mut t = tcgetattr(&pty.slave).context("tcgetattr")?;
        cfmakeraw(&mut t);
        tcsetattr(&pty.slave, SetArg::TCSANOW, &t).context("tcsetattr")?;
        let flags = fcntl(&pty.master, FcntlArg::F_GETFL).context("fcntl")?;
        let flags = OFlag::from_bits_truncate(flags) | OFlag::O_NONBLOCK;
        fcntl(&pty.master, FcntlArg::F_SETFL(flags)).context("fcntl")?;
        let name = nix::unistd::ttyname(&pty.slave).context("ttyname")?;
        Ok((
            Self {
                master: File::from(pty.master),
                slave: pty.slave,
            },
            name,
        ))
    }
}

/// What a link path holds now.
fn check_link_path(link: &Path) -> anyhow::Result<()> {
    match std::fs::symlink_metadata(link) {
        Ok(m) if m.file_type().is_symlink() => Ok(()),
        Ok(_) => anyhow::bail!(
            "{}: exists and is not a symbolic link (not replacing it)",
            link.display()
        ),
        Err(e) if e.kind() == ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e).with_context(|| format!("{}", link.display())),
    }
}

/// Checks that `DIR/name` is free or a link (a previous run's) for each
/// name, before anything is made.
pub fn check_paths(dir: &Path, names: &[&str]) -> anyhow::Result<()> {
    for n in names {
        check_link_path(&dir.join(n))?;
    }
    Ok(())
}

/// One device's port at `DIR/name`.
pub struct Port {
    link: PathBuf,
    pty: Option<Pty>,
    /// Bytes dropped: writes that did not fit, and stale bytes flushed.
    pub dropped_bytes: u64,
    dropped_told: bool,
    error_told: bool,
}

impl Port {
    /// Opens a pty and links it at `dir/name` (replacing a link there).
    pub fn open(dir: &Path, name: &str) -> anyhow::Result<Self> {
        let mut p = Self {
            link: dir.join(name),
            pty: None,
            dropped_bytes: 0,
            dropped_told: false,
            error_told: false,
        };
        p.plug()?;
        Ok(p)
    }

    pub fn path(&self) -> &Path {
        &self.link
    }

    pub fn is_plugged(&self) -> bool {
        self.pty.is_some()
    }

    /// A new pty behind the link (after [`Port::unplug`], or at start).
    pub fn plug(&mut self) -> anyhow::Result<()> {
        check_link_path(&self.link)?;
        let (pty, name) = Pty::open()?;
        let file = self.link.file_name().unwrap_or_default().to_string_lossy();
        let tmp = self
            .link
            .with_file_name(format!(".{file}.{}.tmp", std::process::id()));
        let _ = std::fs::remove_file(&tmp);
        std::os::unix::fs::symlink(&name, &tmp)
            .with_context(|| format!("cannot make the link {}", tmp.display()))?;
        std::fs::rename(&tmp, &self.link)
            .with_context(|| format!("cannot make the link {}", self.link.display()))?;
        self.pty = Some(pty);
        Ok(())
    }

    /// Closes the pty (its reader sees hang-up) and removes the link.
    pub fn unplug(&mut self) {
        let _ = std::fs::remove_file(&self.link);
        self.pty = None;
    }

    /// Writes `bytes` if they fit; what does not is dropped and counted.
    /// Unplugged, everything is dropped uncounted (no wire).
    pub fn write(&mut self, bytes: &[u8]) {
        let Some(pty) = &mut self.pty else {
            return;
        };
        // Nobody reading: what is queued is lost, as on a wire.
        let mut dropped = 0;
        if let Ok(n) = rustix::io::ioctl_fionread(&pty.slave) {
            if n > STALE_BYTES && tcflush(&pty.slave, FlushArg::TCIFLUSH).is_ok() {
                dropped += n;
            }
        }
        let mut rest = bytes;
        while !rest.is_empty() {
            match pty.master.write(rest) {
                Ok(0) => break,
                Ok(n) => rest = &rest[n..],
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) => {
                    if !self.error_told {
                        self.error_told = true;
                        tracing::warn!(path = %self.link.display(), "write failed: {e}");
                    }
                    break;
                }
            }
        }
        dropped += rest.len() as u64;
        if dropped > 0 {
            self.dropped_bytes += dropped;
            self.tell_dropped();
        }
    }

    fn tell_dropped(&mut self) {
        if !self.dropped_told {
            self.dropped_told = true;
            tracing::info!(
                path = %self.link.display(),
                "nobody reads this port: its output is dropped (counted, told once)"
            );
        }
    }

    /// Reads what the port holds into `buf` without waiting; 0 when nothing
    /// (or unplugged).
    pub fn read(&mut self, buf: &mut [u8]) -> usize {
        let Some(pty) = &mut self.pty else {
            return 0;
        };
        loop {
            match pty.master.read(buf) {
                Ok(n) => return n,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) if e.kind() == ErrorKind::WouldBlock => return 0,
                Err(e) => {
                    if !self.error_told {
                        self.error_told = true;
                        tracing::warn!(path = %self.link.display(), "read failed: {e}");
                    }
                    return 0;
                }
            }
        }
    }
}

impl Drop for Port {
    fn drop(&mut self) {
        if self.pty.is_some() {
            let _ = std::fs::remove_file(&self.link);
        }
    }
}
