//! The companion behind a flight controller in lockstep asks for the mission inside its first
//! tick, never at connect. Sent at connect, the request raced the flight controller's first
//! marker: its MISSION_COUNT landed in the first or the second tick as the processes happened
//! to be scheduled, and about one lockstep `sim` in ten sailed a different course. Here a
//! stand-in flight controller on a real loopback TCP socket holds its first marker back, so
//! the order is forced rather than left to the scheduler: everything the companion sends
//! before that marker must not include MISSION_REQUEST_LIST, and the request must come in
//! the tick the marker opens, before the companion's answer to it. Every wait is bounded.

use std::io::{ErrorKind, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA,
};
use sailmpc::companion::behind::{self, BehindConfig};
use sailmpc::link::{Decoder, Framer};
use sailmpc::model::Boat;
use sailmpc::protocol::lockstep::{emulator_marker, Marker};

/// The stand-in flight controller: system 1, component 1, one accepted TCP connection.
struct FlightController {
    stream: TcpStream,
    framer: Framer,
    decoder: Decoder,
}

impl FlightController {
    fn send(&mut self, msg: &MavMessage) {
        let bytes = self.framer.frame(msg);
        self.stream
            .write_all(&bytes)
            .expect("write to the companion");
    }

    /// Every message the companion sends within `window`, in order.
    fn gather(&mut self, window: Duration) -> Vec<MavMessage> {
        let deadline = Instant::now() + window;
        let mut got = Vec::new();
        let mut buf = [0u8; 4096];
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            while let Some((_, msg)) = self.decoder.next_message() {
                got.push(msg);
            }
            self.stream
                .set_read_timeout(Some(left.max(Duration::from_millis(1))))
                .expect("timeout");
            match self.stream.read(&mut buf) {
                Ok(0) => panic!("the companion closed the link"),
                Ok(n) => self.decoder.push(&buf[..n]),
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
                Err(e) => panic!("link: {e}"),
            }
        }
        while let Some((_, msg)) = self.decoder.next_message() {
            got.push(msg);
        }
        got
    }
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_SURFACE_BOAT,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    })
}

fn is_mission_request_list(m: &MavMessage) -> bool {
    matches!(m, MavMessage::MISSION_REQUEST_LIST(_))
}

#[test]
fn the_mission_is_asked_for_in_the_first_tick_not_at_connect() {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = listener.local_addr().expect("addr").port();
    // The companion as `sim --lockstep` runs it (the command line has no lockstep behind a
    // flight controller: only the emulator's flight controller speaks the marker).
    let runtime = tokio::runtime::Runtime::new().expect("a runtime");
    let vehicle = format!("tcpout:127.0.0.1:{port}")
        .parse()
        .expect("an endpoint");
    runtime.spawn(behind::run(BehindConfig {
        vehicle,
        boat: Boat::fujin(),
        params: sailmpc::default_params(),
        duration_s: Some(60.0),
        lockstep: true,
        tlog: None,
        pacer: None,
        stop: None,
    }));
    listener.set_nonblocking(true).expect("nonblocking");
    let deadline = Instant::now() + Duration::from_secs(20);
    let stream = loop {
        match listener.accept() {
            Ok((s, _)) => break s,
            Err(e) if e.kind() == ErrorKind::WouldBlock && Instant::now() < deadline => {
                std::thread::sleep(Duration::from_millis(20))
            }
            Err(e) => panic!("the companion did not connect within 20 s: {e}"),
        }
    };
    stream.set_nonblocking(false).expect("blocking");
    let mut fc = FlightController {
        stream,
        framer: Framer::new(1, 1),
        decoder: Decoder::new(),
    };

    // Connected, heard from, but no marker yet: the companion introduces itself (its
    // HEARTBEAT and stream requests) and must not ask for the mission.
    fc.send(&heartbeat());
    let before = fc.gather(Duration::from_millis(1500));
    assert!(
        before.iter().any(|m| matches!(m, MavMessage::HEARTBEAT(_))),
        "the companion said nothing in 1.5 s after connecting: {before:?}"
    );
    assert!(
        !before.iter().any(is_mission_request_list),
        "MISSION_REQUEST_LIST before the first lockstep marker (it races the marker): {before:?}"
    );

    // The first marker opens the first tick: the request comes in it, before the answer.
    fc.send(&heartbeat());
    fc.send(&emulator_marker(0).message());
    let first_tick = fc.gather(Duration::from_millis(3000));
    let request = first_tick.iter().position(is_mission_request_list);
    let answer = first_tick.iter().position(|m| Marker::parse(m).is_some());
    match (request, answer) {
        (Some(r), Some(a)) => assert!(
            r < a,
            "the request came after the companion's answer to the marker: {first_tick:?}"
        ),
        _ => panic!(
            "wanted MISSION_REQUEST_LIST then the companion's marker in the first tick, got {first_tick:?}"
        ),
    }
    runtime.shutdown_background();
}
