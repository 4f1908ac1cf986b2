//! Sailing guidance in the closed loop (issue 7): a mark 300 m dead upwind is reached by
//! tacking inside the SAIL_XTRACK_MAX corridor with every tack round within SAIL_TACK_TMAX, for
//! every controller and from light air to a strong breeze; a boat started head to wind gets
//! out of irons; a course change through dead downwind (a gybe) is flown; and without the
//! sailing guidance the upwind mark is never reached (so the first test can fail).

use sailmpc::control::ControllerKind;
use sailmpc::experiment::{self, Run};
use sailmpc::guidance::{SailingStats, SAIL_TACK_TMAX, SAIL_XTRACK_MAX};
use sailmpc::params::ParamStore;
use sailmpc::scenario::Scenario;

/// scenarios/upwind.toml with the wind speed, start heading and start speed replaced.
fn upwind(wind: f64, heading_deg: f64, surge: f64) -> Scenario {
    let text = std::fs::read_to_string("scenarios/upwind.toml").expect("scenarios/upwind.toml");
    let text = text
        .replace(
            "speed = 5.0, from_deg = 0.0",
            &format!("speed = {wind:.1}, from_deg = 0.0"),
        )
        .replace(
            "heading_deg = 45.0",
            &format!("heading_deg = {heading_deg:.1}"),
        )
        .replace("surge_m_s = 2.0", &format!("surge_m_s = {surge:.1}"));
    Scenario::from_toml(&text, "scenarios/upwind.toml".as_ref()).expect("scenario")
}

struct Outcome {
    run: Run,
    stats: SailingStats,
    max_xtrack: f64,
    max_heel_deg: f64,
}

fn sail(scenario: &Scenario, kind: ControllerKind, params: &ParamStore) -> Outcome {
    let (run, stats) = experiment::run_with_stats(scenario, kind, params, &mut |_| {});
    let max_xtrack = run
        .series
        .samples
        .iter()
        .filter_map(|s| s.notes.cross_track)
        .fold(0.0, |m: f64, x| m.max(x.abs()));
    let max_heel_deg = run
        .series
        .samples
        .iter()
        .fold(0.0, |m: f64, s| m.max(s.state.heel.abs()))
        .to_degrees();
    Outcome {
        run,
        stats,
        max_xtrack,
        max_heel_deg,
    }
}

#[test]
fn a_mark_dead_upwind_is_reached_by_tacking_inside_the_corridor() {
    let params = sailmpc::default_params();
    let corridor = params.read(&SAIL_XTRACK_MAX);
    let tack_limit = params.read(&SAIL_TACK_TMAX);
    for wind in [2.0, 5.0, 11.0] {
        let scenario = upwind(wind, 45.0, 2.0);
        for kind in ControllerKind::ALL {
            let o = sail(&scenario, kind, &params);
            let what = format!("{} in {wind} m/s: {:?}", kind.slug(), o.stats);
            println!(
                "{what}, arrived {:?} s, max |xtrack| {:.1} m, max heel {:.1} deg",
                o.run.arrivals.first().map(|a| a.t),
                o.max_xtrack,
                o.max_heel_deg
            );
            assert_eq!(o.run.arrivals.len(), 1, "{what}: never arrived");
            assert!(o.stats.tacks >= 2, "{what}: a beat needs tacks");
            assert_eq!(o.stats.irons, 0, "{what}");
            assert!(o.stats.longest_turn_s < tack_limit, "{what}");
            assert!(o.max_xtrack <= corridor, "{what}: left the corridor");
        }
    }
}

#[test]
fn the_collaborative_mpc_holds_the_heel_limit_where_separation_does_not() {
    let params = sailmpc::default_params();
    let scenario = upwind(11.0, 45.0, 2.0);
    let collab = sail(&scenario, ControllerKind::Collaborative, &params);
    let separated = sail(&scenario, ControllerKind::Separated, &params);
    // SAIL_HEEL_MAX is 15 deg; the MPC steers roll toward it, so it may pass it briefly.
    assert!(
        collab.max_heel_deg < 18.0,
        "collaborative {:.1}",
        collab.max_heel_deg
    );
    assert!(
        separated.max_heel_deg > 30.0,
        "separated {:.1}",
        separated.max_heel_deg
    );
}

#[test]
fn without_sailing_guidance_the_upwind_mark_is_not_reached() {
    let mut params = sailmpc::default_params();
    params
        .apply_assignments(&["SAIL_TACKING=0".into()])
        .expect("param");
    let o = sail(
        &upwind(5.0, 45.0, 2.0),
        ControllerKind::Collaborative,
        &params,
    );
    assert!(o.run.arrivals.is_empty(), "{:?}", o.run.arrivals);
}

#[test]
fn a_boat_started_head_to_wind_gets_out_of_irons_and_arrives() {
    let params = sailmpc::default_params();
    for kind in [ControllerKind::Collaborative, ControllerKind::ArduPilot] {
        let o = sail(&upwind(5.0, 0.0, 0.0), kind, &params);
        let what = format!("{}: {:?}", kind.slug(), o.stats);
        println!("{what}, arrived {:?}", o.run.arrivals.first().map(|a| a.t));
        assert!(o.stats.irons >= 1, "{what}: never found in irons");
        assert_eq!(o.run.arrivals.len(), 1, "{what}");
    }
}

#[test]
fn a_course_change_through_dead_downwind_is_a_gybe_that_completes() {
    // Wind from the north; two broad-reach legs, the second on the other gybe.
    let text = std::fs::read_to_string("scenarios/upwind.toml").expect("scenarios/upwind.toml");
    let text = text
        .replace(
            "waypoints = [{ north = 300.0, east = 0.0 }]",
            "waypoints = [{ north = -150.0, east = 150.0 }, { north = -300.0, east = 0.0 }]",
        )
        .replace("heading_deg = 45.0", "heading_deg = 135.0");
    let scenario = Scenario::from_toml(&text, "scenarios/upwind.toml".as_ref()).expect("scenario");
    let params = sailmpc::default_params();
    for kind in ControllerKind::ALL {
        let o = sail(&scenario, kind, &params);
        // The apparent wind changes side on a gybe: from port (negative) to starboard.
        let sides: Vec<bool> = o
            .run
            .series
            .samples
            .iter()
            .map(|s| s.forces.apparent_wind.angle > 0.0)
            .collect();
        let changes = sides.windows(2).filter(|w| w[0] != w[1]).count();
        assert_eq!(o.run.arrivals.len(), 2, "{}", kind.slug());
        assert!(changes >= 1, "{}: no gybe", kind.slug());
        assert!(o.max_heel_deg < 20.0, "{}", kind.slug());
    }
}
