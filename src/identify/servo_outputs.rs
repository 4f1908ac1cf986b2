//! Which flight controller outputs carry the rudder and the mainsail, and what their pulses
//! mean: shared by the readers of `.tlog` (SERVO_OUTPUT_RAW, PARAM_VALUE) and DataFlash (RCOU,
//! PARM) logs. The rudder is the output whose SERVOn_FUNCTION is 26 (ground steering) and the
//! mainsail the one with 89, as the log's parameters say; without them SERVO1 and SERVO4, the
//! SITL sailboat's outputs (ArduPilot's `sailboat.parm`). A log whose parameters give the
//! default output another function and no output the one sought is refused: its pulses would
//! be some other servo's. Pulses become angles through the emulator's (ArduPilot sailboat
//! SITL's) servo maps.

use crate::model::Input;
use crate::protocol::servo::{ServoMap, RUDDER_CHANNEL, SAIL_CHANNEL};

/// ArduPilot's SERVOn_FUNCTION for ground steering: a sailboat's rudder (SRV_Channel k_steering).
pub const FUNCTION_GROUND_STEERING: i32 = 26;
/// ArduPilot's SERVOn_FUNCTION for the mainsail sheet (SRV_Channel k_mainsail_sheet).
pub const FUNCTION_MAINSAIL: i32 = 89;
/// Outputs with a SERVOn_FUNCTION parameter (SERVO1..SERVO16).
pub(crate) const OUTPUTS: u8 = 16;

/// The log's parameters give no output the rudder's or the sail's function.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the log's parameters give no output SERVOn_FUNCTION {function} ({role}), and SERVO{default}_FUNCTION is {found}: the {role}'s pulses are not in {stream} where identify would look")]
pub struct NoServoFunction {
    /// "rudder (ground steering)" or "mainsail".
    pub role: &'static str,
    /// The function sought.
    pub function: i32,
    /// The output used without parameters.
    pub default: u8,
    /// That output's function in the log.
    pub found: i32,
    /// The message that carries the pulses (SERVO_OUTPUT_RAW, RCOU).
    pub stream: &'static str,
}

/// The outputs the rudder and the mainsail are on (1..=16).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServoChannels {
    /// The rudder's output (SERVOn_FUNCTION 26).
    pub rudder: u8,
    /// The mainsail's output (SERVOn_FUNCTION 89).
    pub sail: u8,
}

/// SERVOn_FUNCTION of each output as the log's parameters give it (the last one of each).
#[derive(Debug, Default)]
pub(crate) struct OutputFunctions([Option<i32>; OUTPUTS as usize]);

impl OutputFunctions {
    /// Takes parameter `name` = `value` if it is a SERVOn_FUNCTION.
    pub(crate) fn fold(&mut self, name: &str, value: f64) {
        let n = name
            .strip_prefix("SERVO")
            .and_then(|r| r.strip_suffix("_FUNCTION"))
            .and_then(|n| n.parse::<u8>().ok());
        if let Some(n) = n.filter(|n| (1..=OUTPUTS).contains(n)) {
            if value.is_finite() {
                // ArduPilot keeps its integer parameters as floats holding the integer.
                self.0[usize::from(n - 1)] = Some(value.round() as i32);
            }
        }
    }

    /// The output with `function` (the lowest, if several), else `default` unless the log says
    /// `default` does something else.
    fn channel(
        &self,
        function: i32,
        default: u8,
        role: &'static str,
        stream: &'static str,
    ) -> Result<u8, NoServoFunction> {
        if let Some(i) = self.0.iter().position(|&f| f == Some(function)) {
            // i < OUTPUTS = 16, so it fits.
            return Ok(i as u8 + 1);
        }
        match self.0[usize::from(default - 1)] {
            Some(found) => Err(NoServoFunction {
                role,
                function,
                default,
                found,
                stream,
            }),
            None => Ok(default),
        }
    }

    /// The rudder's and the sail's outputs; `stream` names the pulses' message for the error.
    pub(crate) fn channels(&self, stream: &'static str) -> Result<ServoChannels, NoServoFunction> {
        Ok(ServoChannels {
            rudder: self.channel(
                FUNCTION_GROUND_STEERING,
                RUDDER_CHANNEL,
                "rudder (ground steering)",
                stream,
            )?,
            sail: self.channel(FUNCTION_MAINSAIL, SAIL_CHANNEL, "mainsail", stream)?,
        })
    }
}

/// Rudder and mainsail pulses at a vehicle time, us.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pulses {
    /// Vehicle time, ms.
    pub t_ms: u64,
    /// Rudder pulse, us.
    pub rudder: f64,
    /// Mainsail pulse, us.
    pub sail: f64,
}

impl Pulses {
    /// The angles the pulses command (NaN for a pulse outside the servo's travel).
    pub(crate) fn input(&self, rudder_map: &ServoMap, sail_map: &ServoMap) -> Input {
        let angle = |map: &ServoMap, pwm: f64| {
            if map.accepts(pwm) {
                map.angle(pwm)
            } else {
                f64::NAN
            }
        };
        Input {
            rudder: angle(rudder_map, self.rudder),
            sail: angle(sail_map, self.sail),
        }
    }
}
