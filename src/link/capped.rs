//! Output files with a size bound: whatever a run writes that grows with its time (the
//! `.tlog`s, the track CSV) goes through a [`CappedFile`], which takes whole records until the
//! next one would pass LOG_FILE_MAX_MB and then takes no more. The run goes on sailing; the
//! file says as much as fits, never a half record, and the writer tells once that it is full
//! ([`CappedFile::take_full`]) so that the run can say so on stderr, in a STATUSTEXT and in its
//! summary.
//!
//! One bound per file, the same for every file: a folder-wide bound (a boat's SD card holding
//! many runs' logs) is a matter for whoever picks the files' names, above this.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::params::{ParamDef, ParamStore};

/// LOG_FILE_MAX_MB: the largest any one output file of a run may grow.
pub const LOG_FILE_MAX_MB: ParamDef = ParamDef::real(
    "LOG_FILE_MAX_MB",
    256.0,
    0.01,
    100_000.0,
    "MB",
    "Largest size of one log file of a run (tlog, track CSV; 1 MB = 2^20 bytes): past it the file stops growing, the run goes on",
);

/// The output files' parameters.
pub const LOG_PARAMS: &[ParamDef] = &[LOG_FILE_MAX_MB];

/// Bytes in one MB of LOG_FILE_MAX_MB (as ArduPilot counts its LOG_FILE_MB_FREE).
const MB: f64 = 1024.0 * 1024.0;

/// LOG_FILE_MAX_MB in `params`, in bytes.
pub fn max_bytes(params: &ParamStore) -> u64 {
    (params.read(&LOG_FILE_MAX_MB) * MB) as u64
}

/// A file that reached its bound: which, and at what size.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Full {
    /// The file.
    pub path: PathBuf,
    /// Its bound, bytes.
    pub max_bytes: u64,
}

impl Full {
    /// The bound, in MB.
    pub fn max_mb(&self) -> f64 {
        self.max_bytes as f64 / MB
    }

    /// The bound in MB as a person writes it: "256", "0.05".
    pub fn max_mb_text(&self) -> String {
        mb(self.max_mb())
    }

    /// The file's name without its folder.
    pub fn name(&self) -> String {
        self.path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| self.path.display().to_string())
    }

    /// The sentence for stderr.
    pub fn text(&self) -> String {
        format!(
            "{} reached LOG_FILE_MAX_MB ({} MB): logging to it stopped; the run goes on",
            self.path.display(),
            self.max_mb_text()
        )
    }

    /// The STATUSTEXT (at most 50 characters for the usual names).
    pub fn status(&self) -> String {
        format!(
            "Log full at {} MB: {} stopped",
            self.max_mb_text(),
            self.name()
        )
    }

    /// What a summary says of it: "sim.tlog at 1 MB".
    pub fn summary(&self) -> String {
        format!("{} at {} MB", self.name(), self.max_mb_text())
    }
}

/// A size in MB as a person writes it: 256, 0.5, 0.05.
fn mb(v: f64) -> String {
    let s = format!("{v:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// A file written in whole records under a bound.
pub struct CappedFile {
    out: BufWriter<File>,
    path: PathBuf,
    written: u64,
    max_bytes: u64,
    full: bool,
    told: bool,
}

impl CappedFile {
    /// Creates (truncates) `path`, and its folder if need be, to hold at most `max_bytes`.
    pub fn create(path: &Path, max_bytes: u64) -> io::Result<CappedFile> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        Ok(CappedFile {
            out: BufWriter::new(File::create(path)?),
            path: path.to_path_buf(),
            written: 0,
            max_bytes,
            full: false,
            told: false,
        })
    }

    /// Appends `record` whole when it fits under the bound: true. The first record that does
    /// not fit fills the file: it and every later one are dropped (false).
    pub fn record(&mut self, record: &[u8]) -> io::Result<bool> {
        if self.full {
            return Ok(false);
        }
        if self.written + record.len() as u64 > self.max_bytes {
            self.full = true;
            // What fits is on disk at once: the run may be stopped any time from here on.
            self.out.flush()?;
            return Ok(false);
        }
        self.out.write_all(record)?;
        self.written += record.len() as u64;
        Ok(true)
    }

    /// Bytes written so far.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// The file, once it is full (and from then on).
    pub fn full(&self) -> Option<Full> {
        self.full.then(|| Full {
            path: self.path.clone(),
            max_bytes: self.max_bytes,
        })
    }

    /// The file, the first time this is asked after it filled; None before and after.
    pub fn take_full(&mut self) -> Option<Full> {
        if !self.full || self.told {
            return None;
        }
        self.told = true;
        self.full()
    }

    /// Pushes buffered records to the file.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("sailmpc-capped-{name}-{}", std::process::id()))
    }

    #[test]
    fn records_go_in_whole_until_the_next_would_pass_the_bound() {
        let path = temp("whole");
        let mut f = CappedFile::create(&path, 100).expect("create");
        for _ in 0..3 {
            assert!(f.record(&[7u8; 30]).expect("write"));
        }
        assert_eq!(f.take_full(), None, "not full at 90 bytes");
        // 90 + 30 > 100: refused whole, though 10 bytes are left; and a small one after it too
        // (the file ends where it filled, not with a later record).
        assert!(!f.record(&[8u8; 30]).expect("write"));
        assert!(!f.record(&[9u8; 5]).expect("write"));
        let full = f.take_full().expect("full now");
        assert_eq!((full.path.clone(), full.max_bytes), (path.clone(), 100));
        assert_eq!(f.take_full(), None, "said once");
        assert_eq!(f.full(), Some(full), "and full from then on");
        f.flush().expect("flush");
        let bytes = std::fs::read(&path).expect("read back");
        assert_eq!(bytes, vec![7u8; 90]);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn what_fits_is_on_disk_as_soon_as_the_file_fills() {
        let path = temp("flushed");
        let mut f = CappedFile::create(&path, 50).expect("create");
        assert!(f.record(&[1u8; 40]).expect("write"));
        assert!(!f.record(&[2u8; 40]).expect("write"));
        // No flush by the caller: a run killed now still leaves its 40 bytes.
        assert_eq!(std::fs::metadata(&path).expect("meta").len(), 40);
        assert_eq!(f.written(), 40);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn the_bound_comes_from_log_file_max_mb() {
        let mut params = ParamStore::new(&[LOG_PARAMS]).expect("table");
        assert_eq!(max_bytes(&params), 256 * 1024 * 1024);
        params
            .apply_assignments(&["LOG_FILE_MAX_MB=0.5".into()])
            .expect("set");
        assert_eq!(max_bytes(&params), 512 * 1024);
        let full = Full {
            path: PathBuf::from("out/sim/sim.tlog"),
            max_bytes: 512 * 1024,
        };
        assert_eq!(full.summary(), "sim.tlog at 0.5 MB");
        assert!(full.status().len() <= 50, "{}", full.status());
        assert!(
            full.text().contains("out/sim/sim.tlog") && full.text().contains("LOG_FILE_MAX_MB"),
            "{}",
            full.text()
        );
    }
}
