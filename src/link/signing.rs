//! MAVLink 2 message signing (<https://mavlink.io/en/guide/message_signing.html>), socket-free:
//! the secret key (from a passphrase as MAVProxy derives it, from a key file, or as
//! SETUP_SIGNING sets it), signing an outgoing frame, checking an inbound frame's signature and
//! timestamp, and the timestamps that must survive a restart.
//!
//! A signed frame is the unsigned one with incompat flag 0x01 set (so its CRC changes) and 13
//! bytes appended: link id (1), timestamp (6, little-endian, 10 us units since
//! 2015-01-01 00:00:00 UTC) and the first 6 bytes of SHA-256(key, frame up to and including
//! the CRC, link id, timestamp). A receiver accepts a timestamp only if it is newer than the
//! last one accepted from the same (link id, system, component) stream, and a stream it has not
//! seen only if it is at most [`REPLAY_WINDOW`] behind its own clock; that is what stops a
//! recorded frame from being played back.
//!
//! Files (in the companion's state directory): [`KEY_FILE`] holds a key set over MAVLink
//! (64 hex digits, mode 0600), [`TIMESTAMP_FILE`] the timestamps (never the key). The vehicle's
//! own outgoing timestamp is persisted as a reservation ahead of what it has used
//! ([`RESERVE`]), so even a process killed without warning restarts above every timestamp it
//! ever sent, whatever the wall clock says.

use std::collections::BTreeMap;
use std::fmt;
use std::io;
use std::path::{Path, PathBuf};
use std::time::SystemTime;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::Message;
use sha2::{Digest, Sha256};

use crate::params::parm_file::write_atomic;

/// Incompat flag of a signed MAVLink 2 frame.
pub const IFLAG_SIGNED: u8 = 0x01;
/// Bytes a signature adds to a frame: link id, timestamp, signature.
pub const SIGNATURE_LEN: usize = 13;
/// How far (in 10 us units: 60 s) a new stream's first timestamp may lag the newest one known.
pub const REPLAY_WINDOW: u64 = 6_000_000;
/// How far ahead of the last used outgoing timestamp the persisted one is reserved (20 s).
pub const RESERVE: u64 = 2_000_000;
/// The largest timestamp a signature can carry (48 bits; about the year 2104). Outgoing
/// timestamps stop there rather than wrap on the wire.
pub const TIMESTAMP_MAX: u64 = (1 << 48) - 1;
/// The key file in the state directory (a key set by SETUP_SIGNING).
pub const KEY_FILE: &str = "signing.key";
/// The timestamp file in the state directory.
pub const TIMESTAMP_FILE: &str = "signing.timestamps";

/// Unix time of 2015-01-01 00:00:00 UTC, the signing epoch, s.
const EPOCH_2015_UNIX_S: u64 = 1_420_070_400;
/// MAVLink 2 header length after the STX byte.
const HEADER_LEN: usize = 9;

/// A 32-byte signing key. Its `Debug` does not show the bytes, so it cannot leak into a log.
#[derive(Clone, PartialEq, Eq)]
pub struct SecretKey([u8; 32]);

impl fmt::Debug for SecretKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("SecretKey(..)")
    }
}

/// Why a key could not be had.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    /// The file could not be read.
    #[error("signing key file {path}: {cause}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What failed (in the message, so it is not also chained as a source).
        cause: io::Error,
    },
    /// The file held something other than 32 raw bytes or 64 hex digits.
    #[error("signing key file {path}: {len} bytes; want 32 raw bytes or 64 hex digits")]
    Format {
        /// The file.
        path: PathBuf,
        /// Its length (after trimming white space, when it is text).
        len: usize,
    },
    /// An empty passphrase would give a key anyone can guess.
    #[error("signing passphrase is empty")]
    EmptyPassphrase,
}

impl SecretKey {
    /// The key made of these bytes.
    pub fn from_bytes(bytes: [u8; 32]) -> Self {
        SecretKey(bytes)
    }

    /// SHA-256 of the passphrase, as MAVProxy's `signing setup PASSPHRASE` derives it.
    pub fn from_passphrase(passphrase: &str) -> Result<Self, KeyError> {
        if passphrase.is_empty() {
            return Err(KeyError::EmptyPassphrase);
        }
        Ok(SecretKey(Sha256::digest(passphrase.as_bytes()).into()))
    }

    /// A key file's contents: exactly 32 raw bytes, or 64 hex digits (white space around them
    /// allowed). Anything else is `None`.
    pub fn parse(bytes: &[u8]) -> Option<Self> {
        // The length decides: a hex key file is at least 64 bytes.
        if let Ok(raw) = <[u8; 32]>::try_from(bytes) {
            return Some(SecretKey(raw));
        }
        let text = std::str::from_utf8(bytes).ok()?.trim();
        if text.len() != 64 || !text.bytes().all(|b| b.is_ascii_hexdigit()) {
            return None;
        }
        let mut key = [0u8; 32];
        for (i, k) in key.iter_mut().enumerate() {
            *k = u8::from_str_radix(&text[2 * i..2 * i + 2], 16).ok()?;
        }
        Some(SecretKey(key))
    }

    /// Reads a key file (see [`SecretKey::parse`]); the error names the file.
    pub fn from_file(path: &Path) -> Result<Self, KeyError> {
        let bytes = std::fs::read(path).map_err(|cause| KeyError::Read {
            path: path.to_path_buf(),
            cause,
        })?;
        SecretKey::parse(&bytes).ok_or_else(|| KeyError::Format {
            path: path.to_path_buf(),
            len: std::str::from_utf8(&bytes)
                .map(|t| t.trim().len())
                .unwrap_or(bytes.len()),
        })
    }

    /// The key as 64 lowercase hex digits (for the key file only).
    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// The raw bytes.
    pub fn bytes(&self) -> &[u8; 32] {
        &self.0
    }

    /// All zeros: MAVProxy's `signing remove` and ArduPilot mean "signing off" by it.
    pub fn is_zero(&self) -> bool {
        self.0.iter().all(|&b| b == 0)
    }
}

/// A signing timestamp for a wall-clock instant: 10 us units since 2015-01-01 (0 before it).
pub fn timestamp_at(t: SystemTime) -> u64 {
    let us = t
        .duration_since(SystemTime::UNIX_EPOCH)
        .map(|d| d.as_micros())
        .unwrap_or(0);
    (us.saturating_sub(u128::from(EPOCH_2015_UNIX_S) * 1_000_000) / 10) as u64
}

/// The signing timestamp of now.
pub fn now() -> u64 {
    timestamp_at(SystemTime::now())
}

/// A frame this module cannot sign or check.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// Not a whole MAVLink 2 frame.
    #[error("not a MAVLink 2 frame")]
    NotV2,
    /// Already signed.
    #[error("frame already signed")]
    AlreadySigned,
}

/// Offset of the CRC's end in a v2 frame (STX, header, payload, CRC), if the frame is v2 and
/// long enough for the length its header gives.
fn crc_end(frame: &[u8]) -> Option<usize> {
    if frame.len() < 1 + HEADER_LEN + 2 || frame[0] != 0xfd {
        return None;
    }
    let end = 1 + HEADER_LEN + usize::from(frame[1]) + 2;
    (frame.len() >= end).then_some(end)
}

/// The 6-byte signature of `unsigned` (a v2 frame up to and including its CRC, with the
/// signed flag already set) for `link_id` and `timestamp`.
pub fn signature(key: &SecretKey, unsigned: &[u8], link_id: u8, timestamp: u64) -> [u8; 6] {
    let mut h = Sha256::new();
    h.update(key.0);
    h.update(unsigned);
    h.update([link_id]);
    h.update(&timestamp.to_le_bytes()[..6]);
    let digest = h.finalize();
    let mut sig = [0u8; 6];
    sig.copy_from_slice(&digest[..6]);
    sig
}

/// Signs an unsigned MAVLink 2 frame in place: sets the signed flag, recomputes the CRC (the
/// flag is part of what it covers) and appends link id, timestamp and signature.
pub fn sign_frame(
    frame: &mut Vec<u8>,
    key: &SecretKey,
    link_id: u8,
    timestamp: u64,
) -> Result<(), FrameError> {
    let end = crc_end(frame).ok_or(FrameError::NotV2)?;
    if frame[2] & IFLAG_SIGNED != 0 {
        return Err(FrameError::AlreadySigned);
    }
    frame.truncate(end);
    frame[2] |= IFLAG_SIGNED;
    let id = u32::from_le_bytes([frame[7], frame[8], frame[9], 0]);
    let crc = mavlink::calculate_crc(&frame[1..end - 2], MavMessage::extra_crc(id));
    frame[end - 2..end].copy_from_slice(&crc.to_le_bytes());
    let sig = signature(key, frame, link_id, timestamp);
    frame.push(link_id);
    frame.extend_from_slice(&timestamp.to_le_bytes()[..6]);
    frame.extend_from_slice(&sig);
    Ok(())
}

/// The (link id, system, component) a signed frame's timestamps are counted in.
pub type StreamId = (u8, u8, u8);

/// The signature fields of a signed v2 frame: stream, timestamp, and whether the signature
/// matches `key`. `None` when the frame is not a signed v2 frame.
pub fn check(frame: &[u8], key: &SecretKey) -> Option<(StreamId, u64, bool)> {
    let end = crc_end(frame)?;
    if frame[2] & IFLAG_SIGNED == 0 || frame.len() < end + SIGNATURE_LEN {
        return None;
    }
    let link_id = frame[end];
    let mut ts = [0u8; 8];
    ts[..6].copy_from_slice(&frame[end + 1..end + 7]);
    let timestamp = u64::from_le_bytes(ts);
    let expected = signature(key, &frame[..end], link_id, timestamp);
    // The comparison need not be constant-time: an attacker who learns the signature of a
    // frame of its choosing learns nothing about the key (it is a hash), and the frame is
    // refused either way.
    let valid = frame[end + 7..end + 13] == expected;
    Some(((link_id, frame[5], frame[6]), timestamp, valid))
}

/// What checking an inbound frame found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Signed with the key, timestamp newer than the stream's last: accepted.
    Accepted,
    /// Not signed (or MAVLink 1).
    Unsigned,
    /// Signed, but not with this key (or altered on the way).
    BadSignature,
    /// Signed with this key, but the timestamp is not newer than the stream's last (or, for a
    /// new stream, too far behind): a replay.
    Replay,
}

/// The timestamps that persist: the vehicle's own outgoing one and each inbound stream's last.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Timestamps {
    /// Every outgoing timestamp used so far is below this.
    pub own: u64,
    /// Last accepted timestamp of each inbound stream.
    pub streams: BTreeMap<StreamId, u64>,
}

impl Timestamps {
    /// The text of [`TIMESTAMP_FILE`]: `own T` and one `stream LINK SYS COMP T` a line.
    pub fn to_text(&self) -> String {
        let mut s = String::from(
            "# sailmpc MAVLink signing timestamps (10 us since 2015-01-01); no key here\n",
        );
        s.push_str(&format!("own {}\n", self.own));
        for ((l, sy, c), t) in &self.streams {
            s.push_str(&format!("stream {l} {sy} {c} {t}\n"));
        }
        s
    }

    /// Parses [`Timestamps::to_text`]; the error names the bad line.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut out = Timestamps::default();
        for (n, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let bad = || format!("line {}: {line:?}", n + 1);
            let f: Vec<&str> = line.split_whitespace().collect();
            match f.as_slice() {
                ["own", t] => out.own = t.parse().map_err(|_| bad())?,
                ["stream", l, sy, c, t] => {
                    let id = (
                        l.parse().map_err(|_| bad())?,
                        sy.parse().map_err(|_| bad())?,
                        c.parse().map_err(|_| bad())?,
                    );
                    out.streams.insert(id, t.parse().map_err(|_| bad())?);
                }
                _ => return Err(bad()),
            }
        }
        Ok(out)
    }
}

/// Signing on one link: the key, the link id written into outgoing frames, and the clocks.
#[derive(Debug, Clone)]
pub struct Signer {
    key: SecretKey,
    link_id: u8,
    /// The next outgoing timestamp is above this.
    last_own: u64,
    /// What the persisted reservation covers: outgoing timestamps up to here are safe to use.
    reserved: u64,
    streams: BTreeMap<StreamId, u64>,
    dirty: bool,
}

impl Signer {
    /// Signing with `key` as `link_id`, continuing from `stored` (what [`TIMESTAMP_FILE`]
    /// held, or default), at signing time `now`.
    pub fn new(key: SecretKey, link_id: u8, stored: Timestamps, now: u64) -> Self {
        Signer {
            key,
            link_id,
            // A stored reservation covers every timestamp used before the restart.
            last_own: stored.own.max(now).min(TIMESTAMP_MAX),
            reserved: 0,
            streams: stored.streams,
            dirty: true,
        }
    }

    /// The key.
    pub fn key(&self) -> &SecretKey {
        &self.key
    }

    /// Replaces the key (SETUP_SIGNING); timestamps go on, and the own clock moves up to
    /// `initial_timestamp` if that is ahead (at most to [`TIMESTAMP_MAX`]).
    pub fn set_key(&mut self, key: SecretKey, initial_timestamp: u64) {
        self.key = key;
        self.last_own = self.last_own.max(initial_timestamp.min(TIMESTAMP_MAX));
        self.dirty = true;
    }

    /// The next outgoing timestamp at `now`: above every one used, and at least `now` (until
    /// [`TIMESTAMP_MAX`], where it stays).
    fn next_own(&mut self, now: u64) -> u64 {
        self.last_own = self.last_own.saturating_add(1).max(now).min(TIMESTAMP_MAX);
        self.last_own
    }

    /// Whether the persisted reservation must move before frames are signed at `now`: the
    /// caller then persists [`Signer::reserve`]'s timestamps first.
    pub fn needs_reserve(&self, now: u64, frames: usize) -> bool {
        let frames = u64::try_from(frames).unwrap_or(u64::MAX);
        self.last_own
            .max(now)
            .saturating_add(frames)
            .saturating_add(1)
            >= self.reserved
    }

    /// Reserves outgoing timestamps [`RESERVE`] ahead and returns what to persist.
    pub fn reserve(&mut self, now: u64) -> Timestamps {
        self.reserved = self.last_own.max(now).saturating_add(RESERVE);
        self.dirty = false;
        Timestamps {
            own: self.reserved,
            streams: self.streams.clone(),
        }
    }

    /// Whether inbound stream timestamps changed since the last [`Signer::reserve`].
    pub fn dirty(&self) -> bool {
        self.dirty
    }

    /// Signs `frame` (an unsigned MAVLink 2 frame) at `now`.
    pub fn sign(&mut self, frame: &mut Vec<u8>, now: u64) -> Result<(), FrameError> {
        let ts = self.next_own(now);
        sign_frame(frame, &self.key, self.link_id, ts)
    }

    /// Checks an inbound frame at `now`; an accepted one moves its stream's timestamp on.
    pub fn verify(&mut self, frame: &[u8], now: u64) -> Verdict {
        let Some((stream, ts, valid)) = check(frame, &self.key) else {
            return Verdict::Unsigned;
        };
        if !valid {
            return Verdict::BadSignature;
        }
        let fresh = match self.streams.get(&stream) {
            Some(&last) => ts > last,
            None => ts + REPLAY_WINDOW >= self.last_own.max(now),
        };
        if !fresh {
            return Verdict::Replay;
        }
        self.streams.insert(stream, ts);
        self.dirty = true;
        Verdict::Accepted
    }
}

/// The signing files of a state directory.
#[derive(Debug, Clone)]
pub struct SigningFiles {
    dir: PathBuf,
}

impl SigningFiles {
    /// The files in `dir` (created when first written).
    pub fn new(dir: &Path) -> Self {
        SigningFiles {
            dir: dir.to_path_buf(),
        }
    }

    /// The key file's path.
    pub fn key_path(&self) -> PathBuf {
        self.dir.join(KEY_FILE)
    }

    /// The timestamp file's path.
    pub fn timestamp_path(&self) -> PathBuf {
        self.dir.join(TIMESTAMP_FILE)
    }

    /// The stored key, if there is one.
    pub fn load_key(&self) -> Result<Option<SecretKey>, KeyError> {
        let path = self.key_path();
        if !path.exists() {
            return Ok(None);
        }
        SecretKey::from_file(&path).map(Some)
    }

    /// Stores `key` (owner-only permissions), or removes the stored key for `None`.
    pub fn save_key(&self, key: Option<&SecretKey>) -> io::Result<()> {
        let path = self.key_path();
        match key {
            Some(k) => {
                std::fs::create_dir_all(&self.dir)?;
                write_atomic(&path, format!("{}\n", k.to_hex()).as_bytes())?;
                restrict(&path)
            }
            None => match std::fs::remove_file(&path) {
                Err(e) if e.kind() != io::ErrorKind::NotFound => Err(e),
                _ => Ok(()),
            },
        }
    }

    /// The stored timestamps: default when there is no file, an error naming the file when it
    /// does not parse.
    pub fn load_timestamps(&self) -> Result<Timestamps, String> {
        let path = self.timestamp_path();
        match std::fs::read_to_string(&path) {
            Ok(text) => Timestamps::parse(&text).map_err(|e| format!("{}: {e}", path.display())),
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(Timestamps::default()),
            Err(e) => Err(format!("{}: {e}", path.display())),
        }
    }

    /// Stores the timestamps atomically.
    pub fn save_timestamps(&self, t: &Timestamps) -> io::Result<()> {
        std::fs::create_dir_all(&self.dir)?;
        write_atomic(self.timestamp_path(), t.to_text().as_bytes())
    }
}

/// Owner read/write only: the key file must not be readable by others.
fn restrict(path: &Path) -> io::Result<()> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600))?;
    }
    #[cfg(not(unix))]
    let _ = path;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::{Decoder, Framer};
    use mavlink::dialects::ardupilotmega::{MavCmd, COMMAND_LONG_DATA, HEARTBEAT_DATA};

    fn key() -> SecretKey {
        SecretKey::from_passphrase("secret").expect("key")
    }

    fn arm_frame() -> Vec<u8> {
        Framer::new(255, 190).frame(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            param1: 1.0,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }))
    }

    #[test]
    fn passphrase_key_is_sha256_of_it() {
        let expected: [u8; 32] = Sha256::digest(b"secret").into();
        assert_eq!(key().bytes(), &expected);
        assert!(SecretKey::from_passphrase("").is_err());
        assert_eq!(format!("{:?}", key()), "SecretKey(..)");
    }

    #[test]
    fn known_answer_signature_by_hand() {
        let mut frame = arm_frame();
        let unsigned = frame.clone();
        let ts = 0x0123_4567_89ab_u64;
        sign_frame(&mut frame, &key(), 7, ts).expect("sign");
        assert_eq!(frame.len(), unsigned.len() + SIGNATURE_LEN);
        assert_eq!(frame[2], IFLAG_SIGNED);
        // The CRC by hand: X.25 over header (flag set) and payload, then CRC_EXTRA (152 for
        // COMMAND_LONG).
        let n = unsigned.len();
        let mut crc: u16 = 0xffff;
        for &b in frame[1..n - 2].iter().chain([152u8].iter()) {
            let mut t = b ^ (crc & 0xff) as u8;
            t ^= t << 4;
            crc = (crc >> 8) ^ (u16::from(t) << 8) ^ (u16::from(t) << 3) ^ (u16::from(t) >> 4);
        }
        assert_eq!(&frame[n - 2..n], &crc.to_le_bytes());
        // The signature by hand.
        let mut h = Sha256::new();
        h.update(Sha256::digest(b"secret"));
        h.update(&frame[..n]);
        h.update([7u8]);
        h.update([0xab, 0x89, 0x67, 0x45, 0x23, 0x01]);
        let d = h.finalize();
        assert_eq!(frame[n], 7);
        assert_eq!(&frame[n + 1..n + 7], &[0xab, 0x89, 0x67, 0x45, 0x23, 0x01]);
        assert_eq!(&frame[n + 7..], &d[..6]);
        // The crate's parser takes the signed frame (CRC right, signature skipped).
        let mut dec = Decoder::new();
        dec.push(&frame);
        let (h, m) = dec.next_message().expect("parses");
        assert_eq!((h.system_id, h.component_id), (255, 190));
        assert!(matches!(m, MavMessage::COMMAND_LONG(_)));
    }

    #[test]
    fn tampered_wrong_key_replay_old_and_new() {
        let now = 1_000_000_000;
        let mut vehicle = Signer::new(key(), 0, Timestamps::default(), now);
        let mut client = Signer::new(key(), 0, Timestamps::default(), now);
        let mut f1 = arm_frame();
        client.sign(&mut f1, now).expect("sign");
        let mut tampered = f1.clone();
        tampered[12] ^= 0x40;
        assert_eq!(vehicle.verify(&tampered, now), Verdict::BadSignature);
        let mut wrong = Signer::new(
            SecretKey::from_passphrase("guess").expect("key"),
            0,
            Timestamps::default(),
            now,
        );
        let mut fw = arm_frame();
        wrong.sign(&mut fw, now + 5).expect("sign");
        assert_eq!(vehicle.verify(&fw, now), Verdict::BadSignature);
        assert_eq!(vehicle.verify(&arm_frame(), now), Verdict::Unsigned);
        assert_eq!(vehicle.verify(&f1, now), Verdict::Accepted);
        assert_eq!(vehicle.verify(&f1, now), Verdict::Replay, "same timestamp");
        let mut older = arm_frame();
        sign_frame(&mut older, &key(), 0, now - 1).expect("sign");
        assert_eq!(vehicle.verify(&older, now), Verdict::Replay, "older");
        let mut newer = arm_frame();
        client.sign(&mut newer, now).expect("sign");
        assert_eq!(vehicle.verify(&newer, now), Verdict::Accepted, "newer");
        // A new stream (another link id) that starts more than a minute behind is refused.
        let mut stale = arm_frame();
        sign_frame(&mut stale, &key(), 3, now - REPLAY_WINDOW - 1).expect("sign");
        assert_eq!(vehicle.verify(&stale, now), Verdict::Replay);
        let mut recent = arm_frame();
        sign_frame(&mut recent, &key(), 4, now - REPLAY_WINDOW + 100).expect("sign");
        assert_eq!(vehicle.verify(&recent, now), Verdict::Accepted);
    }

    #[test]
    fn outgoing_timestamps_increase_and_survive_a_restart() {
        let now = 5_000_000_000;
        let mut s = Signer::new(key(), 1, Timestamps::default(), now);
        assert!(s.needs_reserve(now, 3));
        let stored = s.reserve(now);
        assert_eq!(stored.own, now + RESERVE);
        let mut last = 0;
        for _ in 0..3 {
            let mut f = Framer::new(1, 1).frame(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
            s.sign(&mut f, now).expect("sign");
            let (_, ts, ok) = check(&f, &key()).expect("signed");
            assert!(ok && ts > last);
            last = ts;
        }
        assert!(!s.needs_reserve(now, 3));
        // Killed and restarted with the wall clock set back: still above every one used.
        let text = stored.to_text();
        let back = Timestamps::parse(&text).expect("parses");
        let mut again = Signer::new(key(), 1, back, now - 1_000_000);
        let mut f = Framer::new(1, 1).frame(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        again.sign(&mut f, now - 1_000_000).expect("sign");
        let (_, ts, _) = check(&f, &key()).expect("signed");
        assert!(ts > last);
    }

    #[test]
    fn timestamps_text_round_trips_and_bad_lines_are_named() {
        let mut t = Timestamps {
            own: 42,
            ..Default::default()
        };
        t.streams.insert((0, 255, 190), 41);
        t.streams.insert((2, 1, 1), 7);
        assert_eq!(Timestamps::parse(&t.to_text()), Ok(t));
        let e = Timestamps::parse("own 1\nstream x 1 1 1\n").expect_err("bad");
        assert!(e.contains("line 2"), "{e}");
    }

    #[test]
    fn key_files_raw_hex_or_refused_by_name() {
        let dir = std::env::temp_dir().join(format!("sailmpc-signing-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let raw = dir.join("raw.key");
        let bytes = *key().bytes();
        std::fs::write(&raw, bytes).expect("write");
        assert_eq!(SecretKey::from_file(&raw).expect("raw").bytes(), &bytes);
        let hex = dir.join("hex.key");
        std::fs::write(&hex, format!("  {}\n", key().to_hex().to_uppercase())).expect("write");
        assert_eq!(SecretKey::from_file(&hex).expect("hex"), key());
        let short = dir.join("short.key");
        std::fs::write(&short, "abcd").expect("write");
        let e = SecretKey::from_file(&short).expect_err("short").to_string();
        assert!(e.contains("short.key") && e.contains("4 bytes"), "{e}");
        let e = SecretKey::from_file(&dir.join("missing.key"))
            .expect_err("missing")
            .to_string();
        assert!(e.contains("missing.key"), "{e}");
        // The stored key: owner-only, read back, removed.
        let files = SigningFiles::new(&dir);
        files.save_key(Some(&key())).expect("save");
        assert_eq!(files.load_key().expect("load"), Some(key()));
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(files.key_path())
                .expect("meta")
                .permissions()
                .mode();
            assert_eq!(mode & 0o777, 0o600);
        }
        files.save_key(None).expect("remove");
        assert_eq!(files.load_key().expect("load"), None);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
