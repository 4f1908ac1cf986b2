//! The SVG text itself: pixel numbers with at most two decimals, escaping, text width
//! estimates and the document head every chart starts with.

use std::fmt::{self, Write as _};

use super::{CHAR_W, FONT_FAMILY, PX_LIMIT};

/// A pixel coordinate printed with at most two decimals.
pub(super) struct Px(pub(super) f64);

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

pub(super) fn trim_zeros(s: &str) -> &str {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        s
    }
}

pub(super) fn strip_negative_zero(mut s: String) -> String {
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
pub(super) fn decimals_for(x: f64) -> usize {
    let x = x.abs();
    for d in 0..12 {
        let scaled = x * 10f64.powi(d as i32);
        if (scaled - scaled.round()).abs() <= 1e-6 * scaled.max(1.0) {
            return d;
        }
    }
    12
}

pub(super) fn format_number(v: f64) -> String {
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
pub(super) fn esc(s: &str) -> String {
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

pub(super) fn text_w(s: &str, font_size: f64) -> f64 {
    s.chars().count() as f64 * font_size * CHAR_W
}

pub(super) fn sane_size(v: f64, default: f64, min: f64) -> f64 {
    if !v.is_finite() {
        return default;
    }
    v.max(min)
}

pub(super) fn svg_open(out: &mut String, width: f64, height: f64) -> fmt::Result {
    let (w, h) = (Px(width.ceil()), Px(height.ceil()));
    writeln!(
        out,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"{FONT_FAMILY}\">"
    )?;
    // Transparent SVGs are unreadable on dark themes (e.g. GitHub dark mode).
    out.push_str("<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n");
    Ok(())
}
