//! `sailmpc companion --behind-fc`: the companion as component 191 behind a flight controller
//! (ArduPilot Rover with `ardupilot/scripts/sailmpc_servo.lua`), the topology of a real boat.
//! There is no ground-station link here: ground stations talk to the flight controller, which
//! routes what is meant for component 191 (parameters) to this link, and this component's
//! STATUSTEXTs to them.
//!
//! Each tick of the vehicle link: answer what was addressed to the companion (parameter
//! requests, the mission download), say what the link noticed; each control period, let the
//! [`Follower`] mirror the flight controller and sail; then command (or renew the hold on the
//! servos). A lost link is reconnected with control paused, never an exit.
//!
//! With a `.tlog` path every frame of the link, both ways, is written there (the vehicle
//! link's tap, drained each tick): the flight controller's telemetry and the companion's
//! commands, what `sailmpc identify` fits a boat to. It holds at most LOG_FILE_MAX_MB; when it
//! fills the companion says so once (stderr, a STATUSTEXT) and sails on.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use tokio::sync::mpsc;

use mavlink::dialects::ardupilotmega::{MavMessage, MavSeverity};

use crate::control::MPC_T;
use crate::link::{capped, Endpoint, Tlog};
use crate::model::Boat;
use crate::params::ParamStore;
use crate::protocol::mission_client::{MissionClient, Outcome};
use crate::protocol::params::ParamServer;
use crate::protocol::{status_text, Outgoing};
// The emulator's message builder; it belongs below both (issue 13 moves it).
use crate::protocol::named_value::named_float;

use super::follow::Follower;
use crate::autopilot::failsafe::FS_SENS_TIMEOUT;
use crate::autopilot::Event;
use crate::vehicle_link::{listen_for_ctrl_c, SYSID_THISMAV};
use crate::vehicle_link::{
    LinkConfig, LinkFrame, Pacer, VehicleLink, VehicleLinkError, COMPANION_COMPONENT,
};

/// NAMED_VALUE_FLOAT with the rudder pulse the companion commands, us.
pub const COMMANDED_RUDDER: &str = "SmpcRud";
/// NAMED_VALUE_FLOAT with the mainsail pulse the companion commands, us.
pub const COMMANDED_SAIL: &str = "SmpcSail";

/// Everything a run behind a flight controller is set up with.
pub struct BehindConfig {
    /// The flight controller's companion port (ArduPilot SITL: SERIAL1, tcp 5762).
    pub vehicle: Endpoint,
    /// The boat the controller predicts with.
    pub boat: Boat,
    /// Parameters (served as component 191).
    pub params: ParamStore,
    /// Stop after this much vehicle time, s.
    pub duration_s: Option<f64>,
    /// In lockstep with an emulated flight controller (`sailmpc sim --lockstep`): each of its
    /// markers is answered after this period's commands.
    pub lockstep: bool,
    /// Where to log the link to the flight controller (.tlog), if anywhere.
    pub tlog: Option<PathBuf>,
    /// Ticks paced by the clock master behind the flight controller (`sim --ardupilot`: the
    /// physics ArduPilot runs on), instead of by the messages' arrival
    /// ([`crate::vehicle_link::pacing`]).
    pub pacer: Option<Pacer>,
    /// Stops the run when notified (the caller that started it in-process); None: Ctrl-C does.
    pub stop: Option<std::sync::Arc<tokio::sync::Notify>>,
}

/// Frames the tap holds between two ticks before it loses some (a tick is at most 100 ms
/// of telemetry, a few dozen frames).
const TAP_FRAMES: usize = 1 << 14;

/// The `.tlog` of the link to the flight controller: the tap of the current link, drained
/// into the file at each tick.
struct LinkLog {
    out: Tlog,
    tap: Option<mpsc::Receiver<LinkFrame>>,
    /// Frames lost by the taps of earlier links (a reconnect opens a new one).
    dropped_before: u64,
}

impl LinkLog {
    fn create(path: &std::path::Path, max_bytes: u64) -> anyhow::Result<LinkLog> {
        // The tap's frames carry their own time: no epoch is added.
        let out = Tlog::create(path, 0, max_bytes)
            .map_err(|e| anyhow::anyhow!("cannot create the tlog {}: {e}", path.display()))?;
        Ok(LinkLog {
            out,
            tap: None,
            dropped_before: 0,
        })
    }

    /// Taps a new link (the first, or one after a reconnect).
    fn follow(&mut self, link: &mut VehicleLink, previous_dropped: u64) -> std::io::Result<()> {
        self.drain()?;
        self.dropped_before += previous_dropped;
        self.tap = link.take_tap();
        Ok(())
    }

    /// Writes what the tap holds.
    fn drain(&mut self) -> std::io::Result<()> {
        if let Some(tap) = self.tap.as_mut() {
            while let Ok(frame) = tap.try_recv() {
                self.out.frame_at(frame.unix_us, &frame.bytes)?;
            }
        }
        Ok(())
    }
}

/// What a run behind a flight controller did.
#[derive(Debug, Clone, Default)]
pub struct BehindSummary {
    /// Vehicle time at the end, s.
    pub vehicle_time_s: f64,
    /// Wall time, s.
    pub wall_s: f64,
    /// Control periods in which the companion commanded the servos.
    pub periods_commanded: u64,
    /// Mission items the companion saw reached, with vehicle times, s.
    pub arrivals: Vec<(u16, f64)>,
    /// Mission downloads completed.
    pub downloads: u64,
    /// Control periods in which the controller fell back to its baseline.
    pub fallbacks: u64,
    /// Times the link was lost and reconnected.
    pub reconnects: u64,
}

/// Runs behind the flight controller until Ctrl-C or `duration_s`.
pub async fn run(mut cfg: BehindConfig) -> anyhow::Result<BehindSummary> {
    let started = Instant::now();
    let params = cfg.params.clone();
    let own = (params.read(&SYSID_THISMAV) as u8, COMPANION_COMPONENT);
    let mut link_cfg = LinkConfig::from_params(&params, own, cfg.lockstep)?;
    link_cfg.mission_stream = true;
    let max_bytes = capped::max_bytes(&params);
    let mut log = cfg
        .tlog
        .as_deref()
        .map(|p| LinkLog::create(p, max_bytes))
        .transpose()?;
    if log.is_some() {
        link_cfg.tap_capacity = TAP_FRAMES;
    }
    if !cfg.lockstep {
        // A flight controller that falls silent pauses control; it does not end the program.
        link_cfg.tick_timeout = Duration::from_secs_f64(params.read(&FS_SENS_TIMEOUT));
    }
    let interrupted = match cfg.stop.clone() {
        Some(stop) => stop,
        None => {
            let n = std::sync::Arc::new(tokio::sync::Notify::new());
            listen_for_ctrl_c(n.clone())?;
            n
        }
    };
    let mut summary = BehindSummary::default();
    let Some(mut link) = VehicleLink::reconnect(&cfg.vehicle, link_cfg, &interrupted).await else {
        return Ok(summary);
    };
    eprintln!("sailmpc: behind the flight controller on {}", cfg.vehicle);
    if let Some(p) = cfg.pacer.take() {
        link.pace_with(p)?;
    }
    if let Some(l) = log.as_mut() {
        l.follow(&mut link, 0)?;
    }
    let mut follower = Follower::new(cfg.boat.clone(), params.clone());
    let mut param_server = ParamServer::new(own, params.clone());
    let mut missions = MissionClient::new(own, link_cfg.target_sysid);
    // The download starts with the first tick, not at connect: its request then goes out
    // before that tick's answer, so in lockstep the flight controller's MISSION_COUNT comes
    // in the next tick whatever the scheduling (sent at connect, it landed in the first or
    // the second tick as the processes happened to run, and a lockstep run came out
    // different about one time in ten).
    let mut download_due = true;

    let control_ms = (params.read(&MPC_T) * 1000.0).round() as u64;
    let tick_ms = control_ms.min(100);
    let mut next_control = 0u64;
    let mut now = 0u64;
    let result: anyhow::Result<()> = loop {
        let tick = tokio::select! {
            t = link.next_tick(tick_ms) => t,
            _ = interrupted.notified() => break Ok(()),
        };
        let tick = match tick {
            Ok(t) => t,
            Err(e @ (VehicleLinkError::Closed { .. } | VehicleLinkError::Io { .. })) => {
                eprintln!("sailmpc: {e}; control paused, reconnecting");
                let dropped = link.tapped_frames_dropped();
                let pacer = link.take_pacer();
                match VehicleLink::reconnect(&cfg.vehicle, link_cfg, &interrupted).await {
                    Some(l) => link = l,
                    None => break Ok(()),
                }
                if let Some(p) = pacer {
                    if let Err(e) = link.pace_with(p) {
                        eprintln!("sailmpc: {e}");
                    }
                }
                if let Some(Err(e)) = log.as_mut().map(|l| l.follow(&mut link, dropped)) {
                    break Err(anyhow::anyhow!("writing the tlog: {e}"));
                }
                summary.reconnects += 1;
                eprintln!("sailmpc: vehicle link {} back", cfg.vehicle);
                download_due = true;
                continue;
            }
            Err(VehicleLinkError::NoTick { .. }) => {
                // Nothing from the flight controller: command nothing (its own sailing, or its
                // failsafe, has the boat) and keep listening.
                let _ = link.command(None).await;
                continue;
            }
            Err(e) => break Err(e.into()),
        };
        now = tick.time_ms;
        if let Some(l) = log.as_mut() {
            if let Err(e) = l.drain() {
                break Err(anyhow::anyhow!("writing the tlog: {e}"));
            }
        }
        let mut out = Vec::new();
        if let Some(full) = log.as_mut().and_then(|l| l.out.take_full()) {
            // Printed with the other STATUSTEXTs below.
            out.push(status_text(
                MavSeverity::MAV_SEVERITY_WARNING,
                &full.status(),
            ));
            eprintln!("sailmpc: {}", full.text());
        }
        if std::mem::take(&mut download_due) {
            out.extend(missions.start(now));
        }
        for (header, msg) in &tick.inbox {
            let from = (header.system_id as u8, header.component_id);
            out.extend(param_server.handle(now, from, msg));
            let step = missions.handle(from, msg, now);
            out.extend(step.out);
            if let Some(outcome) = step.outcome {
                out.push(downloaded(&mut follower, outcome, &mut summary));
            }
        }
        let step = missions.poll(now);
        out.extend(step.out);
        if let Some(outcome) = step.outcome {
            out.push(downloaded(&mut follower, outcome, &mut summary));
        }
        out.extend(param_server.poll(now));
        if param_server.take_changed() {
            follower.set_params(param_server.store().clone());
        }
        out.extend(
            tick.notices
                .iter()
                .map(|n| status_text(n.severity(), &n.text())),
        );
        let control = now >= next_control;
        let mut input = None;
        if control {
            next_control = now + control_ms;
            let step = follower.step(now, &tick.view);
            for e in &step.events {
                match e {
                    Event::ItemReached(seq) => summary.arrivals.push((*seq, now as f64 / 1000.0)),
                    Event::Fallback => summary.fallbacks += 1,
                    _ => {}
                }
            }
            out.extend(step.out);
            input = step.input;
            summary.periods_commanded += u64::from(input.is_some());
            if let Some(u) = input {
                // What the companion asked for, beside the flight controller's SERVO_OUTPUT_RAW
                // on a ground station's graph (and in the tests: the outputs are the companion's).
                let servos = link.config().servos;
                let ms = now as u32;
                for (name, pwm) in [
                    (COMMANDED_RUDDER, servos.rudder_pwm(u.rudder)),
                    (COMMANDED_SAIL, servos.sail_pwm(u.sail)),
                ] {
                    out.push(Outgoing::broadcast(named_float(ms, name, f32::from(pwm))));
                }
            }
        }
        for o in &out {
            if let MavMessage::STATUSTEXT(t) = &o.msg {
                eprintln!("sailmpc: {}", t.text.to_str().unwrap_or("?"));
            }
        }
        send_all(&mut link, out);
        let sent = if control {
            link.command(input).await
        } else {
            link.keep().await
        };
        if let Err(e) = sent {
            // The next read finds the closed link and reconnects.
            eprintln!("sailmpc: {e}");
        }
        if cfg.duration_s.is_some_and(|d| now as f64 / 1000.0 >= d) {
            break Ok(());
        }
    };
    // Give the servos back at once rather than when the hold runs out.
    let _ = link.command(None).await;
    if let Some(mut l) = log {
        // The writer task has the last frames in flight; give it a moment to tap them.
        tokio::time::sleep(Duration::from_millis(50)).await;
        l.drain()?;
        l.out.flush()?;
        let lost = l.dropped_before + link.tapped_frames_dropped();
        if lost > 0 {
            eprintln!("sailmpc: the tlog lost {lost} frames (its writer fell behind)");
        }
    }
    summary.vehicle_time_s = now as f64 / 1000.0;
    summary.wall_s = started.elapsed().as_secs_f64();
    result.map(|()| summary)
}

/// Sends `out` on the vehicle link; the flight controller routes each by its target. A link
/// that has closed drops them: the next read sees it and reconnects.
fn send_all(link: &mut VehicleLink, out: Vec<Outgoing>) {
    for o in out {
        if link.send(o.msg).is_err() {
            return;
        }
    }
}

/// Hands a finished download to the follower; the STATUSTEXT that says so.
fn downloaded(follower: &mut Follower, outcome: Outcome, summary: &mut BehindSummary) -> Outgoing {
    match outcome {
        Outcome::Downloaded(d) => {
            summary.downloads += 1;
            let text = format!(
                "Mission read from FC: {} items, {} skipped",
                d.mission.items.len().saturating_sub(1),
                d.skipped.len()
            );
            follower.set_mission(d.mission, d.fc_seqs);
            status_text(MavSeverity::MAV_SEVERITY_INFO, &text)
        }
        Outcome::Failed(e) => status_text(MavSeverity::MAV_SEVERITY_WARNING, &e.to_string()),
    }
}
