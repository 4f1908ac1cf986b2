//! The GCS link's socket: UDP, with a table of peers. The `mavlink` crate's own `udpin`
//! answers whoever sent the last datagram (one junk datagram redirects the telemetry) and mixes
//! peers in one buffer, so this link owns its socket and uses the crate for framing only: each
//! peer has its own parse buffer, a sender becomes a peer only once it has sent a valid MAVLink
//! frame, telemetry goes to every live peer, replies go to the peer that asked, and peers that
//! fall silent expire. `udpout:HOST:PORT` (the default, 127.0.0.1:14550 where QGC and pymavlink
//! listen) adds one fixed peer that always receives telemetry.
//!
//! With MAVLink 2 signing on, every frame passes [`GcsSigning`] first (see there for the rules):
//! refused messages are dropped and counted, SETUP_SIGNING is consumed here, and every frame
//! sent is signed. A sender becomes a peer only through a message the policy let through.

use std::collections::HashMap;
use std::io;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::MavHeader;
use tokio::net::UdpSocket;

use super::gcs_signing::{GcsSigning, SigningOptions};
use crate::link::{Decoder, Endpoint, Frame, Framer, RawFrame};
use crate::protocol::{Address, Outgoing};

/// How long a peer may be silent before it stops receiving telemetry.
pub const PEER_TIMEOUT: Duration = Duration::from_secs(30);

struct Peer {
    decoder: Decoder,
    last_heard: Instant,
    /// MAVLink addresses seen from this peer, to route replies.
    ids: Vec<Address>,
}

/// The ground-station UDP link.
pub struct GcsLink {
    socket: UdpSocket,
    fixed: Option<SocketAddr>,
    peers: HashMap<SocketAddr, Peer>,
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
        let (socket, fixed) = match endpoint {
            Endpoint::UdpIn(addr) => (UdpSocket::bind(addr).await?, None),
            Endpoint::UdpOut(addr) => {
                let target = tokio::net::lookup_host(addr.as_str())
                    .await?
                    .next()
                    .ok_or_else(|| {
                        io::Error::new(io::ErrorKind::NotFound, format!("no address for {addr}"))
                    })?;
                let local = if target.is_ipv4() {
                    "0.0.0.0:0"
                } else {
                    "[::]:0"
                };
                (UdpSocket::bind(local).await?, Some(target))
            }
            other => {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    format!("GCS link {other}: use udpin:HOST:PORT or udpout:HOST:PORT"),
                ))
            }
        };
        Ok(GcsLink {
            socket,
            fixed,
            peers: HashMap::new(),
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
        self.peers.values().any(|p| p.ids.contains(&id))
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
        self.peers.len()
    }

    /// Waits for one datagram and returns the messages in it with their senders' headers.
    /// Cancel-safe: nothing is lost if the future is dropped while waiting.
    pub async fn recv(&mut self) -> io::Result<Vec<(MavHeader, MavMessage)>> {
        let (n, from) = self.socket.recv_from(&mut self.buf).await?;
        let now = Instant::now();
        let known = self.peers.contains_key(&from);
        let mut peer = self.peers.remove(&from).unwrap_or_else(|| Peer {
            decoder: Decoder::new(),
            last_heard: now,
            ids: Vec::new(),
        });
        peer.decoder.push(&self.buf[..n]);
        let mut msgs = Vec::new();
        let (mut frames, mut undecoded) = (0, 0);
        let sender = from.to_string();
        while let Some(frame) = peer.decoder.next_frame() {
            frames += 1;
            let (header, admitted) = match &frame {
                Frame::Message(h, m, bytes) => (*h, self.signing.admit(h, m, bytes, &sender)),
                // A frame the dialect cannot decode gives the signing policy nothing to judge:
                // with signing on it is dropped, like any other unvetted message.
                Frame::Undecoded(r) => (r.header, !self.signing.enabled()),
            };
            if !admitted {
                continue;
            }
            let id = (
                u8::try_from(header.system_id).unwrap_or(0),
                header.component_id,
            );
            if !peer.ids.contains(&id) {
                peer.ids.push(id);
            }
            match frame {
                Frame::Message(h, m, _) => msgs.push((h, m)),
                Frame::Undecoded(r) => {
                    undecoded += 1;
                    self.undecoded.push(r);
                }
            }
        }
        self.signing.after_datagram();
        if frames == 0 {
            self.junk += 1;
        }
        if msgs.is_empty() && undecoded == 0 && !known {
            // A stranger that sent nothing valid (or nothing the signing policy accepts) gets
            // nothing, and no buffer kept for it.
        } else {
            if !msgs.is_empty() || undecoded > 0 {
                peer.last_heard = now;
            }
            self.peers.insert(from, peer);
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
        let targets: Vec<SocketAddr> = self
            .peers
            .iter()
            .filter(|(_, p)| p.ids.iter().any(|id| id.0 == to.0))
            .map(|(a, _)| *a)
            .collect();
        for t in targets {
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
        let now = Instant::now();
        self.peers
            .retain(|_, p| now.duration_since(p.last_heard) < PEER_TIMEOUT);
        self.signing.before_send(frames.len());
        let mut sent = Vec::with_capacity(frames.len());
        for (mut bytes, target) in frames {
            self.signing.sign(&mut bytes);
            let mut targets: Vec<SocketAddr> = self
                .peers
                .iter()
                .filter(|(_, p)| target == 0 || p.ids.iter().any(|id| id.0 == target))
                .map(|(a, _)| *a)
                .collect();
            if let Some(f) = self.fixed {
                if !targets.contains(&f) && (target == 0 || targets.is_empty()) {
                    targets.push(f);
                }
            }
            for t in targets {
                // A GCS that went away makes the OS report an error on the next send; that must
                // not stop the telemetry to the others.
                let _ = self.socket.send_to(&bytes, t).await;
            }
            sent.push(bytes);
        }
        sent
    }
}
