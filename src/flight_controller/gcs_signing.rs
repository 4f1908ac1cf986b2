//! The signing policy of the GCS link (socket-free): which inbound messages pass, SETUP_SIGNING,
//! signing the telemetry, and keeping the key and timestamps in the state directory.
//!
//! Rules, when signing is on (a key from `--signing-passphrase`, `--signing-key-file`, or one
//! stored by an earlier SETUP_SIGNING):
//! - every inbound message must be signed with the key and carry a timestamp newer than the
//!   last one of its (link id, system, component) stream; the one exception is an unsigned
//!   HEARTBEAT, so that a ground station is seen (and receives telemetry) before it signs.
//!   Everything else unsigned is refused, reads included: a pymavlink client signs everything
//!   once `setup_signing(key, sign_outgoing=True)` is called, and QGC and MAVProxy sign every
//!   message once they have the key. Refusals are counted as unsigned, bad signature or replay.
//! - every outgoing frame is signed.
//!
//! SETUP_SIGNING is acted on only over a trusted link: signed with the current key (a key
//! rotation), or, while no key is set, unsigned but only if the companion was started with
//! `--allow-signing-setup` (off by default: otherwise anyone on the network could take the
//! boat by setting a key first). An all-zero key turns signing off (MAVProxy's
//! `signing remove`). One whose initial timestamp does not fit the 48 bits a signature
//! carries is refused. SETUP_SIGNING never leaves this module: it is not handed on to the
//! session, not forwarded, not written to the tlog, and its key is never printed.
//!
//! Which key wins at start: the command line's, then the stored `signing.key`, else none.

use std::path::Path;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, Message};

use crate::link::signing::{self, KeyError, SecretKey, Signer, SigningFiles, Timestamps, Verdict};
use crate::protocol::Address;

/// The link id written into the vehicle's signed frames.
pub const OWN_LINK_ID: u8 = 0;
/// How often changed stream timestamps are written when nothing forces it.
const PERSIST_EVERY: Duration = Duration::from_secs(10);
/// How often refusals are reported on stderr at most.
const REPORT_EVERY: Duration = Duration::from_secs(5);

/// How the GCS link signs, from the command line.
#[derive(Debug, Clone, Default)]
pub struct SigningOptions {
    /// The key from `--signing-passphrase` or `--signing-key-file`; None: the stored one.
    pub key: Option<SecretKey>,
    /// Accept SETUP_SIGNING over an unsigned link while no key is set.
    pub allow_setup: bool,
}

/// Counts of what the signing policy did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SigningCounters {
    /// Unsigned messages refused (everything but HEARTBEAT while signing is on).
    pub refused_unsigned: u64,
    /// Signed messages whose signature did not match the key.
    pub refused_bad_signature: u64,
    /// Correctly signed messages with an old timestamp.
    pub refused_replay: u64,
    /// SETUP_SIGNING messages not acted on (also counted above when that was why).
    pub refused_setup: u64,
    /// SETUP_SIGNING messages acted on.
    pub setups: u64,
}

impl SigningCounters {
    fn refused(&self) -> u64 {
        self.refused_unsigned
            + self.refused_bad_signature
            + self.refused_replay
            + self.refused_setup
    }
}

/// The policy and its state.
pub struct GcsSigning {
    own: Address,
    signer: Option<Signer>,
    allow_setup: bool,
    files: Option<SigningFiles>,
    counters: SigningCounters,
    last_persist: Instant,
    last_report: Option<(Instant, u64)>,
    /// Set by an accepted message that changes something: persist before acting on more.
    persist_now: bool,
}

impl GcsSigning {
    /// The policy for vehicle `own` with `opts`, keeping its files in `state_dir` (None:
    /// nothing persists, as in tests).
    pub fn new(
        own: Address,
        opts: SigningOptions,
        state_dir: Option<&Path>,
    ) -> Result<Self, KeyError> {
        let files = state_dir.map(SigningFiles::new);
        let key = match opts.key {
            Some(k) => Some(k),
            None => match &files {
                Some(f) => f.load_key()?,
                None => None,
            },
        };
        let mut s = GcsSigning {
            own,
            signer: None,
            allow_setup: opts.allow_setup,
            files,
            counters: SigningCounters::default(),
            last_persist: Instant::now(),
            last_report: None,
            persist_now: false,
        };
        if let Some(k) = key.filter(|k| !k.is_zero()) {
            s.signer = Some(Signer::new(
                k,
                OWN_LINK_ID,
                s.stored_timestamps(),
                signing::now(),
            ));
            s.persist();
        }
        Ok(s)
    }

    /// Whether signing is on.
    pub fn enabled(&self) -> bool {
        self.signer.is_some()
    }

    /// The counters.
    pub fn counters(&self) -> SigningCounters {
        self.counters
    }

    fn stored_timestamps(&self) -> Timestamps {
        match self.files.as_ref().map(|f| f.load_timestamps()) {
            Some(Ok(t)) => t,
            Some(Err(e)) => {
                // Signing still works; what is lost is the protection against frames recorded
                // before this start, so say so.
                eprintln!(
                    "sailmpc: warning: signing timestamps unreadable ({e}); starting from the clock"
                );
                Timestamps::default()
            }
            None => Timestamps::default(),
        }
    }

    /// Writes the timestamps (reserving outgoing ones ahead); failures are reported, not fatal.
    fn persist(&mut self) {
        let now = signing::now();
        let Some(signer) = self.signer.as_mut() else {
            return;
        };
        let t = signer.reserve(now);
        self.last_persist = Instant::now();
        self.persist_now = false;
        if let Some(f) = &self.files {
            if let Err(e) = f.save_timestamps(&t) {
                eprintln!(
                    "sailmpc: error: saving {}: {e}",
                    f.timestamp_path().display()
                );
            }
        }
    }

    /// Whether an inbound message passes, given its frame's bytes; `from` names the sender
    /// for the log. SETUP_SIGNING is handled here and never passes.
    pub fn admit(
        &mut self,
        header: &MavHeader,
        msg: &MavMessage,
        frame: &[u8],
        from: &str,
    ) -> bool {
        let verdict = self
            .signer
            .as_mut()
            .map(|s| s.verify(frame, signing::now()));
        if let MavMessage::SETUP_SIGNING(setup) = msg {
            let trusted = match verdict {
                Some(v) => {
                    self.count(v);
                    v == Verdict::Accepted
                }
                None => self.allow_setup,
            };
            let for_us = setup.target_system == self.own.0 || setup.target_system == 0;
            // A timestamp no signature can carry would end (or wrap) the vehicle's clock.
            let valid = setup.initial_timestamp <= signing::TIMESTAMP_MAX;
            if trusted && for_us && valid {
                self.setup(
                    SecretKey::from_bytes(setup.secret_key),
                    setup.initial_timestamp,
                    header,
                    from,
                );
            } else {
                self.counters.refused_setup += 1;
                self.report(msg, header, from);
            }
            return false;
        }
        match verdict {
            None | Some(Verdict::Accepted) => {
                if verdict.is_some() && !matches!(msg, MavMessage::HEARTBEAT(_)) {
                    // A replay of this frame after a restart must find its timestamp stored.
                    self.persist_now = true;
                }
                true
            }
            Some(Verdict::Unsigned) if matches!(msg, MavMessage::HEARTBEAT(_)) => true,
            Some(v) => {
                self.count(v);
                self.report(msg, header, from);
                false
            }
        }
    }

    /// After a datagram's messages were admitted: stores the timestamps if one of them must be
    /// remembered across a restart (before the session acts on it).
    pub fn after_datagram(&mut self) {
        if self.persist_now {
            self.persist();
        }
    }

    fn count(&mut self, v: Verdict) {
        match v {
            Verdict::Accepted => {}
            Verdict::Unsigned => self.counters.refused_unsigned += 1,
            Verdict::BadSignature => self.counters.refused_bad_signature += 1,
            Verdict::Replay => self.counters.refused_replay += 1,
        }
    }

    /// One line on stderr now and then, naming the message type and the sender, never content.
    fn report(&mut self, msg: &MavMessage, header: &MavHeader, from: &str) {
        let total = self.counters.refused();
        if self
            .last_report
            .is_some_and(|(t, _)| t.elapsed() < REPORT_EVERY)
        {
            return;
        }
        let c = self.counters;
        eprintln!(
            "sailmpc: signing: refused {} unsigned, {} badly signed, {} replayed, {} SETUP_SIGNING so far (last: {} from {}/{} at {from})",
            c.refused_unsigned,
            c.refused_bad_signature,
            c.refused_replay,
            c.refused_setup,
            msg.message_name(),
            header.system_id,
            header.component_id
        );
        self.last_report = Some((Instant::now(), total));
    }

    fn setup(&mut self, key: SecretKey, initial: u64, header: &MavHeader, from: &str) {
        self.counters.setups += 1;
        let who = format!("{}/{} at {from}", header.system_id, header.component_id);
        if key.is_zero() {
            self.persist();
            self.signer = None;
            eprintln!("sailmpc: signing turned off by SETUP_SIGNING from {who}");
        } else {
            match self.signer.as_mut() {
                Some(s) => s.set_key(key.clone(), initial),
                None => {
                    let mut s = Signer::new(
                        key.clone(),
                        OWN_LINK_ID,
                        self.stored_timestamps(),
                        signing::now(),
                    );
                    s.set_key(key.clone(), initial);
                    self.signer = Some(s);
                }
            }
            self.persist();
            eprintln!("sailmpc: signing key set by SETUP_SIGNING from {who}");
        }
        if let Some(f) = &self.files {
            let stored = (!key.is_zero()).then_some(&key);
            if let Err(e) = f.save_key(stored) {
                eprintln!("sailmpc: error: saving {}: {e}", f.key_path().display());
            }
        }
    }

    /// Before `frames` outgoing frames are signed: keeps the persisted reservation ahead of
    /// them, and writes changed stream timestamps every few seconds.
    pub fn before_send(&mut self, frames: usize) {
        let Some(s) = &self.signer else {
            return;
        };
        if s.needs_reserve(signing::now(), frames)
            || (s.dirty() && self.last_persist.elapsed() >= PERSIST_EVERY)
        {
            self.persist();
        }
    }

    /// Signs one outgoing frame when signing is on.
    pub fn sign(&mut self, frame: &mut Vec<u8>) {
        if let Some(s) = self.signer.as_mut() {
            // Our own Framer makes unsigned MAVLink 2 frames, which always sign.
            let _ = s.sign(frame, signing::now());
        }
    }

    /// Writes the timestamps one last time (at exit).
    pub fn close(&mut self) {
        self.persist();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::signing::{check, sign_frame};
    use crate::link::{Decoder, Framer};
    use mavlink::dialects::ardupilotmega::{
        MavCmd, COMMAND_LONG_DATA, HEARTBEAT_DATA, SETUP_SIGNING_DATA,
    };

    fn key(p: &str) -> SecretKey {
        SecretKey::from_passphrase(p).expect("key")
    }

    fn decode(frame: &[u8]) -> (MavHeader, MavMessage, Vec<u8>) {
        let mut d = Decoder::new();
        d.push(frame);
        match d.next_frame().expect("a frame") {
            crate::link::Frame::Message(h, m, b) => (h, m, b),
            other => panic!("expected a message, got {other:?}"),
        }
    }

    /// A SETUP_SIGNING to (1, 1).
    fn setup(secret_key: [u8; 32], initial_timestamp: u64) -> MavMessage {
        MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
            target_system: 1,
            target_component: 1,
            secret_key,
            initial_timestamp,
        })
    }

    fn arm() -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            param1: 1.0,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    }

    /// A client: frames `msg`, signed with `k` at timestamp `ts` unless `k` is None.
    fn frame(msg: &MavMessage, k: Option<&SecretKey>, ts: u64) -> (MavHeader, MavMessage, Vec<u8>) {
        let mut f = Framer::new(255, 190).frame(msg);
        if let Some(k) = k {
            sign_frame(&mut f, k, 0, ts).expect("sign");
        }
        decode(&f)
    }

    fn admit(s: &mut GcsSigning, f: &(MavHeader, MavMessage, Vec<u8>)) -> bool {
        let ok = s.admit(&f.0, &f.1, &f.2, "test");
        s.after_datagram();
        ok
    }

    fn on(p: &str) -> GcsSigning {
        let opts = SigningOptions {
            key: Some(key(p)),
            allow_setup: false,
        };
        GcsSigning::new((1, 1), opts, None).expect("signing")
    }

    #[test]
    fn off_everything_passes_and_setup_needs_the_flag() {
        let mut s = GcsSigning::new((1, 1), SigningOptions::default(), None).expect("off");
        assert!(admit(&mut s, &frame(&arm(), None, 0)));
        let setup = setup(*key("secret").bytes(), 0);
        assert!(!admit(&mut s, &frame(&setup, None, 0)));
        assert!(!s.enabled());
        assert_eq!(s.counters().refused_setup, 1);
        s.allow_setup = true;
        assert!(!admit(&mut s, &frame(&setup, None, 0)), "never handed on");
        assert!(s.enabled());
        assert_eq!(s.counters().setups, 1);
        // Now unsigned commands are refused, signed ones pass.
        assert!(!admit(&mut s, &frame(&arm(), None, 0)));
        assert!(admit(
            &mut s,
            &frame(&arm(), Some(&key("secret")), signing::now())
        ));
    }

    #[test]
    fn on_unsigned_heartbeat_only_and_counters() {
        let mut s = on("secret");
        let now = signing::now();
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        assert!(admit(&mut s, &frame(&hb, None, 0)));
        assert!(!admit(&mut s, &frame(&arm(), None, 0)));
        assert!(!admit(&mut s, &frame(&arm(), Some(&key("wrong")), now)));
        assert!(!admit(&mut s, &frame(&hb, Some(&key("wrong")), now)));
        let good = frame(&arm(), Some(&key("secret")), now);
        assert!(admit(&mut s, &good));
        assert!(!admit(&mut s, &good), "replay");
        assert_eq!(
            s.counters(),
            SigningCounters {
                refused_unsigned: 1,
                refused_bad_signature: 2,
                refused_replay: 1,
                ..Default::default()
            }
        );
    }

    #[test]
    fn setup_needs_the_current_key_and_zero_turns_off() {
        let mut s = on("secret");
        let now = signing::now();
        let rotate = setup(*key("new").bytes(), now);
        assert!(!admit(&mut s, &frame(&rotate, None, 0)));
        assert!(!admit(&mut s, &frame(&rotate, Some(&key("wrong")), now)));
        assert_eq!(s.counters().refused_setup, 2);
        assert!(!admit(&mut s, &frame(&rotate, Some(&key("secret")), now)));
        assert_eq!(s.counters().setups, 1);
        assert!(admit(&mut s, &frame(&arm(), Some(&key("new")), now + 1)));
        assert!(!admit(
            &mut s,
            &frame(&arm(), Some(&key("secret")), now + 2)
        ));
        // Telemetry is signed with the new key.
        let mut hb = Framer::new(1, 1).frame(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        s.before_send(1);
        s.sign(&mut hb);
        assert!(check(&hb, &key("new")).expect("signed").2);
        let off = setup([0; 32], 0);
        assert!(!admit(&mut s, &frame(&off, Some(&key("new")), now + 3)));
        assert!(!s.enabled());
        assert!(admit(&mut s, &frame(&arm(), None, 0)));
    }

    #[test]
    fn state_dir_keeps_key_and_timestamps_across_a_restart() {
        let dir = std::env::temp_dir().join(format!("sailmpc-gcs-signing-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let opts = SigningOptions {
            key: None,
            allow_setup: true,
        };
        let mut s = GcsSigning::new((1, 1), opts.clone(), Some(&dir)).expect("off");
        let setup = setup(*key("secret").bytes(), 0);
        assert!(!admit(&mut s, &frame(&setup, None, 0)));
        let now = signing::now();
        let first = frame(&arm(), Some(&key("secret")), now);
        assert!(admit(&mut s, &first));
        // "Killed": no close. The restart finds the key and the stream's timestamp.
        drop(s);
        let mut again = GcsSigning::new((1, 1), opts, Some(&dir)).expect("stored key");
        assert!(again.enabled());
        assert!(!admit(&mut again, &first), "replay after restart");
        assert!(!admit(
            &mut again,
            &frame(&arm(), Some(&key("secret")), now - 1)
        ));
        assert!(admit(
            &mut again,
            &frame(&arm(), Some(&key("secret")), now + 1)
        ));
        let text = std::fs::read_to_string(dir.join(signing::TIMESTAMP_FILE)).expect("file");
        assert!(
            !text.contains(&key("secret").to_hex()),
            "no key in the timestamps"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
