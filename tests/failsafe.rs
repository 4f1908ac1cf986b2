//! Failsafes end to end through `sailmpc sim`: a ground station that falls silent sends the
//! boat home (FS_GCS_ENABLE = 1), and the hard heel limit eases the sail whatever the
//! controller wants.

mod common;

use std::time::{Duration, Instant};

use common::gcs::*;
use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage, MavResult};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_silent_ground_station_sends_the_boat_home() {
    let extra = ["--set", "FS_GCS_ENABLE=1", "--set", "FS_GCS_TIMEOUT=1"];
    let (_sim, port) = start_sim_with(&temp_dir("fs-gcs"), &temp_dir("fs-gcs-state"), &extra);
    let mut c = Client::connect(port).await;
    greet(&mut c).await;
    quiet_streams(&mut c).await;
    assert_eq!(
        c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        c.command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 10.0).await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    // From here on the client sends nothing: its heartbeats stop, as when a radio drops.
    let silent = Instant::now();
    let (mut text, mut mode) = (String::new(), 10);
    while mode != 11 || !text.contains("GCS lost") {
        assert!(
            silent.elapsed() < Duration::from_secs(20),
            "no RTL after the GCS fell silent: mode {mode}, text {text:?}"
        );
        match c.recv(Duration::from_secs(1)).await {
            Some(MavMessage::HEARTBEAT(h)) => mode = h.custom_mode,
            Some(MavMessage::STATUSTEXT(t)) => {
                let s = t.text.to_str().unwrap_or("").to_string();
                if s.contains("GCS") {
                    text = s;
                }
            }
            _ => {}
        }
    }
    assert!(
        silent.elapsed() >= Duration::from_millis(900),
        "acted before FS_GCS_TIMEOUT"
    );
}

#[test]
fn the_heel_limit_eases_the_sail_whatever_the_controller_says() {
    // The separation MPC keeps the sail at its maximum-thrust angle and heels to 5.6 deg on
    // this course (results/REPORT.md); with a 5 deg hard limit the failsafe must step in.
    let run = |extra: &[&str]| {
        let out = temp_dir(&format!("fs-heel-{}", extra.len()));
        let mut args = vec!["--set", "CTRL_TYPE=1", "--duration", "800"];
        args.extend_from_slice(extra);
        let stdout = run_unattended(&out, &args);
        let heel: f64 = stdout
            .split("heel max ")
            .nth(1)
            .and_then(|s| s.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .expect("the summary line states the heel");
        let tlog = std::fs::read(out.join("sim.tlog")).expect("tlog");
        let said = tlog.windows(10).any(|w| w == b"heel limit");
        (heel, said)
    };
    let (free, free_said) = run(&[]);
    let (limited, said) = run(&["--set", "FS_HEEL_MAX=5"]);
    assert!(
        free > 5.0 && !free_said,
        "without the limit the boat heels past 5 deg: {free}"
    );
    assert!(said, "the failsafe announces itself");
    assert!(limited < free, "heel with the limit {limited} vs {free}");
}
