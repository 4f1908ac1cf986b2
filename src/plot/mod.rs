//! SVG figures for sailmpc simulation reports.
//!
//! Draws time-series panels (e.g. roll angle against time for several
//! controllers), 2-D boat paths with circles around waypoints, and polar
//! diagrams of boat speed against wind angle, as standalone SVG 1.1 text.
//! It uses std only and is deterministic (the same input always gives
//! byte-identical SVG) so that reports can be committed and diffed.
//!
//! The parts: `svg` (numbers, escaping, the document head), `axis` (ranges, ticks, the
//! data-to-pixel frame), `series` (lines, their thinning, marks), `legend`, then the two
//! chart kinds on top: `figure` and `panel` (grids of x/y panels) and `polar`.

mod axis;
mod figure;
mod legend;
mod panel;
mod polar;
mod series;
mod svg;

pub use axis::{format_tick, nice_ticks};
pub use figure::{Figure, Panel};
pub use polar::{polar_svg, PolarSeries, PolarStyle};
pub use series::{Circle, Series, Stroke};

/// Okabe-Ito colour-blind-safe palette, in the order series get their colours.
// Reordered from the published list so the first colours contrast well on
// white; yellow is last because it is nearly invisible as a thin line.
pub const PALETTE: [&str; 8] = [
    "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442",
];

// SVG cannot measure text, so margins and legend boxes are sized from an
// average glyph advance of DejaVu Sans / Helvetica relative to the font size.
const CHAR_W: f64 = 0.6;
// Pixel coordinates are clamped so absurd data far outside an explicit range
// cannot produce huge numbers or infinities; the clip path hides them anyway.
const PX_LIMIT: f64 = 1.0e6;
// Lines are simplified until no dropped point is further than this from the
// drawn line: below half a pixel the difference cannot be seen.
const SIMPLIFY_PX: f64 = 0.3;
// Markers closer than this would merge into a blob and bloat the file.
const MARKER_STEP_PX: f64 = 3.0;

const FONT_FAMILY: &str = "DejaVu Sans, Helvetica, Arial, sans-serif";
const FIG_TITLE_H: f64 = 40.0;
const PANEL_TOP: f64 = 30.0;
const PANEL_BOTTOM: f64 = 46.0;
const PANEL_RIGHT: f64 = 16.0;

#[cfg(test)]
mod tests;
