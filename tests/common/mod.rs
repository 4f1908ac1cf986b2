//! A small MAVLink test client over real loopback sockets, built on the crate's framing, and
//! helpers to start an emulator on a free port. Every wait is bounded.

#![allow(dead_code)]

pub mod firmware;
pub mod gcs;

use std::net::SocketAddr;
use std::path::Path;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage, MavResult, COMMAND_LONG_DATA};
use mavlink::MavHeader;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use sailmpc::link::{Decoder, Endpoint, Framer};
use sailmpc::physics::{params, Marker, Server, TimeMode, Vehicle, VehicleConfig};
use sailmpc::protocol::outputs;
use sailmpc::scenario::Scenario;

/// Longest wait for any one message; generous, since test machines are shared.
pub const WAIT: Duration = Duration::from_secs(20);

/// The companion's ids on the vehicle link (docs/architecture.md).
pub const COMPANION: (u8, u8) = (1, 191);

/// The four-point scenario of the repository.
pub fn four_point() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/four_point.toml");
    Scenario::from_file(&path).expect("four_point scenario")
}

/// A vehicle on `scenario`, noise off unless a seed is given.
pub fn vehicle(scenario: &Scenario, noise_seed: Option<u64>) -> Vehicle {
    vehicle_with(scenario, noise_seed, &[])
}

/// `vehicle` with some of the emulator's parameters set (`SYSID_MYGCS`, `SERVO1_FUNCTION`, ...).
pub fn vehicle_with(
    scenario: &Scenario,
    noise_seed: Option<u64>,
    settings: &[(&str, f32)],
) -> Vehicle {
    let mut store = params::store();
    if noise_seed.is_none() {
        params::silence(&mut store);
    }
    for (name, value) in settings {
        store.set(name, *value).expect("a setting in range");
    }
    let config = VehicleConfig {
        noise_seed: noise_seed.unwrap_or(0),
        ..Default::default()
    };
    Vehicle::new(scenario, config, store)
}

/// `vehicle` with SERVO1 and SERVO4 given function 0 (instead of ArduPilot's GroundSteering
/// and MainSail), so DO_SET_SERVO drives the rudder and sail directly.
pub fn vehicle_with_free_outputs(scenario: &Scenario, noise_seed: Option<u64>) -> Vehicle {
    vehicle_with(
        scenario,
        noise_seed,
        &[
            (outputs::SERVO_FUNCTIONS[0], 0.0),
            (outputs::SERVO_FUNCTIONS[3], 0.0),
        ],
    )
}

/// Starts an emulator for `vehicle` on a free loopback TCP port.
pub async fn start_tcp(vehicle: Vehicle, mode: TimeMode) -> SocketAddr {
    let endpoint: Endpoint = "tcpin:127.0.0.1:0".parse().expect("endpoint");
    let server = Server::bind(&endpoint).await.expect("bind");
    let addr = server.local_addr().expect("local addr");
    tokio::spawn(server.run(vehicle, mode));
    addr
}

/// A DO_SET_SERVO for the vehicle.
pub fn set_servo(channel: u8, pwm: u16) -> MavMessage {
    command(MavCmd::MAV_CMD_DO_SET_SERVO, channel as f32, pwm as f32)
}

/// A COMMAND_LONG for system 1, component 1.
pub fn command(cmd: MavCmd, p1: f32, p2: f32) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p1,
        param2: p2,
        command: cmd,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

/// A TCP MAVLink client.
pub struct Client {
    stream: TcpStream,
    decoder: Decoder,
    framer: Framer,
}

impl Client {
    /// Connects to the emulator as the companion.
    pub async fn connect(addr: SocketAddr) -> Client {
        Client::connect_as(addr, COMPANION).await
    }

    /// Connects to the emulator sending as `ids` (system, component).
    pub async fn connect_as(addr: SocketAddr, ids: (u8, u8)) -> Client {
        let stream = tokio::time::timeout(WAIT, TcpStream::connect(addr))
            .await
            .expect("connect in time")
            .expect("connect");
        Client {
            stream,
            decoder: Decoder::new(),
            framer: Framer::new(ids.0, ids.1),
        }
    }

    /// Sends one message.
    pub async fn send(&mut self, msg: &MavMessage) {
        let bytes = self.framer.frame(msg);
        self.stream.write_all(&bytes).await.expect("send");
    }

    /// The next message.
    pub async fn recv(&mut self) -> (MavHeader, MavMessage) {
        let mut buf = [0u8; 4096];
        loop {
            if let Some(m) = self.decoder.next_message() {
                return m;
            }
            let n = tokio::time::timeout(WAIT, self.stream.read(&mut buf))
                .await
                .expect("a message in time")
                .expect("read");
            assert!(n > 0, "emulator closed the connection");
            self.decoder.push(&buf[..n]);
        }
    }

    /// Every message up to and including the next LOCKSTEP marker, and the marker.
    pub async fn until_marker(&mut self) -> (Vec<(MavHeader, MavMessage)>, Marker) {
        let mut batch = Vec::new();
        loop {
            let (h, m) = self.recv().await;
            let marker = Marker::parse(&m);
            batch.push((h, m));
            if let Some(marker) = marker {
                return (batch, marker);
            }
        }
    }

    /// Sends a command and waits for its COMMAND_ACK, returning the result.
    pub async fn command(&mut self, msg: &MavMessage) -> MavResult {
        self.send(msg).await;
        loop {
            if let (_, MavMessage::COMMAND_ACK(a)) = self.recv().await {
                return a.result;
            }
        }
    }

    /// Sends a command and returns its COMMAND_ACK result and the next STATUSTEXT after it
    /// (for a refusal that explains itself).
    pub async fn command_with_text(&mut self, msg: &MavMessage) -> (MavResult, String) {
        let result = self.command(msg).await;
        loop {
            if let (_, MavMessage::STATUSTEXT(t)) = self.recv().await {
                return (result, t.text.to_str().unwrap_or("").to_string());
            }
        }
    }

    /// Answers marker `at`: advances one default period and returns the batch.
    pub async fn step(&mut self, at: &Marker) -> (Vec<(MavHeader, MavMessage)>, Marker) {
        let go = Marker {
            time_boot_ms: at.time_boot_ms,
            value: 0.0,
        };
        self.send(&go.message()).await;
        self.until_marker().await
    }
}

/// The ATTITUDE messages of a batch: (time_boot_ms, roll, yaw).
pub fn attitudes<'a>(
    batch: impl IntoIterator<Item = &'a (MavHeader, MavMessage)>,
) -> Vec<(u32, f32, f32)> {
    batch
        .into_iter()
        .filter_map(|(_, m)| match m {
            MavMessage::ATTITUDE(a) => Some((a.time_boot_ms, a.roll, a.yaw)),
            _ => None,
        })
        .collect()
}
