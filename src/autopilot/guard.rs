//! The flight controller's rules around the autopilot's step, one tick at a time: a lost
//! ground station becomes the mode FS_GCS_ENABLE asks for (while armed), stale data the safe
//! state instead of a step, and the heel limit caps what the step commands. Pure: the loop
//! hands in the vehicle and wall times and what it read; the answer says what to command and
//! which failsafes changed, so these rules are tested here without sockets.

use crate::model::{Input, State, TrueWind};

use super::failsafe::{Change, Failsafe, GcsAction};
use super::{Autopilot, Decision, Mode};

/// What the loop read from the vehicle this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Readings {
    /// Vehicle time, ms.
    pub time_ms: u64,
    /// Wall time, ms: a ground station's silence is judged in real time, whatever the speed-up.
    pub wall_ms: u64,
    /// The boat's state, once attitude and position have arrived.
    pub state: Option<State>,
    /// Its position, rad.
    pub lat_lon: Option<(f64, f64)>,
    /// The true wind.
    pub wind: Option<TrueWind>,
    /// Age of the older of the state and the wind, ms (None: one never arrived).
    pub data_age_ms: Option<u64>,
}

/// What a tick's control period did.
#[derive(Debug, Clone, PartialEq)]
pub enum Control {
    /// No control period is due this tick.
    NotDue,
    /// The data are stale: the safe state (None: nothing, disarmed or in MANUAL).
    Safe(Option<Input>),
    /// No state, fix or wind yet: nothing to step with, nothing commanded.
    NoData,
    /// The autopilot stepped; its input is after the heel limit.
    Stepped(Decision),
}

impl Control {
    /// Whether a control period was due.
    pub fn due(&self) -> bool {
        !matches!(self, Control::NotDue)
    }

    /// The input this period commands (None when not due, or nothing to command).
    pub fn input(&self) -> Option<Input> {
        match self {
            Control::Safe(u) => *u,
            Control::Stepped(d) => d.input,
            Control::NotDue | Control::NoData => None,
        }
    }
}

/// One tick's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Guarded {
    /// The control period, if one was due.
    pub control: Control,
    /// Failsafes that tripped or cleared, in order (each one STATUSTEXT).
    pub changes: Vec<Change>,
    /// Why `auto_start` could not arm and start the mission.
    pub start_refused: Option<&'static str>,
}

impl Autopilot {
    /// One tick of the flight controller: the GCS and data failsafes, and when `control_due`
    /// one control period, stepped on fresh data with the heel limit on its input (`sail_max`
    /// is the fully eased sail, rad). `auto_start` arms and starts the mission (home here, if
    /// the mission has none) before a step finds it disarmed.
    pub fn guarded_step(
        &mut self,
        failsafe: &mut Failsafe,
        r: &Readings,
        control_due: bool,
        auto_start: bool,
        sail_max: f64,
    ) -> Guarded {
        let mut changes = Vec::new();
        if let Some(ch) = failsafe.check_gcs(r.wall_ms) {
            let mode = match ch {
                Change::GcsLost(GcsAction::Rtl) => Some(Mode::Rtl),
                Change::GcsLost(GcsAction::Hold) => Some(Mode::Hold),
                _ => None,
            };
            if let (true, Some(m)) = (self.armed(), mode) {
                // A refusal (RTL without home) leaves the mode as it was; the text still goes.
                let _ = self.set_mode(m);
            }
            changes.push(ch);
        }
        changes.extend(failsafe.check_sensors(r.data_age_ms));
        let mut start_refused = None;
        let control = if !control_due {
            Control::NotDue
        } else if failsafe.sensors_stale() {
            Control::Safe(self.safe_input())
        } else if let (Some(state), Some((lat, lon)), Some(wind)) = (r.state, r.lat_lon, r.wind) {
            if auto_start && !self.armed() {
                start_refused = self.start_mission_here(lat, lon).err();
            }
            let mut d = self.step(r.time_ms as f64 / 1000.0, &state, lat, lon, &wind);
            if let Some(u) = d.input {
                let (limited, ch) = failsafe.limit_heel(state.heel, u, sail_max);
                d.input = Some(limited);
                changes.extend(ch);
            }
            Control::Stepped(d)
        } else {
            Control::NoData
        };
        Guarded {
            control,
            changes,
            start_refused,
        }
    }

    /// No vehicle data at all (no tick within the data timeout): the data failsafe, and the
    /// safe state to command.
    pub fn without_data(&self, failsafe: &mut Failsafe) -> (Option<Change>, Option<Input>) {
        (failsafe.check_sensors(None), self.safe_input())
    }

    /// Arms and starts the mission, home from the mission or here (`lat`, `lon` in rad).
    pub fn start_mission_here(&mut self, lat: f64, lon: f64) -> Result<(), &'static str> {
        if self.home().is_none() {
            self.set_home(crate::guidance::geo::GeoOrigin { lat, lon });
        }
        let armed = self.arm(true, false);
        let auto = self.set_mode(Mode::Auto);
        armed.and(auto)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::guidance::geo::GeoOrigin;
    use crate::model::Boat;

    fn params(assign: &[&str]) -> crate::params::ParamStore {
        let mut p = crate::default_params();
        p.apply_assignments(&assign.iter().map(|s| s.to_string()).collect::<Vec<_>>())
            .expect("valid");
        p
    }

    fn readings(time_ms: u64, wall_ms: u64, heel_deg: f64) -> Readings {
        let state = State {
            heel: heel_deg.to_radians(),
            surge: 1.0,
            ..State::default()
        };
        let home = GeoOrigin::from_degrees(36.0664, 120.37);
        Readings {
            time_ms,
            wall_ms,
            state: Some(state),
            lat_lon: Some((home.lat, home.lon)),
            wind: Some(TrueWind::from_degrees(4.0, 90.0)),
            data_age_ms: Some(0),
        }
    }

    fn armed_in_hold(p: &crate::params::ParamStore) -> (Autopilot, Failsafe) {
        let mut ap = Autopilot::new(Boat::fujin(), p.clone());
        ap.set_home(GeoOrigin::from_degrees(36.0664, 120.37));
        ap.arm(true, false).expect("arms");
        (ap, Failsafe::new(p))
    }

    const SAIL_MAX: f64 = std::f64::consts::FRAC_PI_2;

    #[test]
    fn a_lost_ground_station_switches_an_armed_boat_to_rtl_once() {
        let p = params(&["FS_GCS_ENABLE=1"]);
        let (mut ap, mut fs) = armed_in_hold(&p);
        fs.gcs_heartbeat(0);
        let g = ap.guarded_step(&mut fs, &readings(0, 1000, 0.0), false, false, SAIL_MAX);
        assert_eq!((g.control, g.changes), (Control::NotDue, vec![]));
        let g = ap.guarded_step(&mut fs, &readings(100, 6000, 0.0), false, false, SAIL_MAX);
        assert_eq!(g.changes, vec![Change::GcsLost(GcsAction::Rtl)]);
        assert_eq!(ap.mode(), Mode::Rtl);
        ap.set_mode(Mode::Hold).expect("hold");
        let g = ap.guarded_step(&mut fs, &readings(200, 9000, 0.0), false, false, SAIL_MAX);
        assert!(g.changes.is_empty(), "acts once");
        assert_eq!(ap.mode(), Mode::Hold);
    }

    #[test]
    fn a_disarmed_boat_keeps_its_mode_when_the_ground_station_is_lost() {
        let p = params(&["FS_GCS_ENABLE=2"]);
        let mut ap = Autopilot::new(Boat::fujin(), p.clone());
        ap.set_mode(Mode::Loiter).expect("loiter");
        let mut fs = Failsafe::new(&p);
        fs.gcs_heartbeat(0);
        let g = ap.guarded_step(&mut fs, &readings(0, 6000, 0.0), false, false, SAIL_MAX);
        assert_eq!(g.changes, vec![Change::GcsLost(GcsAction::Hold)]);
        assert_eq!(ap.mode(), Mode::Loiter);
    }

    #[test]
    fn stale_data_command_the_safe_state_instead_of_a_step() {
        let p = params(&[]);
        let (mut ap, mut fs) = armed_in_hold(&p);
        let mut r = readings(0, 0, 0.0);
        r.data_age_ms = Some(2500);
        let g = ap.guarded_step(&mut fs, &r, true, false, SAIL_MAX);
        assert_eq!(g.changes, vec![Change::SensorsStale]);
        assert_eq!(g.control, Control::Safe(ap.safe_input()));
        assert!(g.control.due() && g.control.input().is_some());
        r.data_age_ms = Some(10);
        let g = ap.guarded_step(&mut fs, &r, true, false, SAIL_MAX);
        assert_eq!(g.changes, vec![Change::SensorsBack]);
        assert!(matches!(g.control, Control::Stepped(_)));
        let (change, safe) = ap.without_data(&mut fs);
        assert_eq!(
            (change, safe),
            (Some(Change::SensorsStale), ap.safe_input())
        );
    }

    #[test]
    fn without_a_fix_or_wind_a_due_period_commands_nothing() {
        let p = params(&[]);
        let (mut ap, mut fs) = armed_in_hold(&p);
        let mut r = readings(0, 0, 0.0);
        r.wind = None;
        let g = ap.guarded_step(&mut fs, &r, true, false, SAIL_MAX);
        assert_eq!(g.control, Control::NoData);
        assert_eq!(g.control.input(), None);
    }

    #[test]
    fn the_heel_limit_eases_what_the_step_commands() {
        let p = params(&["FS_HEEL_MAX=20"]);
        let (mut ap, mut fs) = armed_in_hold(&p);
        // HOLD's own sail is SAIL_ANGLE_MAX: the limit's is the `sail_max` it is handed.
        let g = ap.guarded_step(&mut fs, &readings(0, 0, 25.0), true, false, 1.2);
        assert_eq!(g.changes, vec![Change::HeelLimit]);
        assert_eq!(g.control.input().map(|u| u.sail), Some(1.2));
        let g = ap.guarded_step(&mut fs, &readings(500, 500, 10.0), true, false, 1.2);
        assert_eq!(g.changes, vec![Change::HeelCleared]);
    }

    #[test]
    fn auto_start_arms_and_starts_at_the_first_fix() {
        let p = params(&[]);
        let mut ap = Autopilot::new(Boat::fujin(), p.clone());
        let mut fs = Failsafe::new(&p);
        let g = ap.guarded_step(&mut fs, &readings(0, 0, 0.0), true, true, SAIL_MAX);
        // No mission: AUTO is refused, said once to the caller.
        assert_eq!(g.start_refused, Some("no mission loaded"));
        assert!(ap.armed());
    }
}
