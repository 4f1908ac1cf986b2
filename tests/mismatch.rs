//! The sweep's model-mismatch option (`sweep --mismatch`, issue 15): the emulator's boat is
//! scaled, the controllers' model is not, and the outcomes say so; small enough for CI.

use std::process::Command;

use sailmpc::control::ControllerKind;
use sailmpc::identify::{BaseBoat, Coefficient};
use sailmpc::model::Boat;
use sailmpc::sweep::{self, Gusts, Matrix, Sweep};

#[test]
fn a_scaled_emulator_boat_changes_the_outcome_and_the_reference_is_the_plain_sweep() {
    let params = sailmpc::default_params();
    let kinds = [ControllerKind::Collaborative, ControllerKind::ArduPilot];
    let matrix = Matrix::new(4, &[6.0], Gusts::Off).expect("matrix");
    let plan = Sweep::new(&kinds, matrix, Boat::fujin(), &params).expect("sweep");
    let points = sweep::mismatch_points(&[Coefficient::SailLift], &[1.3]);
    assert_eq!(points.len(), 2);
    let out =
        sweep::run_mismatch(&plan, &BaseBoat::fujin(), &points, &params, 2, &|_| {}).expect("runs");
    assert_eq!(out.len(), 4);
    // The reference: the same as the plain sweep, cell for cell.
    let plain = plan.run(&params, 2, &|_| {});
    for k in kinds {
        let reference = out
            .iter()
            .find(|o| o.point.coefficient.is_none() && o.controller == k)
            .expect("reference row");
        let mine: Vec<_> = plain.iter().filter(|o| o.controller == k).collect();
        assert_eq!(reference.cells, mine.len());
        assert_eq!(
            reference.completed,
            mine.iter().filter(|o| o.metrics.completed()).count()
        );
        let heel = mine.iter().map(|o| o.metrics.max_heel).fold(0.0, f64::max);
        assert_eq!(reference.worst_heel, heel);
        // 30 % more sail lift than the model knows heels the boat further (the collaborative
        // MPC, whose sail holds its heel bound, by 0.5 deg: 12.5 against 12.0).
        let scaled = out
            .iter()
            .find(|o| o.point.coefficient == Some(Coefficient::SailLift) && o.controller == k)
            .expect("scaled row");
        assert!(
            scaled.worst_heel > reference.worst_heel + 0.2f64.to_radians(),
            "{}: {:.1} vs {:.1} deg",
            k.slug(),
            scaled.worst_heel.to_degrees(),
            reference.worst_heel.to_degrees()
        );
    }
    let csv = sweep::mismatch_csv(&out);
    assert_eq!(csv.lines().count(), 5);
    assert!(csv.contains("sail_lift,1.300,collaborative,"));
    assert!(sweep::mismatch_figure(&plan, &out).contains("Cells completed"));
    assert!(sweep::mismatch_markdown(&plan, &out).contains("sail_lift x1.30"));
}

fn sweep_into(dir: &std::path::Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sailmpc"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .arg("sweep")
        .args(args)
        .arg("--out")
        .arg(dir)
        .output()
        .expect("run sweep")
}

#[test]
fn the_command_line_writes_the_mismatch_outputs() {
    let dir = std::env::temp_dir().join(format!("sailmpc-mismatch-{}", std::process::id()));
    let o = sweep_into(
        &dir,
        &[
            "--mismatch",
            "0.7",
            "--mismatch-coefficients",
            "rudder",
            "--directions",
            "2",
            "--speeds",
            "6",
            "--gusts",
            "off",
            "--controllers",
            "collaborative",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["mismatch.csv", "MISMATCH.md", "mismatch.svg"] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    let md = std::fs::read_to_string(dir.join("MISMATCH.md")).expect("md");
    assert!(
        md.contains("rudder x0.70") && md.contains("no mismatch"),
        "{md}"
    );
    let o = sweep_into(
        &dir,
        &["--mismatch", "0.7", "--mismatch-coefficients", "keel"],
    );
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("keel"));
    let _ = std::fs::remove_dir_all(&dir);
}
