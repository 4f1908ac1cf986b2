//! The emulated flight controller without sockets: the boat model, its two servos, the
//! stream-rate table, the sensors and a simulated clock. [`Vehicle::handle`] answers one
//! incoming message, [`Vehicle::advance_to`] integrates the model and returns the telemetry
//! that fell due; both return [`Outgoing`] messages for the edge to frame. Nothing here reads
//! a clock, so the same inputs give the same outputs, byte for byte.
//!
//! Where it stands in for ArduPilot it refuses what ArduPilot refuses: DO_SET_SERVO on an
//! output a SERVOn_FUNCTION drives, RC_CHANNELS_OVERRIDE from anyone but SYSID_MYGCS, an
//! interval for NAMED_VALUE_FLOAT, a reboot while armed. The companion steers through
//! MAV_CMD_USER_1 ([`crate::protocol::outputs`]), as a Lua script lets it on the real one.

use mavlink::dialects::ardupilotmega::{
    MavMessage, MavResult, AUTOPILOT_VERSION_DATA, HOME_POSITION_DATA,
};
use mavlink::MessageData;

use crate::model::{rk4_step, Boat, Input, State, DEFAULT_STEP_S};
use crate::protocol::commands::{self, Decoded, Request};
use crate::protocol::params::{Pacing, ParamServer, ParamStore};
use crate::protocol::{addressed_to, Address, Outgoing};
use crate::scenario::{Scenario, WindField};

use super::params;
use super::sensors::{GeoOrigin, Sensors};
use super::streams::{Stream, Streams};
use super::telemetry::{self, info_text, Truth};
use crate::protocol::outputs::{self, function, Holds};
use crate::protocol::servo::Servo;

/// ArduPilot SITL's default home (Canberra Model Aircraft Club), used when nothing else says.
pub const DEFAULT_HOME: (f64, f64) = (-35.363261, 149.165230);

/// Unix time the simulated clock starts at unless told otherwise: 2025-01-01T00:00:00Z, us.
pub const DEFAULT_EPOCH_UNIX_US: u64 = 1_735_689_600_000_000;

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
    /// Simulated time of the last (re)boot of the flight controller, us: time_boot_ms counts
    /// from here while the boat, and `t_us`, go on.
    boot_us: u64,
    rudder: Servo,
    sail: Servo,
    /// The flight controller's own command to the rudder servo (SERVO1), rad: its initial
    /// setting, DO_SET_SERVO, RC override, trim after a companion hold.
    rudder_cmd: f64,
    /// The same for the mainsail servo (SERVO4), rad.
    sail_cmd: f64,
    /// The companion's pulses (MAV_CMD_USER_1), which win over the flight controller's own.
    holds: Holds,
    /// Whether the companion holds an output (for the script's two STATUSTEXTs).
    companion_steering: bool,
    /// Whether the wind vane has a speed sensor (the scenario's `wind_speed_sensor`).
    wind_speed_sensor: bool,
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
            boot_us: 0,
            rudder: Servo::new(scenario.boat.servos.rudder.map, fixed.rudder),
            sail: Servo::new(scenario.boat.servos.sail.map, fixed.sail),
            rudder_cmd: fixed.rudder,
            sail_cmd: fixed.sail,
            holds: Holds::default(),
            companion_steering: false,
            wind_speed_sensor: scenario.wind_speed_sensor,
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

    /// Simulated time since the emulator started, us (the model's and lockstep's clock; a
    /// reboot of the flight controller does not reset it).
    pub fn time_us(&self) -> u64 {
        self.t_us
    }

    /// Time since the flight controller last booted, us (what time_boot_ms reports).
    pub fn since_boot_us(&self) -> u64 {
        self.t_us - self.boot_us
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

    /// The servo positions, rudder and sail, us.
    pub fn servo_pwm(&self) -> (u16, u16) {
        (self.rudder.pwm(), self.sail.pwm())
    }

    /// SERVO1..SERVO16 as the outputs stand, us: the rudder and the sail on the outputs the
    /// boat file gives them, 0 on the others.
    fn outputs(&self) -> [u16; 16] {
        let mut out = [0; 16];
        let servos = &self.boat.servos;
        for (output, pwm) in [
            (servos.rudder.output, self.rudder.pwm()),
            (servos.sail.output, self.sail.pwm()),
        ] {
            if let Some(slot) = out.get_mut(usize::from(output).wrapping_sub(1)) {
                *slot = pwm;
            }
        }
        out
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
            // Telemetry times are since boot; Unix time goes on across a reboot.
            t_us: self.since_boot_us(),
            state: self.state,
            wind: self.wind.at(self.t_us as f64 * 1e-6),
            outputs: self.outputs(),
            epoch_unix_us: self.config.epoch_unix_us + self.boot_us,
        }
    }

    fn stream_messages(&mut self, stream: Stream) -> Vec<Outgoing> {
        let truth = self.truth();
        let (home, sensors) = (&self.config.home, &mut self.sensors);
        let msgs = match stream {
            Stream::Wind | Stream::AppWind => {
                telemetry::wind_messages(&truth, home, sensors, self.wind_speed_sensor)
            }
            _ => telemetry::messages(stream, &truth, home, sensors),
        };
        msgs.into_iter().map(Outgoing::broadcast).collect()
    }

    /// SERVOn_FUNCTION of every output, SERVO1 first.
    fn functions(&self) -> [i32; outputs::NUM_SERVO_CHANNELS as usize] {
        outputs::servo_functions(self.params.store())
    }

    /// The servo an output drives on this boat (the boat file's `[servos]`), with the flight
    /// controller's command to it.
    fn physical(&mut self, channel: u8) -> Option<(&mut Servo, &mut f64)> {
        let servos = &self.boat.servos;
        if channel == servos.rudder.output {
            Some((&mut self.rudder, &mut self.rudder_cmd))
        } else if channel == servos.sail.output {
            Some((&mut self.sail, &mut self.sail_cmd))
        } else {
            None
        }
    }

    /// Whether the companion may steer now (MAV_CMD_USER_1). Always, for now: the emulator
    /// has no modes of its own yet (the companion holds them). When they move here, the mode
    /// gate goes in this one place.
    fn companion_may_steer(&self) -> bool {
        true
    }

    /// The flight controller takes an output back from the companion: its own output for the
    /// function there is the rudder at trim and the sail fully eased (ArduPilot's
    /// `relax_sails`), the safe hand-back while the emulator has no modes.
    fn hand_back(&mut self, channel: u8) {
        let f = self.functions()[usize::from(channel - 1)];
        let pwm = match f {
            function::GROUND_STEERING => f64::from(self.rudder.map.pwm_trim),
            function::MAINSAIL => f64::from(self.sail.map.pwm_max),
            // Another function since the hold began: leave the output's command as it was.
            _ => return,
        };
        if let Some((servo, cmd)) = self.physical(channel) {
            *cmd = servo.map.angle(pwm);
        }
    }

    /// Points the servos at what drives them now: a companion hold, else the flight
    /// controller's own command; hands back outputs whose hold ran out.
    fn drive_servos(&mut self) -> Option<Outgoing> {
        for hold in self.holds.expire(self.t_us) {
            self.hand_back(hold.channel);
        }
        let released = self.companion_steering && self.holds.is_empty();
        let now = self.t_us;
        let servos = self.boat.servos;
        for channel in [servos.rudder.output, servos.sail.output] {
            let held = self.holds.pulse(channel, now);
            if let Some((servo, cmd)) = self.physical(channel) {
                servo.target = held.map_or(*cmd, |pwm| servo.map.angle(f64::from(pwm)));
            }
        }
        released.then(|| self.release_text())
    }

    /// The script's word when the companion no longer holds any output.
    fn release_text(&mut self) -> Outgoing {
        self.companion_steering = false;
        Outgoing::broadcast(info_text(outputs::RELEASED_TEXT))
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
            out.extend(self.drive_servos());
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

    /// Answers one message from `from`; commands get a COMMAND_ACK each. Commands and the
    /// legacy REQUEST_DATA_STREAM are decoded by [`commands::decode`], the flight controller's
    /// decoder too; what is acted on, and how, is this face's.
    pub fn handle(&mut self, from: Address, msg: &MavMessage) -> Vec<Outgoing> {
        let own = self.ids();
        if let Some(decoded) = commands::decode(own, msg) {
            return self.command(from, decoded);
        }
        let for_us = |system, component| addressed_to(own, system, component);
        match msg {
            MavMessage::RC_CHANNELS_OVERRIDE(m) if for_us(m.target_system, m.target_component) => {
                // ArduPilot takes overrides from its ground station only
                // (`msg.sysid != sysid_my_gcs()`: dropped without a word).
                if from.0 != outputs::sysid_mygcs(self.params.store()) {
                    return Vec::new();
                }
                // 0 releases a channel and UINT16_MAX leaves it alone; with no RC receiver
                // behind the override both keep the last command.
                let live = |pwm: u16| (pwm != 0 && pwm != u16::MAX).then_some(f64::from(pwm));
                if let Some(pwm) = live(m.chan1_raw) {
                    self.rudder_cmd = self.rudder.map.angle(pwm);
                }
                if let Some(pwm) = live(m.chan4_raw) {
                    self.sail_cmd = self.sail.map.angle(pwm);
                }
                Vec::new()
            }
            MavMessage::SERVO_OUTPUT_RAW(m) if from.0 == own.0 => {
                // The flight controller's own outputs, from its vehicle code on this system
                // (`sailmpc sim`'s flight controller, whose physics this is): what its
                // SRV_Channels would put on the outputs. A companion hold still wins.
                self.set_fc_outputs(m);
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

    /// Acts on a decoded request: the COMMAND_ACK (when it is a command) with any reply, a
    /// refusal's STATUSTEXT after it (to every link, as ArduPilot's queued text).
    fn command(&mut self, from: Address, decoded: Decoded) -> Vec<Outgoing> {
        use MavResult::*;
        let now = self.t_us;
        let (result, mut replies, text) = match decoded.request {
            Request::SetServo { channel, pwm } => with_text(self.set_servo(channel, pwm)),
            Request::ServoContract([rudder, sail, hold_ms]) => {
                with_text(self.servo_contract(rudder, sail, hold_ms))
            }
            Request::MessageInterval { id, interval_us } => with_text(
                self.streams
                    .schedule_mut()
                    .set_message_interval(id, interval_us, now),
            ),
            Request::GetMessageInterval(id) => {
                let (result, reply) = self.streams.schedule().message_interval(id);
                (result, vec![Outgoing::to(from, reply)], None)
            }
            Request::DataStream {
                stream,
                rate_hz,
                start,
            } => {
                self.streams
                    .schedule_mut()
                    .request_data_stream(stream, rate_hz, start, now);
                (MAV_RESULT_ACCEPTED, Vec::new(), None)
            }
            Request::Reboot { param1, forced } => (self.reboot(param1, forced), Vec::new(), None),
            Request::RequestMessage(id) => match self.one_message(from, id) {
                Some(msgs) => (MAV_RESULT_ACCEPTED, msgs, None),
                None => (MAV_RESULT_DENIED, Vec::new(), None),
            },
            Request::Capabilities => (
                MAV_RESULT_ACCEPTED,
                vec![Outgoing::to(from, telemetry::autopilot_version())],
                None,
            ),
            // The rest is vehicle code (modes, arming, missions) the physics does not have.
            // QGC and MAVProxy probe with many commands on connect; say no at once.
            _ => (MAV_RESULT_UNSUPPORTED, Vec::new(), None),
        };
        let Some(command) = decoded.ack else {
            // SET_MODE, REQUEST_DATA_STREAM, SET_POSITION_TARGET_GLOBAL_INT: no ACK.
            return Vec::new();
        };
        let ack = commands::ack(from, command, result);
        let mut out = Vec::with_capacity(replies.len() + 2);
        if decoded.request.reply_precedes_ack() {
            out.append(&mut replies);
            out.push(ack);
        } else {
            out.push(ack);
            out.append(&mut replies);
        }
        out.extend(text.map(|t| Outgoing::broadcast(info_text(&t))));
        out
    }

    /// The messages REQUEST_MESSAGE `id` asks for, if this face has them.
    fn one_message(&mut self, from: Address, id: u32) -> Option<Vec<Outgoing>> {
        if let Some(s) = Stream::from_message_id(id) {
            return Some(self.stream_messages(s));
        }
        match id {
            HOME_POSITION_DATA::ID => Some(vec![Outgoing::broadcast(telemetry::home_position(
                &self.config.home,
                self.t_us,
            ))]),
            AUTOPILOT_VERSION_DATA::ID => {
                Some(vec![Outgoing::to(from, telemetry::autopilot_version())])
            }
            _ => None,
        }
    }

    /// MAV_CMD_DO_SET_SERVO ([`outputs::do_set_servo`]); accepted on SERVO1/SERVO4, the servo
    /// moves (its pulse clamped to the servo's travel).
    fn set_servo(&mut self, channel: f32, pwm: f32) -> (MavResult, Option<String>) {
        let (channel, pwm) = match outputs::do_set_servo(&self.functions(), channel, pwm) {
            Ok(ok) => ok,
            Err(refused) => return refused,
        };
        if let Some((servo, cmd)) = self.physical(channel) {
            // 0 stops the pulses: the servo stays where it is.
            if pwm > 0 {
                *cmd = servo.map.angle(f64::from(pwm));
            }
        }
        (MavResult::MAV_RESULT_ACCEPTED, None)
    }

    /// The flight controller's own pulses on the rudder and mainsail outputs (found by their
    /// SERVOn_FUNCTION, as the script finds them); 0 on an output leaves it as it was.
    fn set_fc_outputs(&mut self, m: &mavlink::dialects::ardupilotmega::SERVO_OUTPUT_RAW_DATA) {
        let raw = [
            m.servo1_raw,
            m.servo2_raw,
            m.servo3_raw,
            m.servo4_raw,
            m.servo5_raw,
            m.servo6_raw,
            m.servo7_raw,
            m.servo8_raw,
        ];
        let functions = self.functions();
        for f in [function::GROUND_STEERING, function::MAINSAIL] {
            let Some(channel) = outputs::find_channel(&functions, f) else {
                continue;
            };
            let Some(&pwm) = raw.get(usize::from(channel) - 1).filter(|&&p| p > 0) else {
                continue;
            };
            if let Some((servo, cmd)) = self.physical(channel) {
                *cmd = servo.map.angle(f64::from(pwm));
            }
        }
    }

    /// MAV_CMD_USER_1, the companion's servo contract (see [`outputs::parse_request`]): the
    /// pulses go on the GroundSteering and MainSail outputs for the hold time.
    fn servo_contract(&mut self, p1: f32, p2: f32, p3: f32) -> (MavResult, Option<String>) {
        use MavResult::*;
        let Some(req) = outputs::parse_request(p1, p2, p3) else {
            return (MAV_RESULT_DENIED, None);
        };
        let functions = self.functions();
        let mut targets = Vec::new();
        let mut released = Vec::new();
        for (pulse, f) in [
            (req.rudder, function::GROUND_STEERING),
            (req.sail, function::MAINSAIL),
        ] {
            let Some(pwm) = pulse else {
                // 0: that output is the flight controller's again, at once.
                released.extend(outputs::find_channel(&functions, f));
                continue;
            };
            let Some(channel) = outputs::find_channel(&functions, f) else {
                return (MAV_RESULT_FAILED, Some(outputs::missing_function_text(f)));
            };
            targets.push((channel, pwm));
        }
        if !self.companion_may_steer() {
            return (MAV_RESULT_TEMPORARILY_REJECTED, None);
        }
        for channel in released {
            if self.holds.release(channel) {
                self.hand_back(channel);
            }
        }
        let until = self.t_us + req.hold_us;
        let applied = !targets.is_empty();
        for (channel, pwm) in targets {
            self.holds.set(channel, pwm, until);
        }
        // As the script: said when the companion takes the outputs, not at every command.
        let text = (applied && !self.companion_steering).then(|| {
            self.companion_steering = true;
            outputs::STEERING_TEXT.to_string()
        });
        (MAV_RESULT_ACCEPTED, text)
    }

    /// MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN as `GCS_MAVLINK::handle_preflight_reboot`: refused
    /// while armed (the emulator always is) unless param6 carries ArduPilot's force value
    /// ([`commands::FORCE_REBOOT_MAGIC`]);
    /// param1 other than 1 or 3 is unsupported. A reboot restarts the flight controller only:
    /// time_boot_ms from 0, streams at their defaults, companion holds dropped and the
    /// rudder and sail handed back; the boat sails on, parameters are kept.
    fn reboot(&mut self, p1: f32, forced: bool) -> MavResult {
        if !forced {
            return MavResult::MAV_RESULT_FAILED;
        }
        if p1 != 1.0 && p1 != 3.0 {
            return MavResult::MAV_RESULT_UNSUPPORTED;
        }
        self.boot_us = self.t_us;
        self.streams = Streams::booted_at(self.boot_us);
        self.holds.clear();
        let functions = self.functions();
        for f in [function::GROUND_STEERING, function::MAINSAIL] {
            if let Some(channel) = outputs::find_channel(&functions, f) {
                self.hand_back(channel);
            }
        }
        MavResult::MAV_RESULT_ACCEPTED
    }
}

/// A refusal's result with its STATUSTEXT, and no reply.
fn with_text(
    (result, text): (MavResult, Option<String>),
) -> (MavResult, Vec<Outgoing>, Option<String>) {
    (result, Vec::new(), text)
}

#[cfg(test)]
mod tests;
