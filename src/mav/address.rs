//! Connection strings: the `mavlink` crate's forms (`serial:/dev/serial0:921600`,
//! `udpin:0.0.0.0:14540`, `udpout:HOST:PORT`, `tcpout:HOST:PORT`, `tcpin:…`)
//! and MAVSDK-style URLs mapped onto them (`serial:///dev/ttyAMA0:921600`,
//! `udp://:14540` to listen, `udpout://HOST:PORT`, `tcp://HOST:PORT`).

/// How a link reaches the autopilot.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Transport {
    Serial,
    UdpIn,
    UdpOut,
    TcpOut,
    TcpIn,
}

/// A checked connection address.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Address {
    pub transport: Transport,
    /// The form the `mavlink` crate accepts.
    pub mavlink: String,
}

impl Address {
    /// Whether a silent link should be dropped and re-opened (a socket or
    /// device that can go stale) rather than just waited on (UDP listening).
    pub fn reconnects(&self) -> bool {
        !matches!(self.transport, Transport::UdpIn)
    }
}

fn host_port(s: &str, what: &str, whole: &str) -> Result<(String, u16), String> {
    let (host, port) =
        s.rsplit_once(':').ok_or_else(|| format!("'{whole}': {what} needs HOST:PORT"))?;
    let port: u16 =
        port.parse().map_err(|_| format!("'{whole}': port '{port}' is not a number 1–65535"))?;
    if port == 0 {
        return Err(format!("'{whole}': port 0 is not valid"));
    }
    let host = if host.is_empty() { "0.0.0.0".to_string() } else { host.to_string() };
    Ok((host, port))
}

/// Parses and checks a connection string.
pub fn parse_address(s: &str) -> Result<Address, String> {
    let s = s.trim();
    let (scheme, rest) = s.split_once(':').ok_or_else(|| {
        format!("'{s}' is not a connection string: use serial:/dev/serial0:921600, udpin:0.0.0.0:14540, udpout:HOST:PORT or tcpout:HOST:PORT")
    })?;
    let rest = rest.strip_prefix("//").unwrap_or(rest);
    match scheme {
        "serial" => {
            let (path, baud) = rest.rsplit_once(':').ok_or_else(|| {
                format!("'{s}': serial needs DEVICE:BAUD, e.g. serial:/dev/serial0:921600")
            })?;
            let baud: u32 =
                baud.parse().map_err(|_| format!("'{s}': baud rate '{baud}' is not a number"))?;
            if path.is_empty() || baud == 0 {
                return Err(format!("'{s}': serial needs a device path and a baud rate"));
            }
            Ok(Address { transport: Transport::Serial, mavlink: format!("serial:{path}:{baud}") })
        }
        "udpin" | "udp" => {
            let (h, p) = host_port(rest, "udpin", s)?;
            Ok(Address { transport: Transport::UdpIn, mavlink: format!("udpin:{h}:{p}") })
        }
        "udpout" => {
            let (h, p) = host_port(rest, "udpout", s)?;
            Ok(Address { transport: Transport::UdpOut, mavlink: format!("udpout:{h}:{p}") })
        }
        "tcpout" | "tcp" => {
            let (h, p) = host_port(rest, "tcpout", s)?;
            Ok(Address { transport: Transport::TcpOut, mavlink: format!("tcpout:{h}:{p}") })
        }
        "tcpin" => {
            let (h, p) = host_port(rest, "tcpin", s)?;
            Ok(Address { transport: Transport::TcpIn, mavlink: format!("tcpin:{h}:{p}") })
        }
        other => Err(format!(
            "'{s}': unknown transport '{other}': use serial, udpin, udpout, tcpout or tcpin"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn native_and_mavsdk_forms() {
        assert_eq!(
            parse_address("serial:/dev/serial0:921600").unwrap().mavlink,
            "serial:/dev/serial0:921600"
        );
        assert_eq!(
            parse_address("serial:///dev/ttyAMA0:57600").unwrap().mavlink,
            "serial:/dev/ttyAMA0:57600"
        );
        assert_eq!(parse_address("udp://:14540").unwrap().mavlink, "udpin:0.0.0.0:14540");
        assert_eq!(parse_address("udpin:0.0.0.0:14550").unwrap().transport, Transport::UdpIn);
        assert_eq!(parse_address("tcp://127.0.0.1:5760").unwrap().mavlink, "tcpout:127.0.0.1:5760");
        assert!(!parse_address("udp://:14540").unwrap().reconnects());
        assert!(parse_address("tcpout:127.0.0.1:5760").unwrap().reconnects());
        assert!(parse_address("tcpout:localhost").unwrap_err().contains("HOST:PORT"));
        assert!(parse_address("tcpout:h:99999").unwrap_err().contains("not a number"));
        assert!(parse_address("serial:/dev/x:fast").unwrap_err().contains("baud"));
        assert!(parse_address("bluetooth:x:1").unwrap_err().contains("unknown transport"));
        assert!(parse_address("nonsense").unwrap_err().contains("not a connection string"));
    }
}
