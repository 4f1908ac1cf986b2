//! Series: the data lines of a panel (style, colour, markers), dashed circles, and how a line
//! becomes SVG: split at gaps, thinned to what can be seen, a lone point drawn as a dot.

use std::fmt::{self, Write as _};

use super::svg::{esc, Px};
use super::PALETTE;

/// Line style of a series.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Stroke {
    /// Continuous line.
    #[default]
    Solid,
    /// Long dashes.
    Dashed,
    /// Short dots.
    Dotted,
}

impl Stroke {
    pub(super) fn dash_attr(self) -> &'static str {
        match self {
            Stroke::Solid => "",
            Stroke::Dashed => " stroke-dasharray=\"7 4\"",
            Stroke::Dotted => " stroke-dasharray=\"1.5 3\"",
        }
    }
}

/// One named line of (x, y) data in a panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text; an empty name keeps the series out of the legend.
    pub name: String,
    /// Data points; non-finite points break the line into segments.
    pub points: Vec<(f64, f64)>,
    /// Line style.
    pub stroke: Stroke,
    /// Whether to draw a dot at the data points.
    pub markers: bool,
    /// CSS colour overriding the palette colour chosen by series index.
    pub colour: Option<String>,
}

impl Series {
    /// Creates a solid line without markers, coloured from the palette.
    pub fn line(name: impl Into<String>, points: impl Into<Vec<(f64, f64)>>) -> Self {
        Series {
            name: name.into(),
            points: points.into(),
            stroke: Stroke::Solid,
            markers: false,
            colour: None,
        }
    }

    /// Draws the series dashed.
    pub fn dashed(mut self) -> Self {
        self.stroke = Stroke::Dashed;
        self
    }

    /// Draws the series dotted.
    pub fn dotted(mut self) -> Self {
        self.stroke = Stroke::Dotted;
        self
    }

    /// Adds markers at the data points.
    pub fn with_markers(mut self) -> Self {
        self.markers = true;
        self
    }

    /// Sets an explicit CSS colour instead of the palette colour.
    pub fn with_colour(mut self, colour: impl Into<String>) -> Self {
        self.colour = Some(colour.into());
        self
    }
}

/// A dashed circle in data units, e.g. the acceptance radius of a waypoint.
#[derive(Debug, Clone, PartialEq)]
pub struct Circle {
    /// Centre x in data units.
    pub x: f64,
    /// Centre y in data units.
    pub y: f64,
    /// Radius in data units (round on screen only with an equal-aspect panel).
    pub r: f64,
    /// Optional text drawn above the circle.
    pub label: Option<String>,
}

impl Circle {
    /// Creates an unlabelled circle.
    pub fn new(x: f64, y: f64, r: f64) -> Self {
        Circle {
            x,
            y,
            r,
            label: None,
        }
    }

    /// Sets the label drawn above the circle.
    pub fn labelled(mut self, label: impl Into<String>) -> Self {
        self.label = Some(label.into());
        self
    }
}

/// Splits pixel points into polylines at `None`, thinning each one.
pub(super) fn pixel_segments(
    points: impl Iterator<Item = Option<(f64, f64)>>,
    tol: f64,
) -> Vec<Vec<(f64, f64)>> {
    let mut segs = Vec::new();
    let mut cur = Thinner::new(tol);
    for p in points {
        match p {
            Some(q) => cur.push(q),
            None => {
                let seg = std::mem::replace(&mut cur, Thinner::new(tol)).finish();
                if !seg.is_empty() {
                    segs.push(seg);
                }
            }
        }
    }
    let seg = cur.finish();
    if !seg.is_empty() {
        segs.push(seg);
    }
    segs
}

/// Streaming line simplification (Zhao-Saalfeld "sleeve"): a point is dropped
/// when the straight line from the last kept point to a later point passes
/// within `tol` of it. Constant work per point, so thousands of samples per
/// pixel column cost little and a straight run collapses to its two ends.
pub(super) struct Thinner {
    tol: f64,
    kept: Vec<(f64, f64)>,
    /// Latest point accepted into the current run but not yet kept.
    last: Option<(f64, f64)>,
    /// Direction (unit vector) that angles in the run are measured from.
    dir: Option<(f64, f64)>,
    /// Window of directions from the anchor that pass near every run point.
    lo: f64,
    hi: f64,
    /// Furthest distance of a run point from the anchor, so that a line
    /// doubling back on itself is not cut short.
    max_d: f64,
}

impl Thinner {
    fn new(tol: f64) -> Self {
        Thinner {
            tol,
            kept: Vec::new(),
            last: None,
            dir: None,
            lo: 0.0,
            hi: 0.0,
            max_d: 0.0,
        }
    }

    fn push(&mut self, q: (f64, f64)) {
        let Some(&anchor) = self.kept.last() else {
            self.kept.push(q);
            return;
        };
        if self.extend(anchor, q) {
            return;
        }
        if let Some(l) = self.last.take() {
            self.kept.push(l);
            self.dir = None;
            // A fresh run accepts any point, so this cannot fail.
            self.extend(l, q);
        }
    }

    fn extend(&mut self, a: (f64, f64), q: (f64, f64)) -> bool {
        let v = (q.0 - a.0, q.1 - a.1);
        let d = v.0.hypot(v.1);
        match self.dir {
            None => {
                if d > self.tol {
                    let w = (self.tol / d).asin();
                    self.dir = Some((v.0 / d, v.1 / d));
                    (self.lo, self.hi, self.max_d) = (-w, w, d);
                }
            }
            Some(u) => {
                let phi = (u.0 * v.1 - u.1 * v.0).atan2(u.0 * v.0 + u.1 * v.1);
                if d < self.max_d - self.tol || phi < self.lo || phi > self.hi {
                    return false;
                }
                if d > self.tol {
                    let w = (self.tol / d).asin();
                    self.lo = self.lo.max(phi - w);
                    self.hi = self.hi.min(phi + w);
                }
                self.max_d = self.max_d.max(d);
            }
        }
        self.last = Some(q);
        true
    }

    fn finish(mut self) -> Vec<(f64, f64)> {
        if let Some(l) = self.last.take() {
            self.kept.push(l);
        }
        self.kept
    }
}

pub(super) fn dist2(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)
}

pub(super) fn write_points(out: &mut String, pts: &[(f64, f64)]) -> fmt::Result {
    for (i, &(x, y)) in pts.iter().enumerate() {
        if i > 0 {
            out.push(' ');
        }
        write!(out, "{},{}", Px(x), Px(y))?;
    }
    Ok(())
}

/// Writes line segments; a lone point gets a dot since a one-point polyline is invisible.
pub(super) fn write_segments(
    out: &mut String,
    segs: &[Vec<(f64, f64)>],
    colour: &str,
) -> fmt::Result {
    for seg in segs {
        if let [(x, y)] = seg.as_slice() {
            writeln!(
                out,
                "<circle cx=\"{}\" cy=\"{}\" r=\"2\" fill=\"{colour}\" stroke=\"none\"/>",
                Px(*x),
                Px(*y)
            )?;
        } else {
            out.push_str("<polyline points=\"");
            write_points(out, seg)?;
            out.push_str("\"/>\n");
        }
    }
    Ok(())
}

pub(super) fn series_colour(s: &Series, i: usize) -> String {
    colour_or_palette(&s.colour, i)
}

/// An explicit colour (escaped), else the palette colour of position `i`.
pub(super) fn colour_or_palette(colour: &Option<String>, i: usize) -> String {
    match colour {
        Some(c) => esc(c),
        None => PALETTE[i % PALETTE.len()].to_string(),
    }
}
