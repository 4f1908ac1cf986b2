//! Telemetry logs in the `.tlog` format that MAVProxy writes and pymavlink's tools
//! (`mavlogdump.py`, `mavlink_connection("x.tlog")`) read: each record is the time as a
//! big-endian u64 of microseconds since the Unix epoch, then one MAVLink frame ([`record`], the
//! one encoder of it: the flight controller's log and the vehicle link's tap both use it).
//!
//! [`Tlog`] writes the vehicle's clock from `epoch_us` on, not the wall clock, so that a log of
//! a lockstep run at 300x plays back at the pace the boat sailed. It holds at most
//! LOG_FILE_MAX_MB ([`super::capped`]): whole records, then none.

use std::io;
use std::path::Path;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::MavHeader;

use super::capped::{CappedFile, Full};

/// One `.tlog` record: the time in microseconds since the Unix epoch as 8 big-endian bytes,
/// then the frame.
pub fn record(unix_us: u64, frame: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(8 + frame.len());
    out.extend_from_slice(&unix_us.to_be_bytes());
    out.extend_from_slice(frame);
    out
}

/// A `.tlog` being written.
pub struct Tlog {
    out: CappedFile,
    epoch_us: u64,
}

impl Tlog {
    /// Creates (truncates) `path` to hold at most `max_bytes` ([`super::capped::max_bytes`]);
    /// record times are `epoch_us` plus the vehicle time.
    pub fn create(path: &Path, epoch_us: u64, max_bytes: u64) -> io::Result<Tlog> {
        Ok(Tlog {
            out: CappedFile::create(path, max_bytes)?,
            epoch_us,
        })
    }

    /// The log, the first time this is asked after it filled (then the run says so, once).
    pub fn take_full(&mut self) -> Option<Full> {
        self.out.take_full()
    }

    /// The log, once it is full.
    pub fn full(&self) -> Option<Full> {
        self.out.full()
    }

    /// Appends one frame (already encoded) at vehicle time `time_ms`.
    pub fn frame(&mut self, time_ms: u64, bytes: &[u8]) -> io::Result<()> {
        self.frame_at(self.epoch_us + time_ms * 1000, bytes)
    }

    /// Appends one frame (already encoded) stamped `unix_us` as it is, for frames that carry
    /// their own time (the vehicle link's tap stamps each with the wall clock).
    pub fn frame_at(&mut self, unix_us: u64, bytes: &[u8]) -> io::Result<()> {
        self.out.record(&record(unix_us, bytes)).map(drop)
    }

    /// Appends a decoded message with its sender's header, re-encoded as MAVLink 2. A
    /// SETUP_SIGNING is never written: it carries the signing key (the GCS link consumes it
    /// before it could get here; this is the second lock on that door).
    pub fn message(&mut self, time_ms: u64, header: MavHeader, msg: &MavMessage) -> io::Result<()> {
        if matches!(msg, MavMessage::SETUP_SIGNING(_)) {
            return Ok(());
        }
        let mut bytes = Vec::with_capacity(64);
        mavlink::write_v2_msg(&mut bytes, header, msg).map_err(io::Error::other)?;
        self.frame(time_ms, &bytes)
    }

    /// Pushes buffered records to the file.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::Decoder;

    #[test]
    fn records_are_a_timestamp_then_a_frame() {
        let path = std::env::temp_dir().join(format!("sailmpc-tlog-{}.tlog", std::process::id()));
        let mut log = Tlog::create(&path, 1_700_000_000_000_000, u64::MAX).expect("create");
        let hb = crate::protocol::named_value::named_float(5, "X", 1.5);
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 7,
        };
        log.message(2500, header, &hb).expect("write");
        log.flush().expect("flush");
        let bytes = std::fs::read(&path).expect("read back");
        let t = u64::from_be_bytes(bytes[..8].try_into().expect("8 bytes"));
        assert_eq!(t, 1_700_000_002_500_000);
        let mut d = Decoder::new();
        d.push(&bytes[8..]);
        let (h, m) = d.next_message().expect("a frame follows");
        assert_eq!((h.system_id, h.sequence), (1, 7));
        assert_eq!(m, hb);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn setup_signing_is_never_logged() {
        let path =
            std::env::temp_dir().join(format!("sailmpc-tlog-ss-{}.tlog", std::process::id()));
        let mut log = Tlog::create(&path, 0, u64::MAX).expect("create");
        let setup =
            MavMessage::SETUP_SIGNING(mavlink::dialects::ardupilotmega::SETUP_SIGNING_DATA {
                secret_key: [7; 32],
                ..Default::default()
            });
        log.message(0, MavHeader::default(), &setup).expect("write");
        log.flush().expect("flush");
        assert_eq!(std::fs::metadata(&path).expect("meta").len(), 0);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn a_full_log_ends_on_a_whole_record_and_says_so_once() {
        let path =
            std::env::temp_dir().join(format!("sailmpc-tlog-cap-{}.tlog", std::process::id()));
        let msg = crate::protocol::named_value::named_float(5, "X", 1.5);
        let mut one = Vec::new();
        mavlink::write_v2_msg(&mut one, MavHeader::default(), &msg).expect("encode");
        let record_len = (8 + one.len()) as u64;
        // Room for three records and a half.
        let mut log = Tlog::create(&path, 0, 3 * record_len + record_len / 2).expect("create");
        for k in 0..10 {
            log.message(k * 100, MavHeader::default(), &msg)
                .expect("write");
        }
        assert!(log.take_full().is_some(), "full");
        assert!(log.take_full().is_none(), "told once");
        log.flush().expect("flush");
        let bytes = std::fs::read(&path).expect("read back");
        assert_eq!(bytes.len() as u64, 3 * record_len);
        let mut d = Decoder::new();
        let mut n = 0;
        for rec in bytes.chunks(record_len as usize) {
            d.push(&rec[8..]);
            assert_eq!(d.next_message().map(|(_, m)| m), Some(msg.clone()));
            n += 1;
        }
        assert_eq!(n, 3);
        let _ = std::fs::remove_file(&path);
    }
}
