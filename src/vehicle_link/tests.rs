//! The vehicle link's settings and messages, without a socket.

use super::*;
use crate::link::Decoder;
use crate::protocol::servo::ServoMap as EmulatorServo;

#[test]
fn parameters_join_a_store_and_default_to_the_emulators_wiring() {
    let store = ParamStore::new(&[VEHICLE_LINK_PARAMS]).expect("table");
    assert_eq!(store.len(), 9);
    let c = ServoConfig::from_params(&store).expect("defaults");
    assert_eq!((c.rudder_channel, c.sail_channel), (1, 4));
    assert_eq!(c.mode, ServoMode::Script);
    assert_eq!(c.rudder, EmulatorServo::rudder());
    assert_eq!(c.sail, EmulatorServo::mainsail());
    let cfg = LinkConfig::from_params(&store, (1, 191), true).expect("cfg");
    assert_eq!(cfg.target_sysid, 1);
}

#[test]
fn pulses_are_the_exact_inverse_of_the_emulators_servos() {
    let c = ServoConfig::default();
    let (rud, sail) = (EmulatorServo::rudder(), EmulatorServo::mainsail());
    for deg in [-40.0, -35.0, -17.5, -5.0, 0.0, 0.01, 5.0, 20.0, 35.0] {
        let a = f64::to_radians(deg);
        let pwm = c.rudder_pwm(a);
        let back = rud.angle(f64::from(pwm)).to_degrees();
        assert!(
            (back - deg.clamp(-35.0, 35.0)).abs() <= 0.035 + 1e-9,
            "{deg}: {back}"
        );
    }
    assert_eq!(c.rudder_pwm(5f64.to_radians()), 1571);
    assert_eq!(c.rudder_pwm(0.0), 1500);
    for deg in [0.0, 9.0, 20.0, 45.0, 90.0, 100.0] {
        let pwm = c.sail_pwm(f64::to_radians(deg));
        let back = sail.angle(f64::from(pwm)).to_degrees();
        assert!(
            (back - deg.min(90.0)).abs() <= 0.045 + 1e-9,
            "{deg}: {back}"
        );
    }
    assert_eq!(c.sail_pwm(9f64.to_radians()), 1100);
}

#[test]
fn inconsistent_servo_settings_are_refused() {
    let mut store = ParamStore::new(&[VEHICLE_LINK_PARAMS]).expect("table");
    store.set("SERVO_SAIL_CH", 1.0).expect("in range");
    assert!(ServoConfig::from_params(&store).is_err());
    store.set("SERVO_SAIL_CH", 3.0).expect("in range");
    store.set("SERVO_RUD_TRIM", 2100.0).expect("in range");
    let err = ServoConfig::from_params(&store).unwrap_err().to_string();
    assert!(err.contains("SERVO_RUD_TRIM"), "{err}");
    store.set("SERVO_RUD_TRIM", 1500.0).expect("in range");
    store.set("SERVO_MODE", 1.0).expect("in range");
    let c = ServoConfig::from_params(&store).expect("ok");
    assert_eq!((c.sail_channel, c.mode), (3, ServoMode::RcOverride));
}

#[test]
fn rc_override_leaves_other_channels_alone() {
    let MavMessage::RC_CHANNELS_OVERRIDE(m) = rc_override((1, 1), &[(1, 1600), (4, 1200)]) else {
        unreachable!()
    };
    assert_eq!((m.chan1_raw, m.chan4_raw), (1600, 1200));
    assert_eq!(
        (m.chan2_raw, m.chan8_raw, m.chan9_raw),
        (u16::MAX, u16::MAX, 0)
    );
    assert_eq!((m.target_system, m.target_component), (1, 1));
}

#[test]
fn tlog_records_are_a_big_endian_time_then_the_frame() {
    let mut framer = Framer::new(1, 191);
    let frame = framer.frame(&heartbeat());
    let rec = crate::link::tlog::record(0x0102_0304_0506_0708, &frame);
    assert_eq!(&rec[..8], &[1, 2, 3, 4, 5, 6, 7, 8]);
    assert_eq!(&rec[8..], &frame[..]);
    let mut d = Decoder::new();
    d.push(&[0x55, 0x00]);
    d.push(&frame);
    let (h, m, bytes) = d.next_message_with_bytes().expect("frame");
    assert_eq!((h.system_id, h.component_id), (1, 191));
    assert_eq!(m, heartbeat());
    assert_eq!(bytes, frame, "raw bytes exactly as sent");
}

#[test]
fn the_refusal_text_says_what_to_change_and_fits_a_statustext() {
    let t = servo_refusal_text(16, MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
    assert!(t.contains("SERVO16_FUNCTION"), "{t}");
    assert!(t.len() <= 50, "{} bytes: {t}", t.len());
}
