//! Fuzz target: MAVLink 2 signing on the GCS link (src/link/signing.rs, the policy in
//! src/companion/gcs_signing.rs). Three things are checked on the input's bytes (see
//! `sailmpc_fuzz`):
//! - the raw bytes, taken as one frame, never pass the verifier unless they carry a correct
//!   signature;
//! - every frame the Decoder finds, once signed with the key, is accepted, and then refused as
//!   a replay; the same frame with any byte of its signed part changed is refused;
//! - every message goes through the policy of a companion started with
//!   `--allow-signing-setup` (so SETUP_SIGNING from the input is acted on: keys set, rotated
//!   and removed, with any initial timestamp), and after each one a telemetry frame is signed:
//!   while signing stays on, the timestamps on the wire strictly increase (until the 48-bit
//!   end, where they stay).
#![no_main]

use libfuzzer_sys::fuzz_target;

use mavlink::dialects::ardupilotmega::{MavMessage, HEARTBEAT_DATA};
use sailmpc::flight_controller::gcs_signing::{GcsSigning, SigningOptions};
use sailmpc::link::signing::{self, check, SecretKey, Signer, Timestamps, Verdict, TIMESTAMP_MAX};
use sailmpc::link::{Decoder, Frame, Framer};
use sailmpc_fuzz::{for_each_frame, GCS_IDS};

/// Some fixed time (10 us units since 2015), so that the verifier's replay window is
/// repeatable.
const NOW: u64 = 300_000_000_000;

fn key() -> SecretKey {
    SecretKey::from_bytes([7; 32])
}

/// The frame decoded again (a signed frame must still be one).
fn decodes(bytes: &[u8]) -> bool {
    let mut d = Decoder::new();
    d.push(bytes);
    d.next_frame().is_some()
}

fuzz_target!(|data: &[u8]| {
    let mut signer = Signer::new(key(), 0, Timestamps::default(), NOW);
    let raw = data.get(1..).unwrap_or_default();
    if signer.verify(raw, NOW) == Verdict::Accepted {
        assert!(
            check(raw, &key()).is_some_and(|c| c.2),
            "accepted a bad signature"
        );
    }

    let mut policy = GcsSigning::new(
        (1, 1),
        SigningOptions {
            key: None,
            allow_setup: true,
        },
        None,
    )
    .unwrap_or_else(|e| panic!("no state dir, no key: {e}"));
    let mut telemetry = Framer::new(1, 1);
    let mut last_wire: Option<u64> = None;
    let mut ts = NOW;
    for_each_frame(data, GCS_IDS, |frame| {
        let (header, bytes) = match &frame {
            Frame::Message(h, _, b) => (*h, b.clone()),
            Frame::Undecoded(r) => (r.header, r.bytes.clone()),
        };
        // Signed with the key, a frame passes once; altered, never.
        let mut signed = bytes.clone();
        if signing::sign_frame(&mut signed, &key(), 0, ts).is_ok() {
            ts += 1;
            assert!(decodes(&signed), "a signed frame no longer decodes");
            assert_eq!(signer.verify(&signed, NOW), Verdict::Accepted);
            assert_eq!(signer.verify(&signed, NOW), Verdict::Replay);
            let i = (ts as usize) % signed.len();
            signed[i] ^= 0x5a;
            assert_ne!(
                signer.verify(&signed, NOW),
                Verdict::Accepted,
                "byte {i} altered"
            );
        }

        // The policy, then one telemetry frame signed after it.
        if let Frame::Message(h, m, b) = &frame {
            policy.admit(h, m, b, "fuzz");
        }
        policy.after_datagram();
        let mut out = telemetry.frame(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        policy.before_send(1);
        policy.sign(&mut out);
        if !policy.enabled() {
            last_wire = None;
            return;
        }
        let Some((_, wire, _)) = check(&out, &key()) else {
            panic!("signing is on but telemetry went out unsigned");
        };
        if let Some(last) = last_wire {
            assert!(
                wire > last || (wire == last && wire == TIMESTAMP_MAX),
                "outgoing timestamp {wire} after {last} (sender {header:?})"
            );
        }
        last_wire = Some(wire);
    });
});
