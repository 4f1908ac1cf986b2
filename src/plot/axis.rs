//! Axes: ranges fitted to the data, "nice" ticks and their labels, and the frame that maps
//! data coordinates to the pixels of a plot area.

use super::svg::{decimals_for, format_number, strip_negative_zero, text_w, trim_zeros};
use super::PX_LIMIT;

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

/// Widens an empty or vanishingly small range so it can be scaled.
pub(super) fn widen(lo: f64, hi: f64) -> (f64, f64) {
    let scale = lo.abs().max(hi.abs());
    if hi - lo > scale * 1e-9 && hi > lo {
        return (lo, hi);
    }
    let mid = 0.5 * (lo + hi);
    let half = if mid != 0.0 { mid.abs() * 0.1 } else { 1.0 };
    (mid - half, mid + half)
}

pub(super) fn sane_range(a: f64, b: f64) -> Option<(f64, f64)> {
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

pub(super) fn ticks_with_step(min: f64, max: f64, target: usize) -> (Vec<f64>, f64) {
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

/// Data extent on one axis, if there is any finite data.
pub(super) type Bounds = Option<(f64, f64)>;

pub(super) fn include(b: &mut Option<(f64, f64)>, v: f64) {
    if v.is_finite() {
        *b = Some(match *b {
            None => (v, v),
            Some((lo, hi)) => (lo.min(v), hi.max(v)),
        });
    }
}

pub(super) fn auto_range(b: Option<(f64, f64)>) -> (f64, f64) {
    match b {
        None => (0.0, 1.0),
        Some((lo, hi)) => {
            let (lo, hi) = widen(lo, hi);
            let pad = (hi - lo) * 0.04;
            (lo - pad, hi + pad)
        }
    }
}

/// Maps data coordinates to the pixel rectangle of a panel's plot area.
pub(super) struct Frame {
    pub(super) x0: f64,
    pub(super) y0: f64,
    pub(super) w: f64,
    pub(super) h: f64,
    pub(super) xr: (f64, f64),
    pub(super) yr: (f64, f64),
}

impl Frame {
    pub(super) fn sx(&self) -> f64 {
        self.w / (self.xr.1 - self.xr.0)
    }

    pub(super) fn sy(&self) -> f64 {
        self.h / (self.yr.1 - self.yr.0)
    }

    pub(super) fn px(&self, x: f64) -> f64 {
        (self.x0 + (x - self.xr.0) * self.sx()).clamp(-PX_LIMIT, PX_LIMIT)
    }

    pub(super) fn py(&self, y: f64) -> f64 {
        (self.y0 + self.h - (y - self.yr.0) * self.sy()).clamp(-PX_LIMIT, PX_LIMIT)
    }

    pub(super) fn map(&self, (x, y): (f64, f64)) -> Option<(f64, f64)> {
        if x.is_finite() && y.is_finite() {
            Some((self.px(x), self.py(y)))
        } else {
            None
        }
    }
}

pub(super) struct Ticks {
    pub(super) values: Vec<f64>,
    pub(super) labels: Vec<String>,
}

impl Ticks {
    pub(super) fn new(r: (f64, f64), target: usize) -> Self {
        let (values, step) = ticks_with_step(r.0, r.1, target);
        let labels = values.iter().map(|&v| format_tick(v, step)).collect();
        Ticks { values, labels }
    }

    pub(super) fn max_w(&self, font_size: f64) -> f64 {
        self.labels
            .iter()
            .map(|l| text_w(l, font_size))
            .fold(0.0, f64::max)
    }
}

/// Expands the range with more pixels per unit so both axes share one scale.
pub(super) fn equalise(xr: (f64, f64), yr: (f64, f64), w: f64, h: f64) -> ((f64, f64), (f64, f64)) {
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
