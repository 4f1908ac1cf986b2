//! MAVLink 2 signing on the GCS link of `sailmpc sim`, over real loopback UDP: with a key,
//! signed commands are obeyed and unsigned, wrongly keyed and replayed ones are not; the
//! telemetry is signed; a restart does not take timestamps older than those it saw before;
//! SETUP_SIGNING sets a key only where it is allowed and never reaches the tlog.

use std::process::Command;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType, COMMAND_LONG_DATA,
    HEARTBEAT_DATA, SETUP_SIGNING_DATA,
};
use mavlink::MavHeader;
use tokio::net::UdpSocket;

use sailmpc::link::signing::{self, check, sign_frame, SecretKey};
use sailmpc::link::{Decoder, Framer};

mod common;
use common::gcs::{start_sim_with, temp_dir};

/// How long a refused command is given to be (wrongly) answered.
const SILENCE: Duration = Duration::from_millis(1500);

fn key(p: &str) -> SecretKey {
    SecretKey::from_passphrase(p).expect("key")
}

/// A ground station on its own socket, system `sysid`, signing with `key` when it has one.
struct Client {
    socket: UdpSocket,
    framer: Framer,
    key: Option<SecretKey>,
    last_ts: u64,
    decoder: Decoder,
    buf: Vec<u8>,
}

impl Client {
    async fn connect(port: u16, sysid: u8, key: Option<SecretKey>) -> Client {
        let socket = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        socket.connect(("127.0.0.1", port)).await.expect("connect");
        Client {
            socket,
            framer: Framer::new(sysid, 190),
            key,
            last_ts: 0,
            decoder: Decoder::new(),
            buf: vec![0; 65536],
        }
    }

    /// `msg` framed, and signed at the next timestamp when the client has a key.
    fn frame(&mut self, msg: &MavMessage) -> Vec<u8> {
        let ts = (self.last_ts + 1).max(signing::now());
        self.frame_at(msg, ts)
    }

    /// `msg` framed and signed at timestamp `ts` (unsigned without a key).
    fn frame_at(&mut self, msg: &MavMessage, ts: u64) -> Vec<u8> {
        let mut f = self.framer.frame(msg);
        if let Some(k) = &self.key {
            sign_frame(&mut f, k, 0, ts).expect("sign");
            self.last_ts = self.last_ts.max(ts);
        }
        f
    }

    async fn send_bytes(&self, bytes: &[u8]) {
        // The sim may not listen yet at start-up; callers retry.
        let _ = self.socket.send(bytes).await;
    }

    async fn send(&mut self, msg: &MavMessage) {
        let f = self.frame(msg);
        self.send_bytes(&f).await;
    }

    /// The next frame from the vehicle (1, 1) with its bytes, or None after `wait`.
    async fn recv(&mut self, wait: Duration) -> Option<(MavHeader, MavMessage, Vec<u8>)> {
        let until = Instant::now() + wait;
        loop {
            if let Some(frame) = self.decoder.next_frame() {
                if let sailmpc::link::Frame::Message(h, m, b) = frame {
                    if h.system_id == 1 && h.component_id == 1 {
                        return Some((h, m, b));
                    }
                }
                continue;
            }
            let left = until.checked_duration_since(Instant::now())?;
            match tokio::time::timeout(left, self.socket.recv(&mut self.buf)).await {
                Ok(Ok(n)) => self.decoder.push(&self.buf[..n]),
                _ => return None,
            }
        }
    }

    /// Sends a heartbeat until the vehicle's comes back; returns that frame's bytes.
    async fn greet(&mut self) -> Vec<u8> {
        let until = Instant::now() + Duration::from_secs(20);
        while Instant::now() < until {
            self.send(&gcs_heartbeat()).await;
            let wait = Instant::now() + Duration::from_millis(1200);
            while let Some((_, m, b)) = self.recv(Duration::from_millis(300)).await {
                if matches!(m, MavMessage::HEARTBEAT(_)) {
                    return b;
                }
                if Instant::now() > wait {
                    break;
                }
            }
        }
        panic!("no HEARTBEAT from the sim");
    }

    /// The COMMAND_ACK result for `cmd` within `wait`, if any.
    async fn ack(&mut self, cmd: MavCmd, wait: Duration) -> Option<MavResult> {
        let until = Instant::now() + wait;
        loop {
            let left = until.checked_duration_since(Instant::now())?;
            match self.recv(left).await? {
                (_, MavMessage::COMMAND_ACK(a), _) if a.command == cmd => return Some(a.result),
                _ => {}
            }
        }
    }

    /// Sends a command (signed as the client signs, a fresh timestamp each try) and returns
    /// its ACK, trying three times 3 s apart: UDP may lose a datagram on a loaded machine.
    async fn command(&mut self, cmd: MavCmd, p1: f32, p2: f32) -> Option<MavResult> {
        for _ in 0..3 {
            self.send(&command(cmd, p1, p2)).await;
            if let Some(r) = self.ack(cmd, Duration::from_secs(3)).await {
                return Some(r);
            }
        }
        None
    }

    /// Sends a command that must be ignored; true if no ACK came within [`SILENCE`].
    async fn ignored(&mut self, cmd: MavCmd, p1: f32, p2: f32) -> bool {
        self.send(&command(cmd, p1, p2)).await;
        self.ack(cmd, SILENCE).await.is_none()
    }

    /// Whether the vehicle's next HEARTBEAT says armed.
    async fn armed(&mut self) -> bool {
        let until = Instant::now() + Duration::from_secs(10);
        while Instant::now() < until {
            if let Some((_, MavMessage::HEARTBEAT(h), _)) = self.recv(Duration::from_secs(2)).await
            {
                return h
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
            }
        }
        panic!("no HEARTBEAT within 10 s");
    }

    /// Turns off the fast streams (signed as the client signs), so the few messages the test
    /// waits for are not lost in a lockstep flood.
    async fn quiet_streams(&mut self) {
        for id in [1.0, 30.0, 33.0, 36.0, 42.0, 62.0, 74.0, 168.0] {
            let r = self
                .command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, id, -1.0)
                .await;
            assert_eq!(r, Some(MavResult::MAV_RESULT_ACCEPTED));
        }
    }
}

fn command(cmd: MavCmd, p1: f32, p2: f32) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p1,
        param2: p2,
        command: cmd,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

const ARM: MavCmd = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;

/// The timestamp of a signed frame that `k` signed.
fn signed_timestamp(frame: &[u8], k: &SecretKey) -> u64 {
    let (_, ts, valid) = check(frame, k).expect("a signed frame");
    assert!(valid, "signature valid with the key");
    ts
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_correctly_signed_fresh_commands_are_obeyed() {
    let (_sim, port) = start_sim_with(
        &temp_dir("obey-out"),
        &temp_dir("obey-state"),
        &["--signing-passphrase", "secret"],
    );
    let mut good = Client::connect(port, 255, Some(key("secret"))).await;
    let hb = good.greet().await;
    // The telemetry is signed with the key.
    signed_timestamp(&hb, &key("secret"));
    good.quiet_streams().await;
    assert!(!good.armed().await);

    // Unsigned: its HEARTBEAT makes it a peer (it receives telemetry), its ARM is ignored.
    let mut plain = Client::connect(port, 254, None).await;
    plain.greet().await;
    assert!(plain.ignored(ARM, 1.0, 0.0).await, "unsigned ARM answered");
    // Wrong key: the same, with a signature that does not match.
    let mut wrong = Client::connect(port, 253, None).await;
    wrong.greet().await;
    wrong.key = Some(key("guess"));
    assert!(
        wrong.ignored(ARM, 1.0, 0.0).await,
        "wrongly signed ARM answered"
    );
    assert!(!good.armed().await, "armed by an untrusted client");

    // Signed: obeyed.
    assert_eq!(
        good.command(ARM, 1.0, 0.0).await,
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert!(good.armed().await);
    let disarm = good.frame(&command(ARM, 0.0, 0.0));
    good.send_bytes(&disarm).await;
    assert_eq!(
        good.ack(ARM, Duration::from_secs(5)).await,
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert!(!good.armed().await);
    assert_eq!(
        good.command(ARM, 1.0, 0.0).await,
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    // The recorded DISARM, played back byte for byte: refused.
    good.send_bytes(&disarm).await;
    assert_eq!(
        good.ack(ARM, SILENCE).await,
        None,
        "replayed DISARM answered"
    );
    assert!(good.armed().await, "disarmed by a replay");
    // A fresh one still works.
    assert_eq!(
        good.command(ARM, 0.0, 0.0).await,
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restart_refuses_timestamps_older_than_it_saw_and_sends_newer_ones() {
    let (out, state) = (temp_dir("restart-out"), temp_dir("restart-state"));
    let opts = ["--signing-passphrase", "secret"];
    let (sim, port) = start_sim_with(&out, &state, &opts);
    let mut c = Client::connect(port, 255, Some(key("secret"))).await;
    let mut newest_out = signed_timestamp(&c.greet().await, &key("secret"));
    c.quiet_streams().await;
    let arm_ts = (c.last_ts + 1).max(signing::now());
    let arm = c.frame_at(&command(ARM, 1.0, 0.0), arm_ts);
    c.send_bytes(&arm).await;
    assert_eq!(
        c.ack(ARM, Duration::from_secs(5)).await,
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    // The newest timestamp the vehicle sent before it died.
    let until = Instant::now() + Duration::from_millis(500);
    while let Some((_, _, b)) = c.recv(Duration::from_millis(100)).await {
        newest_out = newest_out.max(signed_timestamp(&b, &key("secret")));
        if Instant::now() > until {
            break;
        }
    }
    drop(sim); // killed: no chance to save anything at exit

    let (_sim, port) = start_sim_with(&out, &state, &opts);
    let mut c = Client::connect(port, 255, Some(key("secret"))).await;
    // An unsigned HEARTBEAT is enough to be heard; the stream's timestamps stay where they were.
    c.key = None;
    let hb = c.greet().await;
    assert!(
        signed_timestamp(&hb, &key("secret")) > newest_out,
        "the vehicle's timestamps went back after the restart"
    );
    c.key = Some(key("secret"));
    // Correctly signed, but older than the ARM the vehicle took before the restart.
    let stale = c.frame_at(
        &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 0.0, -1.0),
        arm_ts - 1,
    );
    c.send_bytes(&stale).await;
    assert_eq!(
        c.ack(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, SILENCE).await,
        None,
        "an old timestamp was taken after the restart"
    );
    c.send_bytes(&arm).await;
    assert_eq!(
        c.ack(ARM, SILENCE).await,
        None,
        "the old ARM was taken again"
    );
    assert!(!c.armed().await);
    // Newer ones are.
    assert_eq!(
        c.command(ARM, 1.0, 0.0).await,
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
}

fn setup_signing(k: &SecretKey) -> MavMessage {
    MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
        target_system: 1,
        target_component: 1,
        secret_key: *k.bytes(),
        initial_timestamp: signing::now(),
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn setup_signing_needs_the_flag_and_never_reaches_the_tlog() {
    // Without --allow-signing-setup an unsigned SETUP_SIGNING does nothing.
    let (sim, port) = start_sim_with(&temp_dir("nosetup-out"), &temp_dir("nosetup-state"), &[]);
    let mut c = Client::connect(port, 255, None).await;
    let hb = c.greet().await;
    assert!(check(&hb, &key("secret")).is_none(), "signing is off");
    c.send(&setup_signing(&key("secret"))).await;
    c.quiet_streams().await; // still unsigned, still obeyed
    drop(sim);

    // With it, the key is set: unsigned commands are refused from then on, signed ones obeyed,
    // and the key is stored (owner-only) so that a restart keeps signing.
    let (out, state) = (temp_dir("setup-out"), temp_dir("setup-state"));
    let (sim, port) = start_sim_with(&out, &state, &["--allow-signing-setup"]);
    let mut c = Client::connect(port, 255, None).await;
    c.greet().await;
    c.send(&setup_signing(&key("secret"))).await;
    assert!(c.ignored(ARM, 1.0, 0.0).await, "unsigned ARM after setup");
    c.key = Some(key("secret"));
    assert_eq!(
        c.command(ARM, 1.0, 0.0).await,
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    // Armed in lockstep, the telemetry floods the tlog; once it holds 64 kB, everything
    // logged around the SETUP_SIGNING has left the writer's buffer.
    let tlog_path = out.join("sim.tlog");
    let until = Instant::now() + Duration::from_secs(30);
    while std::fs::metadata(&tlog_path).map(|m| m.len()).unwrap_or(0) < 65536 {
        assert!(Instant::now() < until, "the tlog did not grow");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let stored = std::fs::read_to_string(state.join(signing::KEY_FILE)).expect("key stored");
    assert_eq!(stored.trim(), key("secret").to_hex());
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(state.join(signing::KEY_FILE))
            .expect("key file")
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600);
    }
    drop(sim);
    let tlog = std::fs::read(&tlog_path).expect("tlog written");
    let k = key("secret");
    assert!(
        !tlog.windows(32).any(|w| w == k.bytes()),
        "the key is in the tlog"
    );
}

#[test]
fn a_bad_key_file_is_refused_by_name() {
    let dir = temp_dir("badkey");
    std::fs::create_dir_all(&dir).expect("dir");
    let short = dir.join("short.key");
    std::fs::write(&short, "0123456789abcdef").expect("write");
    for (file, says) in [
        (short, "16 bytes; want 32 raw bytes or 64 hex digits"),
        (dir.join("missing.key"), "missing.key"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_sailmpc"))
            .args(["sim", "--lockstep", "--quiet", "--duration", "1", "--out"])
            .arg(dir.join("out"))
            .arg("--signing-key-file")
            .arg(&file)
            .output()
            .expect("run sim");
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(&file.display().to_string()) && err.contains(says),
            "{err}"
        );
    }
}
