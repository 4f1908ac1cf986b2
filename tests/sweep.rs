//! `sailmpc sweep` end to end: a small sweep writes a CSV with one row per cell and
//! controller, the downwind and beam-reach cells arrive, SWEEP.md and a well-formed polar.svg
//! are written, the thread count does not change a number, and bad options are refused by
//! name before anything is written. Upwind cells are not asserted: until the guidance tacks,
//! a leg within about 45 deg of the wind is not expected to complete.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const HEADER: &str = "controller,wind_from_deg,tws_m_s,gusts,time_limit_s,completed,time_s,\
mean_xtrack_m,max_xtrack_m,max_heel_deg,fallbacks,tacks,gybes,mean_sog_m_s,distance_left_m,duration_s,\
capsized";

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sailmpc-sweep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn sweep(out: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sailmpc"))
        .arg("sweep")
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .expect("run sailmpc")
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The CSV's rows as maps from column name to value.
fn rows(csv: &str) -> Vec<std::collections::HashMap<String, String>> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            assert_eq!(cells.len(), header.len(), "row {l}");
            header
                .iter()
                .map(|h| h.to_string())
                .zip(cells.iter().map(|c| c.to_string()))
                .collect()
        })
        .collect()
}

/// Tags nest and close, attributes are quoted in pairs: what a browser needs to show it.
fn assert_well_formed_svg(svg: &str) {
    assert!(
        svg.starts_with("<svg xmlns=\"http://www.w3.org/2000/svg\""),
        "{}",
        &svg[..svg.len().min(80)]
    );
    assert!(svg.trim_end().ends_with("</svg>"));
    let mut stack: Vec<String> = Vec::new();
    let mut rest = svg;
    while let Some(i) = rest.find('<') {
        let after = &rest[i + 1..];
        let end = after.find('>').expect("unterminated tag");
        let tag = &after[..end];
        assert_eq!(tag.matches('"').count() % 2, 0, "unbalanced quotes: {tag}");
        if let Some(name) = tag.strip_prefix('/') {
            assert_eq!(
                stack.pop().as_deref(),
                Some(name.trim()),
                "mismatched </{name}>"
            );
        } else if !tag.ends_with('/') {
            stack.push(
                tag.split_whitespace()
                    .next()
                    .expect("a tag name")
                    .to_string(),
            );
        }
        rest = &after[end + 1..];
    }
    assert!(stack.is_empty(), "unclosed: {stack:?}");
}

#[test]
fn a_small_sweep_writes_its_csv_report_and_polar() {
    let out = temp_dir("small");
    let o = sweep(
        &out,
        &[
            "--speeds",
            "4",
            "--directions",
            "4",
            "--gusts",
            "off",
            "--controllers",
            "collaborative",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("4 runs (4 cells x 1 controller)") && stdout.contains("s wall"),
        "{stdout}"
    );
    assert!(stdout.contains("| collaborative MPC |"), "{stdout}");

    let csv = read(&out.join("sweep.csv"));
    assert_eq!(csv.lines().next(), Some(HEADER));
    let rows = rows(&csv);
    assert_eq!(rows.len(), 4, "{csv}");
    let directions: Vec<&str> = rows.iter().map(|r| r["wind_from_deg"].as_str()).collect();
    assert_eq!(directions, ["0", "90", "180", "270"]);
    for r in &rows {
        assert_eq!(
            (
                r["controller"].as_str(),
                r["tws_m_s"].as_str(),
                r["gusts"].as_str()
            ),
            ("collaborative", "4", "0")
        );
        let heel: f64 = r["max_heel_deg"].parse().expect("a heel");
        assert!((0.0..45.0).contains(&heel), "{r:?}");
        // The beam reaches (90, 270) and the run (180) arrive, in less than the limit.
        if r["wind_from_deg"] != "0" {
            assert_eq!(r["completed"], "1", "{r:?}");
            let t: f64 = r["time_s"].parse().expect("an arrival time");
            let limit: f64 = r["time_limit_s"].parse().expect("a limit");
            assert!(t > 50.0 && t < limit, "{r:?}");
            let xt: f64 = r["max_xtrack_m"].parse().expect("a cross-track");
            assert!(xt < 10.0, "{r:?}");
        }
    }

    let report = read(&out.join("SWEEP.md"));
    for needle in [
        "# Sweep",
        "## Settings",
        "SAIL_HEEL_MAX = 15 deg",
        "### 4 m/s, steady wind",
        "| 90 stbd |",
        "collaborative MPC",
        "cores)",
        "![speed polar](polar.svg)",
    ] {
        assert!(report.contains(needle), "`{needle}` missing from SWEEP.md");
    }
    let svg = read(&out.join("polar.svg"));
    assert_well_formed_svg(&svg);
    assert!(svg.contains("<polyline"), "the model's curve is drawn");
    assert!(svg.contains("4 m/s, model") && svg.contains("4 m/s, sailed (collaborative)"));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_thread_count_changes_no_number() {
    let (one, many) = (temp_dir("one"), temp_dir("many"));
    let args = [
        "--speeds",
        "6",
        "--directions",
        "3",
        "--gusts",
        "on",
        "--controllers",
        "separated,ardupilot",
        // The MPC's solver budget is wall-clock time: on a machine busy enough to stall a
        // thread for 100 ms a step could fall back in one run and not the other.
        "--set",
        "MPC_TIME_MAX=5000",
    ];
    for (out, jobs) in [(&one, "1"), (&many, "3")] {
        let o = sweep(out, &[&args[..], &["--jobs", jobs]].concat());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (a, b) = (read(&one.join("sweep.csv")), read(&many.join("sweep.csv")));
    assert_eq!(a.lines().count(), 1 + 3 * 2);
    assert_eq!(a, b, "one thread and three give the same CSV");
    assert_eq!(read(&one.join("polar.svg")), read(&many.join("polar.svg")));
    for d in [one, many] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn bad_options_are_refused_by_name_and_nothing_is_written() {
    for (args, needle) in [
        (&["--speeds", "4,0"][..], "--speeds 0"),
        (&["--speeds", "-3"][..], "--speeds -3"),
        (&["--speeds", "fast"][..], "fast"),
        (&["--speeds", "4,4"][..], "--speeds 4: listed twice"),
        (&["--directions", "0"][..], "--directions 0"),
        (&["--jobs", "0"][..], "--jobs 0"),
        (&["--gusts", "sometimes"][..], "sometimes"),
        (&["--controllers", "pid"][..], "unknown controller `pid`"),
        (&["--set", "SAIL_HEEL_MAX=200"][..], "SAIL_HEEL_MAX"),
    ] {
        let out = temp_dir("bad");
        let o = sweep(&out, args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} was accepted");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
}
