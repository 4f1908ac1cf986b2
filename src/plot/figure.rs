//! The x/y chart: [`Panel`] (axes with series, circles and marker lines) and [`Figure`] (a
//! titled grid of panels), and how a panel's axes are laid out. Drawing a panel is in `panel.rs`.

use std::fmt::{self, Write as _};

use super::axis::{auto_range, equalise, include, sane_range, Bounds, Frame, Ticks};
use super::panel::{write_panel, Slot};
use super::series::{Circle, Series};
use super::svg::{esc, sane_size, svg_open, Px};
use super::{FIG_TITLE_H, PANEL_BOTTOM, PANEL_RIGHT, PANEL_TOP};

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
            write_panel(out, p, i, Slot { ox, oy, pw, ph })?;
        }
        out.push_str("</svg>\n");
        Ok(())
    }
}

pub(super) fn data_bounds(p: &Panel) -> (Bounds, Bounds) {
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

pub(super) fn layout_panel(p: &Panel, ox: f64, oy: f64, pw: f64, ph: f64) -> (Frame, Ticks, Ticks) {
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
