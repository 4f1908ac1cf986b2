//! What the cargo fuzz targets (fuzz/, README: Reliability) found, each pinned by a test here
//! so that it stays fixed without a fuzzer.

use mavlink::dialects::ardupilotmega::{MavMessage, HEARTBEAT_DATA, SETUP_SIGNING_DATA};
use mavlink::MavHeader;

use sailmpc::flight_controller::gcs_signing::{GcsSigning, SigningOptions};
use sailmpc::link::signing::{check, SecretKey, TIMESTAMP_MAX};
use sailmpc::link::Framer;

fn key() -> SecretKey {
    SecretKey::from_bytes([7; 32])
}

/// A companion started with `--allow-signing-setup`, no key yet, nothing persisted.
fn policy() -> GcsSigning {
    let opts = SigningOptions {
        key: None,
        allow_setup: true,
    };
    GcsSigning::new((1, 1), opts, None).expect("no key, no state dir")
}

/// An unsigned SETUP_SIGNING with `initial_timestamp`, through the policy.
fn setup(policy: &mut GcsSigning, initial_timestamp: u64) {
    let msg = MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
        target_system: 1,
        target_component: 1,
        secret_key: *key().bytes(),
        initial_timestamp,
    });
    let frame = Framer::new(255, 190).frame(&msg);
    let header = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    assert!(
        !policy.admit(&header, &msg, &frame, "test"),
        "never handed on"
    );
    policy.after_datagram();
}

/// The timestamp on the next telemetry frame the policy signs.
fn next_wire_timestamp(policy: &mut GcsSigning, framer: &mut Framer) -> u64 {
    let mut f = framer.frame(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    policy.before_send(1);
    policy.sign(&mut f);
    check(&f, &key()).expect("signed").1
}

// Found by `signing`: SETUP_SIGNING with initial_timestamp u64::MAX overflowed the outgoing
// clock (a panic with overflow checks; without them the persisted reservation wrapped to
// almost nothing).
#[test]
fn a_setup_timestamp_no_signature_can_carry_is_refused() {
    let mut p = policy();
    for t in [u64::MAX, TIMESTAMP_MAX + 1] {
        setup(&mut p, t);
        assert!(!p.enabled(), "initial timestamp {t} accepted");
    }
    assert_eq!(p.counters().refused_setup, 2);
    assert_eq!(p.counters().setups, 0);
}

// The same found near the 48-bit end: the wire timestamps wrapped to 0 and went backwards.
#[test]
fn outgoing_timestamps_stop_at_the_48_bit_end_instead_of_wrapping() {
    let mut p = policy();
    setup(&mut p, TIMESTAMP_MAX - 3);
    assert!(p.enabled());
    let mut framer = Framer::new(1, 1);
    let mut last = 0;
    for _ in 0..10 {
        let t = next_wire_timestamp(&mut p, &mut framer);
        assert!(t >= last && t <= TIMESTAMP_MAX, "{t} after {last}");
        last = t;
    }
    assert_eq!(last, TIMESTAMP_MAX);
}

// Not a finding but what lets the fuzzer find the parameters at all: its dictionary names
// every one (a name is looked up in a hash map, which gives the fuzzer nothing to compare).
#[test]
fn the_gcs_fuzz_dictionary_names_every_parameter() {
    let dict = include_str!("../fuzz/gcs_inbound.dict");
    for (def, _) in sailmpc::default_params().iter() {
        assert!(
            dict.lines().any(|l| l == format!("\"{}\"", def.name)),
            "fuzz/gcs_inbound.dict lacks {}",
            def.name
        );
    }
}

// Found by `gcs_inbound`: with CTRL_TYPE 3 (ArduPilot-style) the rudder ignored RUD_MAX and
// used the boat's whole 35 deg.
#[test]
fn every_controller_keeps_the_rudder_within_rud_max() {
    use sailmpc::autopilot::{Autopilot, Mode};
    use sailmpc::model::{Boat, State, TrueWind};
    use sailmpc::protocol::mission::Mission;

    let mission =
        Mission::from_wpl(include_str!("../scenarios/four_point.waypoints")).expect("the mission");
    for kind in 0..4 {
        let mut params = sailmpc::default_params();
        params
            .apply_assignments(&[format!("CTRL_TYPE={kind}"), "RUD_MAX=20".to_string()])
            .expect("valid");
        let mut ap = Autopilot::new(Boat::fujin(), params);
        ap.set_mission(mission.clone());
        let home = ap.home().expect("home from the mission");
        ap.arm(true, false).expect("arm");
        ap.set_mode(Mode::Auto).expect("AUTO");
        // Heading away from the first waypoint (north-east of home): a hard turn is wanted.
        let state = State {
            heading: 200f64.to_radians(),
            surge: 2.0,
            ..State::default()
        };
        let wind = TrueWind::from_degrees(5.0, 270.0);
        for k in 0..5 {
            let d = ap.step(f64::from(k) * 0.5, &state, home.lat, home.lon, &wind);
            let u = d.input.expect("armed in AUTO");
            assert!(
                u.rudder.abs() <= 20f64.to_radians() + 1e-9,
                "CTRL_TYPE {kind}: rudder {} deg",
                u.rudder.to_degrees()
            );
        }
    }
}
