//! Counters of a link: frames and bytes in and out, and every rejected
//! candidate by reason ([`LinkCounts`], kept by the endpoint's state), and
//! when to tell the operator ([`RejectReporter`]).

use std::fmt;
use std::ops::Add;

use crate::frame::Reject;

/// The counters of a transport.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkCounts {
    pub frames_in: u64,
    /// Of `frames_in`, the MAVLink 1 frames.
    pub frames_in_v1: u64,
    pub frames_out: u64,
    pub bytes_in: u64,
    pub bytes_out: u64,
    /// Bytes outside any candidate frame.
    pub noise_bytes: u64,
    /// Indexed by [`Reject::index`].
    pub rejected: [u64; Reject::ALL.len()],
    pub send_errors: u64,
    pub send_dropped: u64,
    /// UDP senders not taken as links (the peer table was full).
    pub peers_refused: u64,
}

impl Add for LinkCounts {
    type Output = LinkCounts;

    fn add(self, o: LinkCounts) -> LinkCounts {
        LinkCounts {
            frames_in: self.frames_in + o.frames_in,
            frames_in_v1: self.frames_in_v1 + o.frames_in_v1,
            frames_out: self.frames_out + o.frames_out,
            bytes_in: self.bytes_in + o.bytes_in,
            bytes_out: self.bytes_out + o.bytes_out,
            noise_bytes: self.noise_bytes + o.noise_bytes,
            rejected: std::array::from_fn(|i| self.rejected[i] + o.rejected[i]),
            send_errors: self.send_errors + o.send_errors,
            send_dropped: self.send_dropped + o.send_dropped,
            peers_refused: self.peers_refused + o.peers_refused,
        }
    }
}

impl LinkCounts {
    pub fn rejected(&self, reason: Reject) -> u64 {
        self.rejected[reason.index()]
    }

    pub fn rejected_total(&self) -> u64 {
        self.rejected.iter().sum()
    }

    /// "crc 12 id 3 enum 1": the non-zero reasons, for a STATUSTEXT.
    pub fn rejected_summary(&self) -> String {
        let mut parts = Vec::new();
        for r in Reject::ALL {
            if self.rejected(r) > 0 {
                parts.push(format!("{} {}", r.name(), self.rejected(r)));
            }
        }
        parts.join(" ")
    }
}

impl fmt::Display for LinkCounts {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "in {} frames ({} v1)/{} B, out {} frames/{} B, noise {} B, rejected {} [{}], send errors {}, dropped {}, peers refused {}",
            self.frames_in,
            self.frames_in_v1,
            self.bytes_in,
            self.frames_out,
            self.bytes_out,
            self.noise_bytes,
            self.rejected_total(),
            self.rejected_summary(),
            self.send_errors,
            self.send_dropped,
            self.peers_refused
        )
    }
}

/// Decides when rejected frames are worth telling the operator about: when
/// the count has grown, at most once per `interval_s` of the caller's clock.
#[derive(Debug, Clone)]
pub struct RejectReporter {
    interval_s: f64,
    last_report_s: Option<f64>,
    reported_total: u64,
}

impl RejectReporter {
    pub fn new(interval_s: f64) -> Self {
        Self {
            interval_s,
            last_report_s: None,
            reported_total: 0,
        }
    }

    /// A line (at most 50 characters, the STATUSTEXT limit) when there is
    /// something new to say at `now_s`.
    pub fn poll(&mut self, now_s: f64, counts: &LinkCounts) -> Option<String> {
        let total = counts.rejected_total();
        if total == self.reported_total {
            return None;
        }
        if let Some(last) = self.last_report_s {
            if now_s - last < self.interval_s {
                return None;
            }
        }
        self.last_report_s = Some(now_s);
        self.reported_total = total;
        let mut text = format!("Link rejected {total}: {}", counts.rejected_summary());
        text.truncate(50);
        Some(text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reject(c: &mut LinkCounts, reason: Reject) {
        c.rejected[reason.index()] += 1;
    }

    #[test]
    fn counts_by_reason_and_summary() {
        let mut c = LinkCounts::default();
        reject(&mut c, Reject::BadCrc);
        reject(&mut c, Reject::BadCrc);
        reject(&mut c, Reject::Truncated);
        assert_eq!(c.rejected(Reject::BadCrc), 2);
        assert_eq!(c.rejected_total(), 3);
        assert_eq!(c.rejected_summary(), "crc 2 cut 1");
        let twice = c + c;
        assert_eq!(twice.rejected(Reject::BadCrc), 4);
        assert_eq!(twice.rejected_total(), 6);
    }

    #[test]
    fn reporter_speaks_on_news_at_most_once_per_interval() {
        let mut c = LinkCounts::default();
        let mut r = RejectReporter::new(5.0);
        assert_eq!(r.poll(0.0, &c), None, "nothing rejected yet");
        reject(&mut c, Reject::BadCrc);
        assert_eq!(r.poll(1.0, &c).as_deref(), Some("Link rejected 1: crc 1"));
        reject(&mut c, Reject::UnknownMessage);
        assert_eq!(r.poll(3.0, &c), None, "too soon");
        assert_eq!(
            r.poll(6.0, &c).as_deref(),
            Some("Link rejected 2: crc 1 id 1")
        );
        assert_eq!(r.poll(20.0, &c), None, "no news");
    }

    #[test]
    fn report_fits_a_statustext() {
        let mut c = LinkCounts::default();
        for r in Reject::ALL {
            for _ in 0..3 {
                reject(&mut c, r);
            }
        }
        c.rejected[0] = 123_456_789;
        let text = RejectReporter::new(1.0).poll(0.0, &c).unwrap();
        assert!(text.len() <= 50, "{text}");
        let total = 123_456_789 + 3 * (Reject::ALL.len() - 1);
        assert!(
            text.starts_with(&format!("Link rejected {total}: crc 123456789")),
            "{text}"
        );
    }
}
