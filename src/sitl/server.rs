//! The emulator's network edge: a TCP listener or a UDP socket in front of one [`Vehicle`],
//! and the clock that drives it (real time, sped up, or lockstep).
//!
//! Each connection (TCP) or peer (UDP, one per source address that sent a valid frame) gets a
//! reader task feeding decoded messages to the simulation task and a writer task framing what
//! it is sent; the simulation task alone owns the vehicle, so its outputs are ordered exactly
//! as the vehicle produced them. Telemetry goes to every peer, answers to the peer(s) that
//! have been heard from the target address. A peer that cannot keep up loses messages
//! rather than stalling the others.

use std::collections::BTreeMap;
use std::io;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::MavMessage;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio::sync::mpsc;
use tokio::time::{Instant, MissedTickBehavior};

use crate::link::{Decoder, Endpoint, Framer};
use crate::protocol::{Address, Outgoing, BROADCAST};

use super::telemetry::status_text;
use super::vehicle::Vehicle;
use crate::protocol::lockstep::{emulator_marker, Decision, Lockstep, Marker};

/// How simulated time relates to wall time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimeMode {
    /// Simulated time runs `speedup` times as fast as the wall clock (1 = real time).
    RealTime {
        /// Ratio of simulated to wall time, > 0.
        speedup: f64,
    },
    /// Simulated time advances only on the companion's markers (see [`crate::protocol::lockstep`]).
    Lockstep {
        /// Default advance per marker, s.
        period_s: f64,
    },
}

/// Messages queued per peer before the slowest peer starts losing them.
const PEER_QUEUE: usize = 16_384;

/// Wall time between clock ticks in the real-time modes.
const TICK: Duration = Duration::from_millis(10);

type PeerId = u64;

enum Event {
    Joined {
        peer: PeerId,
        tx: mpsc::Sender<MavMessage>,
    },
    Message {
        peer: PeerId,
        from: Address,
        // Boxed: a MavMessage is large and most events in flight are messages.
        msg: Box<MavMessage>,
    },
    Left {
        peer: PeerId,
    },
}

enum Transport {
    Tcp(TcpListener),
    Udp {
        socket: Arc<UdpSocket>,
        fixed_peer: Option<SocketAddr>,
    },
}

/// A bound endpoint, ready to serve a vehicle.
pub struct Server {
    transport: Transport,
}

impl Server {
    /// Binds the endpoint (port 0 picks a free port; see [`Server::local_addr`]).
    pub async fn bind(endpoint: &Endpoint) -> io::Result<Server> {
        let transport = match endpoint {
            Endpoint::TcpIn(addr) => Transport::Tcp(TcpListener::bind(addr.as_str()).await?),
            Endpoint::TcpOut(_) => {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    format!("{endpoint}: the emulator serves; use tcpin, udpin or udpout"),
                ))
            }
            Endpoint::UdpIn(addr) => Transport::Udp {
                socket: Arc::new(UdpSocket::bind(addr.as_str()).await?),
                fixed_peer: None,
            },
            Endpoint::UdpOut(addr) => {
                let peer = tokio::net::lookup_host(addr.as_str())
                    .await?
                    .next()
                    .ok_or_else(|| io::Error::other(format!("{addr}: no address")))?;
                let any: SocketAddr = if peer.is_ipv4() {
                    ([0, 0, 0, 0], 0).into()
                } else {
                    ([0u16; 8], 0).into()
                };
                Transport::Udp {
                    socket: Arc::new(UdpSocket::bind(any).await?),
                    fixed_peer: Some(peer),
                }
            }
        };
        Ok(Server { transport })
    }

    /// The address actually bound.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        match &self.transport {
            Transport::Tcp(l) => l.local_addr(),
            Transport::Udp { socket, .. } => socket.local_addr(),
        }
    }

    /// Serves `vehicle` until the socket fails; cancel by dropping the future.
    pub async fn run(self, vehicle: Vehicle, mode: TimeMode) -> io::Result<()> {
        let (events_tx, events_rx) = mpsc::channel(PEER_QUEUE);
        let ids = vehicle.ids();
        let io_task = match self.transport {
            Transport::Tcp(listener) => tokio::spawn(accept_tcp(listener, ids, events_tx)),
            Transport::Udp { socket, fixed_peer } => {
                tokio::spawn(serve_udp(socket, fixed_peer, ids, events_tx))
            }
        };
        let sim = simulate(vehicle, mode, events_rx);
        tokio::select! {
            r = io_task => r.map_err(io::Error::other)?,
            () = sim => Ok(()),
        }
    }
}

async fn accept_tcp(
    listener: TcpListener,
    ids: Address,
    events: mpsc::Sender<Event>,
) -> io::Result<()> {
    let mut next: PeerId = 0;
    loop {
        let (stream, _) = listener.accept().await?;
        // Telemetry is many small frames; batching them behind Nagle would add latency.
        stream.set_nodelay(true)?;
        let peer = next;
        next += 1;
        let (tx, rx) = mpsc::channel(PEER_QUEUE);
        if events.send(Event::Joined { peer, tx }).await.is_err() {
            return Ok(());
        }
        tokio::spawn(tcp_peer(stream, peer, ids, rx, events.clone()));
    }
}

async fn tcp_peer(
    stream: TcpStream,
    peer: PeerId,
    ids: Address,
    mut rx: mpsc::Receiver<MavMessage>,
    events: mpsc::Sender<Event>,
) {
    let (mut rd, mut wr) = stream.into_split();
    let writer = tokio::spawn(async move {
        let mut framer = Framer::new(ids.0, ids.1);
        let mut buf = Vec::new();
        while let Some(msg) = rx.recv().await {
            buf.clear();
            buf.extend(framer.frame(&msg));
            // Whatever else is queued goes out in the same write.
            while let Ok(msg) = rx.try_recv() {
                buf.extend(framer.frame(&msg));
            }
            if wr.write_all(&buf).await.is_err() {
                break;
            }
        }
    });
    let mut decoder = Decoder::new();
    let mut buf = vec![0u8; 4096];
    loop {
        match rd.read(&mut buf).await {
            Ok(0) | Err(_) => break,
            Ok(n) => {
                decoder.push(&buf[..n]);
                while let Some((h, msg)) = decoder.next_message() {
                    let from = (h.system_id as u8, h.component_id);
                    if events
                        .send(Event::Message {
                            peer,
                            from,
                            msg: Box::new(msg),
                        })
                        .await
                        .is_err()
                    {
                        return;
                    }
                }
            }
        }
    }
    writer.abort();
    let _ = events.send(Event::Left { peer }).await;
}

async fn serve_udp(
    socket: Arc<UdpSocket>,
    fixed_peer: Option<SocketAddr>,
    ids: Address,
    events: mpsc::Sender<Event>,
) -> io::Result<()> {
    let mut peers: BTreeMap<SocketAddr, (PeerId, Decoder)> = BTreeMap::new();
    let join = |addr: SocketAddr, peer: PeerId| {
        let (tx, mut rx) = mpsc::channel::<MavMessage>(PEER_QUEUE);
        let socket = socket.clone();
        tokio::spawn(async move {
            let mut framer = Framer::new(ids.0, ids.1);
            while let Some(msg) = rx.recv().await {
                // One frame per datagram: every MAVLink UDP client reads that.
                if socket.send_to(&framer.frame(&msg), addr).await.is_err() {
                    break;
                }
            }
        });
        Event::Joined { peer, tx }
    };
    if let Some(addr) = fixed_peer {
        peers.insert(addr, (0, Decoder::new()));
        if events.send(join(addr, 0)).await.is_err() {
            return Ok(());
        }
    }
    let mut buf = vec![0u8; 65_536];
    loop {
        let (n, addr) = socket.recv_from(&mut buf).await?;
        let known = peers.contains_key(&addr);
        let next = peers.len() as PeerId;
        let (peer, decoder) = peers.entry(addr).or_insert_with(|| (next, Decoder::new()));
        let peer = *peer;
        decoder.push(&buf[..n]);
        let mut msgs = Vec::new();
        while let Some((h, msg)) = decoder.next_message() {
            msgs.push(((h.system_id as u8, h.component_id), msg));
        }
        if !known {
            // Only a sender of valid MAVLink becomes a peer: junk redirects nothing.
            if msgs.is_empty() {
                peers.remove(&addr);
                continue;
            }
            if events.send(join(addr, peer)).await.is_err() {
                return Ok(());
            }
        }
        for (from, msg) in msgs {
            if events
                .send(Event::Message {
                    peer,
                    from,
                    msg: Box::new(msg),
                })
                .await
                .is_err()
            {
                return Ok(());
            }
        }
    }
}

struct Peer {
    tx: mpsc::Sender<MavMessage>,
    heard: Vec<Address>,
}

/// The peers and where each outgoing message goes.
#[derive(Default)]
struct Router {
    peers: BTreeMap<PeerId, Peer>,
}

impl Router {
    fn send_to(&self, peer: PeerId, out: impl IntoIterator<Item = Outgoing>) {
        if let Some(p) = self.peers.get(&peer) {
            for o in out {
                // A full queue drops the message, like an overrun serial link.
                let _ = p.tx.try_send(o.msg);
            }
        }
    }

    fn route(&self, out: impl IntoIterator<Item = Outgoing>) {
        for o in out {
            let addressed = |p: &&Peer| {
                p.heard.iter().any(|&(s, c)| {
                    (o.target.0 == 0 || o.target.0 == s) && (o.target.1 == 0 || o.target.1 == c)
                })
            };
            let targeted: Vec<&Peer> = if o.target == BROADCAST {
                Vec::new()
            } else {
                self.peers.values().filter(addressed).collect()
            };
            let receivers: Vec<&Peer> = if targeted.is_empty() {
                self.peers.values().collect()
            } else {
                targeted
            };
            for p in receivers {
                let _ = p.tx.try_send(o.msg.clone());
            }
        }
    }
}

async fn simulate(mut vehicle: Vehicle, mode: TimeMode, mut events: mpsc::Receiver<Event>) {
    let lockstep = match mode {
        TimeMode::Lockstep { period_s } => Some(Lockstep::new(period_s, vehicle.step_us())),
        TimeMode::RealTime { .. } => None,
    };
    let speedup = match mode {
        TimeMode::RealTime { speedup } if speedup.is_finite() && speedup > 0.0 => speedup,
        _ => 1.0,
    };
    let mut router = Router::default();
    let mut ticker = tokio::time::interval(TICK);
    ticker.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let (wall0, sim0) = (Instant::now(), vehicle.time_us());
    loop {
        tokio::select! {
            ev = events.recv() => {
                let Some(ev) = ev else { return };
                match ev {
                    Event::Joined { peer, tx } => {
                        router.peers.insert(peer, Peer { tx, heard: Vec::new() });
                        let mut hello = vehicle.snapshot();
                        if lockstep.is_some() {
                            let marker = emulator_marker(vehicle.since_boot_us()).message();
                            hello.push(Outgoing::broadcast(marker));
                        }
                        router.send_to(peer, hello);
                    }
                    Event::Left { peer } => {
                        router.peers.remove(&peer);
                    }
                    Event::Message { peer, from, msg } => {
                        if let Some(p) = router.peers.get_mut(&peer) {
                            if !p.heard.contains(&from) {
                                p.heard.push(from);
                            }
                        }
                        match (lockstep, Marker::parse(&msg)) {
                            (Some(ls), Some(marker)) => {
                                on_marker(&mut vehicle, &router, &ls, peer, &marker);
                            }
                            _ => router.route(vehicle.handle(from, &msg)),
                        }
                    }
                }
            }
            _ = ticker.tick(), if lockstep.is_none() => {
                let wall_us = wall0.elapsed().as_secs_f64() * 1e6;
                let target = sim0 + (wall_us * speedup) as u64;
                router.route(vehicle.advance_to(target));
            }
        }
    }
}

/// Markers carry the flight controller's time since boot, as all its telemetry does, so that
/// a companion reads one clock (a reboot sets both back to 0).
fn on_marker(vehicle: &mut Vehicle, router: &Router, ls: &Lockstep, peer: PeerId, m: &Marker) {
    let since_boot = vehicle.since_boot_us();
    match ls.decide(m, since_boot) {
        Decision::AdvanceTo(t) => {
            router.route(vehicle.advance_to(vehicle.time_us() + (t - since_boot)));
            let marker = emulator_marker(vehicle.since_boot_us()).message();
            router.route([Outgoing::broadcast(marker)]);
        }
        Decision::Stale => {}
        Decision::Ahead => {
            let text = format!(
                "LOCKSTEP {} ms is ahead of the clock ({} ms)",
                m.time_boot_ms,
                since_boot / 1000
            );
            // An answer from before a reboot: tell the companion the time now, so that the
            // handshake goes on from it instead of waiting for an answer that never matches.
            let marker = emulator_marker(since_boot).message();
            router.send_to(
                peer,
                [
                    Outgoing::broadcast(status_text(&text)),
                    Outgoing::broadcast(marker),
                ],
            );
        }
    }
}
