//! The autopilot's modes, mission execution and checkpoints, sailed on the model.

use super::*;
use crate::guidance::geo::to_deg_e7;
use crate::guidance::SailEvent;
use crate::model::rk4_step;
use mavlink::dialects::ardupilotmega::MavFrame;

const HOME: (f64, f64) = (36.0664, 120.37);

fn origin() -> GeoOrigin {
    GeoOrigin::from_degrees(HOME.0, HOME.1)
}

fn item(seq: u16, command: MavCmd, north: f64, east: f64) -> MissionItem {
    let (lat, lon) = origin().to_global(north, east);
    let mut it = MissionItem::waypoint(seq, to_deg_e7(lat), to_deg_e7(lon));
    it.command = command;
    it.frame = MavFrame::MAV_FRAME_GLOBAL;
    it
}

/// The paper's four points as a mission, with home at the origin.
fn four_point() -> Mission {
    let wp = MavCmd::MAV_CMD_NAV_WAYPOINT;
    Mission::new(vec![
        item(0, wp, 0.0, 0.0),
        item(1, wp, 100.0, 100.0),
        item(2, wp, 200.0, 0.0),
        item(3, wp, 100.0, -100.0),
        item(4, wp, 0.0, 0.0),
    ])
}

fn autopilot() -> Autopilot {
    Autopilot::new(Boat::fujin(), crate::default_params())
}

/// One control period of the log: time, the boat before the step, the decision.
type Period = (f64, State, Decision);

/// Sails the model under the autopilot for `duration` s, one entry per control period.
fn sail(ap: &mut Autopilot, start: State, wind: TrueWind, duration: f64) -> Vec<Period> {
    let boat = Boat::fujin();
    let (mut s, mut log) = (start, Vec::new());
    let mut input = Input::default();
    for k in 0..(duration / 0.5) as usize {
        let t = k as f64 * 0.5;
        let (lat, lon) = origin().to_global(s.north, s.east);
        let d = ap.step(t, &s, lat, lon, &wind);
        if let Some(u) = d.input {
            input = u;
        }
        log.push((t, s, d));
        for _ in 0..25 {
            s = rk4_step(&boat, &s, &input, &wind, 0.02);
        }
    }
    log
}

fn events(log: &[Period]) -> Vec<(f64, State, Event)> {
    log.iter()
        .flat_map(|(t, s, d)| d.events.iter().map(move |e| (*t, *s, e.clone())))
        .collect()
}

/// Where the boat was when RTL or GUIDED declared its arrival.
fn arrival(log: &[Period]) -> State {
    events(log)
        .into_iter()
        .find(|(_, _, e)| *e == Event::Arrived)
        .map(|(_, s, _)| s)
        .expect("arrives")
}

fn reached(log: &[Period]) -> Vec<u16> {
    events(log)
        .into_iter()
        .filter_map(|(_, _, e)| {
            if let Event::ItemReached(s) = e {
                Some(s)
            } else {
                None
            }
        })
        .collect()
}

#[test]
fn auto_sails_the_four_point_mission_in_order_and_then_holds() {
    let mut ap = autopilot();
    ap.set_mission(four_point());
    assert_eq!(ap.progress(), Progress::NotStarted);
    ap.arm(true, false).expect("home came from the mission");
    ap.set_mode(Mode::Auto).expect("mission loaded");
    let start = State {
        heading: 315f64.to_radians(),
        surge: 2.0,
        ..Default::default()
    };
    let log = sail(&mut ap, start, TrueWind::from_degrees(3.0, 270.0), 450.0);
    assert_eq!(reached(&log), vec![1, 2, 3, 4]);
    let (_, at_end, _) = events(&log)
        .into_iter()
        .find(|(_, _, e)| *e == Event::MissionComplete)
        .expect("completes");
    assert!(
        at_end.north.hypot(at_end.east) <= 10.5,
        "completes at home: {at_end:?}"
    );
    assert_eq!(ap.progress(), Progress::Complete);
    // After completion: HOLD behaviour, sail fully out and rudder centred.
    let last = log
        .last()
        .and_then(|(_, _, d)| d.input)
        .expect("armed: commands");
    assert!((last.sail.to_degrees() - 90.0).abs() < 1e-9 && last.rudder == 0.0);
}

#[test]
fn disarmed_or_manual_commands_nothing_and_auto_needs_a_mission() {
    let mut ap = autopilot();
    assert_eq!(ap.set_mode(Mode::Auto), Err("no mission loaded"));
    let s = State {
        surge: 2.0,
        ..Default::default()
    };
    let (lat, lon) = origin().to_global(0.0, 0.0);
    assert_eq!(
        ap.step(0.0, &s, lat, lon, &TrueWind::default()).input,
        None,
        "disarmed"
    );
    ap.arm(true, false).expect("the first step set home");
    ap.set_mode(Mode::Manual).expect("manual");
    let d = ap.step(0.5, &s, lat, lon, &TrueWind::default());
    assert_eq!(d.input, None, "manual");
    assert_eq!(
        d.events,
        vec![Event::Armed(true), Event::ModeChanged(Mode::Manual)]
    );
    ap.set_mode(Mode::Hold).expect("hold");
    let d = ap.step(1.0, &s, lat, lon, &TrueWind::default());
    assert_eq!(
        d.input.map(|u| (u.sail.to_degrees().round(), u.rudder)),
        Some((90.0, 0.0))
    );
    assert_eq!(d.events, vec![Event::ModeChanged(Mode::Hold)]);
}

#[test]
fn arming_needs_a_fix_unless_forced() {
    let mut ap = autopilot();
    assert_eq!(ap.arm(true, false), Err("no position fix yet"));
    assert!(ap.arm(true, true).is_ok() && ap.armed());
}

#[test]
fn rtl_sails_home() {
    let mut ap = autopilot();
    ap.set_home(origin());
    ap.arm(true, false).expect("home set");
    ap.set_mode(Mode::Rtl).expect("home known");
    let start = State {
        north: 120.0,
        east: 60.0,
        heading: 200f64.to_radians(),
        surge: 2.0,
        ..Default::default()
    };
    let log = sail(&mut ap, start, TrueWind::from_degrees(4.0, 90.0), 300.0);
    let at = arrival(&log);
    assert!(at.north.hypot(at.east) <= 10.5, "{at:?}");
}

#[test]
fn a_loitering_boat_blown_downwind_beats_back_to_its_point() {
    let mut ap = autopilot();
    ap.set_home(origin());
    ap.arm(true, false).expect("home set");
    // Loiter at the origin; the boat is 60 m downwind of it (wind from the north), past
    // LOIT_RADIUS, and must beat back.
    ap.set_mode(Mode::Loiter).expect("loiter");
    let at_start = State {
        heading: 45f64.to_radians(),
        surge: 2.0,
        ..Default::default()
    };
    // The first period fixes the loiter point where the boat is; then it is blown away.
    let (lat, lon) = origin().to_global(0.0, 0.0);
    ap.step(0.0, &at_start, lat, lon, &TrueWind::from_degrees(5.0, 0.0));
    let start = State {
        north: -60.0,
        ..at_start
    };
    let log = sail(&mut ap, start, TrueWind::from_degrees(5.0, 0.0), 300.0);
    let tacks = events(&log)
        .iter()
        .filter(|(_, _, e)| matches!(e, Event::Sail(SailEvent::Turn { upwind: true, .. })))
        .count();
    let closest = log
        .iter()
        .map(|(_, s, _)| s.north.hypot(s.east))
        .fold(f64::MAX, f64::min);
    assert!(closest <= 10.5, "closest {closest:.1} m, {tacks} tacks");
    assert!(tacks >= 1, "a dead beat back needs a tack");
    // Along the return leg (due north) the beat stays inside the corridor.
    let widest = log
        .iter()
        .take_while(|(_, s, _)| s.north.hypot(s.east) > 10.5)
        .map(|(_, s, _)| s.east.abs())
        .fold(0.0, f64::max);
    assert!(widest <= 25.0, "{widest:.1} m off the return line");
}

#[test]
fn guided_goes_to_the_commanded_point() {
    let mut ap = autopilot();
    ap.set_home(origin());
    ap.arm(true, false).expect("armed");
    let (lat, lon) = origin().to_global(-80.0, 80.0);
    ap.set_guided_target(to_deg_e7(lat), to_deg_e7(lon))
        .expect("home known");
    assert_eq!(ap.mode(), Mode::Guided);
    let start = State {
        heading: 135f64.to_radians(),
        surge: 2.0,
        ..Default::default()
    };
    let log = sail(&mut ap, start, TrueWind::from_degrees(4.0, 45.0), 200.0);
    let at = arrival(&log);
    assert!((at.north + 80.0).hypot(at.east - 80.0) <= 10.5, "{at:?}");
}

#[test]
fn a_reset_starts_a_paused_mission_over_from_the_item() {
    let mut ap = autopilot();
    ap.set_mission(four_point());
    ap.arm(true, false).expect("home from the mission");
    ap.set_mode(Mode::Auto).expect("mission loaded");
    let s = State::default();
    let (lat, lon) = origin().to_global(0.0, 0.0);
    ap.step(0.0, &s, lat, lon, &TrueWind::default());
    assert_eq!(ap.progress(), Progress::Active);
    ap.set_mode(Mode::Hold).expect("hold");
    ap.step(0.5, &s, lat, lon, &TrueWind::default());
    assert_eq!(ap.progress(), Progress::Paused);
    ap.set_current_item(3, false).expect("exists");
    assert_eq!((ap.current_item(), ap.progress()), (3, Progress::Paused));
    ap.set_current_item(2, true).expect("exists");
    assert_eq!(
        (ap.current_item(), ap.progress()),
        (2, Progress::NotStarted)
    );
    assert!(ap.set_current_item(9, true).is_err());
}

#[test]
fn reposition_switches_to_guided_only_when_allowed() {
    let mut ap = autopilot();
    ap.set_home(origin());
    let (lat, lon) = origin().to_global(50.0, 0.0);
    let (lat, lon) = (to_deg_e7(lat), to_deg_e7(lon));
    assert!(ap.reposition(lat, lon, false).is_err());
    assert_eq!(ap.mode(), Mode::Hold);
    ap.reposition(lat, lon, true).expect("allowed");
    assert_eq!(ap.mode(), Mode::Guided);
    ap.reposition(lat, lon, false).expect("already GUIDED");
}

/// A mission item without a location (do-commands, delays, jumps).
fn command(seq: u16, command: MavCmd, param1: f32, param2: f32) -> MissionItem {
    MissionItem {
        param1,
        param2,
        x: 0,
        y: 0,
        frame: MavFrame::MAV_FRAME_MISSION,
        ..item(seq, command, 0.0, 0.0)
    }
}

fn armed_in_auto(mission: Mission) -> Autopilot {
    let mut ap = autopilot();
    ap.set_mission(mission);
    ap.arm(true, false).expect("home from the mission");
    ap.set_mode(Mode::Auto).expect("mission loaded");
    ap
}

/// Heading north at 2 m/s, wind 3 m/s from the west: north-south legs are beam reaches.
fn reaching(ap: &mut Autopilot, duration: f64) -> Vec<Period> {
    let start = State {
        surge: 2.0,
        ..Default::default()
    };
    sail(ap, start, TrueWind::from_degrees(3.0, 270.0), duration)
}

#[test]
fn do_commands_are_passed_and_a_jump_repeats_its_loop_as_ardupilot_counts() {
    let wp = MavCmd::MAV_CMD_NAV_WAYPOINT;
    let mut ap = armed_in_auto(Mission::new(vec![
        item(0, wp, 0.0, 0.0),
        item(1, wp, 80.0, 0.0),
        command(2, MavCmd::MAV_CMD_DO_CHANGE_SPEED, 1.0, 1.5),
        item(3, wp, 0.0, 5.0),
        // Back to 1 once more, then on to 5.
        command(4, MavCmd::MAV_CMD_DO_JUMP, 1.0, 1.0),
        item(5, wp, 40.0, 0.0),
    ]));
    let log = reaching(&mut ap, 500.0);
    assert_eq!(reached(&log), vec![1, 3, 1, 3, 5]);
    assert_eq!(ap.progress(), Progress::Complete);
    let currents: Vec<u16> = events(&log)
        .into_iter()
        .filter_map(|(_, _, e)| match e {
            Event::CurrentItem(s) => Some(s),
            _ => None,
        })
        .collect();
    assert_eq!(
        currents,
        vec![3, 1, 3, 5],
        "the do-command and the jump are never current"
    );
}

#[test]
fn loiter_time_and_nav_delay_hold_station_for_their_time_then_go_on() {
    let wp = MavCmd::MAV_CMD_NAV_WAYPOINT;
    let mut loiter = item(1, MavCmd::MAV_CMD_NAV_LOITER_TIME, 60.0, 0.0);
    loiter.param1 = 30.0;
    let mut ap = armed_in_auto(Mission::new(vec![
        item(0, wp, 0.0, 0.0),
        loiter,
        command(2, MavCmd::MAV_CMD_NAV_DELAY, 20.0, -1.0),
        item(3, wp, 0.0, 0.0),
    ]));
    let log = reaching(&mut ap, 300.0);
    let at = |want: &Event| {
        events(&log)
            .into_iter()
            .find(|(_, _, e)| e == want)
            .map(|(t, s, _)| (t, s))
            .unwrap_or_else(|| panic!("no {want:?}"))
    };
    let (arrived_1, _) = at(&Event::Holding {
        seq: 1,
        seconds: 30.0,
    });
    let (reached_1, _) = at(&Event::ItemReached(1));
    let (delay_start, _) = at(&Event::CurrentItem(2));
    let (delay_end, _) = at(&Event::CurrentItem(3));
    // Reached once the hold is over, as ArduPilot reports it; the hold counts from the
    // period after the arrival.
    assert_eq!(reached_1, delay_start);
    let hold = delay_start - arrived_1;
    assert!((30.0..=31.0).contains(&hold), "held {hold} s");
    let delay = delay_end - delay_start;
    assert!((20.0..=21.0).contains(&delay), "delayed {delay} s");
    assert_eq!(reached(&log), vec![1, 2, 3]);
    // Meanwhile the boat keeps station near the loiter point (LOIT_RADIUS 20 m, plus the
    // way it takes to turn back).
    let widest = log
        .iter()
        .filter(|(t, _, _)| (arrived_1..delay_start).contains(t))
        .map(|(_, s, _)| (s.north - 60.0).hypot(s.east))
        .fold(0.0, f64::max);
    assert!(widest <= 40.0, "{widest:.1} m from the loiter point");
}

#[test]
fn set_current_skips_ahead() {
    let mut ap = autopilot();
    ap.set_mission(four_point());
    assert!(ap.set_current(5).is_err() && ap.set_current(0).is_err());
    ap.set_current(3).expect("exists");
    ap.arm(true, false).expect("armed");
    ap.set_mode(Mode::Auto).expect("auto");
    let start = State {
        heading: 315f64.to_radians(),
        surge: 2.0,
        ..Default::default()
    };
    let log = sail(&mut ap, start, TrueWind::from_degrees(3.0, 270.0), 400.0);
    assert_eq!(reached(&log), vec![3, 4]);
}

// The sequencing the experiments' waypoint tracker had, now the autopilot's (the one sequencer
// of the flight controller, the companion, the experiments and the sweep).

/// From the origin to (100, 100) with the default radius, then (200, 0) with a 5 m radius.
fn square() -> Autopilot {
    let wp = MavCmd::MAV_CMD_NAV_WAYPOINT;
    let mut last = item(2, wp, 200.0, 0.0);
    last.param2 = 5.0;
    let mut ap = armed_in_auto(Mission::new(vec![
        item(0, wp, 0.0, 0.0),
        item(1, wp, 100.0, 100.0),
        last,
    ]));
    // Home at the origin itself (not its degE7 neighbour), so the origin is (0, 0) exactly.
    ap.set_home(origin());
    // The first leg starts where the boat is at the first step.
    at(&mut ap, 0.0, 0.0, 0.0);
    ap
}

/// One step at time `t` with the boat at `north`, `east`, in a calm: no sailing guidance,
/// plain LOS.
fn at(ap: &mut Autopilot, t: f64, north: f64, east: f64) -> Decision {
    let state = State {
        north,
        east,
        ..Default::default()
    };
    let (lat, lon) = origin().to_global(north, east);
    ap.step(t, &state, lat, lon, &TrueWind::from_degrees(0.0, 0.0))
}

/// Where mission item `seq` is in the local frame (its degE7 position, to the centimetre).
fn mark(ap: &Autopilot, seq: u16) -> Point {
    let it = ap.item(seq).expect("item");
    ap.local(it.x, it.y).expect("home")
}

/// The LOS heading (Fossen's) for a boat at `p` on the leg `from` -> `to`, deg.
fn los_deg(from: Point, to: Point, p: Point) -> f64 {
    let pos = Leg { from, to }.locate(&p);
    let lookahead = crate::guidance::LOS_LOOKAHEAD.default_value();
    crate::model::wrap_2pi(pos.course - (pos.cross_track / lookahead).atan()).to_degrees()
}

fn heading_deg(d: &Decision) -> f64 {
    d.nav.expect("steering").heading_ref.to_degrees()
}

#[test]
fn switches_inside_the_acceptance_radius() {
    let mut ap = square();
    let d = at(&mut ap, 0.5, 50.0, 50.0);
    assert_eq!((ap.current_item(), reached_now(&d)), (1, None));
    // At the position the autopilot has from the fix (lat/lon and back: within a nanometre).
    let expected = los_deg(Point::new(0.0, 0.0), mark(&ap, 1), ap.position);
    assert!((heading_deg(&d) - expected).abs() < 1e-9);
    // The degE7 waypoint is within a centimetre of (100, 100): the leg's course is 45 deg.
    assert!((heading_deg(&d) - 45.0).abs() < 1e-2, "{}", heading_deg(&d));
    let d = at(&mut ap, 1.0, 93.0, 93.0);
    assert_eq!((ap.current_item(), reached_now(&d)), (2, Some(1)));
    // On the new leg (course 315) the boat is 9.9 m left of the line: LOS steers right of it.
    let expected = los_deg(mark(&ap, 1), mark(&ap, 2), ap.position);
    assert!(
        (heading_deg(&d) - expected).abs() < 1e-6,
        "{}",
        heading_deg(&d)
    );
    let paper = 315.0 + (7.0 * 2f64.sqrt() / 20.0).atan().to_degrees();
    assert!((expected - paper).abs() < 1e-2, "{expected} {paper}");
}

#[test]
fn per_waypoint_radius_and_completion() {
    let mut ap = square();
    at(&mut ap, 0.5, 100.0, 100.0);
    // 6 m short of the second waypoint, whose radius is 5 m: not yet.
    assert_eq!(reached_now(&at(&mut ap, 1.0, 195.76, 4.24)), None);
    let d = at(&mut ap, 1.5, 198.0, 2.0);
    assert_eq!(reached_now(&d), Some(2));
    assert!(d.events.contains(&Event::MissionComplete));
    assert_eq!(ap.progress(), Progress::Complete);
    // Complete: nothing left to steer for, and no arrival again.
    let d = at(&mut ap, 2.0, 198.0, 2.0);
    assert!(d.nav.is_none() && reached_now(&d).is_none(), "{d:?}");
}

#[test]
fn passing_the_waypoint_abeam_counts_as_reached() {
    let mut ap = square();
    // 20 m to the side of waypoint 1 but past the line square to the leg through it.
    let d = at(&mut ap, 0.5, 115.0, 86.0);
    assert_eq!(reached_now(&d), Some(1));
}

/// The item this step reached, if any.
fn reached_now(d: &Decision) -> Option<u16> {
    d.events.iter().find_map(|e| match e {
        Event::ItemReached(s) => Some(*s),
        _ => None,
    })
}
