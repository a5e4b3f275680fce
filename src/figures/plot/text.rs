//! Text: the embedded font, the sizes of a panel's text and marks
//! ([`Metrics`]), and titles.

use std::sync::OnceLock;

use plotters::backend::DrawingBackend;
use plotters::coord::Shift;
use plotters::drawing::DrawingArea;
use plotters::element::Text;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{register_font, FontDesc, FontFamily, FontStyle, TextStyle, BLACK};

use super::model::{de, PlotError};

/// The embedded DejaVu Sans font (see `assets/fonts/LICENSE-DejaVu.txt`).
static FONT_BYTES: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/fonts/DejaVuSans.ttf"
));

pub(super) fn ensure_font() -> Result<(), PlotError> {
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

pub(super) fn font(size: f64) -> TextStyle<'static> {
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

/// Sizes in pixels for one panel.
#[derive(Clone, Copy, Debug)]
pub(super) struct Metrics {
    pub(super) title: f64,
    pub(super) label: f64,
    pub(super) tick: f64,
    pub(super) legend: f64,
    pub(super) marker: f64,
    pub(super) line: u32,
    pub(super) pad: f64,
}

impl Metrics {
    pub(super) fn for_panel(w: u32, h: u32) -> Self {
        Metrics::at_scale(panel_scale(w as f64, h as f64))
    }

    /// The sizes of a 600 × 450 panel, times `s`.
    pub(super) fn at_scale(s: f64) -> Self {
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

    pub(super) fn scaled(&self, f: f64) -> Self {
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

/// Draws `text` centred in a strip at the top of `area`; returns the rest.
pub(super) fn with_title<DB: DrawingBackend>(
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
