//! The UDP edge over real loopback sockets: replies to each packet's source, silence for bad
//! datagrams, the pace gate (absorbing resends, its patience), commands, truth samples.

use std::path::Path;
use std::time::Duration;

use tokio::net::UdpSocket;
use tokio::sync::{mpsc, oneshot, watch};
use tokio::task::JoinHandle;

use super::*;
use crate::physics::json::packet::ServoPacket;
use crate::physics::json::{JsonConfig, Phase, DEFAULT_LAUNCH_DISTANCE_M};
use crate::physics::sensors::Noise;
use crate::scenario::Scenario;

fn physics() -> JsonPhysics {
    let s = Scenario::from_toml(
        include_str!("../../../../scenarios/four_point.toml"),
        Path::new("scenarios/four_point.toml"),
    )
    .expect("scenario");
    JsonPhysics::new(
        &s,
        JsonConfig {
            noise_seed: 0,
            noise: Noise::default(),
            slew: (0.0, 0.0),
            launch_distance_m: DEFAULT_LAUNCH_DISTANCE_M,
        },
    )
}

fn packet(frame_count: u32) -> [u8; 40] {
    ServoPacket::new(200, frame_count)
        .with_pwm(1, 1500)
        .with_pwm(4, 1000)
        .to_bytes()
}

/// A server behind a pace gate at 0 us, with its command channel.
async fn gated() -> (
    watch::Sender<u64>,
    mpsc::Sender<Command>,
    SocketAddr,
    JoinHandle<io::Result<Report>>,
) {
    let (gate_tx, gate_rx) = watch::channel(0u64);
    let (cmd_tx, cmd_rx) = mpsc::channel(4);
    let (addr, task) = serve(Hooks {
        pace: Some(gate_rx),
        commands: Some(cmd_rx),
        ..Hooks::default()
    })
    .await;
    (gate_tx, cmd_tx, addr, task)
}

async fn serve(hooks: Hooks) -> (SocketAddr, JoinHandle<io::Result<Report>>) {
    let server = JsonServer::bind("127.0.0.1:0".parse().expect("addr"))
        .await
        .expect("bind");
    let addr = server.local_addr().expect("addr");
    let quiet = Hooks {
        quiet: true,
        ..hooks
    };
    (addr, tokio::spawn(server.run(physics(), quiet)))
}

async fn client() -> UdpSocket {
    UdpSocket::bind("127.0.0.1:0").await.expect("client")
}

/// The next reply within `ms`, as its timestamp; `None` when none came.
async fn reply(sock: &UdpSocket, ms: u64) -> Option<f64> {
    let mut buf = [0u8; 2048];
    let n = tokio::time::timeout(Duration::from_millis(ms), sock.recv(&mut buf))
        .await
        .ok()?
        .expect("recv");
    let text = std::str::from_utf8(&buf[..n]).expect("utf-8");
    let v: serde_json::Value = serde_json::from_str(text.trim()).expect("JSON");
    v["timestamp"].as_f64()
}

async fn stop(tx: &mpsc::Sender<Command>, task: JoinHandle<io::Result<Report>>) -> Report {
    tx.send(Command::Stop).await.expect("send stop");
    tokio::time::timeout(Duration::from_secs(5), task)
        .await
        .expect("stopped in time")
        .expect("joined")
        .expect("served")
}

#[tokio::test]
async fn each_packet_is_answered_to_its_source_and_garbage_is_not() {
    let (cmd_tx, cmd_rx) = mpsc::channel(4);
    let (addr, task) = serve(Hooks {
        commands: Some(cmd_rx),
        ..Hooks::default()
    })
    .await;
    let (a, b) = (client().await, client().await);
    a.send_to(&packet(0), addr).await.expect("send");
    assert_eq!(reply(&a, 2000).await, Some(0.005));
    // A restarted ArduPilot sends from another port: the reply follows it.
    b.send_to(&packet(0), addr).await.expect("send");
    assert_eq!(
        reply(&b, 2000).await,
        Some(0.005),
        "frame 0 again: a repeat"
    );
    assert_eq!(reply(&a, 100).await, None, "nothing for the old port");
    for junk in [&packet(1)[..39], b"not a packet", &[0u8; 40][..]] {
        b.send_to(junk, addr).await.expect("send");
    }
    assert_eq!(reply(&b, 300).await, None, "no reply to a bad datagram");
    b.send_to(&packet(1), addr).await.expect("send");
    assert_eq!(reply(&b, 2000).await, Some(0.01));
    let r = stop(&cmd_tx, task).await;
    assert_eq!(r.physics.bad_packets, 3);
    assert_eq!(r.physics.frames, 2);
    assert_eq!(r.physics.repeats, 1);
    assert_eq!(r.edge.replies, 3);
}

#[tokio::test]
async fn the_gate_holds_a_reply_until_it_grows_and_absorbs_the_resends() {
    let (gate_tx, cmd_tx, addr, task) = gated().await;
    let c = client().await;
    c.send_to(&packet(0), addr).await.expect("send");
    assert_eq!(reply(&c, 300).await, None, "5000 us is past the gate at 0");
    // ArduPilot's resends while it waits: the one reply answers them all.
    for _ in 0..3 {
        c.send_to(&packet(0), addr).await.expect("send");
    }
    tokio::time::sleep(Duration::from_millis(100)).await;
    gate_tx.send(4999).expect("gate");
    assert_eq!(reply(&c, 200).await, None, "4999 us is still short of it");
    gate_tx.send(5000).expect("gate");
    assert_eq!(reply(&c, 2000).await, Some(0.005));
    assert_eq!(
        reply(&c, 300).await,
        None,
        "exactly one reply for the frame"
    );
    // Frames inside the gate are answered at once.
    gate_tx.send(1_000_000).expect("gate");
    c.send_to(&packet(1), addr).await.expect("send");
    assert_eq!(reply(&c, 2000).await, Some(0.01));
    let r = stop(&cmd_tx, task).await;
    assert_eq!(r.edge.absorbed, 3);
    assert_eq!(r.edge.replies, 2);
    assert_eq!(r.edge.gate_timeouts, 0);
}

#[tokio::test]
async fn a_gate_that_stands_for_two_seconds_is_passed_until_it_grows() {
    let (gate_tx, cmd_tx, addr, task) = gated().await;
    let c = client().await;
    let t0 = std::time::Instant::now();
    c.send_to(&packet(0), addr).await.expect("send");
    assert_eq!(
        reply(&c, 3000).await,
        Some(0.005),
        "answered after the patience"
    );
    let waited = t0.elapsed();
    assert!(
        waited >= GATE_PATIENCE && waited < GATE_PATIENCE + Duration::from_millis(800),
        "{waited:?}"
    );
    // Ungated now: the next frames at once, while the gate stands at 0.
    for k in 1..5 {
        c.send_to(&packet(k), addr).await.expect("send");
        let t = reply(&c, 500).await.expect("at once");
        assert!((t - 0.005 * f64::from(k + 1)).abs() < 1e-12, "{t}");
    }
    // It grows: gated again (10 ms is short of frame 5's 30 ms).
    gate_tx.send(10_000).expect("gate");
    c.send_to(&packet(5), addr).await.expect("send");
    assert_eq!(reply(&c, 300).await, None, "gated again once it grew");
    gate_tx.send(30_000).expect("gate");
    assert_eq!(reply(&c, 2000).await, Some(0.03));
    let r = stop(&cmd_tx, task).await;
    assert_eq!(r.edge.gate_timeouts, 1);
}

#[tokio::test]
async fn release_and_stop_by_command() {
    let (cmd_tx, cmd_rx) = mpsc::channel(4);
    let (addr, task) = serve(Hooks {
        commands: Some(cmd_rx),
        ..Hooks::default()
    })
    .await;
    let c = client().await;
    for k in 0..200 {
        c.send_to(&packet(k), addr).await.expect("send");
        assert!(reply(&c, 2000).await.is_some());
    }
    let (tx, rx) = oneshot::channel();
    cmd_tx.send(Command::Release(Some(tx))).await.expect("send");
    let launch = tokio::time::timeout(Duration::from_secs(2), rx)
        .await
        .expect("in time")
        .expect("launch");
    assert!((launch.released_at_s - 1.0).abs() < 1e-9, "{launch:?}");
    assert!((launch.mission_start_s - 11.0).abs() < 1e-9, "{launch:?}");
    let r = stop(&cmd_tx, task).await;
    assert_eq!(r.launch, Some(launch));
    assert!((r.time_s - 1.0).abs() < 1e-9);
}

#[tokio::test]
async fn truth_samples_are_decimated_and_a_slow_reader_loses_them_not_the_physics() {
    let (truth_tx, mut truth_rx) = mpsc::channel(4);
    let (addr, task) = serve(Hooks {
        truth: Some(truth_tx),
        truth_every_s: 0.1,
        until_s: Some(2.0),
        ..Hooks::default()
    })
    .await;
    let c = client().await;
    // Nobody reads the truth while 400 frames (2 s) go through.
    for k in 0..400 {
        c.send_to(&packet(k), addr).await.expect("send");
        assert!(reply(&c, 2000).await.is_some(), "frame {k} answered");
    }
    let r = tokio::time::timeout(Duration::from_secs(5), task)
        .await
        .expect("ended at until_s")
        .expect("joined")
        .expect("served");
    let mut got = Vec::new();
    while let Ok(s) = truth_rx.try_recv() {
        got.push(s);
    }
    // 0.005, 0.105, ... : 20 samples due, 4 fit in the channel.
    assert_eq!(got.len(), 4);
    assert_eq!(r.edge.truth_dropped, 16);
    assert!((got[1].t_s - got[0].t_s - 0.1).abs() < 1e-9);
    assert!(got.iter().all(|s| s.phase == Phase::Held));
    assert_eq!(r.physics.frames, 400);
}
