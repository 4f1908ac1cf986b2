//! The emulator's telemetry messages built from the model's truth and the sensors: this is
//! the MAVLink edge where radians become degrees, centidegrees and degE7, and metres become
//! millimetres. Conventions are ArduPilot Rover's: ATTITUDE yaw in (-pi, pi], WIND direction
//! where the true wind comes from (0..360 deg), AppWndDir relative to the bow, positive from
//! starboard, in (-180, 180] deg.

use mavlink::dialects::ardupilotmega::{
    GpsFixType, MavAutopilot, MavMessage, MavModeFlag, MavProtocolCapability, MavState,
    MavSysStatusSensor, MavType, ATTITUDE_DATA, AUTOPILOT_VERSION_DATA, GLOBAL_POSITION_INT_DATA,
    GPS_RAW_INT_DATA, HEARTBEAT_DATA, HOME_POSITION_DATA, LOCAL_POSITION_NED_DATA,
    SERVO_OUTPUT_RAW_DATA, SYSTEM_TIME_DATA, SYS_STATUS_DATA, WIND_DATA,
};

use crate::model::{apparent_wind, wrap_2pi, wrap_pi, State, TrueWind};

use crate::protocol::named_value::{float_name, named_float};

use super::sensors::{to_deg_e7, GeoOrigin, Sensors};
use super::streams::Stream;

/// What the model says at one instant, for the messages to report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// Simulated time since boot, us.
    pub t_us: u64,
    /// Boat state.
    pub state: State,
    /// True wind at the boat.
    pub wind: TrueWind,
    /// The outputs SERVO1..SERVO16, us (the rudder's and the sail's where the boat file's
    /// `[servos]` puts them, 0 elsewhere).
    pub outputs: [u16; 16],
    /// Unix time at boot, us (SYSTEM_TIME).
    pub epoch_unix_us: u64,
}

impl Truth {
    /// The outputs of the stock wiring: `rudder` on SERVO1, `sail` on SERVO4, 0 elsewhere.
    pub fn stock_outputs(rudder: u16, sail: u16) -> [u16; 16] {
        let mut out = [0; 16];
        out[usize::from(crate::model::servos::DEFAULT_RUDDER_OUTPUT) - 1] = rudder;
        out[usize::from(crate::model::servos::DEFAULT_SAIL_OUTPUT) - 1] = sail;
        out
    }

    fn time_boot_ms(&self) -> u32 {
        // Wraps after 49 days of simulated time, as the MAVLink field does.
        (self.t_us / 1000) as u32
    }

    /// Velocity over ground (north, east), m/s, from the model's kinematics.
    pub fn ground_velocity(&self) -> (f64, f64) {
        self.state.ground_velocity()
    }
}

/// HEARTBEAT of an ArduPilot Rover on a boat, MANUAL mode (custom mode 0), armed.
pub fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_SURFACE_BOAT,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// Centidegrees 0..35999 of a compass angle.
fn centideg(rad: f64) -> u16 {
    ((wrap_2pi(rad).to_degrees() * 100.0).round() as u16) % 36000
}

/// A speed in cm/s, saturated to the i16 range.
fn cm_s(v: f64) -> i16 {
    (v * 100.0).round().clamp(i16::MIN as f64, i16::MAX as f64) as i16
}

/// The messages of `stream` at `truth`, with sensor noise drawn from `sensors`.
pub fn messages(
    stream: Stream,
    truth: &Truth,
    origin: &GeoOrigin,
    sensors: &mut Sensors,
) -> Vec<MavMessage> {
    let ms = truth.time_boot_ms();
    let s = &truth.state;
    let noise = sensors.noise;
    let one = match stream {
        Stream::Heartbeat => heartbeat(),
        Stream::SysStatus => sys_status(),
        Stream::SystemTime => MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
            time_unix_usec: truth.epoch_unix_us + truth.t_us,
            time_boot_ms: ms,
        }),
        Stream::Attitude => {
            let roll = s.heel + sensors.gaussian(noise.attitude);
            let pitch = sensors.gaussian(noise.attitude);
            let yaw = wrap_pi(s.heading + sensors.gaussian(noise.heading));
            MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: ms,
                roll: roll as f32,
                pitch: pitch as f32,
                yaw: yaw as f32,
                rollspeed: s.roll_rate as f32,
                pitchspeed: 0.0,
                yawspeed: s.yaw_rate as f32,
            })
        }
        Stream::GlobalPositionInt => {
            let (lat, lon) = noisy_position(truth, origin, sensors);
            let (vn, ve) = truth.ground_velocity();
            let hdg = s.heading + sensors.gaussian(noise.heading);
            MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                time_boot_ms: ms,
                lat: to_deg_e7(lat),
                lon: to_deg_e7(lon),
                alt: 0,
                relative_alt: 0,
                vx: cm_s(vn),
                vy: cm_s(ve),
                vz: 0,
                hdg: centideg(hdg),
            })
        }
        Stream::LocalPositionNed => {
            let (vn, ve) = truth.ground_velocity();
            MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: ms,
                x: (s.north + sensors.gaussian(noise.position)) as f32,
                y: (s.east + sensors.gaussian(noise.position)) as f32,
                z: 0.0,
                vx: vn as f32,
                vy: ve as f32,
                vz: 0.0,
            })
        }
        Stream::GpsRawInt => {
            let (lat, lon) = noisy_position(truth, origin, sensors);
            let (vn, ve) = truth.ground_velocity();
            MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                time_usec: truth.t_us,
                lat: to_deg_e7(lat),
                lon: to_deg_e7(lon),
                alt: 0,
                eph: 100,
                epv: 150,
                vel: (vn.hypot(ve) * 100.0).round().min(65534.0) as u16,
                cog: centideg(ve.atan2(vn)),
                fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
                satellites_visible: 12,
                h_acc: (noise.position.max(0.01) * 1000.0).round() as u32,
                ..Default::default()
            })
        }
        Stream::ServoOutputRaw => MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
            // The field is 32 bits of microseconds; it wraps after 71 minutes by definition.
            time_usec: truth.t_us as u32,
            servo1_raw: truth.outputs[0],
            servo2_raw: truth.outputs[1],
            servo3_raw: truth.outputs[2],
            servo4_raw: truth.outputs[3],
            servo5_raw: truth.outputs[4],
            servo6_raw: truth.outputs[5],
            servo7_raw: truth.outputs[6],
            servo8_raw: truth.outputs[7],
            servo9_raw: truth.outputs[8],
            servo10_raw: truth.outputs[9],
            servo11_raw: truth.outputs[10],
            servo12_raw: truth.outputs[11],
            servo13_raw: truth.outputs[12],
            servo14_raw: truth.outputs[13],
            servo15_raw: truth.outputs[14],
            servo16_raw: truth.outputs[15],
            port: 0,
        }),
        Stream::Wind => {
            let speed = (truth.wind.speed + sensors.gaussian(noise.wind_speed)).max(0.0);
            let from = truth.wind.from + sensors.gaussian(noise.wind_direction);
            MavMessage::WIND(WIND_DATA {
                direction: wrap_2pi(from).to_degrees() as f32,
                speed: speed as f32,
                speed_z: 0.0,
            })
        }
        Stream::AppWind => {
            let aw = sensors.apparent_wind(apparent_wind(s, &truth.wind));
            return vec![
                named_float(ms, "AppWndSpd", aw.speed as f32),
                named_float(ms, "AppWndDir", aw.angle.to_degrees() as f32),
            ];
        }
    };
    vec![one]
}

/// What `AP_WindVane::send_wind` sends: WIND, then NAMED_VALUE_FLOAT AppWndSpd and AppWndDir.
/// With a wind speed sensor WIND is the true wind; without one ArduPilot cannot compute the
/// true wind, so WIND says speed 0 and, as direction, where the apparent wind comes from
/// (vane angle plus heading), and AppWndSpd is 0.
pub fn wind_messages(
    truth: &Truth,
    origin: &GeoOrigin,
    sensors: &mut Sensors,
    speed_sensor: bool,
) -> Vec<MavMessage> {
    let mut out = messages(Stream::Wind, truth, origin, sensors);
    out.extend(messages(Stream::AppWind, truth, origin, sensors));
    if !speed_sensor {
        let ms = truth.time_boot_ms();
        let mut app_dir = 0.0;
        for m in &mut out {
            if let MavMessage::NAMED_VALUE_FLOAT(n) = m {
                if float_name(&n.name) == "AppWndDir" {
                    app_dir = n.value;
                } else {
                    *m = named_float(ms, "AppWndSpd", 0.0);
                }
            }
        }
        let from = truth.state.heading + f64::from(app_dir).to_radians();
        out[0] = MavMessage::WIND(WIND_DATA {
            direction: wrap_2pi(from).to_degrees() as f32,
            speed: 0.0,
            speed_z: 0.0,
        });
    }
    out
}

fn noisy_position(truth: &Truth, origin: &GeoOrigin, sensors: &mut Sensors) -> (f64, f64) {
    let std = sensors.noise.position;
    let north = truth.state.north + sensors.gaussian(std);
    let east = truth.state.east + sensors.gaussian(std);
    origin.to_global(north, east)
}

fn sys_status() -> MavMessage {
    let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
    MavMessage::SYS_STATUS(SYS_STATUS_DATA {
        onboard_control_sensors_present: sensors,
        onboard_control_sensors_enabled: sensors,
        onboard_control_sensors_health: sensors,
        load: 100,
        voltage_battery: 12_600,
        current_battery: -1,
        battery_remaining: -1,
        ..Default::default()
    })
}

/// HOME_POSITION: the local origin, on the water (altitude 0).
pub fn home_position(origin: &GeoOrigin, t_us: u64) -> MavMessage {
    MavMessage::HOME_POSITION(HOME_POSITION_DATA {
        latitude: to_deg_e7(origin.lat),
        longitude: to_deg_e7(origin.lon),
        altitude: 0,
        q: [1.0, 0.0, 0.0, 0.0],
        time_usec: t_us,
        ..Default::default()
    })
}

/// AUTOPILOT_VERSION: MAVLink 2, COMMAND_INT and C-cast parameters (no missions here).
pub fn autopilot_version() -> MavMessage {
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
        ..Default::default()
    })
}

/// A STATUSTEXT warning, cut to the 50 bytes the message holds.
pub fn status_text(text: &str) -> MavMessage {
    severity_text(
        mavlink::dialects::ardupilotmega::MavSeverity::MAV_SEVERITY_WARNING,
        text,
    )
}

/// A STATUSTEXT at MAV_SEVERITY_INFO, the severity of ArduPilot's command refusals.
pub fn info_text(text: &str) -> MavMessage {
    severity_text(
        mavlink::dialects::ardupilotmega::MavSeverity::MAV_SEVERITY_INFO,
        text,
    )
}

fn severity_text(
    severity: mavlink::dialects::ardupilotmega::MavSeverity,
    text: &str,
) -> MavMessage {
    let mut end = text.len().min(50);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    MavMessage::STATUSTEXT(mavlink::dialects::ardupilotmega::STATUSTEXT_DATA {
        severity,
        text: text[..end].into(),
        id: 0,
        chunk_seq: 0,
    })
}
