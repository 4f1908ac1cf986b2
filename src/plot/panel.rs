//! Drawing one panel of a [`Figure`]: grid, guides (marker lines and circles), the series
//! clipped to the plot area, the frame, labels and the legend, in the order SVG paints them.

use std::fmt::{self, Write as _};

use super::axis::{Frame, Ticks};
use super::figure::{layout_panel, Panel};
use super::legend::{legend_width, write_legend, LegendEntry, Mark};
use super::series::{dist2, pixel_segments, series_colour, write_segments, Series};
use super::svg::{esc, Px};
use super::{MARKER_STEP_PX, SIMPLIFY_PX};

/// Where a panel sits in its figure: top-left corner and size, px.
#[derive(Debug, Clone, Copy)]
pub(super) struct Slot {
    pub(super) ox: f64,
    pub(super) oy: f64,
    pub(super) pw: f64,
    pub(super) ph: f64,
}

/// Writes panel `idx` of a figure into `slot`.
pub(super) fn write_panel(out: &mut String, p: &Panel, idx: usize, slot: Slot) -> fmt::Result {
    let (f, xt, yt) = layout_panel(p, slot.ox, slot.oy, slot.pw, slot.ph);
    writeln!(out, "<g id=\"panel-{idx}\">")?;
    writeln!(
        out,
        "<defs><clipPath id=\"clip-{idx}\"><rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\"/></clipPath></defs>",
        Px(f.x0),
        Px(f.y0),
        Px(f.w),
        Px(f.h)
    )?;
    let (grid, marks) = grid_and_marks(&f, &xt, &yt)?;
    if !grid.is_empty() {
        writeln!(
            out,
            "<path d=\"{grid}\" stroke=\"#e3e3e3\" stroke-width=\"1\" fill=\"none\"/>"
        )?;
    }
    writeln!(out, "<g clip-path=\"url(#clip-{idx})\">")?;
    write_guides(out, p, &f)?;
    let any_data = write_all_series(out, p, &f)?;
    out.push_str("</g>\n");
    writeln!(
        out,
        "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#444\" stroke-width=\"1\"/>",
        Px(f.x0),
        Px(f.y0),
        Px(f.w),
        Px(f.h)
    )?;
    if !marks.is_empty() {
        writeln!(
            out,
            "<path d=\"{marks}\" stroke=\"#444\" stroke-width=\"1\" fill=\"none\"/>"
        )?;
    }
    write_guide_labels(out, p, &f)?;
    write_tick_labels(out, &f, &xt, &yt)?;
    write_titles(out, p, &f, slot, any_data)?;
    let entries = legend_entries(p, &f);
    let lw = legend_width(&entries);
    let (x0, x1) = (f.x0, f.x0 + f.w);
    write_legend(out, &entries, (x1 - lw - 8.0).max(x0 + 4.0), f.y0 + 8.0)?;
    out.push_str("</g>\n");
    Ok(())
}

/// The grid lines and the tick marks, as one path each (it keeps the file small).
fn grid_and_marks(f: &Frame, xt: &Ticks, yt: &Ticks) -> Result<(String, String), fmt::Error> {
    let (x0, y0, x1, y1) = (f.x0, f.y0, f.x0 + f.w, f.y0 + f.h);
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
    Ok((grid, marks))
}

/// The dashed marker lines and circles, inside the clip.
fn write_guides(out: &mut String, p: &Panel, f: &Frame) -> fmt::Result {
    let (x0, y0, x1, y1) = (f.x0, f.y0, f.x0 + f.w, f.y0 + f.h);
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
    Ok(())
}

/// Every series' line (and markers); whether any had a point to draw.
fn write_all_series(out: &mut String, p: &Panel, f: &Frame) -> Result<bool, fmt::Error> {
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
            write_markers(out, s, f, &colour)?;
        }
    }
    Ok(any_data)
}

/// A series' point markers, skipping those that would overlap the last one drawn.
fn write_markers(out: &mut String, s: &Series, f: &Frame, colour: &str) -> fmt::Result {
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
    Ok(())
}

/// Labels of marker lines and circles. They sit outside the clip so that they stay whole
/// even where they poke out of the plot area.
fn write_guide_labels(out: &mut String, p: &Panel, f: &Frame) -> fmt::Result {
    let (x0, x1, y1) = (f.x0, f.x0 + f.w, f.y0 + f.h);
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
    Ok(())
}

/// The numbers at the ticks, below the x axis and left of the y axis.
fn write_tick_labels(out: &mut String, f: &Frame, xt: &Ticks, yt: &Ticks) -> fmt::Result {
    out.push_str("<g font-size=\"11\" fill=\"#333\" text-anchor=\"middle\">\n");
    for (v, l) in xt.values.iter().zip(&xt.labels) {
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\">{l}</text>",
            Px(f.px(*v)),
            Px(f.y0 + f.h + 17.0)
        )?;
    }
    out.push_str("</g>\n<g font-size=\"11\" fill=\"#333\" text-anchor=\"end\">\n");
    for (v, l) in yt.values.iter().zip(&yt.labels) {
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\">{l}</text>",
            Px(f.x0 - 7.0),
            Px(f.py(*v) + 4.0)
        )?;
    }
    out.push_str("</g>\n");
    Ok(())
}

/// Axis labels, the panel title, and "no data" over an empty panel.
fn write_titles(out: &mut String, p: &Panel, f: &Frame, slot: Slot, any_data: bool) -> fmt::Result {
    let mid_x = f.x0 + f.w / 2.0;
    if !p.x_label.is_empty() {
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" font-size=\"12\" text-anchor=\"middle\" fill=\"#222\">{}</text>",
            Px(mid_x),
            Px(slot.oy + slot.ph - 10.0),
            esc(&p.x_label)
        )?;
    }
    if !p.y_label.is_empty() {
        let (ax, ay) = (slot.ox + 20.0, f.y0 + f.h / 2.0);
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
            Px(mid_x),
            Px(slot.oy + 20.0),
            esc(&p.title)
        )?;
    }
    if !any_data && p.circles.is_empty() {
        writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" font-size=\"14\" text-anchor=\"middle\" fill=\"#888\">no data</text>",
            Px(mid_x),
            Px(f.y0 + f.h / 2.0)
        )?;
    }
    Ok(())
}

/// One legend line per named series; a series with nothing to draw says so.
fn legend_entries(p: &Panel, f: &Frame) -> Vec<LegendEntry> {
    p.series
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
        .collect()
}
