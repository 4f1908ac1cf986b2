//! ArduPilot Rover's SITL firmware as a child process: where the binary is, the working folder
//! it runs in (the servo script, the parameter files, its logs and eeprom), a free instance
//! number, and the process itself, killed when dropped and when this process dies.
//!
//! A user builds the binary from ArduPilot's source (`./waf configure --board sitl && ./waf
//! rover`, giving `build/sitl/bin/ardurover`); `sim --ardupilot PATH` takes it, or a folder
//! holding `bin/ardurover`, and `SAILMPC_ARDUPILOT` says the same when no PATH is given.

use std::fs;
use std::io;
use std::net::{TcpListener, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use thiserror::Error;

/// Wall time, us since the Unix epoch (the `.tlog` record's clock).
pub fn unix_us_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// The environment variable naming the firmware (binary or folder) when `--ardupilot` has no
/// path.
pub const FIRMWARE_ENV: &str = "SAILMPC_ARDUPILOT";

/// The servo script the companion steers through (ardupilot/scripts/).
pub const SERVO_SCRIPT: &str = include_str!("../../ardupilot/scripts/sailmpc_servo.lua");
/// Its file name in the firmware's `scripts/` folder.
pub const SERVO_SCRIPT_NAME: &str = "sailmpc_servo.lua";
/// The script's parameters (SCR_ENABLE).
pub const SCRIPT_PARM: &str = include_str!("../../ardupilot/sailmpc.parm");

/// Why the firmware could not be started.
#[derive(Debug, Error)]
pub enum FirmwareError {
    /// No path given and no environment variable set.
    #[error(
        "no ArduPilot SITL firmware given: pass --ardupilot PATH (an ardurover binary, or a \
         folder holding bin/ardurover) or set {FIRMWARE_ENV}; build one from ArduPilot's source \
         with `./waf configure --board sitl && ./waf rover` (build/sitl/bin/ardurover)"
    )]
    NotGiven,
    /// The path names no executable.
    #[error(
        "{path}: not an ArduPilot SITL binary (no such file, or a folder without bin/ardurover)"
    )]
    NotFound {
        /// The path as given.
        path: PathBuf,
    },
    /// No instance number with free ports.
    #[error(
        "no free ArduPilot SITL instance number in {first}..{last} (ports 5760+10N.., 9002+10N)"
    )]
    NoInstance {
        /// First tried.
        first: u16,
        /// Last tried.
        last: u16,
    },
    /// The working folder could not be written.
    #[error("preparing the firmware's folder {path}: {source}")]
    Folder {
        /// The folder.
        path: PathBuf,
        /// The error.
        source: io::Error,
    },
    /// The binary would not start.
    #[error("starting {path}: {source}")]
    Spawn {
        /// The binary.
        path: PathBuf,
        /// The error.
        source: io::Error,
    },
}

/// The firmware binary `given` (a binary or a folder with `bin/ardurover`), else the one
/// [`FIRMWARE_ENV`] names.
pub fn locate(given: Option<&Path>) -> Result<PathBuf, FirmwareError> {
    let path = match given {
        Some(p) => p.to_path_buf(),
        None => std::env::var_os(FIRMWARE_ENV)
            .map(PathBuf::from)
            .ok_or(FirmwareError::NotGiven)?,
    };
    let binary = if path.is_dir() {
        path.join("bin").join("ardurover")
    } else {
        path.clone()
    };
    if binary.is_file() {
        Ok(binary)
    } else {
        Err(FirmwareError::NotFound { path })
    }
}

/// ArduPilot SITL's ports for instance `n` (`-I n`): SERIAL0..2 on TCP, the JSON physics' UDP.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ports {
    /// The instance number.
    pub instance: u16,
    /// SERIAL0, the ground station's (TCP 5760 + 10 n).
    pub serial0: u16,
    /// SERIAL1, the companion's (TCP 5762 + 10 n).
    pub serial1: u16,
    /// Where ArduPilot sends its servo packets (UDP 9002 + 10 n).
    pub json: u16,
}

impl Ports {
    /// The ports of instance `n`.
    pub fn of(n: u16) -> Ports {
        Ports {
            instance: n,
            serial0: 5760 + 10 * n,
            serial1: 5762 + 10 * n,
            json: 9002 + 10 * n,
        }
    }

    fn free(&self) -> bool {
        let tcp = (0..4).all(|i| TcpListener::bind(("127.0.0.1", self.serial0 + i)).is_ok());
        // 5501..5503 + 10 n are SITL's own RC and simulator ports.
        let udp = [self.json, self.json + 1]
            .into_iter()
            .chain((0..3).map(|i| 5501 + 10 * self.instance + i))
            .all(|p| UdpSocket::bind(("127.0.0.1", p)).is_ok());
        tcp && udp
    }
}

/// Instance numbers tried, from a process-dependent start so that runs side by side rarely
/// meet.
const INSTANCES: std::ops::Range<u16> = 10..90;

/// An instance whose ports are free now.
pub fn free_instance() -> Result<Ports, FirmwareError> {
    let span = INSTANCES.end - INSTANCES.start;
    let start = (std::process::id() % u32::from(span)) as u16;
    (0..span)
        .map(|k| Ports::of(INSTANCES.start + (start + k) % span))
        .find(Ports::free)
        .ok_or(FirmwareError::NoInstance {
            first: INSTANCES.start,
            last: INSTANCES.end - 1,
        })
}

/// How to start the firmware.
#[derive(Debug, Clone)]
pub struct Launch {
    /// The binary.
    pub binary: PathBuf,
    /// The working folder (made, with `scripts/`, if missing).
    pub dir: PathBuf,
    /// The ports.
    pub ports: Ports,
    /// Parameter files, in order (later ones win), as (file name, text): written into `dir`.
    pub defaults: Vec<(String, String)>,
    /// `--home LAT,LON,ALT,HEADING`, degrees and metres.
    pub home: (f64, f64, f64, f64),
    /// `--speedup`: the most simulated seconds per wall second the firmware allows itself.
    pub speedup: f64,
}

/// The running firmware; killed when dropped.
#[derive(Debug)]
pub struct Firmware {
    child: Child,
    /// Its log (stdout and stderr).
    pub log: PathBuf,
}

impl Launch {
    /// Writes the folder and starts the firmware on the JSON physics at 127.0.0.1.
    pub fn start(&self) -> Result<Firmware, FirmwareError> {
        let folder = |source| FirmwareError::Folder {
            path: self.dir.clone(),
            source,
        };
        let scripts = self.dir.join("scripts");
        fs::create_dir_all(&scripts).map_err(folder)?;
        fs::write(scripts.join(SERVO_SCRIPT_NAME), SERVO_SCRIPT).map_err(folder)?;
        let mut files = Vec::new();
        for (name, text) in &self.defaults {
            let path = self.dir.join(name);
            fs::write(&path, text).map_err(folder)?;
            files.push(path);
        }
        let log = self.dir.join("ardurover.log");
        let out = fs::File::create(&log).map_err(folder)?;
        let err = out.try_clone().map_err(folder)?;
        let defaults = files
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(",");
        let (lat, lon, alt, hdg) = self.home;
        let mut cmd = Command::new(&self.binary);
        cmd.current_dir(&self.dir)
            .args(["--model", "JSON:127.0.0.1", "-w"])
            .args(["-I", &self.ports.instance.to_string()])
            .args(["--speedup", &format!("{}", self.speedup)])
            .args(["--defaults", &defaults])
            .args(["--home", &format!("{lat:.7},{lon:.7},{alt:.1},{hdg:.1}")])
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err);
        die_with_parent(&mut cmd);
        let child = cmd.spawn().map_err(|source| FirmwareError::Spawn {
            path: self.binary.clone(),
            source,
        })?;
        Ok(Firmware { child, log })
    }
}

/// The child gets SIGKILL when this process dies, however it dies (Linux PR_SET_PDEATHSIG).
#[cfg(target_os = "linux")]
fn die_with_parent(cmd: &mut Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: prctl is async-signal-safe and touches no memory of the parent.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                return Err(io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

#[cfg(not(target_os = "linux"))]
fn die_with_parent(_cmd: &mut Command) {}

impl Firmware {
    /// Whether it has exited, and how.
    pub fn exited(&mut self) -> Option<std::process::ExitStatus> {
        self.child.try_wait().ok().flatten()
    }

    /// Kills it and waits for it.
    pub fn stop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// The last lines of its log, for an error message.
    pub fn log_tail(&self, lines: usize) -> String {
        let text = fs::read_to_string(&self.log).unwrap_or_default();
        let all: Vec<&str> = text.lines().collect();
        all[all.len().saturating_sub(lines)..].join("\n")
    }
}

impl Drop for Firmware {
    fn drop(&mut self) {
        self.stop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ports_are_sitls() {
        let p = Ports::of(5);
        assert_eq!((p.serial0, p.serial1, p.json), (5810, 5812, 9052));
    }

    #[test]
    fn a_missing_firmware_is_named_with_how_to_get_one() {
        let e = locate(Some(Path::new("/nonexistent/ardurover"))).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/ardurover"), "{e}");
        let dir = std::env::temp_dir().join(format!("sailmpc-fw-{}", std::process::id()));
        fs::create_dir_all(&dir).expect("dir");
        let e = locate(Some(&dir)).unwrap_err();
        assert!(e.to_string().contains("bin/ardurover"), "{e}");
        assert!(FirmwareError::NotGiven.to_string().contains("./waf rover"));
    }

    #[test]
    fn the_servo_script_needs_no_lua_modules() {
        assert!(
            !SERVO_SCRIPT.contains("require("),
            "the one file must install alone"
        );
        assert!(SCRIPT_PARM.contains("SCR_ENABLE 1"));
    }
}
