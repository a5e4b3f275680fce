//! The renderer's data model: figures, panels, series, scenes, styles and
//! the error type. It imports nothing of the renderer.

use std::fmt;

use plotters::style::RGBColor;

/// An sRGB colour with 8 bits per channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Color(pub u8, pub u8, pub u8);

impl Color {
    pub(super) fn rgb(self) -> RGBColor {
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
    pub(super) fn color(&self) -> Color {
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

pub(super) fn de<E: fmt::Display>(e: E) -> PlotError {
    PlotError::Drawing(e.to_string())
}
