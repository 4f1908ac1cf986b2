//! What the companion tells ground stations, built from the boat's estimated state and the
//! autopilot: the MAVLink edge of the GCS link, where radians become degrees and degE7. The
//! companion is the vehicle here: component 1, MAV_TYPE_SURFACE_BOAT, ArduPilot's conventions.

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavMessage, MavModeFlag, MavProtocolCapability, MavState, MavSysStatusSensor,
    MavType, ATTITUDE_DATA, AUTOPILOT_VERSION_DATA, GLOBAL_POSITION_INT_DATA, HEARTBEAT_DATA,
    HOME_POSITION_DATA, NAMED_VALUE_FLOAT_DATA, NAV_CONTROLLER_OUTPUT_DATA, SERVO_OUTPUT_RAW_DATA,
    SYS_STATUS_DATA, VFR_HUD_DATA, WIND_DATA,
};

use crate::guidance::geo::{to_deg_e7, GeoOrigin};
use crate::model::{apparent_wind, wrap_2pi, wrap_pi, Input, State, TrueWind};

use super::autopilot::{Autopilot, NavStatus};

/// What the control loop knows at one instant, for the messages to report.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Snapshot {
    /// Vehicle time, ms since its boot.
    pub time_ms: u64,
    /// Estimated state, once attitude and position have arrived.
    pub state: Option<State>,
    /// Boat position, rad.
    pub lat_lon: Option<(f64, f64)>,
    /// True wind.
    pub wind: Option<TrueWind>,
    /// Sail and rudder last commanded.
    pub input: Option<Input>,
    /// What the navigator steers for.
    pub nav: Option<NavStatus>,
    /// Duration of the last controller step, us (wall time, measured at the edge).
    pub solve_us: Option<f64>,
    /// Inbound messages discarded as invalid so far.
    pub rejected: u64,
}

/// HEARTBEAT as an ArduPilot Rover boat: custom mode = Rover's mode number.
pub fn heartbeat(ap: &Autopilot) -> MavMessage {
    let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if ap.armed() {
        base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    if ap.mode() != super::autopilot::Mode::Manual {
        base |= MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: ap.mode().number(),
        mavtype: MavType::MAV_TYPE_SURFACE_BOAT,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: base,
        system_status: if ap.armed() {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        },
        mavlink_version: 3,
    })
}

fn centideg(rad: f64) -> u16 {
    (wrap_2pi(rad).to_degrees() * 100.0).round().min(35999.0) as u16
}

/// A NAMED_VALUE_FLOAT (names are at most 10 characters).
pub fn named_float(time_boot_ms: u32, name: &str, value: f32) -> MavMessage {
    MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
        time_boot_ms,
        name: name.into(),
        value,
    })
}

/// The messages of stream `id` at this snapshot (empty when there is nothing to say yet).
pub fn stream(id: u32, snap: &Snapshot, ap: &Autopilot) -> Vec<MavMessage> {
    let ms = snap.time_ms as u32;
    let s = snap.state;
    match id {
        1 => vec![sys_status(snap)],
        30 => s
            .map(|s| {
                MavMessage::ATTITUDE(ATTITUDE_DATA {
                    time_boot_ms: ms,
                    roll: s.heel as f32,
                    pitch: 0.0,
                    yaw: wrap_pi(s.heading) as f32,
                    rollspeed: s.roll_rate as f32,
                    pitchspeed: 0.0,
                    yawspeed: s.yaw_rate as f32,
                })
            })
            .into_iter()
            .collect(),
        33 => match (s, snap.lat_lon) {
            (Some(s), Some((lat, lon))) => {
                let (sin, cos) = s.heading.sin_cos();
                let sway = s.sway * s.heel.cos();
                let (vn, ve) = (s.surge * cos - sway * sin, s.surge * sin + sway * cos);
                vec![MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: ms,
                    lat: to_deg_e7(lat),
                    lon: to_deg_e7(lon),
                    alt: 0,
                    relative_alt: 0,
                    vx: (vn * 100.0).round() as i16,
                    vy: (ve * 100.0).round() as i16,
                    vz: 0,
                    hdg: centideg(s.heading),
                })]
            }
            _ => vec![],
        },
        36 => snap
            .input
            .map(|u| {
                // The PWM the default servo mapping gives (SERVO1 rudder, SERVO4 mainsail).
                let rudder = (1500.0 + u.rudder.to_degrees() / 35.0 * 500.0).round() as u16;
                let sail = (1000.0 + u.sail.to_degrees() / 90.0 * 1000.0).round() as u16;
                MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
                    time_usec: (snap.time_ms * 1000) as u32,
                    servo1_raw: rudder,
                    servo4_raw: sail,
                    ..Default::default()
                })
            })
            .into_iter()
            .collect(),
        62 => snap
            .nav
            .map(|n| {
                MavMessage::NAV_CONTROLLER_OUTPUT(NAV_CONTROLLER_OUTPUT_DATA {
                    nav_roll: 0.0,
                    nav_pitch: 0.0,
                    nav_bearing: wrap_pi(n.heading_ref).to_degrees().round() as i16,
                    target_bearing: wrap_pi(n.target_bearing).to_degrees().round() as i16,
                    wp_dist: n.distance.round().clamp(0.0, 65535.0) as u16,
                    alt_error: 0.0,
                    aspd_error: 0.0,
                    xtrack_error: n.cross_track as f32,
                })
            })
            .into_iter()
            .collect(),
        74 => s
            .map(|s| {
                let speed = s.surge.hypot(s.sway) as f32;
                MavMessage::VFR_HUD(VFR_HUD_DATA {
                    airspeed: snap
                        .wind
                        .map(|w| apparent_wind(&s, &w).speed as f32)
                        .unwrap_or(0.0),
                    groundspeed: speed,
                    heading: wrap_2pi(s.heading).to_degrees().round() as i16,
                    throttle: 0,
                    alt: 0.0,
                    climb: 0.0,
                })
            })
            .into_iter()
            .collect(),
        168 => snap
            .wind
            .map(|w| {
                MavMessage::WIND(WIND_DATA {
                    direction: wrap_2pi(w.from).to_degrees() as f32,
                    speed: w.speed as f32,
                    speed_z: 0.0,
                })
            })
            .into_iter()
            .collect(),
        251 => {
            let mut v = Vec::new();
            if let (Some(s), Some(w)) = (s, snap.wind) {
                let aw = apparent_wind(&s, &w);
                v.push(named_float(ms, "AppWndSpd", aw.speed as f32));
                v.push(named_float(ms, "AppWndDir", aw.angle.to_degrees() as f32));
            }
            if let Some(us) = snap.solve_us {
                v.push(named_float(ms, "MpcSolveUs", us as f32));
            }
            v.push(named_float(ms, "MpcFallbck", ap.fallbacks() as f32));
            v
        }
        _ => vec![],
    }
}

fn sys_status(snap: &Snapshot) -> MavMessage {
    let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
    let healthy = if snap.state.is_some() {
        sensors
    } else {
        MavSysStatusSensor::empty()
    };
    MavMessage::SYS_STATUS(SYS_STATUS_DATA {
        onboard_control_sensors_present: sensors,
        onboard_control_sensors_enabled: sensors,
        onboard_control_sensors_health: healthy,
        load: 10,
        voltage_battery: u16::MAX,
        current_battery: -1,
        battery_remaining: -1,
        errors_count1: snap.rejected.min(u64::from(u16::MAX)) as u16,
        ..Default::default()
    })
}

/// HOME_POSITION at `home`.
pub fn home_position(home: &GeoOrigin, time_ms: u64) -> MavMessage {
    MavMessage::HOME_POSITION(HOME_POSITION_DATA {
        latitude: to_deg_e7(home.lat),
        longitude: to_deg_e7(home.lon),
        altitude: 0,
        q: [1.0, 0.0, 0.0, 0.0],
        time_usec: time_ms * 1000,
        ..Default::default()
    })
}

/// AUTOPILOT_VERSION.flight_sw_version: sailmpc's own version (Cargo.toml's), packed as
/// ArduPilot packs its own (major, minor, patch, FIRMWARE_VERSION_TYPE, from the top byte),
/// with the type FIRMWARE_VERSION_TYPE_DEV (0). Why DEV: QGroundControl decodes these four
/// bytes as an ArduPilot version. Only for FIRMWARE_VERSION_TYPE_OFFICIAL does it compare the
/// number with ArduPilot Rover's latest stable release and pop up "Vehicle is not running
/// latest stable firmware! Running 0.1.0, latest stable is 4.x" (FirmwarePlugin::
/// _versionFileDownloadFinished); for DEV it shows the number with "dev" and says nothing.
/// sailmpc's numbers are not ArduPilot's, so it is not an official ArduPilot release, and
/// DEV says so. The number also picks QGC's ArduPilot Rover parameter metadata (one file per
/// Rover 4.0 .. 4.6; below 4.0 the oldest it has): sailmpc serves its own parameters, which no
/// Rover release's file describes, so only a false Rover version would pick a "better" one.
const FLIGHT_SW_VERSION: u32 = {
    // Cargo's version parts, parsed at compile time (each below 256, or the build fails).
    const fn part(s: &str) -> u8 {
        let b = s.as_bytes();
        let mut i = 0;
        let mut n: u32 = 0;
        while i < b.len() {
            n = n * 10 + (b[i] - b'0') as u32;
            i += 1;
        }
        assert!(n < 256, "version part above 255");
        n as u8
    }
    const FIRMWARE_VERSION_TYPE_DEV: u8 = 0;
    u32::from_be_bytes([
        part(env!("CARGO_PKG_VERSION_MAJOR")),
        part(env!("CARGO_PKG_VERSION_MINOR")),
        part(env!("CARGO_PKG_VERSION_PATCH")),
        FIRMWARE_VERSION_TYPE_DEV,
    ])
};

/// AUTOPILOT_VERSION: MAVLink 2, MISSION_INT, COMMAND_INT and C-cast parameters.
pub fn autopilot_version() -> MavMessage {
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT,
        flight_sw_version: FLIGHT_SW_VERSION,
        ..Default::default()
    })
}
