//! Endpoint strings in the MAVProxy / ArduPilot SITL style: `tcpin:HOST:PORT` (listen for TCP
//! clients), `tcpout:HOST:PORT` (connect to a TCP server, as the companion does to ArduPilot
//! SITL's 5760), `udpin:HOST:PORT` (listen for UDP peers), `udpout:HOST:PORT` (send to one peer).

use std::fmt;
use std::str::FromStr;

/// Where a MAVLink link listens or sends.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// Listen for TCP connections on `host:port`.
    TcpIn(String),
    /// Connect to a TCP server at `host:port`.
    TcpOut(String),
    /// Listen for UDP datagrams on `host:port`; every sender becomes a peer.
    UdpIn(String),
    /// Send UDP datagrams to `host:port` (and read its answers) from an ephemeral port.
    UdpOut(String),
}

/// Why an endpoint string was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("endpoint `{0}`: expected tcpin:HOST:PORT, tcpout:HOST:PORT, udpin:HOST:PORT or udpout:HOST:PORT")]
pub struct EndpointError(String);

impl Endpoint {
    /// The `host:port` part.
    pub fn address(&self) -> &str {
        match self {
            Endpoint::TcpIn(a) | Endpoint::TcpOut(a) | Endpoint::UdpIn(a) | Endpoint::UdpOut(a) => {
                a
            }
        }
    }
}

impl FromStr for Endpoint {
    type Err = EndpointError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = || EndpointError(s.to_string());
        let (scheme, address) = s.split_once(':').ok_or_else(err)?;
        // A port is required: binding to a default port silently would surprise.
        let (host, port) = address.rsplit_once(':').ok_or_else(err)?;
        if host.is_empty() || port.parse::<u16>().is_err() {
            return Err(err());
        }
        let address = address.to_string();
        match scheme {
            "tcpin" => Ok(Endpoint::TcpIn(address)),
            "tcpout" => Ok(Endpoint::TcpOut(address)),
            "udpin" => Ok(Endpoint::UdpIn(address)),
            "udpout" => Ok(Endpoint::UdpOut(address)),
            _ => Err(err()),
        }
    }
}

impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let scheme = match self {
            Endpoint::TcpIn(_) => "tcpin",
            Endpoint::TcpOut(_) => "tcpout",
            Endpoint::UdpIn(_) => "udpin",
            Endpoint::UdpOut(_) => "udpout",
        };
        write!(f, "{scheme}:{}", self.address())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_four_schemes() {
        let tcp: Endpoint = "tcpin:127.0.0.1:5760".parse().expect("tcp");
        assert_eq!(tcp, Endpoint::TcpIn("127.0.0.1:5760".into()));
        assert_eq!(tcp.to_string(), "tcpin:127.0.0.1:5760");
        let out: Endpoint = "tcpout:127.0.0.1:5760".parse().expect("tcpout");
        assert_eq!(out, Endpoint::TcpOut("127.0.0.1:5760".into()));
        assert_eq!(out.to_string(), "tcpout:127.0.0.1:5760");
        assert_eq!(out.address(), "127.0.0.1:5760");
        assert_eq!(
            "udpin:0.0.0.0:14550".parse::<Endpoint>(),
            Ok(Endpoint::UdpIn("0.0.0.0:14550".into()))
        );
        assert_eq!(
            "udpout:localhost:14550".parse::<Endpoint>(),
            Ok(Endpoint::UdpOut("localhost:14550".into()))
        );
    }

    #[test]
    fn refuses_malformed_strings() {
        for bad in [
            "tcp:127.0.0.1:5760",
            "tcpin:127.0.0.1",
            "tcpin::5760",
            "tcpout:127.0.0.1",
            "tcpin:127.0.0.1:99999",
            "5760",
        ] {
            assert!(bad.parse::<Endpoint>().is_err(), "{bad}");
        }
    }
}
