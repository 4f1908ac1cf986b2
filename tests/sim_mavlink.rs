//! `sailmpc sim` end to end over real MAVLink: a ground-station client of our own, on UDP,
//! uploads the four-point mission, arms, switches to AUTO and sees every waypoint reached and
//! the mission complete; and an unattended lockstep run reaches the waypoints at the times
//! the in-process experiment does.

mod common;

use std::time::{Duration, Instant};

use common::gcs::*;

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavMessage, MavMissionResult, MavResult, MavType, MissionState,
    MISSION_ITEM_INT_DATA,
};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ground_station_uploads_arms_and_the_mission_completes() {
    let (_sim, port) = start_sim(&temp_dir("gcs"), &temp_dir("gcs-state"));
    let started = Instant::now();
    let mut c = Client::connect(port).await;

    // Heartbeat identity: component 1, a surface boat flying ArduPilot.
    let hb = loop {
        assert!(started.elapsed() < DEADLINE, "no HEARTBEAT from the sim");
        c.send(&gcs_heartbeat()).await;
        if let Some(MavMessage::HEARTBEAT(h)) = c.recv(Duration::from_millis(300)).await {
            break h;
        }
    };
    quiet_streams(&mut c).await;
    assert_eq!(
        (hb.mavtype, hb.autopilot),
        (
            MavType::MAV_TYPE_SURFACE_BOAT,
            MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
        )
    );

    // Upload: MISSION_COUNT, answer each MISSION_REQUEST_INT, then the ACK.
    assert_eq!(
        upload(&mut c, &four_point_items()).await,
        MavMissionResult::MAV_MISSION_ACCEPTED
    );

    assert_eq!(
        c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        c.command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 10.0).await,
        MavResult::MAV_RESULT_ACCEPTED
    );

    let (mut reached, mut max_xtrack) = (Vec::new(), 0.0f32);
    loop {
        assert!(
            started.elapsed() < DEADLINE,
            "mission did not complete; reached {reached:?}"
        );
        match c.recv(Duration::from_secs(5)).await {
            Some(MavMessage::MISSION_ITEM_REACHED(r)) => reached.push(r.seq),
            // While the client set up, the disarmed boat drifted for about as long as that
            // took in wall time (lockstep keeps the wall clock while disarmed).
            Some(MavMessage::NAV_CONTROLLER_OUTPUT(n)) => {
                max_xtrack = max_xtrack.max(n.xtrack_error.abs())
            }
            Some(MavMessage::MISSION_CURRENT(m))
                if m.mission_state == MissionState::MISSION_STATE_COMPLETE =>
            {
                break
            }
            Some(_) => {}
            None => c.send(&gcs_heartbeat()).await,
        }
    }
    println!("reached {reached:?}; largest cross-track error reported {max_xtrack:.2} m");
    assert_eq!(reached, vec![1, 2, 3, 4]);
    // Legs II and III lie 45 deg off the 3 m/s wind, inside the polar's beat angle (49 deg):
    // the sailing guidance beats them close-hauled, inside the SAIL_XTRACK_MAX corridor.
    let corridor = sailmpc::default_params().read(&sailmpc::guidance::SAIL_XTRACK_MAX);
    assert!(
        f64::from(max_xtrack) <= corridor,
        "cross-track {max_xtrack} m"
    );
}

#[test]
fn an_unattended_lockstep_run_matches_the_in_process_experiment() {
    let out = temp_dir("auto");
    let stdout = run_unattended(&out, &[]);
    println!("{stdout}");
    let times: Vec<f64> = stdout
        .split('#')
        .skip(1)
        .filter_map(|s| s.split_whitespace().nth(1)?.parse().ok())
        .collect();
    let scenario = sailmpc::scenario::Scenario::from_file("scenarios/four_point.toml".as_ref())
        .expect("scenario");
    let runs = sailmpc::experiment::four_point(
        &scenario,
        &[sailmpc::control::ControllerKind::Collaborative],
        &sailmpc::default_params(),
        &|_| {},
    );
    let expected = &runs[0].metrics.arrival_s;
    assert_eq!(times.len(), 4, "{stdout}");
    // The flight controller's own sailing has the boat until the companion behind it has
    // read the mission (a few periods): the arrivals may differ by that much.
    for (got, want) in times.iter().zip(expected) {
        assert!(
            (got - want).abs() <= 1.5,
            "arrivals over MAVLink {times:?}, in process {expected:?}"
        );
    }
    for f in ["sim.tlog", "track.csv", "summary.md", "track.svg"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_uploaded_mission_survives_a_restart() {
    let (out, state) = (temp_dir("restart-out"), temp_dir("restart-state"));
    let items: Vec<_> = four_point_items().into_iter().take(3).collect();
    {
        let (_sim, port) = start_sim(&out, &state);
        let mut c = Client::connect(port).await;
        greet(&mut c).await;
        assert_eq!(
            upload(&mut c, &items).await,
            MavMissionResult::MAV_MISSION_ACCEPTED
        );
    } // the sim is killed here, as a power cut would
    let (_sim, port) = start_sim(&out, &state);
    let mut c = Client::connect(port).await;
    greet(&mut c).await;
    let back = download(&mut c).await;
    let key = |i: &MISSION_ITEM_INT_DATA| (i.seq, i.x, i.y, i.command, i.param2.to_bits());
    assert_eq!(
        back.iter().map(key).collect::<Vec<_>>(),
        items.iter().map(key).collect::<Vec<_>>()
    );
}
