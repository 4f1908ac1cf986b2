//! Endpoint strings in the MAVProxy / ArduPilot SITL style: `tcpin:HOST:PORT` (listen for TCP
//! clients), `tcpout:HOST:PORT` (connect to a TCP server, as the companion does to ArduPilot
//! SITL's 5760), `udpin:HOST:PORT` (listen for UDP peers), `udpout:HOST:PORT` (send to one peer);
//! and opening them, in one place for every socket edge: [`Endpoint::bind`] for the listening
//! kinds and UDP, [`Endpoint::connect`] for tcpout. What comes through is the business of
//! [`super::peers`].

use std::fmt;
use std::io;
use std::net::SocketAddr;
use std::str::FromStr;
use std::time::Duration;

use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio::time::Instant;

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

/// An endpoint bound: a TCP listener, or a UDP socket with the peer it sends to from the start.
pub enum Bound {
    /// tcpin: accept connections (see [`nodelay`]).
    Tcp(TcpListener),
    /// udpin (no fixed peer: peers are those heard) or udpout (`fixed`, from an ephemeral port).
    Udp {
        /// The socket.
        socket: UdpSocket,
        /// udpout's target.
        fixed: Option<SocketAddr>,
    },
}

impl Bound {
    /// The address actually bound (port 0 picks a free one).
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        match self {
            Bound::Tcp(l) => l.local_addr(),
            Bound::Udp { socket, .. } => socket.local_addr(),
        }
    }
}

impl Endpoint {
    /// Binds tcpin, udpin or udpout; tcpout is refused ([`Endpoint::connect`] is its opening).
    pub async fn bind(&self) -> io::Result<Bound> {
        match self {
            Endpoint::TcpIn(addr) => Ok(Bound::Tcp(TcpListener::bind(addr.as_str()).await?)),
            Endpoint::UdpIn(addr) => Ok(Bound::Udp {
                socket: UdpSocket::bind(addr.as_str()).await?,
                fixed: None,
            }),
            Endpoint::UdpOut(addr) => {
                let target = tokio::net::lookup_host(addr.as_str())
                    .await?
                    .next()
                    .ok_or_else(|| {
                        io::Error::new(io::ErrorKind::NotFound, format!("no address for {addr}"))
                    })?;
                // The same family as the target, or the kernel refuses to send there.
                let any: SocketAddr = if target.is_ipv4() {
                    ([0, 0, 0, 0], 0).into()
                } else {
                    ([0u16; 8], 0).into()
                };
                Ok(Bound::Udp {
                    socket: UdpSocket::bind(any).await?,
                    fixed: Some(target),
                })
            }
            Endpoint::TcpOut(_) => Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("{self}: a tcpout endpoint connects, it does not bind"),
            )),
        }
    }

    /// Connects a tcpout endpoint, trying again every `retry` until `deadline` (the server may
    /// not be up yet); the last failure when it runs out. Other kinds are refused.
    pub async fn connect(&self, deadline: Instant, retry: Duration) -> io::Result<TcpStream> {
        let Endpoint::TcpOut(addr) = self else {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("{self}: only a tcpout endpoint connects"),
            ));
        };
        let mut last = io::Error::new(io::ErrorKind::TimedOut, "timed out");
        loop {
            match tokio::time::timeout_at(deadline, TcpStream::connect(addr.as_str())).await {
                Ok(Ok(stream)) => return nodelay(stream),
                Ok(Err(e)) => last = e,
                Err(_) => return Err(last),
            }
            if Instant::now() + retry >= deadline {
                return Err(last);
            }
            tokio::time::sleep(retry).await;
        }
    }
}

/// A TCP stream with Nagle's algorithm off: MAVLink is many small frames (telemetry, commands,
/// lockstep markers), and holding them back to batch them adds latency to each.
pub fn nodelay(stream: TcpStream) -> io::Result<TcpStream> {
    stream.set_nodelay(true)?;
    Ok(stream)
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

    #[tokio::test]
    async fn binds_the_listening_kinds_and_connects_tcpout() {
        let tcp: Endpoint = "tcpin:127.0.0.1:0".parse().expect("tcpin");
        let Bound::Tcp(listener) = tcp.bind().await.expect("bind") else {
            panic!("tcpin is a listener");
        };
        let port = listener.local_addr().expect("addr").port();
        let out: Endpoint = format!("tcpout:127.0.0.1:{port}").parse().expect("tcpout");
        assert!(out.bind().await.is_err(), "tcpout does not bind");
        let deadline = Instant::now() + Duration::from_secs(5);
        let stream = out
            .connect(deadline, Duration::from_millis(50))
            .await
            .expect("connect");
        assert!(stream.nodelay().expect("nodelay"));
        assert!(
            tcp.connect(deadline, Duration::ZERO).await.is_err(),
            "tcpin does not connect"
        );
        let udp: Endpoint = "udpin:127.0.0.1:0".parse().expect("udpin");
        let Bound::Udp { socket, fixed } = udp.bind().await.expect("bind") else {
            panic!("udpin is a socket");
        };
        assert_eq!(fixed, None);
        let target = socket.local_addr().expect("addr");
        let to: Endpoint = format!("udpout:{target}").parse().expect("udpout");
        let bound = to.bind().await.expect("bind");
        assert_ne!(bound.local_addr().expect("addr").port(), 0);
        let Bound::Udp { fixed, .. } = bound else {
            panic!("udpout is a socket");
        };
        assert_eq!(fixed, Some(target));
    }

    #[tokio::test]
    async fn a_tcpout_that_nobody_answers_fails_by_its_deadline() {
        let port = {
            let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
            l.local_addr().expect("addr").port()
        };
        let out: Endpoint = format!("tcpout:127.0.0.1:{port}").parse().expect("tcpout");
        let started = Instant::now();
        let deadline = started + Duration::from_millis(300);
        assert!(out
            .connect(deadline, Duration::from_millis(50))
            .await
            .is_err());
        assert!(started.elapsed() < Duration::from_secs(2));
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
