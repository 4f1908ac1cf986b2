//! The socket under a vehicle link: opening the endpoint (with [`Endpoint::connect`]'s retries
//! for tcpout, [`Endpoint::bind`] for the others, waiting for one connection on tcpin), the
//! writer task (framing, the wall-clock HEARTBEAT, the frame tap), and reading bytes through a
//! one-peer [`PeerTable`]: the vehicle is the udpout target, the TCP connection's other end, or
//! on udpin the first sender of valid MAVLink; anyone else is not read.

use super::*;
use crate::link::{nodelay, Bound, Frame, PeerRules, PeerTable};

/// Which way a frame went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// From the vehicle.
    Inbound,
    /// To the vehicle.
    Outbound,
}

/// One raw MAVLink frame as it crossed the link, for a `.tlog`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LinkFrame {
    /// Wall time, us since the Unix epoch.
    pub unix_us: u64,
    /// Which way.
    pub direction: Direction,
    /// The frame's bytes, exactly as on the wire.
    pub bytes: Vec<u8>,
}

impl LinkFrame {
    /// The frame as a `.tlog` record ([`crate::link::tlog::record`]).
    pub fn tlog_record(&self) -> Vec<u8> {
        crate::link::tlog::record(self.unix_us, &self.bytes)
    }
}

pub(super) fn unix_us_now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// The vehicle link's peer rules: one peer, the vehicle (the udpout target, the TCP
/// connection's other end, or on udpin the first sender of valid MAVLink), never forgotten.
const RULES: PeerRules = PeerRules {
    expiry: None,
    most: 1,
};

/// The reading side: the socket, the table that says whose bytes count, and what they decoded
/// to, waiting to be folded.
pub(super) struct Source {
    read: Read,
    peers: PeerTable<SocketAddr>,
    /// Tells the writer where the vehicle is once it is heard (udpin).
    announce: Option<watch::Sender<Option<SocketAddr>>>,
    decoded: VecDeque<(MavHeader, MavMessage, Vec<u8>)>,
}

enum Read {
    Tcp {
        half: OwnedReadHalf,
        /// The other end: the table's one peer.
        peer: SocketAddr,
    },
    Udp(Arc<UdpSocket>),
}

impl Source {
    fn new(read: Read, fixed: Option<SocketAddr>) -> Source {
        let mut peers = PeerTable::new(RULES);
        if let Some(f) = fixed {
            peers.join(f);
        }
        Source {
            read,
            peers,
            announce: None,
            decoded: VecDeque::new(),
        }
    }

    /// Takes what `from` sent; false when it is not the vehicle (the bytes are dropped).
    fn take(&mut self, from: SocketAddr, bytes: &[u8]) -> bool {
        let got = self
            .peers
            .receive(from, bytes, std::time::Instant::now(), |f| {
                matches!(f, Frame::Message(..))
            });
        if got.joined {
            if let Some(a) = &self.announce {
                let _ = a.send(Some(from));
            }
        }
        for f in got.frames {
            if let Frame::Message(h, m, b) = f {
                self.decoded.push_back((h, m, b));
            }
        }
        got.peer
    }
}

pub(super) enum Sink {
    Tcp(OwnedWriteHalf),
    Udp {
        socket: Arc<UdpSocket>,
        peer: watch::Receiver<Option<SocketAddr>>,
    },
}

impl Sink {
    pub(super) async fn send(&mut self, frames: &[Vec<u8>]) -> io::Result<()> {
        match self {
            Sink::Tcp(w) => w.write_all(&frames.concat()).await,
            Sink::Udp { socket, peer } => {
                // Until the vehicle has been heard (udpin) there is no one to send to.
                let Some(addr) = *peer.borrow() else {
                    return Ok(());
                };
                for f in frames {
                    socket.send_to(f, addr).await?;
                }
                Ok(())
            }
        }
    }
}

pub(super) enum Out {
    Msg(Box<MavMessage>),
    Tap(mpsc::Sender<LinkFrame>),
    /// Where sync answers go ([`super::pacing`]).
    Pacer(Arc<watch::Sender<Option<PaceAnswer>>>),
    /// A sync answer, published once everything queued before it is written.
    Answer(PaceAnswer),
}

pub(super) async fn open(
    endpoint: &Endpoint,
    timeout: Duration,
) -> Result<(Source, Sink), VehicleLinkError> {
    let name = endpoint.to_string();
    let started = Instant::now();
    let deadline = started + timeout;
    let failed = |reason: String| VehicleLinkError::Connect {
        endpoint: name.clone(),
        waited_s: started.elapsed().as_secs_f64(),
        reason,
    };
    let tcp = |stream: TcpStream| {
        let stream = nodelay(stream).map_err(|e| failed(e.to_string()))?;
        let peer = stream.peer_addr().map_err(|e| failed(e.to_string()))?;
        let (half, w) = stream.into_split();
        Ok((
            Source::new(Read::Tcp { half, peer }, Some(peer)),
            Sink::Tcp(w),
        ))
    };
    match endpoint {
        Endpoint::TcpOut(_) => match endpoint.connect(deadline, RETRY).await {
            Ok(stream) => tcp(stream),
            Err(e) => Err(failed(e.to_string())),
        },
        Endpoint::TcpIn(_) | Endpoint::UdpIn(_) | Endpoint::UdpOut(_) => {
            let bound = endpoint
                .bind()
                .await
                .map_err(|e| failed(format!("cannot listen: {e}")))?;
            match bound {
                Bound::Tcp(listener) => {
                    match tokio::time::timeout_at(deadline, listener.accept()).await {
                        Ok(Ok((stream, _))) => tcp(stream),
                        Ok(Err(e)) => Err(failed(e.to_string())),
                        Err(_) => Err(failed("the vehicle did not connect".into())),
                    }
                }
                Bound::Udp { socket, fixed } => {
                    let socket = Arc::new(socket);
                    let (announce, peer) = watch::channel(fixed);
                    let mut source = Source::new(Read::Udp(socket.clone()), fixed);
                    source.announce = Some(announce);
                    Ok((source, Sink::Udp { socket, peer }))
                }
            }
        }
    }
}

/// The writer task: frames what the link sends, adds a HEARTBEAT every wall-clock second,
/// copies the frames to the tap, and writes them, batching what is queued.
pub(super) async fn write_frames(
    mut sink: Sink,
    mut framer: Framer,
    mut rx: mpsc::UnboundedReceiver<Out>,
    dropped: Arc<AtomicU64>,
) {
    let second = Duration::from_secs(1);
    let mut beat = tokio::time::interval_at(Instant::now() + second, second);
    beat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut tap: Option<mpsc::Sender<LinkFrame>> = None;
    let mut pacer: Option<Arc<watch::Sender<Option<PaceAnswer>>>> = None;
    let mut batch: Vec<MavMessage> = Vec::new();
    loop {
        batch.clear();
        let mut answer = None;
        let mut take = |o: Out, batch: &mut Vec<MavMessage>| match o {
            Out::Tap(t) => tap = Some(t),
            Out::Msg(m) => batch.push(*m),
            Out::Pacer(p) => pacer = Some(p),
            Out::Answer(a) => answer = Some(a),
        };
        tokio::select! {
            o = rx.recv() => match o {
                None => return,
                Some(o) => take(o, &mut batch),
            },
            _ = beat.tick() => batch.push(heartbeat()),
        }
        while let Ok(o) = rx.try_recv() {
            take(o, &mut batch);
        }
        if batch.is_empty() {
            if let (Some(p), Some(a)) = (&pacer, answer) {
                p.send_replace(Some(a));
            }
            continue;
        }
        let frames: Vec<Vec<u8>> = batch.iter().map(|m| framer.frame(m)).collect();
        if let Some(t) = &tap {
            let unix_us = unix_us_now();
            for f in &frames {
                let frame = LinkFrame {
                    unix_us,
                    direction: Direction::Outbound,
                    bytes: f.clone(),
                };
                if t.try_send(frame).is_err() {
                    dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
        if sink.send(&frames).await.is_err() {
            return;
        }
        if let (Some(p), Some(a)) = (&pacer, answer) {
            p.send_replace(Some(a));
        }
    }
}

impl VehicleLink {
    pub(super) async fn next_message(
        &mut self,
    ) -> Result<(MavHeader, MavMessage), VehicleLinkError> {
        loop {
            if let Some(m) = self.pop_decoded() {
                return Ok(m);
            }
            self.fill().await?;
        }
    }

    pub(super) fn pop_decoded(&mut self) -> Option<(MavHeader, MavMessage)> {
        let (header, msg, bytes) = self.source.decoded.pop_front()?;
        if let Some(tap) = &self.tap {
            let frame = LinkFrame {
                unix_us: unix_us_now(),
                direction: Direction::Inbound,
                bytes,
            };
            if tap.try_send(frame).is_err() {
                self.tap_dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
        Some((header, msg))
    }

    pub(super) fn io_error(&self, source: io::Error) -> VehicleLinkError {
        VehicleLinkError::Io {
            endpoint: self.endpoint.clone(),
            source,
        }
    }

    /// Waits for bytes from the vehicle and decodes them.
    pub(super) async fn fill(&mut self) -> Result<(), VehicleLinkError> {
        Self::fill_source(&mut self.source, &mut self.buf, &self.endpoint).await
    }

    /// [`Self::fill`] on the parts it needs, so that a caller can wait on something else of
    /// the link's at the same time.
    pub(super) async fn fill_source(
        source: &mut Source,
        buf: &mut [u8],
        endpoint: &str,
    ) -> Result<(), VehicleLinkError> {
        let io_error = |e: io::Error| VehicleLinkError::Io {
            endpoint: endpoint.to_string(),
            source: e,
        };
        let (n, from) = match &mut source.read {
            Read::Tcp { half, peer } => {
                let peer = *peer;
                half.readable().await.map_err(io_error)?;
                match half.try_read(buf) {
                    Ok(0) => {
                        return Err(VehicleLinkError::Closed {
                            endpoint: endpoint.to_string(),
                        })
                    }
                    Ok(n) => (n, peer),
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(()),
                    Err(e) => return Err(io_error(e)),
                }
            }
            Read::Udp(socket) => {
                let socket = socket.clone();
                socket.recv_from(buf).await.map_err(io_error)?
            }
        };
        source.take(from, &buf[..n]);
        Ok(())
    }

    /// Decodes whatever has already arrived without waiting; false when nothing had.
    pub(super) fn try_fill(&mut self) -> Result<bool, VehicleLinkError> {
        let got = match &mut self.source.read {
            Read::Tcp { half, peer } => match half.try_read(&mut self.buf) {
                Ok(0) => {
                    return Err(VehicleLinkError::Closed {
                        endpoint: self.endpoint.clone(),
                    })
                }
                Ok(n) => Some((n, *peer)),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => None,
                Err(e) => return Err(self.io_error(e)),
            },
            Read::Udp(socket) => match socket.clone().try_recv_from(&mut self.buf) {
                Ok(got) => Some(got),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => None,
                Err(e) => return Err(self.io_error(e)),
            },
        };
        match got {
            None => Ok(false),
            Some((n, from)) => {
                // A stranger's datagram still counts as something having arrived.
                self.source.take(from, &self.buf[..n]);
                Ok(true)
            }
        }
    }

    /// Reads what the kernel holds for a TCP link now, past tokio's readiness; false when
    /// there was nothing (or the link is UDP, where [`Self::try_fill`] is all there is).
    pub(super) fn read_socket_now(&mut self) -> Result<bool, VehicleLinkError> {
        use std::io::Read as _;
        let Read::Tcp { half, peer } = &mut self.source.read else {
            return Ok(false);
        };
        let peer = *peer;
        let socket = socket2::SockRef::from(half.as_ref());
        // tokio keeps the socket non-blocking: an empty one says WouldBlock.
        match (&*socket).read(&mut self.buf) {
            Ok(0) => Err(VehicleLinkError::Closed {
                endpoint: self.endpoint.clone(),
            }),
            Ok(n) => {
                self.source.take(peer, &self.buf[..n]);
                Ok(true)
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(false),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => Ok(true),
            Err(e) => Err(self.io_error(e)),
        }
    }

    /// Folds everything already received, without waiting.
    pub(super) fn drain(&mut self) -> Result<(), VehicleLinkError> {
        for _ in 0..DRAIN_MAX {
            while let Some((h, m)) = self.pop_decoded() {
                self.absorb(h, m)?;
            }
            if !self.try_fill()? {
                break;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod peer_tests {
    use super::*;

    fn heartbeat_from(sys: u8, comp: u8) -> Vec<u8> {
        Framer::new(sys, comp).frame(&heartbeat())
    }

    async fn udp_source(
        fixed: Option<SocketAddr>,
    ) -> (Source, watch::Receiver<Option<SocketAddr>>) {
        let socket = Arc::new(UdpSocket::bind("127.0.0.1:0").await.expect("bind"));
        let (announce, peer) = watch::channel(fixed);
        let mut source = Source::new(Read::Udp(socket), fixed);
        source.announce = Some(announce);
        (source, peer)
    }

    #[tokio::test]
    async fn on_udpin_the_first_sender_of_mavlink_is_the_vehicle_and_no_one_else() {
        let (mut source, peer) = udp_source(None).await;
        let (junk, vehicle, other): (SocketAddr, SocketAddr, SocketAddr) = (
            "127.0.0.1:1001".parse().expect("addr"),
            "127.0.0.1:1002".parse().expect("addr"),
            "127.0.0.1:1003".parse().expect("addr"),
        );
        let hb = heartbeat_from(1, 1);
        // A stranger's half frame names no vehicle, and is dropped with the stranger.
        assert!(!source.take(junk, &hb[..6]));
        assert_eq!(*peer.borrow(), None, "junk names no vehicle");
        assert!(source.take(vehicle, &hb));
        assert_eq!(*peer.borrow(), Some(vehicle));
        assert_eq!(source.decoded.len(), 1, "the vehicle's first frame, whole");
        assert!(!source.take(other, &heartbeat_from(2, 1)), "one vehicle");
        assert!(!source.take(junk, &hb[6..]));
        assert_eq!(source.decoded.len(), 1);
        assert_eq!(*peer.borrow(), Some(vehicle));
    }

    #[tokio::test]
    async fn on_udpout_only_the_target_is_read() {
        let target: SocketAddr = "127.0.0.1:1002".parse().expect("addr");
        let (mut source, peer) = udp_source(Some(target)).await;
        assert!(!source.take(
            "127.0.0.1:1001".parse().expect("addr"),
            &heartbeat_from(1, 1)
        ));
        assert!(source.decoded.is_empty());
        assert!(source.take(target, b"junk"), "the target stays the vehicle");
        assert!(source.take(target, &heartbeat_from(1, 1)));
        assert_eq!(source.decoded.len(), 1);
        assert_eq!(*peer.borrow(), Some(target));
    }
}
