use super::axes::{fmt_linear, superscript};
use super::*;

#[test]
fn a_log_axis_can_label_every_other_decade() {
    // a little wider than 1e-3..1, so that all four decades are ticks
    let ax = Axis {
        lo: 9e-4,
        hi: 1.1,
        log: true,
    };
    let ticks = ax.key_points(10);
    for d in [1e-3, 1e-2, 1e-1, 1.0] {
        assert!(
            ticks.iter().any(|t| (t / d - 1.0).abs() < 1e-9),
            "{ticks:?}"
        );
    }
    let decades = |every: usize| -> Vec<String> {
        let f = ax.formatter(10, every);
        [1e-3, 1e-2, 1e-1, 1.0].iter().map(f).collect()
    };
    // every decade, then every other one and every third, counted from the top
    assert_eq!(decades(1), ["10⁻³", "10⁻²", "10⁻¹", "10⁰"]);
    assert_eq!(decades(2), ["", "10⁻²", "", "10⁰"]);
    assert_eq!(decades(3), ["10⁻³", "", "", "10⁰"]);
}

#[test]
fn the_legend_box_is_measured_in_the_figures_font() {
    // a wider label gives a wider box; more labels a taller one; scale 2 doubles it (to a pixel)
    let (w1, h1) = legend_box(&["a"], 1.0).unwrap();
    let (w2, h2) = legend_box(&["a much wider label"], 1.0).unwrap();
    let (_, h3) = legend_box(&["a", "b", "c"], 1.0).unwrap();
    let (w4, h4) = legend_box(&["a much wider label"], 2.0).unwrap();
    assert!(w2 > w1 + 100.0, "{w1} {w2}");
    assert_eq!(h1, h2);
    assert!(h3 > h1 + 2.0 * 16.0, "{h1} {h3}");
    assert!(
        (w4 - 2.0 * w2).abs() <= 3.0 && (h4 - 2.0 * h2).abs() <= 3.0,
        "{w4} {h4}"
    );
}

fn scene_panel(n: usize) -> Panel {
    let mut disks = Vec::new();
    for i in 0..n {
        let col = i % 20;
        let row = i / 20;
        disks.push(Disk {
            x: col as f64 * 1.0 + if row % 2 == 1 { 0.5 } else { 0.0 },
            y: row as f64 * 0.87,
            r: 0.45 + 0.05 * ((i * 7 % 5) as f64 / 4.0),
            color: PALETTE[i % 3],
        });
    }
    let segments = vec![
        Segment {
            x0: -1.0,
            y0: -0.6,
            x1: 20.5,
            y1: -0.6,
            width: 3.0,
            color: Color(0, 0, 0),
        },
        Segment {
            x0: -1.0,
            y0: -0.6,
            x1: -1.0,
            y1: 9.0,
            width: 3.0,
            color: Color(0, 0, 0),
        },
        Segment {
            x0: 2.0,
            y0: 1.0,
            x1: 8.0,
            y1: 5.0,
            width: 1.5,
            color: Color(213, 94, 0),
        },
    ];
    let mut p = Panel::new(
        "Scene: 200 grains",
        "x / d",
        "y / d",
        Content::Scene {
            disks,
            segments,
            legend: vec![
                ("small".into(), PALETTE[0]),
                ("medium".into(), PALETTE[1]),
                ("large".into(), PALETTE[2]),
            ],
        },
    );
    p.legend = Some(Corner::UpperRight);
    p
}

/// A 2×2 figure with every feature.
pub(crate) fn demo_figure() -> Figure {
    let xs: Vec<f64> = (0..12).map(|i| 0.05 + i as f64 * 0.05).collect();
    let pts: Vec<(f64, f64)> = xs.iter().map(|&x| (x, 0.3 + 2.0 * x * x)).collect();
    let errs: Vec<f64> = xs.iter().map(|&x| 0.03 + 0.1 * x).collect();
    let mut pts_nan = pts.clone();
    pts_nan[3] = (f64::NAN, 1.0);
    pts_nan[7] = (0.4, f64::INFINITY);
    let line: Vec<(f64, f64)> = (0..=60)
        .map(|i| {
            let x = i as f64 * 0.01;
            (x, 0.3 + 2.0 * x * x)
        })
        .collect();
    let fit_lo: Vec<(f64, f64)> = line.iter().map(|&(x, y)| (x, y * 0.85)).collect();
    let loglog: Vec<(f64, f64)> = (0..20)
        .map(|i| {
            let t = 10f64.powf(-2.0 + i as f64 * 0.2);
            (t, 3.0 * t.powf(1.5))
        })
        .collect();
    let mut inset = Panel::new(
        "",
        "t",
        "⟨Δx²⟩",
        Content::Series(vec![
            Series::new(
                "",
                Style::MarkersAndLine {
                    color: PALETTE[2],
                    shape: Shape::Square,
                },
                loglog,
            ),
            Series::new(
                "",
                Style::Line {
                    color: PALETTE[6],
                    dashed: true,
                },
                vec![(0.01, 0.003), (100.0, 3000.0)],
            ),
        ]),
    );
    inset.x_log = true;
    inset.y_log = true;
    let mut p1 = Panel::new(
        "Flow rate vs packing fraction",
        "packing fraction φ",
        "flow rate Q / (ρ√g d^5/2)",
        Content::Series(vec![
            Series::new(
                "DEM (μ = 0.5)",
                Style::Markers {
                    color: PALETTE[0],
                    shape: Shape::Circle,
                },
                pts_nan,
            )
            .with_y_err(errs.clone()),
            Series::new(
                "Beverloo fit",
                Style::Line {
                    color: PALETTE[1],
                    dashed: false,
                },
                line,
            ),
            Series::new(
                "lower bound σ²",
                Style::Line {
                    color: PALETTE[3],
                    dashed: true,
                },
                fit_lo,
            ),
        ]),
    );
    p1.legend = Some(Corner::LowerRight);
    p1.inset = Some(Box::new(inset));
    p1.inset_corner = Corner::UpperLeft;

    let hist: Vec<(f64, f64)> = (0..25)
        .map(|i| {
            let x = -3.0 + (i as f64 + 0.5) * 0.24;
            (x, 400.0 * (-x * x / 2.0).exp())
        })
        .collect();
    let mut p2 = Panel::new(
        "Velocity histogram",
        "vₓ / √(g d)",
        "count",
        Content::Series(vec![
            Series::new("vₓ", Style::Bars { color: PALETTE[5] }, hist),
            Series::new(
                "Gaussian",
                Style::Line {
                    color: PALETTE[6],
                    dashed: true,
                },
                (0..=60)
                    .map(|i| {
                        let x = -3.2 + i as f64 * 6.4 / 60.0;
                        (x, 400.0 * (-x * x / 2.0).exp())
                    })
                    .collect(),
            ),
        ]),
    );
    p2.legend = Some(Corner::UpperRight);

    let p3 = scene_panel(200);
    let p4 = Panel::new("Empty panel", "x", "y", Content::Series(vec![]));
    Figure {
        width: 1200,
        height: 900,
        title: Some("granjet demo".into()),
        rows: 2,
        cols: 2,
        panels: vec![p1, p2, p3, p4],
    }
}

#[test]
fn deterministic_output() {
    let fig = demo_figure();
    let a = render_svg(&fig).unwrap();
    let b = render_svg(&fig).unwrap();
    assert_eq!(a, b);
    let pa = render_png(&fig).unwrap();
    let pb = render_png(&fig).unwrap();
    assert_eq!(pa, pb);
    let (w, h, rgb) = decode_png_rgb(&pa).unwrap();
    assert_eq!((w, h), (1200, 900));
    assert_eq!(rgb.len(), 1200 * 900 * 3);
}

#[test]
fn everything_renders_and_svg_has_text() {
    let fig = demo_figure();
    let svg = render_svg(&fig).unwrap();
    for needle in [
        "packing fraction φ",
        "flow rate Q",
        "DEM (μ = 0.5)",
        "Beverloo fit",
        "lower bound σ²",
        "vₓ / √(g d)",
        "Gaussian",
        "medium",
        "no data",
        "⟨Δx²⟩",
        "granjet demo",
    ] {
        assert!(svg.contains(needle), "SVG lacks {needle:?}");
    }
    render_png(&fig).unwrap();
}

#[test]
fn degenerate_inputs_do_not_crash() {
    let nan_only = Series::new(
        "nan",
        Style::MarkersAndLine {
            color: PALETTE[0],
            shape: Shape::Cross,
        },
        vec![(f64::NAN, 1.0), (f64::INFINITY, f64::NEG_INFINITY)],
    )
    .with_y_err(vec![f64::NAN]);
    let mut logp = Panel::new(
        "log with non-positive",
        "x",
        "y",
        Content::Series(vec![
            Series::new(
                "neg",
                Style::Markers {
                    color: PALETTE[1],
                    shape: Shape::Triangle,
                },
                vec![(-1.0, 2.0), (0.0, 1.0), (2.0, -3.0), (5.0, 5.0)],
            )
            .with_y_err(vec![1.0, 1.0, 1.0, 10.0]),
            Series::new(
                "one bar",
                Style::Bars { color: PALETTE[2] },
                vec![(3.0, 2.0)],
            ),
        ]),
    );
    logp.x_log = true;
    logp.y_log = true;
    logp.legend = Some(Corner::LowerLeft);
    let mut bad_range = Panel::new("", "", "", Content::Series(vec![nan_only]));
    bad_range.x_range = Some((f64::NAN, 1.0));
    bad_range.y_range = Some((2.0, 2.0));
    let empty_scene = Panel::new(
        "empty scene",
        "x",
        "y",
        Content::Scene {
            disks: vec![],
            segments: vec![],
            legend: vec![],
        },
    );
    let fig = Figure {
        width: 500,
        height: 300,
        title: None,
        rows: 1,
        cols: 4,
        panels: vec![logp, bad_range, empty_scene, Panel::default()],
    };
    render_svg(&fig).unwrap();
    render_png(&fig).unwrap();
    let too_many = Figure {
        rows: 1,
        cols: 1,
        ..fig.clone()
    };
    assert!(matches!(render_svg(&too_many), Err(PlotError::Layout(_))));
    let zero = Figure { width: 0, ..fig };
    assert!(matches!(render_png(&zero), Err(PlotError::Layout(_))));
}

#[test]
fn disk_pixel_check() {
    let mut p = Panel::new(
        "",
        "",
        "",
        Content::Scene {
            disks: vec![Disk {
                x: 0.0,
                y: 0.0,
                r: 1.0,
                color: Color(255, 0, 0),
            }],
            segments: vec![],
            legend: vec![],
        },
    );
    p.x_range = Some((-4.0, 4.0));
    p.y_range = Some((-4.0, 4.0));
    let fig = Figure {
        width: 400,
        height: 400,
        title: None,
        rows: 1,
        cols: 1,
        panels: vec![p],
    };
    // locate the plotting area the same way the renderer does
    let png = render_png(&fig).unwrap();
    let (w, h, rgb) = decode_png_rgb(&png).unwrap();
    let px = |x: u32, y: u32| {
        let i = ((y * w + x) * 3) as usize;
        (rgb[i], rgb[i + 1], rgb[i + 2])
    };
    // find the red disk's bounding box
    let (mut x0, mut x1, mut y0, mut y1) = (w, 0, h, 0);
    for y in 0..h {
        for x in 0..w {
            let (r, g, b) = px(x, y);
            if r > 200 && g < 60 && b < 60 {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
    }
    assert!(x1 > x0 && y1 > y0, "no red pixels");
    let (cx, cy) = ((x0 + x1) / 2, (y0 + y1) / 2);
    let (r, g, b) = px(cx, cy);
    assert!(r > 230 && g < 30 && b < 30, "centre pixel {:?}", (r, g, b));
    // disk is square (equal aspect) and has the expected size: the view
    // spans at least 8 units over the smaller plot side
    let (dw, dh) = (x1 - x0, y1 - y0);
    assert!(dw.abs_diff(dh) <= 2, "disk {dw}×{dh} not round");
    // the disk centre is the centre of the plotting area, whose corner
    // lies a half-view (≥ 4 radii) away diagonally: probe just inside
    let half = dw as f64 / 2.0 * 3.8;
    let (qx, qy) = ((cx as f64 - half) as u32, (cy as f64 - half) as u32);
    assert_eq!(px(qx, qy), (255, 255, 255), "corner area not white");
}

#[test]
fn fmt_helpers() {
    assert_eq!(superscript(-12), "⁻¹²");
    assert_eq!(fmt_linear(0.30000000000000004, 0.1, 1.0), "0.3");
    assert_eq!(fmt_linear(-2.0, 1.0, 5.0), "\u{2212}2");
    assert_eq!(fmt_linear(1e-17, 0.1, 1.0), "0");
    assert!(clip_segment((-1.0, 0.5), (2.0, 0.5), (0.0, 1.0), (0.0, 1.0)).is_some());
    assert!(clip_segment((-1.0, 2.0), (-0.5, 3.0), (0.0, 1.0), (0.0, 1.0)).is_none());
}
