//! Soak: while the boat sails the four-point mission (`sim --speedup 20`), three ground
//! stations hammer the GCS link with parameter reads and mission downloads and a fourth
//! sender sprays junk datagrams. The mission must still complete, every legitimate request
//! must be answered, and the process's memory must stay flat. Bounded in time and count.

mod common;

use std::time::{Duration, Instant};

use common::gcs::*;
use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavMissionType, MavResult, MissionState, MISSION_REQUEST_LIST_DATA,
    PARAM_REQUEST_READ_DATA,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Resident memory of process `pid`, kB.
fn rss_kb(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

/// One hammering client: about 150 times a second, alternately asks for parameter `index` (a share of the indices no
/// other hammer uses, since PARAM_VALUE is broadcast) and for the mission's item count, until
/// `stop`; returns (asked, answered).
async fn hammer(port: u16, share: u16, stop: Instant) -> (u32, u32) {
    let mut c = Client::connect(port).await;
    greet(&mut c).await;
    let (mut asked, mut answered) = (0, 0);
    let mut k = 0u16;
    while Instant::now() < stop {
        let index = share + 3 * (k % 11);
        k += 1;
        let by_param = k.is_multiple_of(2);
        if by_param {
            c.send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                param_index: index as i16,
                target_system: 1,
                target_component: 1,
                param_id: "".into(),
            }))
            .await;
        } else {
            c.send(&MavMessage::MISSION_REQUEST_LIST(
                MISSION_REQUEST_LIST_DATA {
                    target_system: 1,
                    target_component: 1,
                    mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                },
            ))
            .await;
        }
        asked += 1;
        let until = Instant::now() + Duration::from_secs(2);
        while Instant::now() < until {
            match c.recv(Duration::from_millis(200)).await {
                Some(MavMessage::PARAM_VALUE(v)) if by_param && v.param_index == index => {
                    answered += 1;
                    break;
                }
                Some(MavMessage::MISSION_COUNT(_)) if !by_param => {
                    answered += 1;
                    break;
                }
                _ => {}
            }
        }
        c.send(&gcs_heartbeat()).await;
        // About 150 requests a second per client: far beyond any real ground station, but
        // within what loopback UDP carries without the kernel dropping datagrams, so a missing
        // answer is the program's fault and not the socket buffer's.
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    (asked, answered)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_mission_completes_while_clients_hammer_the_link() {
    let (sim, port) = start_sim_timed(
        &temp_dir("soak-out"),
        &temp_dir("soak-state"),
        "--speedup=20",
        &[],
    );
    let pid = sim.0.id();
    let mut pilot = Client::connect(port).await;
    greet(&mut pilot).await;
    assert_eq!(
        pilot
            .command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        pilot.command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 10.0).await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    tokio::time::sleep(Duration::from_secs(1)).await;
    let rss_start = rss_kb(pid);
    let stop = Instant::now() + Duration::from_secs(15);
    let hammers: Vec<_> = (0..3)
        .map(|share| tokio::spawn(hammer(port, share, stop)))
        .collect();
    let junk = tokio::spawn(async move {
        let s = tokio::net::UdpSocket::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut sent = 0u32;
        while Instant::now() < stop {
            let len = rng.gen_range(1..200);
            let mut bytes: Vec<u8> = (0..len).map(|_| rng.gen()).collect();
            bytes[0] = 0xFD;
            let _ = s.send_to(&bytes, ("127.0.0.1", port)).await;
            sent += 1;
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
        sent
    });
    let mut complete = false;
    let deadline = Instant::now() + Duration::from_secs(60);
    while !complete && Instant::now() < deadline {
        match pilot.recv(Duration::from_secs(1)).await {
            Some(MavMessage::MISSION_CURRENT(m)) => {
                complete = m.mission_state == MissionState::MISSION_STATE_COMPLETE
            }
            Some(_) => {}
            None => pilot.send(&gcs_heartbeat()).await,
        }
        if Instant::now() > stop {
            pilot.send(&gcs_heartbeat()).await;
        }
    }
    let rss_end = rss_kb(pid);
    let (mut asked, mut answered) = (0, 0);
    for h in hammers {
        let (a, b) = h.await.expect("hammer task");
        asked += a;
        answered += b;
    }
    let junk_sent = junk.await.expect("junk task");
    println!(
        "soak: {asked} requests from 3 clients, {answered} answered; {junk_sent} junk datagrams; RSS {rss_start} kB -> {rss_end} kB; mission complete: {complete}"
    );
    assert!(complete, "the mission must complete under load");
    assert!(asked > 100, "the hammers must really hammer ({asked})");
    assert_eq!(answered, asked, "every legitimate request answered");
    assert!(
        rss_end < rss_start + 4096,
        "memory must stay flat: {rss_start} -> {rss_end} kB"
    );
}
