//! The flight controller's control loop between ticks: what each tick of the vehicle link
//! does (the autopilot's guarded step, the messages it calls for, the outputs, the servo
//! commands), what a tick that did not come does (reconnect, or the safe state), and the
//! summary at the end. [`super::run`] owns the sockets and the `select!` around it.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{MavMessage, MavSeverity};

use crate::autopilot::guard::{Control, Readings};
use crate::control::{MPC_T, SAIL_ANGLE_MAX};
use crate::link::{Endpoint, Full};
use crate::model::Input;
use crate::params::ParamStore;
use crate::protocol::{status_text, Outgoing};
use crate::vehicle_link::{LinkConfig, Tick, VehicleLink, VehicleLinkError};

use super::companion_port::{fc_output, output_pwm, own_output, CompanionClock};
use super::gcs::Link;
use super::gcs_task::{Outbox, Via};
use super::outcome::Stop;
use super::run::CompanionConfig;
use super::servo_gate::may_steer;
use super::shared::{lock, Core};
use super::status_line::StatusLine;
use super::summary::{self, peak_rss_kb, RunSummary, TrackCsv, TrackPoint};
use super::telemetry;

/// What one tick's control step gathered under the lock.
struct Gathered {
    /// The period's input.
    input: Option<Input>,
    /// Messages for every link.
    out: Vec<Outgoing>,
    /// The ground stations' streams.
    gcs_streams: Vec<Outgoing>,
    /// For the companion's port.
    to_port: Vec<Outgoing>,
    /// The period's track point, when one was recorded.
    point: Option<TrackPoint>,
}

/// Whether the loop goes on.
pub(super) enum Next {
    Go,
    Stop,
}

/// The control loop's own state, between ticks.
pub(super) struct ControlLoop {
    /// When the run started, wall time.
    started: Instant,
    core: Arc<Mutex<Core>>,
    tx: Outbox,
    markers: tokio::sync::watch::Receiver<Option<u32>>,
    /// The vehicle time of the latest tick, ms, for the GCS task's tlog.
    clock: Arc<AtomicU64>,
    link_cfg: LinkConfig,
    lockstep: bool,
    plays_fc: bool,
    /// In lockstep with a companion on the port: each period waits for its answer.
    companion_lockstep: bool,
    auto_start: bool,
    control_ms: u64,
    /// Telemetry goes out at tick granularity, so ticks come every 100 ms (or each control
    /// period, if shorter) in lockstep too: a 4 Hz ATTITUDE stream must not become 2 Hz.
    pub(super) tick_ms: u64,
    /// The fully eased sail the heel limit sets, rad (as the run was started with).
    sail_max: f64,
    next_control: u64,
    summary: RunSummary,
    status: StatusLine,
    completion_reported: bool,
    pace: Option<(Instant, u64, f64)>,
    /// The flight controller's own command of the latest control period.
    own_input: Option<Input>,
    companion: CompanionClock,
    companion_met: bool,
    next_companion_heartbeat: u64,
    /// The latest period's track point, filed when the next comes (its outputs are known only
    /// later in its tick), and the CSV it goes to.
    pending: Option<TrackPoint>,
    track_csv: Option<TrackCsv>,
    /// What ends the run, once it is decided; Ctrl-C until then.
    stop: Stop,
}

impl ControlLoop {
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
        cfg: &mut CompanionConfig,
        params: &ParamStore,
        link_cfg: LinkConfig,
        plays_fc: bool,
        core: Arc<Mutex<Core>>,
        tx: Outbox,
        markers: tokio::sync::watch::Receiver<Option<u32>>,
        clock: Arc<AtomicU64>,
        started: Instant,
        track_csv: Option<TrackCsv>,
    ) -> Self {
        let companion_lockstep =
            cfg.lockstep && cfg.companion_port.as_ref().is_some_and(|p| p.lockstep);
        let control_ms = (params.read(&MPC_T) * 1000.0).round() as u64;
        ControlLoop {
            started,
            core,
            tx,
            markers,
            clock,
            link_cfg,
            lockstep: cfg.lockstep,
            plays_fc,
            companion_lockstep,
            auto_start: cfg.auto_start,
            control_ms,
            tick_ms: control_ms.min(100),
            sail_max: params.read_deg(&SAIL_ANGLE_MAX),
            next_control: 0,
            summary: RunSummary::default(),
            status: StatusLine::new(cfg.status_line),
            completion_reported: false,
            pace: None,
            own_input: None,
            // In lockstep the companion is waited for from the first period, so that a run is
            // the same whenever the companion's process gets to connect.
            companion: CompanionClock {
                answering: companion_lockstep,
                first: true,
            },
            companion_met: false,
            next_companion_heartbeat: 0,
            pending: None,
            track_csv,
            stop: Stop::default(),
        }
    }

    /// A tick that did not come: reconnect a lost link in real time (control pauses, the
    /// flight controller's own sailing carries on), or command the safe state when the
    /// vehicle is silent; in lockstep, the end of the run.
    pub(super) async fn link_trouble(
        &mut self,
        e: VehicleLinkError,
        link: &mut VehicleLink,
        vehicle: &Endpoint,
        interrupted: &tokio::sync::Notify,
    ) -> anyhow::Result<Next> {
        match e {
            VehicleLinkError::Closed { .. } | VehicleLinkError::Io { .. } if !self.lockstep => {
                match reconnect(vehicle, self.link_cfg, &e, &self.tx, interrupted).await {
                    Some(l) => {
                        *link = l;
                        Ok(Next::Go)
                    }
                    None => Ok(Next::Stop),
                }
            }
            VehicleLinkError::NoTick { .. } if !self.lockstep => {
                // No vehicle data at all: the safe state, said once, and keep listening.
                let (change, safe) = {
                    let mut guard = lock(&self.core);
                    let c = &mut *guard;
                    let (change, safe) = c.ap.without_data(&mut c.failsafe);
                    if let Some(ch) = change {
                        c.watch
                            .failsafe(self.clock.load(Ordering::Relaxed) as f64 / 1000.0, ch);
                    }
                    (change, safe)
                };
                if let Some(ch) = change {
                    eprintln!("sailmpc: {}", ch.text());
                    let _ = self.tx.send(vec![status_text(
                        MavSeverity::MAV_SEVERITY_CRITICAL,
                        ch.text(),
                    )]);
                }
                link.command(safe).await?;
                Ok(Next::Go)
            }
            e => Err(e.into()),
        }
    }

    /// One tick: the autopilot's period under its rules, the messages it calls for, the
    /// outputs, and the servo commands (with, in lockstep, the marker that lets time go on).
    pub(super) async fn period(
        &mut self,
        tick: &Tick,
        link: &mut VehicleLink,
        cfg: &mut CompanionConfig,
    ) -> anyhow::Result<Next> {
        let now = tick.time_ms;
        if self.companion_lockstep && !self.companion_met {
            // Before the first period: the companion answers a marker first, so that its
            // stream requests are in and it is a peer of the port when the period's
            // telemetry goes out, whenever its process got to connect.
            self.companion_met = true;
            self.wait_for_companion(now, true).await;
        }
        self.clock.store(now, Ordering::Relaxed);
        let due = now >= self.next_control;
        if due {
            self.next_control = now + self.control_ms;
        }
        let Gathered {
            mut input,
            mut out,
            gcs_streams,
            to_port,
            point,
        } = self.control(tick, due);
        if let Some(p) = point {
            if let Some(full) = self.settle() {
                out.push(self.log_full(full));
            }
            self.pending = Some(p);
        }
        // Events first (a MISSION_ITEM_REACHED before the MISSION_CURRENT that says COMPLETE),
        // then each link's streams; the lockstep marker last on the companion's.
        let _ = self.tx.send(out);
        let _ = self.tx.send_via(Via::Gcs, gcs_streams);
        let _ = self.tx.send_via(Via::Port, to_port);
        if self.plays_fc {
            if due {
                self.own_input = input;
            }
            if self.companion_lockstep {
                // The companion answers each period before time moves on: its commands for
                // [now, now + tick) are then in before the physics steps.
                self.wait_for_companion(now, false).await;
            }
            input = self.outputs(tick, due);
        }
        if self.summary.completed && !self.completion_reported {
            self.completion_reported = true;
            if let Some(f) = cfg.on_complete.as_mut() {
                // The outputs as they stand: this period's point filed, the CSV on disk.
                if let Some(full) = self.settle() {
                    let text = self.log_full(full);
                    let _ = self.tx.send(vec![text]);
                }
                if let Some(csv) = self.track_csv.as_mut() {
                    let _ = csv.flush();
                }
                self.summary.sim_time_s = now as f64 / 1000.0;
                self.summary.wall_s = self.started.elapsed().as_secs_f64();
                self.summary.truncated = lock(&self.core).logs_full.clone();
                f(&self.summary);
            }
        }
        if self.lockstep {
            let speed = match cfg.speedup {
                Some(s) => Some(s),
                None => (!lock(&self.core).ap.armed()).then_some(1.0),
            };
            pace_lockstep(&mut self.pace, speed, now).await;
        }
        let done = self.summary.completed && cfg.stop.on_complete;
        let timed_out = cfg
            .stop
            .duration_s
            .is_some_and(|d| now as f64 / 1000.0 >= d);
        let sent = if due || self.plays_fc {
            link.command(input).await
        } else {
            link.keep().await
        };
        if let Err(e) = sent {
            if self.lockstep {
                return Err(e.into());
            }
            // The next read finds the closed link and reconnects.
            eprintln!("sailmpc: {e}");
        }
        Ok(if done || timed_out {
            self.stop = if done {
                Stop::Completed
            } else {
                Stop::TimeLimit
            };
            Next::Stop
        } else {
            Next::Go
        })
    }

    /// Files the pending track point: the summary's figures and plot, the CSV. Returns the CSV
    /// the first time it is full.
    fn settle(&mut self) -> Option<Full> {
        let p = self.pending.take()?;
        self.summary.push(p);
        let csv = self.track_csv.as_mut()?;
        if let Err(e) = csv.row(&p) {
            eprintln!("sailmpc: error: writing the track CSV: {e}; it stops here");
            self.track_csv = None;
            return None;
        }
        csv.take_full()
    }

    /// A log reached LOG_FILE_MAX_MB: said on stderr, noted for the summary; the STATUSTEXT
    /// to send.
    fn log_full(&mut self, full: Full) -> Outgoing {
        eprintln!("sailmpc: {}", full.text());
        let text = status_text(MavSeverity::MAV_SEVERITY_WARNING, &full.status());
        lock(&self.core).logs_full.push(full);
        text
    }
}

impl ControlLoop {
    /// Waits (bounded) for the companion's answer to the marker for `now_ms`; `send_first`
    /// sends that marker first (before the first period: no period's telemetry carried it).
    async fn wait_for_companion(&mut self, now_ms: u64, send_first: bool) {
        let marker = crate::protocol::lockstep::emulator_marker(now_ms * 1000).message();
        let tx = &self.tx;
        let again = || {
            let _ = tx.send_via(Via::Port, vec![Outgoing::broadcast(marker.clone())]);
        };
        if send_first {
            again();
        }
        if let Some(text) = self.companion.wait(&mut self.markers, now_ms, again).await {
            let _ = tx.send(vec![status_text(MavSeverity::MAV_SEVERITY_WARNING, text)]);
        }
    }

    /// Under the lock: folds the tick into the snapshot, runs the autopilot's guarded step,
    /// and gathers what goes out.
    fn control(&mut self, tick: &Tick, due: bool) -> Gathered {
        let now = tick.time_ms;
        let mut guard = lock(&self.core);
        let c = &mut *guard;
        c.snap.fold_view(&tick.view, now);
        // The state and the wind: the controller needs both fresh.
        let data_age_ms = tick
            .view
            .state_time_ms()
            .zip(tick.view.wind_with_source().map(|w| w.2))
            .map(|(s, w)| now.saturating_sub(s.min(w)));
        let readings = Readings {
            time_ms: now,
            wall_ms: c.wall_ms(),
            state: c.snap.state,
            lat_lon: c.snap.lat_lon,
            wind: c.snap.wind,
            data_age_ms,
        };
        let auto_start = self.auto_start && self.summary.periods == 0 && self.pending.is_none();
        let g =
            c.ap.guarded_step(&mut c.failsafe, &readings, due, auto_start, self.sail_max);
        if let Some(why) = g.start_refused {
            eprintln!("sailmpc: warning: could not start the mission: {why}");
        }
        let input = g.control.input();
        let t = now as f64 / 1000.0;
        for ch in &g.changes {
            c.watch.failsafe(t, *ch);
        }
        let mut events = Vec::new();
        let mut point = None;
        match g.control {
            Control::Safe(u) => {
                c.snap.input = u;
                c.snap.nav = None;
            }
            Control::Stepped(d) => {
                c.snap.input = d.input;
                c.snap.nav = d.nav;
                events = d.events;
                c.watch.period(t, c.ap.sail_phase());
                point = summary::record(&mut self.summary, &c.ap, &c.snap, &events, now);
            }
            Control::NotDue | Control::NoData => {}
        }
        c.record_progress();
        let mut released = None;
        if self.plays_fc {
            // The companion's pulses are on the outputs from the moment they are taken, as
            // the script puts them there: SERVO_OUTPUT_RAW says so from this tick on.
            let (pulses, text) = c.gcs.servos.pulses(now * 1000);
            released = text;
            if let Some((rudder, sail)) = c.snap.outputs_pwm.as_mut() {
                *rudder = pulses.rudder.unwrap_or(*rudder);
                *sail = pulses.sail.unwrap_or(*sail);
            }
        }
        let (mut out, gcs_streams, mut to_port) = if self.plays_fc {
            // Each link gets its own streams, at its own rates.
            (
                c.gcs.events(&c.snap, &c.ap, &events),
                c.gcs.streams(Link::Gcs, &c.snap, &c.ap),
                c.gcs.streams(Link::Companion, &c.snap, &c.ap),
            )
        } else {
            (
                c.gcs.telemetry(&c.snap, &c.ap, &events),
                Vec::new(),
                Vec::new(),
            )
        };
        out.extend(released.map(|t| status_text(MavSeverity::MAV_SEVERITY_INFO, t)));
        out.extend(
            g.changes
                .iter()
                .map(|ch| status_text(ch.severity(), ch.text())),
        );
        out.extend(
            tick.forward
                .iter()
                .filter(|(_, m)| matches!(m, MavMessage::STATUSTEXT(_)))
                .map(|(_, m)| Outgoing::broadcast(m.clone())),
        );
        out.extend(
            tick.notices
                .iter()
                .map(|n| status_text(n.severity(), &n.text())),
        );
        if self.plays_fc && now >= self.next_companion_heartbeat {
            // The companion judges the flight controller's HEARTBEAT on the vehicle
            // clock, as it would ArduPilot's at a speed-up; the ground stations' go at
            // 1 Hz of wall time from the GCS task.
            self.next_companion_heartbeat = now + 1000;
            to_port.push(Outgoing::broadcast(telemetry::heartbeat(&c.ap)));
        }
        if self.plays_fc && !may_steer(c.ap.armed(), c.ap.mode()) {
            // Leaving AUTO or disarming gives the outputs back at once, as the script does.
            if let Some(text) = c.gcs.servos.release() {
                out.push(status_text(MavSeverity::MAV_SEVERITY_INFO, text));
            }
        }
        self.status.show(&c.ap, &c.snap);
        if self.companion_lockstep {
            // Last on the companion's link: it answers once it has all of this period.
            let marker = crate::protocol::lockstep::emulator_marker(now * 1000).message();
            to_port.push(Outgoing::broadcast(marker));
        }
        Gathered {
            input,
            out,
            gcs_streams,
            to_port,
            point,
        }
    }

    /// Playing the flight controller: what goes on the outputs this tick (the companion's
    /// pulses over its own command), noted in the snapshot and the track.
    fn outputs(&mut self, tick: &Tick, due: bool) -> Option<Input> {
        let now = tick.time_ms;
        let servos = self.link_cfg.servos;
        let (text, output) = {
            let mut c = lock(&self.core);
            let (pulses, text) = c.gcs.servos.pulses(now * 1000);
            let own = own_output(
                &c.ap,
                c.gcs.rc_override,
                c.snap.outputs_pwm,
                &servos,
                self.own_input,
            );
            let output = fc_output(own, pulses, &servos);
            c.snap.outputs_pwm = output_pwm(output, pulses, &servos, c.snap.outputs_pwm, || {
                tick.view.servo_pwm().map(|p| p.value)
            });
            if due {
                c.snap.input = output;
                self.summary.companion_periods +=
                    u64::from(pulses.rudder.is_some() || pulses.sail.is_some());
                if let (Some(p), Some(u)) = (self.pending.as_mut(), output) {
                    p.sail_deg = u.sail.to_degrees();
                    p.rudder_deg = u.rudder.to_degrees();
                }
            }
            (text, output)
        };
        let _ = self.tx.send(
            text.map(|t| status_text(MavSeverity::MAV_SEVERITY_INFO, t))
                .into_iter()
                .collect(),
        );
        output
    }

    /// The run is over: its progress marked finished when it stopped on purpose (`clean`),
    /// the last track point filed, and the summary completed with how the mission ended.
    pub(super) fn finish(&mut self, clean: bool, params: &ParamStore) -> RunSummary {
        self.status.finish();
        if let Some(full) = self.settle() {
            let text = self.log_full(full);
            let _ = self.tx.send(vec![text]);
        }
        if let Some(csv) = self.track_csv.as_mut() {
            if let Err(e) = csv.flush() {
                eprintln!("sailmpc: error: writing the track CSV: {e}");
            }
        }
        let mut summary = std::mem::take(&mut self.summary);
        let time_s = self.clock.load(Ordering::Relaxed) as f64 / 1000.0;
        summary.stop = self.stop;
        {
            let mut c = lock(&self.core);
            if clean {
                c.stopped_on_purpose();
            }
            summary.fallbacks = c.ap.fallbacks();
            let mission = c.gcs.missions.mission();
            summary.waypoints = summary::waypoints(&c.ap, mission, params);
            let items = u16::try_from(mission.items.len().saturating_sub(1)).unwrap_or(u16::MAX);
            summary.not_complete = c.watch.verdict(
                self.stop,
                time_s,
                c.ap.current_item(),
                items,
                c.ap.armed(),
                c.ap.mode(),
                c.ap.progress(),
            );
            summary.truncated = c.logs_full.clone();
        }
        summary.sim_time_s = time_s;
        summary.wall_s = self.started.elapsed().as_secs_f64();
        summary.peak_rss_kb = peak_rss_kb();
        summary
    }
}

/// Connects to the vehicle again after `lost`, saying so to the ground stations, until it
/// answers (None: interrupted first).
async fn reconnect(
    vehicle: &Endpoint,
    link_cfg: LinkConfig,
    lost: &VehicleLinkError,
    tx: &Outbox,
    interrupted: &tokio::sync::Notify,
) -> Option<VehicleLink> {
    eprintln!("sailmpc: {lost}; reconnecting");
    let _ = tx.send(vec![status_text(
        MavSeverity::MAV_SEVERITY_CRITICAL,
        "Vehicle link lost: control paused, reconnecting",
    )]);
    let link = VehicleLink::reconnect(vehicle, link_cfg, interrupted).await?;
    eprintln!("sailmpc: vehicle link {vehicle} back");
    let _ = tx.send(vec![status_text(
        MavSeverity::MAV_SEVERITY_INFO,
        "Vehicle link back",
    )]);
    Some(link)
}

/// In lockstep, keeps simulated time to `speed` times the wall clock (None: as fast as the CPU
/// allows). `sim --lockstep` paces at 1 while the boat is disarmed, so that a script's or a
/// person's set-up (connect, upload, arm) costs the boat seconds of drifting, not the hundreds
/// of seconds it would at full speed, and not at all once armed; `sim` and `sim --speedup N`
/// pace at 1 or N throughout, which keeps the companion in lockstep however busy the machine
/// is (a companion that renews a 600 ms hold in wall time could not keep up at 50x). `pace`
/// holds the wall instant and vehicle time the spell at this speed began, and the speed.
async fn pace_lockstep(pace: &mut Option<(Instant, u64, f64)>, speed: Option<f64>, now_ms: u64) {
    let Some(speed) = speed.filter(|s| s.is_finite() && *s > 0.0) else {
        *pace = None;
        return;
    };
    if pace.is_some_and(|(_, _, s)| s != speed) {
        *pace = None;
    }
    let (wall0, sim0, _) = *pace.get_or_insert((Instant::now(), now_ms, speed));
    let due = wall0 + Duration::from_secs_f64(now_ms.saturating_sub(sim0) as f64 / 1000.0 / speed);
    tokio::time::sleep_until(due.into()).await;
}
