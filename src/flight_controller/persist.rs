//! The flight controller's state directory: the mission (QGC WPL 110), the parameters (`.parm`) and
//! the mission progress (`progress.toml`, see [`super::resume`]), each written atomically
//! (temporary file, fsync, rename) whenever it changes, and read back at start-up so a
//! restart resumes with the same mission, settings and progress. A file that does not
//! parse is reported, moved aside (never deleted: it may be the only copy of a mission), and
//! the defaults are used; the program never panics on it.

use std::path::{Path, PathBuf};

use crate::params::{parm_file, ParamStore};
use crate::protocol::mission::Mission;

use super::resume::Saved;

/// File names inside the state directory.
const MISSION_FILE: &str = "mission.waypoints";
const PARAMS_FILE: &str = "params.parm";
const PROGRESS_FILE: &str = "progress.toml";

/// The state directory.
#[derive(Debug, Clone)]
pub struct StateDir {
    dir: PathBuf,
}

/// What loading found, for the log and a STATUSTEXT.
#[derive(Debug, Default)]
pub struct Loaded {
    /// The stored mission, if there was a valid one.
    pub mission: Option<Mission>,
    /// How many parameters the stored file set.
    pub params_applied: usize,
    /// Problems: each names the file, what was wrong, and where the file went.
    pub problems: Vec<String>,
}

impl StateDir {
    /// The directory `dir`, created if missing.
    pub fn open(dir: &Path) -> std::io::Result<StateDir> {
        std::fs::create_dir_all(dir)?;
        Ok(StateDir {
            dir: dir.to_path_buf(),
        })
    }

    /// The directory's path.
    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// Reads the stored mission and applies the stored parameters to `params`.
    pub fn load(&self, params: &mut ParamStore) -> Loaded {
        let mut loaded = Loaded::default();
        let mission_path = self.dir.join(MISSION_FILE);
        if mission_path.exists() {
            let parsed = std::fs::read_to_string(&mission_path)
                .map_err(|e| e.to_string())
                .and_then(|t| Mission::from_wpl(&t).map_err(|e| e.to_string()))
                .and_then(|m| m.validate().map(|_| m).map_err(|e| format!("{e:?}")));
            match parsed {
                Ok(m) => loaded.mission = Some(m),
                Err(e) => loaded
                    .problems
                    .push(self.set_aside(&mission_path, &e, "using defaults")),
            }
        }
        let params_path = self.dir.join(PARAMS_FILE);
        if params_path.exists() {
            let applied = parm_file::load(&params_path)
                .map_err(|e| e.to_string())
                .and_then(|entries| parm_file::apply(params, &entries).map_err(|e| e.to_string()));
            match applied {
                Ok(changed) => loaded.params_applied = changed.len(),
                Err(e) => loaded
                    .problems
                    .push(self.set_aside(&params_path, &e, "using defaults")),
            }
        }
        loaded
    }

    /// The stored mission progress, None when there is none. A file that does not parse is
    /// moved aside and the problem returned.
    pub fn load_progress(&self) -> Result<Option<Saved>, String> {
        let path = self.dir.join(PROGRESS_FILE);
        if !path.exists() {
            return Ok(None);
        }
        std::fs::read_to_string(&path)
            .map_err(|e| e.to_string())
            .and_then(|t| Saved::from_toml(&t))
            .map(Some)
            .map_err(|e| self.set_aside(&path, &e, "not resuming"))
    }

    /// Stores the mission progress.
    pub fn save_progress(&self, saved: &Saved) -> std::io::Result<()> {
        let text = saved.to_toml().map_err(std::io::Error::other)?;
        parm_file::write_atomic(self.dir.join(PROGRESS_FILE), text.as_bytes())
    }

    /// Moves a bad file to `NAME.corrupt-N` (the first free N) and says so, and what is done
    /// `instead`.
    fn set_aside(&self, path: &Path, why: &str, instead: &str) -> String {
        let mut n = 1;
        let aside = loop {
            let mut name = path.as_os_str().to_owned();
            name.push(format!(".corrupt-{n}"));
            let candidate = PathBuf::from(name);
            if !candidate.exists() {
                break candidate;
            }
            n += 1;
        };
        match std::fs::rename(path, &aside) {
            Ok(()) => format!(
                "{}: {why}; moved to {}, {instead}",
                path.display(),
                aside.display()
            ),
            Err(e) => format!(
                "{}: {why}; could not move it aside ({e}), {instead}",
                path.display()
            ),
        }
    }

    /// Stores the mission.
    pub fn save_mission(&self, mission: &Mission) -> std::io::Result<()> {
        parm_file::write_atomic(self.dir.join(MISSION_FILE), mission.to_wpl().as_bytes())
    }

    /// Stores the parameters.
    pub fn save_params(&self, params: &ParamStore) -> std::io::Result<()> {
        parm_file::save(self.dir.join(PARAMS_FILE), params)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::mission::MissionItem;

    fn temp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("sailmpc-state-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn mission_and_params_survive_a_restart() {
        let dir = StateDir::open(&temp("restart")).expect("dir");
        let mission = Mission::new(vec![
            MissionItem::waypoint(0, 360_664_000, 1_203_700_000),
            MissionItem::waypoint(1, 360_673_000, 1_203_711_000),
        ]);
        dir.save_mission(&mission).expect("save");
        let mut params = crate::default_params();
        params.set("MPC_QY_ROLL", 3.0).expect("in range");
        dir.save_params(&params).expect("save");
        let mut fresh = crate::default_params();
        let loaded = StateDir::open(dir.path()).expect("reopen").load(&mut fresh);
        assert!(loaded.problems.is_empty(), "{:?}", loaded.problems);
        assert_eq!(loaded.mission.map(|m| m.items.len()), Some(2));
        assert_eq!(fresh.get("MPC_QY_ROLL"), Some(3.0));
    }

    #[test]
    fn a_corrupt_file_is_reported_and_moved_aside() {
        let path = temp("corrupt");
        let dir = StateDir::open(&path).expect("dir");
        std::fs::write(path.join(MISSION_FILE), "QGC WPL 110\n0\t1\t0\t16\tbroken").expect("write");
        std::fs::write(path.join(PARAMS_FILE), "MPC_N 9999\n").expect("write");
        let mut params = crate::default_params();
        let loaded = dir.load(&mut params);
        assert!(loaded.mission.is_none());
        assert_eq!(loaded.problems.len(), 2, "{:?}", loaded.problems);
        assert!(loaded
            .problems
            .iter()
            .any(|p| p.contains("mission.waypoints") && p.contains("corrupt-1")));
        assert!(loaded.problems.iter().any(|p| p.contains("MPC_N")));
        assert!(
            path.join("mission.waypoints.corrupt-1").exists() && !path.join(MISSION_FILE).exists()
        );
        assert_eq!(params.get("MPC_N"), Some(10.0), "defaults kept");
    }
}
