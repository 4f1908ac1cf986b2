//! `polar.svg`: the boat's speed polar from the model (steady speed over the ground against
//! the true wind angle, heel held to SAIL_HEEL_MAX) at each of the sweep's wind speeds, drawn
//! on both tacks with the wind from the top, the best-VMG beat and run angles marked with dots,
//! and as rings the mean speed the first controller achieved in each steady cell it completed,
//! at the leg's angle to the wind: the model beside what the closed loop gets out of it.

use crate::model::PolarCurve;
use crate::plot::{polar_svg, PolarSeries, PALETTE};

use super::matrix::Cell;
use super::run::Outcome;
use super::Sweep;

/// The curve on both tacks: the right half (0-180 deg: heading right of the wind, which is
/// then over the port side) and its mirror, as two open lines that meet at the run, so that
/// nothing is drawn across the no-go zone at the top.
fn both_tacks(curve: &PolarCurve) -> Vec<(f64, f64)> {
    let starboard = curve.points.iter().map(|p| (p.twa.to_degrees(), p.speed));
    let port = curve
        .points
        .iter()
        .rev()
        .map(|p| (360.0 - p.twa.to_degrees(), p.speed));
    starboard
        .chain(std::iter::once((180.0, f64::NAN)))
        .chain(port)
        .collect()
}

/// The best-VMG beat and run angles of a curve on both tacks, at the curve's speed there.
fn vmg_marks(curve: &PolarCurve) -> Vec<(f64, f64)> {
    [curve.best_vmg(true), curve.best_vmg(false)]
        .into_iter()
        .flatten()
        .flat_map(|p| {
            let (deg, speed) = (p.twa.to_degrees(), curve.speed(p.twa));
            [(deg, speed), (360.0 - deg, speed)]
        })
        .collect()
}

/// Where a cell's run goes on the diagram: at the course (the leg, north) relative to the
/// direction the wind comes from, clockwise, as the model's points are (a wind from the
/// starboard side puts it on the left half), and at the run's mean speed over the ground.
fn sailed_point(cell: &Cell, mean_speed: f64) -> (f64, f64) {
    ((360.0 - cell.wind_from_deg).rem_euclid(360.0), mean_speed)
}

/// The polar diagram as SVG.
pub fn polar_figure(sweep: &Sweep, outcomes: &[Outcome]) -> String {
    let first = sweep.controllers.first().copied();
    let mut series = Vec::new();
    for (i, curve) in sweep.polar.curves.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        series.push(
            PolarSeries::new(format!("{} m/s, model", curve.tws), both_tacks(curve))
                .with_colour(colour),
        );
        series.push(
            PolarSeries::new("", vmg_marks(curve))
                .dots()
                .with_colour(colour),
        );
        let sailed: Vec<(f64, f64)> = outcomes
            .iter()
            .filter(|o| {
                Some(o.controller) == first
                    && o.cell.tws == curve.tws
                    && !o.cell.gusts
                    && o.metrics.completed()
            })
            .map(|o| sailed_point(&o.cell, o.metrics.mean_speed_m_s))
            .collect();
        if let (Some(k), false) = (first, sailed.is_empty()) {
            series.push(
                PolarSeries::new(format!("{} m/s, sailed ({})", curve.tws, k.slug()), sailed)
                    .rings()
                    .with_colour(colour),
            );
        }
    }
    polar_svg(
        &format!(
            "Speed polar of the model (wind from the top), heel held to {:.0} deg",
            sweep.heel_max.to_degrees()
        ),
        "speed over ground, m/s; dots: best-VMG beat and run",
        &series,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curves_on_both_tacks_with_their_marks() {
        let sweep = crate::sweep::test_sweep(
            &[crate::control::ControllerKind::Collaborative],
            8,
            &[4.0, 8.0],
            crate::sweep::Gusts::Off,
        );
        let curve = &sweep.polar.curves[0];
        let line = both_tacks(curve);
        assert_eq!(line.len(), 2 * curve.points.len() + 1);
        assert!(
            line.iter().any(|&(a, _)| a > 181.0),
            "the port half is there"
        );
        let marks = vmg_marks(curve);
        assert_eq!(marks.len(), 4);
        assert!(marks[0].0 > 30.0 && marks[0].0 < 60.0, "{marks:?}");
        assert!((marks[0].0 + marks[1].0 - 360.0).abs() < 1e-9);
        let svg = polar_figure(&sweep, &[]);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        // Two lines (starboard and port) per wind speed, and no sailed rings without runs.
        assert_eq!(svg.matches("<polyline").count(), 4);
        assert!(svg.contains("4 m/s, model") && svg.contains("8 m/s, model"));
        assert!(!svg.contains("sailed ("));
        // Wind from starboard (090) on a northward leg is a course 90 deg left of the wind.
        let c = Cell {
            wind_from_deg: 90.0,
            tws: 4.0,
            gusts: false,
        };
        assert_eq!(sailed_point(&c, 2.5), (270.0, 2.5));
    }
}
