//! Endpoints written as MAVSDK writes them:
//!
//! | URL | transport |
//! |---|---|
//! | `udpin://HOST:PORT` | listen on UDP; every sender is a link, answered at its address |
//! | `udpout://HOST:PORT` | send to UDP HOST:PORT from a port of our own |
//! | `tcpin://HOST:PORT` | TCP server; every client is a link |
//! | `tcpout://HOST:PORT` | TCP client, reconnecting |
//! | `serial://DEVICE:BAUD` | serial port (`serial:///dev/ttyUSB0:57600`) |
//!
//! MAVProxy's and pymavlink's shorter `udpin:HOST:PORT` forms (one colon, no
//! slashes) are accepted too.

use std::net::{SocketAddr, ToSocketAddrs};

use crate::endpoint::{SerialConfig, Transport};

/// Why an endpoint URL was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum UrlError {
    #[error("`{0}`: expected udpin://HOST:PORT, udpout://HOST:PORT, tcpin://HOST:PORT, tcpout://HOST:PORT or serial://DEVICE:BAUD")]
    Scheme(String),
    #[error("`{url}`: {why}")]
    Address { url: String, why: String },
}

/// Parses one endpoint URL.
pub fn parse(url: &str) -> Result<Transport, UrlError> {
    let (scheme, rest) = url
        .split_once("://")
        .or_else(|| url.split_once(':'))
        .ok_or_else(|| UrlError::Scheme(url.into()))?;
    let addr = || socket_addr(url, rest);
    Ok(match scheme.to_ascii_lowercase().as_str() {
        "udpin" | "udp" => Transport::Udp {
            bind: addr()?,
            destinations: Vec::new(),
        },
        "udpout" => {
            let dest = addr()?;
            let any = if dest.is_ipv4() {
                "0.0.0.0:0"
            } else {
                "[::]:0"
            };
            Transport::Udp {
                bind: any.parse().expect("a literal address"),
                destinations: vec![dest],
            }
        }
        "tcpin" => Transport::TcpIn { listen: addr()? },
        "tcpout" | "tcp" => Transport::TcpOut { connect: addr()? },
        "serial" => {
            let (path, baud) = rest.rsplit_once(':').ok_or_else(|| UrlError::Address {
                url: url.into(),
                why: "expected DEVICE:BAUD".into(),
            })?;
            let baud: u32 = baud.parse().map_err(|_| UrlError::Address {
                url: url.into(),
                why: format!("baud rate `{baud}` is not a number"),
            })?;
            if path.is_empty() || baud == 0 {
                return Err(UrlError::Address {
                    url: url.into(),
                    why: "expected a device path and a baud rate above 0".into(),
                });
            }
            Transport::Serial(SerialConfig {
                path: path.into(),
                baud,
            })
        }
        _ => return Err(UrlError::Scheme(url.into())),
    })
}

fn socket_addr(url: &str, hostport: &str) -> Result<SocketAddr, UrlError> {
    let bad = |why: String| UrlError::Address {
        url: url.into(),
        why,
    };
    let (host, port) = hostport
        .rsplit_once(':')
        .ok_or_else(|| bad("expected HOST:PORT".into()))?;
    port.parse::<u16>()
        .map_err(|_| bad(format!("port `{port}` is not a number 0-65535")))?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    let host = if host.is_empty() { "0.0.0.0" } else { host };
    (host, port.parse::<u16>().unwrap_or(0))
        .to_socket_addrs()
        .map_err(|e| bad(format!("cannot resolve `{host}`: {e}")))?
        .next()
        .ok_or_else(|| bad(format!("`{host}` has no address")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sa(s: &str) -> SocketAddr {
        s.parse().unwrap()
    }

    #[test]
    fn mavsdk_style_urls() {
        assert_eq!(
            parse("udpin://0.0.0.0:14550").unwrap(),
            Transport::Udp {
                bind: sa("0.0.0.0:14550"),
                destinations: vec![]
            }
        );
        assert_eq!(
            parse("udpout://127.0.0.1:14540").unwrap(),
            Transport::Udp {
                bind: sa("0.0.0.0:0"),
                destinations: vec![sa("127.0.0.1:14540")]
            }
        );
        assert_eq!(
            parse("tcpin://127.0.0.1:5760").unwrap(),
            Transport::TcpIn {
                listen: sa("127.0.0.1:5760")
            }
        );
        assert_eq!(
            parse("tcpout://localhost:5760").unwrap(),
            Transport::TcpOut {
                connect: sa("127.0.0.1:5760")
            }
        );
        assert_eq!(
            parse("serial:///dev/ttyUSB0:57600").unwrap(),
            Transport::Serial(SerialConfig {
                path: "/dev/ttyUSB0".into(),
                baud: 57600
            })
        );
        assert_eq!(
            parse("udpin:127.0.0.1:14551").unwrap(),
            parse("udpin://127.0.0.1:14551").unwrap()
        );
    }

    #[test]
    fn the_display_form_parses_back() {
        for u in [
            "udpin://0.0.0.0:14550",
            "tcpin://127.0.0.1:5760",
            "tcpout://127.0.0.1:5761",
            "serial:///dev/ttyS0:115200",
        ] {
            assert_eq!(parse(u).unwrap().to_string(), u);
        }
    }

    #[test]
    fn bad_urls_say_what_is_wrong() {
        let e = parse("http://x:1").unwrap_err().to_string();
        assert!(e.contains("expected udpin://"), "{e}");
        let e = parse("udpin://127.0.0.1").unwrap_err().to_string();
        assert!(e.contains("HOST:PORT"), "{e}");
        let e = parse("tcpout://127.0.0.1:99999").unwrap_err().to_string();
        assert!(e.contains("99999"), "{e}");
        let e = parse("serial:///dev/ttyUSB0:fast").unwrap_err().to_string();
        assert!(e.contains("fast"), "{e}");
        assert!(parse("serial:///dev/ttyUSB0").is_err());
        assert!(parse("nonsense").is_err());
    }
}
