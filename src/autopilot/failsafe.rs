//! Failsafes: what the companion does when the boat's data go stale, the ground station falls
//! silent, or the boat heels past a hard limit. A pure state machine: the control loop hands it
//! the times and readings, it says which protection is active and what changed.
//!
//! - Vehicle data stale (no ATTITUDE or position for FS_SENS_TIMEOUT of vehicle time, or no
//!   tick at all for that long of wall time): stop steering on guesses, command the safe state
//!   (sail eased, rudder centred), resume when fresh data return.
//! - GCS lost (no GCS HEARTBEAT for FS_GCS_TIMEOUT of wall time, after one was heard): the
//!   action FS_GCS_ENABLE selects, once: continue (long passages must not stop because a radio
//!   dropped), RTL or HOLD.
//! - Heel beyond FS_HEEL_MAX: the sail is eased fully at once, whatever the controller says,
//!   until the heel is back 5 degrees (or 30 % of a small limit) inside it.

use mavlink::dialects::ardupilotmega::MavSeverity;

use crate::model::Input;
use crate::params::{ParamDef, ParamStore};

/// FS_SENS_TIMEOUT: age at which the vehicle's data count as stale.
pub const FS_SENS_TIMEOUT: ParamDef = ParamDef::real(
    "FS_SENS_TIMEOUT",
    2.0,
    0.2,
    60.0,
    "s",
    "Vehicle data older than this: stop steering, ease the sail, centre the rudder",
);
/// FS_GCS_TIMEOUT: silence after which the ground station counts as lost.
pub const FS_GCS_TIMEOUT: ParamDef = ParamDef::real(
    "FS_GCS_TIMEOUT",
    5.0,
    1.0,
    600.0,
    "s",
    "No GCS HEARTBEAT for this long: the GCS failsafe acts",
);
/// FS_GCS_ENABLE: what the GCS failsafe does.
pub const FS_GCS_ENABLE: ParamDef = ParamDef::int(
    "FS_GCS_ENABLE",
    0.0,
    0.0,
    2.0,
    "GCS failsafe action: 0 continue the mission, 1 RTL, 2 HOLD",
);
/// FS_HEEL_MAX: hard heel limit.
pub const FS_HEEL_MAX: ParamDef = ParamDef::real(
    "FS_HEEL_MAX",
    30.0,
    5.0,
    80.0,
    "deg",
    "Heel beyond which the sail is eased fully at once, whatever the controller says",
);

/// The failsafe parameters.
pub const FAILSAFE_PARAMS: &[ParamDef] =
    &[FS_SENS_TIMEOUT, FS_GCS_TIMEOUT, FS_GCS_ENABLE, FS_HEEL_MAX];

/// Heel margin inside the limit before the heel failsafe releases, rad (hysteresis): 5 deg,
/// or 30 % of a small limit, so that the sail can ever be trimmed again.
fn heel_release(heel_max: f64) -> f64 {
    (5f64.to_radians()).min(0.3 * heel_max)
}

/// What the GCS failsafe does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GcsAction {
    /// Keep going.
    Continue,
    /// Return to launch.
    Rtl,
    /// Hold.
    Hold,
}

/// A change of failsafe state, for STATUSTEXT and the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Change {
    /// Vehicle data went stale.
    SensorsStale,
    /// Fresh vehicle data again.
    SensorsBack,
    /// The GCS fell silent; take this action.
    GcsLost(GcsAction),
    /// A GCS is heard again.
    GcsBack,
    /// The heel limit eased the sail.
    HeelLimit,
    /// The heel is back inside the limit.
    HeelCleared,
}

impl Change {
    /// The operator's text.
    pub fn text(&self) -> &'static str {
        match self {
            Change::SensorsStale => "Failsafe: vehicle data stale, sail eased",
            Change::SensorsBack => "Failsafe cleared: vehicle data back",
            Change::GcsLost(GcsAction::Continue) => "GCS lost: continuing",
            Change::GcsLost(GcsAction::Rtl) => "Failsafe: GCS lost, RTL",
            Change::GcsLost(GcsAction::Hold) => "Failsafe: GCS lost, HOLD",
            Change::GcsBack => "GCS link back",
            Change::HeelLimit => "Failsafe: heel limit, sail eased",
            Change::HeelCleared => "Heel back inside the limit",
        }
    }

    /// The STATUSTEXT severity: a protection acting is critical, one clearing is news.
    pub fn severity(&self) -> MavSeverity {
        match self {
            Change::SensorsBack | Change::GcsBack | Change::HeelCleared => {
                MavSeverity::MAV_SEVERITY_INFO
            }
            _ => MavSeverity::MAV_SEVERITY_CRITICAL,
        }
    }
}

/// The failsafes' state.
#[derive(Debug, Clone)]
pub struct Failsafe {
    sens_timeout_ms: u64,
    gcs_timeout_ms: u64,
    gcs_action: GcsAction,
    heel_max: f64,
    sensors_stale: bool,
    gcs_lost: bool,
    heel_limited: bool,
    last_gcs_ms: Option<u64>,
}

impl Failsafe {
    /// The failsafes with the settings in `params`, nothing active.
    pub fn new(params: &ParamStore) -> Self {
        let action = match params.read(&FS_GCS_ENABLE) as u8 {
            1 => GcsAction::Rtl,
            2 => GcsAction::Hold,
            _ => GcsAction::Continue,
        };
        Failsafe {
            sens_timeout_ms: (params.read(&FS_SENS_TIMEOUT) * 1000.0) as u64,
            gcs_timeout_ms: (params.read(&FS_GCS_TIMEOUT) * 1000.0) as u64,
            gcs_action: action,
            heel_max: params.read_deg(&FS_HEEL_MAX),
            sensors_stale: false,
            gcs_lost: false,
            heel_limited: false,
            last_gcs_ms: None,
        }
    }

    /// Takes new settings, keeping what is active.
    pub fn set_params(&mut self, params: &ParamStore) {
        let fresh = Failsafe::new(params);
        *self = Failsafe {
            sensors_stale: self.sensors_stale,
            gcs_lost: self.gcs_lost,
            heel_limited: self.heel_limited,
            last_gcs_ms: self.last_gcs_ms,
            ..fresh
        };
    }

    /// Whether the vehicle's data are stale now.
    pub fn sensors_stale(&self) -> bool {
        self.sensors_stale
    }

    /// A GCS HEARTBEAT arrived at wall time `wall_ms`.
    pub fn gcs_heartbeat(&mut self, wall_ms: u64) -> Option<Change> {
        self.last_gcs_ms = Some(wall_ms);
        if self.gcs_lost {
            self.gcs_lost = false;
            return Some(Change::GcsBack);
        }
        None
    }

    /// Checks the GCS at wall time `wall_ms`; Some once when it is found lost.
    pub fn check_gcs(&mut self, wall_ms: u64) -> Option<Change> {
        let last = self.last_gcs_ms?;
        if !self.gcs_lost && wall_ms.saturating_sub(last) > self.gcs_timeout_ms {
            self.gcs_lost = true;
            return Some(Change::GcsLost(self.gcs_action));
        }
        None
    }

    /// Checks the vehicle's data: `age_ms` is the age of the older of attitude and position
    /// (None when either never arrived).
    pub fn check_sensors(&mut self, age_ms: Option<u64>) -> Option<Change> {
        let stale = age_ms.is_none_or(|a| a > self.sens_timeout_ms);
        if stale == self.sensors_stale {
            return None;
        }
        self.sensors_stale = stale;
        Some(if stale {
            Change::SensorsStale
        } else {
            Change::SensorsBack
        })
    }

    /// Applies the heel limit to the commanded input (`sail_max` = fully eased, rad).
    pub fn limit_heel(
        &mut self,
        heel: f64,
        input: Input,
        sail_max: f64,
    ) -> (Input, Option<Change>) {
        let mut change = None;
        if !self.heel_limited && heel.abs() > self.heel_max {
            self.heel_limited = true;
            change = Some(Change::HeelLimit);
        } else if self.heel_limited && heel.abs() < self.heel_max - heel_release(self.heel_max) {
            self.heel_limited = false;
            change = Some(Change::HeelCleared);
        }
        let input = if self.heel_limited {
            Input {
                sail: sail_max,
                ..input
            }
        } else {
            input
        };
        (input, change)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn failsafe(assign: &[&str]) -> Failsafe {
        let mut p = crate::default_params();
        p.apply_assignments(&assign.iter().map(|s| s.to_string()).collect::<Vec<_>>())
            .expect("valid");
        Failsafe::new(&p)
    }

    #[test]
    fn stale_data_trip_once_and_clear_once() {
        let mut f = failsafe(&[]);
        assert_eq!(f.check_sensors(Some(100)), None);
        assert_eq!(f.check_sensors(Some(2500)), Some(Change::SensorsStale));
        assert_eq!(f.check_sensors(Some(3000)), None, "reported once");
        assert!(f.sensors_stale());
        assert_eq!(f.check_sensors(Some(50)), Some(Change::SensorsBack));
        assert_eq!(
            f.check_sensors(None),
            Some(Change::SensorsStale),
            "never arrived counts as stale"
        );
    }

    #[test]
    fn gcs_failsafe_needs_a_gcs_first_and_acts_once() {
        let mut f = failsafe(&["FS_GCS_ENABLE=1"]);
        assert_eq!(f.check_gcs(100_000), None, "no GCS was ever heard");
        f.gcs_heartbeat(1000);
        assert_eq!(f.check_gcs(5000), None);
        assert_eq!(f.check_gcs(6500), Some(Change::GcsLost(GcsAction::Rtl)));
        assert_eq!(f.check_gcs(9000), None, "acts once");
        assert_eq!(f.gcs_heartbeat(9100), Some(Change::GcsBack));
        let mut keep = failsafe(&[]);
        keep.gcs_heartbeat(0);
        assert_eq!(
            keep.check_gcs(10_000),
            Some(Change::GcsLost(GcsAction::Continue)),
            "default: continue"
        );
    }

    #[test]
    fn heel_limit_eases_the_sail_with_hysteresis() {
        let mut f = failsafe(&[]);
        let u = Input::from_degrees(20.0, 3.0);
        let max = 90f64.to_radians();
        assert_eq!(f.limit_heel(25f64.to_radians(), u, max), (u, None));
        let (eased, c) = f.limit_heel(-31f64.to_radians(), u, max);
        assert_eq!(
            (eased.sail, eased.rudder, c),
            (max, u.rudder, Some(Change::HeelLimit))
        );
        assert_eq!(
            f.limit_heel(27f64.to_radians(), u, max).0.sail,
            max,
            "still inside the hysteresis band"
        );
        assert_eq!(
            f.limit_heel(24f64.to_radians(), u, max),
            (u, Some(Change::HeelCleared))
        );
    }
}
