//! Experiments on ArduPilot's real firmware (`sailmpc experiment ardupilot-tune` and
//! `sailmpc experiment ardupilot`): ArduPilot's own sailing tuned for the boat by a recorded
//! search, and the side by side of ArduPilot (tuned) against the companion's controllers on
//! the same physics, scenarios and firmware, with every figure from [`firmware::run`].
//!
//! The search is a coordinate descent over a committed space (`ardupilot/tuning.toml`): from
//! the base settings, each parameter in turn takes each of its values with the others held at
//! the best so far; a value is kept when it lowers the score, the sum over the tuning scenarios
//! of the time to the last mark (a mission not completed counts twice its time limit). Every
//! setting tried is in the table with its figures, so the search can be read and rerun.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::control::ControllerKind;
use crate::firmware::report;
use crate::firmware::run::{run, FirmwareSummary, RunConfig};
use crate::params::ParamStore;
use crate::scenario::Scenario;

/// Who sails a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sailor {
    /// ArduPilot's own sailing, with no companion.
    ArduPilot,
    /// The companion with this controller, behind ArduPilot.
    Companion(ControllerKind),
}

impl Sailor {
    /// A label for tables and legends.
    pub fn label(&self) -> String {
        match self {
            Sailor::ArduPilot => "ArduPilot alone (tuned)".into(),
            Sailor::Companion(k) => format!("companion, {}", k.label()),
        }
    }

    /// A short name for files.
    pub fn slug(&self) -> String {
        match self {
            Sailor::ArduPilot => "ardupilot".into(),
            Sailor::Companion(k) => format!("companion_{}", k.slug()),
        }
    }
}

/// What every run of an experiment shares.
#[derive(Debug, Clone)]
pub struct Bench {
    /// The firmware binary.
    pub binary: PathBuf,
    /// The program's parameters (the companion's; CTRL_TYPE is set per sailor).
    pub params: ParamStore,
    /// The physics' parameters.
    pub physics_params: ParamStore,
    /// ArduPilot parameter files after ardupilot/fujin.parm, as (name, text).
    pub fc_defaults: Vec<(String, String)>,
    /// Where each run's folder goes.
    pub out: PathBuf,
}

impl Bench {
    /// One run of `scenario` sailed by `sailor`, with `extra` ArduPilot settings, in `dir`.
    pub async fn sail(
        &self,
        scenario: &Scenario,
        sailor: Sailor,
        extra: &[(String, f64)],
        dir: &Path,
    ) -> anyhow::Result<FirmwareSummary> {
        let mut params = self.params.clone();
        let companion = match sailor {
            Sailor::ArduPilot => None,
            Sailor::Companion(k) => {
                params
                    .set(crate::control::CTRL_TYPE.name, f32::from(k.code()))
                    .map_err(|e| anyhow::anyhow!("CTRL_TYPE for {}: {e}", k.label()))?;
                Some(scenario.boat.clone())
            }
        };
        let mut fc_defaults = self.fc_defaults.clone();
        if !extra.is_empty() {
            fc_defaults.push(("candidate.parm".into(), parm_text(extra)));
        }
        run(RunConfig {
            binary: self.binary.clone(),
            scenario: scenario.clone(),
            physics_params: self.physics_params.clone(),
            noise_seed: 0,
            params,
            companion,
            fc_defaults,
            out: dir.to_path_buf(),
            duration_s: scenario.duration_s,
            speedup: 1000.0,
            quiet: true,
        })
        .await
    }
}

/// ArduPilot settings as a `.parm` file.
pub fn parm_text(settings: &[(String, f64)]) -> String {
    settings.iter().map(|(n, v)| format!("{n} {v}\n")).collect()
}

/// The search space file (`ardupilot/tuning.toml`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuningSpace {
    /// The scenarios the score sums over (paths relative to the file's folder's parent, the
    /// project root, or built in).
    pub scenarios: Vec<PathBuf>,
    /// Passes over the parameters.
    #[serde(default = "one")]
    pub passes: usize,
    /// The settings to start from (over ardupilot/fujin.parm).
    #[serde(default)]
    pub base: BTreeMap<String, f64>,
    /// Each parameter and the values it tries, in search order.
    pub search: Vec<Dimension>,
}

fn one() -> usize {
    1
}

/// One parameter of the search.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dimension {
    /// ArduPilot's parameter name.
    pub name: String,
    /// The values tried.
    pub values: Vec<f64>,
}

impl TuningSpace {
    /// Reads a space file, naming the file in errors.
    pub fn load(path: &Path) -> anyhow::Result<TuningSpace> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
        let space: TuningSpace =
            toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        anyhow::ensure!(
            !space.scenarios.is_empty() && !space.search.is_empty(),
            "{}: needs scenarios and at least one search dimension",
            path.display()
        );
        for d in &space.search {
            anyhow::ensure!(
                !d.values.is_empty() && d.values.iter().all(|v| v.is_finite()),
                "{}: {} needs finite values",
                path.display(),
                d.name
            );
        }
        Ok(space)
    }
}

/// One setting tried, with its runs' figures.
#[derive(Debug, Clone)]
pub struct Trial {
    /// The full setting (base and changes).
    pub settings: Vec<(String, f64)>,
    /// What changed from the best before it ("base" for the first).
    pub change: String,
    /// Per scenario: (name, time to the last mark or None, summed mean cross-track, max heel).
    pub runs: Vec<(String, Option<f64>, f64, f64)>,
    /// The score (lower is better).
    pub score: f64,
    /// Whether it became the best when tried.
    pub kept: bool,
}

/// The score of a setting's runs: time to the last mark, twice the time limit when a mission
/// did not complete.
fn score(runs: &[(Option<f64>, f64)]) -> f64 {
    runs.iter()
        .map(|&(arrival, limit)| arrival.unwrap_or(2.0 * limit))
        .sum()
}

/// The coordinate descent over `space` (see the module documentation); `progress` gets each
/// trial as it ends.
pub async fn tune(
    bench: &Bench,
    space: &TuningSpace,
    scenarios: &[Scenario],
    progress: &mut dyn FnMut(&Trial),
) -> anyhow::Result<Vec<Trial>> {
    let mut best: BTreeMap<String, f64> = space.base.clone();
    let mut trials: Vec<Trial> = Vec::new();
    let mut best_score = f64::INFINITY;
    let evaluate = |settings: &BTreeMap<String, f64>, n: usize| {
        let settings: Vec<(String, f64)> = settings.iter().map(|(k, v)| (k.clone(), *v)).collect();
        async move {
            let mut runs = Vec::new();
            let mut scored = Vec::new();
            for s in scenarios {
                let dir = bench.out.join(format!("trial{n:03}_{}", s.name));
                let r = bench.sail(s, Sailor::ArduPilot, &settings, &dir).await?;
                let arrival = if r.completed {
                    r.metrics.arrival()
                } else {
                    None
                };
                runs.push((
                    s.name.clone(),
                    arrival,
                    r.metrics.summed_xtrack(),
                    r.metrics.max_heel_deg,
                ));
                scored.push((arrival, s.duration_s));
            }
            anyhow::Ok((settings, runs, score(&scored)))
        }
    };
    let (settings, runs, s) = evaluate(&best, 0).await?;
    best_score = best_score.min(s);
    trials.push(Trial {
        settings,
        change: "base".into(),
        runs,
        score: s,
        kept: true,
    });
    progress(&trials[0]);
    for _ in 0..space.passes {
        for d in &space.search {
            for &v in &d.values {
                if best.get(&d.name) == Some(&v) {
                    continue;
                }
                let mut candidate = best.clone();
                candidate.insert(d.name.clone(), v);
                if trials.iter().any(|t| {
                    t.settings
                        == candidate
                            .iter()
                            .map(|(k, v)| (k.clone(), *v))
                            .collect::<Vec<_>>()
                }) {
                    continue;
                }
                let n = trials.len();
                let (settings, runs, s) = evaluate(&candidate, n).await?;
                let kept = s < best_score;
                if kept {
                    best_score = s;
                    best = candidate;
                }
                trials.push(Trial {
                    settings,
                    change: format!("{} {v}", d.name),
                    runs,
                    score: s,
                    kept,
                });
                progress(&trials[n]);
            }
        }
    }
    Ok(trials)
}

/// The best trial (the last one kept).
pub fn best(trials: &[Trial]) -> Option<&Trial> {
    trials.iter().rev().find(|t| t.kept)
}

/// The search as Markdown: every trial with its figures, the best marked.
pub fn tuning_markdown(trials: &[Trial], command: &str) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# ArduPilot's sailing tuned for the boat: the search\n\nRerun with `{command}`. A coordinate descent (src/experiment/firmware.rs): each row changes one parameter from the best setting before it; the score is the sum of the times to the last mark (twice the time limit for a mission not completed). {} settings tried.\n",
        trials.len()
    );
    let names: Vec<&str> = trials
        .first()
        .map(|t| t.runs.iter().map(|r| r.0.as_str()).collect())
        .unwrap_or_default();
    let _ = write!(md, "| # | change | kept |");
    for n in &names {
        let _ = write!(
            md,
            " {n}: arrival (s) / summed xtrack (m) / max heel (deg) |"
        );
    }
    let _ = writeln!(md, " score |");
    let _ = writeln!(md, "|---|---|---|{}---|", "---|".repeat(names.len()));
    for (i, t) in trials.iter().enumerate() {
        let _ = write!(
            md,
            "| {i} | {} | {} |",
            t.change,
            if t.kept { "yes" } else { "" }
        );
        for (_, arrival, xt, heel) in &t.runs {
            let a = arrival.map_or("not complete".into(), |a| format!("{a:.1}"));
            let _ = write!(md, " {a} / {xt:.2} / {heel:.1} |");
        }
        let _ = writeln!(md, " {:.1} |", t.score);
    }
    if let Some(b) = best(trials) {
        let _ = writeln!(md, "\nThe best setting (score {:.1}):\n\n```", b.score);
        md.push_str(&parm_text(&b.settings));
        let _ = writeln!(md, "```");
    }
    md
}

/// One cell of the side by side.
#[derive(Debug, Clone)]
pub struct Cell {
    /// The scenario's name.
    pub scenario: String,
    /// Who sailed.
    pub sailor: Sailor,
    /// What happened.
    pub summary: FirmwareSummary,
}

/// Every sailor on every scenario, one run each, in order; `progress` gets each as it ends.
pub async fn side_by_side(
    bench: &Bench,
    scenarios: &[Scenario],
    sailors: &[Sailor],
    progress: &mut dyn FnMut(&Cell),
) -> anyhow::Result<Vec<Cell>> {
    let mut cells = Vec::new();
    for s in scenarios {
        for &sailor in sailors {
            let dir = bench.out.join(format!("{}_{}", s.name, sailor.slug()));
            let summary = bench.sail(s, sailor, &[], &dir).await?;
            let cell = Cell {
                scenario: s.name.clone(),
                sailor,
                summary,
            };
            progress(&cell);
            cells.push(cell);
        }
    }
    Ok(cells)
}

/// The side by side's CSV: one row per cell.
pub fn cells_csv(cells: &[Cell]) -> String {
    let mut out = String::from(
        "scenario,sailor,completed,arrival_s,summed_mean_xtrack_m,mean_heel_deg,max_heel_deg,tacks,gybes,companion_share,wall_s\n",
    );
    for c in cells {
        let m = &c.summary.metrics;
        let _ = writeln!(
            out,
            "{},{},{},{},{:.3},{:.3},{:.3},{},{},{},{:.2}",
            c.scenario,
            c.sailor.slug(),
            c.summary.completed,
            m.arrival().map_or(String::new(), |a| format!("{a:.2}")),
            m.summed_xtrack(),
            m.mean_heel_deg,
            m.max_heel_deg,
            m.tacks,
            m.gybes,
            c.summary
                .companion_share()
                .map_or(String::new(), |f| format!("{f:.3}")),
            c.summary.wall_s,
        );
    }
    out
}

/// The goal of the comparison for one companion cell against ArduPilot's on the same
/// scenario: arrives no later, with at most 0.8 times ArduPilot's maximum heel.
pub fn meets_goal(companion: &FirmwareSummary, ardupilot: &FirmwareSummary) -> Option<bool> {
    let ours = companion.metrics.arrival()?;
    let theirs = ardupilot.metrics.arrival();
    let heel_ok = companion.metrics.max_heel_deg <= 0.8 * ardupilot.metrics.max_heel_deg;
    Some(theirs.is_none_or(|t| ours <= t) && heel_ok)
}

/// The side by side as Markdown, a table per scenario, the goal checked per companion row.
pub fn side_by_side_markdown(cells: &[Cell], command: &str) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# The companion against ArduPilot's own sailing, on ArduPilot's firmware and the same physics\n\nRerun with `{command}`. One run per cell (sensor noise off); arrival is the time to the last mark from the mission's start; cross-track is each leg's mean |cross-track| summed over the legs; the goal (the paper's claim) is to arrive no later than ArduPilot with at most 0.8 times its maximum heel.\n"
    );
    let mut names: Vec<&str> = Vec::new();
    for c in cells {
        if !names.contains(&c.scenario.as_str()) {
            names.push(&c.scenario);
        }
    }
    for name in names {
        let rows: Vec<&Cell> = cells.iter().filter(|c| c.scenario == name).collect();
        let ap = rows
            .iter()
            .find(|c| c.sailor == Sailor::ArduPilot)
            .map(|c| &c.summary);
        let _ = writeln!(
            md,
            "## {name}\n\n| who sails | arrival (s) | summed mean cross-track (m) | mean / max heel (deg) | tacks | companion's share | goal |\n|---|---|---|---|---|---|---|"
        );
        for c in rows {
            let m = &c.summary.metrics;
            let goal = match (c.sailor, ap) {
                (Sailor::Companion(_), Some(ap)) => match meets_goal(&c.summary, ap) {
                    Some(true) => "met".into(),
                    Some(false) => {
                        let dt = match (m.arrival(), ap.metrics.arrival()) {
                            (Some(a), Some(b)) => format!("{:+.1} s", a - b),
                            _ => "-".into(),
                        };
                        format!(
                            "not met: {dt}, heel {:.2}x",
                            m.max_heel_deg / ap.metrics.max_heel_deg.max(1e-9)
                        )
                    }
                    None => "not met: did not finish".into(),
                },
                _ => String::new(),
            };
            let _ = writeln!(
                md,
                "| {} | {} | {:.2} | {:.2} / {:.2} | {} | {} | {goal} |",
                c.sailor.label(),
                m.arrival()
                    .map_or("not complete".into(), |a| format!("{a:.1}")),
                m.summed_xtrack(),
                m.mean_heel_deg,
                m.max_heel_deg,
                m.tacks,
                c.summary
                    .companion_share()
                    .map_or("-".into(), |f| format!("{:.0} %", f * 100.0)),
            );
        }
        let _ = writeln!(
            md,
            "\n![{name}: track]({name}_track.svg)\n![{name}: heel]({name}_heel.svg)\n"
        );
    }
    md
}

/// The figures of each scenario: its sailors' tracks and heel overlaid.
pub fn side_by_side_figures(cells: &[Cell], scenarios: &[Scenario]) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for s in scenarios {
        let labels: Vec<String> = cells
            .iter()
            .filter(|c| c.scenario == s.name)
            .map(|c| c.sailor.label())
            .collect();
        let runs: Vec<(&str, &FirmwareSummary)> = cells
            .iter()
            .filter(|c| c.scenario == s.name)
            .zip(&labels)
            .map(|(c, l)| (l.as_str(), &c.summary))
            .collect();
        if runs.is_empty() {
            continue;
        }
        let title = format!("{} on ArduPilot's firmware", s.name);
        out.push((
            format!("{}_track.svg", s.name),
            report::track_svg(&runs, &title, s.course.acceptance_radius_m),
        ));
        out.push((
            format!("{}_heel.svg", s.name),
            report::heel_svg(&runs, &title),
        ));
    }
    out
}
