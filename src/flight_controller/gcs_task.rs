//! The flight controller's GCS task, on the wall clock: it answers the ground stations (and,
//! with a companion port, routes between the two links as ArduPilot does), sends what the
//! control loop queues in order, the 1 Hz HEARTBEAT, the paced parameter lists and mission
//! re-requests, and writes the tlog of the ground-station link (saying once, on stderr and to
//! the ground stations, when it reaches LOG_FILE_MAX_MB). It hands the companion's
//! STATUSTEXTs to the [`super::outcome::Watch`] (the rudder guard is heard of only so).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use mavlink::dialects::ardupilotmega::{MavMessage, MavSeverity};
use tokio::sync::mpsc;

use crate::protocol::{status_text, Outgoing};

use super::gcs::Undecodable;
use super::gcs_link::GcsLink;
use super::routing::{route, target_of};
use super::shared::{lock, Core};
use super::telemetry;
use crate::link::Tlog;

/// Which link the GCS task sends a message on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Via {
    /// By its target ([`Links::send`]).
    Routed,
    /// The ground stations' link only (their streams).
    Gcs,
    /// The companion's port only (its streams, its HEARTBEAT on the vehicle clock, the
    /// lockstep marker), in order.
    Port,
}

/// `out`, each to go by its target.
pub(super) fn routed(out: Vec<Outgoing>) -> Vec<(Via, Outgoing)> {
    out.into_iter().map(|o| (Via::Routed, o)).collect()
}

/// The control loop's side of the GCS task's queue: one queue, so that what goes to a link
/// goes in the order it was queued.
pub(super) struct Outbox(pub(super) mpsc::UnboundedSender<Vec<(Via, Outgoing)>>);

impl Outbox {
    /// Queues messages to go by their targets.
    pub(super) fn send(&self, out: Vec<Outgoing>) -> Result<(), ()> {
        if out.is_empty() {
            return Ok(());
        }
        self.0.send(routed(out)).map_err(|_| ())
    }

    /// Queues messages for one link.
    pub(super) fn send_via(&self, via: Via, out: Vec<Outgoing>) -> Result<(), ()> {
        if out.is_empty() {
            return Ok(());
        }
        self.0
            .send(out.into_iter().map(|o| (via, o)).collect())
            .map_err(|_| ())
    }
}

/// The flight controller's links: the ground stations', and (when it plays the flight
/// controller) the companion's.
pub(super) struct Links {
    pub(super) gcs: GcsLink,
    pub(super) port: Option<GcsLink>,
}

impl Links {
    /// Waits for the next datagram on either link: its messages and whether it came from the
    /// companion's port.
    async fn recv(&mut self) -> (std::io::Result<Vec<(mavlink::MavHeader, MavMessage)>>, bool) {
        match self.port.as_mut() {
            None => (self.gcs.recv().await, false),
            Some(port) => tokio::select! {
                r = self.gcs.recv() => (r, false),
                r = port.recv() => (r, true),
            },
        }
    }

    /// Sends `out`: what is for one link goes there; of the rest, replies to the companion
    /// (component 191, or an address heard on its port) go to the port only, other replies to
    /// the ground stations, broadcasts to both. Returns the frames sent on the ground-station
    /// link, for the tlog.
    async fn send(&mut self, out: &[(Via, Outgoing)]) -> Vec<Vec<u8>> {
        let Some(port) = self.port.as_mut() else {
            let out: Vec<Outgoing> = out.iter().map(|(_, o)| o.clone()).collect();
            return self.gcs.send(&out).await.unwrap_or_default();
        };
        let (mut to_gcs, mut to_port) = (Vec::new(), Vec::new());
        for (via, o) in out {
            let companion = o.target.1 == crate::vehicle_link::COMPANION_COMPONENT
                || (o.target != crate::protocol::BROADCAST && port.has_heard(o.target));
            if *via == Via::Port {
                to_port.push(o.clone());
            } else if *via == Via::Gcs {
                to_gcs.push(o.clone());
            } else if companion {
                to_port.push(o.clone());
            } else if o.target != crate::protocol::BROADCAST {
                to_gcs.push(o.clone());
            } else {
                to_gcs.push(o.clone());
                to_port.push(o.clone());
            }
        }
        let _ = port.send(&to_port).await;
        self.gcs.send(&to_gcs).await.unwrap_or_default()
    }
}

/// Handles the messages of one datagram from a ground station or the companion; the
/// messages to send, and those to pass to the other link ([`route`]).
fn inbound(
    core: &Mutex<Core>,
    msgs: Vec<(mavlink::MavHeader, MavMessage)>,
    routed: bool,
) -> (Vec<Outgoing>, Vec<(mavlink::MavHeader, MavMessage)>) {
    let mut out = Vec::new();
    let mut forward = Vec::new();
    for (header, msg) in msgs {
        let from = (
            u8::try_from(header.system_id).unwrap_or(0),
            header.component_id,
        );
        let mut guard = lock(core);
        let c = &mut *guard;
        if routed {
            let r = route(c.gcs.own(), target_of(&msg));
            if r.forward {
                forward.push((header, msg.clone()));
            }
            if !r.handle {
                continue;
            }
        }
        let wall_ms = c.wall_ms();
        let mut fx = c.gcs.handle(wall_ms, from, &msg, &mut c.ap, &c.snap);
        // The companion's HEARTBEAT is not a ground station's.
        if matches!(msg, MavMessage::HEARTBEAT(_)) && from.0 != c.gcs.own().0 {
            if let Some(ch) = c.failsafe.gcs_heartbeat(wall_ms) {
                fx.out
                    .push(status_text(MavSeverity::MAV_SEVERITY_INFO, ch.text()));
            }
        }
        if fx.params_changed {
            let store = c.gcs.params.store().clone();
            c.failsafe.set_params(&store);
        }
        if let Some(store) = &c.store {
            if fx.mission_changed {
                if let Err(e) = store.save_mission(c.gcs.missions.mission()) {
                    eprintln!("sailmpc: error: saving the mission: {e}");
                }
            }
            if fx.params_changed {
                if let Err(e) = store.save_params(c.gcs.params.store()) {
                    eprintln!("sailmpc: error: saving the parameters: {e}");
                }
            }
        }
        // After the mission: a crash between the two leaves a progress that names the old
        // mission, which is then not resumed.
        c.record_progress();
        out.extend(fx.out);
    }
    (out, forward)
}

/// The GCS task: inbound messages (routed between the two links when there is a companion
/// port), the outbox from the control loop, HEARTBEAT, polling.
pub(super) async fn gcs_loop(
    mut links: Links,
    core: Arc<Mutex<Core>>,
    mut rx: mpsc::UnboundedReceiver<Vec<(Via, Outgoing)>>,
    mut tlog: Option<Tlog>,
    clock: Arc<AtomicU64>,
    markers: tokio::sync::watch::Sender<Option<u32>>,
) {
    let mut heartbeat = tokio::time::interval(Duration::from_secs(1));
    let mut poll = tokio::time::interval(Duration::from_millis(50));
    let two_links = links.port.is_some();
    let mut answered = None;
    loop {
        let out: Vec<(Via, Outgoing)> = tokio::select! {
            (r, from_port) = links.recv() => {
                let Ok(mut msgs) = r else { continue };
                if from_port {
                    let t = clock.load(Ordering::Relaxed) as f64 / 1000.0;
                    for (_, m) in &msgs {
                        if let MavMessage::STATUSTEXT(s) = m {
                            if let Ok(text) = s.text.to_str() {
                                lock(&core).watch.companion_text(t, text);
                            }
                        }
                    }
                    // The companion's lockstep answers are for the control loop alone, and
                    // only once what came before them is answered (below).
                    msgs.retain(|(_, m)| match crate::protocol::lockstep::Marker::parse(m) {
                        Some(marker) => {
                            answered = Some(marker.time_boot_ms);
                            false
                        }
                        None => true,
                    });
                } else if let Some(t) = tlog.as_mut() {
                    for (header, msg) in &msgs {
                        let _ = t.message(clock.load(Ordering::Relaxed), *header, msg);
                    }
                }
                let (mut out, forward) = inbound(&core, msgs, two_links);
                if !forward.is_empty() {
                    let sent = if from_port {
                        links.gcs.forward(&forward).await.unwrap_or_default()
                    } else {
                        if let Some(p) = links.port.as_mut() {
                            let _ = p.forward(&forward).await;
                        }
                        Vec::new()
                    };
                    if let Some(t) = tlog.as_mut() {
                        let now = clock.load(Ordering::Relaxed);
                        for f in sent {
                            let _ = t.frame(now, &f);
                        }
                    }
                }
                if !from_port {
                    for frame in links.gcs.take_undecoded() {
                        let from = (u8::try_from(frame.header.system_id).unwrap_or(0), frame.header.component_id);
                        let what = lock(&core).gcs.undecodable(from, &frame);
                        match what {
                            Undecodable::Command { command, result } => {
                                if let Ok(bytes) = links.gcs.send_raw_ack(command, result, from).await {
                                    if let Some(t) = tlog.as_mut() {
                                        let _ = t.frame(clock.load(Ordering::Relaxed), &bytes);
                                    }
                                }
                            }
                            Undecodable::Messages(m) => out.extend(m),
                            Undecodable::Ignore => {}
                        }
                    }
                } else if let Some(p) = links.port.as_mut() {
                    // Nothing the companion sends is outside the dialect.
                    let _ = p.take_undecoded();
                }
                routed(out)
            }
            m = rx.recv() => match m {
                Some(out) => out,
                None => break,
            },
            _ = heartbeat.tick() => {
                // The ground stations' HEARTBEAT, on the wall clock; the companion gets its
                // own on the vehicle clock from the control loop (a wall-clock one would reach
                // it at a different vehicle time in every lockstep run).
                let hb = [Outgoing::broadcast(telemetry::heartbeat(&lock(&core).ap))];
                if let Ok(frames) = links.gcs.send(&hb).await {
                    if let Some(t) = tlog.as_mut() {
                        let now = clock.load(Ordering::Relaxed);
                        for f in frames {
                            let _ = t.frame(now, &f);
                        }
                    }
                }
                Vec::new()
            }
            _ = poll.tick() => {
                let mut c = lock(&core);
                let now = c.wall_ms();
                routed(c.gcs.poll(now))
            }
        };
        if !out.is_empty() {
            let frames = links.send(&out).await;
            if let Some(t) = tlog.as_mut() {
                let now = clock.load(Ordering::Relaxed);
                for f in frames {
                    let _ = t.frame(now, &f);
                }
            }
        }
        if let Some(full) = tlog.as_mut().and_then(Tlog::take_full) {
            eprintln!("sailmpc: {}", full.text());
            let text = [status_text(
                MavSeverity::MAV_SEVERITY_WARNING,
                &full.status(),
            )];
            let _ = links.gcs.send(&text).await;
            lock(&core).logs_full.push(full);
        }
        // The companion's answer lets time move on only now: the replies to what it sent
        // before it (a mission item it asked for) are out first, whatever the scheduling.
        if let Some(t) = answered.take() {
            markers.send_replace(Some(t));
        }
    }
    if let Some(t) = tlog.as_mut() {
        let _ = t.flush();
    }
}
