//! Legends: the size of a legend box, the glyph of each series style, and
//! the drawing of a chart's legend.

use plotters::backend::DrawingBackend;
use plotters::chart::{SeriesAnno, SeriesLabelPosition};
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::element::{
    Circle, Cross, EmptyElement, MultiLineText, PathElement, Rectangle, TriangleMarker,
};
use plotters::style::{Color as _, RGBColor, WHITE};

use super::axes::Chart;
use super::marker::for_marker;
use super::model::{de, Corner, PlotError, Shape, Style};
use super::text::{ensure_font, font, Metrics};

/// Width and height in pixels of the legend box that a panel of scale `s`
/// ([`panel_scale`](super::panel_scale)) draws for `labels` (laid out as
/// plotters lays out series labels: the text block, the glyph area and a
/// margin on each side), or `None` if the embedded font cannot be used.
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
pub(super) fn legend_spacing(m: &Metrics) -> (i32, i32) {
    (
        (m.pad * 0.8).round() as i32,
        (m.legend * 2.2).round() as i32,
    )
}

/// Attaches the legend glyph for a series style to a legend entry.
pub(super) fn attach_legend<'a, DB: DrawingBackend + 'a>(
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

/// Draws the legend of a chart's labelled series at `corner`.
pub(super) fn draw_legend<'a, DB, X, Y>(
    chart: &mut Chart<'a, DB, X, Y>,
    corner: Corner,
    m: &Metrics,
) -> Result<(), PlotError>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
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
    Ok(())
}
