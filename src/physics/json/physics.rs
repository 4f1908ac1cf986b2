//! The boat's physics behind ArduPilot's JSON backend, without sockets: one servo packet in,
//! one reply out (docs/json_physics.md).
//!
//! Each new frame maps the rudder and mainsail pulses to angles through the boat file's
//! `[servos]`, moves the servos (with their slew limits) and the 4-DOF model (`rk4_step`, in
//! sub-steps no longer than the model's default step) by 1 / frame_rate, and answers with the
//! state as ArduPilot's sensors see it ([`super::imu`]). The same frame again is answered again
//! without a step (ArduPilot resends when a reply is lost); a frame number smaller than the
//! last means ArduPilot restarted, and the boat is a fresh one at time 0.
//!
//! Until [`JsonPhysics::release`] the boat is held, level and at rest, on the scenario's
//! initial heading, `launch_distance_m` short of its initial position; released, it is pushed
//! along the heading at the one constant acceleration that brings it to the scenario's initial
//! surge exactly at the initial position, where the model takes over from exactly the
//! scenario's initial state (docs/launch.md). The scenario's clock (its wind schedule) is 0
//! there: the mission's start.

use crate::model::{rk4_step, wrap_pi, ApparentWind, Boat, Input, State, TrueWind, DEFAULT_STEP_S};
use crate::protocol::params::ParamStore;
use crate::protocol::servo::Servo;
use crate::scenario::{Scenario, WindField};

use super::super::params;
use super::super::sensors::{Noise, Sensors};
use super::imu;
use super::packet::{PacketError, ServoPacket};
use super::reply::{Imu, Reply, Windvane};

/// The launch distance unless told otherwise, m: long enough for a gentle push (0.2 m/s^2 to
/// 2 m/s over 10 s), short enough to stay near the scenario's start.
pub const DEFAULT_LAUNCH_DISTANCE_M: f64 = 10.0;

/// Fixed settings of the physics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JsonConfig {
    /// Seed of the vane's noise.
    pub noise_seed: u64,
    /// Noise levels (only the wind's apply: ArduPilot's SITL adds its own GPS and IMU noise).
    pub noise: Noise,
    /// Servo slew limits (rudder, sail), rad/s; 0 = instant.
    pub slew: (f64, f64),
    /// How far short of the scenario's start the boat is held, m (0 with an initial surge of
    /// 0).
    pub launch_distance_m: f64,
}

impl JsonConfig {
    /// The noise and slew of the physics' SIM_* parameters (as `sailmpc sim` uses them).
    pub fn from_params(store: &ParamStore, noise_seed: u64) -> Self {
        JsonConfig {
            noise_seed,
            noise: params::noise(store),
            slew: params::slew(store),
            launch_distance_m: DEFAULT_LAUNCH_DISTANCE_M,
        }
    }
}

/// Where the boat is in its launch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// At rest short of the start, waiting for [`JsonPhysics::release`].
    Held,
    /// Being pushed to the scenario's initial surge.
    Launch,
    /// The model sails it from the scenario's initial state.
    Sailing,
}

impl Phase {
    /// A word for logs and CSV files.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Held => "held",
            Phase::Launch => "launch",
            Phase::Sailing => "sailing",
        }
    }
}

/// When the boat was released and when its launch ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Launch {
    /// Physics time of the release, s.
    pub released_at_s: f64,
    /// Physics time the push ends at the scenario's start with its initial state: the
    /// mission's start (the scenario's time 0), s.
    pub mission_start_s: f64,
}

/// One step's truth, for whoever records the track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    /// Physics time after the step, s (ArduPilot's time since boot).
    pub t_s: f64,
    /// ArduPilot's frame number.
    pub frame_count: u32,
    /// The launch phase.
    pub phase: Phase,
    /// The boat's true state.
    pub state: State,
    /// The rudder's actual angle, rad.
    pub rudder: f64,
    /// The sail's actual angle, rad.
    pub sail: f64,
    /// The true wind at the boat.
    pub wind: TrueWind,
    /// The apparent wind the vane reported (noise included).
    pub vane: ApparentWind,
}

/// What a frame was.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FrameKind {
    /// A new frame: the physics stepped.
    Stepped,
    /// The first frame of a restarted ArduPilot: a fresh boat stepped once.
    Restarted,
    /// The frame answered last, again: the same reply, no step.
    Repeated,
}

/// Counts since the physics was built (a restart of ArduPilot does not reset them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Frames stepped.
    pub frames: u64,
    /// Frames answered again without a step.
    pub repeats: u64,
    /// Datagrams that were not servo packets.
    pub bad_packets: u64,
    /// ArduPilot restarts seen (its frame number went back).
    pub restarts: u64,
    /// Model sub-steps whose result was not finite and was refused (the state kept).
    pub refused_steps: u64,
    /// Replies whose sensors were not finite, sent with the gyro, accelerometer, velocity and
    /// vane of a boat at rest instead (the position and attitude kept).
    pub sensor_faults: u64,
}

/// The launch, fixed when the boat is built.
#[derive(Debug, Clone, Copy)]
struct Ramp {
    /// Where the boat is held (north, east), m.
    hold: (f64, f64),
    /// Push duration, ns (0: no push).
    duration_ns: u64,
    /// Acceleration along the heading, m/s^2 (signed with the initial surge).
    accel: f64,
}

/// The part a restart of ArduPilot builds afresh.
#[derive(Debug, Clone)]
struct Boatyard {
    t_ns: u64,
    phase: Phase,
    /// Physics time of the release, ns.
    released_ns: Option<u64>,
    state: State,
    rudder: Servo,
    sail: Servo,
    sensors: Sensors,
}

/// The JSON physics state machine.
#[derive(Debug, Clone)]
pub struct JsonPhysics {
    boat: Boat,
    wind: WindField,
    initial: State,
    fixed: Input,
    config: JsonConfig,
    ramp: Ramp,
    yard: Boatyard,
    last_frame: Option<u32>,
    reply: Vec<u8>,
    sample: Option<TruthSample>,
    counters: Counters,
}

impl JsonPhysics {
    /// The physics of `scenario`'s boat (with its initial state, wind and servo maps), held.
    pub fn new(scenario: &Scenario, config: JsonConfig) -> Self {
        let initial = scenario.initial.state();
        let u0 = initial.surge;
        let d = if u0 == 0.0 {
            0.0
        } else {
            config.launch_distance_m.max(0.0)
        };
        // s(t) = -d sign(u0) + a t^2 / 2 reaches 0 with speed u0 at t = 2 d / |u0|.
        let duration_s = 2.0 * d / u0.abs().max(f64::MIN_POSITIVE);
        let duration_ns = (duration_s * 1e9).round() as u64;
        let accel = if duration_ns == 0 {
            0.0
        } else {
            u0 / (duration_ns as f64 / 1e9)
        };
        let back = d * u0.signum();
        let (s, c) = initial.heading.sin_cos();
        let ramp = Ramp {
            hold: (initial.north - back * c, initial.east - back * s),
            duration_ns,
            accel,
        };
        let fixed = scenario.fixed().unwrap_or_default().clamped(&scenario.boat);
        JsonPhysics {
            boat: scenario.boat.clone(),
            wind: scenario.wind.field(),
            initial,
            fixed,
            config,
            ramp,
            yard: Self::fresh_yard(&scenario.boat, &ramp, &initial, fixed, &config),
            last_frame: None,
            reply: Vec::new(),
            sample: None,
            counters: Counters::default(),
        }
    }

    /// A boat at time 0, held (at rest, level, short of the start), its servos at the
    /// scenario's fixed input, its noise from the seed.
    fn fresh_yard(
        boat: &Boat,
        ramp: &Ramp,
        initial: &State,
        fixed: Input,
        config: &JsonConfig,
    ) -> Boatyard {
        let mut rudder = Servo::new(boat.servos.rudder.map, fixed.rudder);
        let mut sail = Servo::new(boat.servos.sail.map, fixed.sail);
        (rudder.slew, sail.slew) = config.slew;
        Boatyard {
            t_ns: 0,
            phase: Phase::Held,
            released_ns: None,
            state: State {
                north: ramp.hold.0,
                east: ramp.hold.1,
                heading: initial.heading,
                ..Default::default()
            },
            rudder,
            sail,
            sensors: Sensors::new(config.noise_seed, config.noise),
        }
    }

    /// Answers one datagram. `Ok` means there is a reply to send ([`JsonPhysics::reply`]);
    /// a datagram that is not a servo packet is counted and gets none.
    pub fn handle(&mut self, bytes: &[u8]) -> Result<FrameKind, PacketError> {
        let packet = match ServoPacket::parse(bytes) {
            Ok(p) => p,
            Err(e) => {
                self.counters.bad_packets += 1;
                return Err(e);
            }
        };
        Ok(self.frame(&packet))
    }

    /// Answers one servo packet.
    pub fn frame(&mut self, packet: &ServoPacket) -> FrameKind {
        let kind = match self.last_frame {
            Some(last) if packet.frame_count == last && !self.reply.is_empty() => {
                self.counters.repeats += 1;
                return FrameKind::Repeated;
            }
            Some(last) if packet.frame_count < last => {
                self.counters.restarts += 1;
                self.yard = Self::fresh_yard(
                    &self.boat,
                    &self.ramp,
                    &self.initial,
                    self.fixed,
                    &self.config,
                );
                FrameKind::Restarted
            }
            _ => FrameKind::Stepped,
        };
        self.last_frame = Some(packet.frame_count);
        self.step(packet);
        self.counters.frames += 1;
        self.answer(packet.frame_count);
        kind
    }

    /// The reply to the last frame: "\n{...}\n" (empty before the first).
    pub fn reply(&self) -> &[u8] {
        &self.reply
    }

    /// The truth after the last step (`None` before the first).
    pub fn sample(&self) -> Option<&TruthSample> {
        self.sample.as_ref()
    }

    /// Physics time, us (ArduPilot's time since boot, while it has not seen a physics reset).
    pub fn time_us(&self) -> u64 {
        self.yard.t_ns / 1000
    }

    /// Physics time, s.
    pub fn time_s(&self) -> f64 {
        self.yard.t_ns as f64 / 1e9
    }

    /// The launch phase.
    pub fn phase(&self) -> Phase {
        self.yard.phase
    }

    /// The counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The boat's true state.
    pub fn state(&self) -> &State {
        &self.yard.state
    }

    /// The boat.
    pub fn boat(&self) -> &Boat {
        &self.boat
    }

    /// Starts the launch now (from the next frame on); a second call changes nothing. With an
    /// initial surge of 0 the boat is at the start with the scenario's initial state at once.
    pub fn release(&mut self) -> Launch {
        if self.yard.released_ns.is_none() {
            let now = self.yard.t_ns;
            self.yard.released_ns = Some(now);
            if self.ramp.duration_ns == 0 {
                self.yard.phase = Phase::Sailing;
                self.yard.state = self.initial;
            } else {
                self.yard.phase = Phase::Launch;
            }
        }
        self.launch()
            .unwrap_or_else(|| unreachable!("released just now"))
    }

    /// The launch's times, once released.
    pub fn launch(&self) -> Option<Launch> {
        self.yard.released_ns.map(|r| Launch {
            released_at_s: r as f64 / 1e9,
            mission_start_s: (r + self.ramp.duration_ns) as f64 / 1e9,
        })
    }

    /// The scenario's clock at physics time `t_ns`: 0 at the mission's start, negative before
    /// (held, it stands at the launch's start).
    fn scenario_time(&self, t_ns: u64) -> f64 {
        let d = self.ramp.duration_ns as f64 / 1e9;
        match self.yard.released_ns {
            Some(r) => (t_ns as f64 - r as f64) * 1e-9 - d,
            None => -d,
        }
    }

    fn step(&mut self, packet: &ServoPacket) {
        let servos = self.boat.servos;
        if let Some(pwm) = servos.rudder.pulse(&packet.pwm) {
            self.yard.rudder.command_pwm(f64::from(pwm));
        }
        if let Some(pwm) = servos.sail.pulse(&packet.pwm) {
            self.yard.sail.command_pwm(f64::from(pwm));
        }
        let dt_ns = (1e9 / f64::from(packet.frame_rate)).round() as u64;
        // Sub-steps no longer than the model's step: a low frame rate stays stable.
        let n = dt_ns.div_ceil((DEFAULT_STEP_S * 1e9) as u64).max(1);
        let mut done = 0;
        for k in 1..=n {
            let to = dt_ns * k / n;
            self.sub_step(to - done);
            done = to;
        }
    }

    fn sub_step(&mut self, h_ns: u64) {
        let h = h_ns as f64 / 1e9;
        self.yard.rudder.step(h);
        self.yard.sail.step(h);
        let t0 = self.yard.t_ns;
        let t1 = t0 + h_ns;
        self.yard.t_ns = t1;
        match self.yard.phase {
            Phase::Held => {}
            Phase::Launch => {
                let r = self.yard.released_ns.unwrap_or(t0);
                let end = r + self.ramp.duration_ns;
                if t1 < end {
                    self.yard.state = self.pushed((t1 - r) as f64 / 1e9);
                } else {
                    // The push ends inside this sub-step: from its end on, the model.
                    self.yard.phase = Phase::Sailing;
                    self.yard.state = self.initial;
                    self.integrate(end, t1 - end);
                }
            }
            Phase::Sailing => self.integrate(t0, h_ns),
        }
    }

    /// The pushed boat `tau` seconds after the release.
    fn pushed(&self, tau: f64) -> State {
        let a = self.ramp.accel;
        let s = 0.5 * a * tau * tau;
        let (sin, cos) = self.initial.heading.sin_cos();
        State {
            north: self.ramp.hold.0 + s * cos,
            east: self.ramp.hold.1 + s * sin,
            heading: self.initial.heading,
            surge: a * tau,
            ..Default::default()
        }
    }

    /// The model from `from_ns` for `h_ns`.
    fn integrate(&mut self, from_ns: u64, h_ns: u64) {
        if h_ns == 0 {
            return;
        }
        let wind = self.wind.at(self.scenario_time(from_ns));
        let next = rk4_step(
            &self.boat,
            &self.yard.state,
            &self.input(),
            &wind,
            h_ns as f64 / 1e9,
        );
        if next.is_finite() {
            self.yard.state = next;
        } else {
            self.counters.refused_steps += 1;
        }
    }

    fn input(&self) -> Input {
        Input {
            sail: self.yard.sail.position,
            rudder: self.yard.rudder.position,
        }
        .clamped(&self.boat)
    }

    /// Builds the reply and the truth sample at the time now.
    fn answer(&mut self, frame_count: u32) {
        let t_ns = self.yard.t_ns;
        let wind = self.wind.at(self.scenario_time(t_ns));
        let s = self.yard.state;
        let accel = match self.yard.phase {
            Phase::Held => [0.0, 0.0],
            Phase::Launch => {
                let (sin, cos) = s.heading.sin_cos();
                [self.ramp.accel * cos, self.ramp.accel * sin]
            }
            Phase::Sailing => imu::ground_acceleration(&self.boat, &s, &self.input(), &wind),
        };
        let seen = imu::masthead_wind(&s, &self.boat.wind_vane, &wind);
        let vane = self.yard.sensors.apparent_wind(seen);
        let (vn, ve) = s.ground_velocity();
        let reply = Reply {
            timestamp: t_ns as f64 / 1e9,
            imu: Imu {
                gyro: imu::body_rates(&s),
                accel_body: imu::specific_force(&s, accel, self.boat.environment.gravity),
            },
            position: [s.north, s.east, 0.0],
            velocity: [vn, ve, 0.0],
            attitude: [s.heel, 0.0, wrap_pi(s.heading)],
            windvane: Windvane {
                direction: vane.angle,
                speed: vane.speed,
            },
        };
        if reply.encode(&mut self.reply).is_err() {
            // The state is finite (non-finite steps are refused); should a sensor still not
            // be, ArduPilot gets the boat at rest where it is rather than no answer (which
            // would stop its clock), and the counter says so.
            self.counters.sensor_faults += 1;
            let mut held = reply;
            held.imu = Imu {
                gyro: [0.0; 3],
                accel_body: [0.0, 0.0, -self.boat.environment.gravity],
            };
            held.velocity = [0.0; 3];
            held.windvane = Windvane {
                direction: 0.0,
                speed: 0.0,
            };
            if held.encode(&mut self.reply).is_err() {
                unreachable!("a reply of the finite state and constants is finite");
            }
        }
        self.sample = Some(TruthSample {
            t_s: reply.timestamp,
            frame_count,
            phase: self.yard.phase,
            state: s,
            rudder: self.yard.rudder.position,
            sail: self.yard.sail.position,
            wind,
            vane,
        });
    }
}

#[cfg(test)]
mod tests;
