//! The vehicle view against the emulator's telemetry: round trips, home, wind, nonsense, the clock.

use super::*;
use crate::model::wrap_pi;
use crate::physics::sensors::{GeoOrigin, Noise, Sensors};
use crate::physics::streams::Stream;
use crate::physics::telemetry::{self, Truth};
use crate::protocol::named_value::named_float;
use mavlink::dialects::ardupilotmega::{ATTITUDE_DATA, GLOBAL_POSITION_INT_DATA, WIND_DATA};

const FC: (u8, u8) = (1, 1);

fn truth(state: State, t_us: u64) -> Truth {
    Truth {
        t_us,
        state,
        wind: TrueWind::from_degrees(6.0, 200.0),
        outputs: Truth::stock_outputs(1600, 1300),
        epoch_unix_us: 1_700_000_000_000_000,
    }
}

fn feed(view: &mut VehicleView, truth: &Truth, origin: &GeoOrigin, streams: &[Stream]) {
    let mut sensors = Sensors::new(0, Noise::default());
    for &s in streams {
        for m in telemetry::messages(s, truth, origin, &mut sensors) {
            view.fold(FC, &m);
        }
    }
}

fn states() -> Vec<State> {
    let mut out = Vec::new();
    for (k, heading_deg) in [0.0, 45.0, 90.0, 179.0, 181.0, 270.0, 359.9]
        .iter()
        .enumerate()
    {
        let k = k as f64;
        out.push(State {
            north: 120.0 - 37.0 * k,
            east: -80.0 + 23.5 * k,
            heading: f64::to_radians(*heading_deg),
            heel: (-15.0 + 5.0 * k).to_radians(),
            surge: 0.5 + 0.4 * k,
            sway: 0.3 - 0.1 * k,
            yaw_rate: 0.05 * (k - 3.0),
            roll_rate: -0.02 * (k - 2.0),
        });
    }
    out
}

fn assert_close(a: &State, b: &State, pos: f64, vel: f64) {
    let ang = 1e-5;
    assert!((a.north - b.north).abs() < pos, "north {a:?} vs {b:?}");
    assert!((a.east - b.east).abs() < pos, "east {a:?} vs {b:?}");
    assert!(
        wrap_pi(a.heading - b.heading).abs() < ang,
        "heading {a:?} vs {b:?}"
    );
    assert!((0.0..std::f64::consts::TAU).contains(&a.heading));
    assert!((a.heel - b.heel).abs() < ang, "heel");
    assert!((a.surge - b.surge).abs() < vel, "surge {a:?} vs {b:?}");
    assert!((a.sway - b.sway).abs() < vel, "sway {a:?} vs {b:?}");
    assert!((a.yaw_rate - b.yaw_rate).abs() < ang, "yaw rate");
    assert!((a.roll_rate - b.roll_rate).abs() < ang, "roll rate");
}

#[test]
fn emulator_telemetry_round_trips_through_local_position() {
    let origin = GeoOrigin::from_degrees(36.0664, 120.37);
    for (k, s) in states().into_iter().enumerate() {
        let mut view = VehicleView::new(1);
        assert_eq!(view.state(), None);
        let t = truth(s, 1_000_000 + k as u64 * 100_000);
        feed(&mut view, &t, &origin, &[Stream::Attitude]);
        assert_eq!(view.state(), None, "attitude alone is not a state");
        feed(
            &mut view,
            &t,
            &origin,
            &[Stream::LocalPositionNed, Stream::Wind, Stream::AppWind],
        );
        let got = view.state().expect("state");
        assert_close(&got, &s, 1e-3, 1e-3);
        assert_eq!(view.time_ms(), t.t_us / 1000);
        assert_eq!(view.state_time_ms(), Some(t.t_us / 1000));
        let aw = view.apparent_wind().expect("apparent wind");
        let want = crate::model::apparent_wind(&s, &t.wind);
        assert!((aw.speed - want.speed).abs() < 1e-4);
        assert!(wrap_pi(aw.angle - want.angle).abs() < 1e-5);
    }
}

#[test]
fn emulator_telemetry_round_trips_through_latitude_and_longitude() {
    let origin = GeoOrigin::from_degrees(-35.363261, 149.16523);
    for s in states() {
        let mut view = VehicleView::new(0);
        let t = truth(s, 5_000_000);
        view.fold(FC, &telemetry::home_position(&origin, t.t_us));
        feed(
            &mut view,
            &t,
            &origin,
            &[
                Stream::Attitude,
                Stream::GlobalPositionInt,
                Stream::SystemTime,
            ],
        );
        let got = view.state().expect("state");
        // degE7 is about 1 cm and velocities are whole cm/s.
        assert_close(&got, &s, 0.015, 0.01);
        let (lat, lon) = view.lat_lon().expect("fix");
        let (lat_r, lon_r) = origin.to_global(s.north, s.east);
        assert!((lat - lat_r.to_degrees()).abs() < 1e-7);
        assert!((lon - lon_r.to_degrees()).abs() < 1e-7);
        assert_eq!(
            view.home_point().map(|h| h.source),
            Some(HomeSource::HomePosition)
        );
        assert_eq!(
            view.system_time_unix_us().map(|s| s.value),
            Some(t.epoch_unix_us + t.t_us)
        );
    }
}

#[test]
fn the_first_fix_is_home_until_home_position_arrives() {
    let origin = GeoOrigin::from_degrees(60.0, 10.0);
    let s = State {
        north: 500.0,
        east: -300.0,
        ..Default::default()
    };
    let mut view = VehicleView::new(1);
    feed(
        &mut view,
        &truth(s, 1000),
        &origin,
        &[Stream::Attitude, Stream::GlobalPositionInt],
    );
    let first = view.state().expect("state");
    assert!(first.north.abs() < 1e-9 && first.east.abs() < 1e-9);
    assert_eq!(
        view.home_point().map(|h| h.source),
        Some(HomeSource::FirstFix)
    );
    view.fold(FC, &telemetry::home_position(&origin, 2000));
    let again = view.state().expect("state");
    assert!((again.north - 500.0).abs() < 0.02 && (again.east + 300.0).abs() < 0.02);
    let (lat, lon) = view.home().expect("home");
    assert!((lat - 60.0).abs() < 1e-9 && (lon - 10.0).abs() < 1e-9);
}

#[test]
fn wind_is_where_it_comes_from() {
    let mut view = VehicleView::new(1);
    let wind = |direction, speed| {
        MavMessage::WIND(WIND_DATA {
            direction,
            speed,
            speed_z: 0.0,
        })
    };
    assert!(view.fold(FC, &wind(270.0, 8.0)));
    let w = view.wind().expect("wind");
    assert!((w.from.to_degrees() - 270.0).abs() < 1e-9 && w.speed == 8.0);
    // From the west, the air moves east.
    let (vn, ve) = w.velocity_ned();
    assert!(vn.abs() < 1e-9 && (ve - 8.0).abs() < 1e-9);
    view.fold(FC, &wind(-90.0, 3.0));
    assert!((view.wind().expect("wind").from.to_degrees() - 270.0).abs() < 1e-9);
    view.fold(FC, &wind(360.0, 3.0));
    assert_eq!(view.wind().expect("wind").from, 0.0);
    assert_eq!(view.rejected(), 0);
}

#[test]
fn a_vane_without_a_speed_sensor_gives_the_true_wind_from_the_apparent() {
    // ArduPilot with WNDVN_SPEED_TYPE 0: WIND says 0 m/s; AppWndSpd/AppWndDir still come.
    let origin = GeoOrigin::from_degrees(36.0664, 120.37);
    let s = states()[2];
    let t = truth(s, 2_000_000);
    let mut view = VehicleView::new(1);
    feed(
        &mut view,
        &t,
        &origin,
        &[Stream::Attitude, Stream::LocalPositionNed],
    );
    let calm = MavMessage::WIND(WIND_DATA {
        direction: 200.0,
        speed: 0.0,
        speed_z: 0.0,
    });
    view.fold(FC, &calm);
    assert_eq!(view.wind(), None, "a speed of 0 is no reading");
    feed(&mut view, &t, &origin, &[Stream::AppWind]);
    let (w, source, _) = view
        .wind_with_source()
        .expect("wind from the apparent wind");
    assert_eq!(source, WindSource::Apparent);
    assert!((w.speed - 6.0).abs() < 1e-3, "{w:?}");
    assert!(wrap_pi(w.from - 200f64.to_radians()).abs() < 1e-4, "{w:?}");
    // With a speed sensor, WIND wins.
    view.fold(
        FC,
        &MavMessage::WIND(WIND_DATA {
            direction: 90.0,
            speed: 4.0,
            speed_z: 0.0,
        }),
    );
    assert_eq!(
        view.wind_with_source().map(|w| w.1),
        Some(WindSource::Sensor)
    );
    assert_eq!(view.wind().map(|w| w.speed), Some(4.0));
}

#[test]
fn nonsense_is_discarded_and_counted() {
    let mut view = VehicleView::new(1);
    let att = |roll: f32| {
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: 100,
            roll,
            ..Default::default()
        })
    };
    assert!(!view.fold(FC, &att(f32::NAN)));
    assert_eq!(view.attitude(), None);
    let gpi = |lat: i32| {
        MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms: 100,
            lat,
            lon: 100_000_000,
            ..Default::default()
        })
    };
    // degE7 in an i32 reaches 214.7 deg, so "900 deg" cannot be sent; these are as absurd.
    assert!(!view.fold(FC, &gpi(i32::MAX)));
    assert!(!view.fold(FC, &gpi(-910_000_000)));
    assert_eq!(view.home(), None, "a bad fix is not home");
    let wind = MavMessage::WIND(WIND_DATA {
        direction: 90.0,
        speed: -5.0,
        speed_z: 0.0,
    });
    assert!(!view.fold(FC, &wind));
    assert!(!view.fold(FC, &named_float(100, "AppWndSpd", 500.0)));
    assert_eq!(view.rejected(), 5);
    assert!(view.last_rejection().expect("why").contains("AppWndSpd"));
    assert_eq!((view.wind(), view.apparent_wind()), (None, None));
    // Good values still go in; another system or component is not the vehicle.
    assert!(view.fold(FC, &att(0.1)));
    assert!(!view.fold((2, 1), &att(0.2)));
    assert!(!view.fold((1, 191), &att(0.2)));
    assert!((view.attitude().expect("att").value.roll - 0.1).abs() < 1e-7);
    assert_eq!(view.rejected(), 5);
}

#[test]
fn the_clock_is_monotonic_across_wraps_late_messages_and_reboots() {
    let mut c = VehicleClock::new();
    assert!(!c.started());
    let near = u32::MAX - 50;
    assert_eq!(c.observe(near), u64::from(near));
    assert_eq!(
        c.observe(near - 100),
        u64::from(near) - 100,
        "a late message keeps its own time"
    );
    assert_eq!(c.now_ms(), u64::from(near));
    assert_eq!(c.observe(49), (1u64 << 32) + 49, "wraps forward");
    assert_eq!(
        c.observe(u32::MAX - 10),
        (1u64 << 32) - 11,
        "late, before the wrap"
    );
    assert_eq!(c.now_ms(), (1u64 << 32) + 49);
    c.observe(60_000);
    let before = c.now_ms();
    assert_eq!(
        c.observe(5),
        before + 1,
        "a reboot never runs the clock back"
    );
    assert_eq!(c.reboots(), 1);
    assert_eq!(c.observe(105), before + 101);
}

#[test]
fn a_late_message_does_not_overwrite_a_newer_one() {
    let mut view = VehicleView::new(1);
    let att = |t: u32, roll: f32| {
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: t,
            roll,
            ..Default::default()
        })
    };
    assert!(view.fold(FC, &att(2000, 0.2)));
    assert!(!view.fold(FC, &att(1900, 0.1)));
    let a = view.attitude().expect("att");
    assert_eq!(a.time_ms, 2000);
    assert_eq!(a.age_ms(2500), 500);
}
