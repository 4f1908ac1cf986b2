//! The socket under a vehicle link: opening the endpoint (TCP out with retries, TCP in, UDP
//! in or out), the writer task (framing, the wall-clock HEARTBEAT, the frame tap), and reading
//! bytes into the decoder with UDP's peer rules.

use super::*;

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
    /// The frame as a `.tlog` record (see [`tlog_record`]).
    pub fn tlog_record(&self) -> Vec<u8> {
        tlog_record(self.unix_us, &self.bytes)
    }
}

/// A `.tlog` record as pymavlink and MAVProxy write them: the time in microseconds since the
/// Unix epoch as 8 big-endian bytes, then the raw frame.
pub fn tlog_record(unix_us: u64, frame: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(8 + frame.len());
    out.extend_from_slice(&unix_us.to_be_bytes());
    out.extend_from_slice(frame);
    out
}

pub(super) fn unix_us_now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

pub(super) enum Source {
    Tcp(OwnedReadHalf),
    Udp {
        socket: Arc<UdpSocket>,
        peer: Option<SocketAddr>,
        candidate: Option<SocketAddr>,
        announce: watch::Sender<Option<SocketAddr>>,
    },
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
        // Commands and markers are small frames; Nagle would hold them back.
        let _ = stream.set_nodelay(true);
        let (r, w) = stream.into_split();
        (Source::Tcp(r), Sink::Tcp(w))
    };
    match endpoint {
        Endpoint::TcpOut(addr) => {
            let mut last = String::from("timed out");
            loop {
                match tokio::time::timeout_at(deadline, TcpStream::connect(addr.as_str())).await {
                    Ok(Ok(stream)) => return Ok(tcp(stream)),
                    Ok(Err(e)) => last = e.to_string(),
                    Err(_) => return Err(failed(last)),
                }
                if Instant::now() + RETRY >= deadline {
                    return Err(failed(last));
                }
                tokio::time::sleep(RETRY).await;
            }
        }
        Endpoint::TcpIn(addr) => {
            let listener = TcpListener::bind(addr.as_str())
                .await
                .map_err(|e| failed(format!("cannot listen: {e}")))?;
            match tokio::time::timeout_at(deadline, listener.accept()).await {
                Ok(Ok((stream, _))) => Ok(tcp(stream)),
                Ok(Err(e)) => Err(failed(e.to_string())),
                Err(_) => Err(failed("the vehicle did not connect".into())),
            }
        }
        Endpoint::UdpIn(addr) | Endpoint::UdpOut(addr) => {
            let fixed = if let Endpoint::UdpOut(_) = endpoint {
                let peer = tokio::net::lookup_host(addr.as_str())
                    .await
                    .map_err(|e| failed(e.to_string()))?
                    .next()
                    .ok_or_else(|| failed("no address".into()))?;
                Some(peer)
            } else {
                None
            };
            let bind: SocketAddr = match fixed {
                Some(p) if p.is_ipv6() => ([0u16; 8], 0).into(),
                Some(_) => ([0, 0, 0, 0], 0).into(),
                None => addr
                    .parse()
                    .map_err(|e| failed(format!("cannot listen on {addr}: {e}")))?,
            };
            let socket = Arc::new(
                UdpSocket::bind(bind)
                    .await
                    .map_err(|e| failed(format!("cannot bind {bind}: {e}")))?,
            );
            let (announce, peer) = watch::channel(fixed);
            Ok((
                Source::Udp {
                    socket: socket.clone(),
                    peer: fixed,
                    candidate: None,
                    announce,
                },
                Sink::Udp { socket, peer },
            ))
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
    let mut batch: Vec<MavMessage> = Vec::new();
    loop {
        batch.clear();
        tokio::select! {
            o = rx.recv() => match o {
                None => return,
                Some(Out::Tap(t)) => tap = Some(t),
                Some(Out::Msg(m)) => batch.push(*m),
            },
            _ = beat.tick() => batch.push(heartbeat()),
        }
        while let Ok(o) = rx.try_recv() {
            match o {
                Out::Tap(t) => tap = Some(t),
                Out::Msg(m) => batch.push(*m),
            }
        }
        if batch.is_empty() {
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
        let (header, msg, bytes) = self.decoder.next_message_with_bytes()?;
        if let Source::Udp {
            peer,
            candidate,
            announce,
            ..
        } = &mut self.source
        {
            if peer.is_none() {
                *peer = *candidate;
                let _ = announce.send(*peer);
            }
        }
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

    /// Waits for bytes from the vehicle and buffers them.
    pub(super) async fn fill(&mut self) -> Result<(), VehicleLinkError> {
        let n = match &mut self.source {
            Source::Tcp(r) => {
                r.readable().await.map_err(|e| VehicleLinkError::Io {
                    endpoint: self.endpoint.clone(),
                    source: e,
                })?;
                match r.try_read(&mut self.buf) {
                    Ok(0) => {
                        return Err(VehicleLinkError::Closed {
                            endpoint: self.endpoint.clone(),
                        })
                    }
                    Ok(n) => n,
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(()),
                    Err(e) => return Err(self.io_error(e)),
                }
            }
            Source::Udp { socket, .. } => {
                let socket = socket.clone();
                let (n, from) = socket
                    .recv_from(&mut self.buf)
                    .await
                    .map_err(|e| self.io_error(e))?;
                if !self.accept_datagram(from) {
                    return Ok(());
                }
                n
            }
        };
        let bytes = &self.buf[..n];
        self.decoder.push(bytes);
        Ok(())
    }

    /// Buffers whatever has already arrived without waiting; false when nothing had.
    pub(super) fn try_fill(&mut self) -> Result<bool, VehicleLinkError> {
        let got = match &mut self.source {
            Source::Tcp(r) => match r.try_read(&mut self.buf) {
                Ok(0) => {
                    return Err(VehicleLinkError::Closed {
                        endpoint: self.endpoint.clone(),
                    })
                }
                Ok(n) => Some(n),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => None,
                Err(e) => return Err(self.io_error(e)),
            },
            Source::Udp { socket, .. } => match socket.clone().try_recv_from(&mut self.buf) {
                Ok((n, from)) => self.accept_datagram(from).then_some(n).or(Some(0)),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => None,
                Err(e) => return Err(self.io_error(e)),
            },
        };
        match got {
            None => Ok(false),
            Some(n) => {
                let bytes = &self.buf[..n];
                self.decoder.push(bytes);
                Ok(true)
            }
        }
    }

    /// Whether a datagram from `from` is the vehicle's (the first sender of valid MAVLink
    /// becomes the vehicle on udpin).
    pub(super) fn accept_datagram(&mut self, from: SocketAddr) -> bool {
        match &mut self.source {
            Source::Udp { peer: Some(p), .. } => *p == from,
            Source::Udp { candidate, .. } => {
                *candidate = Some(from);
                true
            }
            Source::Tcp(_) => true,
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
