//! Fuzz target: whatever the flight controller sends. The input's bytes (see `sailmpc_fuzz`)
//! go through the link's Decoder into the vehicle view (VehicleView::fold, which the vehicle link
//! calls for every message: ATTITUDE, GLOBAL_POSITION_INT, LOCAL_POSITION_NED, WIND,
//! NAMED_VALUE_FLOAT, HOME_POSITION, ...). After every frame: no panic, the vehicle clock never
//! runs backwards, and the state, true wind and apparent wind it yields are finite (heading in
//! [0, 2 pi), wind speed not negative). At the end, once a state, a position and the wind are
//! known, one control step of an armed autopilot sailing the four-point mission in AUTO, as
//! the control loop takes it: its input is finite and within the servos' travel.
#![no_main]

use std::f64::consts::TAU;

use libfuzzer_sys::fuzz_target;

use sailmpc::autopilot::Mode;
use sailmpc::guidance::geo::GeoOrigin;
use sailmpc::link::Frame;
use sailmpc::protocol::mission::Mission;
use sailmpc::vehicle_link::view::VehicleView;
use sailmpc_fuzz::{autopilot, check_input, for_each_frame, sender, VEHICLE_IDS};

/// SYSID_VEHICLE's default: the system the companion takes telemetry from.
const VEHICLE: u8 = 1;

fn check(view: &VehicleView) {
    if let Some(s) = view.state() {
        assert!(s.is_finite(), "state {s:?}");
        assert!((0.0..TAU).contains(&s.heading), "heading {}", s.heading);
        let t = view.state_time_ms();
        assert!(
            t.is_some_and(|t| t <= view.time_ms()),
            "state from the future: {t:?}"
        );
    }
    if let Some(w) = view.wind() {
        assert!(
            w.speed.is_finite() && w.speed >= 0.0 && w.from.is_finite(),
            "wind {w:?}"
        );
    }
    if let Some(a) = view.apparent_wind() {
        assert!(
            a.speed.is_finite() && a.angle.is_finite(),
            "apparent wind {a:?}"
        );
    }
    if let Some((lat, lon)) = view.lat_lon() {
        assert!(
            lat.abs() <= 90.0 && lon.abs() <= 180.0,
            "position {lat}, {lon}"
        );
    }
}

fuzz_target!(|data: &[u8]| {
    let mut view = VehicleView::new(VEHICLE);
    for_each_frame(data, VEHICLE_IDS, |frame| {
        if let Frame::Message(h, m, _) = frame {
            let before = view.time_ms();
            view.fold(sender(&h), &m);
            assert!(view.time_ms() >= before, "the vehicle clock ran backwards");
            check(&view);
        }
    });
    let (Some(state), Some((lat, lon)), Some(wind)) = (view.state(), view.lat_lon(), view.wind())
    else {
        return;
    };
    // As `sim --auto` starts it: the mission loaded, home here, armed, AUTO.
    let mission = match Mission::from_wpl(include_str!("../../scenarios/four_point.waypoints")) {
        Ok(m) => m,
        Err(e) => panic!("scenarios/four_point.waypoints: {e}"),
    };
    let mut ap = autopilot();
    ap.set_mission(mission);
    let (lat, lon) = (lat.to_radians(), lon.to_radians());
    if ap.home().is_none() {
        ap.set_home(GeoOrigin { lat, lon });
    }
    let started = ap.arm(true, false).and(ap.set_mode(Mode::Auto));
    assert!(started.is_ok(), "could not start: {started:?}");
    let t = view.time_ms() as f64 / 1000.0;
    let d = ap.step(t, &state, lat, lon, &wind);
    if let Some(u) = d.input {
        check_input(&ap, u);
    }
});
