//! Axes: ranges and transforms ([`Axis`]), tick labels, the label areas
//! around a chart ([`Layout`]), clipping to the plotting area, and the
//! drawn mesh and frame.

use plotters::backend::DrawingBackend;
use plotters::chart::{ChartBuilder, ChartContext, LabelAreaPosition};
use plotters::coord::cartesian::Cartesian2d;
use plotters::coord::combinators::{IntoLogRange, LogCoord};
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::drawing::DrawingArea;
use plotters::element::PathElement;
use plotters::style::{Color as _, RGBColor, ShapeStyle, BLACK, TRANSPARENT};

use super::model::{de, Panel, PlotError};
use super::text::{font, Metrics};

/// Label area sizes and tick counts for a chart.
pub(super) struct Layout {
    pub(super) left: u32,
    pub(super) bottom: u32,
    pub(super) right: u32,
    pub(super) top: u32,
    pub(super) margin_left: u32,
    pub(super) nx: usize,
    pub(super) ny: usize,
}

pub(super) fn layout_for<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
    ay: &Axis,
    m: &Metrics,
) -> Layout {
    let (w, h) = area.dim_in_pixel();
    let nx = ((w as f64 * 0.8) / (m.tick * 6.0)).floor().clamp(3.0, 10.0) as usize;
    let ny = ((h as f64 * 0.75) / (m.tick * 3.0))
        .floor()
        .clamp(3.0, 10.0) as usize;
    let tick_font = font(m.tick);
    let widest = ay
        .labels(ny)
        .iter()
        .map(|s| {
            area.estimate_text_size(s, &tick_font)
                .map(|d| d.0)
                .unwrap_or(0)
        })
        .max()
        .unwrap_or(0) as f64;
    let desc_y = if p.y_label.is_empty() {
        0.0
    } else {
        m.label * 1.5
    };
    let desc_x = if p.x_label.is_empty() {
        0.0
    } else {
        m.label * 1.5
    };
    let tick_len = m.tick * 0.35;
    Layout {
        left: (widest + tick_len + m.tick * 0.5 + desc_y + m.pad * 0.5).ceil() as u32,
        bottom: (m.tick * 1.3 + tick_len + desc_x * 0.85 + m.pad * 0.3).ceil() as u32,
        right: (m.tick * 1.8 + m.pad).ceil() as u32,
        top: (m.tick * 0.7 + m.pad * 0.5).ceil() as u32,
        margin_left: (m.pad * 0.5).round() as u32,
        nx,
        ny,
    }
}

/// How many of a log axis's labelled decades to step over so that their
/// labels, a tick font's size apart, fit in `width` pixels (1 on a linear
/// axis, or when they fit).
pub(super) fn decade_stride<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    ax: &Axis,
    n: usize,
    width: u32,
    m: &Metrics,
) -> usize {
    if !ax.log {
        return 1;
    }
    let tick_font = font(m.tick);
    let f = ax.formatter(n, 1);
    let need: f64 = ax
        .key_points(n)
        .iter()
        .map(f)
        .filter(|l| !l.is_empty())
        .map(|l| {
            area.estimate_text_size(&l, &tick_font)
                .map_or(0.0, |d| d.0 as f64)
                + m.tick
        })
        .sum();
    ((need / f64::from(width.max(1))).ceil() as usize).max(1)
}

pub(super) fn chart_builder<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    l: &Layout,
) -> ChartBuilder<'a, 'b, DB> {
    let mut b = ChartBuilder::on(area);
    b.margin_top(l.top)
        .margin_right(l.right)
        .margin_left(l.margin_left)
        .margin_bottom(2)
        .set_label_area_size(LabelAreaPosition::Left, l.left)
        .set_label_area_size(LabelAreaPosition::Bottom, l.bottom);
    b
}

/// One axis: range and scale.
#[derive(Clone, Copy, Debug)]
pub(super) struct Axis {
    pub(super) lo: f64,
    pub(super) hi: f64,
    pub(super) log: bool,
}

impl Axis {
    pub(super) fn t(&self, v: f64) -> f64 {
        if self.log {
            v.log10()
        } else {
            v
        }
    }
    pub(super) fn inv(&self, v: f64) -> f64 {
        if self.log {
            10f64.powf(v)
        } else {
            v
        }
    }
    pub(super) fn tlo(&self) -> f64 {
        self.t(self.lo)
    }
    pub(super) fn thi(&self) -> f64 {
        self.t(self.hi)
    }
    pub(super) fn contains(&self, v: f64) -> bool {
        let eps = (self.thi() - self.tlo()) * 1e-9;
        let tv = self.t(v);
        tv >= self.tlo() - eps && tv <= self.thi() + eps
    }
    /// Whether a value can be placed on this axis at all.
    pub(super) fn ok(&self, v: f64) -> bool {
        v.is_finite() && (!self.log || v > 0.0)
    }

    pub(super) fn key_points(&self, n: usize) -> Vec<f64> {
        if self.log {
            let c: LogCoord<f64> = (self.lo..self.hi).log_scale().into();
            c.key_points(n)
        } else {
            let c: RangedCoordf64 = (self.lo..self.hi).into();
            c.key_points(n)
        }
    }

    fn labels(&self, n: usize) -> Vec<String> {
        let f = self.formatter(n, 1);
        self.key_points(n).iter().map(f).collect()
    }

    /// Tick label formatter for up to `n` ticks; on a log axis, only every
    /// `every`-th labelled decade keeps its label, counted from the top.
    pub(super) fn formatter(&self, n: usize, every: usize) -> impl Fn(&f64) -> String + 'static {
        let kp = self.key_points(n);
        let log = self.log;
        let step = if kp.len() >= 2 {
            (kp[1] - kp[0]).abs()
        } else {
            (self.hi - self.lo).abs() / 5.0
        };
        let big = self.lo.abs().max(self.hi.abs());
        let (e_lo, e_hi) = (self.lo.log10().floor(), self.hi.log10().ceil());
        let plain_decades = e_lo >= -3.0 && e_hi <= 4.0;
        let decades = (self.hi / self.lo).log10();
        let decade = |v: f64| {
            let e = v.log10();
            let er = e.round();
            ((e - er).abs() < 1e-6).then_some(er)
        };
        let mut labelled: Vec<f64> = kp.iter().filter_map(|&v| decade(v)).collect();
        labelled.reverse();
        let kept: Vec<f64> = labelled.into_iter().step_by(every.max(1)).collect();
        move |v: &f64| {
            let v = *v;
            if log {
                match decade(v) {
                    Some(er) if !kept.contains(&er) => String::new(),
                    Some(er) if plain_decades => {
                        fmt_plain(10f64.powi(er as i32), (-er).max(0.0) as usize)
                    }
                    Some(er) => format!("10{}", superscript(er as i32)),
                    None if decades < 1.0 => fmt_general(v),
                    None => String::new(),
                }
            } else {
                fmt_linear(v, step, big)
            }
        }
    }
}

fn fmt_plain(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    s.replace('-', "\u{2212}")
}

fn fmt_general(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.2e}");
        return s.replace('-', "\u{2212}");
    }
    let d = (3.0 - a.log10().floor()).clamp(0.0, 6.0) as usize;
    let s = format!("{v:.d$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    s.replace('-', "\u{2212}")
}

pub(super) fn fmt_linear(v: f64, step: f64, big: f64) -> String {
    if step > 0.0 && v.abs() < step * 1e-6 {
        return "0".into();
    }
    if big >= 1e5 || (big < 1e-3 && big > 0.0) {
        // scientific: mantissa precision from the step
        let e = v.abs().log10().floor();
        let rel = (step / 10f64.powf(e)).max(1e-12);
        let d = (-rel.log10().floor()).clamp(0.0, 6.0) as usize;
        let s = format!("{v:.d$e}");
        return s.replace('-', "\u{2212}");
    }
    let d = if step > 0.0 {
        (-(step.log10() + 1e-9).floor()).clamp(0.0, 10.0) as usize
    } else {
        2
    };
    fmt_plain(v, d)
}

pub(super) fn superscript(e: i32) -> String {
    let digits = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let mut s = String::new();
    if e < 0 {
        s.push('⁻');
    }
    for c in e.unsigned_abs().to_string().chars() {
        s.push(digits[c as usize - '0' as usize]);
    }
    s
}

/// Range of an axis from an explicit request or from data bounds.
pub(super) fn make_axis(
    explicit: Option<(f64, f64)>,
    data: Option<(f64, f64)>,
    log: bool,
    sticky_zero: bool,
) -> Axis {
    if let Some((a, b)) = explicit {
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        if a.is_finite() && b.is_finite() && a < b && (!log || a > 0.0) {
            return Axis { lo: a, hi: b, log };
        }
    }
    match (data, log) {
        (None, false) => Axis {
            lo: 0.0,
            hi: 1.0,
            log,
        },
        (None, true) => Axis {
            lo: 1.0,
            hi: 10.0,
            log,
        },
        (Some((a, b)), false) => {
            let span = b - a;
            let (mut lo, mut hi) = if span > 0.0 {
                (a - 0.05 * span, b + 0.05 * span)
            } else {
                let d = (a.abs() * 0.1).max(0.5);
                (a - d, b + d)
            };
            if sticky_zero && a >= 0.0 && lo < 0.0 {
                lo = 0.0;
            }
            if sticky_zero && b <= 0.0 && hi > 0.0 {
                hi = 0.0;
            }
            if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
                hi = lo + 1.0;
            }
            Axis { lo, hi, log }
        }
        (Some((a, b)), true) => {
            let (la, lb) = (a.log10(), b.log10());
            let span = lb - la;
            let margin = if span > 0.0 { 0.05 * span } else { 0.5 };
            // snap to a whole decade when that adds little empty space
            let snap_lo = |v: f64| if v - v.floor() <= 0.25 { v.floor() } else { v };
            let snap_hi = |v: f64| if v.ceil() - v <= 0.25 { v.ceil() } else { v };
            let lo = snap_lo(la - margin);
            let mut hi = snap_hi(lb + margin);
            if hi <= lo {
                hi = lo + 1.0;
            }
            Axis {
                lo: 10f64.powf(lo),
                hi: 10f64.powf(hi),
                log,
            }
        }
    }
}

#[derive(Default)]
pub(super) struct Bounds(pub(super) Option<(f64, f64)>);

impl Bounds {
    pub(super) fn add(&mut self, v: f64) {
        if !v.is_finite() {
            return;
        }
        self.0 = Some(match self.0 {
            None => (v, v),
            Some((a, b)) => (a.min(v), b.max(v)),
        });
    }
}

/// Liang–Barsky clip of the segment p–q to the box (transformed space).
pub(super) fn clip_segment(
    p: (f64, f64),
    q: (f64, f64),
    xb: (f64, f64),
    yb: (f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (q.0 - p.0, q.1 - p.1);
    let mut t0 = 0.0f64;
    let mut t1 = 1.0f64;
    for (pk, qk) in [
        (-dx, p.0 - xb.0),
        (dx, xb.1 - p.0),
        (-dy, p.1 - yb.0),
        (dy, yb.1 - p.1),
    ] {
        if pk == 0.0 {
            if qk < 0.0 {
                return None;
            }
        } else {
            let r = qk / pk;
            if pk < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
            if t0 > t1 {
                return None;
            }
        }
    }
    Some((
        (p.0 + t0 * dx, p.1 + t0 * dy),
        (p.0 + t1 * dx, p.1 + t1 * dy),
    ))
}

pub(super) type Chart<'a, DB, X, Y> = ChartContext<'a, DB, Cartesian2d<X, Y>>;

#[allow(clippy::too_many_arguments)]
pub(super) fn draw_mesh<'a, DB, X, Y>(
    chart: &mut Chart<'a, DB, X, Y>,
    p: &Panel,
    m: &Metrics,
    layout: &Layout,
    xf: &dyn Fn(&f64) -> String,
    yf: &dyn Fn(&f64) -> String,
    grid: bool,
) -> Result<(), PlotError>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let grid_style: ShapeStyle = if grid {
        RGBColor(225, 225, 225).into()
    } else {
        TRANSPARENT.into()
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_labels(layout.nx)
        .y_labels(layout.ny)
        .x_label_formatter(xf)
        .y_label_formatter(yf)
        .label_style(font(m.tick))
        .axis_desc_style(font(m.label))
        .bold_line_style(grid_style)
        .light_line_style(TRANSPARENT)
        .axis_style(BLACK.stroke_width(1))
        .set_all_tick_mark_size((m.tick * 0.35).round() as i32);
    if !p.x_label.is_empty() {
        mesh.x_desc(p.x_label.as_str());
    }
    if !p.y_label.is_empty() {
        mesh.y_desc(p.y_label.as_str());
    }
    mesh.draw().map_err(de)?;
    // close the frame: top and right edges
    let pa = chart.plotting_area().strip_coord_spec();
    let (w, h) = pa.dim_in_pixel();
    let (w, h) = (w as i32 - 1, h as i32 - 1);
    pa.draw(&PathElement::new(
        vec![(0, 0), (w, 0), (w, h), (0, h), (0, 0)],
        BLACK.stroke_width(1),
    ))
    .map_err(de)?;
    Ok(())
}
