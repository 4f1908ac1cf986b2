//! What the companion knows about the boat, folded from the flight controller's telemetry:
//! [`VehicleView`] turns ATTITUDE, GLOBAL_POSITION_INT, LOCAL_POSITION_NED, WIND,
//! NAMED_VALUE_FLOAT `AppWndSpd`/`AppWndDir`, HOME_POSITION, SYSTEM_TIME, SERVO_OUTPUT_RAW and
//! the vehicle's HEARTBEAT into the model's [`State`] and [`TrueWind`].
//!
//! Pure code: no sockets, no clocks. Time is the vehicle's own (`time_boot_ms`), widened to
//! a monotonic u64 by [`VehicleClock`]; every field keeps the vehicle time of its last update
//! ([`Stamped`]) so the caller can judge staleness. Messages that carry no time of their own
//! (WIND, HEARTBEAT, HOME_POSITION) are stamped with the latest vehicle time seen.
//!
//! Conventions (those of src/physics/telemetry.rs, i.e. ArduPilot Rover's):
//! - ATTITUDE yaw in (-pi, pi] becomes the compass heading in [0, 2 pi); roll is the heel.
//! - Positions are north/east metres in a local frame. LOCAL_POSITION_NED is used when it
//!   streams (it is preferred unless it is more than [`LOCAL_STALE_MS`] older than the latest
//!   GLOBAL_POSITION_INT); otherwise latitude/longitude are projected flat-earth (as
//!   src/physics/sensors.rs does) around home: HOME_POSITION once received, else the first fix.
//!   On ArduPilot LOCAL_POSITION_NED's origin is the EKF origin, normally where the first GPS
//!   fix was; use [`VehicleView::to_local`] for waypoints in the home frame.
//! - Ground velocity (north, east) becomes body surge/sway by inverting the model's kinematics
//!   `x_dot = u cos psi - v cos phi sin psi`, `y_dot = u sin psi + v cos phi cos psi`.
//! - WIND `direction` is where the true wind comes FROM, degrees; `speed` m/s.
//! - `AppWndDir` is relative to the bow, positive from starboard, degrees; kept for logs.
//!
//! Non-finite or absurd values are discarded and counted ([`VehicleView::rejected`]); a
//! message from another system, or from a component other than the autopilot, is ignored.

use mavlink::dialects::ardupilotmega::{MavAutopilot, MavMessage, MavModeFlag, MavType};

use crate::model::{wrap_2pi, ApparentWind, State, TrueWind};
use crate::protocol::named_value::float_name;

pub use super::clock::{Stamped, VehicleClock, REBOOT_BACKSTEP_MS};

/// The autopilot's component id (MAV_COMP_ID_AUTOPILOT1): telemetry comes from it.
pub const AUTOPILOT_COMPONENT: u8 = 1;

/// LOCAL_POSITION_NED is used for position and velocity unless it is older than the latest
/// GLOBAL_POSITION_INT by more than this, ms (the vehicle stopped sending it).
pub const LOCAL_STALE_MS: u64 = 1_000;

/// Largest believable wind speed, m/s.
pub const WIND_SPEED_MAX: f64 = 100.0;

/// Largest believable local coordinate, m (farther is a broken estimate, not a boat).
const LOCAL_MAX_M: f64 = 1.0e7;

/// Largest believable speed over ground, m/s.
const SPEED_MAX: f64 = 100.0;

/// Largest believable angular rate, rad/s.
const RATE_MAX: f64 = 50.0;

/// Ground velocity (north, east), m/s, as the body's surge and sway at `heading` and heel
/// `roll`, rad: the model's kinematics `x_dot = u cos psi - v cos phi sin psi`,
/// `y_dot = u sin psi + v cos phi cos psi` inverted.
pub fn body_velocity(v_north: f64, v_east: f64, heading: f64, roll: f64) -> (f64, f64) {
    let (sin_psi, cos_psi) = heading.sin_cos();
    let surge = v_north * cos_psi + v_east * sin_psi;
    // The horizontal part of sway is v cos(phi); a boat on its beam ends gives no sway.
    let cos_phi = roll.cos().max(0.1);
    let sway = (-v_north * sin_psi + v_east * cos_psi) / cos_phi;
    (surge, sway)
}

/// ATTITUDE, as the model reads it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Attitude {
    /// Heel (roll), rad, positive starboard side down.
    pub roll: f64,
    /// Pitch, rad (logged, unused by the model).
    pub pitch: f64,
    /// Compass heading, rad, [0, 2 pi).
    pub heading: f64,
    /// Roll rate, rad/s.
    pub roll_rate: f64,
    /// Yaw rate, rad/s, positive clockwise.
    pub yaw_rate: f64,
}

/// A GLOBAL_POSITION_INT fix.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GlobalFix {
    /// Latitude, deg.
    pub lat_deg: f64,
    /// Longitude, deg.
    pub lon_deg: f64,
    /// Ground velocity north, m/s.
    pub v_north: f64,
    /// Ground velocity east, m/s.
    pub v_east: f64,
}

/// What the vehicle's GPS_RAW_INT says of its receiver (its position is not used: the boat's
/// position is GLOBAL_POSITION_INT's).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GpsReceiver {
    /// GPS_FIX_TYPE value (3 = 3D fix).
    pub fix_type: u8,
    /// Satellites visible (255: unknown).
    pub satellites: u8,
    /// Horizontal dilution of precision x100 (65535: unknown).
    pub eph: u16,
    /// Vertical dilution of precision x100 (65535: unknown).
    pub epv: u16,
}

/// A LOCAL_POSITION_NED estimate (horizontal part).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LocalFix {
    /// North of the local origin, m.
    pub north: f64,
    /// East of the local origin, m.
    pub east: f64,
    /// Ground velocity north, m/s.
    pub v_north: f64,
    /// Ground velocity east, m/s.
    pub v_east: f64,
}

/// Where the home point came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HomeSource {
    /// The first valid GLOBAL_POSITION_INT.
    FirstFix,
    /// HOME_POSITION from the vehicle.
    HomePosition,
}

/// The origin of the flat-earth local frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Home {
    /// Latitude, deg.
    pub lat_deg: f64,
    /// Longitude, deg.
    pub lon_deg: f64,
    /// Where it came from.
    pub source: HomeSource,
}

/// Where the companion's true wind comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WindSource {
    /// WIND with a speed: the flight controller has a wind speed sensor.
    Sensor,
    /// The apparent wind and the boat's velocity (a vane alone: WIND's speed is 0).
    Apparent,
}

/// The flight controller's MISSION_CURRENT: the item it is sailing to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MissionCurrent {
    /// The current item's sequence number (0 is home).
    pub seq: u16,
    /// Items in its mission, home included (0 when the firmware does not say).
    pub total: u16,
    /// MISSION_STATE (0 unknown, 1 no mission, 2 not started, 3 active, 4 paused, 5 complete).
    pub state: u8,
    /// The mission's opaque id (0 when the firmware does not say).
    pub mission_id: u32,
}

/// The vehicle's HEARTBEAT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleHeartbeat {
    /// System id the heartbeat came from.
    pub system_id: u8,
    /// MAV_TYPE (MAV_TYPE_SURFACE_BOAT for a Rover boat).
    pub mavtype: MavType,
    /// MAV_AUTOPILOT.
    pub autopilot: MavAutopilot,
    /// Whether MAV_MODE_FLAG_SAFETY_ARMED is set.
    pub armed: bool,
    /// The flight mode number (Rover: MANUAL 0, HOLD 4, AUTO 10, GUIDED 15, ...).
    pub custom_mode: u32,
}

/// Everything the companion knows about the vehicle, from its telemetry.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleView {
    vehicle_sysid: u8,
    clock: VehicleClock,
    attitude: Option<Stamped<Attitude>>,
    global: Option<Stamped<GlobalFix>>,
    local: Option<Stamped<LocalFix>>,
    gps: Option<Stamped<GpsReceiver>>,
    home: Option<Home>,
    wind: Option<Stamped<TrueWind>>,
    app_wind_speed: Option<Stamped<f64>>,
    app_wind_angle: Option<Stamped<f64>>,
    system_time_unix_us: Option<Stamped<u64>>,
    heartbeat: Option<Stamped<VehicleHeartbeat>>,
    servo_pwm: Option<Stamped<[u16; 16]>>,
    mission_current: Option<Stamped<MissionCurrent>>,
    rejected: u64,
    last_rejection: Option<&'static str>,
}

impl Default for VehicleView {
    fn default() -> Self {
        Self::new(0)
    }
}

impl VehicleView {
    /// A view of system `vehicle_sysid` (0: whichever system sends), knowing nothing yet.
    pub fn new(vehicle_sysid: u8) -> Self {
        VehicleView {
            vehicle_sysid,
            clock: VehicleClock::new(),
            attitude: None,
            global: None,
            local: None,
            gps: None,
            home: None,
            wind: None,
            app_wind_speed: None,
            app_wind_angle: None,
            system_time_unix_us: None,
            heartbeat: None,
            servo_pwm: None,
            mission_current: None,
            rejected: 0,
            last_rejection: None,
        }
    }

    /// Whether a message from `from` = (system, component) is the vehicle's telemetry.
    pub fn is_from_vehicle(&self, from: (u8, u8)) -> bool {
        (self.vehicle_sysid == 0 || from.0 == self.vehicle_sysid) && from.1 == AUTOPILOT_COMPONENT
    }

    /// Folds one message from `from` = (system, component); true when it changed the view.
    pub fn fold(&mut self, from: (u8, u8), msg: &MavMessage) -> bool {
        if !self.is_from_vehicle(from) {
            return false;
        }
        match msg {
            MavMessage::ATTITUDE(a) => {
                let v = [a.roll, a.pitch, a.yaw, a.rollspeed, a.yawspeed].map(f64::from);
                let angles_ok = v[..3].iter().all(|x| x.is_finite() && x.abs() <= 7.0);
                let rates_ok = v[3..].iter().all(|x| x.is_finite() && x.abs() <= RATE_MAX);
                if !(angles_ok && rates_ok) {
                    return self.reject("ATTITUDE not finite or out of range");
                }
                let t = self.clock.observe(a.time_boot_ms);
                let value = Attitude {
                    roll: v[0],
                    pitch: v[1],
                    heading: wrap_2pi(v[2]),
                    roll_rate: v[3],
                    yaw_rate: v[4],
                };
                put(&mut self.attitude, value, t)
            }
            MavMessage::GLOBAL_POSITION_INT(g) => {
                let lat_deg = f64::from(g.lat) * 1e-7;
                let lon_deg = f64::from(g.lon) * 1e-7;
                if lat_deg.abs() > 90.0 || lon_deg.abs() > 180.0 {
                    return self.reject("GLOBAL_POSITION_INT latitude/longitude out of range");
                }
                if g.lat == 0 && g.lon == 0 {
                    // ArduPilot sends 0, 0 until it has a position.
                    return self.reject("GLOBAL_POSITION_INT without a fix (0, 0)");
                }
                let t = self.clock.observe(g.time_boot_ms);
                if self.home.is_none() {
                    self.home = Some(Home {
                        lat_deg,
                        lon_deg,
                        source: HomeSource::FirstFix,
                    });
                }
                let value = GlobalFix {
                    lat_deg,
                    lon_deg,
                    v_north: f64::from(g.vx) * 0.01,
                    v_east: f64::from(g.vy) * 0.01,
                };
                put(&mut self.global, value, t)
            }
            MavMessage::LOCAL_POSITION_NED(l) => {
                let v = [l.x, l.y, l.vx, l.vy].map(f64::from);
                let pos_ok = v[..2]
                    .iter()
                    .all(|x| x.is_finite() && x.abs() <= LOCAL_MAX_M);
                let vel_ok = v[2..].iter().all(|x| x.is_finite() && x.abs() <= SPEED_MAX);
                if !(pos_ok && vel_ok) {
                    return self.reject("LOCAL_POSITION_NED not finite or out of range");
                }
                let t = self.clock.observe(l.time_boot_ms);
                let value = LocalFix {
                    north: v[0],
                    east: v[1],
                    v_north: v[2],
                    v_east: v[3],
                };
                put(&mut self.local, value, t)
            }
            MavMessage::HOME_POSITION(h) => {
                let lat_deg = f64::from(h.latitude) * 1e-7;
                let lon_deg = f64::from(h.longitude) * 1e-7;
                if lat_deg.abs() > 90.0 || lon_deg.abs() > 180.0 {
                    return self.reject("HOME_POSITION latitude/longitude out of range");
                }
                self.home = Some(Home {
                    lat_deg,
                    lon_deg,
                    source: HomeSource::HomePosition,
                });
                true
            }
            MavMessage::WIND(w) => {
                let (dir, speed) = (f64::from(w.direction), f64::from(w.speed));
                if !dir.is_finite()
                    || !speed.is_finite()
                    || !(0.0..=WIND_SPEED_MAX).contains(&speed)
                {
                    return self.reject("WIND not finite or speed out of 0..100 m/s");
                }
                let value = TrueWind {
                    speed,
                    from: wrap_2pi(dir.to_radians()),
                };
                let t = self.clock.now_ms();
                put(&mut self.wind, value, t)
            }
            MavMessage::NAMED_VALUE_FLOAT(n) => {
                let value = f64::from(n.value);
                match float_name(&n.name) {
                    "AppWndSpd" => {
                        if !value.is_finite() || !(0.0..=WIND_SPEED_MAX).contains(&value) {
                            return self.reject("AppWndSpd not finite or out of 0..100 m/s");
                        }
                        let t = self.clock.observe(n.time_boot_ms);
                        put(&mut self.app_wind_speed, value, t)
                    }
                    "AppWndDir" => {
                        if !value.is_finite() || value.abs() > 360.0 {
                            return self.reject("AppWndDir not finite or beyond 360 deg");
                        }
                        let t = self.clock.observe(n.time_boot_ms);
                        put(&mut self.app_wind_angle, value.to_radians(), t)
                    }
                    _ => {
                        // Other named values (the lockstep marker among them) still tell the time.
                        self.clock.observe(n.time_boot_ms);
                        false
                    }
                }
            }
            MavMessage::GPS_RAW_INT(g) => {
                // time_usec may be Unix or boot time (the spec allows both): stamp it with the
                // vehicle clock as it stands instead of reading it.
                let value = GpsReceiver {
                    fix_type: g.fix_type as u8,
                    satellites: g.satellites_visible,
                    eph: g.eph,
                    epv: g.epv,
                };
                put(&mut self.gps, value, self.clock.now_ms())
            }
            MavMessage::SYSTEM_TIME(s) => {
                let t = self.clock.observe(s.time_boot_ms);
                put(&mut self.system_time_unix_us, s.time_unix_usec, t)
            }
            MavMessage::SERVO_OUTPUT_RAW(s) => {
                if s.port != 0 {
                    return false;
                }
                let pwm = [
                    s.servo1_raw,
                    s.servo2_raw,
                    s.servo3_raw,
                    s.servo4_raw,
                    s.servo5_raw,
                    s.servo6_raw,
                    s.servo7_raw,
                    s.servo8_raw,
                    s.servo9_raw,
                    s.servo10_raw,
                    s.servo11_raw,
                    s.servo12_raw,
                    s.servo13_raw,
                    s.servo14_raw,
                    s.servo15_raw,
                    s.servo16_raw,
                ];
                let t = self.clock.now_ms();
                put(&mut self.servo_pwm, pwm, t)
            }
            MavMessage::MISSION_CURRENT(m) => {
                let value = MissionCurrent {
                    seq: m.seq,
                    total: m.total,
                    state: m.mission_state as u8,
                    mission_id: m.mission_id,
                };
                let t = self.clock.now_ms();
                put(&mut self.mission_current, value, t)
            }
            MavMessage::HEARTBEAT(h) => {
                let value = VehicleHeartbeat {
                    system_id: from.0,
                    mavtype: h.mavtype,
                    autopilot: h.autopilot,
                    armed: h
                        .base_mode
                        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
                    custom_mode: h.custom_mode,
                };
                let t = self.clock.now_ms();
                put(&mut self.heartbeat, value, t)
            }
            _ => false,
        }
    }

    fn reject(&mut self, why: &'static str) -> bool {
        self.rejected += 1;
        self.last_rejection = Some(why);
        false
    }

    /// The boat's state, once attitude and a position have both arrived.
    pub fn state(&self) -> Option<State> {
        let att = self.attitude?.value;
        let (north, east, v_north, v_east) = self.position_velocity()?;
        let (surge, sway) = body_velocity(v_north, v_east, att.heading, att.roll);
        Some(State {
            north,
            east,
            heading: att.heading,
            heel: att.roll,
            surge,
            sway,
            yaw_rate: att.yaw_rate,
            roll_rate: att.roll_rate,
        })
    }

    /// The vehicle time of the oldest input to [`VehicleView::state`], ms.
    pub fn state_time_ms(&self) -> Option<u64> {
        let att = self.attitude?.time_ms;
        let pos = match self.use_local() {
            Some(l) => l.time_ms,
            None => self.global?.time_ms,
        };
        Some(att.min(pos))
    }

    fn use_local(&self) -> Option<Stamped<LocalFix>> {
        let local = self.local?;
        match self.global {
            Some(g) if local.time_ms + LOCAL_STALE_MS < g.time_ms => None,
            _ => Some(local),
        }
    }

    /// (north, east, v_north, v_east) in the local frame.
    fn position_velocity(&self) -> Option<(f64, f64, f64, f64)> {
        if let Some(l) = self.use_local() {
            let l = l.value;
            return Some((l.north, l.east, l.v_north, l.v_east));
        }
        let g = self.global?.value;
        let (north, east) = self.to_local(g.lat_deg, g.lon_deg)?;
        Some((north, east, g.v_north, g.v_east))
    }

    /// A latitude/longitude (deg) as north/east metres from home, flat-earth.
    pub fn to_local(&self, lat_deg: f64, lon_deg: f64) -> Option<(f64, f64)> {
        let home = self.home?;
        let origin = crate::guidance::geo::GeoOrigin::from_degrees(home.lat_deg, home.lon_deg);
        Some(origin.to_local(lat_deg.to_radians(), lon_deg.to_radians()))
    }

    /// The true wind: WIND when it has a speed (ArduPilot knows the true wind only with a wind
    /// speed sensor), else the apparent wind (`AppWndSpd`, `AppWndDir`) with the boat's own
    /// velocity added back ([`crate::model::true_wind`]). A WIND of speed 0 with no apparent
    /// wind to go on gives None: a vane without a speed sensor says 0 too, so 0 is no reading.
    pub fn wind(&self) -> Option<TrueWind> {
        self.wind_with_source().map(|(w, _, _)| w)
    }

    /// The true wind, where it came from, and the vehicle time of its oldest input, ms.
    pub fn wind_with_source(&self) -> Option<(TrueWind, WindSource, u64)> {
        if let Some(w) = self.wind.filter(|w| w.value.speed > 0.0) {
            return Some((w.value, WindSource::Sensor, w.time_ms));
        }
        let (speed, angle) = (self.app_wind_speed?, self.app_wind_angle?);
        let apparent = ApparentWind {
            speed: speed.value,
            angle: angle.value,
        };
        let t = speed.time_ms.min(angle.time_ms).min(self.state_time_ms()?);
        Some((
            crate::model::true_wind(&self.state()?, &apparent),
            WindSource::Apparent,
            t,
        ))
    }

    /// The flight controller's latest MISSION_CURRENT.
    pub fn mission_current(&self) -> Option<Stamped<MissionCurrent>> {
        self.mission_current
    }

    /// The apparent wind (AppWndSpd, AppWndDir), once both have arrived.
    pub fn apparent_wind(&self) -> Option<ApparentWind> {
        Some(ApparentWind {
            speed: self.app_wind_speed?.value,
            angle: self.app_wind_angle?.value,
        })
    }

    /// The latest vehicle time seen, ms since boot (monotonic, see [`VehicleClock`]).
    pub fn time_ms(&self) -> u64 {
        self.clock.now_ms()
    }

    /// The vehicle clock.
    pub fn clock(&self) -> &VehicleClock {
        &self.clock
    }

    /// Widens a `time_boot_ms` of the vehicle's (a lockstep marker's, say) on the view's clock.
    pub fn observe_time(&mut self, time_boot_ms: u32) -> u64 {
        self.clock.observe(time_boot_ms)
    }

    /// Home (lat, lon) in degrees: HOME_POSITION, or the first fix until one arrives.
    pub fn home(&self) -> Option<(f64, f64)> {
        self.home.map(|h| (h.lat_deg, h.lon_deg))
    }

    /// Home with where it came from.
    pub fn home_point(&self) -> Option<Home> {
        self.home
    }

    /// The boat's latitude and longitude, deg, from GLOBAL_POSITION_INT.
    pub fn lat_lon(&self) -> Option<(f64, f64)> {
        self.global.map(|g| (g.value.lat_deg, g.value.lon_deg))
    }

    /// The last ATTITUDE.
    pub fn attitude(&self) -> Option<Stamped<Attitude>> {
        self.attitude
    }

    /// The last GPS_RAW_INT's receiver status.
    pub fn gps(&self) -> Option<Stamped<GpsReceiver>> {
        self.gps
    }

    /// The last LOCAL_POSITION_NED.
    pub fn local_fix(&self) -> Option<Stamped<LocalFix>> {
        self.local
    }

    /// The last SYSTEM_TIME's Unix time, us.
    pub fn system_time_unix_us(&self) -> Option<Stamped<u64>> {
        self.system_time_unix_us
    }

    /// The last vehicle HEARTBEAT.
    pub fn heartbeat(&self) -> Option<Stamped<VehicleHeartbeat>> {
        self.heartbeat
    }

    /// Whether the vehicle says it is armed (false until a heartbeat arrives).
    pub fn armed(&self) -> bool {
        self.heartbeat.is_some_and(|h| h.value.armed)
    }

    /// The last SERVO_OUTPUT_RAW (port 0), SERVO1..SERVO16, us.
    pub fn servo_pwm(&self) -> Option<Stamped<[u16; 16]>> {
        self.servo_pwm
    }

    /// Messages or values discarded as non-finite or absurd.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Why the last one was discarded.
    pub fn last_rejection(&self) -> Option<&'static str> {
        self.last_rejection
    }
}

/// Stores `value` at time `t` unless the field already holds something newer (a late message).
fn put<T>(field: &mut Option<Stamped<T>>, value: T, t: u64) -> bool {
    if field.as_ref().is_some_and(|f| f.time_ms > t) {
        return false;
    }
    *field = Some(Stamped { value, time_ms: t });
    true
}

#[cfg(test)]
mod tests;
