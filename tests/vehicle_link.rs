//! The companion's vehicle link against the built-in emulator over real loopback TCP: lockstep
//! ticks on the vehicle's clock, the estimate against the emulator's true state (a shadow
//! vehicle given the same commands in-process), servo outputs, refused servos, RC override,
//! real-time ticks, the `.tlog` tap, and the collaborative MPC holding a heading over MAVLink.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{MavAutopilot, MavCmd, MavMessage, MavType};

use common::*;
use sailmpc::control::ControllerKind;
use sailmpc::link::{Decoder, Endpoint};
use sailmpc::model::{wrap_pi, Input, State};
use sailmpc::params::ParamStore;
use sailmpc::physics::{TimeMode, Vehicle};
use sailmpc::scenario::{simulate, Scenario, Timing};
use sailmpc::vehicle_link::view::VehicleView;
use sailmpc::vehicle_link::{
    LinkConfig, LinkFrame, Notice, ServoConfig, ServoPath, VehicleLink, VehicleLinkError,
    SERVO_HOLD_MS, VEHICLE_LINK_PARAMS,
};

const PERIOD_MS: u64 = 500;
const LOCKSTEP: TimeMode = TimeMode::Lockstep { period_s: 0.5 };

fn sidewind() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/sidewind.toml");
    Scenario::from_file(&path).expect("sidewind scenario")
}

async fn connect(addr: std::net::SocketAddr, cfg: LinkConfig) -> VehicleLink {
    let endpoint = Endpoint::TcpOut(addr.to_string());
    tokio::time::timeout(WAIT, VehicleLink::connect_with(&endpoint, cfg))
        .await
        .expect("connect in time")
        .expect("connect")
}

/// The emulator's truth, replayed in-process: same scenario, same commands at the same times.
struct Shadow {
    vehicle: Vehicle,
    /// State at every integration step, by ms.
    states: BTreeMap<u64, State>,
}

impl Shadow {
    fn new(scenario: &Scenario) -> Self {
        let vehicle = vehicle(scenario, None);
        let states = [(0, *vehicle.state())].into();
        Shadow { vehicle, states }
    }

    /// The companion's servo contract, as the link sends it: both pulses, held 600 ms.
    fn command(&mut self, rudder: u16, sail: u16) {
        let hold = f32::from(SERVO_HOLD_MS);
        let mut msg = command(MavCmd::MAV_CMD_USER_1, f32::from(rudder), f32::from(sail));
        if let MavMessage::COMMAND_LONG(c) = &mut msg {
            c.param3 = hold;
        }
        self.vehicle.handle(COMPANION, &msg);
    }

    fn advance_to_ms(&mut self, t_ms: u64) {
        let step = self.vehicle.step_us();
        while self.vehicle.time_us() + step <= t_ms * 1000 {
            self.vehicle.advance_to(self.vehicle.time_us() + step);
            let s = *self.vehicle.state();
            self.states.insert(self.vehicle.time_us() / 1000, s);
        }
    }

    fn at(&self, t_ms: u64) -> &State {
        self.states.get(&t_ms).expect("a truth sample at that time")
    }
}

fn ground_velocity(s: &State) -> (f64, f64) {
    let (sin, cos) = s.heading.sin_cos();
    let sway = s.sway * s.heel.cos();
    (s.surge * cos - sway * sin, s.surge * sin + sway * cos)
}

/// Checks the view against the truth at the times its inputs were measured.
fn check_against_truth(view: &VehicleView, shadow: &Shadow, tick_ms: u64) {
    let att = view.attitude().expect("attitude");
    let truth = shadow.at(att.time_ms);
    assert!(tick_ms - att.time_ms <= 100, "attitude at 10 Hz");
    let a = att.value;
    assert!(wrap_pi(a.heading - truth.heading).abs() < 1e-5);
    assert!((a.roll - truth.heel).abs() < 1e-5);
    assert!((a.yaw_rate - truth.yaw_rate).abs() < 1e-5);
    assert!((a.roll_rate - truth.roll_rate).abs() < 1e-5);
    let local = view.local_fix().expect("LOCAL_POSITION_NED");
    assert!(tick_ms - local.time_ms <= 200, "position at 5 Hz");
    let truth = shadow.at(local.time_ms);
    let (vn, ve) = ground_velocity(truth);
    let l = local.value;
    assert!((l.north - truth.north).abs() < 1e-3 && (l.east - truth.east).abs() < 1e-3);
    assert!((l.v_north - vn).abs() < 1e-4 && (l.v_east - ve).abs() < 1e-4);
    // When every input is from the tick's instant the whole state must match.
    if view.state_time_ms() == Some(tick_ms) {
        let s = view.state().expect("state");
        let t = shadow.at(tick_ms);
        for (got, want) in s.to_array().iter().zip(t.to_array()) {
            assert!((got - want).abs() < 1e-3, "{s:?} vs {t:?}");
        }
    }
}

#[tokio::test]
async fn lockstep_ticks_are_one_period_apart_and_the_estimate_is_the_emulators_truth() {
    let scenario = sidewind();
    let addr = start_tcp(vehicle(&scenario, None), LOCKSTEP).await;
    let cfg = LinkConfig {
        tap_capacity: 1 << 16,
        ..LinkConfig::new(COMPANION, 1, true)
    };
    let mut link = connect(addr, cfg).await;
    let mut tap = link.take_tap().expect("tap");
    let mut shadow = Shadow::new(&scenario);

    let input = Input::from_degrees(20.0, 5.0);
    let servos = ServoConfig::default();
    let (rudder, sail) = (servos.rudder_pwm(input.rudder), servos.sail_pwm(input.sail));
    assert_eq!((rudder, sail), (1571, 1222));

    let n = 40u64;
    let mut times = Vec::new();
    let mut full_checks = 0;
    let mut last = None;
    for k in 0..=n {
        let tick = link.next_tick(PERIOD_MS).await.expect("tick");
        assert!(tick.lockstep);
        times.push(tick.time_ms);
        assert!(
            tick.view.state().is_some(),
            "a state from the first tick on"
        );
        assert!(tick.view.wind().is_some(), "and the wind");
        check_against_truth(&tick.view, &shadow, tick.time_ms);
        if tick.view.state_time_ms() == Some(tick.time_ms) {
            full_checks += 1;
        }
        if k == n {
            last = Some(tick);
            break;
        }
        link.command(Some(input)).await.expect("command");
        shadow.command(rudder, sail);
        shadow.advance_to_ms(tick.time_ms + PERIOD_MS);
    }
    let want: Vec<u64> = (0..=n).map(|k| k * PERIOD_MS).collect();
    assert_eq!(times, want, "exactly one period apart on the vehicle clock");
    assert!(full_checks >= 20, "{full_checks}");
    let last = last.expect("last tick");
    assert_eq!(
        last.view.time_ms(),
        n * PERIOD_MS,
        "simulated time advanced n periods"
    );
    let pwm = last.view.servo_pwm().expect("SERVO_OUTPUT_RAW").value;
    assert_eq!((pwm[0], pwm[3]), (rudder, sail), "the emulator's servos");
    assert_eq!(link.refused_servo_commands(), 0);
    assert_eq!(link.servo_commands_sent(), n, "one MAV_CMD_USER_1 a period");
    assert_eq!(link.servo_path(), ServoPath::Accepted);
    let hb = last.view.heartbeat().expect("vehicle heartbeat").value;
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_SURFACE_BOAT);
    assert!(hb.armed);
    let home = last.view.home_point().expect("home");
    assert_eq!(
        home.source,
        sailmpc::vehicle_link::view::HomeSource::HomePosition
    );
    // Positive rudder turns the bow to starboard: the truth and the estimate agree it did.
    let turned = wrap_pi(shadow.at(3000).heading - shadow.at(0).heading);
    assert!(turned > 0.0, "heading change over 3 s: {turned}");
    assert_eq!(last.view.rejected(), 0);

    // The tap saw every frame both ways, as .tlog records.
    let mut frames: Vec<LinkFrame> = Vec::new();
    while let Ok(f) = tap.try_recv() {
        frames.push(f);
    }
    assert_eq!(link.tapped_frames_dropped(), 0);
    let decode = |dir| {
        let mut d = Decoder::new();
        let mut out = Vec::new();
        for f in frames.iter().filter(|f| f.direction == dir) {
            let rec = f.tlog_record();
            assert_eq!(
                u64::from_be_bytes(rec[..8].try_into().expect("8")),
                f.unix_us
            );
            d.push(&rec[8..]);
            while let Some(m) = d.next_message() {
                out.push(m);
            }
        }
        out
    };
    use sailmpc::vehicle_link::Direction;
    let inbound = decode(Direction::Inbound);
    let attitudes = inbound
        .iter()
        .filter(|(_, m)| matches!(m, MavMessage::ATTITUDE(_)))
        .count();
    assert_eq!(
        attitudes as u64,
        1 + n * PERIOD_MS / 100,
        "snapshot + 10 Hz"
    );
    let outbound = decode(Direction::Outbound);
    let (h, first) = &outbound[0];
    assert_eq!((h.system_id, h.component_id), (1, 191));
    match first {
        MavMessage::HEARTBEAT(hb) => {
            assert_eq!(hb.mavtype, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
            assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_INVALID);
        }
        other => panic!("first frame sent: {other:?}"),
    }
    let markers = outbound
        .iter()
        .filter(|(_, m)| sailmpc::physics::Marker::parse(m).is_some())
        .count();
    assert_eq!(markers as u64, n);
}

fn store_with(settings: &[(&str, f32)]) -> ParamStore {
    let mut store = ParamStore::new(&[VEHICLE_LINK_PARAMS]).expect("table");
    for (name, value) in settings {
        store.set(name, *value).expect("in range");
    }
    store
}

#[tokio::test]
async fn refused_servo_commands_are_counted_and_explained() {
    let scenario = sidewind();
    // As on ArduPilot, DO_SET_SERVO is refused on outputs a function drives (SERVO1 steering,
    // SERVO4 mainsail); SERVO2 has none, so a sail there is obeyed.
    let addr = start_tcp(vehicle(&scenario, None), LOCKSTEP).await;
    let store = store_with(&[("SERVO_MODE", 0.0), ("SERVO_SAIL_CH", 2.0)]);
    let cfg = LinkConfig::from_params(&store, COMPANION, true).expect("config");
    let mut link = connect(addr, cfg).await;
    let mut notices = Vec::new();
    let n = 5;
    for _ in 0..n {
        let tick = link.next_tick(PERIOD_MS).await.expect("tick");
        notices.extend(tick.notices);
        link.command(Some(Input::from_degrees(30.0, 0.0)))
            .await
            .expect("command");
    }
    let tick = link.next_tick(PERIOD_MS).await.expect("tick");
    notices.extend(tick.notices);
    assert_eq!(
        link.refused_servo_commands(),
        n,
        "every rudder command, no sail one"
    );
    let refused: Vec<&Notice> = notices
        .iter()
        .filter(|n| matches!(n, Notice::ServoRefused { .. }))
        .collect();
    assert_eq!(refused.len(), 1, "explained once: {notices:?}");
    match refused[0] {
        Notice::ServoRefused { channel, text, .. } => {
            assert_eq!(*channel, Some(1));
            assert!(text.contains("SERVO1_FUNCTION"), "{text}");
        }
        _ => unreachable!(),
    }
}

#[tokio::test]
async fn rc_override_is_obeyed_only_from_the_flight_controllers_ground_station() {
    let scenario = sidewind();
    let input = Input::from_degrees(45.0, -10.0);
    let store = store_with(&[("SERVO_MODE", 1.0)]);
    let cfg = LinkConfig::from_params(&store, COMPANION, true).expect("config");
    let mut outputs = Vec::new();
    // The companion is system 1; the emulator, like ArduPilot, takes overrides from SYSID_MYGCS
    // (255) only, unless that is set to the companion's system.
    for settings in [&[][..], &[("SYSID_MYGCS", 1.0)][..]] {
        let addr = start_tcp(vehicle_with(&scenario, None, settings), LOCKSTEP).await;
        let mut link = connect(addr, cfg).await;
        for _ in 0..4 {
            link.next_tick(PERIOD_MS).await.expect("tick");
            link.command(Some(input)).await.expect("command");
        }
        let tick = link.next_tick(PERIOD_MS).await.expect("tick");
        assert_eq!(tick.time_ms, 4 * PERIOD_MS);
        let pwm = tick.view.servo_pwm().expect("servo outputs").value;
        outputs.push((pwm[0], pwm[3]));
    }
    assert_ne!(outputs[0], (1357, 1500), "dropped from system 1");
    assert_eq!(outputs[1], (1357, 1500), "obeyed with SYSID_MYGCS 1");
}

#[tokio::test]
async fn ticking_without_a_command_keeps_simulated_time_flowing() {
    let addr = start_tcp(vehicle(&four_point(), None), LOCKSTEP).await;
    let mut link = connect(addr, LinkConfig::new(COMPANION, 1, true)).await;
    // The link's period, not the emulator's 0.5 s, sets the pace.
    let mut t = Vec::new();
    for _ in 0..4 {
        t.push(link.next_tick(200).await.expect("tick").time_ms);
    }
    assert_eq!(t, vec![0, 200, 400, 600]);
    link.command(None).await.expect("nothing to send");
    // 25 ms is not a whole number of the emulator's 20 ms steps: it advances one step (to
    // 820 ms), and that early marker is answered with the 5 ms remaining (one more step).
    let mut t = Vec::new();
    for _ in 0..5 {
        t.push(link.next_tick(25).await.expect("tick").time_ms);
    }
    assert_eq!(t, vec![800, 840, 860, 880, 900]);
}

#[tokio::test]
async fn real_time_ticks_follow_the_vehicle_clock() {
    let speedup = 20.0;
    let addr = start_tcp(vehicle(&four_point(), None), TimeMode::RealTime { speedup }).await;
    let mut link = connect(addr, LinkConfig::new(COMPANION, 1, false)).await;
    let first = link.next_tick(PERIOD_MS).await.expect("tick");
    assert!(!first.lockstep);
    let mut prev = first.time_ms;
    let mut have_state = false;
    for k in 1..=8u64 {
        let tick = link.next_tick(PERIOD_MS).await.expect("tick");
        // Due times are on the grid t0 + k * period; a late reader skips, never ticks early.
        assert!(
            tick.time_ms >= first.time_ms + k * PERIOD_MS,
            "{k}: {}",
            tick.time_ms
        );
        assert!(tick.time_ms > prev);
        prev = tick.time_ms;
        have_state |= tick.view.state().is_some();
        link.command(Some(Input::from_degrees(30.0, 0.0)))
            .await
            .expect("command");
    }
    assert!(have_state);
}

#[tokio::test]
async fn a_missing_vehicle_is_named_in_the_error() {
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
        l.local_addr().expect("addr").port()
    };
    let endpoint: Endpoint = format!("tcpout:127.0.0.1:{port}")
        .parse()
        .expect("endpoint");
    let cfg = LinkConfig {
        connect_timeout: Duration::from_millis(600),
        ..LinkConfig::new(COMPANION, 1, true)
    };
    let err = match VehicleLink::connect_with(&endpoint, cfg).await {
        Err(e) => e,
        Ok(_) => panic!("nothing listens on {port}"),
    };
    assert!(matches!(err, VehicleLinkError::Connect { .. }));
    let text = err.to_string();
    assert!(text.contains(&format!("tcpout:127.0.0.1:{port}")), "{text}");
}

#[tokio::test]
async fn the_collaborative_mpc_holds_heading_90_in_the_side_wind_over_mavlink() {
    let scenario = sidewind();
    let heading_ref = 90f64.to_radians();
    let params = sailmpc::default_params();
    let addr = start_tcp(vehicle(&scenario, None), LOCKSTEP).await;
    let mut link = connect(addr, LinkConfig::new(COMPANION, 1, true)).await;
    let mut controller = ControllerKind::Collaborative.build(&scenario.boat, &params);
    let end_ms = 45_000;
    let started = Instant::now();
    let state = loop {
        let tick = link.next_tick(PERIOD_MS).await.expect("tick");
        let state = tick.view.state().expect("state");
        let wind = tick.view.wind().expect("wind");
        if tick.time_ms >= end_ms {
            break state;
        }
        let t = tick.time_ms as f64 / 1000.0;
        let cmd = controller.command(t, &state, &wind, heading_ref);
        link.command(Some(cmd.input)).await.expect("command");
    };
    let wall = started.elapsed().as_secs_f64();
    let err_deg = wrap_pi(state.heading - heading_ref).to_degrees();

    // The same controller in-process, for reference.
    let mut reference = ControllerKind::Collaborative.build(&scenario.boat, &params);
    let mut law = Hold(&mut *reference, heading_ref);
    let series = simulate(
        &scenario,
        &scenario.wind.field(),
        Timing::default(),
        45.0,
        &mut law,
        &mut |_| {},
    );
    let in_process = series.samples.last().expect("samples").state;
    let ref_err = wrap_pi(in_process.heading - heading_ref).to_degrees();
    let speedup = 45.0 / wall;
    eprintln!(
        "collaborative MPC over MAVLink lockstep: yaw error at 45 s {err_deg:.3} deg \
         (in-process {ref_err:.3} deg), roll {:.2} deg; 45 s simulated in {wall:.3} s wall \
         = {speedup:.0}x real time",
        state.heel.to_degrees()
    );
    assert!(err_deg.abs() < 2.0, "yaw error {err_deg} deg");
    assert!(speedup > 10.0, "speed-up {speedup}");
}

/// A control law holding one heading with a controller.
struct Hold<'a>(&'a mut dyn sailmpc::control::Controller, f64);

impl sailmpc::scenario::ControlLaw for Hold<'_> {
    fn control(
        &mut self,
        t: f64,
        state: &State,
        wind: &sailmpc::model::TrueWind,
    ) -> (Input, sailmpc::scenario::Annotations) {
        let cmd = self.0.command(t, state, wind, self.1);
        (cmd.input, Default::default())
    }
}

// REQUEST_DATA_STREAM is deprecated; old firmware is what this test is about.
#[allow(deprecated)]
#[tokio::test]
async fn legacy_data_streams_set_the_rates_on_old_firmware() {
    use sailmpc::vehicle_link::{Direction, StreamRequest};
    let addr = start_tcp(vehicle(&four_point(), None), LOCKSTEP).await;
    let cfg = LinkConfig {
        streams: StreamRequest::DataStream,
        tap_capacity: 1 << 14,
        ..LinkConfig::new(COMPANION, 1, true)
    };
    let mut link = connect(addr, cfg).await;
    let mut tap = link.take_tap().expect("tap");
    for _ in 0..=10 {
        link.next_tick(PERIOD_MS).await.expect("tick");
        link.command(None).await.expect("marker");
    }
    let mut d = Decoder::new();
    let (mut servo_raw, mut requests) = (0, 0);
    while let Ok(f) = tap.try_recv() {
        d.push(&f.bytes);
        while let Some((_, m)) = d.next_message() {
            match (f.direction, m) {
                (Direction::Inbound, MavMessage::SERVO_OUTPUT_RAW(_)) => servo_raw += 1,
                (Direction::Outbound, MavMessage::REQUEST_DATA_STREAM(_)) => requests += 1,
                (Direction::Outbound, MavMessage::COMMAND_LONG(c)) => assert_ne!(
                    c.command,
                    mavlink::dialects::ardupilotmega::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
                ),
                _ => {}
            }
        }
    }
    assert_eq!(requests, 4);
    // RC_CHANNELS at 2 Hz instead of the emulator's default 5 Hz: the snapshot + 5 s * 2 Hz.
    assert_eq!(servo_raw, 11);
}

#[tokio::test]
async fn the_link_also_runs_over_udp() {
    let endpoint: Endpoint = "udpin:127.0.0.1:0".parse().expect("endpoint");
    let server = sailmpc::physics::Server::bind(&endpoint)
        .await
        .expect("bind");
    let addr = server.local_addr().expect("addr");
    tokio::spawn(server.run(vehicle(&sidewind(), None), LOCKSTEP));
    let out: Endpoint = format!("udpout:{addr}").parse().expect("endpoint");
    let mut link = tokio::time::timeout(WAIT, VehicleLink::connect(&out, COMPANION, 1, true))
        .await
        .expect("in time")
        .expect("connect");
    let mut times = Vec::new();
    for _ in 0..6 {
        let tick = link.next_tick(PERIOD_MS).await.expect("tick");
        assert!(tick.view.state().is_some());
        times.push(tick.time_ms);
        link.command(Some(Input::from_degrees(20.0, 0.0)))
            .await
            .expect("command");
    }
    assert_eq!(times, vec![0, 500, 1000, 1500, 2000, 2500]);
    assert_eq!(link.refused_servo_commands(), 0);
}

#[tokio::test]
async fn after_a_flight_controller_reboot_the_streams_are_asked_for_again() {
    let addr = start_tcp(vehicle(&four_point(), None), LOCKSTEP).await;
    let cfg = LinkConfig {
        tap_capacity: 1 << 16,
        ..LinkConfig::new(COMPANION, 1, true)
    };
    let mut link = connect(addr, cfg).await;
    let mut tap = link.take_tap().expect("tap");
    // Local positions the companion received in `ticks` periods.
    async fn local_positions(
        link: &mut VehicleLink,
        tap: &mut tokio::sync::mpsc::Receiver<LinkFrame>,
        ticks: usize,
        notices: &mut Vec<Notice>,
    ) -> usize {
        while tap.try_recv().is_ok() {}
        for _ in 0..ticks {
            let tick = link.next_tick(PERIOD_MS).await.expect("tick");
            notices.extend(tick.notices);
            link.command(None).await.expect("answer");
        }
        let mut d = Decoder::new();
        let mut n = 0;
        while let Ok(f) = tap.try_recv() {
            if f.direction == sailmpc::vehicle_link::Direction::Inbound {
                d.push(&f.tlog_record()[8..]);
                while let Some((_, m)) = d.next_message() {
                    n += usize::from(matches!(m, MavMessage::LOCAL_POSITION_NED(_)));
                }
            }
        }
        n
    }
    let mut notices = Vec::new();
    // Up longer than a reboot's backward step of the clock needs to be seen (10 s).
    local_positions(&mut link, &mut tap, 26, &mut notices).await;
    let before = local_positions(&mut link, &mut tap, 10, &mut notices).await;
    assert!(before >= 45, "10 Hz asked for: {before} in 5 s");
    let mut reboot = command(MavCmd::MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1.0, 0.0);
    if let MavMessage::COMMAND_LONG(c) = &mut reboot {
        c.param6 = 20_190_226.0; // ArduPilot's force value: the emulator is always armed
    }
    link.send(reboot).expect("send");
    assert!(!notices.iter().any(|n| matches!(n, Notice::Rebooted)));
    local_positions(&mut link, &mut tap, 4, &mut notices).await;
    assert_eq!(
        notices
            .iter()
            .filter(|n| matches!(n, Notice::Rebooted))
            .count(),
        1,
        "{notices:?}"
    );
    // Without asking again the emulator would be back at its default 5 Hz.
    let after = local_positions(&mut link, &mut tap, 10, &mut notices).await;
    assert!(after >= 45, "asked again after the reboot: {after} in 5 s");
}

/// A flight controller driven by hand on a loopback TCP connection: the test writes its
/// telemetry frame by frame and reads what the link sends.
struct HandFc {
    stream: tokio::net::TcpStream,
    framer: sailmpc::link::Framer,
    decoder: Decoder,
}

impl HandFc {
    async fn attitude_at(&mut self, t_ms: u32) {
        use tokio::io::AsyncWriteExt;
        let msg = MavMessage::ATTITUDE(mavlink::dialects::ardupilotmega::ATTITUDE_DATA {
            time_boot_ms: t_ms,
            roll: 0.0,
            pitch: 0.0,
            yaw: 1.0,
            rollspeed: 0.0,
            pitchspeed: 0.0,
            yawspeed: 0.0,
        });
        let bytes = self.framer.frame(&msg);
        self.stream.write_all(&bytes).await.expect("write");
    }

    /// Every message the link has sent so far (waiting `settle` for stragglers).
    async fn received(&mut self, settle: Duration) -> Vec<MavMessage> {
        use tokio::io::AsyncReadExt;
        let mut buf = [0u8; 4096];
        let mut out = Vec::new();
        while let Ok(Ok(n)) = tokio::time::timeout(settle, self.stream.read(&mut buf)).await {
            if n == 0 {
                break;
            }
            self.decoder.push(&buf[..n]);
            while let Some((_, m)) = self.decoder.next_message() {
                out.push(m);
            }
        }
        out
    }
}

#[tokio::test]
async fn a_paced_link_ticks_only_at_a_sync_and_answers_after_its_commands() {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let addr = listener.local_addr().expect("addr");
    let cfg = LinkConfig::new((1, 191), 1, false);
    let (link, accepted) = tokio::join!(connect(addr, cfg), listener.accept());
    let mut link = link;
    let (stream, _) = accepted.expect("accept");
    let mut fc = HandFc {
        stream,
        framer: sailmpc::link::Framer::new(1, 1),
        decoder: Decoder::new(),
    };
    let (pacer, mut handle) = sailmpc::vehicle_link::pacer();
    link.pace_with(pacer).expect("pace");
    let patience = Duration::from_secs(5);
    // The link's first word: nothing due yet, sync from now on.
    tokio::time::timeout(WAIT, async {
        while handle.attached().is_none() {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    })
    .await
    .expect("the link attaches");
    fc.received(Duration::from_millis(100)).await;

    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let ticker = tokio::spawn(async move {
        let mut times = Vec::new();
        for _ in 0..3 {
            let tick = link.next_tick(100).await.expect("tick");
            times.push(tick.time_ms);
            // A command each tick: the servo contract, then the sync answer.
            link.command(Some(Input {
                sail: 0.3,
                rudder: 0.1,
            }))
            .await
            .expect("command");
        }
        // The link stays up until the test has its last answer.
        let _ = stopped.await;
        times
    });

    // Telemetry at 0..=40 ms, read by the link as it comes: no tick without a sync.
    for t in (0..=40).step_by(20) {
        fc.attitude_at(t).await;
    }
    let before = fc.received(Duration::from_millis(200)).await;
    assert!(
        !before.iter().any(
            |m| matches!(m, MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_USER_1)
        ),
        "no command before a sync: {before:?}"
    );
    // The sync: a tick at 40 ms, its command on the wire before the answer.
    let a = handle.sync(patience).await.expect("sync");
    assert_eq!(a.next_due_ms, 140, "the next tick is one period later");
    let cmds = fc.received(Duration::from_millis(50)).await;
    assert!(
        cmds.iter().any(
            |m| matches!(m, MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_USER_1)
        ),
        "the tick's command came before the answer: {cmds:?}"
    );
    // Not due yet at 120 ms: answered at once, no tick, no command.
    fc.attitude_at(120).await;
    let a = handle.sync(patience).await.expect("sync");
    assert_eq!(a.next_due_ms, 140);
    let none = fc.received(Duration::from_millis(50)).await;
    assert!(
        !none.iter().any(
            |m| matches!(m, MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_USER_1)
        ),
        "{none:?}"
    );
    // Due: 160 ms, then 260 ms.
    fc.attitude_at(160).await;
    assert_eq!(handle.sync(patience).await.expect("sync").next_due_ms, 240);
    fc.attitude_at(260).await;
    assert_eq!(handle.sync(patience).await.expect("sync").next_due_ms, 340);
    let _ = stop.send(());
    let times = tokio::time::timeout(WAIT, ticker)
        .await
        .expect("ticks in time")
        .expect("ticker");
    assert_eq!(times, vec![40, 160, 260]);
}
