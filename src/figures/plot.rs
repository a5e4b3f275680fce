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

use std::fmt;
use std::sync::OnceLock;

use plotters::backend::{BitMapBackend, DrawingBackend, SVGBackend};
use plotters::chart::{
    ChartBuilder, ChartContext, LabelAreaPosition, SeriesAnno, SeriesLabelPosition,
};
use plotters::coord::cartesian::Cartesian2d;
use plotters::coord::combinators::{IntoLogRange, LogCoord};
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::drawing::{DrawingArea, IntoDrawingArea};
use plotters::element::{
    Circle, Cross, EmptyElement, MultiLineText, PathElement, Rectangle, Text, TriangleMarker,
};
use plotters::series::{DashedLineSeries, LineSeries};
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{
    register_font, Color as _, FontDesc, FontFamily, FontStyle, RGBColor, ShapeStyle, TextStyle,
    BLACK, TRANSPARENT, WHITE,
};

/// The embedded DejaVu Sans font (see `assets/fonts/LICENSE-DejaVu.txt`).
static FONT_BYTES: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/fonts/DejaVuSans.ttf"
));

/// Largest accepted figure side in pixels.
pub const MAX_SIDE: u32 = 16384;

// ---------------------------------------------------------------------------
// Public data model
// ---------------------------------------------------------------------------

/// An sRGB colour with 8 bits per channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Color(pub u8, pub u8, pub u8);

impl Color {
    fn rgb(self) -> RGBColor {
        RGBColor(self.0, self.1, self.2)
    }
}

/// Okabe–Ito colour-blind-safe palette, ordered for use on a white
/// background: blue, vermillion, bluish green, orange, reddish purple,
/// sky blue, black, yellow (yellow last: it has little contrast on white).
pub const PALETTE: [Color; 8] = [
    Color(0, 114, 178),
    Color(213, 94, 0),
    Color(0, 158, 115),
    Color(230, 159, 0),
    Color(204, 121, 167),
    Color(86, 180, 233),
    Color(0, 0, 0),
    Color(240, 228, 66),
];

/// The default size of an inset, as a fraction of each side of the plotting area.
pub const INSET_SIZE: f64 = 0.47;

/// A corner of a panel's plotting area (used for legends and insets).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Corner {
    /// Top left.
    #[default]
    UpperLeft,
    /// Top right.
    UpperRight,
    /// Bottom left.
    LowerLeft,
    /// Bottom right.
    LowerRight,
}

/// Marker shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Shape {
    /// Filled circle.
    Circle,
    /// Filled square.
    Square,
    /// Filled upward triangle.
    Triangle,
    /// Diagonal cross (stroked).
    Cross,
}

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Style {
    /// Markers only.
    Markers {
        /// Marker colour.
        color: Color,
        /// Marker shape.
        shape: Shape,
    },
    /// A polyline through the points in their given order; a skipped
    /// (non-finite or, on a log axis, non-positive) point breaks the line.
    Line {
        /// Line colour.
        color: Color,
        /// Dashed instead of solid.
        dashed: bool,
    },
    /// A solid polyline with markers on top.
    MarkersAndLine {
        /// Line and marker colour.
        color: Color,
        /// Marker shape.
        shape: Shape,
    },
    /// A histogram: each point is (x centre, height). Bar edges lie half-way
    /// between neighbouring centres (geometric mean on a log x axis); the
    /// outer edges mirror the nearest inner spacing; a lone bar is one unit
    /// wide (one decade on a log x axis). Bars start at y = 0 (at the lower
    /// axis limit on a log y axis).
    Bars {
        /// Bar colour.
        color: Color,
    },
}

impl Style {
    fn color(&self) -> Color {
        match *self {
            Style::Markers { color, .. }
            | Style::Line { color, .. }
            | Style::MarkersAndLine { color, .. }
            | Style::Bars { color } => color,
        }
    }
}

/// One data series of a panel.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend text; an empty label keeps the series out of the legend.
    pub label: String,
    /// Drawing style.
    pub style: Style,
    /// Data points (x, y). Non-finite points are skipped, as are points with
    /// a non-positive coordinate on a log axis.
    pub points: Vec<(f64, f64)>,
    /// Optional symmetric error bars (y ± err), one per point; non-finite or
    /// negative entries and missing trailing entries draw no bar.
    pub y_err: Option<Vec<f64>>,
}

impl Series {
    /// A series without error bars.
    pub fn new(label: impl Into<String>, style: Style, points: Vec<(f64, f64)>) -> Self {
        Series {
            label: label.into(),
            style,
            points,
            y_err: None,
        }
    }

    /// The same series with symmetric error bars.
    pub fn with_y_err(mut self, y_err: Vec<f64>) -> Self {
        self.y_err = Some(y_err);
        self
    }
}

/// A filled disk of a scene; position and radius in data units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Disk {
    /// Centre x.
    pub x: f64,
    /// Centre y.
    pub y: f64,
    /// Radius in data units (drawn at least 1 px).
    pub r: f64,
    /// Fill colour.
    pub color: Color,
}

/// A straight line segment of a scene; end points in data units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Start x.
    pub x0: f64,
    /// Start y.
    pub y0: f64,
    /// End x.
    pub x1: f64,
    /// End y.
    pub y1: f64,
    /// Stroke width in PIXELS (not data units), rounded, at least 1 px.
    pub width: f64,
    /// Stroke colour.
    pub color: Color,
}

/// What a panel shows.
#[derive(Clone, Debug, PartialEq)]
pub enum Content {
    /// Data series on ordinary axes.
    Series(Vec<Series>),
    /// A scene drawn with equal aspect ratio: filled disks and line segments.
    /// Disks are drawn first, segments on top. The panel's log flags are
    /// ignored. `legend` lists (label, colour) entries shown as filled
    /// circles when the panel has a legend corner.
    Scene {
        /// Filled disks.
        disks: Vec<Disk>,
        /// Line segments.
        segments: Vec<Segment>,
        /// Legend entries.
        legend: Vec<(String, Color)>,
    },
}

/// One panel (one set of axes) of a figure.
#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    /// Title above the panel (empty: none).
    pub title: String,
    /// x-axis label (Unicode allowed, as far as DejaVu Sans covers it).
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// Logarithmic x axis (base 10).
    pub x_log: bool,
    /// Logarithmic y axis (base 10).
    pub y_log: bool,
    /// Fixed x range (lo, hi); None: from the data with a margin (log axes:
    /// positive data only, widened to whole decades). A range that is not
    /// finite, empty, or non-positive on a log axis is ignored.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range, as for `x_range`.
    pub y_range: Option<(f64, f64)>,
    /// What to draw.
    pub content: Content,
    /// A small panel drawn over `inset_corner` of this panel's plotting area
    /// on an opaque white background (it hides data beneath it).
    pub inset: Option<Box<Panel>>,
    /// Where the inset goes.
    pub inset_corner: Corner,
    /// The inset's width and height, as fractions of the plotting area's.
    pub inset_size: f64,
    /// Legend corner; None: no legend.
    pub legend: Option<Corner>,
}

impl Panel {
    /// A panel with the given title, axis labels and content; linear axes,
    /// automatic ranges, no inset, no legend.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
        content: Content,
    ) -> Self {
        Panel {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            x_log: false,
            y_log: false,
            x_range: None,
            y_range: None,
            content,
            inset: None,
            inset_corner: Corner::UpperLeft,
            inset_size: INSET_SIZE,
            legend: None,
        }
    }
}

impl Default for Panel {
    fn default() -> Self {
        Panel::new("", "", "", Content::Series(Vec::new()))
    }
}

/// A figure: panels laid out row-major in a `rows` × `cols` grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Optional title above the grid.
    pub title: Option<String>,
    /// Grid rows.
    pub rows: usize,
    /// Grid columns.
    pub cols: usize,
    /// Panels, row-major; at most rows × cols (missing cells stay blank).
    pub panels: Vec<Panel>,
}

/// Why rendering failed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PlotError {
    /// The embedded font could not be registered.
    Font(String),
    /// Bad figure geometry (zero or huge size, too many panels, empty grid).
    Layout(String),
    /// A plotters drawing error.
    Drawing(String),
    /// PNG encoding failed.
    Encode(String),
    /// PNG decoding failed.
    Decode(String),
}

impl fmt::Display for PlotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlotError::Font(m) => write!(f, "font error: {m}"),
            PlotError::Layout(m) => write!(f, "layout error: {m}"),
            PlotError::Drawing(m) => write!(f, "drawing error: {m}"),
            PlotError::Encode(m) => write!(f, "PNG encode error: {m}"),
            PlotError::Decode(m) => write!(f, "PNG decode error: {m}"),
        }
    }
}

impl std::error::Error for PlotError {}

fn de<E: fmt::Display>(e: E) -> PlotError {
    PlotError::Drawing(e.to_string())
}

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
// Fonts and sizes
// ---------------------------------------------------------------------------

fn ensure_font() -> Result<(), PlotError> {
    static INIT: OnceLock<bool> = OnceLock::new();
    let ok = *INIT.get_or_init(|| {
        ["sans-serif", "serif", "monospace"]
            .iter()
            .all(|name| register_font(name, FontStyle::Normal, FONT_BYTES).is_ok())
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font(
            "embedded DejaVu Sans could not be parsed".into(),
        ))
    }
}

fn font(size: f64) -> TextStyle<'static> {
    TextStyle::from(FontDesc::new(
        FontFamily::SansSerif,
        size,
        FontStyle::Normal,
    ))
    .color(&BLACK)
}

/// The scale of a panel of `w` × `h` pixels: its sizes are those of a
/// 600 × 450 panel times this.
pub(crate) fn panel_scale(w: f64, h: f64) -> f64 {
    (w / 600.0).min(h / 450.0).clamp(0.55, 3.0)
}

/// Width and height in pixels of the legend box that a panel of scale `s`
/// ([`panel_scale`]) draws for `labels` (laid out as plotters lays out
/// series labels: the text block, the glyph area and a margin on each side),
/// or `None` if the embedded font cannot be used.
pub(crate) fn legend_box(labels: &[&str], s: f64) -> Option<(f64, f64)> {
    ensure_font().ok()?;
    let m = Metrics::at_scale(s);
    let style = font(m.legend);
    let mut text = MultiLineText::<_, &str>::new((0, 0), &style);
    for l in labels {
        text.push_line(*l);
    }
    let (w, h) = text.estimate_dimension().ok()?;
    let (margin, glyphs) = legend_spacing(&m);
    Some((
        f64::from(w + glyphs + 2 * margin),
        f64::from(h + 2 * margin),
    ))
}

/// A legend's margin and glyph area, in pixels (as drawn).
fn legend_spacing(m: &Metrics) -> (i32, i32) {
    (
        (m.pad * 0.8).round() as i32,
        (m.legend * 2.2).round() as i32,
    )
}

/// Sizes in pixels for one panel.
#[derive(Clone, Copy, Debug)]
struct Metrics {
    title: f64,
    label: f64,
    tick: f64,
    legend: f64,
    marker: f64,
    line: u32,
    pad: f64,
}

impl Metrics {
    fn for_panel(w: u32, h: u32) -> Self {
        Metrics::at_scale(panel_scale(w as f64, h as f64))
    }

    /// The sizes of a 600 × 450 panel, times `s`.
    fn at_scale(s: f64) -> Self {
        Metrics {
            title: 21.0 * s,
            label: 19.0 * s,
            tick: 16.0 * s,
            legend: 16.0 * s,
            marker: 4.5 * s,
            line: (2.0 * s).round().max(1.0) as u32,
            pad: 8.0 * s,
        }
    }

    fn scaled(&self, f: f64) -> Self {
        Metrics {
            title: self.title * f,
            label: self.label * f,
            tick: self.tick * f,
            legend: self.legend * f,
            marker: self.marker * f,
            line: ((self.line as f64) * f).round().max(1.0) as u32,
            pad: self.pad * f,
        }
    }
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

/// Label area sizes and tick counts for a chart.
struct Layout {
    left: u32,
    bottom: u32,
    right: u32,
    top: u32,
    margin_left: u32,
    nx: usize,
    ny: usize,
}

fn layout_for<DB: DrawingBackend>(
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
fn decade_stride<DB: DrawingBackend>(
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

/// Draws `text` centred in a strip at the top of `area`; returns the rest.
fn with_title<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    size: f64,
    pad: f64,
) -> Result<DrawingArea<DB, Shift>, PlotError> {
    let strip = (size * 1.25 + pad).round() as u32;
    let (w, h) = area.dim_in_pixel();
    if strip >= h {
        return Ok(area.clone());
    }
    let (top, rest) = area.split_vertically(strip);
    let style = font(size).pos(Pos::new(HPos::Center, VPos::Center));
    let y = (pad + size * 1.25 / 2.0).round() as i32;
    top.draw(&Text::new(text.to_string(), (w as i32 / 2, y), style))
        .map_err(de)?;
    Ok(rest)
}

fn chart_builder<'a, 'b, DB: DrawingBackend>(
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

// ---------------------------------------------------------------------------
// Axes: ranges, transforms, tick labels
// ---------------------------------------------------------------------------

/// One axis: range and scale.
#[derive(Clone, Copy, Debug)]
struct Axis {
    lo: f64,
    hi: f64,
    log: bool,
}

impl Axis {
    fn t(&self, v: f64) -> f64 {
        if self.log {
            v.log10()
        } else {
            v
        }
    }
    fn inv(&self, v: f64) -> f64 {
        if self.log {
            10f64.powf(v)
        } else {
            v
        }
    }
    fn tlo(&self) -> f64 {
        self.t(self.lo)
    }
    fn thi(&self) -> f64 {
        self.t(self.hi)
    }
    fn contains(&self, v: f64) -> bool {
        let eps = (self.thi() - self.tlo()) * 1e-9;
        let tv = self.t(v);
        tv >= self.tlo() - eps && tv <= self.thi() + eps
    }
    /// Whether a value can be placed on this axis at all.
    fn ok(&self, v: f64) -> bool {
        v.is_finite() && (!self.log || v > 0.0)
    }

    fn key_points(&self, n: usize) -> Vec<f64> {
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
    fn formatter(&self, n: usize, every: usize) -> impl Fn(&f64) -> String + 'static {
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

fn fmt_linear(v: f64, step: f64, big: f64) -> String {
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

fn superscript(e: i32) -> String {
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
fn make_axis(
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
struct Bounds(Option<(f64, f64)>);

impl Bounds {
    fn add(&mut self, v: f64) {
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
fn clip_segment(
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

type Chart<'a, DB, X, Y> = ChartContext<'a, DB, Cartesian2d<X, Y>>;

#[allow(clippy::too_many_arguments)]
fn draw_mesh<'a, DB, X, Y>(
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

/// Runs `$body` with `$mk` bound to a closure mapping a position to the
/// marker element of the given shape (each shape has its own element type).
macro_rules! for_marker {
    ($shape:expr, $r:expr, $c:expr, $lw:expr, |$mk:ident| $body:expr) => {{
        let (r, c, lw): (i32, RGBColor, u32) = ($r, $c, $lw);
        match $shape {
            Shape::Circle => {
                let $mk = move |pt| Circle::new(pt, r, c.filled());
                $body
            }
            Shape::Square => {
                let s = (r as f64 * 0.9).round() as i32;
                let $mk =
                    move |pt| EmptyElement::at(pt) + Rectangle::new([(-s, -s), (s, s)], c.filled());
                $body
            }
            Shape::Triangle => {
                let t = (r as f64 * 1.25).round() as i32;
                let $mk = move |pt| TriangleMarker::new(pt, t, c.filled());
                $body
            }
            Shape::Cross => {
                let $mk = move |pt| Cross::new(pt, r, c.stroke_width(lw.max(2)));
                $body
            }
        }
    }};
}

/// Attaches the legend glyph for a series style to a legend entry.
fn attach_legend<'a, DB: DrawingBackend + 'a>(
    anno: &mut SeriesAnno<'a, DB>,
    style: Style,
    m: &Metrics,
) {
    let w = (m.legend * 1.8).round() as i32;
    let r = m.marker.round().max(2.0) as i32;
    let c = style.color().rgb();
    let lw = m.line;
    match style {
        Style::Line { dashed: false, .. } => {
            anno.legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + w, y)], c.stroke_width(lw))
            });
        }
        Style::Line { dashed: true, .. } => {
            let d = w / 3;
            anno.legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (d, 0)], c.stroke_width(lw))
                    + PathElement::new(vec![(2 * d, 0), (w, 0)], c.stroke_width(lw))
            });
        }
        Style::Markers { shape, .. } => for_marker!(shape, r, c, lw, |mk| {
            anno.legend(move |(x, y)| EmptyElement::at((x, y)) + mk((w / 2, 0)));
        }),
        Style::MarkersAndLine { shape, .. } => for_marker!(shape, r, c, lw, |mk| {
            anno.legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (w, 0)], c.stroke_width(lw))
                    + mk((w / 2, 0))
            });
        }),
        Style::Bars { .. } => {
            let hh = (m.legend * 0.4).round() as i32;
            anno.legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + Rectangle::new([(0, -hh), (w, hh)], c.mix(0.75).filled())
                    + Rectangle::new([(0, -hh), (w, hh)], c.stroke_width(1))
            });
        }
    }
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
        let (margin, glyphs) = legend_spacing(m);
        chart
            .configure_series_labels()
            .position(match corner {
                Corner::UpperLeft => SeriesLabelPosition::UpperLeft,
                Corner::UpperRight => SeriesLabelPosition::UpperRight,
                Corner::LowerLeft => SeriesLabelPosition::LowerLeft,
                Corner::LowerRight => SeriesLabelPosition::LowerRight,
            })
            .margin(margin)
            .legend_area_size(glyphs)
            .label_font(font(m.legend))
            .background_style(WHITE.mix(0.9))
            .border_style(RGBColor(110, 110, 110))
            .draw()
            .map_err(de)?;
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

// ---------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------

#[cfg(test)]
mod tests {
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
}
