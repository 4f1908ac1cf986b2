//! `identify` on the tlog a user's first try leaves (issue 15): `sailmpc sim` in lockstep
//! sails the paper's four-point mission on Fujin with the emulator's sensor noise, its flight
//! controller records what a ground station receives (ATTITUDE, GLOBAL_POSITION_INT,
//! LOCAL_POSITION_NED, SERVO_OUTPUT_RAW, WIND, NAMED_VALUE_FLOAT), and `identify` recovers
//! Fujin from that tlog. The same tlog without the companion's logged commands leaves only a
//! SERVO_OUTPUT_RAW a second, and is refused with the stream to raise. Bounded: the sim runs
//! about a second, the fit a few.

use std::net::UdpSocket;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use sailmpc::identify::{
    identify, parse_tlog, BaseBoat, Coefficient, FitConfig, LogRequirements, TlogError,
};

/// Runs `sailmpc sim` to completion (or kills it after `limit`) with its output in `dir`.
fn sim(dir: &Path, limit: Duration) {
    // A ground station's port, so the link has somewhere to send; nothing is read from it.
    let gcs = UdpSocket::bind("127.0.0.1:0").expect("a udp port");
    let port = gcs.local_addr().expect("its address").port();
    let mut child = Command::new(env!("CARGO_BIN_EXE_sailmpc"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "sim",
            "--lockstep",
            "--auto",
            "--quiet",
            "--duration",
            "600",
        ])
        .arg("--gcs")
        .arg(format!("udpout:127.0.0.1:{port}"))
        .arg("--out")
        .arg(dir)
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("start sim");
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("sim status") {
            assert!(status.success(), "sim failed: {status}");
            return;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("sim did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The tlog without the NAMED_VALUE_FLOATs (message 251) of component `component`.
fn without_named_floats_of(bytes: &[u8], component: u8) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes.len());
    let mut at = 0;
    while at + 8 < bytes.len() {
        let f = &bytes[at + 8..];
        let (len, comp, id) = match f[0] {
            0xFD => {
                let signed = f[2] & 1 != 0;
                let id = u32::from(f[7]) | u32::from(f[8]) << 8 | u32::from(f[9]) << 16;
                (12 + f[1] as usize + if signed { 13 } else { 0 }, f[6], id)
            }
            _ => (8 + f[1] as usize, f[4], u32::from(f[5])),
        };
        if !(comp == component && id == 251) {
            out.extend_from_slice(&bytes[at..at + 8 + len]);
        }
        at += 8 + len;
    }
    out
}

#[test]
fn a_sim_tlog_identifies_the_boat_it_sailed() {
    let dir = std::env::temp_dir().join(format!("sailmpc-identify-sim-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let t0 = Instant::now();
    sim(&dir, Duration::from_secs(120));
    let sim_s = t0.elapsed().as_secs_f64();
    let bytes = std::fs::read(dir.join("sim.tlog")).expect("the sim's tlog");
    let log = parse_tlog(&bytes).expect("the sim's tlog reads");
    assert!(log.duration() > 300.0, "{:.0} s", log.duration());
    let t1 = Instant::now();
    let ident = identify(
        &BaseBoat::fujin(),
        &log,
        &LogRequirements::default(),
        &FitConfig::default(),
        &|_| {},
    )
    .expect("the mission's tlog identifies the boat");
    let fit_s = t1.elapsed().as_secs_f64();
    println!("sim {sim_s:.1} s, fit {fit_s:.1} s");
    // The sim's boat is Fujin: every scale should come out near 1.
    assert!(ident.held.is_empty(), "held: {:?}", ident.held);
    for e in &ident.uncertainty.estimates {
        println!(
            "{} {:.3} [{:.3}, {:.3}]",
            e.coefficient.slug(),
            e.value,
            e.interval.0,
            e.interval.1
        );
        assert!(
            (e.value - 1.0).abs() < 0.10,
            "{}: {:.3}",
            e.coefficient.slug(),
            e.value
        );
    }
    assert_eq!(ident.uncertainty.estimates.len(), Coefficient::ALL.len());
    // Fujin is the truth: the fit can only trim the noise, not halve the error.
    assert!(ident.fit.rms_end <= ident.fit.rms_start * 1.001);

    // Without the companion's commands the inputs are a report a second: refused, by name.
    let err = parse_tlog(&without_named_floats_of(&bytes, 191))
        .map(|l| l.samples.len())
        .expect_err("sparse inputs are refused");
    assert!(matches!(err, TlogError::SparseInputs { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("one report every 1.00 s") && msg.contains("SERVO_OUTPUT_RAW at 10 Hz"),
        "{msg}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
