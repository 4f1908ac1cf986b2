//! The legend box: one sample line or mark and one name per entry, shared by both chart kinds.

use std::fmt::{self, Write as _};

use super::svg::{esc, text_w, Px};

/// One line of a legend.
pub(super) struct LegendEntry {
    pub(super) name: String,
    pub(super) colour: String,
    pub(super) dash: &'static str,
    /// False for a series drawn as marks only.
    pub(super) line: bool,
    pub(super) mark: Mark,
}

/// The mark a legend entry shows on its sample.
#[derive(Clone, Copy, PartialEq)]
pub(super) enum Mark {
    None,
    Dot,
    Ring,
}

/// A dot or ring of radius `r` at (x, y) in `colour`.
pub(super) fn write_mark(
    out: &mut String,
    mark: Mark,
    x: f64,
    y: f64,
    r: f64,
    colour: &str,
) -> fmt::Result {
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

pub(super) fn legend_width(entries: &[LegendEntry]) -> f64 {
    let tw = entries
        .iter()
        .map(|e| text_w(&e.name, LEGEND_FONT))
        .fold(0.0, f64::max);
    8.0 + LEGEND_SAMPLE + 6.0 + tw + 8.0
}

pub(super) fn write_legend(
    out: &mut String,
    entries: &[LegendEntry],
    bx: f64,
    by: f64,
) -> fmt::Result {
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
