//! One cell as a scenario: a single 300 m leg north from the origin, the boat starting on it
//! at walking pace, a constant wind from the cell's direction (with seeded gusts when the cell
//! has them) and a time limit long enough for a beat. The same cell gives the same scenario,
//! gusts included, for every controller and every run.

use crate::model::{Boat, PolarCurve};
use crate::scenario::wind::GustSpec;
use crate::scenario::{Course, InitialState, Scenario, Waypoint, WindSpec};

use super::matrix::{format_deg, Cell};

/// Length of the leg, m (north from the origin, so wind directions are relative to it).
pub const LEG_LENGTH_M: f64 = 300.0;
/// Acceptance radius of the leg's waypoint, m.
pub const ACCEPTANCE_RADIUS_M: f64 = 10.0;
/// Surge at the start, m/s: rest-ish, enough for the rudder to bite from the first period.
pub const START_SURGE_M_S: f64 = 1.5;
/// Gusts: standard deviation of the speed, as a fraction of the mean (a gust factor of about
/// 1.3 at two standard deviations, typical of open water).
pub const GUST_SPEED_FRACTION: f64 = 0.15;
/// Gusts: standard deviation of the direction, deg.
pub const GUST_DIRECTION_STD_DEG: f64 = 10.0;
/// Gusts: typical duration, s.
pub const GUST_TIME_SCALE_S: f64 = 8.0;
/// The time limit is this many times the time the model's best-VMG beat takes up the leg...
pub const LIMIT_BEAT_FACTOR: f64 = 3.0;
/// ...but never less than this, s (room for a slow start and a few tacks in any wind)...
pub const LIMIT_MIN_S: f64 = 600.0;
/// ...nor more than this, s (also the limit when the model finds no beat at all).
pub const LIMIT_MAX_S: f64 = 3600.0;

/// The time limit of every cell at the speed of `curve`: three times the time the model's
/// best velocity made good to windward needs for the leg, within 600-3600 s. A dead beat is
/// the slowest way up the leg, so a boat that can tack has room to finish any cell.
pub fn time_limit_s(curve: &PolarCurve) -> f64 {
    match curve.best_vmg(true) {
        Some(p) if p.vmg > 0.0 => {
            (LIMIT_BEAT_FACTOR * LEG_LENGTH_M / p.vmg).clamp(LIMIT_MIN_S, LIMIT_MAX_S)
        }
        _ => LIMIT_MAX_S,
    }
}

/// The gust seed of a cell: a function of its direction and speed only, so every controller
/// meets the same gusts in a cell and a re-run meets them again.
pub fn gust_seed(cell: &Cell) -> u64 {
    let direction = (cell.wind_from_deg.rem_euclid(360.0) * 10.0).round() as u64;
    let speed = (cell.tws * 100.0).round() as u64;
    direction * 100_000 + speed
}

/// The wind of a cell.
pub fn wind(cell: &Cell) -> WindSpec {
    let mut wind = WindSpec::constant(cell.tws, cell.wind_from_deg);
    if cell.gusts {
        wind.gusts = Some(GustSpec {
            seed: gust_seed(cell),
            speed_std: GUST_SPEED_FRACTION * cell.tws,
            direction_std_deg: GUST_DIRECTION_STD_DEG,
            time_scale_s: GUST_TIME_SCALE_S,
        });
    }
    wind
}

/// Where the leg ends.
pub fn goal() -> Waypoint {
    Waypoint {
        north: LEG_LENGTH_M,
        east: 0.0,
    }
}

/// The scenario of `cell` for `boat`, ending at `time_limit_s` if the waypoint is not reached.
pub fn scenario(cell: &Cell, boat: &Boat, time_limit_s: f64) -> Scenario {
    let name = format!(
        "sweep_from{}_tws{}{}",
        format_deg(cell.wind_from_deg),
        cell.tws,
        if cell.gusts { "_gusts" } else { "" }
    );
    Scenario {
        name,
        description: format!("A {LEG_LENGTH_M} m leg north, {}", cell.label()),
        duration_s: time_limit_s,
        boat: boat.clone(),
        initial: InitialState {
            heading_deg: 0.0,
            surge_m_s: START_SURGE_M_S,
            ..InitialState::default()
        },
        wind: wind(cell),
        course: Course {
            heading_deg: None,
            waypoints: vec![goal()],
            acceptance_radius_m: ACCEPTANCE_RADIUS_M,
        },
        fixed_input: None,
        home: None,
        params: Vec::new(),
        wind_speed_sensor: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell(wind_from_deg: f64, tws: f64, gusts: bool) -> Cell {
        Cell {
            wind_from_deg,
            tws,
            gusts,
        }
    }

    #[test]
    fn a_cell_is_a_single_leg_north_with_its_wind() {
        let s = scenario(&cell(135.0, 6.0, false), &Boat::fujin(), 700.0);
        assert_eq!(s.course.waypoints, vec![goal()]);
        assert_eq!(s.course.heading_deg, None);
        assert_eq!(s.course.acceptance_radius_m, ACCEPTANCE_RADIUS_M);
        assert_eq!(s.duration_s, 700.0);
        let start = s.initial.state();
        assert_eq!((start.north, start.east, start.heading), (0.0, 0.0, 0.0));
        assert_eq!(start.surge, START_SURGE_M_S);
        assert!(s.wind.validate().is_ok());
        let w = s.wind.field().at(123.4);
        assert_eq!(w.speed, 6.0);
        assert!((w.from.to_degrees() - 135.0).abs() < 1e-9);
    }

    #[test]
    fn gusts_repeat_per_cell_and_differ_between_cells() {
        let a = wind(&cell(45.0, 4.0, true));
        assert!(a.validate().is_ok());
        assert_eq!(a, wind(&cell(45.0, 4.0, true)));
        assert_ne!(
            gust_seed(&cell(45.0, 4.0, true)),
            gust_seed(&cell(90.0, 4.0, true))
        );
        assert_ne!(
            gust_seed(&cell(45.0, 4.0, true)),
            gust_seed(&cell(45.0, 6.0, true))
        );
        let (fa, fb) = (a.field(), wind(&cell(45.0, 4.0, true)).field());
        let speeds: Vec<f64> = (0..600).map(|k| fa.at(k as f64).speed).collect();
        assert!(speeds.iter().any(|&v| (v - 4.0).abs() > 0.3), "gusts vary");
        assert!((0..600).all(|k| fa.at(k as f64) == fb.at(k as f64)));
        assert_eq!(wind(&cell(45.0, 4.0, false)).gusts, None);
    }

    #[test]
    fn the_time_limit_leaves_room_for_a_beat() {
        let boat = Boat::fujin();
        for tws in [2.0, 4.0, 11.0] {
            let curve = PolarCurve::compute(&boat, tws, Some(15f64.to_radians()));
            let limit = time_limit_s(&curve);
            let beat = curve.best_vmg(true).expect("a beat");
            assert!(
                limit >= 2.0 * LEG_LENGTH_M / beat.vmg,
                "{tws} m/s: {limit} s"
            );
            assert!((LIMIT_MIN_S..=LIMIT_MAX_S).contains(&limit));
        }
        let none = PolarCurve {
            tws: 1.0,
            points: Vec::new(),
        };
        assert_eq!(time_limit_s(&none), LIMIT_MAX_S);
    }
}
