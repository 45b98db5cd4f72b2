//! Many UDP datagrams per system call: `recvmmsg` and `sendmmsg` on Linux,
//! one `recv_from` / `send_to` each elsewhere.
//!
//! A router under load pays mostly for system calls: one to read each
//! datagram and one to send each copy. These functions move a batch per
//! call instead, on a non-blocking or blocking [`std::net::UdpSocket`]
//! (an endpoint reads through a clone of the socket its reactor watches).
//! Every datagram stays a datagram of its own (no segmentation offload:
//! MAVLink receivers take one datagram as one unit), and every outcome is
//! reported per datagram, as the single calls would.
//!
//! This is the only module of the workspace's crates with `unsafe` code:
//! the two calls and the socket addresses they fill, each block with its
//! reason.

use std::io;
use std::net::{SocketAddr, UdpSocket};

/// Datagrams moved by one system call at most.
pub const MAX_BATCH: usize = 64;

/// Room per received datagram: the largest UDP payload, so that a
/// datagram carrying many frames is read whole, as a single `recv_from`
/// into a 64 KiB buffer would. Pages of a slot that no datagram reached
/// are never touched.
pub const MAX_DATAGRAM: usize = 65536;

/// Slots start this far apart (not a power of two: slot starts must not
/// all fall into the same cache sets).
const STRIDE: usize = MAX_DATAGRAM + 256;

/// Buffers for up to `slots` received datagrams, reused from call to call.
pub struct RecvBatch {
    buf: Vec<u8>,
    slots: usize,
    lens: Vec<usize>,
    addrs: Vec<Option<SocketAddr>>,
    received: usize,
}

impl RecvBatch {
    /// Room for `slots` datagrams per call (at least 1, at most
    /// [`MAX_BATCH`]).
    pub fn new(slots: usize) -> Self {
        let slots = slots.clamp(1, MAX_BATCH);
        Self {
            buf: vec![0; slots * STRIDE],
            slots,
            lens: vec![0; slots],
            addrs: vec![None; slots],
            received: 0,
        }
    }

    /// Datagrams one call reads at most.
    pub fn capacity(&self) -> usize {
        self.slots
    }

    /// Datagrams of the last call.
    pub fn len(&self) -> usize {
        self.received
    }

    pub fn is_empty(&self) -> bool {
        self.received == 0
    }

    /// The datagrams of the last call with their senders, in arrival order
    /// (a sender of an address family other than IPv4 and IPv6 is `None`).
    pub fn iter(&self) -> impl Iterator<Item = (&[u8], Option<SocketAddr>)> {
        (0..self.received).map(|i| {
            let at = i * STRIDE;
            (&self.buf[at..at + self.lens[i]], self.addrs[i])
        })
    }
}

/// Reads what `socket` holds into `batch`, up to its size: on a blocking
/// socket waits for the first datagram only, then takes what else is
/// there. The count comes back (also [`RecvBatch::len`]); an empty
/// non-blocking socket answers `WouldBlock`.
pub fn recv(socket: &UdpSocket, batch: &mut RecvBatch) -> io::Result<usize> {
    batch.received = 0;
    let n = sys::recv(socket, batch)?;
    batch.received = n;
    Ok(n)
}

/// Sends every datagram (destination, bytes) of `datagrams` in order, a
/// batch per system call, and tells `outcome` what became of each (by
/// index; the bytes sent, or the error). On `WouldBlock` (the socket's
/// send buffer is full) the rest of that batch is reported `WouldBlock`
/// without trying each; any other error concerns its datagram only and
/// sending goes on with the next.
pub fn send<B: AsRef<[u8]>>(
    socket: &UdpSocket,
    datagrams: &[(SocketAddr, B)],
    mut outcome: impl FnMut(usize, io::Result<usize>),
) {
    let mut start = 0;
    while start < datagrams.len() {
        let end = datagrams.len().min(start + MAX_BATCH);
        match sys::send(socket, &datagrams[start..end]) {
            Ok(sent) => {
                for (i, &n) in sent.iter().enumerate() {
                    outcome(start + i, Ok(n));
                }
                start += sent.len();
                if sent.is_empty() {
                    // Nothing sent and no error: do not spin.
                    outcome(start, Err(io::ErrorKind::WriteZero.into()));
                    start += 1;
                }
            }
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                for i in start..end {
                    outcome(i, Err(io::ErrorKind::WouldBlock.into()));
                }
                start = end;
            }
            Err(e) => {
                outcome(start, Err(e));
                start += 1;
            }
        }
    }
}

#[cfg(target_os = "linux")]
mod sys {
    use std::io;
    use std::mem;
    use std::net::{Ipv4Addr, Ipv6Addr, SocketAddr, SocketAddrV4, SocketAddrV6, UdpSocket};
    use std::os::fd::AsRawFd;

    use super::{RecvBatch, MAX_BATCH, MAX_DATAGRAM, STRIDE};

    /// What `sendmmsg` sent: the byte count of each datagram, in order.
    pub struct Sent {
        lens: [usize; MAX_BATCH],
        n: usize,
    }

    impl std::ops::Deref for Sent {
        type Target = [usize];
        fn deref(&self) -> &[usize] {
            &self.lens[..self.n]
        }
    }

    pub fn recv(socket: &UdpSocket, batch: &mut RecvBatch) -> io::Result<usize> {
        let slots = batch.slots;
        // SAFETY: all-zero is a valid value of these plain C structs.
        let mut names: [libc::sockaddr_storage; MAX_BATCH] = unsafe { mem::zeroed() };
        let mut iovs: [libc::iovec; MAX_BATCH] = unsafe { mem::zeroed() };
        let mut hdrs: [libc::mmsghdr; MAX_BATCH] = unsafe { mem::zeroed() };
        let base = batch.buf.as_mut_ptr();
        for i in 0..slots {
            iovs[i] = libc::iovec {
                // SAFETY: slot i lies inside `buf` (slots * STRIDE bytes),
                // MAX_DATAGRAM <= STRIDE.
                iov_base: unsafe { base.add(i * STRIDE) }.cast(),
                iov_len: MAX_DATAGRAM,
            };
            let h = &mut hdrs[i].msg_hdr;
            h.msg_name = (&mut names[i] as *mut libc::sockaddr_storage).cast();
            h.msg_namelen = mem::size_of::<libc::sockaddr_storage>() as libc::socklen_t;
            h.msg_iov = &mut iovs[i];
            h.msg_iovlen = 1;
        }
        // SAFETY: `hdrs[..slots]` point at live buffers of the lengths
        // given (names, iovecs, slots of `buf`), all of which outlive the
        // call; no timeout pointer.
        let n = unsafe {
            libc::recvmmsg(
                socket.as_raw_fd(),
                hdrs.as_mut_ptr(),
                slots as libc::c_uint,
                libc::MSG_WAITFORONE,
                std::ptr::null_mut(),
            )
        };
        if n < 0 {
            return Err(io::Error::last_os_error());
        }
        let n = n as usize;
        for i in 0..n {
            batch.lens[i] = (hdrs[i].msg_len as usize).min(MAX_DATAGRAM);
            batch.addrs[i] = from_sockaddr(&names[i], hdrs[i].msg_hdr.msg_namelen);
        }
        Ok(n)
    }

    pub fn send<B: AsRef<[u8]>>(
        socket: &UdpSocket,
        datagrams: &[(SocketAddr, B)],
    ) -> io::Result<Sent> {
        let count = datagrams.len().min(MAX_BATCH);
        // SAFETY: all-zero is a valid value of these plain C structs.
        let mut names: [libc::sockaddr_storage; MAX_BATCH] = unsafe { mem::zeroed() };
        let mut iovs: [libc::iovec; MAX_BATCH] = unsafe { mem::zeroed() };
        let mut hdrs: [libc::mmsghdr; MAX_BATCH] = unsafe { mem::zeroed() };
        for (i, (addr, bytes)) in datagrams[..count].iter().enumerate() {
            let bytes = bytes.as_ref();
            let namelen = to_sockaddr(addr, &mut names[i]);
            iovs[i] = libc::iovec {
                // The kernel only reads through it (sendmmsg).
                iov_base: bytes.as_ptr().cast_mut().cast(),
                iov_len: bytes.len(),
            };
            let h = &mut hdrs[i].msg_hdr;
            h.msg_name = (&mut names[i] as *mut libc::sockaddr_storage).cast();
            h.msg_namelen = namelen;
            h.msg_iov = &mut iovs[i];
            h.msg_iovlen = 1;
        }
        // SAFETY: `hdrs[..count]` point at live addresses and at the
        // datagrams' bytes, which outlive the call.
        let n = unsafe {
            libc::sendmmsg(
                socket.as_raw_fd(),
                hdrs.as_mut_ptr(),
                count as libc::c_uint,
                0,
            )
        };
        if n < 0 {
            return Err(io::Error::last_os_error());
        }
        let mut sent = Sent {
            lens: [0; MAX_BATCH],
            n: n as usize,
        };
        for (len, h) in sent.lens.iter_mut().zip(&hdrs[..sent.n]) {
            *len = h.msg_len as usize;
        }
        Ok(sent)
    }

    fn to_sockaddr(addr: &SocketAddr, out: &mut libc::sockaddr_storage) -> libc::socklen_t {
        match addr {
            SocketAddr::V4(a) => {
                let sin = libc::sockaddr_in {
                    sin_family: libc::AF_INET as libc::sa_family_t,
                    sin_port: a.port().to_be(),
                    sin_addr: libc::in_addr {
                        s_addr: u32::from_ne_bytes(a.ip().octets()),
                    },
                    sin_zero: [0; 8],
                };
                // SAFETY: sockaddr_storage is larger than and aligned for
                // every sockaddr type.
                unsafe {
                    (out as *mut libc::sockaddr_storage)
                        .cast::<libc::sockaddr_in>()
                        .write(sin)
                };
                mem::size_of::<libc::sockaddr_in>() as libc::socklen_t
            }
            SocketAddr::V6(a) => {
                let sin6 = libc::sockaddr_in6 {
                    sin6_family: libc::AF_INET6 as libc::sa_family_t,
                    sin6_port: a.port().to_be(),
                    sin6_flowinfo: a.flowinfo(),
                    sin6_addr: libc::in6_addr {
                        s6_addr: a.ip().octets(),
                    },
                    sin6_scope_id: a.scope_id(),
                };
                // SAFETY: as above.
                unsafe {
                    (out as *mut libc::sockaddr_storage)
                        .cast::<libc::sockaddr_in6>()
                        .write(sin6)
                };
                mem::size_of::<libc::sockaddr_in6>() as libc::socklen_t
            }
        }
    }

    fn from_sockaddr(s: &libc::sockaddr_storage, len: libc::socklen_t) -> Option<SocketAddr> {
        let len = len as usize;
        match libc::c_int::from(s.ss_family) {
            libc::AF_INET if len >= mem::size_of::<libc::sockaddr_in>() => {
                // SAFETY: the kernel wrote a sockaddr_in (family and length
                // say so) into storage aligned for it.
                let a =
                    unsafe { &*(s as *const libc::sockaddr_storage).cast::<libc::sockaddr_in>() };
                let ip = Ipv4Addr::from(a.sin_addr.s_addr.to_ne_bytes());
                Some(SocketAddrV4::new(ip, u16::from_be(a.sin_port)).into())
            }
            libc::AF_INET6 if len >= mem::size_of::<libc::sockaddr_in6>() => {
                // SAFETY: as above, a sockaddr_in6.
                let a =
                    unsafe { &*(s as *const libc::sockaddr_storage).cast::<libc::sockaddr_in6>() };
                let ip = Ipv6Addr::from(a.sin6_addr.s6_addr);
                Some(
                    SocketAddrV6::new(
                        ip,
                        u16::from_be(a.sin6_port),
                        a.sin6_flowinfo,
                        a.sin6_scope_id,
                    )
                    .into(),
                )
            }
            _ => None,
        }
    }
}

/// Elsewhere: one datagram per call.
#[cfg(not(target_os = "linux"))]
mod sys {
    use std::io;
    use std::net::{SocketAddr, UdpSocket};

    use super::{RecvBatch, MAX_DATAGRAM};

    pub fn recv(socket: &UdpSocket, batch: &mut RecvBatch) -> io::Result<usize> {
        let (n, addr) = socket.recv_from(&mut batch.buf[..MAX_DATAGRAM])?;
        batch.lens[0] = n;
        batch.addrs[0] = Some(addr);
        Ok(1)
    }

    pub fn send<B: AsRef<[u8]>>(
        socket: &UdpSocket,
        datagrams: &[(SocketAddr, B)],
    ) -> io::Result<Vec<usize>> {
        let (addr, bytes) = &datagrams[0];
        Ok(vec![socket.send_to(bytes.as_ref(), addr)?])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn pair() -> (UdpSocket, UdpSocket) {
        let a = UdpSocket::bind("127.0.0.1:0").unwrap();
        let b = UdpSocket::bind("127.0.0.1:0").unwrap();
        b.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        (a, b)
    }

    #[test]
    fn a_batch_goes_out_and_comes_in_datagram_by_datagram() {
        let (a, b) = pair();
        let to = b.local_addr().unwrap();
        let datagrams: Vec<(SocketAddr, Vec<u8>)> = (0..150u32)
            .map(|i| (to, vec![i as u8; 1 + i as usize]))
            .collect();
        let mut sent = Vec::new();
        send(&a, &datagrams, |i, r| sent.push((i, r.unwrap())));
        let expected: Vec<(usize, usize)> = (0..150).map(|i| (i, 1 + i)).collect();
        assert_eq!(sent, expected);

        let mut batch = RecvBatch::new(MAX_BATCH);
        let mut got = Vec::new();
        while got.len() < datagrams.len() {
            let n = recv(&b, &mut batch).unwrap();
            assert!(n >= 1 && n == batch.len());
            for (bytes, from) in batch.iter() {
                assert_eq!(from, Some(a.local_addr().unwrap()));
                got.push(bytes.to_vec());
            }
        }
        let want: Vec<Vec<u8>> = datagrams.into_iter().map(|(_, d)| d).collect();
        assert_eq!(got, want, "each datagram whole, in order");
    }

    #[test]
    fn a_large_datagram_is_read_whole() {
        let (a, b) = pair();
        let big = vec![7u8; 60_000];
        send(&a, &[(b.local_addr().unwrap(), &big[..])], |_, r| {
            assert_eq!(r.unwrap(), big.len())
        });
        let mut batch = RecvBatch::new(4);
        assert_eq!(recv(&b, &mut batch).unwrap(), 1);
        assert_eq!(batch.iter().next().unwrap().0, &big[..]);
    }

    #[test]
    fn an_empty_non_blocking_socket_would_block() {
        let (_, b) = pair();
        b.set_nonblocking(true).unwrap();
        let mut batch = RecvBatch::new(8);
        let e = recv(&b, &mut batch).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::WouldBlock);
        assert!(batch.is_empty());
    }

    #[test]
    fn a_failing_datagram_does_not_stop_the_others() {
        let (a, b) = pair();
        let to = b.local_addr().unwrap();
        // An IPv6 destination on an IPv4 socket fails on its own.
        let v6: SocketAddr = "[::1]:9".parse().unwrap();
        let datagrams = [(to, [1u8]), (v6, [2u8]), (to, [3u8])];
        let mut outcomes = Vec::new();
        send(&a, &datagrams, |i, r| outcomes.push((i, r.is_ok())));
        assert_eq!(outcomes, [(0, true), (1, false), (2, true)]);
        let mut batch = RecvBatch::new(8);
        let mut got = Vec::new();
        while got.len() < 2 {
            recv(&b, &mut batch).unwrap();
            got.extend(batch.iter().map(|(d, _)| d.to_vec()));
        }
        assert_eq!(got, [vec![1u8], vec![3u8]]);
    }
}
