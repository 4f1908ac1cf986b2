//! What the flight controller tells ground stations, built from the boat's estimated state and the
//! autopilot: the MAVLink edge of the GCS link, where radians become degrees and degE7. The
//! flight controller is the vehicle here: component 1, MAV_TYPE_SURFACE_BOAT, ArduPilot's conventions.

use mavlink::dialects::ardupilotmega::{
    GpsFixType, MavAutopilot, MavMessage, MavModeFlag, MavProtocolCapability, MavState,
    MavSysStatusSensor, MavType, ATTITUDE_DATA, AUTOPILOT_VERSION_DATA, GLOBAL_POSITION_INT_DATA,
    GPS_RAW_INT_DATA, HEARTBEAT_DATA, HOME_POSITION_DATA, LOCAL_POSITION_NED_DATA,
    NAMED_VALUE_FLOAT_DATA, NAV_CONTROLLER_OUTPUT_DATA, SERVO_OUTPUT_RAW_DATA, SYSTEM_TIME_DATA,
    SYS_STATUS_DATA, VFR_HUD_DATA, WIND_DATA,
};

use mavlink::MessageData;

use crate::guidance::geo::{to_deg_e7, GeoOrigin};
use crate::model::{apparent_wind, wrap_2pi, wrap_pi, Input, State, TrueWind};

use crate::autopilot::{Autopilot, NavStatus};
use crate::vehicle_link::view::{VehicleView, WindSource};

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
    /// The vehicle's GPS receiver status, from its GPS_RAW_INT.
    pub gps: Option<crate::vehicle_link::view::GpsReceiver>,
    /// Sail and rudder last commanded.
    pub input: Option<Input>,
    /// What the navigator steers for.
    pub nav: Option<NavStatus>,
    /// Inbound messages discarded as invalid so far.
    pub rejected: u64,
    /// Unix time now, us, when the vehicle has said (its SYSTEM_TIME).
    pub unix_us: Option<u64>,
    /// The wind's speed is measured (a wind speed sensor), not derived from the apparent
    /// wind: WIND then says it, as ArduPilot's `AP_WindVane::send_wind` does.
    pub wind_speed_measured: bool,
    /// The pulses on the rudder and mainsail outputs, us, when this vehicle commands them
    /// (the emulated flight controller): SERVO_OUTPUT_RAW says these, as SRV_Channels does.
    pub outputs_pwm: Option<(u16, u16)>,
}

impl Snapshot {
    /// Takes what the vehicle view knows at vehicle time `now_ms` (the position in radians,
    /// the vehicle's Unix time carried forward to now).
    pub fn fold_view(&mut self, view: &VehicleView, now_ms: u64) {
        self.time_ms = now_ms;
        self.state = view.state();
        self.lat_lon = view
            .lat_lon()
            .map(|(a, b)| (a.to_radians(), b.to_radians()));
        self.wind = view.wind();
        self.wind_speed_measured = view
            .wind_with_source()
            .is_some_and(|w| w.1 == WindSource::Sensor);
        self.gps = view.gps().map(|g| g.value);
        self.rejected = view.rejected();
        self.unix_us = view
            .system_time_unix_us()
            .map(|t| t.value + now_ms.saturating_sub(t.time_ms) * 1000);
    }
}

/// HEARTBEAT as an ArduPilot Rover boat: custom mode = Rover's mode number.
pub fn heartbeat(ap: &Autopilot) -> MavMessage {
    let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if ap.armed() {
        base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    if ap.mode() != crate::autopilot::Mode::Manual {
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
        SYS_STATUS_DATA::ID => vec![sys_status(snap, ap)],
        GPS_RAW_INT_DATA::ID => vec![gps_raw_int(snap)],
        ATTITUDE_DATA::ID => s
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
        GLOBAL_POSITION_INT_DATA::ID => match (s, snap.lat_lon) {
            (Some(s), Some((lat, lon))) => {
                let (vn, ve) = s.ground_velocity();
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
        SYSTEM_TIME_DATA::ID => snap
            .unix_us
            .map(|us| {
                MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
                    time_unix_usec: us,
                    time_boot_ms: ms,
                })
            })
            .into_iter()
            .collect(),
        LOCAL_POSITION_NED_DATA::ID => match (s, snap.lat_lon, ap.home()) {
            (Some(s), Some((lat, lon)), Some(home)) => {
                // North-east-down from home, as ArduPilot's EKF origin is set at home.
                let (north, east) = home.to_local(lat, lon);
                let (vn, ve) = s.ground_velocity();
                vec![MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    time_boot_ms: ms,
                    x: north as f32,
                    y: east as f32,
                    z: 0.0,
                    vx: vn as f32,
                    vy: ve as f32,
                    vz: 0.0,
                })]
            }
            _ => vec![],
        },
        SERVO_OUTPUT_RAW_DATA::ID => snap
            .outputs_pwm
            .or_else(|| {
                // Without the pulses themselves, those the default servo mapping gives for the
                // last command (SERVO1 rudder, SERVO4 mainsail).
                snap.input.map(|u| {
                    let rudder = (1500.0 + u.rudder.to_degrees() / 35.0 * 500.0).round() as u16;
                    let sail = (1000.0 + u.sail.to_degrees() / 90.0 * 1000.0).round() as u16;
                    (rudder, sail)
                })
            })
            .map(|(rudder, sail)| {
                MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
                    time_usec: (snap.time_ms * 1000) as u32,
                    servo1_raw: rudder,
                    servo4_raw: sail,
                    ..Default::default()
                })
            })
            .into_iter()
            .collect(),
        NAV_CONTROLLER_OUTPUT_DATA::ID => snap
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
        VFR_HUD_DATA::ID => s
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
        WIND_DATA::ID => {
            // As `AP_WindVane::send_wind`: the true wind (its speed only with a speed sensor),
            // then the apparent wind as NAMED_VALUE_FLOATs, with every WIND.
            let mut v = Vec::new();
            if let Some(w) = snap.wind {
                v.push(MavMessage::WIND(WIND_DATA {
                    direction: wrap_2pi(w.from).to_degrees() as f32,
                    speed: if snap.wind_speed_measured {
                        w.speed as f32
                    } else {
                        0.0
                    },
                    speed_z: 0.0,
                }));
                if let Some(s) = s {
                    let aw = apparent_wind(&s, &w);
                    v.push(named_float(ms, "AppWndSpd", aw.speed as f32));
                    v.push(named_float(ms, "AppWndDir", aw.angle.to_degrees() as f32));
                }
            }
            v
        }
        _ => vec![],
    }
}

/// GPS_RAW_INT as ArduPilot streams it in its EXTENDED_STATUS group: the fix quality the
/// vehicle's receiver reports (its GPS_RAW_INT); position and velocity from the boat's
/// estimate. Before any GPS_RAW_INT has come, a position means a 3D fix, with satellites and
/// dilutions unknown (255, 65535, as the spec writes unknown), and no position means a GPS
/// without a fix (ArduPilot sends 0, 0 then).
fn gps_raw_int(snap: &Snapshot) -> MavMessage {
    let rx = snap.gps;
    let fix_type = match (rx, snap.lat_lon) {
        (Some(rx), _) => gps_fix_type(rx.fix_type),
        (None, Some(_)) => GpsFixType::GPS_FIX_TYPE_3D_FIX,
        (None, None) => GpsFixType::GPS_FIX_TYPE_NO_FIX,
    };
    let (lat, lon) = snap
        .lat_lon
        .map(|(lat, lon)| (to_deg_e7(lat), to_deg_e7(lon)))
        .unwrap_or((0, 0));
    let (vel, cog) = match snap.state {
        Some(s) => {
            let (vn, ve) = s.ground_velocity();
            (
                (vn.hypot(ve) * 100.0).round().min(65534.0) as u16,
                centideg(ve.atan2(vn)),
            )
        }
        // UINT16_MAX: unknown.
        None => (u16::MAX, u16::MAX),
    };
    MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
        time_usec: snap.time_ms * 1000,
        lat,
        lon,
        // On the water: 0 m above mean sea level.
        alt: 0,
        eph: rx.map_or(u16::MAX, |r| r.eph),
        epv: rx.map_or(u16::MAX, |r| r.epv),
        vel,
        cog,
        fix_type,
        satellites_visible: rx.map_or(u8::MAX, |r| r.satellites),
        ..Default::default()
    })
}

/// The GPS_FIX_TYPE of a raw value (out of range: no fix, not a guess at a better one).
fn gps_fix_type(v: u8) -> GpsFixType {
    use GpsFixType::*;
    match v {
        0 => GPS_FIX_TYPE_NO_GPS,
        2 => GPS_FIX_TYPE_2D_FIX,
        3 => GPS_FIX_TYPE_3D_FIX,
        4 => GPS_FIX_TYPE_DGPS,
        5 => GPS_FIX_TYPE_RTK_FLOAT,
        6 => GPS_FIX_TYPE_RTK_FIXED,
        7 => GPS_FIX_TYPE_STATIC,
        8 => GPS_FIX_TYPE_PPP,
        _ => GPS_FIX_TYPE_NO_FIX,
    }
}

/// SYS_STATUS with the sensor bits of what this boat has, as ArduPilot Rover sets them; the
/// ones MAVSDK reads: `health_all_ok` needs 3D gyro, accel and mag healthy when present, GPS
/// present and healthy (global and local position), and a HOME_POSITION; `is_armable` is the
/// health of PREARM_CHECK. What each bit means here:
///
/// - 3D_GYRO, 3D_ACCEL, 3D_MAG: the vehicle's IMU and compass, whose attitude and heading the
///   companion receives (ATTITUDE); healthy while an attitude is at hand.
/// - GPS: the vehicle's receiver; healthy with a position and (once reported) a 3D fix.
/// - AHRS: the attitude and heading estimate; healthy with the attitude.
/// - MOTOR_OUTPUTS: the rudder and sail servos the companion drives; healthy with the state
///   the controller needs to drive them.
/// - PREARM_CHECK: present and enabled always, as ArduPilot; healthy when arming would be
///   accepted (the autopilot needs a position fix for home).
///
/// Not set, because the boat has none: RC_RECEIVER (no radio control input is modelled) and
/// BATTERY (no battery model: voltage and remaining stay "unknown").
fn sys_status(snap: &Snapshot, ap: &Autopilot) -> MavMessage {
    use MavSysStatusSensor as S;
    let imu = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | S::MAV_SYS_STATUS_SENSOR_3D_MAG
        | S::MAV_SYS_STATUS_AHRS
        | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
    let present = imu | S::MAV_SYS_STATUS_SENSOR_GPS | S::MAV_SYS_STATUS_PREARM_CHECK;
    let mut healthy = S::empty();
    if snap.state.is_some() {
        healthy |= imu;
    }
    let fix_ok = snap.gps.is_none_or(|g| g.fix_type >= 3);
    if snap.lat_lon.is_some() && fix_ok {
        healthy |= S::MAV_SYS_STATUS_SENSOR_GPS;
    }
    if ap.home().is_some() {
        healthy |= S::MAV_SYS_STATUS_PREARM_CHECK;
    }
    MavMessage::SYS_STATUS(SYS_STATUS_DATA {
        onboard_control_sensors_present: present,
        onboard_control_sensors_enabled: present,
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
