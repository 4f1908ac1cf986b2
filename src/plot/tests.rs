//! The plot module's tests: well-formed SVG, ticks and their labels, thinning, layout, the
//! legend and the polar diagram.

use super::figure::layout_panel;
use super::series::pixel_segments;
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
        .panel(Panel::new("flat", "t", "v").series(Series::line("c", vec![(0.0, 3.0), (5.0, 3.0)])))
        .panel(
            Panel::new("point", "t", "v").series(Series::line("p", vec![(2.0, 2.0), (2.0, 2.0)])),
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
    assert!(svg
        .contains("stroke=\"#D55E00\" stroke-width=\"2\" fill=\"none\" stroke-dasharray=\"7 4\""));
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
