//! The emulated flight controller without sockets: the boat model, its two servos, the
//! stream-rate table, the sensors and a simulated clock. [`Vehicle::handle`] answers one
//! incoming message, [`Vehicle::advance_to`] integrates the model and returns the telemetry
//! that fell due; both return [`Outgoing`] messages for the edge to frame. Nothing here reads
//! a clock, so the same inputs give the same outputs, byte for byte.

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavResult, COMMAND_ACK_DATA, MESSAGE_INTERVAL_DATA,
};

use crate::model::{rk4_step, Boat, Input, State, DEFAULT_STEP_S};
use crate::protocol::params::{Pacing, ParamServer, ParamStore};
use crate::protocol::{addressed_to, Address, Outgoing};
use crate::scenario::{Scenario, WindField};

use super::params;
use super::sensors::{GeoOrigin, Sensors};
use super::servo::{Servo, ServoMap, RUDDER_CHANNEL, SAIL_CHANNEL};
use super::streams::{Interval, Stream, Streams};
use super::telemetry::{self, Truth};

/// ArduPilot SITL's default home (Canberra Model Aircraft Club), used when nothing else says.
pub const DEFAULT_HOME: (f64, f64) = (-35.363261, 149.165230);

/// Unix time the simulated clock starts at unless told otherwise: 2025-01-01T00:00:00Z, us.
pub const DEFAULT_EPOCH_UNIX_US: u64 = 1_735_689_600_000_000;

/// HOME_POSITION message id (sent on request).
const HOME_POSITION_ID: u32 = 242;
/// AUTOPILOT_VERSION message id (sent on request).
const AUTOPILOT_VERSION_ID: u32 = 148;

/// Fixed settings of an emulated vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleConfig {
    /// MAVLink system id.
    pub system_id: u8,
    /// MAVLink component id (1, the autopilot).
    pub component_id: u8,
    /// Geographic origin of the local frame.
    pub home: GeoOrigin,
    /// Seed of the sensor noise.
    pub noise_seed: u64,
    /// Unix time at simulated boot, us (SYSTEM_TIME).
    pub epoch_unix_us: u64,
    /// Integration step, s.
    pub step_s: f64,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        VehicleConfig {
            system_id: 1,
            component_id: 1,
            home: GeoOrigin::from_degrees(DEFAULT_HOME.0, DEFAULT_HOME.1),
            noise_seed: 0,
            epoch_unix_us: DEFAULT_EPOCH_UNIX_US,
            step_s: DEFAULT_STEP_S,
        }
    }
}

/// An emulated ArduPilot Rover sailboat.
#[derive(Debug)]
pub struct Vehicle {
    config: VehicleConfig,
    boat: Boat,
    wind: WindField,
    state: State,
    t_us: u64,
    step_us: u64,
    rudder: Servo,
    sail: Servo,
    streams: Streams,
    sensors: Sensors,
    params: ParamServer,
}

impl Vehicle {
    /// A vehicle at the scenario's initial state, servos at its fixed input (or centred and
    /// sheeted in), parameters from `store` (see [`params::store`]).
    pub fn new(scenario: &Scenario, config: VehicleConfig, store: ParamStore) -> Self {
        let fixed = scenario.fixed().unwrap_or_default().clamped(&scenario.boat);
        // The step is a whole number of microseconds so that clock and schedules stay exact.
        let step_us = ((config.step_s * 1e6).round() as u64).max(1);
        let own = (config.system_id, config.component_id);
        // A loopback link takes the whole list at once; pacing only matters on radios.
        let pacing = Pacing {
            burst: usize::MAX,
            interval_ms: 0,
        };
        let mut v = Vehicle {
            config,
            boat: scenario.boat.clone(),
            wind: scenario.wind.field(),
            state: scenario.initial.state(),
            t_us: 0,
            step_us,
            rudder: Servo::new(ServoMap::rudder(), fixed.rudder),
            sail: Servo::new(ServoMap::mainsail(), fixed.sail),
            streams: Streams::new(),
            sensors: Sensors::new(config.noise_seed, params::noise(&store)),
            params: ParamServer::new(own, store).with_pacing(pacing),
        };
        v.reload_params();
        v
    }

    /// The `(system, component)` the vehicle sends as.
    pub fn ids(&self) -> Address {
        (self.config.system_id, self.config.component_id)
    }

    /// Simulated time since boot, us.
    pub fn time_us(&self) -> u64 {
        self.t_us
    }

    /// Integration step, us.
    pub fn step_us(&self) -> u64 {
        self.step_us
    }

    /// The model's true state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The servos' actual angles as the model's input.
    pub fn input(&self) -> Input {
        Input {
            sail: self.sail.position,
            rudder: self.rudder.position,
        }
    }

    /// The servo positions, SERVO1 and SERVO4, us.
    pub fn servo_pwm(&self) -> (u16, u16) {
        (self.rudder.pwm(), self.sail.pwm())
    }

    /// The stream-rate table.
    pub fn streams(&self) -> &Streams {
        &self.streams
    }

    /// The parameters.
    pub fn params(&self) -> &ParamStore {
        self.params.store()
    }

    fn reload_params(&mut self) {
        let store = self.params.store();
        (self.rudder.slew, self.sail.slew) = params::slew(store);
        self.sensors.noise = params::noise(store);
    }

    fn truth(&self) -> Truth {
        Truth {
            t_us: self.t_us,
            state: self.state,
            wind: self.wind.at(self.t_us as f64 * 1e-6),
            rudder_pwm: self.rudder.pwm(),
            sail_pwm: self.sail.pwm(),
            epoch_unix_us: self.config.epoch_unix_us,
        }
    }

    fn stream_messages(&mut self, stream: Stream) -> Vec<Outgoing> {
        let truth = self.truth();
        telemetry::messages(stream, &truth, &self.config.home, &mut self.sensors)
            .into_iter()
            .map(Outgoing::broadcast)
            .collect()
    }

    /// One message of every enabled stream now, for a peer that just connected; the schedule
    /// is left as it is.
    pub fn snapshot(&mut self) -> Vec<Outgoing> {
        let enabled = self.streams.enabled();
        enabled
            .into_iter()
            .flat_map(|s| self.stream_messages(s))
            .collect()
    }

    /// Integrates whole steps up to `target_us` (never past it) and returns the telemetry due
    /// on the way, each message stamped with the simulated time it fell due.
    pub fn advance_to(&mut self, target_us: u64) -> Vec<Outgoing> {
        let mut out = Vec::new();
        let dt = self.step_us as f64 * 1e-6;
        while self.t_us + self.step_us <= target_us {
            let wind = self.wind.at(self.t_us as f64 * 1e-6);
            self.rudder.step(dt);
            self.sail.step(dt);
            let input = self.input().clamped(&self.boat);
            self.state = rk4_step(&self.boat, &self.state, &input, &wind, dt);
            self.t_us += self.step_us;
            for stream in self.streams.due(self.t_us) {
                out.extend(self.stream_messages(stream));
            }
            out.extend(self.params.poll(self.t_us / 1000));
        }
        out
    }

    /// Advances by `dt_s` seconds (rounded down to whole steps).
    pub fn advance(&mut self, dt_s: f64) -> Vec<Outgoing> {
        let dt_us = (dt_s.max(0.0) * 1e6).round() as u64;
        self.advance_to(self.t_us + dt_us)
    }

    /// Answers one message from `from`; commands get a COMMAND_ACK each.
    // REQUEST_DATA_STREAM is deprecated but still in wide use (MAVProxy, pymavlink).
    #[allow(deprecated)]
    pub fn handle(&mut self, from: Address, msg: &MavMessage) -> Vec<Outgoing> {
        let own = self.ids();
        let for_us = |system, component| addressed_to(own, system, component);
        match msg {
            MavMessage::COMMAND_LONG(c) if for_us(c.target_system, c.target_component) => {
                let p = [c.param1, c.param2, c.param3, c.param4];
                self.command(from, c.command, p)
            }
            MavMessage::COMMAND_INT(c) if for_us(c.target_system, c.target_component) => {
                let p = [c.param1, c.param2, c.param3, c.param4];
                self.command(from, c.command, p)
            }
            MavMessage::RC_CHANNELS_OVERRIDE(m) if for_us(m.target_system, m.target_component) => {
                // 0 releases a channel and UINT16_MAX leaves it alone; with no RC receiver
                // behind the override both keep the last command.
                let live = |pwm: u16| (pwm != 0 && pwm != u16::MAX).then_some(f64::from(pwm));
                if let Some(pwm) = live(m.chan1_raw) {
                    self.rudder.command_pwm(pwm);
                }
                if let Some(pwm) = live(m.chan4_raw) {
                    self.sail.command_pwm(pwm);
                }
                Vec::new()
            }
            MavMessage::REQUEST_DATA_STREAM(m) if for_us(m.target_system, m.target_component) => {
                let start = m.start_stop != 0;
                let now = self.t_us;
                self.streams
                    .request_data_stream(m.req_stream_id, m.req_message_rate, start, now);
                Vec::new()
            }
            MavMessage::PARAM_REQUEST_LIST(_)
            | MavMessage::PARAM_REQUEST_READ(_)
            | MavMessage::PARAM_SET(_) => {
                let out = self.params.handle(self.t_us / 1000, from, msg);
                if self.params.take_changed() {
                    self.reload_params();
                }
                out
            }
            _ => Vec::new(),
        }
    }

    // GET_MESSAGE_INTERVAL and REQUEST_AUTOPILOT_CAPABILITIES are deprecated; GCSs send them.
    #[allow(deprecated)]
    fn command(&mut self, from: Address, command: MavCmd, p: [f32; 4]) -> Vec<Outgoing> {
        use MavResult::*;
        let ack = |result| {
            Outgoing::to(
                from,
                MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                    command,
                    result,
                    progress: 0,
                    result_param2: 0,
                    target_system: from.0,
                    target_component: from.1,
                }),
            )
        };
        match command {
            MavCmd::MAV_CMD_DO_SET_SERVO => vec![ack(self.set_servo(p[0], p[1]))],
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                vec![ack(self.set_interval(p[0], p[1]))]
            }
            MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL => {
                let Some(id) = message_id(p[0]) else {
                    return vec![ack(MAV_RESULT_DENIED)];
                };
                let interval_us = match Stream::from_message_id(id) {
                    // 0 says "not available", -1 "disabled" (MESSAGE_INTERVAL's definition).
                    None => 0,
                    Some(s) => self
                        .streams
                        .interval_us(s)
                        .map_or(-1, |us| i32::try_from(us).unwrap_or(i32::MAX)),
                };
                let reply = MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
                    interval_us,
                    message_id: id as u16,
                });
                vec![ack(MAV_RESULT_ACCEPTED), Outgoing::to(from, reply)]
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                let Some(id) = message_id(p[0]) else {
                    return vec![ack(MAV_RESULT_DENIED)];
                };
                let msgs = match (id, Stream::from_message_id(id)) {
                    (_, Some(s)) => self.stream_messages(s),
                    (HOME_POSITION_ID, None) => vec![Outgoing::broadcast(
                        telemetry::home_position(&self.config.home, self.t_us),
                    )],
                    (AUTOPILOT_VERSION_ID, None) => {
                        vec![Outgoing::to(from, telemetry::autopilot_version())]
                    }
                    _ => return vec![ack(MAV_RESULT_DENIED)],
                };
                std::iter::once(ack(MAV_RESULT_ACCEPTED))
                    .chain(msgs)
                    .collect()
            }
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => vec![
                ack(MAV_RESULT_ACCEPTED),
                Outgoing::to(from, telemetry::autopilot_version()),
            ],
            // QGC and MAVProxy probe with many commands on connect; say no at once.
            _ => vec![ack(MAV_RESULT_UNSUPPORTED)],
        }
    }

    fn set_servo(&mut self, channel: f32, pwm: f32) -> MavResult {
        let servo = match channel {
            c if c == f32::from(RUDDER_CHANNEL) => &mut self.rudder,
            c if c == f32::from(SAIL_CHANNEL) => &mut self.sail,
            // Only SERVO1 and SERVO4 drive anything on this boat.
            _ => return MavResult::MAV_RESULT_DENIED,
        };
        let pwm = f64::from(pwm).round();
        if !servo.map.accepts(pwm) {
            return MavResult::MAV_RESULT_DENIED;
        }
        servo.command_pwm(pwm);
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn set_interval(&mut self, id: f32, interval_us: f32) -> MavResult {
        let Some(stream) = message_id(id).and_then(Stream::from_message_id) else {
            return MavResult::MAV_RESULT_DENIED;
        };
        let interval = if interval_us == -1.0 {
            Interval::Disabled
        } else if interval_us == 0.0 {
            Interval::Default
        } else if interval_us.is_finite() && interval_us > 0.0 {
            Interval::Every(interval_us.round() as u64)
        } else {
            return MavResult::MAV_RESULT_DENIED;
        };
        self.streams.set(stream, interval, self.t_us);
        MavResult::MAV_RESULT_ACCEPTED
    }
}

/// A message id carried in a float command parameter, if it is a whole number in range.
fn message_id(p: f32) -> Option<u32> {
    (p.is_finite() && p >= 0.0 && p.fract() == 0.0 && p < 16_777_216.0).then_some(p as u32)
}

#[cfg(test)]
mod tests;
