//! Link addresses as MAVLink tools write them: `udpin:HOST:PORT`, `udpout:HOST:PORT`,
//! `tcpout:HOST:PORT`, `tcpin:HOST:PORT`, `serial:DEVICE:BAUD`. Parsing only; the
//! transports behind them are `groundlink::transport`.

use std::fmt;

/// Where a MAVLink link goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkAddress {
    /// Listen on HOST:PORT and answer whoever sends (PX4 SITL's side of 14540).
    UdpIn { host: String, port: u16 },
    /// Send to HOST:PORT from an ephemeral port.
    UdpOut { host: String, port: u16 },
    /// Connect to a MAVLink TCP server at HOST:PORT (and again when it drops).
    TcpOut { host: String, port: u16 },
    /// Listen on HOST:PORT for one TCP client at a time.
    TcpIn { host: String, port: u16 },
    /// A serial device at a baud rate.
    Serial { device: String, baud: u32 },
}

/// Why an address string is not usable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "link address `{text}`: {reason}; use udpin:HOST:PORT, udpout:HOST:PORT, tcpout:HOST:PORT, tcpin:HOST:PORT or serial:DEVICE:BAUD"
)]
pub struct AddressError {
    pub text: String,
    pub reason: String,
}

impl std::str::FromStr for LinkAddress {
    type Err = AddressError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let err = |reason: &str| AddressError { text: text.into(), reason: reason.into() };
        let (scheme, rest) = text.split_once(':').ok_or_else(|| err("missing the scheme"))?;
        let (head, tail) = rest.rsplit_once(':').ok_or_else(|| err("missing the port or baud rate"))?;
        if head.is_empty() {
            return Err(err("missing the host or device"));
        }
        match scheme {
            "udpin" | "udpout" | "udp" | "tcpout" | "tcp" | "tcpin" => {
                let port: u16 = tail.parse().map_err(|_| err("the port must be a number 0..=65535"))?;
                let host = head.to_string();
                // `udp:` and `tcp:` are the older spellings (MAVProxy, pymavlink) of
                // `udpin:` and `tcpout:`.
                Ok(match scheme {
                    "udpout" => LinkAddress::UdpOut { host, port },
                    "tcpout" | "tcp" => LinkAddress::TcpOut { host, port },
                    "tcpin" => LinkAddress::TcpIn { host, port },
                    _ => LinkAddress::UdpIn { host, port },
                })
            }
            "serial" => {
                let baud: u32 = tail.parse().map_err(|_| err("the baud rate must be a number"))?;
                if baud == 0 {
                    return Err(err("the baud rate must be positive"));
                }
                Ok(LinkAddress::Serial { device: head.into(), baud })
            }
            other => Err(err(&format!("unknown scheme `{other}`"))),
        }
    }
}

impl fmt::Display for LinkAddress {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkAddress::UdpIn { host, port } => write!(f, "udpin:{host}:{port}"),
            LinkAddress::UdpOut { host, port } => write!(f, "udpout:{host}:{port}"),
            LinkAddress::TcpOut { host, port } => write!(f, "tcpout:{host}:{port}"),
            LinkAddress::TcpIn { host, port } => write!(f, "tcpin:{host}:{port}"),
            LinkAddress::Serial { device, baud } => write!(f, "serial:{device}:{baud}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_form_and_round_trips() {
        for (text, want) in [
            ("udpin:0.0.0.0:14540", LinkAddress::UdpIn { host: "0.0.0.0".into(), port: 14540 }),
            ("udpout:127.0.0.1:14580", LinkAddress::UdpOut { host: "127.0.0.1".into(), port: 14580 }),
            ("tcpout:192.168.1.4:5760", LinkAddress::TcpOut { host: "192.168.1.4".into(), port: 5760 }),
            ("tcpin:0.0.0.0:5760", LinkAddress::TcpIn { host: "0.0.0.0".into(), port: 5760 }),
            ("serial:/dev/ttyTHS1:921600", LinkAddress::Serial { device: "/dev/ttyTHS1".into(), baud: 921600 }),
        ] {
            let got: LinkAddress = text.parse().expect(text);
            assert_eq!(got, want);
            assert_eq!(got.to_string(), text);
        }
    }

    #[test]
    fn bad_addresses_say_what_is_wrong() {
        for (text, want) in [
            ("14540", "missing the scheme"),
            ("udpin:14540", "missing the port"),
            ("udpin::14540", "missing the host"),
            ("udpin:0.0.0.0:99999", "port must be a number"),
            ("tpc:1.2.3.4:5", "unknown scheme `tpc`"),
            ("serial:/dev/ttyUSB0:fast", "baud rate must be a number"),
        ] {
            let e = text.parse::<LinkAddress>().expect_err(text).to_string();
            assert!(e.contains(want) && e.contains("udpin:HOST:PORT"), "{text}: {e}");
        }
    }
}
