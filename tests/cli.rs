//! The command line end to end: `scenario run` writes a CSV, two runs of the same scenario give
//! identical files (gusts included, from the seed), bad files are refused by name, and
//! `experiment` writes its report, time series and figures.

use std::path::{Path, PathBuf};
use std::process::Command;

fn sailmpc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sailmpc"))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sailmpc-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn run(scenario: &Path, out: &Path) -> std::process::Output {
    sailmpc()
        .args(["scenario", "run"])
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .output()
        .expect("run sailmpc")
}

#[test]
fn same_seed_gives_identical_csvs() {
    let dir = temp_dir("determinism");
    let gusty = dir.join("gusty.toml");
    let base = std::fs::read_to_string("scenarios/four_point.toml").expect("four_point.toml");
    let text = base.replace(
        "segments = [{ start_s = 0.0, speed = 3.0, from_deg = 270.0 }]",
        "segments = [{ start_s = 0.0, speed = 5.0, from_deg = 270.0 }]\ngusts = { seed = 42, speed_std = 1.0, direction_std_deg = 8.0 }",
    );
    assert_ne!(text, base, "the gust edit must apply");
    std::fs::write(&gusty, text).expect("write scenario");
    let (a, b) = (dir.join("a.csv"), dir.join("b.csv"));
    for out in [&a, &b] {
        let o = run(&gusty, out);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (ta, tb) = (std::fs::read(&a).expect("a"), std::fs::read(&b).expect("b"));
    assert!(
        ta.len() > 100_000,
        "a 400 s run at 10 Hz should be a large file"
    );
    assert_eq!(
        ta, tb,
        "same scenario and seed must give byte-identical CSVs"
    );
    // And the gusts are really there: the wind speed column varies.
    let text = String::from_utf8(ta).expect("utf8");
    let speeds: Vec<f64> = text
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(11)?.parse().ok())
        .collect();
    let (lo, hi) = speeds
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &s| (a.min(s), b.max(s)));
    assert!(hi - lo > 1.0, "gusty wind should vary: {lo}..{hi}");
}

#[test]
fn malformed_scenario_is_refused_naming_the_field() {
    let dir = temp_dir("malformed");
    let bad = dir.join("bad.toml");
    let text = std::fs::read_to_string("scenarios/sidewind.toml").expect("sidewind.toml");
    std::fs::write(
        &bad,
        text.replace("duration_s = 150.0", "duration_s = -1.0"),
    )
    .expect("write");
    let o = run(&bad, &dir.join("x.csv"));
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("duration_s") && err.contains("bad.toml"),
        "{err}"
    );
}

#[test]
fn experiment_writes_the_report_csvs_and_figures() {
    let dir = temp_dir("experiment");
    let o = sailmpc()
        .args([
            "experiment",
            "all",
            "--controllers",
            "collaborative,separated",
            "--out",
        ])
        .arg(&dir)
        .output()
        .expect("run sailmpc");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = std::fs::read_to_string(dir.join("REPORT.md")).expect("REPORT.md");
    for needle in [
        "Metric definitions",
        "steady roll",
        "same way?",
        "Where ours disagrees",
        "Wall time",
    ] {
        assert!(report.contains(needle), "report lacks {needle}");
    }
    for f in [
        "sidewind_collaborative.csv",
        "sidewind_separated.csv",
        "four_point_collaborative.csv",
        "sidewind_roll.svg",
        "sidewind_yaw.svg",
        "sidewind_inputs.svg",
        "sidewind_speed.svg",
        "four_point_path.svg",
        "four_point_roll.svg",
        "four_point_inputs.svg",
        "four_point_deviation.svg",
        "four_point_speed.svg",
    ] {
        let meta = std::fs::metadata(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert!(meta.len() > 1000, "{f} is nearly empty");
    }
    assert!(
        !dir.join("four_point_ardupilot.csv").exists(),
        "only the chosen controllers run"
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("comparisons"), "{stdout}");
}

#[test]
fn an_unknown_controller_is_refused_by_name() {
    let o = sailmpc()
        .args([
            "experiment",
            "sidewind",
            "--controllers",
            "pid2000",
            "--out",
        ])
        .arg(temp_dir("bad"))
        .output()
        .expect("run");
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("pid2000") && err.contains("collaborative"),
        "{err}"
    );
}

#[test]
fn an_old_command_spelling_names_the_new_one() {
    let o = sailmpc()
        .args(["sitl", "--speedup", "10"])
        .output()
        .expect("run");
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("`sailmpc sitl` is now `sailmpc physics`"),
        "{err}"
    );
}

#[test]
fn parameters_can_be_listed_saved_loaded_and_set() {
    let dir = temp_dir("params");
    let list = sailmpc().args(["params", "list"]).output().expect("run");
    let text = String::from_utf8_lossy(&list.stdout);
    for name in [
        "MPC_T",
        "MPC_QY_ROLL",
        "SAIL_HEEL_MAX",
        "WP_RADIUS",
        "CTRL_TYPE",
    ] {
        assert!(text.contains(name), "{name} missing from params list");
    }
    let file = dir.join("roll4.parm");
    let o = sailmpc()
        .args(["params", "save"])
        .arg(&file)
        .args(["--set", "MPC_QY_ROLL=4"])
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let saved = std::fs::read_to_string(&file).expect("saved file");
    assert!(
        saved
            .lines()
            .any(|l| l.split_whitespace().collect::<Vec<_>>() == ["MPC_QY_ROLL", "4"]),
        "{saved}"
    );
    // An experiment with that file runs with it, and says so in its report.
    let out = dir.join("exp");
    let o = sailmpc()
        .args([
            "experiment",
            "sidewind",
            "--controllers",
            "collaborative",
            "--params",
        ])
        .arg(&file)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = std::fs::read_to_string(out.join("REPORT.md")).expect("report");
    assert!(
        report.contains("defaults except MPC_QY_ROLL = 4"),
        "report does not record the parameter"
    );
    // Out of range: refused, naming the parameter and its range.
    let o = sailmpc()
        .args(["experiment", "sidewind", "--set", "MPC_N=100", "--out"])
        .arg(&out)
        .output()
        .expect("run");
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("MPC_N") && err.contains("100") && err.contains("40"),
        "{err}"
    );
}

#[test]
fn an_installed_binary_sails_its_main_job_from_any_folder() {
    // No sitl/ or params/ here: the four-point scenario and the Fujin boat are built in.
    let dir = temp_dir("anywhere");
    let gcs = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    let port = gcs.local_addr().expect("addr").port();
    let o = sailmpc()
        .current_dir(&dir)
        .args(["sim", "--auto", "--lockstep", "--no-noise", "--quiet"])
        .args(["--gcs", &format!("udpout:127.0.0.1:{port}")])
        .output()
        .expect("run sim");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("mission complete"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    // At the default LOG_FILE_MAX_MB the main job's logs are whole.
    assert!(
        !String::from_utf8_lossy(&o.stdout).contains("truncated"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let md = std::fs::read_to_string(dir.join("out/sim/summary.md")).expect("summary.md");
    assert!(
        md.contains("- mission: complete") && !md.contains("truncated"),
        "{md}"
    );
    // A file that is really missing is still named.
    let o = sailmpc()
        .current_dir(&dir)
        .args(["sim", "--scenario", "nowhere.toml"])
        .output()
        .expect("run sim");
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("nowhere.toml"));
}
