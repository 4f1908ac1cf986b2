//! The proof of `identify` on the hidden boats of `tests/data/boats/` (README "System
//! identification"): for each boat, the identification manoeuvre is sailed on the emulator
//! with sensor noise, `identify`'s fit recovers the scale factors from Fujin, and the
//! collaborative MPC sails the paper's four-point mission and side-wind test three times, the
//! emulator always on the true boat: with the true boat as its model, with the identified one,
//! and with Fujin. The four-point figures are means over `identify::four_point_starts` (the
//! scenario's start and eight starts 0.25 m from it). Prints the README's tables.
//!
//! `cargo run --release --example identify_proof` (about a minute on two cores).

use std::path::Path;

use sailmpc::control::ControllerKind;
use sailmpc::identify::{
    add_noise, from_series, identify, manoeuvre_wind, sail_manoeuvre, score, BaseBoat, FitConfig,
    ManoeuvreConfig, MissionScore, SensorNoise,
};
use sailmpc::model::Boat;
use sailmpc::scenario::Scenario;

fn main() -> anyhow::Result<()> {
    let base = BaseBoat::fujin();
    let truth: toml::Table =
        toml::from_str(&std::fs::read_to_string("tests/data/boats/truth.toml")?)?;
    // The paper's mission, with time enough for the slowest hidden boat (600 s is the file's).
    let four = Scenario {
        duration_s: 1200.0,
        ..Scenario::load(Path::new("scenarios/four_point.toml"))?
    };
    let side = Scenario::load(Path::new("scenarios/sidewind.toml"))?;
    // The same mission with the program's sailing guidance (SAIL_TACKING at its default, 1)
    // instead of the paper's plain LOS: a boat that cannot carry its way through a tack at II
    // tacks on a layline instead.
    let mut four_tacking = four.clone();
    four_tacking
        .params
        .retain(|p| !p.starts_with("SAIL_TACKING"));
    let mut tacking = String::from(
        "| boat | MPC model | four-point with SAIL_TACKING=1: reached | time (s) | mean roll (deg) |\n|---|---|---|---|---|\n",
    );
    // Both tests again at the program's defaults (the scenarios' paper [params] removed: the
    // sailing guidance, the soft heel bound MPC_HEEL_MAX, the rate weights), the MPC a user
    // runs. Here the model's yaw balance shows: a wrong one holds the heading off by a steady
    // error the feedback does not remove.
    let four_defaults = Scenario {
        params: Vec::new(),
        ..four.clone()
    };
    let side_defaults = Scenario {
        params: Vec::new(),
        ..side.clone()
    };
    let mut defaults = String::from(
        "| boat | MPC model | four-point at defaults: reached | time (s) | mean roll (deg) | mean deviation (m) | deviation over the starts (m) | side wind at defaults: steady roll 3 / 5 / 8 m/s (deg) | steady yaw error (deg) | lateral (m) |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let params = sailmpc::default_params();
    let kind = ControllerKind::Collaborative;
    let mut recovery = String::from(
        "| boat | coefficient | truth | identified | error | 95 % interval |\n|---|---|---|---|---|---|\n",
    );
    let mut missions = String::from(
        "| boat | MPC model | four-point reached | time (s) | mean roll (deg) | mean deviation (m) | side-wind steady roll (deg) | yaw error (deg) | lateral (m) | fallbacks |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for k in 1..=3 {
        let name = format!("hidden_{k}");
        let boat = Boat::from_file(Path::new(&format!("tests/data/boats/{name}.toml")))?;
        let cfg = ManoeuvreConfig::default();
        let mut series =
            sail_manoeuvre(&boat, &base.boat, &cfg, &manoeuvre_wind(&cfg), &mut |_| {});
        add_noise(&mut series, &SensorNoise::default(), k);
        let log = from_series(&series);
        let ident = identify(
            &base,
            &log,
            &Default::default(),
            &FitConfig::default(),
            &|_| {},
        )?;
        let (fitted, unc) = (&ident.fit, &ident.uncertainty);
        let t = truth
            .get(&name)
            .and_then(|v| v.as_table())
            .ok_or_else(|| anyhow::anyhow!("truth.toml has no [{name}]"))?;
        for e in &unc.estimates {
            let want = t
                .get(e.coefficient.slug())
                .and_then(|v| v.as_float())
                .unwrap_or(f64::NAN);
            recovery.push_str(&format!(
                "| {name} | {} | {want:.3} | {:.3} | {:+.1} % | {:.3} - {:.3} |\n",
                e.coefficient.slug(),
                e.value,
                100.0 * (e.value / want - 1.0),
                e.interval.0,
                e.interval.1
            ));
        }
        let identified = base.scaled(&fitted.scales)?;
        let models = [
            ("true boat", &boat),
            ("identified", &identified),
            ("Fujin", &base.boat),
        ];
        let scores: Vec<(MissionScore, MissionScore, MissionScore)> = std::thread::scope(|s| {
            let handles: Vec<_> = models
                .iter()
                .map(|(_, m)| {
                    let (four, side, params, boat) = (&four, &side, &params, &boat);
                    let four_tacking = &four_tacking;
                    let (four_defaults, side_defaults) = (&four_defaults, &side_defaults);
                    s.spawn(move || {
                        let on = |sc: &Scenario| Scenario {
                            boat: boat.clone(),
                            ..sc.clone()
                        };
                        (
                            score(&on(four), &on(side), m, kind, params),
                            score(&on(four_tacking), &on(side), m, kind, params),
                            score(&on(four_defaults), &on(side_defaults), m, kind, params),
                        )
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("a mission run panicked"))
                .collect()
        });
        for ((label, _), (sc, tk, df)) in models.iter().zip(&scores) {
            defaults.push_str(&format!(
                "| {name} | {label} | {}/4 | {:.1} | {:.2} | {:.2} | {:.2} - {:.2} | {} | {} | {:.1} |\n",
                df.four_point_reached,
                df.four_point_time_s,
                df.four_point_roll,
                df.four_point_deviation_m,
                df.four_point_deviation_range_m.0,
                df.four_point_deviation_range_m.1,
                df.sidewind_phase_roll
                    .iter()
                    .map(|r| format!("{r:.2}"))
                    .collect::<Vec<_>>()
                    .join(" / "),
                df.sidewind_phase_yaw_error
                    .iter()
                    .map(|r| format!("{r:.2}"))
                    .collect::<Vec<_>>()
                    .join(" / "),
                df.sidewind_lateral_m,
            ));
            tacking.push_str(&format!(
                "| {name} | {label} | {}/4 | {:.1} | {:.2} |\n",
                tk.four_point_reached, tk.four_point_time_s, tk.four_point_roll
            ));
            missions.push_str(&format!(
                "| {name} | {label} | {}/4 | {:.1} | {:.2} | {:.2} | {:.2} | {:.2} | {:.1} | {} |\n",
                sc.four_point_reached,
                sc.four_point_time_s,
                sc.four_point_roll,
                sc.four_point_deviation_m,
                sc.sidewind_roll,
                sc.sidewind_yaw_error,
                sc.sidewind_lateral_m,
                sc.fallbacks
            ));
        }
    }
    println!("{recovery}\n{missions}\n{tacking}\n{defaults}");
    Ok(())
}
