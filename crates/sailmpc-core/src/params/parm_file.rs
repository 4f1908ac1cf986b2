//! `.parm` files (the ArduPilot/MAVProxy format) for a [`ParamStore`], and the atomic write that
//! mission and parameter persistence share.
//!
//! Read: one `NAME VALUE` a line, whitespace separated (Mission Planner's `NAME,VALUE` too), `#`
//! starts a comment, blank lines are skipped; a name given twice is an error, since which value
//! was meant is unclear. Written: a header comment, then `NAME VALUE` sorted by name, each value
//! in the shortest form that reads back to the same f32.
//!
//! Applying a file is all or nothing: every line is checked first and nothing changes unless
//! all pass, so a typo cannot leave the boat half configured.

use std::fmt;
use std::fs::{self, File};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use thiserror::Error;

use super::{ParamError, ParamStore};

/// One `NAME VALUE` line of a file.
#[derive(Debug, Clone, PartialEq)]
pub struct ParmEntry {
    /// 1-based line number, for messages.
    pub line: usize,
    /// Parameter name.
    pub name: String,
    /// Value.
    pub value: f32,
}

/// A line that is not a `NAME VALUE` pair.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("line {line}: {reason}: `{text}`")]
pub struct ParmSyntaxError {
    /// 1-based line number.
    pub line: usize,
    /// The line as written.
    pub text: String,
    /// What is wrong with it.
    pub reason: String,
}

/// A file that could not be loaded.
#[derive(Debug, Error)]
pub enum ParmFileError {
    /// Reading failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// A line is malformed.
    #[error("{}: {source}", path.display())]
    Syntax {
        /// The file.
        path: PathBuf,
        /// The line and what is wrong.
        source: ParmSyntaxError,
    },
}

/// A line refused by the store: unknown name or illegal value.
#[derive(Debug, Clone, PartialEq)]
pub struct LineProblem {
    /// 1-based line number.
    pub line: usize,
    /// Why the store refused it.
    pub error: ParamError,
}

/// Every refused line of a file; nothing of it was applied.
#[derive(Debug, Clone, PartialEq)]
pub struct ApplyError {
    /// The refused lines, in file order.
    pub problems: Vec<LineProblem>,
}

impl fmt::Display for ApplyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "parameter file not applied:")?;
        for problem in &self.problems {
            write!(f, " line {}: {};", problem.line, problem.error)?;
        }
        Ok(())
    }
}

impl std::error::Error for ApplyError {}

/// Parses the text of a `.parm` file.
pub fn parse(text: &str) -> Result<Vec<ParmEntry>, ParmSyntaxError> {
    let mut entries: Vec<ParmEntry> = Vec::new();
    for (index, raw) in text.lines().enumerate() {
        let line = index + 1;
        let fail = |reason: String| ParmSyntaxError {
            line,
            text: raw.to_string(),
            reason,
        };
        let content = raw.split('#').next().unwrap_or_default().trim();
        if content.is_empty() {
            continue;
        }
        let mut fields = content
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|field| !field.is_empty());
        let (Some(name), Some(value), None) = (fields.next(), fields.next(), fields.next()) else {
            return Err(fail("expected NAME VALUE".to_string()));
        };
        let value = match value.parse::<f32>() {
            Ok(value) if value.is_finite() => value,
            _ => return Err(fail(format!("`{value}` is not a finite number"))),
        };
        if let Some(first) = entries.iter().find(|e| e.name == name) {
            return Err(fail(format!(
                "{name} is already set on line {}",
                first.line
            )));
        }
        let name = name.to_string();
        entries.push(ParmEntry { line, name, value });
    }
    Ok(entries)
}

/// Reads and parses a `.parm` file.
pub fn load(path: impl AsRef<Path>) -> Result<Vec<ParmEntry>, ParmFileError> {
    let path = path.as_ref();
    let text = fs::read_to_string(path).map_err(|source| ParmFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&text).map_err(|source| ParmFileError::Syntax {
        path: path.to_path_buf(),
        source,
    })
}

/// Sets every entry if all are legal, else none; returns the names whose value changed.
pub fn apply(store: &mut ParamStore, entries: &[ParmEntry]) -> Result<Vec<String>, ApplyError> {
    let problems: Vec<LineProblem> = entries
        .iter()
        .filter_map(|entry| {
            let error = store.check(&entry.name, entry.value).err()?;
            Some(LineProblem {
                line: entry.line,
                error,
            })
        })
        .collect();
    if !problems.is_empty() {
        return Err(ApplyError { problems });
    }
    let mut changed = Vec::new();
    for entry in entries {
        // Cannot fail: `set` refuses exactly what `check` refused above.
        let old = store
            .set(&entry.name, entry.value)
            .map_err(|error| ApplyError {
                problems: vec![LineProblem {
                    line: entry.line,
                    error,
                }],
            })?;
        if old != entry.value {
            changed.push(entry.name.clone());
        }
    }
    Ok(changed)
}

/// The store as `.parm` text: a header comment, then `NAME VALUE` lines sorted by name.
pub fn to_text(store: &ParamStore) -> String {
    let mut rows: Vec<_> = store.iter().collect();
    rows.sort_by_key(|(def, _)| def.name);
    let mut out = String::from("# sailmpc parameters (ArduPilot .parm format: NAME VALUE)\n");
    for (def, value) in rows {
        // f32's Display is the shortest text that parses back to the same value.
        out.push_str(&format!("{:<16} {}\n", def.name, value));
    }
    out
}

/// Writes the store to `path` atomically.
pub fn save(path: impl AsRef<Path>, store: &ParamStore) -> io::Result<()> {
    write_atomic(path, to_text(store).as_bytes())
}

/// Replaces `path` with `bytes` so that a crash leaves either the old or the new file: write a
/// temporary file in the same directory, fsync it, rename it over `path`, fsync the directory.
pub fn write_atomic(path: impl AsRef<Path>, bytes: &[u8]) -> io::Result<()> {
    // Two writers in one process must not share a temporary file.
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let path = path.as_ref();
    let name = path
        .file_name()
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "path has no file name"))?;
    let dir = match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir,
        _ => Path::new("."),
    };
    let tmp = dir.join(format!(
        ".{}.{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let result = write_then_rename(&tmp, path, dir, bytes);
    if result.is_err() {
        // Best effort: the error that matters is the one being returned.
        let _ = fs::remove_file(&tmp);
    }
    result
}

fn write_then_rename(tmp: &Path, path: &Path, dir: &Path, bytes: &[u8]) -> io::Result<()> {
    let mut file = File::create(tmp)?;
    file.write_all(bytes)?;
    file.sync_all()?;
    drop(file);
    fs::rename(tmp, path)?;
    sync_dir(dir)
}

/// Makes the rename itself durable.
#[cfg(unix)]
fn sync_dir(dir: &Path) -> io::Result<()> {
    File::open(dir)?.sync_all()
}

#[cfg(not(unix))]
fn sync_dir(_dir: &Path) -> io::Result<()> {
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::{ParamDef, ParamKind};

    const fn def(name: &'static str, default: f32, min: f32, max: f32) -> ParamDef {
        ParamDef::real(name, default, min, max, "", "test parameter")
    }

    const TABLE: &[ParamDef] = &[
        def("WP_RADIUS", 5.0, 1.0, 100.0),
        def("MPC_QU_SAIL", 0.1, 0.0, 1e6),
        def("LOS_LOOKAHEAD", 20.0, 1.0, 500.0),
        ParamDef {
            kind: ParamKind::Int,
            ..def("MPC_N", 10.0, 1.0, 50.0)
        },
    ];

    fn store() -> ParamStore {
        ParamStore::new(&[TABLE]).expect("valid table")
    }

    /// A fresh directory under the system temp dir, removed by the caller.
    fn scratch_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("parm_file_{name}_{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).expect("create scratch dir");
        dir
    }

    #[test]
    fn save_then_load_round_trips_every_f32() {
        let mut store = store();
        store
            .set("MPC_QU_SAIL", 0.1 + f32::EPSILON)
            .expect("in range");
        store
            .set("LOS_LOOKAHEAD", 1.0 / 3.0 * 100.0)
            .expect("in range");
        store.set("MPC_N", 12.0).expect("in range");
        let text = to_text(&store);
        assert!(text.starts_with('#'));
        let names: Vec<_> = parse(&text)
            .expect("own output parses")
            .into_iter()
            .map(|e| e.name)
            .collect();
        assert_eq!(
            names,
            ["LOS_LOOKAHEAD", "MPC_N", "MPC_QU_SAIL", "WP_RADIUS"]
        );
        assert!(text.contains("MPC_N            12\n"));

        let dir = scratch_dir("round_trip");
        let path = dir.join("sailmpc.parm");
        save(&path, &store).expect("save");
        let mut loaded = ParamStore::new(&[TABLE]).expect("valid table");
        let changed = apply(&mut loaded, &load(&path).expect("load")).expect("apply");
        assert_eq!(changed, ["LOS_LOOKAHEAD", "MPC_N", "MPC_QU_SAIL"]);
        for (def, value) in store.iter() {
            assert_eq!(
                loaded.get(def.name).map(f32::to_bits),
                Some(value.to_bits())
            );
        }
        fs::remove_dir_all(dir).expect("clean up");
    }

    #[test]
    fn comments_blank_lines_and_mission_planner_commas_are_read() {
        let text = "# MAVProxy header\n\nWP_RADIUS 7   # trailing comment\r\n  MPC_N,12\nLOS_LOOKAHEAD\t1e2\n";
        let entries = parse(text).expect("valid");
        let got: Vec<_> = entries
            .iter()
            .map(|e| (e.line, e.name.as_str(), e.value))
            .collect();
        assert_eq!(
            got,
            [
                (3, "WP_RADIUS", 7.0),
                (4, "MPC_N", 12.0),
                (5, "LOS_LOOKAHEAD", 100.0)
            ]
        );
    }

    #[test]
    fn bad_lines_name_line_and_text() {
        let err = |text: &str| parse(text).expect_err("bad line");
        let e = err("WP_RADIUS 5\nMPC_N\n");
        assert_eq!((e.line, e.text.as_str()), (2, "MPC_N"));
        assert_eq!(
            err("WP_RADIUS five\n").to_string(),
            "line 1: `five` is not a finite number: `WP_RADIUS five`"
        );
        assert_eq!(err("WP_RADIUS nan\n").line, 1);
        assert_eq!(err("A 1 2\n").line, 1);
        let dup = err("WP_RADIUS 5\n\nWP_RADIUS 6\n");
        assert_eq!(dup.line, 3);
        assert!(dup.reason.contains("line 1"));

        let dir = scratch_dir("bad_lines");
        let path = dir.join("bad.parm");
        fs::write(&path, "WP_RADIUS 5\nMPC_N x\n").expect("write");
        let message = load(&path).expect_err("bad file").to_string();
        assert!(
            message.contains("bad.parm") && message.contains("line 2"),
            "{message}"
        );
        assert!(matches!(
            load(dir.join("missing.parm")),
            Err(ParmFileError::Io { .. })
        ));
        fs::remove_dir_all(dir).expect("clean up");
    }

    #[test]
    fn unknown_names_and_bad_values_apply_nothing() {
        let mut store = store();
        let entries =
            parse("WP_RADIUS 9\nNO_SUCH 1\nMPC_N 1000\nMPC_QU_SAIL 2\n").expect("valid syntax");
        let err = apply(&mut store, &entries).expect_err("refused");
        let lines: Vec<_> = err.problems.iter().map(|p| p.line).collect();
        assert_eq!(lines, [2, 3]);
        assert!(matches!(err.problems[0].error, ParamError::Unknown { .. }));
        assert!(matches!(
            err.problems[1].error,
            ParamError::OutOfRange { .. }
        ));
        assert!(err
            .to_string()
            .contains("line 2: unknown parameter NO_SUCH"));
        // All or nothing: the good lines were not applied either.
        assert_eq!(store.get("WP_RADIUS"), Some(5.0));
        assert_eq!(store.get("MPC_QU_SAIL"), Some(0.1));
    }

    #[test]
    fn atomic_write_replaces_the_file_and_leaves_no_temporary() {
        let dir = scratch_dir("atomic");
        let path = dir.join("mission.waypoints");
        write_atomic(&path, b"old").expect("first write");
        write_atomic(&path, b"new").expect("second write");
        assert_eq!(fs::read(&path).expect("read"), b"new");
        let files: Vec<_> = fs::read_dir(&dir)
            .expect("list")
            .map(|entry| entry.expect("entry").file_name())
            .collect();
        assert_eq!(files, [std::ffi::OsString::from("mission.waypoints")]);
        // A failed write leaves nothing behind either.
        assert!(write_atomic(dir.join("no_such_dir").join("x"), b"x").is_err());
        assert_eq!(fs::read_dir(&dir).expect("list").count(), 1);
        fs::remove_dir_all(dir).expect("clean up");
    }
}
