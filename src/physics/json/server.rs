//! The UDP edge of the JSON physics: one socket (127.0.0.1:9002 + 10 I for ArduPilot's
//! `-I I`), each servo packet answered to the address and port it came from (ArduPilot's port
//! changes when it restarts), anything else counted and dropped without a reply.
//!
//! The hooks a driver (`sailmpc sim --ardupilot`, a test) plugs in:
//! - a pace gate: a `watch` value in physics microseconds; a frame whose time after the step
//!   is beyond it is answered once the value has grown to it (ArduPilot's clock stands
//!   meanwhile), and the frame's time goes out on `waiting` when it starts to wait. After [`GATE_PATIENCE`] of wall time without that, the server says so once on
//!   stderr and answers ungated until the value grows again;
//! - commands ([`Command`]): release the boat, stop;
//! - the truth samples out, never waited for: a full channel drops the sample and counts it.
//!
//! While a reply waits at the gate, ArduPilot resends the frame about once a second; those
//! resends are absorbed (the reply they wait for answers them), so that ArduPilot gets exactly
//! one reply per frame and does not run a frame behind ever after.

use std::io;
use std::net::SocketAddr;
use std::time::Duration;

use tokio::net::UdpSocket;
use tokio::sync::{mpsc, oneshot, watch};
use tokio::time::Instant;

use super::physics::{Counters, FrameKind, JsonPhysics, Launch, TruthSample};

/// Wall time a reply waits at a closed pace gate before going on ungated.
pub const GATE_PATIENCE: Duration = Duration::from_secs(2);

/// What a driver may tell the server.
#[derive(Debug)]
pub enum Command {
    /// Release the boat (see [`JsonPhysics::release`]); the launch's times go back on the
    /// sender, if one is given.
    Release(Option<oneshot::Sender<Launch>>),
    /// Stop serving: [`JsonServer::run`] returns its report.
    Stop,
}

/// The driver's hooks; [`Hooks::default`] is none of them (answer every frame at once).
#[derive(Debug, Default)]
pub struct Hooks {
    /// Answer only frames whose physics time after the step is <= this, us.
    pub pace: Option<watch::Receiver<u64>>,
    /// Where the server says which frame (its physics time after the step, us) waits at the
    /// gate, each time one starts waiting: how a driver knows the firmware's clock stands.
    pub waiting: Option<watch::Sender<u64>>,
    /// Commands.
    pub commands: Option<mpsc::Receiver<Command>>,
    /// Truth samples out (dropped and counted when the channel is full).
    pub truth: Option<mpsc::Sender<TruthSample>>,
    /// Physics time between truth samples, s (0: every step).
    pub truth_every_s: f64,
    /// Stop after answering the first frame at or past this physics time, s.
    pub until_s: Option<f64>,
    /// Release the boat at the first frame at or past this physics time, s (as
    /// [`Command::Release`] then).
    pub release_at_s: Option<f64>,
    /// Say nothing on stderr about ArduPilot connecting and restarting (the gate's warning
    /// is said regardless).
    pub quiet: bool,
}

/// What the edge itself counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EdgeCounters {
    /// Replies sent.
    pub replies: u64,
    /// Resends of a frame that arrived while its reply waited at the gate (answered by it).
    pub absorbed: u64,
    /// Truth samples dropped because the channel was full.
    pub truth_dropped: u64,
    /// Times the gate's patience ran out.
    pub gate_timeouts: u64,
    /// Replies the socket refused to send.
    pub send_errors: u64,
}

/// How a run ended, and its counts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Report {
    /// The physics' counters.
    pub physics: Counters,
    /// The edge's counters.
    pub edge: EdgeCounters,
    /// Physics time at the end, s.
    pub time_s: f64,
    /// The launch, if the boat was released.
    pub launch: Option<Launch>,
}

/// A bound socket, ready to serve.
pub struct JsonServer {
    socket: UdpSocket,
}

impl JsonServer {
    /// Binds `addr` (port 0 picks a free one; see [`JsonServer::local_addr`]).
    pub async fn bind(addr: SocketAddr) -> io::Result<JsonServer> {
        Ok(JsonServer {
            socket: UdpSocket::bind(addr).await?,
        })
    }

    /// The address bound.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Serves `physics` until [`Command::Stop`], `until_s`, or a socket error.
    pub async fn run(self, mut physics: JsonPhysics, hooks: Hooks) -> io::Result<Report> {
        let mut run = Run {
            socket: self.socket,
            buf: vec![0u8; 65_536],
            gate: hooks.pace.map(Gate::new),
            waiting: hooks.waiting,
            commands: hooks.commands,
            truth: hooks.truth,
            truth_every_s: hooks.truth_every_s.max(0.0),
            next_truth_s: 0.0,
            quiet: hooks.quiet,
            edge: EdgeCounters::default(),
            peer: None,
        };
        let until = hooks.until_s;
        let mut release_at = hooks.release_at_s;
        loop {
            let got = tokio::select! {
                biased;
                cmd = next_command(&mut run.commands) => Got::Command(cmd),
                r = run.socket.recv_from(&mut run.buf) => Got::Datagram(r),
            };
            let src = match got {
                Got::Command(cmd) => {
                    if run.command(cmd, &mut physics) {
                        break;
                    }
                    continue;
                }
                Got::Datagram(r) => match r {
                    Ok((n, src)) => {
                        let Some(kind) = run.frame(&mut physics, n, src) else {
                            continue;
                        };
                        if kind == FrameKind::Repeated {
                            // Our reply was lost (else ArduPilot would not ask again): answer
                            // again, no step, no gate.
                            run.send(&physics, src).await;
                            continue;
                        }
                        src
                    }
                    Err(e) if transient(&e) => continue,
                    Err(e) => return Err(e),
                },
            };
            if release_at.is_some_and(|t| physics.time_s() >= t) {
                release_at = None;
                run.release(&mut physics);
            }
            let (src, stop) = run.wait_for_gate(&mut physics, src).await?;
            if let Some(src) = src {
                run.send(&physics, src).await;
            }
            let done = until.is_some_and(|u| physics.time_s() >= u);
            if stop || done {
                break;
            }
        }
        Ok(Report {
            physics: physics.counters(),
            edge: run.edge,
            time_s: physics.time_s(),
            launch: physics.launch(),
        })
    }
}

enum Got {
    Command(Option<Command>),
    Datagram(io::Result<(usize, SocketAddr)>),
}

/// The next command, or never when there is no channel (or it closed: `None` once).
async fn next_command(commands: &mut Option<mpsc::Receiver<Command>>) -> Option<Command> {
    match commands {
        Some(rx) => rx.recv().await,
        None => std::future::pending().await,
    }
}

/// Errors a UDP receive reports for an earlier send (ICMP port unreachable while ArduPilot
/// restarts), not for this socket.
fn transient(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::ConnectionRefused | io::ErrorKind::ConnectionReset
    )
}

/// The pace gate and whether its patience ran out.
struct Gate {
    rx: watch::Receiver<u64>,
    /// The value when the patience ran out: ungated until it grows past it.
    ungated_at: Option<u64>,
    /// The sender is gone: no gate any more.
    gone: bool,
}

impl Gate {
    fn new(rx: watch::Receiver<u64>) -> Gate {
        Gate {
            rx,
            ungated_at: None,
            gone: false,
        }
    }

    /// Whether a frame at `t_us` may be answered now.
    fn allows(&mut self, t_us: u64) -> bool {
        if self.gone {
            return true;
        }
        let v = *self.rx.borrow_and_update();
        if let Some(at) = self.ungated_at {
            if v <= at {
                return true;
            }
            self.ungated_at = None;
        }
        t_us <= v
    }
}

struct Run {
    socket: UdpSocket,
    buf: Vec<u8>,
    gate: Option<Gate>,
    waiting: Option<watch::Sender<u64>>,
    commands: Option<mpsc::Receiver<Command>>,
    truth: Option<mpsc::Sender<TruthSample>>,
    truth_every_s: f64,
    next_truth_s: f64,
    quiet: bool,
    edge: EdgeCounters,
    /// Where the last servo packet came from.
    peer: Option<SocketAddr>,
}

impl Run {
    /// Acts on a command; true to stop.
    fn command(&mut self, cmd: Option<Command>, physics: &mut JsonPhysics) -> bool {
        match cmd {
            Some(Command::Release(tx)) => {
                let launch = self.release(physics);
                if let Some(tx) = tx {
                    let _ = tx.send(launch);
                }
                false
            }
            Some(Command::Stop) => true,
            None => {
                // The driver dropped its sender: no more commands, serve on.
                self.commands = None;
                false
            }
        }
    }

    /// Releases the boat (saying so unless quiet, the first time).
    fn release(&mut self, physics: &mut JsonPhysics) -> Launch {
        let first = physics.launch().is_none();
        let launch = physics.release();
        if first && !self.quiet {
            eprintln!(
                "sailmpc physics: released at {:.3} s; the mission (the scenario's time 0) starts at {:.3} s",
                launch.released_at_s, launch.mission_start_s
            );
        }
        launch
    }

    /// The datagram of `n` bytes from `src` through the physics; `None` when it was no
    /// servo packet.
    fn frame(&mut self, physics: &mut JsonPhysics, n: usize, src: SocketAddr) -> Option<FrameKind> {
        let kind = physics.handle(&self.buf[..n]).ok()?;
        if self.peer != Some(src) && !self.quiet {
            let rate = frame_rate(&self.buf[..n]);
            eprintln!(
                "sailmpc physics: ArduPilot at {src}, frame {} at {rate} Hz",
                physics.sample().map_or(0, |s| s.frame_count)
            );
        }
        self.peer = Some(src);
        if kind == FrameKind::Restarted {
            self.next_truth_s = 0.0;
            if !self.quiet {
                eprintln!("sailmpc physics: ArduPilot restarted (its frame count went back): a fresh boat, held, at time 0");
            }
        }
        if kind != FrameKind::Repeated {
            self.send_truth(physics);
        }
        Some(kind)
    }

    fn send_truth(&mut self, physics: &JsonPhysics) {
        let (Some(tx), Some(sample)) = (&self.truth, physics.sample()) else {
            return;
        };
        if sample.t_s + 1e-12 < self.next_truth_s {
            return;
        }
        self.next_truth_s = sample.t_s + self.truth_every_s;
        match tx.try_send(*sample) {
            Ok(()) => {}
            Err(mpsc::error::TrySendError::Full(_)) => self.edge.truth_dropped += 1,
            Err(mpsc::error::TrySendError::Closed(_)) => self.truth = None,
        }
    }

    async fn send(&mut self, physics: &JsonPhysics, to: SocketAddr) {
        match self.socket.send_to(physics.reply(), to).await {
            Ok(_) => self.edge.replies += 1,
            Err(_) => self.edge.send_errors += 1,
        }
    }

    /// Waits until the gate lets the frame just stepped be answered (or its patience runs
    /// out), taking in what arrives meanwhile: resends of the frame are absorbed, a new frame
    /// (a restarted ArduPilot) is stepped and is the one to answer. Returns where the reply
    /// goes (none once a stop came with nothing to answer) and whether to stop.
    async fn wait_for_gate(
        &mut self,
        physics: &mut JsonPhysics,
        mut src: SocketAddr,
    ) -> io::Result<(Option<SocketAddr>, bool)> {
        let deadline = Instant::now() + GATE_PATIENCE;
        let mut said = None;
        loop {
            let Some(gate) = self.gate.as_mut() else {
                return Ok((Some(src), false));
            };
            let t_us = physics.time_us();
            if gate.allows(t_us) {
                return Ok((Some(src), false));
            }
            if said != Some(t_us) {
                said = Some(t_us);
                if let Some(w) = &self.waiting {
                    w.send_replace(t_us);
                }
            }
            enum Woke {
                Gate(bool),
                Timeout,
                Command(Option<Command>),
                Datagram(io::Result<(usize, SocketAddr)>),
            }
            let woke = tokio::select! {
                biased;
                r = gate.rx.changed() => Woke::Gate(r.is_ok()),
                () = tokio::time::sleep_until(deadline) => Woke::Timeout,
                cmd = next_command(&mut self.commands) => Woke::Command(cmd),
                r = self.socket.recv_from(&mut self.buf) => Woke::Datagram(r),
            };
            match woke {
                Woke::Gate(alive) => gate.gone = !alive,
                Woke::Timeout => {
                    let v = *gate.rx.borrow();
                    gate.ungated_at = Some(v);
                    self.edge.gate_timeouts += 1;
                    eprintln!(
                        "sailmpc physics: the pace gate stood at {v} us for {} s of wall time, \
                         short of the frame at {t_us} us; answering ungated until it grows",
                        GATE_PATIENCE.as_secs_f64()
                    );
                    return Ok((Some(src), false));
                }
                Woke::Command(cmd) => {
                    if self.command(cmd, physics) {
                        return Ok((None, true));
                    }
                }
                Woke::Datagram(Ok((n, from))) => match self.frame(physics, n, from) {
                    Some(FrameKind::Repeated) => self.edge.absorbed += 1,
                    Some(_) => src = from,
                    None => {}
                },
                Woke::Datagram(Err(e)) if transient(&e) => {}
                Woke::Datagram(Err(e)) => return Err(e),
            }
        }
    }
}

/// The frame rate field of a datagram already parsed as a servo packet.
fn frame_rate(bytes: &[u8]) -> u16 {
    match bytes {
        [_, _, a, b, ..] => u16::from_le_bytes([*a, *b]),
        _ => 0,
    }
}

#[cfg(test)]
mod tests;
