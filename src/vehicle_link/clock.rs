//! The vehicle's clock as a vehicle link keeps it: `time_boot_ms` widened to a monotonic u64
//! across wraps, late messages and reboots, and values stamped with the time of their update.

/// A jump back of vehicle time larger than this is a reboot, not a late message, ms.
pub const REBOOT_BACKSTEP_MS: u64 = 10_000;

/// A value and the vehicle time of its last update, ms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stamped<T> {
    /// The value.
    pub value: T,
    /// Vehicle time of the update, ms since boot (widened by [`VehicleClock`]).
    pub time_ms: u64,
}

impl<T> Stamped<T> {
    /// How old the value is at vehicle time `now_ms`, ms (0 if it is from the future).
    pub fn age_ms(&self, now_ms: u64) -> u64 {
        now_ms.saturating_sub(self.time_ms)
    }
}

/// The vehicle's 32-bit `time_boot_ms` widened to a monotonic 64-bit time.
///
/// Each value is read relative to the latest one: a step forward (modulo 2^32, so the wrap
/// after 49.7 days is seamless) moves the clock on; a small step back (up to
/// [`REBOOT_BACKSTEP_MS`]) is a late message and gets its own, older time; a larger step back
/// is a reboot, and the clock carries on from where it was so it never runs backwards.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleClock {
    /// (raw u32, widened) of the latest time seen.
    anchor: Option<(u32, u64)>,
    reboots: u64,
}

impl VehicleClock {
    /// A clock that has seen nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// Folds in a `time_boot_ms` and returns its widened value.
    pub fn observe(&mut self, raw: u32) -> u64 {
        let Some((last_raw, last)) = self.anchor else {
            self.anchor = Some((raw, u64::from(raw)));
            return u64::from(raw);
        };
        let step = raw.wrapping_sub(last_raw);
        if step < 1 << 31 {
            let t = last + u64::from(step);
            self.anchor = Some((raw, t));
            return t;
        }
        let back = u64::from(last_raw.wrapping_sub(raw));
        if back <= REBOOT_BACKSTEP_MS {
            return last.saturating_sub(back);
        }
        self.reboots += 1;
        let t = last + 1;
        self.anchor = Some((raw, t));
        t
    }

    /// The latest widened time, ms (0 before any).
    pub fn now_ms(&self) -> u64 {
        self.anchor.map_or(0, |(_, t)| t)
    }

    /// Whether any time has been seen.
    pub fn started(&self) -> bool {
        self.anchor.is_some()
    }

    /// Reboots detected (large backward steps).
    pub fn reboots(&self) -> u64 {
        self.reboots
    }
}
