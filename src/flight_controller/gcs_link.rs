//! The GCS link's socket: UDP, with a table of peers ([`crate::link::PeerTable`], which holds
//! the rules): each peer has its own parse buffer, a sender becomes a peer only once it has sent
//! a valid MAVLink frame, telemetry goes to every live peer, replies go to the peers heard as
//! the system that asked, and peers silent for [`PEER_TIMEOUT`] expire. `udpout:HOST:PORT` (the
//! default, 127.0.0.1:14550 where QGC and pymavlink listen) adds one fixed peer that always
//! receives telemetry, and the replies for a system no peer has. The same link serves as the
//! companion port of `sailmpc sim`.
//!
//! With MAVLink 2 signing on, every frame passes [`GcsSigning`] first (see there for the rules):
//! refused messages are dropped and counted, SETUP_SIGNING is consumed here, and every frame
//! sent is signed. A sender becomes a peer only through a message the policy let through.

use std::io;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::MavHeader;
use tokio::net::UdpSocket;

use super::gcs_signing::{GcsSigning, SigningOptions};
use crate::link::{
    Bound, Endpoint, Frame, Framer, Match, PeerRules, PeerTable, RawFrame, Routing, Unknown,
};
use crate::protocol::{Address, Outgoing};

/// How long a peer may be silent before it stops receiving telemetry.
pub const PEER_TIMEOUT: Duration = Duration::from_secs(30);

/// The link's peer rules: any number of ground stations, the silent forgotten.
const RULES: PeerRules = PeerRules {
    expiry: Some(PEER_TIMEOUT),
    most: usize::MAX,
};

/// Replies go by target system (every ground station of that system hears them, as on
/// ArduPilot); one for a system no peer has goes to the fixed udpout target, if any.
const ROUTING: Routing = Routing {
    by: Match::System,
    unknown: Unknown::Joined,
};

/// The ground-station UDP link.
pub struct GcsLink {
    socket: UdpSocket,
    /// The peers; the fixed udpout target is joined from the start.
    peers: PeerTable<SocketAddr>,
    framer: Framer,
    signing: GcsSigning,
    buf: Vec<u8>,
    /// Datagrams that held no valid MAVLink frame.
    pub junk: u64,
    /// Valid frames the dialect could not decode, waiting for `take_undecoded`.
    undecoded: Vec<RawFrame>,
}

impl Drop for GcsLink {
    fn drop(&mut self) {
        // At exit the outgoing timestamp is stored once more (it is also stored ahead).
        self.signing.close();
    }
}

impl GcsLink {
    /// Opens the link as `own` on `endpoint` (udpin or udpout), unsigned.
    pub async fn bind(endpoint: &Endpoint, own: Address) -> io::Result<GcsLink> {
        Self::bind_signed(endpoint, own, SigningOptions::default(), None).await
    }

    /// Opens the link with signing set up by `signing`, its key and timestamps kept in
    /// `state_dir` (None: nothing persists).
    pub async fn bind_signed(
        endpoint: &Endpoint,
        own: Address,
        signing: SigningOptions,
        state_dir: Option<&std::path::Path>,
    ) -> io::Result<GcsLink> {
        let signing = GcsSigning::new(own, signing, state_dir)
            .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e.to_string()))?;
        let refused = || {
            io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("GCS link {endpoint}: use udpin:HOST:PORT or udpout:HOST:PORT"),
            )
        };
        if !matches!(endpoint, Endpoint::UdpIn(_) | Endpoint::UdpOut(_)) {
            return Err(refused());
        }
        let Bound::Udp { socket, fixed } = endpoint.bind().await? else {
            return Err(refused());
        };
        let mut peers = PeerTable::new(RULES);
        if let Some(f) = fixed {
            peers.join(f);
        }
        Ok(GcsLink {
            socket,
            peers,
            framer: Framer::new(own.0, own.1),
            signing,
            buf: vec![0; 65536],
            junk: 0,
            undecoded: Vec::new(),
        })
    }

    /// The local address the socket is bound to.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Whether a live peer has sent as `id` (system, component).
    pub fn has_heard(&self, id: Address) -> bool {
        self.peers.has_heard(id)
    }

    /// Passes on messages from another link with their senders' headers (signed, when
    /// signing is on): a targeted one to the peers that have its target system (or the fixed
    /// target when none has), the others to every peer.
    pub async fn forward(&mut self, msgs: &[(MavHeader, MavMessage)]) -> io::Result<Vec<Vec<u8>>> {
        let frames = msgs
            .iter()
            .map(|(header, msg)| {
                let target = super::routing::target_of(msg).map_or(0, |(s, _)| s);
                (Framer::frame_as(*header, msg), target)
            })
            .collect();
        Ok(self.send_frames(frames).await)
    }

    /// Number of live peers (not counting a fixed udpout target that has not spoken).
    pub fn peers(&self) -> usize {
        self.peers.heard()
    }

    /// Waits for one datagram and returns the messages in it with their senders' headers.
    /// Cancel-safe: nothing is lost if the future is dropped while waiting.
    pub async fn recv(&mut self) -> io::Result<Vec<(MavHeader, MavMessage)>> {
        let (n, from) = self.socket.recv_from(&mut self.buf).await?;
        let sender = from.to_string();
        let signing = &mut self.signing;
        // A sender becomes a peer only through a message the signing policy let through.
        let got = self
            .peers
            .receive(from, &self.buf[..n], Instant::now(), |frame| match frame {
                Frame::Message(h, m, bytes) => signing.admit(h, m, bytes, &sender),
                // A frame the dialect cannot decode gives the signing policy nothing to judge:
                // with signing on it is dropped, like any other unvetted message.
                Frame::Undecoded(_) => !signing.enabled(),
            });
        self.signing.after_datagram();
        if got.valid == 0 {
            self.junk += 1;
        }
        let mut msgs = Vec::new();
        for frame in got.frames {
            match frame {
                Frame::Message(h, m, _) => msgs.push((h, m)),
                Frame::Undecoded(r) => self.undecoded.push(r),
            }
        }
        Ok(msgs)
    }

    /// Valid frames from the last `recv`s that the dialect could not decode.
    pub fn take_undecoded(&mut self) -> Vec<RawFrame> {
        std::mem::take(&mut self.undecoded)
    }

    /// Sends a COMMAND_ACK for a command number the dialect does not name to the peer `to`.
    pub async fn send_raw_ack(
        &mut self,
        command: u16,
        result: mavlink::dialects::ardupilotmega::MavResult,
        to: Address,
    ) -> io::Result<Vec<u8>> {
        let bytes = self.framer.command_ack_raw(command, result, to);
        // Only to a peer heard as that system: not the fixed target, which did not ask.
        let only_heard = Routing {
            unknown: Unknown::Nobody,
            ..ROUTING
        };
        for t in self.peers.route((to.0, 0), only_heard) {
            let _ = self.socket.send_to(&bytes, t).await;
        }
        Ok(bytes)
    }

    /// Sends each message: to the peers that have the target address, or to every live peer
    /// (and the fixed target) when it is broadcast. Returns the encoded frames, for the tlog.
    pub async fn send(&mut self, out: &[Outgoing]) -> io::Result<Vec<Vec<u8>>> {
        let frames = out
            .iter()
            .map(|o| (self.framer.frame(&o.msg), o.target.0))
            .collect();
        Ok(self.send_frames(frames).await)
    }

    /// Signs and sends each frame to the live peers that have its target system (0: every
    /// peer), or to the fixed target when it is for everyone or no peer has it. Returns the
    /// frames as sent.
    async fn send_frames(&mut self, frames: Vec<(Vec<u8>, u8)>) -> Vec<Vec<u8>> {
        self.peers.expire(Instant::now());
        self.signing.before_send(frames.len());
        let mut sent = Vec::with_capacity(frames.len());
        for (mut bytes, target) in frames {
            self.signing.sign(&mut bytes);
            for t in self.peers.route((target, 0), ROUTING) {
                // A GCS that went away makes the OS report an error on the next send; that must
                // not stop the telemetry to the others.
                let _ = self.socket.send_to(&bytes, t).await;
            }
            sent.push(bytes);
        }
        sent
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::Decoder;
    use mavlink::dialects::ardupilotmega::HEARTBEAT_DATA;

    const WAIT: Duration = Duration::from_secs(5);

    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
    }

    /// What `socket` receives within `wait`, decoded.
    async fn heard(socket: &UdpSocket, wait: Duration) -> Vec<MavMessage> {
        let mut buf = vec![0u8; 2048];
        let mut out = Vec::new();
        let mut d = Decoder::new();
        while let Ok(Ok((n, _))) = tokio::time::timeout(wait, socket.recv_from(&mut buf)).await {
            d.push(&buf[..n]);
            while let Some((_, m)) = d.next_message() {
                out.push(m);
            }
        }
        out
    }

    #[tokio::test]
    async fn telemetry_reaches_the_fixed_target_and_replies_the_system_that_asked() {
        let fixed = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        let endpoint: Endpoint = format!("udpout:{}", fixed.local_addr().expect("addr"))
            .parse()
            .expect("endpoint");
        let mut link = GcsLink::bind(&endpoint, (1, 1)).await.expect("link");
        assert_eq!(link.peers(), 0, "the fixed target has not spoken");
        let to = link.local_addr().expect("addr").port();
        let gcs = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        let junk = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        junk.send_to(b"not mavlink", ("127.0.0.1", to))
            .await
            .expect("send");
        assert!(link.recv().await.expect("recv").is_empty());
        assert_eq!((link.junk, link.peers()), (1, 0));
        gcs.send_to(
            &Framer::new(255, 190).frame(&heartbeat()),
            ("127.0.0.1", to),
        )
        .await
        .expect("send");
        let msgs = tokio::time::timeout(WAIT, link.recv())
            .await
            .expect("in time");
        assert_eq!(msgs.expect("recv").len(), 1);
        assert!(link.has_heard((255, 190)) && link.peers() == 1);
        let out = [
            Outgoing::broadcast(heartbeat()),
            Outgoing {
                target: (255, 190),
                msg: heartbeat(),
            },
            Outgoing {
                target: (77, 1),
                msg: heartbeat(),
            },
        ];
        link.send(&out).await.expect("send");
        let short = Duration::from_millis(300);
        // The ground station: the broadcast and its reply; the fixed target: the broadcast and
        // the reply for a system no one has; the junk sender: nothing.
        assert_eq!(heard(&gcs, short).await.len(), 2);
        assert_eq!(heard(&fixed, short).await.len(), 2);
        assert!(heard(&junk, short).await.is_empty());
    }
}
