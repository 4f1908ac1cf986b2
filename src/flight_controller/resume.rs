//! Carrying on after a restart. The autopilot's [`Checkpoint`] (armed, mode, current item, home,
//! GUIDED target, loiter point, and the opaque_id of the mission it belongs to) is written to
//! the state directory as `progress.toml` whenever it changes. At start-up, if the run that
//! wrote it was armed in a mode that commands (AUTO, RTL, LOITER, GUIDED) and did not stop on
//! purpose, the companion carries on where it was: same mode, same item, armed, said on stderr
//! and in a STATUSTEXT. It does not when BOOT_RESUME is 0, when AUTO's mission is no longer the
//! one it was sailing, or when the item is not in it: then it comes up disarmed in HOLD, as
//! before, and says why.

use std::io;

use mavlink::dialects::ardupilotmega::MavSeverity;
use serde::{Deserialize, Serialize};

use crate::guidance::geo::GeoOrigin;
use crate::guidance::Point;
use crate::params::{ParamDef, ParamStore};
use crate::protocol::{status_text, Outgoing};

use super::persist::StateDir;
use crate::autopilot::{Autopilot, Checkpoint, Mode, Progress};

/// BOOT_RESUME: whether a restart carries on an interrupted run.
///
/// The default is 1 because a sailing companion is often alone on a long passage, out of
/// radio range, when its process crashes or a watchdog kills it: with 0 the boat would stop
/// and drift, disarmed, until someone re-arms it, which far offshore may be never. Carrying on
/// is what the operator had last asked for; a run that was disarmed, in HOLD or MANUAL, or
/// stopped on purpose (Ctrl-C, `--duration`, the end of an `--auto` run) is never resumed.
/// 0 gives ArduPilot's behaviour: disarmed in HOLD after every start.
pub const BOOT_RESUME: ParamDef = ParamDef::int(
    "BOOT_RESUME",
    1.0,
    0.0,
    1.0,
    "After a restart that interrupted an armed AUTO, RTL, LOITER or GUIDED run: 0 come up disarmed in HOLD, 1 carry on (same mode and mission item, armed)",
);

/// The resume parameters.
pub const RESUME_PARAMS: &[ParamDef] = &[BOOT_RESUME];

/// The progress as stored: the checkpoint, and whether the run that wrote it stopped on purpose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Saved {
    /// Where the autopilot was.
    pub checkpoint: Checkpoint,
    /// The run ended on purpose (Ctrl-C, its duration, the end of an unattended mission).
    pub stopped: bool,
}

/// `progress.toml`, field by field (positions in degrees and metres, for a person reading it).
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProgressFile {
    armed: bool,
    /// ArduPilot Rover's custom_mode number.
    mode: Mode,
    current: u16,
    progress: Progress,
    mission_id: u32,
    stopped: bool,
    /// Latitude and longitude, deg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    home_deg: Option<[f64; 2]>,
    /// North and east of home, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    guided_m: Option<[f64; 2]>,
    /// North and east of home, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    loiter_m: Option<[f64; 2]>,
}

const HEADER: &str = "# sailmpc mission progress, rewritten whenever it changes; \
                      mode is ArduPilot Rover's custom_mode\n";

impl Saved {
    /// The file's text.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        let cp = &self.checkpoint;
        let file = ProgressFile {
            armed: cp.armed,
            mode: cp.mode,
            current: cp.current,
            progress: cp.progress,
            mission_id: cp.mission_id,
            stopped: self.stopped,
            home_deg: cp.home.map(|h| [h.lat.to_degrees(), h.lon.to_degrees()]),
            guided_m: cp.guided.map(|p| [p.north, p.east]),
            loiter_m: cp.loiter.map(|p| [p.north, p.east]),
        };
        Ok(format!("{HEADER}{}", toml::to_string(&file)?))
    }

    /// Reads the file's text; anything missing, unknown or out of range is an error.
    pub fn from_toml(text: &str) -> Result<Saved, String> {
        let f: ProgressFile = toml::from_str(text).map_err(|e| e.message().to_string())?;
        let finite = |v: &[f64; 2]| v.iter().all(|x| x.is_finite());
        let point = |v: Option<[f64; 2]>, what: &str| match v {
            Some(v) if !finite(&v) => Err(format!("{what} is not a number")),
            v => Ok(v.map(|[north, east]| Point::new(north, east))),
        };
        let home = match f.home_deg {
            Some([lat, lon]) if lat.abs() <= 90.0 && lon.abs() <= 180.0 => {
                Some(GeoOrigin::from_degrees(lat, lon))
            }
            Some(_) => return Err("home_deg is not a position".into()),
            None => None,
        };
        Ok(Saved {
            checkpoint: Checkpoint {
                armed: f.armed,
                mode: f.mode,
                current: f.current,
                progress: f.progress,
                mission_id: f.mission_id,
                home,
                guided: point(f.guided_m, "guided_m")?,
                loiter: point(f.loiter_m, "loiter_m")?,
            },
            stopped: f.stopped,
        })
    }
}

/// Writes the autopilot's checkpoint to the state directory whenever it changes. Comparing is
/// cheap and done at every tick; writing (with its fsync) only at a change: an arm, a mode, an
/// item reached.
#[derive(Debug, Default)]
pub struct Recorder {
    last: Option<Checkpoint>,
    failing: bool,
    closed: bool,
    writes: u64,
}

impl Recorder {
    /// Writes the checkpoint if it differs from the last one written: Ok(true) when it did. A
    /// failed write is retried at every call until it succeeds, and reported only the first time.
    pub fn note(&mut self, store: &StateDir, ap: &Autopilot) -> io::Result<bool> {
        let checkpoint = ap.checkpoint();
        if self.closed || self.last == Some(checkpoint) {
            return Ok(false);
        }
        let saved = Saved {
            checkpoint,
            stopped: false,
        };
        match store.save_progress(&saved) {
            Ok(()) => {
                self.last = Some(checkpoint);
                self.failing = false;
                self.writes += 1;
                Ok(true)
            }
            Err(_) if self.failing => Ok(false),
            Err(e) => {
                self.failing = true;
                Err(e)
            }
        }
    }

    /// The run ends on purpose: marks the progress so that the next start does not carry it
    /// on, and writes nothing after it (the GCS task may still handle a message or two).
    pub fn stop(&mut self, store: &StateDir, ap: &Autopilot) -> io::Result<()> {
        self.closed = true;
        store.save_progress(&Saved {
            checkpoint: ap.checkpoint(),
            stopped: true,
        })
    }

    /// Files written so far.
    pub fn writes(&self) -> u64 {
        self.writes
    }
}

/// What start-up made of the stored progress.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Nothing to carry on: none stored, or the run was disarmed, in HOLD or MANUAL, or
    /// stopped on purpose. Disarmed in HOLD, as always.
    Fresh,
    /// Carried on; the announcement.
    Resumed(String),
    /// An interrupted run that is not carried on, and why; disarmed in HOLD.
    Declined(String),
}

/// Carries `ap` (its mission installed) on from `saved` when the run that wrote it was
/// interrupted while armed in a mode that commands, and `enabled` (BOOT_RESUME) allows it.
pub fn resume(ap: &mut Autopilot, saved: Option<&Saved>, enabled: bool) -> Outcome {
    let Some(saved) = saved else {
        return Outcome::Fresh;
    };
    let cp = &saved.checkpoint;
    let commands = matches!(
        cp.mode,
        Mode::Auto | Mode::Rtl | Mode::Loiter | Mode::Guided
    );
    if saved.stopped || !cp.armed || !commands {
        return Outcome::Fresh;
    }
    let what = if cp.mode == Mode::Auto {
        format!("AUTO at item {}", cp.current)
    } else {
        cp.mode.name().to_string()
    };
    if !enabled {
        return Outcome::Declined(format!("Not resuming {what}: BOOT_RESUME is 0"));
    }
    match ap.restore(cp) {
        Ok(()) => Outcome::Resumed(format!("Resumed {what} after restart")),
        Err(why) => Outcome::Declined(format!("Not resuming {what}: {why}")),
    }
}

/// Start-up: reads the stored progress (when `allowed`: not in `sim`, whose emulator starts
/// afresh with it), carries on if it should, and says what happened on stderr; returns the
/// STATUSTEXTs for the ground stations. A file that does not parse is moved aside and ignored.
pub fn at_boot(
    store: Option<&StateDir>,
    allowed: bool,
    params: &ParamStore,
    ap: &mut Autopilot,
) -> Vec<Outgoing> {
    let mut texts = Vec::new();
    let saved = match store {
        Some(s) if allowed => s.load_progress().unwrap_or_else(|problem| {
            eprintln!("sailmpc: warning: {problem}");
            texts.push(status_text(
                MavSeverity::MAV_SEVERITY_WARNING,
                "Stored progress unreadable; not resuming",
            ));
            None
        }),
        _ => None,
    };
    match resume(ap, saved.as_ref(), params.read(&BOOT_RESUME) >= 1.0) {
        Outcome::Fresh => {}
        Outcome::Resumed(text) => {
            eprintln!("sailmpc: {text}");
            texts.push(status_text(MavSeverity::MAV_SEVERITY_NOTICE, &text));
        }
        Outcome::Declined(text) => {
            eprintln!("sailmpc: {text}; starting disarmed in HOLD");
            texts.push(status_text(MavSeverity::MAV_SEVERITY_WARNING, &text));
        }
    }
    texts
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::autopilot::Event;
    use crate::guidance::geo::to_deg_e7;
    use crate::model::{rk4_step, Boat, Input, State, TrueWind};
    use crate::protocol::mission::Mission;
    use mavlink::dialects::ardupilotmega::MavMessage;

    fn four_point() -> Mission {
        Mission::from_wpl(include_str!("../../scenarios/four_point.waypoints"))
            .expect("the mission")
    }

    fn state_dir(name: &str) -> StateDir {
        let d = std::env::temp_dir().join(format!("sailmpc-resume-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        StateDir::open(&d).expect("state dir")
    }

    fn autopilot(mission: &Mission) -> Autopilot {
        let mut ap = Autopilot::new(Boat::fujin(), crate::default_params());
        ap.set_mission(mission.clone());
        ap
    }

    /// An autopilot armed in AUTO at item `seq` of the four-point mission.
    fn in_auto_at(seq: u16) -> Autopilot {
        let mut ap = autopilot(&four_point());
        ap.arm(true, false).expect("home from the mission");
        ap.set_mode(Mode::Auto).expect("a mission");
        ap.set_current(seq).expect("in the mission");
        ap
    }

    fn saved(ap: &Autopilot) -> Saved {
        Saved {
            checkpoint: ap.checkpoint(),
            stopped: false,
        }
    }

    /// Sails the model under `ap` from `s`, recording the progress every period as the control
    /// loop does, until item `last` is reached: the boat then, the items reached, the periods.
    fn sail(
        ap: &mut Autopilot,
        rec: &mut Recorder,
        dir: &StateDir,
        mut s: State,
        last: u16,
    ) -> (State, Vec<u16>, usize) {
        let (boat, wind) = (Boat::fujin(), TrueWind::from_degrees(3.0, 270.0));
        let home = ap.home().expect("home from the mission");
        let (mut input, mut reached) = (Input::default(), Vec::new());
        for k in 0..1200 {
            let (lat, lon) = home.to_global(s.north, s.east);
            let d = ap.step(k as f64 * 0.5, &s, lat, lon, &wind);
            rec.note(dir, ap).expect("progress written");
            reached.extend(d.events.iter().filter_map(|e| match e {
                Event::ItemReached(n) => Some(*n),
                _ => None,
            }));
            if reached.contains(&last) {
                return (s, reached, k + 1);
            }
            input = d.input.unwrap_or(input);
            for _ in 0..25 {
                s = rk4_step(&boat, &s, &input, &wind, 0.02);
            }
        }
        panic!("item {last} not reached; reached {reached:?}");
    }

    fn texts(out: &[Outgoing]) -> Vec<String> {
        out.iter()
            .filter_map(|o| match &o.msg {
                MavMessage::STATUSTEXT(t) => t.text.to_str().ok().map(str::to_string),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn an_interrupted_auto_run_carries_on_at_its_item_after_a_restart() {
        let dir = state_dir("auto");
        let mission = four_point();
        let mut ap = autopilot(&mission);
        let mut rec = Recorder::default();
        rec.note(&dir, &ap).expect("written");
        ap.arm(true, false).expect("home from the mission");
        ap.set_mode(Mode::Auto).expect("a mission");
        let start = State {
            heading: 315f64.to_radians(),
            surge: 2.0,
            ..Default::default()
        };
        let (boat, reached, periods) = sail(&mut ap, &mut rec, &dir, start, 2);
        assert_eq!((reached, ap.current_item()), (vec![1, 2], 3));
        // Written at the changes (start, arm, AUTO, under way, two items), not every period.
        assert!(
            periods > 300 && rec.writes() <= 8,
            "{} writes",
            rec.writes()
        );

        // The process dies here; a new one starts with the same mission and state directory.
        let mut again = autopilot(&mission);
        let out = at_boot(Some(&dir), true, &crate::default_params(), &mut again);
        assert_eq!(texts(&out), vec!["Resumed AUTO at item 3 after restart"]);
        assert_eq!(again.checkpoint(), ap.checkpoint());
        assert!(again.armed() && again.mode() == Mode::Auto && again.current_item() == 3);
        let (_, reached, _) = sail(&mut again, &mut Recorder::default(), &dir, boat, 4);
        assert_eq!(reached, vec![3, 4]);
        assert_eq!(again.progress(), Progress::Complete);
    }

    #[test]
    fn boot_resume_0_a_deliberate_stop_or_a_disarmed_boat_comes_up_disarmed_in_hold() {
        let ap = in_auto_at(3);
        let mut fresh = autopilot(&four_point());
        assert_eq!(
            resume(&mut fresh, Some(&saved(&ap)), false),
            Outcome::Declined("Not resuming AUTO at item 3: BOOT_RESUME is 0".into())
        );
        let stopped = Saved {
            stopped: true,
            ..saved(&ap)
        };
        assert_eq!(resume(&mut fresh, Some(&stopped), true), Outcome::Fresh);
        let mut disarmed = in_auto_at(3);
        disarmed.arm(false, false).expect("disarm");
        assert_eq!(
            resume(&mut fresh, Some(&saved(&disarmed)), true),
            Outcome::Fresh
        );
        let mut hold = in_auto_at(3);
        hold.set_mode(Mode::Hold).expect("hold");
        assert_eq!(
            resume(&mut fresh, Some(&saved(&hold)), true),
            Outcome::Fresh
        );
        assert_eq!(resume(&mut fresh, None, true), Outcome::Fresh);
        assert!(!fresh.armed() && fresh.mode() == Mode::Hold && fresh.current_item() == 1);
    }

    #[test]
    fn a_changed_or_cleared_mission_or_an_item_beyond_it_is_not_resumed() {
        let ap = in_auto_at(3);
        let mut moved = four_point();
        moved.items[2].x += 1000;
        let cases = [
            (moved, saved(&ap), "the mission changed"),
            (Mission::default(), saved(&ap), "no mission"),
        ];
        let mut beyond = saved(&ap);
        beyond.checkpoint.current = 9;
        for (mission, saved, why) in
            cases
                .into_iter()
                .chain([(four_point(), beyond, "mission has 4 items")])
        {
            let mut fresh = autopilot(&mission);
            let what = saved.checkpoint.current;
            assert_eq!(
                resume(&mut fresh, Some(&saved), true),
                Outcome::Declined(format!("Not resuming AUTO at item {what}: {why}"))
            );
            assert!(!fresh.armed() && fresh.mode() == Mode::Hold && fresh.current_item() == 1);
        }
    }

    #[test]
    fn rtl_loiter_and_guided_carry_on_with_their_targets() {
        let mission = four_point();
        let mut ap = in_auto_at(2);
        let home = ap.home().expect("home");
        let (lat, lon) = home.to_global(-80.0, 80.0);
        ap.set_guided_target(to_deg_e7(lat), to_deg_e7(lon))
            .expect("home known");
        let mut fresh = autopilot(&mission);
        assert_eq!(
            resume(&mut fresh, Some(&saved(&ap)), true),
            Outcome::Resumed("Resumed GUIDED after restart".into())
        );
        assert_eq!(fresh.checkpoint(), ap.checkpoint());

        // LOITER: the point it stays near is where it was, not where the restart finds it.
        let mut ap = in_auto_at(2);
        ap.set_mode(Mode::Loiter).expect("loiter");
        let (lat, lon) = home.to_global(50.0, 20.0);
        ap.step(0.0, &State::default(), lat, lon, &TrueWind::default());
        let point = ap.checkpoint().loiter.expect("a loiter point");
        assert!((point.north - 50.0).abs() < 1e-6 && (point.east - 20.0).abs() < 1e-6);
        let mut fresh = autopilot(&mission);
        assert!(matches!(
            resume(&mut fresh, Some(&saved(&ap)), true),
            Outcome::Resumed(_)
        ));
        assert_eq!(fresh.checkpoint().loiter, Some(point));

        // RTL does not depend on the mission: with another one it still heads home.
        let mut ap = in_auto_at(3);
        ap.set_mode(Mode::Rtl).expect("home known");
        let mut other = four_point();
        other.items[3].y += 500;
        let mut fresh = autopilot(&other);
        assert_eq!(
            resume(&mut fresh, Some(&saved(&ap)), true),
            Outcome::Resumed("Resumed RTL after restart".into())
        );
        assert!(fresh.armed() && fresh.mode() == Mode::Rtl && fresh.current_item() == 1);
    }

    #[test]
    fn the_file_reads_back_what_was_written() {
        let mut ap = in_auto_at(4);
        let home = ap.home().expect("home");
        let (lat, lon) = home.to_global(-12.5, 33.25);
        ap.set_guided_target(to_deg_e7(lat), to_deg_e7(lon))
            .expect("guided");
        ap.set_mode(Mode::Rtl).expect("rtl");
        let written = Saved {
            stopped: true,
            ..saved(&ap)
        };
        let text = written.to_toml().expect("serialisable");
        let read = Saved::from_toml(&text).expect("reads back");
        let (w, r) = (written.checkpoint, read.checkpoint);
        let (wh, rh) = (w.home.expect("home"), r.home.expect("home"));
        assert!((wh.lat - rh.lat).abs() < 1e-15 && (wh.lon - rh.lon).abs() < 1e-15);
        assert_eq!(
            Checkpoint { home: None, ..r },
            Checkpoint { home: None, ..w },
            "{text}"
        );
        assert!(read.stopped);
    }

    #[test]
    fn a_corrupt_progress_file_is_reported_moved_aside_and_ignored() {
        let dir = state_dir("corrupt");
        let path = dir.path().join("progress.toml");
        let good = saved(&in_auto_at(3)).to_toml().expect("text");
        for (bad, problem) in [
            ("armed = tru".to_string(), "progress.toml"),
            (good.replace("mode = 10", "mode = 99"), "mode 99"),
            (good.replace("current = 3", "current = -3"), "progress.toml"),
            (format!("{good}extra = 1\n"), "extra"),
        ] {
            std::fs::write(&path, bad).expect("write");
            let err = dir.load_progress().expect_err("corrupt");
            assert!(
                err.contains(problem) && err.contains("not resuming"),
                "{err}"
            );
            assert!(!path.exists(), "moved aside");
        }
        assert!(dir.path().join("progress.toml.corrupt-4").exists());
        std::fs::write(&path, "garbage").expect("write");
        let mut fresh = autopilot(&four_point());
        let out = at_boot(Some(&dir), true, &crate::default_params(), &mut fresh);
        assert_eq!(
            texts(&out),
            vec!["Stored progress unreadable; not resuming"]
        );
        assert!(!fresh.armed() && fresh.mode() == Mode::Hold);
    }
}
