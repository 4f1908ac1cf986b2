//! Pacing a vehicle link from outside: the companion keeps to the flight controller's clock
//! however fast that clock runs.
//!
//! Behind ArduPilot's SITL on our own physics (`sailmpc sim --ardupilot`), the physics is the
//! clock: ArduPilot's time advances only when the physics answers its servo packets. The
//! physics' side holds a [`PaceHandle`]; the link holds the matching [`Pacer`]
//! ([`VehicleLink::pace_with`]). Once the flight controller's time has reached the link's next
//! due tick, the physics asks to **sync** before it lets that time go on: the link folds in
//! everything the flight controller has written to it so far, takes its tick if one is due (the
//! caller then commands as usual), and answers, through the writer task, once everything the
//! link sent before the answer is on the wire. The answer carries the next due time, so the
//! physics runs freely until then. Every tick and every command thus falls at the same point
//! of the flight controller's time whether it runs at real time or eighty times faster, and a
//! busy machine slows the run rather than the control.
//!
//! Paced, a tick is taken only at a sync, never on a message read in between: what a tick sees
//! is what the flight controller had flushed when the physics stopped it.

use super::*;

/// A sync's answer: which request, and when the link's next tick is due.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PaceAnswer {
    /// The request answered (0: the link's first word, before any request).
    pub seq: u64,
    /// The next due tick, ms on the flight controller's clock.
    pub next_due_ms: u64,
}

/// The link's side of the pacing.
#[derive(Debug)]
pub struct Pacer {
    pub(super) requests: mpsc::Receiver<u64>,
    pub(super) answers: Arc<watch::Sender<Option<PaceAnswer>>>,
}

/// The clock master's side: asks the link to sync and waits for its answer.
#[derive(Debug)]
pub struct PaceHandle {
    requests: mpsc::Sender<u64>,
    answers: watch::Receiver<Option<PaceAnswer>>,
    seq: u64,
}

/// Why a sync did not complete.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SyncError {
    /// The link is gone (the companion stopped).
    #[error("the companion's link is gone")]
    Gone,
    /// No answer in time.
    #[error("the companion did not answer within {0:.1} s")]
    Timeout(f64),
}

/// A pacer and its handle.
pub fn pacer() -> (Pacer, PaceHandle) {
    let (tx, rx) = mpsc::channel(4);
    let (answers, answers_rx) = watch::channel(None);
    (
        Pacer {
            requests: rx,
            answers: Arc::new(answers),
        },
        PaceHandle {
            requests: tx,
            answers: answers_rx,
            seq: 0,
        },
    )
}

impl PaceHandle {
    /// Whether a link has taken the pacer and said when its next tick is due; until then there
    /// is nothing to sync with.
    pub fn attached(&self) -> Option<PaceAnswer> {
        *self.answers.borrow()
    }

    /// Asks the link to sync and waits (at most `timeout` of wall time) for its answer.
    pub async fn sync(&mut self, timeout: Duration) -> Result<PaceAnswer, SyncError> {
        self.seq += 1;
        let seq = self.seq;
        self.requests.send(seq).await.map_err(|_| SyncError::Gone)?;
        let wait = self.answers.wait_for(|a| a.is_some_and(|a| a.seq >= seq));
        match tokio::time::timeout(timeout, wait).await {
            Ok(Ok(a)) => Ok(a.unwrap_or_default()),
            Ok(Err(_)) => Err(SyncError::Gone),
            Err(_) => Err(SyncError::Timeout(timeout.as_secs_f64())),
        }
    }
}

impl VehicleLink {
    /// Takes its ticks from `pacer`'s syncs from now on (see the module documentation).
    pub fn pace_with(&mut self, pacer: Pacer) -> Result<(), VehicleLinkError> {
        let answers = pacer.answers.clone();
        self.pacer = Some(pacer);
        self.out
            .send(Out::Pacer(answers))
            .map_err(|_| VehicleLinkError::Closed {
                endpoint: self.endpoint.clone(),
            })?;
        self.answer_sync(0)
    }

    /// Gives the pacer back (to hand it to a new link after a reconnect).
    pub fn take_pacer(&mut self) -> Option<Pacer> {
        self.pacer.take()
    }

    /// Answers sync `seq` through the writer, after everything sent before it.
    pub(super) fn answer_sync(&mut self, seq: u64) -> Result<(), VehicleLinkError> {
        let answer = PaceAnswer {
            seq,
            next_due_ms: self.next_due_ms.unwrap_or(0),
        };
        self.out
            .send(Out::Answer(answer))
            .map_err(|_| VehicleLinkError::Closed {
                endpoint: self.endpoint.clone(),
            })
    }

    /// Folds in everything already in the socket, without waiting and without ticking. On TCP
    /// the socket itself is read until it is empty: tokio's own `try_read` reads only once its
    /// reactor has seen the socket readable, and bytes that arrived since would wait for the next
    /// sync.
    pub(super) fn fold_available(&mut self) -> Result<(), VehicleLinkError> {
        while self.read_socket_now()? {
            while let Some((h, m)) = self.pop_decoded() {
                self.absorb(h, m)?;
            }
        }
        self.drain()
    }

    /// A paced tick: messages are folded as they come; at each sync the link ticks if one is
    /// due, else answers at once and waits for the next.
    pub(super) async fn next_paced_tick(&mut self) -> Result<Tick, VehicleLinkError> {
        loop {
            let Some(pacer) = self.pacer.as_mut() else {
                return self.next_realtime_tick().await;
            };
            let request = tokio::select! {
                r = pacer.requests.recv() => r,
                r = Self::fill_source(&mut self.source, &mut self.buf, &self.endpoint) => {
                    r?;
                    while let Some((h, m)) = self.pop_decoded() {
                        self.absorb(h, m)?;
                    }
                    continue;
                }
            };
            let Some(seq) = request else {
                // The clock master is gone: real time from now on.
                self.pacer = None;
                continue;
            };
            self.fold_available()?;
            let t = self.view.time_ms();
            let due = self.view.clock().started() && self.next_due_ms.is_none_or(|d| t >= d);
            if due {
                self.unanswered_sync = Some(seq);
                return self.tick(t);
            }
            self.answer_sync(seq)?;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_handle_without_a_link_says_so_and_never_hangs() {
        let (pacer, mut handle) = pacer();
        assert_eq!(handle.attached(), None);
        drop(pacer);
        assert_eq!(
            handle.sync(Duration::from_millis(50)).await,
            Err(SyncError::Gone)
        );
    }
}
