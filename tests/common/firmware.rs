//! ArduPilot's SITL firmware for the tests that need it: where it is, and what happens when it
//! is not there. `SAILMPC_ARDUPILOT` names it (a folder holding bin/ardurover, or the binary),
//! else `../shared/ardupilot` beside the repository. Without it such a test says, loudly, what
//! it skips and how to get the firmware, and passes; with `SAILMPC_REQUIRE_ARDUPILOT=1` (CI) a
//! missing firmware fails it instead. Child processes here are killed when dropped.

use std::path::PathBuf;
use std::process::Output;
use std::time::{Duration, Instant};

/// The firmware, or None (after saying what `test` skips) when there is none.
pub fn ardupilot(test: &str) -> Option<PathBuf> {
    let path = std::env::var_os("SAILMPC_ARDUPILOT")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/ardupilot"));
    let binary = if path.is_dir() {
        path.join("bin").join("ardurover")
    } else {
        path.clone()
    };
    if binary.is_file() {
        return Some(path);
    }
    let required = std::env::var("SAILMPC_REQUIRE_ARDUPILOT").is_ok_and(|v| v == "1");
    let msg = format!(
        "SKIPPED: {test}: no ArduPilot SITL firmware at {} (set SAILMPC_ARDUPILOT to a folder \
         holding bin/ardurover, built from ArduPilot's source with `./waf configure --board \
         sitl && ./waf rover`)",
        path.display()
    );
    assert!(!required, "{msg}; SAILMPC_REQUIRE_ARDUPILOT=1 requires it");
    eprintln!("{msg}");
    None
}

/// A child process, killed when dropped.
pub struct Child(pub std::process::Child);

impl Child {
    /// Its output once it exits, killing it after `limit`.
    pub fn wait_output(&mut self, limit: Duration) -> Output {
        use std::io::Read;
        // Read both pipes as the child writes, so that a full pipe never stops it.
        let drain = |pipe: Option<Box<dyn Read + Send>>| {
            std::thread::spawn(move || {
                let mut buf = Vec::new();
                if let Some(mut p) = pipe {
                    let _ = p.read_to_end(&mut buf);
                }
                buf
            })
        };
        let out = drain(
            self.0
                .stdout
                .take()
                .map(|p| Box::new(p) as Box<dyn Read + Send>),
        );
        let err = drain(
            self.0
                .stderr
                .take()
                .map(|p| Box::new(p) as Box<dyn Read + Send>),
        );
        let deadline = Instant::now() + limit;
        loop {
            match self.0.try_wait() {
                Ok(Some(_)) => break,
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(50))
                }
                _ => {
                    let _ = self.0.kill();
                    break;
                }
            }
        }
        let stdout = out.join().unwrap_or_default();
        let stderr = err.join().unwrap_or_default();
        let status = self
            .0
            .wait()
            .unwrap_or_else(|e| panic!("waiting for a child: {e}"));
        Output {
            status,
            stdout,
            stderr,
        }
    }

    /// Kills it now.
    pub fn kill(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}
