//! Small deterministic chart renderer built on `plotters`.
//!
//! Figures are grids of panels. A panel shows either data series (markers,
//! lines, error bars, histograms, on linear or logarithmic axes) or a
//! "scene" (filled disks and line segments drawn with equal aspect ratio),
//! optionally with a legend and a small inset panel.
//!
//! Output is SVG text (`render_svg`) or encoded PNG bytes (`render_png`).
//! No system font is used: DejaVu Sans is embedded from
//! `assets/fonts/DejaVuSans.ttf` and registered with plotters' `ab_glyph`
//! font table under the generic family names `sans-serif`, `serif` and
//! `monospace` on first use. The same figure always yields the same SVG
//! string and the same PNG bytes: nothing depends on time, randomness or
//! hash-map iteration order, and the PNG encoder settings are fixed.
//!
//! Units: disk radii are in data units; segment widths and all marker
//! sizes are in pixels (see `Segment`).
//!
//! One concept per file: the data model (`model`), text and sizes
//! (`text`), axes (`axes`), legends (`legend`) and marker shapes
//! (`marker`); this file holds the entry points and draws the panels.

mod axes;
mod legend;
mod marker;
mod model;
mod text;

use plotters::backend::{BitMapBackend, DrawingBackend, SVGBackend};
use plotters::coord::combinators::{IntoLogRange, LogCoord};
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::drawing::{DrawingArea, IntoDrawingArea};
use plotters::element::{
    Circle, Cross, EmptyElement, PathElement, Rectangle, Text, TriangleMarker,
};
use plotters::series::{DashedLineSeries, LineSeries};
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{Color as _, RGBColor, WHITE};

use axes::{
    chart_builder, clip_segment, decade_stride, draw_mesh, layout_for, make_axis, Axis, Bounds,
    Chart, Layout,
};
pub(crate) use legend::legend_box;
use legend::{attach_legend, draw_legend};
use marker::for_marker;
use model::de;
pub use model::{
    Color, Content, Corner, Disk, Figure, Panel, PlotError, Segment, Series, Shape, Style,
    INSET_SIZE, PALETTE,
};
pub(crate) use text::panel_scale;
use text::{ensure_font, font, with_title, Metrics};

/// Largest accepted figure side in pixels.
pub const MAX_SIDE: u32 = 16384;

// ---------------------------------------------------------------------------
// Entry points
// ---------------------------------------------------------------------------

/// Renders the figure as an SVG document. Text is emitted as SVG text with
/// `font-family="DejaVu Sans, sans-serif"`; layout was computed with DejaVu
/// Sans metrics.
pub fn render_svg(fig: &Figure) -> Result<String, PlotError> {
    ensure_font()?;
    check_figure(fig)?;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (fig.width, fig.height)).into_drawing_area();
        draw_figure(&root, fig)?;
        root.present().map_err(de)?;
    }
    Ok(out.replace(
        "font-family=\"sans-serif\"",
        "font-family=\"DejaVu Sans, sans-serif\"",
    ))
}

/// Renders the figure to RGB pixels and returns them PNG-encoded (8-bit
/// RGB, no ancillary chunks, fixed compression and filter settings).
pub fn render_png(fig: &Figure) -> Result<Vec<u8>, PlotError> {
    let (w, h, buf) = render_rgb(fig)?;
    encode_png(w, h, &buf)
}

/// Renders the figure to a raw RGB buffer (3 bytes per pixel, row-major);
/// returns (width, height, pixels).
pub fn render_rgb(fig: &Figure) -> Result<(u32, u32, Vec<u8>), PlotError> {
    ensure_font()?;
    check_figure(fig)?;
    let (w, h) = (fig.width, fig.height);
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        draw_figure(&root, fig)?;
        root.present().map_err(de)?;
    }
    Ok((w, h, buf))
}

/// Encodes an RGB buffer (3 bytes per pixel) as PNG with fixed settings.
pub fn encode_png(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>, PlotError> {
    if rgb.len() != width as usize * height as usize * 3 {
        return Err(PlotError::Encode(
            "buffer size does not match width×height×3".into(),
        ));
    }
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width, height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Balanced);
        enc.set_filter(png::Filter::Adaptive);
        let mut writer = enc
            .write_header()
            .map_err(|e| PlotError::Encode(e.to_string()))?;
        writer
            .write_image_data(rgb)
            .map_err(|e| PlotError::Encode(e.to_string()))?;
        writer
            .finish()
            .map_err(|e| PlotError::Encode(e.to_string()))?;
    }
    Ok(out)
}

/// Decodes PNG bytes to (width, height, RGB pixels); grey images are
/// expanded, alpha is dropped, 16-bit samples are reduced to 8 bits.
pub fn decode_png_rgb(bytes: &[u8]) -> Result<(u32, u32, Vec<u8>), PlotError> {
    let derr = |e: png::DecodingError| PlotError::Decode(e.to_string());
    let mut dec = png::Decoder::new(std::io::Cursor::new(bytes));
    dec.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = dec.read_info().map_err(derr)?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| PlotError::Decode("image too large".into()))?;
    let mut raw = vec![0u8; size];
    let info = reader.next_frame(&mut raw).map_err(derr)?;
    let (w, h) = (info.width as usize, info.height as usize);
    let channels = match info.color_type {
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Indexed => {
            return Err(PlotError::Decode("indexed colour not expanded".into()));
        }
    };
    let mut rgb = Vec::with_capacity(w * h * 3);
    for row in raw.chunks(info.line_size).take(h) {
        for px in row[..w * channels].chunks(channels) {
            match channels {
                1 | 2 => rgb.extend_from_slice(&[px[0], px[0], px[0]]),
                _ => rgb.extend_from_slice(&px[..3]),
            }
        }
    }
    Ok((info.width, info.height, rgb))
}

// ---------------------------------------------------------------------------
// Figure and panel layout
// ---------------------------------------------------------------------------

fn check_figure(fig: &Figure) -> Result<(), PlotError> {
    if fig.width == 0 || fig.height == 0 || fig.width > MAX_SIDE || fig.height > MAX_SIDE {
        return Err(PlotError::Layout(format!(
            "figure size {}×{} outside 1..={MAX_SIDE}",
            fig.width, fig.height
        )));
    }
    if fig.rows == 0 || fig.cols == 0 {
        return Err(PlotError::Layout(
            "grid needs at least one row and column".into(),
        ));
    }
    if fig.panels.len() > fig.rows.saturating_mul(fig.cols) {
        return Err(PlotError::Layout(format!(
            "{} panels do not fit a {}×{} grid",
            fig.panels.len(),
            fig.rows,
            fig.cols
        )));
    }
    Ok(())
}

fn draw_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
) -> Result<(), PlotError> {
    root.fill(&WHITE).map_err(de)?;
    let cell_w = fig.width / fig.cols as u32;
    let cell_h = fig.height / fig.rows as u32;
    let m = Metrics::for_panel(cell_w, cell_h);
    let area = match &fig.title {
        Some(t) if !t.is_empty() => with_title(root, t, m.title * 1.2, m.pad)?,
        _ => root.clone(),
    };
    let cells = area.split_evenly((fig.rows, fig.cols));
    for (panel, cell) in fig.panels.iter().zip(cells.iter()) {
        draw_panel(cell, panel, &m)?;
    }
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
    m: &Metrics,
) -> Result<(), PlotError> {
    let area = if p.title.is_empty() {
        area.clone()
    } else {
        with_title(area, &p.title, m.title, m.pad * 1.2)?
    };
    match &p.content {
        Content::Series(series) => draw_series_panel(&area, p, series, m),
        Content::Scene {
            disks,
            segments,
            legend,
        } => draw_scene_panel(&area, p, disks, segments, legend, m),
    }
}

// ---------------------------------------------------------------------------
// Series panels
// ---------------------------------------------------------------------------

/// A histogram bar: left edge, right edge, height.
type Bar = (f64, f64, f64);

fn bars_of(points: &[(f64, f64)], ax_log: bool, ay_log: bool) -> Vec<Bar> {
    let tx = |v: f64| if ax_log { v.log10() } else { v };
    let inv = |v: f64| if ax_log { 10f64.powf(v) } else { v };
    let mut pts: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|&(x, y)| {
            x.is_finite() && y.is_finite() && (!ax_log || x > 0.0) && (!ay_log || y > 0.0)
        })
        .map(|(x, y)| (tx(x), y))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let n = pts.len();
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let x = pts[i].0;
        let left_gap = if i > 0 { Some(x - pts[i - 1].0) } else { None };
        let right_gap = if i + 1 < n {
            Some(pts[i + 1].0 - x)
        } else {
            None
        };
        let (lg, rg) = match (left_gap, right_gap) {
            (Some(l), Some(r)) => (l, r),
            (Some(l), None) => (l, l),
            (None, Some(r)) => (r, r),
            (None, None) => (1.0, 1.0),
        };
        out.push((inv(x - lg / 2.0), inv(x + rg / 2.0), pts[i].1));
    }
    out
}

fn draw_series_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
    series: &[Series],
    m: &Metrics,
) -> Result<(), PlotError> {
    let ok_x = |v: f64| v.is_finite() && (!p.x_log || v > 0.0);
    let ok_y = |v: f64| v.is_finite() && (!p.y_log || v > 0.0);
    let mut xb = Bounds::default();
    let mut yb = Bounds::default();
    let mut sticky = false;
    for s in series {
        if let Style::Bars { .. } = s.style {
            for (l, r, y) in bars_of(&s.points, p.x_log, p.y_log) {
                xb.add(l);
                xb.add(r);
                yb.add(y);
                if !p.y_log {
                    yb.add(0.0);
                    sticky = true;
                }
            }
            continue;
        }
        for (i, &(x, y)) in s.points.iter().enumerate() {
            if !(ok_x(x) && ok_y(y)) {
                continue;
            }
            xb.add(x);
            yb.add(y);
            if let Some(e) = s.y_err.as_ref().and_then(|v| v.get(i)).copied() {
                if e.is_finite() && e >= 0.0 {
                    yb.add(y + e);
                    if ok_y(y - e) {
                        yb.add(y - e);
                    }
                }
            }
        }
    }
    let has_data = xb.0.is_some() && yb.0.is_some();
    let ax = make_axis(p.x_range, xb.0, p.x_log, false);
    let ay = make_axis(p.y_range, yb.0, p.y_log, sticky);
    let layout = layout_for(area, p, &ay, m);
    let width = area
        .dim_in_pixel()
        .0
        .saturating_sub(layout.left + layout.right);
    let xf = ax.formatter(layout.nx, decade_stride(area, &ax, layout.nx, width, m));
    let yf = ay.formatter(layout.ny, 1);
    let mut builder = chart_builder(area, &layout);
    let bx = (ax.lo, ax.hi);
    let by = (ay.lo, ay.hi);
    match (p.x_log, p.y_log) {
        (false, false) => {
            let c = builder
                .build_cartesian_2d(
                    RangedCoordf64::from(bx.0..bx.1),
                    RangedCoordf64::from(by.0..by.1),
                )
                .map_err(de)?;
            finish_series_chart(c, p, series, m, &layout, &ax, &ay, &xf, &yf, has_data)
        }
        (true, false) => {
            let c = builder
                .build_cartesian_2d(
                    LogCoord::from((bx.0..bx.1).log_scale()),
                    RangedCoordf64::from(by.0..by.1),
                )
                .map_err(de)?;
            finish_series_chart(c, p, series, m, &layout, &ax, &ay, &xf, &yf, has_data)
        }
        (false, true) => {
            let c = builder
                .build_cartesian_2d(
                    RangedCoordf64::from(bx.0..bx.1),
                    LogCoord::from((by.0..by.1).log_scale()),
                )
                .map_err(de)?;
            finish_series_chart(c, p, series, m, &layout, &ax, &ay, &xf, &yf, has_data)
        }
        (true, true) => {
            let c = builder
                .build_cartesian_2d(
                    LogCoord::from((bx.0..bx.1).log_scale()),
                    LogCoord::from((by.0..by.1).log_scale()),
                )
                .map_err(de)?;
            finish_series_chart(c, p, series, m, &layout, &ax, &ay, &xf, &yf, has_data)
        }
    }
}

fn draw_no_data<'a, DB, X, Y>(chart: &Chart<'a, DB, X, Y>, m: &Metrics) -> Result<(), PlotError>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let pa = chart.plotting_area().strip_coord_spec();
    let (w, h) = pa.dim_in_pixel();
    let style = font(m.label)
        .color(&RGBColor(120, 120, 120))
        .pos(Pos::new(HPos::Center, VPos::Center));
    pa.draw(&Text::new("no data", (w as i32 / 2, h as i32 / 2), style))
        .map_err(de)
}

#[allow(clippy::too_many_arguments)]
fn finish_series_chart<'a, DB, X, Y>(
    mut chart: Chart<'a, DB, X, Y>,
    p: &Panel,
    series: &[Series],
    m: &Metrics,
    layout: &Layout,
    ax: &Axis,
    ay: &Axis,
    xf: &dyn Fn(&f64) -> String,
    yf: &dyn Fn(&f64) -> String,
    has_data: bool,
) -> Result<(), PlotError>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    draw_mesh(&mut chart, p, m, layout, xf, yf, true)?;
    let xbox = (ax.tlo(), ax.thi());
    let ybox = (ay.tlo(), ay.thi());
    let r = m.marker.round().max(2.0) as i32;
    let mut drawn = 0usize;
    for s in series {
        let c = s.style.color().rgb();
        // bars
        if let Style::Bars { .. } = s.style {
            let base = if ay.log {
                ay.lo
            } else {
                0.0f64.clamp(ay.lo, ay.hi)
            };
            let mut rects = Vec::new();
            for (l, rr, h) in bars_of(&s.points, ax.log, ay.log) {
                let l = ax.inv(ax.t(l).max(xbox.0));
                let rr = ax.inv(ax.t(rr).min(xbox.1));
                let top = ay.inv(ay.t(h).clamp(ybox.0, ybox.1));
                if ax.t(rr).partial_cmp(&ax.t(l)) != Some(std::cmp::Ordering::Greater) {
                    continue;
                }
                rects.push([(l, base), (rr, top)]);
            }
            drawn += rects.len();
            chart
                .draw_series(
                    rects
                        .iter()
                        .map(|&rc| Rectangle::new(rc, c.mix(0.75).filled())),
                )
                .map_err(de)?;
            chart
                .draw_series(
                    rects
                        .iter()
                        .map(|&rc| Rectangle::new(rc, c.stroke_width(1))),
                )
                .map_err(de)?;
        }
        // lines
        if let Style::Line { .. } | Style::MarkersAndLine { .. } = s.style {
            let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
            let mut prev: Option<(f64, f64)> = None;
            for &(x, y) in &s.points {
                if !(ax.ok(x) && ay.ok(y)) {
                    prev = None;
                    continue;
                }
                let cur = (ax.t(x), ay.t(y));
                if let Some(pv) = prev {
                    if let Some((a, b)) = clip_segment(pv, cur, xbox, ybox) {
                        let a = (ax.inv(a.0), ay.inv(a.1));
                        let b = (ax.inv(b.0), ay.inv(b.1));
                        let continues = a == (ax.inv(pv.0), ay.inv(pv.1));
                        match runs.last_mut() {
                            Some(run) if continues && run.last() == Some(&a) => run.push(b),
                            _ => runs.push(vec![a, b]),
                        }
                    }
                }
                prev = Some(cur);
            }
            let st = c.stroke_width(m.line);
            for run in runs {
                drawn += run.len();
                match s.style {
                    Style::Line { dashed: true, .. } => {
                        let dash = (m.line as f64 * 4.0).round() as i32;
                        let gap = (m.line as f64 * 2.5).round() as i32;
                        chart
                            .draw_series(DashedLineSeries::new(run, dash, gap, st))
                            .map_err(de)?;
                    }
                    _ => {
                        chart.draw_series(LineSeries::new(run, st)).map_err(de)?;
                    }
                }
            }
        }
        // error bars (below markers)
        if let Some(errs) = &s.y_err {
            if !matches!(s.style, Style::Bars { .. }) {
                let cap = (m.marker * 1.1).round().max(2.0) as i32;
                let st = c.stroke_width(m.line.div_ceil(2).max(1));
                let mut stems = Vec::new();
                let mut caps = Vec::new();
                for (i, &(x, y)) in s.points.iter().enumerate() {
                    let Some(&e) = errs.get(i) else { break };
                    if !(ax.ok(x) && ay.ok(y) && e.is_finite() && e >= 0.0 && ax.contains(x)) {
                        continue;
                    }
                    let (mut lo, mut hi) = (y - e, y + e);
                    let mut cap_lo = true;
                    let mut cap_hi = true;
                    if !ay.ok(lo) || lo < ay.lo {
                        lo = ay.lo;
                        cap_lo = false;
                    }
                    if hi > ay.hi {
                        hi = ay.hi;
                        cap_hi = false;
                    }
                    if hi <= lo {
                        continue;
                    }
                    stems.push(vec![(x, lo), (x, hi)]);
                    if cap_lo {
                        caps.push((x, lo));
                    }
                    if cap_hi {
                        caps.push((x, hi));
                    }
                }
                chart
                    .draw_series(stems.into_iter().map(|v| PathElement::new(v, st)))
                    .map_err(de)?;
                chart
                    .draw_series(caps.into_iter().map(|pt| {
                        EmptyElement::at(pt) + PathElement::new(vec![(-cap, 0), (cap, 0)], st)
                    }))
                    .map_err(de)?;
            }
        }
        // markers
        if let Style::Markers { shape, .. } | Style::MarkersAndLine { shape, .. } = s.style {
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|&(x, y)| ax.ok(x) && ay.ok(y) && ax.contains(x) && ay.contains(y))
                .collect();
            drawn += pts.len();
            let lw = m.line;
            for_marker!(shape, r, c, lw, |mk| {
                chart.draw_series(pts.into_iter().map(mk)).map_err(de)?;
            });
        }
        // legend entry
        if !s.label.is_empty() {
            let anno = chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
                .map_err(de)?;
            anno.label(s.label.as_str());
            attach_legend(anno, s.style, m);
        }
    }
    if !has_data || drawn == 0 {
        draw_no_data(&chart, m)?;
    }
    finish_legend_and_inset(&mut chart, p, m, series.iter().any(|s| !s.label.is_empty()))
}

fn finish_legend_and_inset<'a, DB, X, Y>(
    chart: &mut Chart<'a, DB, X, Y>,
    p: &Panel,
    m: &Metrics,
    any_label: bool,
) -> Result<(), PlotError>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    if let (Some(corner), true) = (p.legend, any_label) {
        draw_legend(chart, corner, m)?;
    }
    if let Some(inset) = &p.inset {
        let pa = chart.plotting_area().strip_coord_spec();
        let (w, h) = pa.dim_in_pixel();
        let iw = (w as f64 * p.inset_size).round() as u32;
        let ih = (h as f64 * p.inset_size).round() as u32;
        let gap = (m.pad * 0.6).round() as u32;
        let (x0, y0) = match p.inset_corner {
            Corner::UpperLeft => (gap, gap),
            Corner::UpperRight => (w.saturating_sub(iw + gap), gap),
            Corner::LowerLeft => (gap, h.saturating_sub(ih + gap)),
            Corner::LowerRight => (w.saturating_sub(iw + gap), h.saturating_sub(ih + gap)),
        };
        if iw > 20 && ih > 20 {
            let sub = pa.shrink((x0, y0), (iw, ih));
            sub.fill(&WHITE).map_err(de)?;
            sub.draw(&Rectangle::new(
                [(0, 0), (iw as i32 - 1, ih as i32 - 1)],
                RGBColor(110, 110, 110).stroke_width(1),
            ))
            .map_err(de)?;
            let inner = sub.margin(2, 2, 2, 2);
            draw_panel(&inner, inset, &m.scaled(0.8))?;
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------
// Scene panels
// ---------------------------------------------------------------------------

fn draw_scene_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
    disks: &[Disk],
    segments: &[Segment],
    legend: &[(String, Color)],
    m: &Metrics,
) -> Result<(), PlotError> {
    let mut xb = Bounds::default();
    let mut yb = Bounds::default();
    let disk_ok = |d: &&Disk| d.x.is_finite() && d.y.is_finite() && d.r.is_finite() && d.r >= 0.0;
    let seg_ok =
        |s: &&Segment| s.x0.is_finite() && s.y0.is_finite() && s.x1.is_finite() && s.y1.is_finite();
    for d in disks.iter().filter(disk_ok) {
        xb.add(d.x - d.r);
        xb.add(d.x + d.r);
        yb.add(d.y - d.r);
        yb.add(d.y + d.r);
    }
    for s in segments.iter().filter(seg_ok) {
        xb.add(s.x0);
        xb.add(s.x1);
        yb.add(s.y0);
        yb.add(s.y1);
    }
    let has_data = xb.0.is_some();
    // requested region (explicit or data with a small margin)
    let region = |explicit: Option<(f64, f64)>, data: Option<(f64, f64)>| -> (f64, f64) {
        if let Some((a, b)) = explicit {
            let (a, b) = (a.min(b), a.max(b));
            if a.is_finite() && b.is_finite() && a < b {
                return (a, b);
            }
        }
        match data {
            None => (0.0, 1.0),
            Some((a, b)) => {
                let span = b - a;
                let d = if span > 0.0 {
                    0.03 * span
                } else {
                    a.abs().max(1.0) * 0.5
                };
                (a - d, b + d)
            }
        }
    };
    let (x0, x1) = region(p.x_range, xb.0);
    let (y0, y1) = region(p.y_range, yb.0);
    let pre_y = Axis {
        lo: y0,
        hi: y1,
        log: false,
    };
    let mut layout = layout_for(area, p, &pre_y, m);
    // slack for tick labels that may change once the range is widened
    layout.left += (m.tick * 0.7).ceil() as u32;
    // measure the plotting area (building a chart without caption draws nothing)
    let (pw, ph) = {
        let mut b = chart_builder(area, &layout);
        let c = b.build_cartesian_2d(0.0f64..1.0, 0.0f64..1.0).map_err(de)?;
        c.plotting_area().dim_in_pixel()
    };
    let (pw, ph) = (pw.max(1) as f64, ph.max(1) as f64);
    let scale = (pw / (x1 - x0)).min(ph / (y1 - y0)); // pixels per data unit
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let ax = Axis {
        lo: cx - pw / scale / 2.0,
        hi: cx + pw / scale / 2.0,
        log: false,
    };
    let ay = Axis {
        lo: cy - ph / scale / 2.0,
        hi: cy + ph / scale / 2.0,
        log: false,
    };
    let xf = ax.formatter(layout.nx, 1);
    let yf = ay.formatter(layout.ny, 1);
    let mut builder = chart_builder(area, &layout);
    let mut chart = builder
        .build_cartesian_2d(
            RangedCoordf64::from(ax.lo..ax.hi),
            RangedCoordf64::from(ay.lo..ay.hi),
        )
        .map_err(de)?;
    draw_mesh(&mut chart, p, m, &layout, &xf, &yf, false)?;
    let visible: Vec<&Disk> = disks
        .iter()
        .filter(disk_ok)
        .filter(|d| {
            d.x + d.r >= ax.lo && d.x - d.r <= ax.hi && d.y + d.r >= ay.lo && d.y - d.r <= ay.hi
        })
        .collect();
    chart
        .draw_series(visible.iter().map(|d| {
            let rp = (d.r * scale).round().max(1.0) as i32;
            Circle::new((d.x, d.y), rp, d.color.rgb().filled())
        }))
        .map_err(de)?;
    let mut lines = Vec::new();
    for s in segments.iter().filter(seg_ok) {
        if let Some((a, b)) =
            clip_segment((s.x0, s.y0), (s.x1, s.y1), (ax.lo, ax.hi), (ay.lo, ay.hi))
        {
            let w = if s.width.is_finite() {
                s.width.round().max(1.0) as u32
            } else {
                1
            };
            lines.push(PathElement::new(vec![a, b], s.color.rgb().stroke_width(w)));
        }
    }
    chart.draw_series(lines).map_err(de)?;
    for (label, color) in legend.iter().filter(|(l, _)| !l.is_empty()) {
        let c = color.rgb();
        let rr = (m.legend * 0.4).round() as i32;
        let off = (m.legend * 0.9).round() as i32;
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .map_err(de)?
            .label(label.as_str())
            .legend(move |(x, y)| Circle::new((x + off, y), rr, c.filled()));
    }
    if !has_data {
        draw_no_data(&chart, m)?;
    }
    let any_label = legend.iter().any(|(l, _)| !l.is_empty());
    finish_legend_and_inset(&mut chart, p, m, any_label)
}

#[cfg(test)]
mod tests;
