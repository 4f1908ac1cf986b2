//! Mission upload through a bad radio: a UDP proxy between the ground station and `sailmpc
//! sim` that loses 20 % of the datagrams each way, duplicates 10 % and holds 10 % back to send
//! after the next one (reordering). Each upload must end with the exact new mission stored or
//! a clean failure with the old mission intact, never a mix; the check downloads over a clean
//! path. Bounded: a fixed number of uploads, each with a deadline.

mod common;

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::gcs::*;
use mavlink::dialects::ardupilotmega::{
    MavMessage, MavMissionResult, MavMissionType, MISSION_COUNT_DATA,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tokio::net::UdpSocket;
use tokio::sync::Mutex;

/// Starts the proxy to the sim at `target`; returns the port the client should talk to.
async fn lossy_proxy(target: u16, seed: u64) -> u16 {
    let front = Arc::new(UdpSocket::bind("127.0.0.1:0").await.expect("bind front"));
    let back = Arc::new(UdpSocket::bind("127.0.0.1:0").await.expect("bind back"));
    back.connect(("127.0.0.1", target))
        .await
        .expect("connect back");
    let port = front.local_addr().expect("addr").port();
    let client: Arc<Mutex<Option<SocketAddr>>> = Arc::new(Mutex::new(None));
    let rng = Arc::new(Mutex::new(ChaCha8Rng::seed_from_u64(seed)));
    // One direction of the bad link: drop, duplicate or hold back.
    async fn impair(
        rng: &Mutex<ChaCha8Rng>,
        held: &mut Option<Vec<u8>>,
        packet: Vec<u8>,
    ) -> Vec<Vec<u8>> {
        let roll: f64 = rng.lock().await.gen();
        let mut out = Vec::new();
        if roll < 0.2 {
            return out; // lost
        }
        if roll < 0.3 {
            // held back: goes out after the next datagram
            if let Some(h) = held.replace(packet) {
                out.push(h);
            }
            return out;
        }
        out.push(packet.clone());
        if roll < 0.4 {
            out.push(packet);
        }
        if let Some(h) = held.take() {
            out.push(h);
        }
        out
    }
    {
        let (front, back, client, rng) = (front.clone(), back.clone(), client.clone(), rng.clone());
        tokio::spawn(async move {
            let (mut buf, mut held) = (vec![0u8; 65536], None);
            while let Ok((n, from)) = front.recv_from(&mut buf).await {
                *client.lock().await = Some(from);
                for p in impair(&rng, &mut held, buf[..n].to_vec()).await {
                    let _ = back.send(&p).await;
                }
            }
        });
    }
    tokio::spawn(async move {
        let (mut buf, mut held) = (vec![0u8; 65536], None);
        while let Ok(n) = back.recv(&mut buf).await {
            let Some(to) = *client.lock().await else {
                continue;
            };
            for p in impair(&rng, &mut held, buf[..n].to_vec()).await {
                let _ = front.send_to(&p, to).await;
            }
        }
    });
    port
}

/// Tries one upload as a GCS would over a bad link: resends MISSION_COUNT while nothing
/// answers, answers each request, gives up after the deadline. The ACK's result, if one came.
async fn upload(
    c: &mut Client,
    items: &[mavlink::dialects::ardupilotmega::MISSION_ITEM_INT_DATA],
) -> Option<MavMissionResult> {
    let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: items.len() as u16,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    });
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut requested = false;
    c.send(&count).await;
    while Instant::now() < deadline {
        match c.recv(Duration::from_millis(1500)).await {
            Some(MavMessage::MISSION_REQUEST_INT(r)) if usize::from(r.seq) < items.len() => {
                requested = true;
                c.send(&MavMessage::MISSION_ITEM_INT(
                    items[usize::from(r.seq)].clone(),
                ))
                .await;
            }
            Some(MavMessage::MISSION_ACK(a)) if requested => return Some(a.mavtype),
            Some(_) => {}
            // Nothing at all: the COUNT (or every request) was lost; start again, as QGC does.
            None if !requested => c.send(&count).await,
            None => {}
        }
    }
    None
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn uploads_over_a_lossy_link_end_exact_or_cleanly() {
    let (_sim, port) = start_sim(&temp_dir("lossy-out"), &temp_dir("lossy-state"));
    let mut clean = Client::connect(port).await;
    greet(&mut clean).await;
    let key = |i: &mavlink::dialects::ardupilotmega::MISSION_ITEM_INT_DATA| {
        (i.seq, i.x, i.y, i.command, i.param2.to_bits())
    };
    let (mut exact, mut failed) = (0, 0);
    for attempt in 0..4u64 {
        let before: Vec<_> = download(&mut clean).await.iter().map(key).collect();
        let proxy = lossy_proxy(port, attempt).await;
        let mut lossy = Client::connect(proxy).await;
        // Over the bad link the vehicle learns of the client from its heartbeats.
        for _ in 0..10 {
            lossy.send(&gcs_heartbeat()).await;
        }
        // A new mission each time, told apart from the old by its acceptance radius.
        let mut items = four_point_items();
        for it in items.iter_mut() {
            it.param2 = 5.0 + attempt as f32;
        }
        let result = upload(&mut lossy, &items).await;
        // Let re-requests and the vehicle's own timeout finish before looking.
        tokio::time::sleep(Duration::from_millis(2500)).await;
        greet(&mut clean).await;
        let stored: Vec<_> = download(&mut clean).await.iter().map(key).collect();
        let new_keys: Vec<_> = items.iter().map(key).collect();
        if stored == new_keys {
            exact += 1;
        } else {
            assert_eq!(
                stored, before,
                "attempt {attempt}: ACK {result:?}, a mission neither old nor new was stored"
            );
            assert_ne!(
                result,
                Some(MavMissionResult::MAV_MISSION_ACCEPTED),
                "ACCEPTED but the mission was not stored"
            );
            failed += 1;
        }
    }
    println!("4 uploads through 20 % loss, 10 % duplication, 10 % reordering: {exact} exact, {failed} clean failures");
    assert!(
        exact >= 1,
        "at least one upload should get through such a link"
    );
}
