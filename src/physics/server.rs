//! The emulator's network edge: a TCP listener or a UDP socket in front of one [`Vehicle`],
//! and the clock that drives it (real time, sped up, or lockstep).
//!
//! Each connection (TCP) gets a reader task and the socket (UDP) one, feeding the bytes they
//! read to the simulation task; it keeps the peer table ([`crate::link::PeerTable`]: a decoder
//! per peer, a UDP sender a peer once it sent a valid frame, the addresses each was heard as)
//! and alone owns the vehicle, so its outputs are ordered exactly as the vehicle produced them.
//! Each peer has a writer task framing what it is sent from its own queue. Telemetry goes to
//! every peer, answers to the peer(s) that have been heard as the target address (to all when
//! none has). A peer that cannot keep up loses messages rather than stalling the others.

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

use crate::link::{
    nodelay, Bound, Endpoint, Frame, Framer, Match, PeerRules, PeerTable, Routing, Unknown,
};
use crate::protocol::{Address, Outgoing};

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

/// A TCP connection (numbered in the order accepted) or a UDP peer (its address).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum PeerKey {
    Tcp(u64),
    Udp(SocketAddr),
}

/// Replies go to the peers heard as the target (system and component), and to every peer when
/// none has been: a client that has not spoken yet still hears the answers.
const ROUTING: Routing = Routing {
    by: Match::Address,
    unknown: Unknown::Everyone,
};

enum Event {
    /// A TCP connection, or the fixed udpout peer: a peer from the start, with its queue.
    Joined {
        peer: PeerKey,
        tx: mpsc::Sender<MavMessage>,
    },
    /// Bytes read from a connection, or a datagram from an address.
    Bytes {
        peer: PeerKey,
        bytes: Vec<u8>,
    },
    Left {
        peer: PeerKey,
    },
}

/// A bound endpoint, ready to serve a vehicle.
pub struct Server {
    bound: Bound,
}

impl Server {
    /// Binds the endpoint (port 0 picks a free port; see [`Server::local_addr`]).
    pub async fn bind(endpoint: &Endpoint) -> io::Result<Server> {
        if let Endpoint::TcpOut(_) = endpoint {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("{endpoint}: the emulator serves; use tcpin, udpin or udpout"),
            ));
        }
        Ok(Server {
            bound: endpoint.bind().await?,
        })
    }

    /// The address actually bound.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.bound.local_addr()
    }

    /// Serves `vehicle` until the socket fails; cancel by dropping the future.
    pub async fn run(self, vehicle: Vehicle, mode: TimeMode) -> io::Result<()> {
        let (events_tx, events_rx) = mpsc::channel(PEER_QUEUE);
        let ids = vehicle.ids();
        let (io_task, udp) = match self.bound {
            Bound::Tcp(listener) => (tokio::spawn(accept_tcp(listener, ids, events_tx)), None),
            Bound::Udp { socket, fixed } => {
                let socket = Arc::new(socket);
                let task = tokio::spawn(serve_udp(socket.clone(), fixed, ids, events_tx));
                (task, Some(socket))
            }
        };
        let sim = simulate(vehicle, mode, Peers::new(ids, udp), events_rx);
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
    let mut next = 0;
    loop {
        let (stream, _) = listener.accept().await?;
        let stream = nodelay(stream)?;
        let peer = PeerKey::Tcp(next);
        next += 1;
        let (tx, rx) = mpsc::channel(PEER_QUEUE);
        if events.send(Event::Joined { peer, tx }).await.is_err() {
            return Ok(());
        }
        tokio::spawn(tcp_peer(stream, peer, ids, rx, events.clone()));
    }
}

/// One connection: its bytes to the simulation task, and a writer framing what it is sent.
async fn tcp_peer(
    stream: TcpStream,
    peer: PeerKey,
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
    let mut buf = vec![0u8; 4096];
    loop {
        match rd.read(&mut buf).await {
            Ok(0) | Err(_) => break,
            Ok(n) => {
                let bytes = buf[..n].to_vec();
                if events.send(Event::Bytes { peer, bytes }).await.is_err() {
                    return;
                }
            }
        }
    }
    writer.abort();
    let _ = events.send(Event::Left { peer }).await;
}

/// The UDP socket's reader: every datagram to the simulation task, which keeps the peer table;
/// the fixed udpout peer joins first.
async fn serve_udp(
    socket: Arc<UdpSocket>,
    fixed: Option<SocketAddr>,
    ids: Address,
    events: mpsc::Sender<Event>,
) -> io::Result<()> {
    if let Some(addr) = fixed {
        let tx = udp_writer(socket.clone(), addr, ids);
        let peer = PeerKey::Udp(addr);
        if events.send(Event::Joined { peer, tx }).await.is_err() {
            return Ok(());
        }
    }
    let mut buf = vec![0u8; 65_536];
    loop {
        let (n, addr) = socket.recv_from(&mut buf).await?;
        let bytes = buf[..n].to_vec();
        let peer = PeerKey::Udp(addr);
        if events.send(Event::Bytes { peer, bytes }).await.is_err() {
            return Ok(());
        }
    }
}

/// The writer of one UDP peer: its queue, framed one frame per datagram (every MAVLink UDP
/// client reads that).
fn udp_writer(socket: Arc<UdpSocket>, addr: SocketAddr, ids: Address) -> mpsc::Sender<MavMessage> {
    let (tx, mut rx) = mpsc::channel::<MavMessage>(PEER_QUEUE);
    tokio::spawn(async move {
        let mut framer = Framer::new(ids.0, ids.1);
        while let Some(msg) = rx.recv().await {
            if socket.send_to(&framer.frame(&msg), addr).await.is_err() {
                break;
            }
        }
    });
    tx
}

/// The peers ([`PeerTable`]: who is one, what each sent, where answers go) and each one's
/// queue, owned by the simulation task.
struct Peers {
    table: PeerTable<PeerKey>,
    queues: BTreeMap<PeerKey, mpsc::Sender<MavMessage>>,
    ids: Address,
    /// The UDP socket, to start the writer of a peer heard on it.
    udp: Option<Arc<UdpSocket>>,
}

impl Peers {
    fn new(ids: Address, udp: Option<Arc<UdpSocket>>) -> Peers {
        Peers {
            table: PeerTable::new(PeerRules::OPEN),
            queues: BTreeMap::new(),
            ids,
            udp,
        }
    }

    fn join(&mut self, peer: PeerKey, tx: mpsc::Sender<MavMessage>) {
        self.table.join(peer);
        self.queues.insert(peer, tx);
    }

    fn leave(&mut self, peer: PeerKey) {
        self.table.leave(&peer);
        self.queues.remove(&peer);
    }

    /// The messages in `bytes` from `peer`, with their senders; `joined` when the sender
    /// became a peer with them (a UDP sender of valid MAVLink, which gets a writer now).
    fn receive(&mut self, peer: PeerKey, bytes: &[u8]) -> (Vec<(Address, MavMessage)>, bool) {
        // Only what the dialect decodes makes a peer or is handled.
        let got = self
            .table
            .receive(peer, bytes, std::time::Instant::now(), |f| {
                matches!(f, Frame::Message(..))
            });
        if let (true, PeerKey::Udp(addr), Some(socket)) = (got.joined, peer, &self.udp) {
            let tx = udp_writer(socket.clone(), addr, self.ids);
            self.queues.insert(peer, tx);
        }
        let msgs = got
            .frames
            .into_iter()
            .filter_map(|f| match f {
                Frame::Message(h, m, _) => Some(((h.system_id as u8, h.component_id), m)),
                Frame::Undecoded(_) => None,
            })
            .collect();
        (msgs, got.joined)
    }

    fn send_to(&self, peer: PeerKey, out: impl IntoIterator<Item = Outgoing>) {
        if let Some(tx) = self.queues.get(&peer) {
            for o in out {
                // A full queue drops the message, like an overrun serial link.
                let _ = tx.try_send(o.msg);
            }
        }
    }

    fn route(&self, out: impl IntoIterator<Item = Outgoing>) {
        for o in out {
            for peer in self.table.route(o.target, ROUTING) {
                if let Some(tx) = self.queues.get(&peer) {
                    let _ = tx.try_send(o.msg.clone());
                }
            }
        }
    }
}

async fn simulate(
    mut vehicle: Vehicle,
    mode: TimeMode,
    mut router: Peers,
    mut events: mpsc::Receiver<Event>,
) {
    let lockstep = match mode {
        TimeMode::Lockstep { period_s } => Some(Lockstep::new(period_s, vehicle.step_us())),
        TimeMode::RealTime { .. } => None,
    };
    let speedup = match mode {
        TimeMode::RealTime { speedup } if speedup.is_finite() && speedup > 0.0 => speedup,
        _ => 1.0,
    };
    let mut ticker = tokio::time::interval(TICK);
    ticker.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let (wall0, sim0) = (Instant::now(), vehicle.time_us());
    loop {
        tokio::select! {
            ev = events.recv() => {
                let Some(ev) = ev else { return };
                match ev {
                    Event::Joined { peer, tx } => {
                        router.join(peer, tx);
                        hello(&mut vehicle, &router, lockstep.is_some(), peer);
                    }
                    Event::Left { peer } => router.leave(peer),
                    Event::Bytes { peer, bytes } => {
                        let (msgs, joined) = router.receive(peer, &bytes);
                        if joined {
                            hello(&mut vehicle, &router, lockstep.is_some(), peer);
                        }
                        for (from, msg) in msgs {
                            match (lockstep, Marker::parse(&msg)) {
                                (Some(ls), Some(marker)) => {
                                    on_marker(&mut vehicle, &router, &ls, peer, &marker);
                                }
                                _ => router.route(vehicle.handle(from, &msg)),
                            }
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

/// What a new peer is sent first: the vehicle's state, and in lockstep the marker to answer.
fn hello(vehicle: &mut Vehicle, router: &Peers, lockstep: bool, peer: PeerKey) {
    let mut hello = vehicle.snapshot();
    if lockstep {
        let marker = emulator_marker(vehicle.since_boot_us()).message();
        hello.push(Outgoing::broadcast(marker));
    }
    router.send_to(peer, hello);
}

/// Markers carry the flight controller's time since boot, as all its telemetry does, so that
/// a companion reads one clock (a reboot sets both back to 0).
fn on_marker(vehicle: &mut Vehicle, router: &Peers, ls: &Lockstep, peer: PeerKey, m: &Marker) {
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
