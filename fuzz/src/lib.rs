//! What the fuzz targets share: turning a fuzzer's input into the bytes a socket would deliver
//! and the frames the companion's [`Decoder`] finds in them.
//!
//! The first input byte picks how the rest is read, so that one corpus reaches both the
//! framing and what lies behind a valid CRC:
//! - bit 0 clear: the rest is raw bytes, as received (junk, partial and whole frames);
//! - bit 0 set: the rest is records `[id] [system] [component] [length] payload...`, each
//!   framed here with a correct CRC (MAVLink 1 when bit 1 is set, else MAVLink 2) so that the
//!   fuzzer spends its time on message contents rather than on guessing checksums. `id` below
//!   the target's list of message ids picks from it; any other value is taken as the id.
//!
//! Bits 2-3 pick the size of the chunks the bytes are pushed in (all at once, or 1, 3 or 17
//! bytes at a time), as TCP may split them.

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::Message;
use sailmpc::link::{Decoder, Frame};

/// The message ids a record's `id` byte picks from, for the GCS side: the mission, parameter
/// and command services, HEARTBEAT and SETUP_SIGNING.
pub const GCS_IDS: &[u32] = &[
    0,   // HEARTBEAT
    11,  // SET_MODE
    20,  // PARAM_REQUEST_READ
    21,  // PARAM_REQUEST_LIST
    23,  // PARAM_SET
    39,  // MISSION_ITEM
    40,  // MISSION_REQUEST
    41,  // MISSION_SET_CURRENT
    43,  // MISSION_REQUEST_LIST
    44,  // MISSION_COUNT
    45,  // MISSION_CLEAR_ALL
    47,  // MISSION_ACK
    51,  // MISSION_REQUEST_INT
    66,  // REQUEST_DATA_STREAM
    73,  // MISSION_ITEM_INT
    75,  // COMMAND_INT
    76,  // COMMAND_LONG
    86,  // SET_POSITION_TARGET_GLOBAL_INT
    256, // SETUP_SIGNING
];

/// The message ids for the vehicle side: the flight controller's telemetry the vehicle view
/// folds, and what the vehicle link forwards.
pub const VEHICLE_IDS: &[u32] = &[
    0,   // HEARTBEAT
    2,   // SYSTEM_TIME
    30,  // ATTITUDE
    32,  // LOCAL_POSITION_NED
    33,  // GLOBAL_POSITION_INT
    36,  // SERVO_OUTPUT_RAW
    77,  // COMMAND_ACK
    168, // WIND
    242, // HOME_POSITION
    251, // NAMED_VALUE_FLOAT
    253, // STATUSTEXT
];

/// The bytes `data` stands for (see the module documentation), and the chunk size to push
/// them in (0: all at once).
pub fn wire_bytes(data: &[u8], ids: &[u32]) -> (Vec<u8>, usize) {
    let Some((&mode, rest)) = data.split_first() else {
        return (Vec::new(), 0);
    };
    let chunk = [0, 1, 3, 17][usize::from((mode >> 2) & 3)];
    if mode & 1 == 0 {
        return (rest.to_vec(), chunk);
    }
    let v1 = mode & 2 != 0;
    let mut out = Vec::new();
    let mut rest = rest;
    let mut seq = 0u8;
    while let [id, sys, comp, len, tail @ ..] = rest {
        let id = ids.get(usize::from(*id)).copied().unwrap_or(u32::from(*id));
        let n = usize::from(*len).min(tail.len());
        let (payload, next) = tail.split_at(n);
        out.extend(frame(v1, seq, (*sys, *comp), id, payload));
        seq = seq.wrapping_add(1);
        rest = next;
    }
    (out, chunk)
}

/// One frame with a correct CRC for message `id` (MAVLink 1 keeps only the id's low byte).
pub fn frame(v1: bool, seq: u8, from: (u8, u8), id: u32, payload: &[u8]) -> Vec<u8> {
    let crc_extra = MavMessage::extra_crc(id);
    let len = u8::try_from(payload.len()).unwrap_or(u8::MAX);
    let payload = &payload[..usize::from(len)];
    let mut f = if v1 {
        vec![0xfe, len, seq, from.0, from.1, id.to_le_bytes()[0]]
    } else {
        let id = id.to_le_bytes();
        vec![0xfd, len, 0, 0, seq, from.0, from.1, id[0], id[1], id[2]]
    };
    f.extend_from_slice(payload);
    let crc = mavlink::calculate_crc(&f[1..], crc_extra);
    f.extend_from_slice(&crc.to_le_bytes());
    f
}

/// Feeds the bytes `data` stands for through one [`Decoder`], handing each frame it finds to
/// `handle`.
pub fn for_each_frame(data: &[u8], ids: &[u32], mut handle: impl FnMut(Frame)) {
    let (bytes, chunk) = wire_bytes(data, ids);
    let mut decoder = Decoder::new();
    let size = if chunk == 0 {
        bytes.len().max(1)
    } else {
        chunk
    };
    for piece in bytes.chunks(size) {
        decoder.push(piece);
        while let Some(frame) = decoder.next_frame() {
            handle(frame);
        }
    }
}

/// The (system, component) a frame came from, as the links read it.
pub fn sender(header: &mavlink::MavHeader) -> (u8, u8) {
    (
        u8::try_from(header.system_id).unwrap_or(0),
        header.component_id,
    )
}

/// Panics unless `input` is one the servos may be given: finite, the sail within its 0-90 deg
/// travel, the rudder within RUD_MAX of the autopilot's parameters.
pub fn check_input(ap: &sailmpc::autopilot::Autopilot, input: sailmpc::model::Input) {
    let rudder_max = ap.params().read_deg(&sailmpc::control::RUD_MAX);
    let ok = input.sail.is_finite()
        && input.rudder.is_finite()
        && (0.0..=std::f64::consts::FRAC_PI_2 + 1e-9).contains(&input.sail)
        && input.rudder.abs() <= rudder_max + 1e-9;
    assert!(
        ok,
        "input {input:?} (RUD_MAX {rudder_max} rad) from {:?} in {:?}",
        ap.controller_kind(),
        ap.mode()
    );
}

/// A fresh autopilot with every parameter at its default, sailing the Fujin boat (parsed once:
/// parsing its TOML would otherwise cost most of a run).
pub fn autopilot() -> sailmpc::autopilot::Autopilot {
    static BOAT: std::sync::OnceLock<sailmpc::model::Boat> = std::sync::OnceLock::new();
    let boat = BOAT.get_or_init(sailmpc::model::Boat::fujin).clone();
    sailmpc::autopilot::Autopilot::new(boat, sailmpc::default_params())
}
