//! Random and mutated frames into the GCS side's inbound path (framing, then the mission,
//! parameter and command services and the autopilot): nothing panics, every parameter stays
//! in its range, the stored mission stays valid, and bytes that are not valid frames change
//! nothing at all. Bounded: a fixed number of frames from a fixed seed, so the run repeats.

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavFrame, MavMessage, MavMissionType, MavParamType, COMMAND_LONG_DATA,
    MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, PARAM_SET_DATA,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use sailmpc::autopilot::Autopilot;
use sailmpc::flight_controller::gcs::GcsSession;
use sailmpc::flight_controller::telemetry::Snapshot;
use sailmpc::link::{Decoder, Frame, Framer};
use sailmpc::model::Boat;
use sailmpc::protocol::mission::Mission;

const FRAMES: usize = 20_000;

fn session() -> (GcsSession, Autopilot) {
    let ap = Autopilot::new(Boat::fujin(), sailmpc::default_params());
    (
        GcsSession::new((1, 1), sailmpc::default_params(), Mission::default()),
        ap,
    )
}

/// A valid message of a kind that changes state, with random (often absurd) contents.
fn random_message(rng: &mut ChaCha8Rng) -> MavMessage {
    let f = |rng: &mut ChaCha8Rng| match rng.gen_range(0..6) {
        0 => f32::NAN,
        1 => f32::INFINITY,
        2 => -1e30,
        _ => rng.gen_range(-1e4..1e4),
    };
    match rng.gen_range(0..4) {
        0 => MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: rng.gen_range(0..8),
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }),
        1 => MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            seq: rng.gen_range(0..8),
            x: rng.gen(),
            y: rng.gen(),
            param1: f(rng),
            param2: f(rng),
            command: [
                MavCmd::MAV_CMD_NAV_WAYPOINT,
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                MavCmd::MAV_CMD_NAV_LOITER_UNLIM,
            ][rng.gen_range(0..3)],
            frame: [
                MavFrame::MAV_FRAME_GLOBAL,
                MavFrame::MAV_FRAME_BODY_FRD,
                MavFrame::MAV_FRAME_LOCAL_NED,
            ][rng.gen_range(0..3)],
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            ..Default::default()
        }),
        2 => {
            let names = [
                "MPC_N",
                "MPC_T",
                "CTRL_TYPE",
                "WP_RADIUS",
                "FS_HEEL_MAX",
                "NOPE",
            ];
            MavMessage::PARAM_SET(PARAM_SET_DATA {
                param_value: f(rng),
                target_system: 1,
                target_component: 1,
                param_id: sailmpc::protocol::params::param_id(names[rng.gen_range(0..names.len())]),
                param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
            })
        }
        _ => MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: f(rng),
            param2: f(rng),
            param5: f(rng),
            param6: f(rng),
            command: [
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                MavCmd::MAV_CMD_DO_SET_MODE,
                MavCmd::MAV_CMD_DO_REPOSITION,
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
            ][rng.gen_range(0..5)],
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
    }
}

/// Feeds `bytes` through a decoder into the session; returns how many messages decoded.
fn feed(gcs: &mut GcsSession, ap: &mut Autopilot, bytes: &[u8], now: u64) -> usize {
    let mut d = Decoder::new();
    d.push(bytes);
    let mut n = 0;
    while let Some(frame) = d.next_frame() {
        match frame {
            Frame::Message(h, m, _) => {
                n += 1;
                let from = (u8::try_from(h.system_id).unwrap_or(0), h.component_id);
                gcs.handle(now, from, &m, ap, &Snapshot::default());
                gcs.poll(now + 300);
            }
            Frame::Undecoded(r) => {
                let from = (
                    u8::try_from(r.header.system_id).unwrap_or(0),
                    r.header.component_id,
                );
                gcs.undecodable(from, &r);
            }
        }
    }
    n
}

fn check_invariants(gcs: &GcsSession) {
    if let Err(e) = gcs.check_consistent() {
        panic!("{e}");
    }
}

#[test]
fn random_and_mutated_frames_never_panic_or_break_invariants() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (mut gcs, mut ap) = session();
    let mut framer = Framer::new(255, 190);
    let (mut decoded, mut mutated) = (0, 0);
    for k in 0..FRAMES {
        let msg = random_message(&mut rng);
        let mut bytes = framer.frame(&msg);
        // Half the frames get a few bytes flipped: the CRC must catch nearly all of them.
        if rng.gen_bool(0.5) {
            for _ in 0..rng.gen_range(1..4) {
                let i = rng.gen_range(0..bytes.len());
                bytes[i] ^= rng.gen_range(1..=255u8);
            }
            mutated += 1;
        }
        decoded += feed(&mut gcs, &mut ap, &bytes, k as u64 * 10);
        check_invariants(&gcs);
    }
    println!("{FRAMES} frames ({mutated} mutated), {decoded} decoded and handled");
    assert!(
        decoded > FRAMES / 3,
        "the valid half must get through: {decoded}"
    );
}

#[test]
fn bytes_that_are_not_frames_change_nothing() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let (mut gcs, mut ap) = session();
    let params_before: Vec<f32> = gcs.params.store().iter().map(|(_, v)| v).collect();
    let mission_before = gcs.missions.mission().clone();
    let mut handled = 0;
    for k in 0..FRAMES {
        let len = rng.gen_range(1..300);
        let mut junk: Vec<u8> = (0..len).map(|_| rng.gen()).collect();
        // Start some with the MAVLink 2 magic so the parser really tries.
        if rng.gen_bool(0.5) {
            junk[0] = 0xFD;
        }
        handled += feed(&mut gcs, &mut ap, &junk, k as u64);
    }
    let params_after: Vec<f32> = gcs.params.store().iter().map(|(_, v)| v).collect();
    assert_eq!(params_after, params_before);
    assert_eq!(gcs.missions.mission(), &mission_before);
    assert!(!ap.armed());
    // A random frame passes a 16-bit CRC about once in 65536 tries; allow that, not more.
    assert!(handled <= 2, "{handled} junk frames decoded");
    println!("{FRAMES} junk datagrams, {handled} decoded");
}
