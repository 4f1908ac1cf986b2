//! SVG figures for sailmpc simulation reports.
//!
//! Draws time-series panels (e.g. roll angle against time for several
//! controllers), 2-D boat paths with circles around waypoints, and polar
//! diagrams of boat speed against wind angle, as standalone SVG 1.1 text.
//! It uses std only and is deterministic (the same input always gives
//! byte-identical SVG) so that reports can be committed and diffed.

use std::fmt::{self, Write as _};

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
    fn dash_attr(self) -> &'static str {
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

/// One set of axes with its series, circles and marker lines.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Title drawn above the axes.
    pub title: String,
    /// Label of the horizontal axis.
    pub x_label: String,
    /// Label of the vertical axis.
    pub y_label: String,
    /// Lines to draw, coloured by their index here.
    pub series: Vec<Series>,
    /// Dashed circles in data units.
    pub circles: Vec<Circle>,
    /// Vertical marker lines with labels, e.g. phase boundaries.
    pub vlines: Vec<(f64, String)>,
    /// Horizontal marker lines with labels, e.g. limits.
    pub hlines: Vec<(f64, String)>,
    /// Whether one data unit spans the same pixels on both axes.
    pub equal_aspect: bool,
    /// Fixed x range instead of one fitted to the data.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range instead of one fitted to the data.
    pub y_range: Option<(f64, f64)>,
}

impl Panel {
    /// Creates an empty panel with the given title and axis labels.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Panel {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            circles: Vec::new(),
            vlines: Vec::new(),
            hlines: Vec::new(),
            equal_aspect: false,
            x_range: None,
            y_range: None,
        }
    }

    /// Adds a series.
    pub fn series(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }

    /// Adds a circle.
    pub fn circle(mut self, c: Circle) -> Self {
        self.circles.push(c);
        self
    }

    /// Adds a labelled vertical line at `x`.
    pub fn vline(mut self, x: f64, label: impl Into<String>) -> Self {
        self.vlines.push((x, label.into()));
        self
    }

    /// Adds a labelled horizontal line at `y`.
    pub fn hline(mut self, y: f64, label: impl Into<String>) -> Self {
        self.hlines.push((y, label.into()));
        self
    }

    /// Makes one data unit the same length on both axes.
    pub fn equal_aspect(mut self) -> Self {
        self.equal_aspect = true;
        self
    }

    /// Fixes the x range.
    pub fn x_range(mut self, a: f64, b: f64) -> Self {
        self.x_range = Some((a, b));
        self
    }

    /// Fixes the y range.
    pub fn y_range(mut self, a: f64, b: f64) -> Self {
        self.y_range = Some((a, b));
        self
    }
}

/// A titled grid of panels rendered to one SVG.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Title drawn at the top of the figure.
    pub title: String,
    /// Panels, laid out row by row.
    pub panels: Vec<Panel>,
    /// Number of panel columns in the grid.
    pub columns: usize,
    /// Width of one panel in pixels, including its margins.
    pub panel_width: f64,
    /// Height of one panel in pixels, including its margins.
    pub panel_height: f64,
}

impl Figure {
    /// Creates an empty figure with one column of 640x300 px panels.
    pub fn new(title: impl Into<String>) -> Self {
        Figure {
            title: title.into(),
            panels: Vec::new(),
            columns: 1,
            panel_width: 640.0,
            panel_height: 300.0,
        }
    }

    /// Adds a panel.
    pub fn panel(mut self, p: Panel) -> Self {
        self.panels.push(p);
        self
    }

    /// Sets the number of grid columns.
    pub fn columns(mut self, n: usize) -> Self {
        self.columns = n;
        self
    }

    /// Sets the size of each panel in pixels.
    pub fn size(mut self, width: f64, height: f64) -> Self {
        self.panel_width = width;
        self.panel_height = height;
        self
    }

    /// Renders the figure as a standalone SVG document.
    pub fn to_svg(&self) -> String {
        let mut out = String::new();
        self.write_svg(&mut out)
            .expect("writing to a String cannot fail");
        out
    }

    fn write_svg(&self, out: &mut String) -> fmt::Result {
        let pw = sane_size(self.panel_width, 640.0, 200.0);
        let ph = sane_size(self.panel_height, 300.0, 140.0);
        // A figure with fewer panels than columns should not have blank space.
        let cols = self.columns.max(1).min(self.panels.len().max(1));
        let rows = self.panels.len().div_ceil(cols);
        let title_h = if self.title.is_empty() {
            8.0
        } else {
            FIG_TITLE_H
        };
        let width = cols as f64 * pw;
        let height = (title_h + rows as f64 * ph).max(60.0);
        svg_open(out, width, height)?;
        if !self.title.is_empty() {
            writeln!(
                out,
                "<text x=\"{}\" y=\"26\" font-size=\"16\" font-weight=\"bold\" text-anchor=\"middle\" fill=\"#222\">{}</text>",
                Px(width / 2.0),
                esc(&self.title)
            )?;
        }
        for (i, p) in self.panels.iter().enumerate() {
            let ox = (i % cols) as f64 * pw;
            let oy = title_h + (i / cols) as f64 * ph;
            write_panel(out, p, i, ox, oy, pw, ph)?;
        }
        out.push_str("</svg>\n");
        Ok(())
    }
}

/// How a polar series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PolarStyle {
    /// A line through the points.
    #[default]
    Line,
    /// A filled dot at each point, no line (marked angles).
    Dots,
    /// An open ring at each point, no line (measurements over a model curve).
    Rings,
}

/// One curve of a polar diagram.
#[derive(Debug, Clone, PartialEq)]
pub struct PolarSeries {
    /// Legend text; an empty name keeps the series out of the legend.
    pub name: String,
    /// (angle in degrees, 0 = up, clockwise; radius) pairs.
    pub points: Vec<(f64, f64)>,
    /// How the points are drawn.
    pub style: PolarStyle,
    /// Any SVG colour; None takes the palette colour of the series' position.
    pub colour: Option<String>,
}

impl PolarSeries {
    /// Creates a polar series drawn as a line in its palette colour.
    pub fn new(name: impl Into<String>, points: impl Into<Vec<(f64, f64)>>) -> Self {
        PolarSeries {
            name: name.into(),
            points: points.into(),
            style: PolarStyle::Line,
            colour: None,
        }
    }

    /// Draws the points as filled dots instead of a line.
    pub fn dots(mut self) -> Self {
        self.style = PolarStyle::Dots;
        self
    }

    /// Draws the points as open rings instead of a line.
    pub fn rings(mut self) -> Self {
        self.style = PolarStyle::Rings;
        self
    }

    /// Sets an explicit colour (so that marks can share their curve's colour).
    pub fn with_colour(mut self, colour: impl Into<String>) -> Self {
        self.colour = Some(colour.into());
        self
    }
}

/// Chooses "nice" tick values (1, 2, 2.5 or 5 x 10^k apart) inside `[min, max]`.
///
/// Aims for about `target` ticks. A degenerate range is widened around its
/// value so it still gets ticks; a non-finite bound gives no ticks.
pub fn nice_ticks(min: f64, max: f64, target: usize) -> Vec<f64> {
    ticks_with_step(min, max, target).0
}

/// Formats a tick value with as many decimals as the tick step needs.
///
/// Float noise never shows: `format_tick(0.1 + 0.2, 0.1)` is `"0.3"`.
pub fn format_tick(value: f64, step: f64) -> String {
    if !value.is_finite() {
        return String::new();
    }
    if !(step.is_finite() && step > 0.0) {
        return format_number(value);
    }
    // Sums of steps land near zero, not on it, and "-0.0" looks like a bug.
    let value = if value.abs() < step * 1e-6 {
        0.0
    } else {
        value
    };
    let mag = value.abs();
    let s = if !(1e-4..1e7).contains(&step) || mag >= 1e7 {
        if value == 0.0 {
            return "0".to_string();
        }
        let exp = mag.log10().floor() as i32;
        let digits = decimals_for(step / 10f64.powi(exp));
        let s = format!("{value:.digits$e}");
        match s.split_once('e') {
            Some((m, e)) => format!("{}e{}", trim_zeros(m), e),
            None => s,
        }
    } else {
        let d = decimals_for(step);
        format!("{value:.d$}")
    };
    strip_negative_zero(s)
}

/// Renders a polar diagram (angle 0 at the top, clockwise) as a standalone SVG.
///
/// If all data lie on one side (0..180 or 180..360 degrees) only that half is
/// drawn, like a usual yacht polar. Rings carry radius labels, spokes every
/// 30 degrees carry degree labels, and each series is one line (closed when it
/// goes all the way round). Non-finite or negative radii break the line.
pub fn polar_svg(title: &str, radial_label: &str, series: &[PolarSeries]) -> String {
    let mut out = String::new();
    write_polar(&mut out, title, radial_label, series).expect("writing to a String cannot fail");
    out
}

// ---------------------------------------------------------------------------
// Numbers and text

/// A pixel coordinate printed with at most two decimals.
struct Px(f64);

impl fmt::Display for Px {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = if self.0.is_finite() {
            self.0.clamp(-PX_LIMIT, PX_LIMIT)
        } else {
            0.0
        };
        let s = format!("{v:.2}");
        let t = trim_zeros(&s);
        f.write_str(if t == "-0" { "0" } else { t })
    }
}

fn trim_zeros(s: &str) -> &str {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        s
    }
}

fn strip_negative_zero(mut s: String) -> String {
    if s.starts_with('-')
        && s[1..]
            .chars()
            .all(|c| c == '0' || c == '.' || c == 'e' || c == '-')
    {
        s.remove(0);
    }
    s
}

/// Smallest number of decimals (up to 12) that shows `x` exactly.
fn decimals_for(x: f64) -> usize {
    let x = x.abs();
    for d in 0..12 {
        let scaled = x * 10f64.powi(d as i32);
        if (scaled - scaled.round()).abs() <= 1e-6 * scaled.max(1.0) {
            return d;
        }
    }
    12
}

fn format_number(v: f64) -> String {
    let mag = v.abs();
    if mag != 0.0 && !(1e-4..1e7).contains(&mag) {
        let s = format!("{v:.3e}");
        return match s.split_once('e') {
            Some((m, e)) => format!("{}e{}", trim_zeros(m), e),
            None => s,
        };
    }
    strip_negative_zero(trim_zeros(&format!("{v:.6}")).to_string())
}

/// Escapes text for XML content and attribute values.
fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // Control characters are not allowed anywhere in XML 1.0.
            '\t' | '\n' | '\r' => out.push(' '),
            c if (c as u32) < 0x20 => {}
            c => out.push(c),
        }
    }
    out
}

fn text_w(s: &str, font_size: f64) -> f64 {
    s.chars().count() as f64 * font_size * CHAR_W
}

fn sane_size(v: f64, default: f64, min: f64) -> f64 {
    if !v.is_finite() {
        return default;
    }
    v.max(min)
}

fn svg_open(out: &mut String, width: f64, height: f64) -> fmt::Result {
    let (w, h) = (Px(width.ceil()), Px(height.ceil()));
    writeln!(
        out,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"{FONT_FAMILY}\">"
    )?;
    // Transparent SVGs are unreadable on dark themes (e.g. GitHub dark mode).
    out.push_str("<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n");
    Ok(())
}

// ---------------------------------------------------------------------------
// Ranges and ticks

/// Widens an empty or vanishingly small range so it can be scaled.
fn widen(lo: f64, hi: f64) -> (f64, f64) {
    let scale = lo.abs().max(hi.abs());
    if hi - lo > scale * 1e-9 && hi > lo {
        return (lo, hi);
    }
    let mid = 0.5 * (lo + hi);
    let half = if mid != 0.0 { mid.abs() * 0.1 } else { 1.0 };
    (mid - half, mid + half)
}

fn sane_range(a: f64, b: f64) -> Option<(f64, f64)> {
    if !(a.is_finite() && b.is_finite()) {
        return None;
    }
    let (lo, hi) = widen(a.min(b), a.max(b));
    if (hi - lo).is_finite() {
        Some((lo, hi))
    } else {
        None
    }
}

fn ticks_with_step(min: f64, max: f64, target: usize) -> (Vec<f64>, f64) {
    let Some((lo, hi)) = sane_range(min, max) else {
        return (Vec::new(), 0.0);
    };
    let target = target.clamp(2, 100) as f64;
    let k0 = ((hi - lo) / target).log10().floor() as i32;
    // Ties go to the rounder mantissa: 1, then 5, then 2, then 2.5.
    let mut best: Option<(f64, usize, f64, i32, f64, f64)> = None;
    for k in (k0 - 1)..=(k0 + 1) {
        for (pref, m) in [1.0, 5.0, 2.0, 2.5].into_iter().enumerate() {
            let step = m * 10f64.powi(k);
            let first = (lo / step - 1e-9).ceil();
            let last = (hi / step + 1e-9).floor();
            let count = last - first + 1.0;
            let score = (count - target).abs();
            let better = match best {
                None => true,
                Some((s, p, ..)) => score < s || (score == s && pref < p),
            };
            if count >= 2.0 && better {
                best = Some((score, pref, m, k, first, last));
            }
        }
    }
    let Some((_, _, m, k, first, last)) = best else {
        return (Vec::new(), 0.0);
    };
    // Multiplying integers by the mantissa and dividing by a power of ten
    // gives the closest double to the decimal value, unlike i * 0.1.
    let value = |i: f64| {
        if k >= 0 {
            i * m * 10f64.powi(k)
        } else {
            i * m / 10f64.powi(-k)
        }
    };
    let ticks = (first as i64..=last as i64)
        .map(|i| value(i as f64))
        .collect();
    (ticks, value(1.0))
}

fn include(b: &mut Option<(f64, f64)>, v: f64) {
    if v.is_finite() {
        *b = Some(match *b {
            None => (v, v),
            Some((lo, hi)) => (lo.min(v), hi.max(v)),
        });
    }
}

fn auto_range(b: Option<(f64, f64)>) -> (f64, f64) {
    match b {
        None => (0.0, 1.0),
        Some((lo, hi)) => {
            let (lo, hi) = widen(lo, hi);
            let pad = (hi - lo) * 0.04;
            (lo - pad, hi + pad)
        }
    }
}

// ---------------------------------------------------------------------------
// Panels

/// Maps data coordinates to the pixel rectangle of a panel's plot area.
struct Frame {
    x0: f64,
    y0: f64,
    w: f64,
    h: f64,
    xr: (f64, f64),
    yr: (f64, f64),
}

impl Frame {
    fn sx(&self) -> f64 {
        self.w / (self.xr.1 - self.xr.0)
    }

    fn sy(&self) -> f64 {
        self.h / (self.yr.1 - self.yr.0)
    }

    fn px(&self, x: f64) -> f64 {
        (self.x0 + (x - self.xr.0) * self.sx()).clamp(-PX_LIMIT, PX_LIMIT)
    }

    fn py(&self, y: f64) -> f64 {
        (self.y0 + self.h - (y - self.yr.0) * self.sy()).clamp(-PX_LIMIT, PX_LIMIT)
    }

    fn map(&self, (x, y): (f64, f64)) -> Option<(f64, f64)> {
        if x.is_finite() && y.is_finite() {
            Some((self.px(x), self.py(y)))
        } else {
            None
        }
    }
}

struct Ticks {
    values: Vec<f64>,
    labels: Vec<String>,
}

impl Ticks {
    fn new(r: (f64, f64), target: usize) -> Self {
        let (values, step) = ticks_with_step(r.0, r.1, target);
        let labels = values.iter().map(|&v| format_tick(v, step)).collect();
        Ticks { values, labels }
    }

    fn max_w(&self, font_size: f64) -> f64 {
        self.labels
            .iter()
            .map(|l| text_w(l, font_size))
            .fold(0.0, f64::max)
    }
}

/// Expands the range with more pixels per unit so both axes share one scale.
fn equalise(xr: (f64, f64), yr: (f64, f64), w: f64, h: f64) -> ((f64, f64), (f64, f64)) {
    let sx = w / (xr.1 - xr.0);
    let sy = h / (yr.1 - yr.0);
    let grow = |r: (f64, f64), half: f64| {
        let mid = 0.5 * (r.0 + r.1);
        (mid - half, mid + half)
    };
    if sx > sy {
        (grow(xr, 0.5 * w / sy), yr)
    } else {
        (xr, grow(yr, 0.5 * h / sx))
    }
}

/// Data extent on one axis, if there is any finite data.
type Bounds = Option<(f64, f64)>;

fn data_bounds(p: &Panel) -> (Bounds, Bounds) {
    let (mut bx, mut by) = (None, None);
    for s in &p.series {
        for &(x, y) in &s.points {
            if x.is_finite() && y.is_finite() {
                include(&mut bx, x);
                include(&mut by, y);
            }
        }
    }
    for c in &p.circles {
        if c.x.is_finite() && c.y.is_finite() && c.r.is_finite() {
            let r = c.r.abs();
            include(&mut bx, c.x - r);
            include(&mut bx, c.x + r);
            include(&mut by, c.y - r);
            include(&mut by, c.y + r);
        }
    }
    for (x, _) in &p.vlines {
        include(&mut bx, *x);
    }
    for (y, _) in &p.hlines {
        include(&mut by, *y);
    }
    (bx, by)
}

fn layout_panel(p: &Panel, ox: f64, oy: f64, pw: f64, ph: f64) -> (Frame, Ticks, Ticks) {
    let (bx, by) = data_bounds(p);
    let fixed = |r: Option<(f64, f64)>| r.and_then(|(a, b)| sane_range(a, b));
    let xr0 = fixed(p.x_range).unwrap_or_else(|| auto_range(bx));
    let yr0 = fixed(p.y_range).unwrap_or_else(|| auto_range(by));
    let h = (ph - PANEL_TOP - PANEL_BOTTOM).max(20.0);
    let y_target = ((h / 40.0) as usize).clamp(2, 8);
    let label_room = if p.y_label.is_empty() { 0.0 } else { 22.0 };
    let margin_for = |yr| 14.0 + label_room + Ticks::new(yr, y_target).max_w(11.0);
    // The y tick labels set the left margin, which sets the plot width, which
    // (with equal aspect) changes the y range: iterate until it settles.
    let mut ml = margin_for(yr0);
    let mut tries = 0;
    let (xr, yr, w) = loop {
        let w = (pw - ml - PANEL_RIGHT).max(20.0);
        let (xr, yr) = if p.equal_aspect {
            equalise(xr0, yr0, w, h)
        } else {
            (xr0, yr0)
        };
        let need = margin_for(yr);
        if need <= ml + 0.5 || tries == 2 {
            break (xr, yr, w);
        }
        ml = need;
        tries += 1;
    };
    let yt = Ticks::new(yr, y_target);
    let mut x_target = ((w / 90.0) as usize).clamp(2, 8);
    let mut xt = Ticks::new(xr, x_target);
    while x_target > 2 && (xt.max_w(11.0) + 10.0) * xt.values.len() as f64 > w {
        x_target -= 1;
        xt = Ticks::new(xr, x_target);
    }
    let frame = Frame {
        x0: ox + ml,
        y0: oy + PANEL_TOP,
        w,
        h,
        xr,
        yr,
    };
    (frame, xt, yt)
}

/// Splits pixel points into polylines at `None`, thinning each one.
fn pixel_segments(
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
struct Thinner {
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

fn dist2(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)
}

fn write_points(out: &mut String, pts: &[(f64, f64)]) -> fmt::Result {
    for (i, &(x, y)) in pts.iter().enumerate() {
        if i > 0 {
            out.push(' ');
        }
        write!(out, "{},{}", Px(x), Px(y))?;
    }
    Ok(())
}

/// Writes line segments; a lone point gets a dot since a one-point polyline is invisible.
fn write_segments(out: &mut String, segs: &[Vec<(f64, f64)>], colour: &str) -> fmt::Result {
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

fn series_colour(s: &Series, i: usize) -> String {
    colour_or_palette(&s.colour, i)
}

/// An explicit colour (escaped), else the palette colour of position `i`.
fn colour_or_palette(colour: &Option<String>, i: usize) -> String {
    match colour {
        Some(c) => esc(c),
        None => PALETTE[i % PALETTE.len()].to_string(),
    }
}

fn write_panel(
    out: &mut String,
    p: &Panel,
    idx: usize,
    ox: f64,
    oy: f64,
    pw: f64,
    ph: f64,
) -> fmt::Result {
    let (f, xt, yt) = layout_panel(p, ox, oy, pw, ph);
    let (x0, y0, x1, y1) = (f.x0, f.y0, f.x0 + f.w, f.y0 + f.h);
    writeln!(out, "<g id=\"panel-{idx}\">")?;
    writeln!(
        out,
        "<defs><clipPath id=\"clip-{idx}\"><rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\"/></clipPath></defs>",
        Px(x0),
        Px(y0),
        Px(f.w),
        Px(f.h)
    )?;

    // Grid and tick marks as one path each keeps the file small.
    let mut grid = String::new();
    let mut marks = String::new();
    for &v in &xt.values {
        let x = Px(f.px(v));
        write!(grid, "M{x} {}V{}", Px(y0), Px(y1))?;
        write!(marks, "M{x} {}v4", Px(y1))?;
    }
    for &v in &yt.values {
        let y = Px(f.py(v));
        write!(grid, "M{} {y}H{}", Px(x0), Px(x1))?;
        write!(marks, "M{} {y}h-4", Px(x0))?;
    }
    if !grid.is_empty() {
        writeln!(
            out,
            "<path d=\"{grid}\" stroke=\"#e3e3e3\" stroke-width=\"1\" fill=\"none\"/>"
        )?;
    }

    writeln!(out, "<g clip-path=\"url(#clip-{idx})\">")?;
    for (x, _) in &p.vlines {
        if x.is_finite() {
            writeln!(
                out,
                "<path d=\"M{} {}V{}\" stroke=\"#666\" stroke-width=\"1\" stroke-dasharray=\"4 3\" fill=\"none\"/>",
                Px(f.px(*x)),
                Px(y0),
                Px(y1)
            )?;
        }
    }
    for (y, _) in &p.hlines {
        if y.is_finite() {
            writeln!(
                out,
                "<path d=\"M{} {}H{}\" stroke=\"#666\" stroke-width=\"1\" stroke-dasharray=\"4 3\" fill=\"none\"/>",
                Px(x0),
                Px(f.py(*y)),
                Px(x1)
            )?;
        }
    }
    for c in &p.circles {
        if c.x.is_finite() && c.y.is_finite() && c.r.is_finite() {
            writeln!(
                out,
                "<ellipse cx=\"{}\" cy=\"{}\" rx=\"{}\" ry=\"{}\" stroke=\"#555\" stroke-width=\"1\" stroke-dasharray=\"5 3\" fill=\"none\"/>",
                Px(f.px(c.x)),
                Px(f.py(c.y)),
                Px(c.r.abs() * f.sx()),
                Px(c.r.abs() * f.sy())
            )?;
        }
    }
    let mut any_data = false;
    for (i, s) in p.series.iter().enumerate() {
        let colour = series_colour(s, i);
        let segs = pixel_segments(s.points.iter().map(|&q| f.map(q)), SIMPLIFY_PX);
        if segs.is_empty() {
            continue;
        }
        any_data = true;
        writeln!(
            out,
            "<g fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.6\" stroke-linejoin=\"round\"{}>",
            s.stroke.dash_attr()
        )?;
        write_segments(out, &segs, &colour)?;
        out.push_str("</g>\n");
        if s.markers {
            writeln!(
                out,
                "<g fill=\"{colour}\" stroke=\"#ffffff\" stroke-width=\"0.6\">"
            )?;
            let mut last: Option<(f64, f64)> = None;
            for q in s.points.iter().filter_map(|&q| f.map(q)) {
                if last.is_none_or(|l| dist2(l, q) >= MARKER_STEP_PX * MARKER_STEP_PX) {
                    writeln!(
                        out,
                        "<circle cx=\"{}\" cy=\"{}\" r=\"2.8\"/>",
                        Px(q.0),
                        Px(q.1)
                    )?;
                    last = Some(q);
                }
            }
            out.push_str("</g>\n");
        }
    }
    out.push_str("</g>\n");

    writeln!(
        out,
        "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#444\" stroke-width=\"1\"/>",
        Px(x0),
        Px(y0),
        Px(f.w),
        Px(f.h)
    )?;
    if !marks.is_empty() {
        writeln!(
            out,
            "<path d=\"{marks}\" stroke=\"#444\" stroke-width=\"1\" fill=\"none\"/>"
        )?;
    }

    // Labels for marker lines and circles sit outside the clip so that they
    // stay whole even where they poke out of the plot area.
    out.push_str("<g font-size=\"10\" fill=\"#444\">\n");
    for (x, label) in &p.vlines {
        if label.is_empty() || !x.is_finite() || *x < f.xr.0 || *x > f.xr.1 {
            continue;
        }
        let px = f.px(*x);
        // Rotated text grows to the left of its anchor, so anchor it right of
        // the line, or left of it when the line is at the right edge.
        let ax = if px > x1 - 14.0 { px - 4.0 } else { px + 11.0 };
        let ay = y1 - 5.0;
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" transform=\"rotate(-90 {} {})\">{}</text>",
            Px(ax),
            Px(ay),
            Px(ax),
            Px(ay),
            esc(label)
        )?;
    }
    for (y, label) in &p.hlines {
        if label.is_empty() || !y.is_finite() || *y < f.yr.0 || *y > f.yr.1 {
            continue;
        }
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\">{}</text>",
            Px(x0 + 5.0),
            Px(f.py(*y) - 4.0),
            esc(label)
        )?;
    }
    for c in &p.circles {
        let label = c.label.as_deref().unwrap_or("");
        if label.is_empty() || !(c.x.is_finite() && c.y.is_finite() && c.r.is_finite()) {
            continue;
        }
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>",
            Px(f.px(c.x)),
            Px(f.py(c.y) - c.r.abs() * f.sy() - 4.0),
            esc(label)
        )?;
    }
    out.push_str("</g>\n");

    out.push_str("<g font-size=\"11\" fill=\"#333\" text-anchor=\"middle\">\n");
    for (v, l) in xt.values.iter().zip(&xt.labels) {
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\">{l}</text>",
            Px(f.px(*v)),
            Px(y1 + 17.0)
        )?;
    }
    out.push_str("</g>\n<g font-size=\"11\" fill=\"#333\" text-anchor=\"end\">\n");
    for (v, l) in yt.values.iter().zip(&yt.labels) {
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\">{l}</text>",
            Px(x0 - 7.0),
            Px(f.py(*v) + 4.0)
        )?;
    }
    out.push_str("</g>\n");

    if !p.x_label.is_empty() {
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" font-size=\"12\" text-anchor=\"middle\" fill=\"#222\">{}</text>",
            Px(x0 + f.w / 2.0),
            Px(oy + ph - 10.0),
            esc(&p.x_label)
        )?;
    }
    if !p.y_label.is_empty() {
        let (ax, ay) = (ox + 20.0, y0 + f.h / 2.0);
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" font-size=\"12\" text-anchor=\"middle\" fill=\"#222\" transform=\"rotate(-90 {} {})\">{}</text>",
            Px(ax),
            Px(ay),
            Px(ax),
            Px(ay),
            esc(&p.y_label)
        )?;
    }
    if !p.title.is_empty() {
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" font-size=\"13\" font-weight=\"bold\" text-anchor=\"middle\" fill=\"#222\">{}</text>",
            Px(x0 + f.w / 2.0),
            Px(oy + 20.0),
            esc(&p.title)
        )?;
    }
    if !any_data && p.circles.is_empty() {
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" font-size=\"14\" text-anchor=\"middle\" fill=\"#888\">no data</text>",
            Px(x0 + f.w / 2.0),
            Px(y0 + f.h / 2.0)
        )?;
    }

    let entries: Vec<LegendEntry> = p
        .series
        .iter()
        .enumerate()
        .filter(|(_, s)| !s.name.is_empty())
        .map(|(i, s)| {
            let empty = !s.points.iter().any(|q| f.map(*q).is_some());
            LegendEntry {
                name: if empty {
                    format!("{} (no data)", s.name)
                } else {
                    s.name.clone()
                },
                colour: series_colour(s, i),
                dash: s.stroke.dash_attr(),
                line: true,
                mark: if s.markers { Mark::Dot } else { Mark::None },
            }
        })
        .collect();
    let lw = legend_width(&entries);
    write_legend(out, &entries, (x1 - lw - 8.0).max(x0 + 4.0), y0 + 8.0)?;
    out.push_str("</g>\n");
    Ok(())
}

struct LegendEntry {
    name: String,
    colour: String,
    dash: &'static str,
    /// False for a series drawn as marks only.
    line: bool,
    mark: Mark,
}

/// The mark a legend entry shows on its sample.
#[derive(Clone, Copy, PartialEq)]
enum Mark {
    None,
    Dot,
    Ring,
}

/// A dot or ring of radius `r` at (x, y) in `colour`.
fn write_mark(out: &mut String, mark: Mark, x: f64, y: f64, r: f64, colour: &str) -> fmt::Result {
    match mark {
        Mark::None => Ok(()),
        Mark::Dot => writeln!(
            out,
            "<circle cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"{colour}\" stroke=\"#ffffff\" stroke-width=\"0.6\"/>",
            Px(x),
            Px(y),
            Px(r)
        ),
        Mark::Ring => writeln!(
            out,
            "<circle cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"#ffffff\" stroke=\"{colour}\" stroke-width=\"1.4\"/>",
            Px(x),
            Px(y),
            Px(r)
        ),
    }
}

const LEGEND_FONT: f64 = 11.0;
const LEGEND_ROW: f64 = 16.0;
const LEGEND_SAMPLE: f64 = 26.0;

fn legend_width(entries: &[LegendEntry]) -> f64 {
    let tw = entries
        .iter()
        .map(|e| text_w(&e.name, LEGEND_FONT))
        .fold(0.0, f64::max);
    8.0 + LEGEND_SAMPLE + 6.0 + tw + 8.0
}

fn write_legend(out: &mut String, entries: &[LegendEntry], bx: f64, by: f64) -> fmt::Result {
    if entries.is_empty() {
        return Ok(());
    }
    let bw = legend_width(entries);
    let bh = 8.0 + entries.len() as f64 * LEGEND_ROW;
    writeln!(
        out,
        "<g font-size=\"11\" fill=\"#222\"><rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"#ffffff\" fill-opacity=\"0.9\" stroke=\"#bbb\" stroke-width=\"1\"/>",
        Px(bx),
        Px(by),
        Px(bw),
        Px(bh)
    )?;
    for (k, e) in entries.iter().enumerate() {
        let y = by + 4.0 + LEGEND_ROW * (k as f64 + 0.5);
        let (lx0, lx1) = (bx + 8.0, bx + 8.0 + LEGEND_SAMPLE);
        if e.line {
            writeln!(
                out,
                "<path d=\"M{} {}H{}\" stroke=\"{}\" stroke-width=\"2\" fill=\"none\"{}/>",
                Px(lx0),
                Px(y),
                Px(lx1),
                e.colour,
                e.dash
            )?;
        }
        write_mark(out, e.mark, (lx0 + lx1) / 2.0, y, 2.8, &e.colour)?;
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\">{}</text>",
            Px(lx1 + 6.0),
            Px(y + 4.0),
            esc(&e.name)
        )?;
    }
    out.push_str("</g>\n");
    Ok(())
}

// ---------------------------------------------------------------------------
// Polar diagrams

#[derive(Clone, Copy, PartialEq)]
enum Half {
    Full,
    Right,
    Left,
}

const POLAR_R: f64 = 210.0;
const POLAR_PAD: f64 = 48.0;
const POLAR_CAPTION_H: f64 = 30.0;

fn polar_valid(a: f64, r: f64) -> bool {
    a.is_finite() && r.is_finite() && r >= 0.0
}

fn write_polar(
    out: &mut String,
    title: &str,
    radial_label: &str,
    series: &[PolarSeries],
) -> fmt::Result {
    let eps = 1e-9;
    let mut rmax: f64 = 0.0;
    let (mut right, mut left, mut any) = (false, false, false);
    for &(a, r) in series.iter().flat_map(|s| &s.points) {
        if polar_valid(a, r) {
            any = true;
            rmax = rmax.max(r);
            let a = a.rem_euclid(360.0);
            right |= a > eps && a < 180.0 - eps;
            left |= a > 180.0 + eps && a < 360.0 - eps;
        }
    }
    let half = match (right, left) {
        (true, true) | (false, false) => Half::Full,
        (true, false) => Half::Right,
        (false, true) => Half::Left,
    };
    if rmax <= 0.0 {
        rmax = 1.0;
    }
    let (mut rings, step) = ticks_with_step(0.0, rmax, 5);
    rings.retain(|&v| v > 0.0);
    if rings.last().is_none_or(|&v| v < rmax * (1.0 - 1e-9)) {
        let next = rings.last().map_or(step, |&v| v + step);
        rings.push(next);
    }
    let outer = *rings.last().unwrap_or(&rmax);
    let s = POLAR_R / outer;

    let (r, pad) = (POLAR_R, POLAR_PAD);
    let (diagram_w, cx) = match half {
        Half::Full => (2.0 * r + 2.0 * pad, pad + r),
        Half::Right => (r + 2.0 * pad, pad),
        Half::Left => (r + 2.0 * pad, pad + r),
    };
    let top = if title.is_empty() { 8.0 } else { FIG_TITLE_H };
    let cy = top + pad + r;
    let entries: Vec<LegendEntry> = series
        .iter()
        .enumerate()
        .filter(|(_, p)| !p.name.is_empty())
        .map(|(i, p)| LegendEntry {
            name: if p.points.iter().any(|&(a, r)| polar_valid(a, r)) {
                p.name.clone()
            } else {
                format!("{} (no data)", p.name)
            },
            colour: colour_or_palette(&p.colour, i),
            dash: "",
            line: p.style == PolarStyle::Line,
            mark: match p.style {
                PolarStyle::Line => Mark::None,
                PolarStyle::Dots => Mark::Dot,
                PolarStyle::Rings => Mark::Ring,
            },
        })
        .collect();
    let legend_w = if entries.is_empty() {
        0.0
    } else {
        legend_width(&entries) + 12.0
    };
    let width = diagram_w + legend_w;
    let height = cy + r + pad + POLAR_CAPTION_H;
    svg_open(out, width, height)?;
    if !title.is_empty() {
        writeln!(
            out,
            "<text x=\"{}\" y=\"26\" font-size=\"16\" font-weight=\"bold\" text-anchor=\"middle\" fill=\"#222\">{}</text>",
            Px(width / 2.0),
            esc(title)
        )?;
    }
    let pos = |deg: f64, rad: f64| {
        let t = deg.to_radians();
        (cx + rad * t.sin(), cy - rad * t.cos())
    };

    // Rings: full circles, or half arcs drawn clockwise (sweep 1) on the right.
    let mut d = String::new();
    for &v in &rings {
        let rr = v * s;
        match half {
            Half::Full => write!(
                d,
                "M{} {}A{rr} {rr} 0 1 1 {} {}A{rr} {rr} 0 1 1 {} {}",
                Px(cx),
                Px(cy - rr),
                Px(cx),
                Px(cy + rr),
                Px(cx),
                Px(cy - rr),
                rr = Px(rr)
            )?,
            Half::Right | Half::Left => write!(
                d,
                "M{} {}A{rr} {rr} 0 0 {} {} {}",
                Px(cx),
                Px(cy - rr),
                u8::from(half == Half::Right),
                Px(cx),
                Px(cy + rr),
                rr = Px(rr)
            )?,
        }
    }
    let spokes: Vec<f64> = match half {
        Half::Full => (0..12).map(|k| k as f64 * 30.0).collect(),
        Half::Right => (0..=6).map(|k| k as f64 * 30.0).collect(),
        Half::Left => (6..=12).map(|k| k as f64 * 30.0).collect(),
    };
    for &a in &spokes {
        let (x, y) = pos(a, r);
        write!(d, "M{} {}L{} {}", Px(cx), Px(cy), Px(x), Px(y))?;
    }
    writeln!(
        out,
        "<path d=\"{d}\" stroke=\"#d4d4d4\" stroke-width=\"1\" fill=\"none\"/>"
    )?;

    out.push_str("<g font-size=\"11\" fill=\"#333\">\n");
    for &a in &spokes {
        let (x, y) = pos(a, r + 14.0);
        let t = a.to_radians();
        let anchor = if t.sin() > 0.3 {
            "start"
        } else if t.sin() < -0.3 {
            "end"
        } else {
            "middle"
        };
        // Baseline sits below the glyphs: nudge so labels centre on the spoke.
        let dy = 4.0 + if t.cos() < -0.9 { 4.0 } else { 0.0 };
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"{anchor}\">{}\u{b0}</text>",
            Px(x),
            Px(y + dy),
            a.rem_euclid(360.0)
        )?;
    }
    out.push_str("</g>\n<g font-size=\"10\" fill=\"#555\">\n");
    for &v in &rings {
        let y = cy - v * s;
        let (x, anchor, dy) = match half {
            Half::Right => (cx - 5.0, "end", 4.0),
            Half::Left => (cx + 5.0, "start", 4.0),
            Half::Full => (cx + 4.0, "start", -3.0),
        };
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"{anchor}\">{}</text>",
            Px(x),
            Px(y + dy),
            format_tick(v, step)
        )?;
    }
    out.push_str("</g>\n");

    out.push_str("<g fill=\"none\" stroke-width=\"1.8\" stroke-linejoin=\"round\">\n");
    for (i, p) in series.iter().enumerate() {
        let colour = colour_or_palette(&p.colour, i);
        if p.style != PolarStyle::Line {
            let mark = if p.style == PolarStyle::Dots {
                Mark::Dot
            } else {
                Mark::Ring
            };
            for &(a, rad) in &p.points {
                if polar_valid(a, rad) {
                    let (x, y) = pos(a, rad * s);
                    write_mark(out, mark, x, y, 3.2, &colour)?;
                }
            }
            continue;
        }
        let mapped = p.points.iter().map(|&(a, rad)| {
            if polar_valid(a, rad) {
                Some(pos(a, rad * s))
            } else {
                None
            }
        });
        let mut segs = pixel_segments(mapped, SIMPLIFY_PX);
        let covers_both = p.points.iter().any(|&(a, _)| {
            let a = a.rem_euclid(360.0);
            a > eps && a < 180.0 - eps
        }) && p.points.iter().any(|&(a, _)| {
            let a = a.rem_euclid(360.0);
            a > 180.0 + eps && a < 360.0 - eps
        });
        // A curve that goes all the way round is a closed outline; anything
        // else (a half polar, or one with gaps) stays open.
        let closable = covers_both
            && segs.len() == 1
            && segs[0].len() >= 3
            && segs[0].first() != segs[0].last();
        if closable {
            let first = segs[0][0];
            segs[0].push(first);
        }
        if segs.is_empty() {
            continue;
        }
        writeln!(out, "<g stroke=\"{colour}\">")?;
        write_segments(out, &segs, &colour)?;
        out.push_str("</g>\n");
    }
    out.push_str("</g>\n");

    if !any {
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" font-size=\"14\" text-anchor=\"middle\" fill=\"#888\">no data</text>",
            Px(match half {
                Half::Full => cx,
                Half::Right => cx + r / 2.0,
                Half::Left => cx - r / 2.0,
            }),
            Px(cy)
        )?;
    }
    if !radial_label.is_empty() {
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" font-size=\"12\" text-anchor=\"middle\" fill=\"#222\">radius: {}</text>",
            Px(diagram_w / 2.0),
            Px(height - 14.0),
            esc(radial_label)
        )?;
    }
    write_legend(out, &entries, diagram_w, top + 8.0)?;
    out.push_str("</svg>\n");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Checks tag nesting, attribute quoting and entities, so that a test
    /// fails on output a browser would refuse to show.
    fn assert_well_formed(svg: &str) {
        let mut stack: Vec<&str> = Vec::new();
        let mut rest = svg;
        while let Some(i) = rest.find('<') {
            let text = &rest[..i];
            assert!(!text.contains('>'), "stray '>' in text: {text:?}");
            let after = &rest[i + 1..];
            let end = after.find('>').expect("unterminated tag");
            let tag = &after[..end];
            assert_eq!(tag.matches('"').count() % 2, 0, "unbalanced quotes: {tag}");
            if let Some(name) = tag.strip_prefix('/') {
                assert_eq!(stack.pop(), Some(name.trim()), "mismatched close tag");
            } else {
                let name = tag.split_whitespace().next().expect("empty tag");
                if !tag.ends_with('/') {
                    stack.push(name);
                }
            }
            rest = &after[end + 1..];
        }
        assert!(stack.is_empty(), "unclosed tags: {stack:?}");
        for (i, _) in svg.match_indices('&') {
            let tail = &svg[i..];
            assert!(
                ["&amp;", "&lt;", "&gt;", "&quot;", "&apos;"]
                    .iter()
                    .any(|e| tail.starts_with(e)),
                "bare ampersand near {:?}",
                &tail[..tail.len().min(12)]
            );
        }
    }

    fn attr(tag: &str, name: &str) -> f64 {
        let key = format!(" {name}=\"");
        let start = tag.find(&key).expect("attribute missing") + key.len();
        let len = tag[start..].find('"').expect("unterminated attribute");
        tag[start..start + len].parse().expect("not a number")
    }

    fn sine(n: usize, phase: f64) -> Vec<(f64, f64)> {
        (0..n)
            .map(|i| {
                let t = i as f64 * 0.1;
                (t, (t * 0.5 + phase).sin() * 10.0)
            })
            .collect()
    }

    fn close(a: &[f64], b: &[f64]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
    }

    fn assert_nice(ticks: &[f64], lo: f64, hi: f64) {
        assert!(ticks.len() >= 2, "too few ticks: {ticks:?}");
        let step = ticks[1] - ticks[0];
        for w in ticks.windows(2) {
            assert!(
                ((w[1] - w[0]) - step).abs() < step * 1e-9,
                "uneven: {ticks:?}"
            );
        }
        let k = step.log10().floor();
        let m = step / 10f64.powf(k);
        assert!(
            [1.0, 2.0, 2.5, 5.0].iter().any(|n| (m - n).abs() < 1e-9),
            "step {step} not nice"
        );
        assert!(ticks[0] >= lo - 1e-12 && *ticks.last().unwrap() <= hi + 1e-12);
    }

    #[test]
    fn ticks_unit_range() {
        let t = nice_ticks(0.0, 1.0, 6);
        assert!(close(&t, &[0.0, 0.2, 0.4, 0.6, 0.8, 1.0]), "{t:?}");
    }

    #[test]
    fn ticks_mixed_sign() {
        let t = nice_ticks(-3.7, 12.2, 6);
        assert!(close(&t, &[-2.5, 0.0, 2.5, 5.0, 7.5, 10.0]), "{t:?}");
        assert_nice(&t, -3.7, 12.2);
        let t = nice_ticks(-3.7, 12.2, 8);
        assert!(
            close(&t, &[-2.0, 0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0]),
            "{t:?}"
        );
    }

    #[test]
    fn ticks_small_scale() {
        let t = nice_ticks(0.0012, 0.0047, 6);
        assert!(
            close(&t, &[0.0015, 0.002, 0.0025, 0.003, 0.0035, 0.004, 0.0045]),
            "{t:?}"
        );
        let labels: Vec<String> = t.iter().map(|&v| format_tick(v, 0.0005)).collect();
        assert_eq!(labels[0], "0.0015");
        assert_eq!(labels[1], "0.0020");
        let t = nice_ticks(0.0, 1e-3, 6);
        assert_nice(&t, 0.0, 1e-3);
        assert!((5..=8).contains(&t.len()), "{t:?}");
    }

    #[test]
    fn ticks_degenerate_and_bad_input() {
        for v in [5.0, 0.0, -2.0, 1e-7, 1e9] {
            let t = nice_ticks(v, v, 6);
            assert!(t.len() >= 2, "{v}: {t:?}");
            assert!(t[0] < v && *t.last().unwrap() > v, "{v}: {t:?}");
            assert!(t.windows(2).all(|w| w[0] < w[1]));
        }
        assert!(close(&nice_ticks(1.0, 0.0, 6), &nice_ticks(0.0, 1.0, 6)));
        assert!(nice_ticks(f64::NAN, 1.0, 6).is_empty());
        assert!(nice_ticks(0.0, f64::INFINITY, 6).is_empty());
        assert!(nice_ticks(0.0, 1.0, 0).len() >= 2);
    }

    #[test]
    fn ticks_exact_decimals() {
        let t = nice_ticks(0.0, 0.9, 10);
        assert!(t.contains(&0.3), "{t:?}");
        assert!(t.contains(&0.7), "{t:?}");
    }

    #[test]
    fn tick_labels_have_no_float_noise() {
        assert_eq!(format_tick(0.1 + 0.2, 0.1), "0.3");
        assert_eq!(format_tick(-0.0, 0.5), "0.0");
        assert_eq!(format_tick(1e-17, 0.1), "0.0");
        assert_eq!(format_tick(7.5, 2.5), "7.5");
        assert_eq!(format_tick(10.0, 2.5), "10.0");
        assert_eq!(format_tick(300.0, 50.0), "300");
        assert_eq!(format_tick(3.0000000000000004e-5, 1e-5), "3e-5");
        assert_eq!(format_tick(2.5e7, 5e6), "2.5e7");
        let svg = Figure::new("noise")
            .panel(
                Panel::new("p", "x", "y")
                    .series(Series::line("s", vec![(0.1, 0.1 + 0.2), (0.7, 0.1 * 3.0)])),
            )
            .to_svg();
        assert!(!svg.contains("0000000"), "float noise in output");
        assert!(!svg.contains("9999999"), "float noise in output");
    }

    #[test]
    fn non_finite_points_split_polylines() {
        let pts = vec![
            (0.0, 0.0),
            (1.0, 1.0),
            (2.0, f64::NAN),
            (3.0, 0.0),
            (4.0, 2.0),
            (f64::INFINITY, 1.0),
            (5.0, f64::NEG_INFINITY),
            (6.0, 1.0),
            (7.0, 0.5),
        ];
        let svg = Figure::new("")
            .panel(Panel::new("nan", "t", "v").series(Series::line("a", pts)))
            .to_svg();
        assert_eq!(svg.matches("<polyline").count(), 3);
        for bad in ["NaN", "inf", "Infinity"] {
            assert!(!svg.contains(bad), "{bad} leaked into the SVG");
        }
        assert_well_formed(&svg);
    }

    #[test]
    fn isolated_point_is_drawn_as_dot() {
        let svg = Figure::new("")
            .panel(Panel::new("one", "t", "v").series(Series::line("a", vec![(1.0, 1.0)])))
            .to_svg();
        assert_eq!(svg.matches("<polyline").count(), 0);
        assert!(svg.contains("r=\"2\" fill=\"#0072B2\""));
        assert!(!svg.contains("no data"));
        assert_well_formed(&svg);
    }

    #[test]
    fn text_is_escaped() {
        let nasty = "a<b & \"c\" > 'd'";
        let svg = Figure::new(nasty)
            .panel(
                Panel::new(nasty, nasty, nasty)
                    .series(Series::line(nasty, vec![(0.0, 0.0), (1.0, 1.0)]).with_colour("red\"x"))
                    .vline(0.5, nasty)
                    .hline(0.5, nasty)
                    .circle(Circle::new(0.5, 0.5, 0.1).labelled(nasty)),
            )
            .to_svg();
        assert!(svg.contains("a&lt;b &amp; &quot;c&quot; &gt; &apos;d&apos;"));
        assert!(!svg.contains("a<b"));
        assert!(svg.contains("stroke=\"red&quot;x\""));
        assert_well_formed(&svg);
        let polar = polar_svg(nasty, nasty, &[PolarSeries::new(nasty, vec![(0.0, 1.0)])]);
        assert!(!polar.contains("a<b"));
        assert_well_formed(&polar);
    }

    #[test]
    fn output_is_deterministic() {
        let fig = || {
            Figure::new("roll")
                .panel(
                    Panel::new("roll", "t [s]", "roll [deg]")
                        .series(Series::line("mpc", sine(500, 0.0)))
                        .series(Series::line("pid", sine(500, 0.3)).dashed().with_markers())
                        .vline(10.0, "gust"),
                )
                .to_svg()
        };
        assert_eq!(fig(), fig());
        let polar = || {
            polar_svg(
                "p",
                "kn",
                &[PolarSeries::new("tws 10", vec![(40.0, 5.0), (90.0, 7.1)])],
            )
        };
        assert_eq!(polar(), polar());
    }

    #[test]
    fn svg_header_and_structure() {
        let svg = Figure::new("t").panel(Panel::new("a", "x", "y")).to_svg();
        assert!(svg.starts_with("<svg xmlns=\"http://www.w3.org/2000/svg\""));
        assert!(svg.contains("version=\"1.1\""));
        assert!(svg.trim_end().ends_with("</svg>"));
        assert_well_formed(&svg);
        let polar = polar_svg("t", "r", &[]);
        assert!(polar.starts_with("<svg xmlns=\"http://www.w3.org/2000/svg\""));
        assert_well_formed(&polar);
    }

    #[test]
    fn empty_panels_render_with_note() {
        let svg = Figure::new("empty")
            .panel(Panel::new("nothing", "x", "y"))
            .panel(Panel::new("empty series", "x", "y").series(Series::line("ghost", Vec::new())))
            .panel(Panel::new("all nan", "x", "y").series(Series::line("", vec![(f64::NAN, 1.0)])))
            .to_svg();
        assert_eq!(svg.matches(">no data</text>").count(), 3);
        assert!(svg.contains("ghost (no data)"));
        assert_eq!(svg.matches("id=\"clip-").count(), 3);
        assert!(!svg.contains("NaN"));
        assert_well_formed(&svg);
        let none = Figure::new("no panels").to_svg();
        assert_well_formed(&none);
    }

    #[test]
    fn degenerate_data_still_renders() {
        let svg = Figure::new("")
            .panel(
                Panel::new("flat", "t", "v")
                    .series(Series::line("c", vec![(0.0, 3.0), (5.0, 3.0)])),
            )
            .panel(
                Panel::new("point", "t", "v")
                    .series(Series::line("p", vec![(2.0, 2.0), (2.0, 2.0)])),
            )
            .panel(
                Panel::new("fixed", "t", "v")
                    .x_range(1.0, 1.0)
                    .y_range(f64::NAN, 2.0),
            )
            .to_svg();
        assert!(svg.matches("<polyline").count() >= 1);
        assert!(!svg.contains("NaN") && !svg.contains("inf"));
        assert_well_formed(&svg);
    }

    #[test]
    fn equal_aspect_makes_circles_round() {
        let panel = Panel::new("path", "x [m]", "y [m]")
            .series(Series::line("boat", vec![(0.0, 0.0), (100.0, 10.0)]))
            .circle(Circle::new(50.0, 5.0, 1.0).labelled("wp1"));
        let ellipse = |svg: &str| {
            let start = svg.find("<ellipse").expect("no ellipse");
            let tag = &svg[start..start + svg[start..].find("/>").unwrap()];
            (attr(tag, "rx"), attr(tag, "ry"))
        };
        let (rx, ry) = ellipse(&Figure::new("").panel(panel.clone().equal_aspect()).to_svg());
        assert!(rx > 1.0, "radius should be visible: {rx}");
        assert!((rx - ry).abs() <= 0.011, "not round: rx={rx} ry={ry}");
        let (rx, ry) = ellipse(&Figure::new("").panel(panel).to_svg());
        assert!(
            ry > 3.0 * rx,
            "without equal aspect y is stretched: rx={rx} ry={ry}"
        );
    }

    #[test]
    fn equal_aspect_scales_both_axes_alike() {
        let p = Panel::new("", "x", "y")
            .series(Series::line("a", vec![(0.0, 0.0), (10.0, 1.0)]))
            .equal_aspect();
        let (f, _, _) = layout_panel(&p, 0.0, 0.0, 640.0, 300.0);
        assert!((f.sx() - f.sy()).abs() < 1e-9 * f.sx());
        assert!(f.xr.0 <= 0.0 && f.xr.1 >= 10.0 && f.yr.0 <= 0.0 && f.yr.1 >= 1.0);
        let tall = Panel::new("", "x", "y")
            .series(Series::line("a", vec![(0.0, 0.0), (1.0, 10.0)]))
            .equal_aspect();
        let (f, _, _) = layout_panel(&tall, 0.0, 0.0, 640.0, 300.0);
        assert!((f.sx() - f.sy()).abs() < 1e-9 * f.sx());
        assert!(f.xr.1 - f.xr.0 > 10.0, "x should expand: {:?}", f.xr);
    }

    #[test]
    fn legend_lists_series_with_style() {
        let svg = Figure::new("")
            .panel(
                Panel::new("p", "x", "y")
                    .series(Series::line("mpc", sine(10, 0.0)))
                    .series(Series::line("pid", sine(10, 0.1)).dashed())
                    .series(Series::line("lqr", sine(10, 0.2)).dotted().with_markers())
                    .series(Series::line("", sine(10, 0.3))),
            )
            .to_svg();
        for name in [">mpc<", ">pid<", ">lqr<"] {
            assert_eq!(svg.matches(name).count(), 1, "{name}");
        }
        assert!(svg.contains(
            "stroke=\"#D55E00\" stroke-width=\"2\" fill=\"none\" stroke-dasharray=\"7 4\""
        ));
        assert!(svg.contains(
            "stroke=\"#009E73\" stroke-width=\"2\" fill=\"none\" stroke-dasharray=\"1.5 3\""
        ));
        // The unnamed fourth series is drawn but kept out of the legend.
        assert!(svg.contains("stroke=\"#CC79A7\" stroke-width=\"1.6\""));
        assert!(!svg.contains("stroke=\"#CC79A7\" stroke-width=\"2\""));
    }

    #[test]
    fn long_series_stay_small() {
        let n = 3000;
        let svg = Figure::new("long")
            .panel(
                Panel::new("roll", "t", "deg")
                    .series(Series::line("a", sine(n, 0.0)))
                    .series(Series::line("b", sine(n, 1.0)).dashed())
                    .series(Series::line("c", sine(n, 2.0)).dotted()),
            )
            .to_svg();
        assert_eq!(svg.matches("<polyline").count(), 3);
        assert!(svg.len() < 120_000, "output too large: {} bytes", svg.len());
        // A flat line of many points collapses to a handful of vertices.
        let flat: Vec<(f64, f64)> = (0..100_000).map(|i| (i as f64, 1.0)).collect();
        let svg = Figure::new("")
            .panel(Panel::new("", "", "").series(Series::line("f", flat)))
            .to_svg();
        assert!(
            svg.len() < 40_000,
            "flat line not thinned: {} bytes",
            svg.len()
        );
    }

    #[test]
    fn thinning_keeps_shape() {
        fn seg_dist(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let len2 = dx * dx + dy * dy;
            let t = if len2 > 0.0 {
                (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (p.0 - a.0 - t * dx).hypot(p.1 - a.1 - t * dy)
        }
        // Deterministic pseudo-noise on a sine, plus a path that doubles back.
        let mut seed = 12345u64;
        let mut noise = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as f64 / (1u64 << 31) as f64 - 0.5
        };
        let mut input: Vec<(f64, f64)> = (0..5000)
            .map(|i| {
                (
                    i as f64 * 0.11,
                    100.0 + 40.0 * (i as f64 * 0.01).sin() + noise(),
                )
            })
            .collect();
        input.extend((0..200).map(|i| (550.0 - i as f64 * 0.7, 50.0)));
        let segs = pixel_segments(input.iter().map(|&q| Some(q)), SIMPLIFY_PX);
        assert_eq!(segs.len(), 1);
        let kept = &segs[0];
        assert!(kept.len() < input.len(), "nothing dropped");
        assert_eq!(kept.first(), input.first());
        assert_eq!(kept.last(), input.last());
        // Kept points appear in input order, and every input point lies
        // close to the part of the polyline between its kept neighbours.
        let mut j = 0;
        for &p in &input {
            while j + 1 < kept.len() && kept[j] != p && seg_dist(p, kept[j], kept[j + 1]) > 0.45 {
                j += 1;
            }
            let d = if kept[j] == p {
                0.0
            } else {
                seg_dist(p, kept[j], kept[(j + 1).min(kept.len() - 1)])
            };
            assert!(d <= 0.45, "point {p:?} is {d} px from the drawn line");
        }
        let flat: Vec<Option<(f64, f64)>> = (0..1000).map(|i| Some((i as f64, 5.0))).collect();
        assert_eq!(pixel_segments(flat.into_iter(), SIMPLIFY_PX)[0].len(), 2);
    }

    #[test]
    fn coordinates_use_two_decimals() {
        let svg = Figure::new("")
            .panel(Panel::new("", "", "").series(Series::line(
                "a",
                vec![(0.0, 0.0), (1.0 / 3.0, 2.0 / 3.0), (1.0, 1.0)],
            )))
            .to_svg();
        let start = svg.find("points=\"").unwrap() + 8;
        let pts = &svg[start..start + svg[start..].find('"').unwrap()];
        for num in pts.split([' ', ',']) {
            let decimals = num.split_once('.').map_or(0, |(_, d)| d.len());
            assert!(decimals <= 2, "{num}");
        }
    }

    #[test]
    fn grid_layout_sizes_figure() {
        let fig = Figure::new("grid")
            .columns(2)
            .size(400.0, 250.0)
            .panel(Panel::new("a", "", ""))
            .panel(Panel::new("b", "", ""))
            .panel(Panel::new("c", "", ""));
        let svg = fig.to_svg();
        assert!(
            svg.contains("width=\"800\" height=\"540\""),
            "{}",
            &svg[..200]
        );
    }

    #[test]
    fn polar_one_polyline_per_series() {
        let curve = |k: f64| -> Vec<(f64, f64)> {
            (0..=18)
                .map(|i| (i as f64 * 10.0, k * (i as f64 * 10.0).to_radians().sin()))
                .collect()
        };
        let series = [
            PolarSeries::new("6 kn", curve(4.0)),
            PolarSeries::new("10 kn", curve(6.0)),
            PolarSeries::new("16 kn", curve(7.5)),
        ];
        let svg = polar_svg("Polar", "boat speed [kn]", &series);
        assert_eq!(svg.matches("<polyline").count(), 3);
        assert!(svg.contains(">90\u{b0}<") && svg.contains(">180\u{b0}<"));
        // Starboard-only data gets a half diagram without port spokes.
        assert!(!svg.contains(">270\u{b0}<"));
        assert!(svg.contains("radius: boat speed [kn]"));
        assert!(svg.contains(">16 kn<"));
        assert_well_formed(&svg);
    }

    #[test]
    fn polar_full_circle_closes_curve() {
        let pts: Vec<(f64, f64)> = (0..36).map(|i| (i as f64 * 10.0, 5.0)).collect();
        let svg = polar_svg("", "r", &[PolarSeries::new("ring", pts)]);
        assert!(svg.contains(">270\u{b0}<") && svg.contains(">90\u{b0}<"));
        let start = svg.find("<polyline points=\"").unwrap() + 18;
        let pts = &svg[start..start + svg[start..].find('"').unwrap()];
        let coords: Vec<&str> = pts.split(' ').collect();
        assert_eq!(
            coords.first(),
            coords.last(),
            "full polar curve should close"
        );
        assert_eq!(coords.len(), 37);
    }

    #[test]
    fn polar_port_side_and_gaps() {
        let svg = polar_svg(
            "",
            "",
            &[PolarSeries::new(
                "port",
                vec![
                    (200.0, 3.0),
                    (250.0, 4.0),
                    (f64::NAN, 1.0),
                    (300.0, -1.0),
                    (320.0, 3.0),
                    (340.0, 2.0),
                ],
            )],
        );
        assert!(svg.contains(">270\u{b0}<") && !svg.contains(">90\u{b0}<"));
        assert_eq!(svg.matches("<polyline").count(), 2);
        assert!(!svg.contains("NaN"));
        assert_well_formed(&svg);
        let empty = polar_svg("none", "kn", &[PolarSeries::new("x", Vec::new())]);
        assert!(empty.contains(">no data</text>") && empty.contains("x (no data)"));
        assert_well_formed(&empty);
    }

    #[test]
    fn polar_dots_and_rings_are_marks_without_lines() {
        let curve = PolarSeries::new("model", vec![(30.0, 1.0), (90.0, 2.0), (150.0, 1.5)]);
        let best = PolarSeries::new("", vec![(45.0, 1.4), (160.0, 1.5)])
            .dots()
            .with_colour("#123456");
        let sailed = PolarSeries::new("sailed", vec![(90.0, 1.8)]).rings();
        let svg = polar_svg("p", "m/s", &[curve, best, sailed]);
        assert_eq!(
            svg.matches("<polyline").count(),
            1,
            "only the curve is a line"
        );
        // Two dots in the chosen colour; one ring on the plot and one in the legend, in the
        // palette colour of the third series.
        assert_eq!(svg.matches("fill=\"#123456\"").count(), 2);
        let ring = format!("fill=\"#ffffff\" stroke=\"{}\"", PALETTE[2]);
        assert_eq!(svg.matches(&ring).count(), 2);
        // The unnamed dots stay out of the legend, and the rings' legend entry has no line.
        assert!(svg.contains(">sailed</text>") && !svg.contains(">p (no data)"));
        assert!(!svg.contains(&format!("stroke=\"{}\" stroke-width=\"2\"", PALETTE[2])));
        assert_well_formed(&svg);
    }
}
