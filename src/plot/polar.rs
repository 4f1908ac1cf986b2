//! The polar chart: [`PolarSeries`] (angle, radius) drawn over rings and spokes, angle 0 at
//! the top and clockwise, on a half circle when all data lie on one side.

use std::fmt::{self, Write as _};

use super::axis::{format_tick, ticks_with_step};
use super::legend::{legend_width, write_legend, write_mark, LegendEntry, Mark};
use super::series::{colour_or_palette, pixel_segments, write_segments};
use super::svg::{esc, svg_open, Px};
use super::{FIG_TITLE_H, SIMPLIFY_PX};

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

/// Which part of the circle the diagram shows.
#[derive(Clone, Copy, PartialEq)]
enum Half {
    Full,
    Right,
    Left,
}

const POLAR_R: f64 = 210.0;
const POLAR_PAD: f64 = 48.0;
const POLAR_CAPTION_H: f64 = 30.0;
/// Angles this close to 0 or 180 deg count as on neither side.
const SIDE_EPS: f64 = 1e-9;

fn polar_valid(a: f64, r: f64) -> bool {
    a.is_finite() && r.is_finite() && r >= 0.0
}

/// Whether angle `a` (deg) is strictly on the right (starboard) side; else on the left.
fn on_side(a: f64, right: bool) -> bool {
    let a = a.rem_euclid(360.0);
    if right {
        a > SIDE_EPS && a < 180.0 - SIDE_EPS
    } else {
        a > 180.0 + SIDE_EPS && a < 360.0 - SIDE_EPS
    }
}

/// Where everything of a polar diagram goes, px.
struct PolarLayout {
    half: Half,
    /// Ring radii in data units, the last one the outer edge.
    rings: Vec<f64>,
    /// Step between rings, for their labels.
    step: f64,
    /// Pixels per data unit of radius.
    scale: f64,
    cx: f64,
    cy: f64,
    /// Top of the diagram below the title.
    top: f64,
    diagram_w: f64,
    /// Whether any point can be drawn.
    any: bool,
}

impl PolarLayout {
    fn new(title: &str, series: &[PolarSeries]) -> Self {
        let mut rmax: f64 = 0.0;
        let (mut right, mut left, mut any) = (false, false, false);
        for &(a, r) in series.iter().flat_map(|s| &s.points) {
            if polar_valid(a, r) {
                any = true;
                rmax = rmax.max(r);
                right |= on_side(a, true);
                left |= on_side(a, false);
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
        let (r, pad) = (POLAR_R, POLAR_PAD);
        let (diagram_w, cx) = match half {
            Half::Full => (2.0 * r + 2.0 * pad, pad + r),
            Half::Right => (r + 2.0 * pad, pad),
            Half::Left => (r + 2.0 * pad, pad + r),
        };
        let top = if title.is_empty() { 8.0 } else { FIG_TITLE_H };
        PolarLayout {
            half,
            rings,
            step,
            scale: POLAR_R / outer,
            cx,
            cy: top + pad + r,
            top,
            diagram_w,
            any,
        }
    }

    /// The pixel position of angle `deg` at `rad` px from the centre.
    fn pos(&self, deg: f64, rad: f64) -> (f64, f64) {
        let t = deg.to_radians();
        (self.cx + rad * t.sin(), self.cy - rad * t.cos())
    }

    /// Spoke angles, deg: every 30 on the side(s) shown.
    fn spokes(&self) -> Vec<f64> {
        match self.half {
            Half::Full => (0..12).map(|k| k as f64 * 30.0).collect(),
            Half::Right => (0..=6).map(|k| k as f64 * 30.0).collect(),
            Half::Left => (6..=12).map(|k| k as f64 * 30.0).collect(),
        }
    }
}

fn write_polar(
    out: &mut String,
    title: &str,
    radial_label: &str,
    series: &[PolarSeries],
) -> fmt::Result {
    let l = PolarLayout::new(title, series);
    let entries = polar_legend(series);
    let legend_w = if entries.is_empty() {
        0.0
    } else {
        legend_width(&entries) + 12.0
    };
    let width = l.diagram_w + legend_w;
    let height = l.cy + POLAR_R + POLAR_PAD + POLAR_CAPTION_H;
    svg_open(out, width, height)?;
    if !title.is_empty() {
        writeln!(
            out,
            "<text x=\"{}\" y=\"26\" font-size=\"16\" font-weight=\"bold\" text-anchor=\"middle\" fill=\"#222\">{}</text>",
            Px(width / 2.0),
            esc(title)
        )?;
    }
    write_polar_grid(out, &l)?;
    write_polar_labels(out, &l)?;
    out.push_str("<g fill=\"none\" stroke-width=\"1.8\" stroke-linejoin=\"round\">\n");
    for (i, p) in series.iter().enumerate() {
        write_polar_series(out, &l, p, &colour_or_palette(&p.colour, i))?;
    }
    out.push_str("</g>\n");
    if !l.any {
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" font-size=\"14\" text-anchor=\"middle\" fill=\"#888\">no data</text>",
            Px(match l.half {
                Half::Full => l.cx,
                Half::Right => l.cx + POLAR_R / 2.0,
                Half::Left => l.cx - POLAR_R / 2.0,
            }),
            Px(l.cy)
        )?;
    }
    if !radial_label.is_empty() {
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" font-size=\"12\" text-anchor=\"middle\" fill=\"#222\">radius: {}</text>",
            Px(l.diagram_w / 2.0),
            Px(height - 14.0),
            esc(radial_label)
        )?;
    }
    write_legend(out, &entries, l.diagram_w, l.top + 8.0)?;
    out.push_str("</svg>\n");
    Ok(())
}

/// One legend line per named series, showing its line or its mark.
fn polar_legend(series: &[PolarSeries]) -> Vec<LegendEntry> {
    series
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
        .collect()
}

/// Rings and spokes as one path. Rings are full circles, or half arcs drawn clockwise
/// (sweep 1) on the right.
fn write_polar_grid(out: &mut String, l: &PolarLayout) -> fmt::Result {
    let (cx, cy) = (l.cx, l.cy);
    let mut d = String::new();
    for &v in &l.rings {
        let rr = v * l.scale;
        match l.half {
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
                u8::from(l.half == Half::Right),
                Px(cx),
                Px(cy + rr),
                rr = Px(rr)
            )?,
        }
    }
    for a in l.spokes() {
        let (x, y) = l.pos(a, POLAR_R);
        write!(d, "M{} {}L{} {}", Px(cx), Px(cy), Px(x), Px(y))?;
    }
    writeln!(
        out,
        "<path d=\"{d}\" stroke=\"#d4d4d4\" stroke-width=\"1\" fill=\"none\"/>"
    )
}

/// Degree labels beyond the spokes' ends and radius labels along the vertical.
fn write_polar_labels(out: &mut String, l: &PolarLayout) -> fmt::Result {
    out.push_str("<g font-size=\"11\" fill=\"#333\">\n");
    for a in l.spokes() {
        let (x, y) = l.pos(a, POLAR_R + 14.0);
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
    for &v in &l.rings {
        let y = l.cy - v * l.scale;
        let (x, anchor, dy) = match l.half {
            Half::Right => (l.cx - 5.0, "end", 4.0),
            Half::Left => (l.cx + 5.0, "start", 4.0),
            Half::Full => (l.cx + 4.0, "start", -3.0),
        };
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"{anchor}\">{}</text>",
            Px(x),
            Px(y + dy),
            format_tick(v, l.step)
        )?;
    }
    out.push_str("</g>\n");
    Ok(())
}

/// One series: its marks, or its line (closed when it goes all the way round).
fn write_polar_series(
    out: &mut String,
    l: &PolarLayout,
    p: &PolarSeries,
    colour: &str,
) -> fmt::Result {
    if p.style != PolarStyle::Line {
        let mark = if p.style == PolarStyle::Dots {
            Mark::Dot
        } else {
            Mark::Ring
        };
        for &(a, rad) in &p.points {
            if polar_valid(a, rad) {
                let (x, y) = l.pos(a, rad * l.scale);
                write_mark(out, mark, x, y, 3.2, colour)?;
            }
        }
        return Ok(());
    }
    let mapped = p.points.iter().map(|&(a, rad)| {
        if polar_valid(a, rad) {
            Some(l.pos(a, rad * l.scale))
        } else {
            None
        }
    });
    let mut segs = pixel_segments(mapped, SIMPLIFY_PX);
    let covers_both = p.points.iter().any(|&(a, _)| on_side(a, true))
        && p.points.iter().any(|&(a, _)| on_side(a, false));
    // A curve that goes all the way round is a closed outline; anything
    // else (a half polar, or one with gaps) stays open.
    let closable =
        covers_both && segs.len() == 1 && segs[0].len() >= 3 && segs[0].first() != segs[0].last();
    if closable {
        let first = segs[0][0];
        segs[0].push(first);
    }
    if segs.is_empty() {
        return Ok(());
    }
    writeln!(out, "<g stroke=\"{colour}\">")?;
    write_segments(out, &segs, colour)?;
    out.push_str("</g>\n");
    Ok(())
}
