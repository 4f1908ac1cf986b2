//! NAMED_VALUE_FLOAT, as the flight controller, the emulator and the companion all write and
//! read it (the lockstep marker, the apparent wind, the companion's SmpcRud): its 10-byte name
//! field, cut and padded with NULs.

use mavlink::dialects::ardupilotmega::{MavMessage, NAMED_VALUE_FLOAT_DATA};
use mavlink::types::CharArray;

/// A NAMED_VALUE_FLOAT; `name` is cut to the 10 bytes the field holds.
pub fn named_float(time_boot_ms: u32, name: &str, value: f32) -> MavMessage {
    let mut bytes = [0u8; 10];
    let len = name.len().min(10);
    bytes[..len].copy_from_slice(&name.as_bytes()[..len]);
    MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
        time_boot_ms,
        value,
        name: CharArray::new(bytes),
    })
}

/// The name of a NAMED_VALUE_FLOAT, up to the first NUL.
pub fn float_name(name: &CharArray<10>) -> &str {
    let bytes: &[u8; 10] = name;
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(10);
    std::str::from_utf8(&bytes[..end]).unwrap_or("")
}
