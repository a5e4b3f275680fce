//! Figure assembly: the panel under construction ([`PanelB`]), which places
//! its legend and inset and writes the CSV of what it draws, and the sizes,
//! colours, markers and labels the figure families share.

use std::collections::BTreeSet;

use super::plot::{
    self, Color, Content, Corner, Figure, Panel, Series, Shape, Style, INSET_SIZE, PALETTE,
};
use super::tables::{csv_text, Curves, Fit, Group, Inputs, Mesh, F, PHI0};

/// A rendered-to-be figure with its CSV.
pub(super) struct Out {
    pub(super) stem: String,
    pub(super) figure: Figure,
    pub(super) csv: String,
}

#[derive(Default)]
pub(super) struct Collector {
    pub(super) outs: Vec<Out>,
    pub(super) skipped: Vec<(String, String)>,
}

impl Collector {
    pub(super) fn skip(&mut self, stem: impl Into<String>, reason: impl Into<String>) {
        self.skipped.push((stem.into(), reason.into()));
    }
}

/// A panel under construction: series carry a CSV name even when they stay
/// out of the legend; fitted or theory curves are marked so that the axis
/// ranges can follow the data rather than the (longer) curves.
pub(super) struct PanelB {
    pub(super) name: String,
    pub(super) panel: Panel,
    pub(super) series: Vec<(String, Series)>,
    /// Indices of the series that are curves (not data).
    pub(super) curves: Vec<usize>,
    /// Whether `fit_ranges_to_data` applies (insets show whole curves).
    pub(super) fit_to_data: bool,
    pub(super) inset: Option<Box<PanelB>>,
}

/// (on the left, at the top) of a corner.
pub(super) fn sides(corner: Corner) -> (bool, bool) {
    match corner {
        Corner::UpperLeft => (true, true),
        Corner::UpperRight => (false, true),
        Corner::LowerLeft => (true, false),
        Corner::LowerRight => (false, false),
    }
}

/// A panel's drawn points in axis units and its x and y spans ([`PanelB::frame`]).
pub(super) type Frame = (Vec<(f64, f64)>, Span, Span);

/// How many of `pts` (axis units) fall in the `fw` × `fh` fraction of the
/// plotting area at `corner`.
pub(super) fn covered(
    pts: &[(f64, f64)],
    xr: &Span,
    yr: &Span,
    corner: Corner,
    fw: f64,
    fh: f64,
) -> usize {
    let (left, top) = sides(corner);
    pts.iter()
        .filter(|p| {
            let u = (p.0 - xr.0) / (xr.1 - xr.0);
            let v = (p.1 - yr.0) / (yr.1 - yr.0);
            let inx = if left { u <= fw } else { u >= 1.0 - fw };
            let iny = if top { v >= 1.0 - fh } else { v <= fh };
            inx && iny
        })
        .count()
}

/// Bounds of values (transformed to log10 on log axes).
#[derive(Clone, Copy)]
pub(super) struct Span(pub(super) f64, pub(super) f64);

impl Span {
    pub(super) fn empty() -> Self {
        Span(f64::INFINITY, f64::NEG_INFINITY)
    }
    pub(super) fn add(&mut self, v: f64) {
        if v.is_finite() {
            self.0 = self.0.min(v);
            self.1 = self.1.max(v);
        }
    }
    pub(super) fn ok(&self) -> bool {
        self.0 <= self.1
    }
    fn contains(&self, v: f64) -> bool {
        v >= self.0 && v <= self.1
    }
    /// Widened to whole decades (of log10 values), at least one, nudged
    /// outwards: a tick exactly on the axis end may lose its label.
    pub(super) fn decades(&self) -> Span {
        Span(
            self.0.floor() - 1e-6,
            self.1.ceil().max(self.0.floor() + 1.0) + 1e-6,
        )
    }

    /// Widened by 5 % each side (a point gets a fixed half-width).
    fn padded(&self, log: bool) -> Span {
        let d = self.1 - self.0;
        if d > 0.0 {
            Span(self.0 - 0.05 * d, self.1 + 0.05 * d)
        } else if log {
            Span(self.0 - 0.3, self.1 + 0.3)
        } else {
            let h = (self.0.abs() * 0.1).max(1e-9);
            Span(self.0 - h, self.1 + h)
        }
    }
}

pub(super) fn tr(v: f64, log: bool) -> f64 {
    if !v.is_finite() || (log && v <= 0.0) {
        f64::NAN
    } else if log {
        v.log10()
    } else {
        v
    }
}

pub(super) fn untr(v: f64, log: bool) -> f64 {
    if log && v.fract() == 0.0 && v.abs() < 300.0 {
        10f64.powi(v as i32)
    } else if log {
        10f64.powf(v)
    } else {
        v
    }
}

impl PanelB {
    pub(super) fn new(name: &str, title: &str, x_label: &str, y_label: &str) -> Self {
        PanelB {
            name: name.into(),
            panel: Panel::new(title, x_label, y_label, Content::Series(Vec::new())),
            series: Vec::new(),
            curves: Vec::new(),
            fit_to_data: true,
            inset: None,
        }
    }

    /// Adds a data series named `name` (in the CSV; also in the legend if
    /// `legend`).
    pub(super) fn push(&mut self, name: impl Into<String>, legend: bool, mut s: Series) {
        let name = name.into();
        s.label = if legend { name.clone() } else { String::new() };
        self.series.push((name, s));
    }

    /// Adds a fitted or theory curve.
    pub(super) fn push_curve(&mut self, name: impl Into<String>, legend: bool, s: Series) {
        self.curves.push(self.series.len());
        self.push(name, legend, s);
    }

    fn is_empty(&self) -> bool {
        self.series.iter().all(|(_, s)| s.points.is_empty())
    }

    /// Transformed (x, y) of every point of the selected series, error-bar
    /// ends included.
    fn points(&self, curves: Option<bool>) -> Vec<(f64, f64)> {
        let (xl, yl) = (self.panel.x_log, self.panel.y_log);
        let mut out = Vec::new();
        for (i, (_, s)) in self.series.iter().enumerate() {
            if let Some(c) = curves {
                if self.curves.contains(&i) != c {
                    continue;
                }
            }
            let bars = matches!(s.style, Style::Bars { .. });
            for (k, &(x, y)) in s.points.iter().enumerate() {
                let (tx, ty) = (tr(x, xl), tr(y, yl));
                if !(tx.is_finite() && ty.is_finite()) {
                    continue;
                }
                out.push((tx, ty));
                if bars && !yl {
                    out.push((tx, 0.0));
                }
                if let Some(e) = s.y_err.as_ref().and_then(|v| v.get(k)).copied() {
                    if e.is_finite() && e > 0.0 {
                        out.push((tx, tr(y + e, yl)));
                        out.push((tx, tr(y - e, yl)));
                    }
                }
            }
        }
        out.retain(|p| p.0.is_finite() && p.1.is_finite());
        out
    }

    /// When the panel has curves and data, fixes the axis ranges to the data
    /// (and the parts of the curves over the data's x range).
    fn fit_ranges_to_data(&mut self) {
        if !self.fit_to_data
            || self.curves.is_empty()
            || self.panel.x_range.is_some()
            || self.panel.y_range.is_some()
        {
            return;
        }
        let data = self.points(Some(false));
        let mut xs = Span::empty();
        for p in &data {
            xs.add(p.0);
        }
        if !xs.ok() {
            return;
        }
        let (xl, yl) = (self.panel.x_log, self.panel.y_log);
        // log axes span whole decades so that they get several labelled ticks
        let xr = if xl { xs.decades() } else { xs.padded(false) };
        let mut ys = Span::empty();
        for p in data.iter().chain(self.points(Some(true)).iter()) {
            if xr.contains(p.0) {
                ys.add(p.1);
            }
        }
        let yr = if yl { ys.decades() } else { ys.padded(false) };
        self.panel.x_range = Some((untr(xr.0, xl), untr(xr.1, xl)));
        self.panel.y_range = Some((untr(yr.0, yl), untr(yr.1, yl)));
    }

    /// Gives log axes without a fixed range whole decades around all points.
    fn snap_log_ranges(&mut self) {
        let pts = self.points(None);
        if self.panel.x_log && self.panel.x_range.is_none() {
            let mut s = Span::empty();
            pts.iter().for_each(|p| s.add(p.0));
            if s.ok() {
                let d = s.decades();
                self.panel.x_range = Some((untr(d.0, true), untr(d.1, true)));
            }
        }
        if self.panel.y_log && self.panel.y_range.is_none() {
            let mut s = Span::empty();
            pts.iter().for_each(|p| s.add(p.1));
            if s.ok() {
                let d = s.decades();
                self.panel.y_range = Some((untr(d.0, true), untr(d.1, true)));
            }
        }
    }

    /// The drawn points in axis units (log10 on a log axis) and the axis
    /// spans they are drawn in, or `None` when there is nothing to place
    /// things around.
    pub(super) fn frame(&self) -> Option<Frame> {
        let pts = self.points(None);
        let (xl, yl) = (self.panel.x_log, self.panel.y_log);
        let range = |r: Option<(f64, f64)>, log: bool, k: usize| -> Span {
            match r {
                Some((a, b)) => Span(tr(a, log), tr(b, log)),
                None => {
                    let mut s = Span::empty();
                    for p in &pts {
                        s.add(if k == 0 { p.0 } else { p.1 });
                    }
                    s.padded(log)
                }
            }
        };
        let xr = range(self.panel.x_range, xl, 0);
        let yr = range(self.panel.y_range, yl, 1);
        (xr.ok() && yr.ok() && xr.1 > xr.0 && yr.1 > yr.0).then_some((pts, xr, yr))
    }

    /// Moves the inset to a corner where it does not overlap the legend
    /// (`legend`: its width and height as fractions of the plotting area)
    /// if one is left, covering the fewest points there, and shrinks it from
    /// 47 % of each side to 34 % when that frees a corner of both; the
    /// requested corner wins ties. Called after the legend is placed, so it sees the ranges the
    /// legend made room in.
    pub(super) fn place_inset(&mut self, legend: Option<(f64, f64)>) {
        if self.inset.as_ref().is_none_or(|i| i.is_empty()) {
            return;
        }
        let Some((pts, xr, yr)) = self.frame() else {
            return;
        };
        // The inset at `c`, taking `f` of each side (its size and a small
        // gap), overlaps the legend.
        let clashes = |c: Corner, f: f64| match (self.panel.legend, legend) {
            (Some(l), Some((fw, fh))) => {
                let ((cl, ct), (ll, lt)) = (sides(c), sides(l));
                (ct == lt && f + fw > 1.0) || (cl == ll && f + fh > 1.0)
            }
            _ => false,
        };
        let pref = self.panel.inset_corner;
        let corners = [
            pref,
            Corner::UpperLeft,
            Corner::UpperRight,
            Corner::LowerLeft,
            Corner::LowerRight,
        ];
        // (clashes with the legend, points covered) of the best corner: free of
        // both beats anything; otherwise no clash, then fewer points, at the
        // largest size.
        let mut best: Option<((bool, usize), Corner, f64)> = None;
        for size in [INSET_SIZE, 0.40, 0.34] {
            for c in corners
                .into_iter()
                .filter(|&c| self.panel.legend != Some(c))
            {
                let f = size + 0.03;
                let key = (clashes(c, f), covered(&pts, &xr, &yr, c, f, f));
                let better = match best {
                    None => true,
                    Some((k, _, _)) => {
                        let free = key == (false, 0);
                        (free && k != (false, 0)) || (size == INSET_SIZE && key < k)
                    }
                };
                if better {
                    best = Some((key, c, size));
                }
            }
            if matches!(best, Some(((false, 0), _, _))) {
                break;
            }
        }
        if let Some((_, c, size)) = best {
            self.panel.inset_corner = c;
            self.panel.inset_size = size;
        }
    }

    /// Moves the legend to the corner where it covers the fewest points
    /// (the requested corner wins ties; the inset's corner is avoided).
    /// `plot_px` is the approximate plotting-area size, `s` the panel's
    /// scale (`plot::panel_scale`). Returns the legend's width and height
    /// as fractions of the plotting area.
    pub(super) fn place_legend(&mut self, plot_px: (f64, f64), s: f64) -> Option<(f64, f64)> {
        let pref = self.panel.legend?;
        let labels: Vec<&str> = self
            .series
            .iter()
            .map(|(_, s)| s.label.as_str())
            .filter(|l| !l.is_empty())
            .collect();
        if labels.is_empty() {
            return None;
        }
        // The box as drawn, and the 5 px plotters keeps from the edges.
        let (w, h) = plot::legend_box(&labels, s)?;
        let fw = ((w + 5.0) / plot_px.0).min(0.95);
        let fh = ((h + 5.0) / plot_px.1).min(0.95);
        let (pts, xr, yr) = self.frame()?;
        let inset_corner = self
            .inset
            .as_ref()
            .filter(|i| !i.is_empty())
            .map(|_| self.panel.inset_corner);
        let mut best: Option<(usize, Corner)> = None;
        let mut best_upper: Option<(usize, Corner)> = None;
        for corner in [
            pref,
            Corner::UpperRight,
            Corner::UpperLeft,
            Corner::LowerRight,
            Corner::LowerLeft,
        ] {
            if Some(corner) == inset_corner {
                continue;
            }
            let count = covered(&pts, &xr, &yr, corner, fw, fh);
            if !matches!(best, Some((c, _)) if c <= count) {
                best = Some((count, corner));
            }
            let upper = matches!(corner, Corner::UpperLeft | Corner::UpperRight);
            if upper && !matches!(best_upper, Some((c, _)) if c <= count) {
                best_upper = Some((count, corner));
            }
        }
        // when no corner is free, room is made above the data rather than below
        if best.is_some_and(|(c, _)| c > 0) && fh < 0.5 && best_upper.is_some() {
            best = best_upper;
        }
        if let Some((count, c)) = best {
            self.panel.legend = Some(c);
            // still covering data: make room above (or below) the data
            if count > 0 && fh < 0.5 && !self.panel.y_log {
                let span = (yr.1 - yr.0) / (1.0 - fh - 0.03);
                let top = matches!(c, Corner::UpperLeft | Corner::UpperRight);
                let r = if top {
                    (yr.0, yr.0 + span)
                } else {
                    (yr.1 - span, yr.1)
                };
                self.panel.y_range = Some(r);
            } else if count > 0 && fh < 0.5 {
                // log axis: add whole decades
                let extra = ((yr.1 - yr.0) * fh / (1.0 - fh)).ceil().max(1.0);
                let top = matches!(c, Corner::UpperLeft | Corner::UpperRight);
                let r = if top {
                    (yr.0, yr.1 + extra)
                } else {
                    (yr.0 - extra, yr.1)
                };
                self.panel.y_range = Some((untr(r.0, true), untr(r.1, true)));
            }
        }
        Some((fw, fh))
    }

    /// Finishes the panel, appending its drawn data to `csv`. `cell_px` is
    /// the pixel size of the grid cell the panel is drawn in.
    fn finish(mut self, csv: &mut String, cell_px: (f64, f64)) -> Panel {
        self.fit_ranges_to_data();
        self.snap_log_ranges();
        let s = plot::panel_scale(cell_px.0, cell_px.1);
        let legend = self.place_legend((cell_px.0 * 0.8, cell_px.1 * 0.7), s);
        self.place_inset(legend);
        let mut p = self.panel;
        for (name, s) in &self.series {
            let errs = s.y_err.as_deref().unwrap_or(&[]);
            for (i, &(x, y)) in s.points.iter().enumerate() {
                let drawn = x.is_finite()
                    && y.is_finite()
                    && (!p.x_log || x > 0.0)
                    && (!p.y_log || y > 0.0);
                if !drawn {
                    continue;
                }
                let e = errs.get(i).copied().unwrap_or(f64::NAN);
                csv_row(
                    csv,
                    &[&self.name, &csv_text(name), &num(x), &num(y), &num(e)],
                );
            }
        }
        p.content = Content::Series(self.series.into_iter().map(|(_, s)| s).collect());
        if let Some(inset) = self.inset {
            if !inset.is_empty() {
                // the inset is drawn at 47 % of the plotting area, fonts at 80 %
                let ic = (cell_px.0 * 0.8 * 0.47 / 0.8, cell_px.1 * 0.7 * 0.47 / 0.8);
                p.inset = Some(Box::new(inset.finish(csv, ic)));
            }
        }
        p
    }
}

pub(super) fn num(v: f64) -> String {
    format!("{v}")
}

pub(super) fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

pub(super) fn csv_row(csv: &mut String, fields: &[&str]) {
    let line: Vec<String> = fields.iter().map(|f| csv_field(f)).collect();
    csv.push_str(&line.join(","));
    csv.push('\n');
}

/// A figure of series panels; CSV columns `panel,series,x,y,y_err`.
pub(super) fn series_figure(
    stem: String,
    title: String,
    size: (u32, u32),
    grid: (usize, usize),
    panels: Vec<PanelB>,
) -> Out {
    let mut csv = String::from("panel,series,x,y,y_err\n");
    let cell = (
        f64::from(size.0) / grid.1 as f64,
        f64::from(size.1) / grid.0 as f64,
    );
    let panels = panels
        .into_iter()
        .map(|p| p.finish(&mut csv, cell))
        .collect();
    Out {
        stem,
        figure: Figure {
            width: size.0,
            height: size.1,
            title: Some(title),
            rows: grid.0,
            cols: grid.1,
            panels,
        },
        csv,
    }
}

pub(super) const SINGLE: (u32, u32) = (1200, 900);
pub(super) const GRID22: (u32, u32) = (1200, 900);
pub(super) const PAIR: (u32, u32) = (1400, 700);
pub(super) const TRIPLE: (u32, u32) = (1800, 650);

/// Data colour i (the palette without black, which is kept for fits).
pub(super) fn color(i: usize) -> Color {
    const ORDER: [usize; 7] = [0, 1, 2, 3, 4, 5, 7];
    PALETTE[ORDER[i % ORDER.len()]]
}

pub(super) const BLACK: Color = PALETTE[6];

/// Marker shape for data colour index i (cycles once the colours repeat).
pub(super) fn shape_for(i: usize) -> Shape {
    [Shape::Circle, Shape::Square, Shape::Triangle, Shape::Cross][(i / 7) % 4]
}

/// Marker shape of a layer.
pub(super) fn layer_shape(layer: &str) -> Shape {
    match layer {
        "a" => Shape::Circle,
        "b" => Shape::Triangle,
        "c" => Shape::Square,
        _ => Shape::Cross,
    }
}

pub(super) fn phi0_label(phi0: f64) -> String {
    format!("{PHI0} = {phi0}")
}

/// Distinct φ̃0 of the meshes, ascending.
pub(super) fn phi0s(meshes: &[&Mesh]) -> Vec<f64> {
    let s: BTreeSet<F> = meshes.iter().map(|m| F(m.phi0)).collect();
    s.into_iter().map(|f| f.0).collect()
}

/// Distinct layers of the meshes, sorted.
pub(super) fn layers_of(meshes: &[&Mesh]) -> Vec<String> {
    let s: BTreeSet<&str> = meshes.iter().map(|m| m.layer.as_str()).collect();
    s.into_iter().map(String::from).collect()
}

/// (x, y) points with y errors, sorted by x (stable).
pub(super) fn xy_err(
    meshes: &[&Mesh],
    x: impl Fn(&Mesh) -> f64,
    y: impl Fn(&Mesh) -> f64,
    err: impl Fn(&Mesh) -> f64,
) -> Series {
    let mut v: Vec<(f64, f64, f64)> = meshes.iter().map(|m| (x(m), y(m), err(m))).collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    Series::new(
        "",
        Style::Markers {
            color: BLACK,
            shape: Shape::Circle,
        },
        v.iter().map(|p| (p.0, p.1)).collect(),
    )
    .with_y_err(v.iter().map(|p| p.2).collect())
}

pub(super) fn styled(mut s: Series, style: Style) -> Series {
    s.style = style;
    s
}

pub(super) fn line(color: Color, dashed: bool) -> Style {
    Style::Line { color, dashed }
}

/// A curve of `curves.csv` for the group: layers "ab" if present, else the
/// first layers value in sorted order.
pub(super) fn pick_curve<'a>(
    curves: &'a Curves,
    g: &Group,
    curve: &str,
) -> Option<(&'a str, &'a [(f64, f64)])> {
    let key = (g.clone(), curve.to_string(), "ab".to_string());
    if let Some(v) = curves.get(&key) {
        return Some(("ab", v));
    }
    curves
        .range((g.clone(), curve.to_string(), String::new())..)
        .take_while(|((gg, c, _), _)| gg == g && c == curve)
        .map(|((_, _, l), v)| (l.as_str(), v.as_slice()))
        .next()
}

pub(super) fn layers_text(l: &str) -> String {
    if l == "ab" {
        "a+b".into()
    } else {
        l.to_string()
    }
}

/// Adds the in-fit mesh points of a group to a panel: colour per φ̃0, marker
/// shape per layer; the first series of each φ̃0 carries the legend entry.
pub(super) fn add_fit_points(
    p: &mut PanelB,
    meshes: &[&Mesh],
    x: impl Fn(&Mesh) -> f64 + Copy,
    y: impl Fn(&Mesh) -> f64 + Copy,
    err: impl Fn(&Mesh) -> f64 + Copy,
    legend: bool,
) {
    let fit: Vec<&Mesh> = meshes.iter().copied().filter(|m| m.in_fit).collect();
    for (i, phi0) in phi0s(&fit).into_iter().enumerate() {
        let at: Vec<&Mesh> = fit.iter().copied().filter(|m| m.phi0 == phi0).collect();
        for (j, layer) in layers_of(&at).iter().enumerate() {
            let sel: Vec<&Mesh> = at.iter().copied().filter(|m| &m.layer == layer).collect();
            let s = styled(
                xy_err(&sel, x, y, err),
                Style::Markers {
                    color: color(i),
                    shape: layer_shape(layer),
                },
            );
            let name = format!("{}, ({layer})", phi0_label(phi0));
            if j == 0 && legend {
                // legend text without the layer: shapes are explained in the title
                p.push(phi0_label(phi0), true, s);
                if let Some((n, _)) = p.series.last_mut() {
                    *n = name;
                }
            } else {
                p.push(name, false, s);
            }
        }
    }
}

/// Panel-title note explaining the marker shapes of the layers present.
pub(super) fn shapes_note(meshes: &[&Mesh]) -> String {
    let fit: Vec<&Mesh> = meshes.iter().copied().filter(|m| m.in_fit).collect();
    let parts: Vec<String> = layers_of(&fit)
        .iter()
        .map(|l| {
            let glyph = match layer_shape(l) {
                Shape::Circle => "●",
                Shape::Triangle => "▲",
                Shape::Square => "■",
                Shape::Cross => "×",
            };
            format!("{glyph} ({l})")
        })
        .collect();
    parts.join(", ")
}

/// Label for a fit curve, e.g. "fit a+b: φ_T = 0.84, α_T = 1.5".
pub(super) fn fit_label(
    kind: &str,
    fit: Option<&Fit>,
    layers: &str,
    shown: &[(&str, &str, &str)],
) -> String {
    let mut s = format!("{kind} ({})", layers_text(layers));
    if let Some(f) = fit {
        let parts: Vec<String> = shown
            .iter()
            .filter_map(|(name, prefix, sym)| {
                f.param(name, prefix)
                    .map(|p| format!("{sym} = {}", sig3(p.value)))
            })
            .collect();
        if !parts.is_empty() {
            s = format!("{s}: {}", parts.join(", "));
        }
    }
    s
}

/// A legend-only note that a fit failed (its status message, shortened).
pub(super) fn failed_fit_note(p: &mut PanelB, fit: Option<&Fit>, what: &str) {
    if let Some(f) = fit.filter(|f| !f.ok()) {
        let mut msg: String = f.status.chars().take(40).collect();
        if f.status.chars().count() > 40 {
            msg.push('…');
        }
        p.push(
            format!("{what} failed: {msg}"),
            true,
            Series::new("", line(Color(150, 150, 150), true), Vec::new()),
        );
    }
}

/// Formats a number with 3 significant digits for legends (deterministic).
pub(super) fn sig3(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let e = v.abs().log10().floor() as i32;
    let d = (2 - e).clamp(0, 8) as usize;
    let s = format!("{v:.d$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    s.replace('-', "\u{2212}")
}

/// Checks that the named inputs are present; otherwise records a skip.
pub(super) fn need(inp: &Inputs, c: &mut Collector, stem: &str, names: &[&str]) -> bool {
    let missing: Vec<&str> = names
        .iter()
        .copied()
        .filter(|n| match *n {
            "meshes.csv" => inp.meshes.is_none(),
            "curves.csv" => inp.curves.is_none(),
            "fits.json" => inp.fits.is_none(),
            "tg_center.csv" => inp.tg.is_none(),
            "ejecta.csv" => inp.ejecta.is_none(),
            _ => false,
        })
        .collect();
    if !missing.is_empty() {
        c.skip(stem, inp.missing(&missing));
        return false;
    }
    if names.contains(&"meshes.csv") && inp.meshes.as_ref().is_some_and(|m| m.is_empty()) {
        let path = inp.dir.join("meshes.csv");
        c.skip(stem, format!("{} has no rows", path.display()));
        return false;
    }
    true
}
