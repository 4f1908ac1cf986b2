//! Telemetry logs in the `.tlog` format that MAVProxy writes and pymavlink's tools
//! (`mavlogdump.py`, `mavlink_connection("x.tlog")`) read: each record is the time as a
//! big-endian u64 of microseconds since the Unix epoch, then one MAVLink frame ([`record`], the
//! one encoder of it: the flight controller's log and the vehicle link's tap both use it).
//!
//! [`Tlog`] writes the vehicle's clock from `epoch_us` on, not the wall clock, so that a log of
//! a lockstep run at 300x plays back at the pace the boat sailed.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::MavHeader;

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
    out: BufWriter<File>,
    epoch_us: u64,
}

impl Tlog {
    /// Creates (truncates) `path`; record times are `epoch_us` plus the vehicle time.
    pub fn create(path: &Path, epoch_us: u64) -> io::Result<Tlog> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        Ok(Tlog {
            out: BufWriter::new(File::create(path)?),
            epoch_us,
        })
    }

    /// Appends one frame (already encoded) at vehicle time `time_ms`.
    pub fn frame(&mut self, time_ms: u64, bytes: &[u8]) -> io::Result<()> {
        self.frame_at(self.epoch_us + time_ms * 1000, bytes)
    }

    /// Appends one frame (already encoded) stamped `unix_us` as it is, for frames that carry
    /// their own time (the vehicle link's tap stamps each with the wall clock).
    pub fn frame_at(&mut self, unix_us: u64, bytes: &[u8]) -> io::Result<()> {
        self.out.write_all(&record(unix_us, bytes))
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
        let mut log = Tlog::create(&path, 1_700_000_000_000_000).expect("create");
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
        let mut log = Tlog::create(&path, 0).expect("create");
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
}
