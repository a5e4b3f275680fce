//! Figures of the study, drawn from the reduce stage's stored tables.
//!
//! `write_all` reads the files the reduce stage leaves in its output
//! directory (`meshes.csv`, `fits.json`, `curves.csv`, `tg_center.csv`,
//! `ejecta.csv`, `snapshot_grains.csv`, `snapshot_contacts.csv`,
//! `snapshot.json`) and writes, for every figure those files support, an SVG,
//! a PNG and a CSV of the data drawn (tidy long format). A missing input file
//! skips the figures that need it; a malformed one is an error that names the
//! file and what is wrong with it.
//!
//! Output is deterministic: inputs are grouped in ordered maps, numbers are
//! written with the shortest round-trip `Display` of `f64`, and the renderer
//! (`plot`) draws the same pixels for the same figure.
//!
//! One file per concept: `tables` reads the reduce stage's tables, `panel`
//! assembles panels and their CSV, and each family of figures has its own
//! file: `snapshot` (Fig. 1), `profiles` (Figs. 2, 3, 11), `eos` (equations
//! of state, Figs. 4, 5, 8), `friction` (Figs. 6, 7, 9), `time_series`
//! (Fig. 10) and `ejecta` (Fig. 12). This file only drives them, in figure
//! order.

mod ejecta;
mod eos;
mod error;
mod friction;
mod panel;
pub mod plot;
mod profiles;
mod snapshot;
mod tables;
mod time_series;

use std::fs;
use std::path::Path;

use error::io_err;
pub use error::FigureError;
use panel::Collector;
use plot::{render_png, render_svg};
use tables::{csv_text, Inputs};

// ---------------------------------------------------------------------------
// Public API
// ---------------------------------------------------------------------------

/// What `write_all` produced.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FiguresReport {
    /// File stems of the figures written (each as `.svg`, `.png` and `.csv`),
    /// in figure-number order, then in sorted group order.
    pub written: Vec<String>,
    /// Figures (stem or stem prefix) not drawn, with the reason.
    pub skipped: Vec<(String, String)>,
}

/// Writes every figure the reduce outputs in `reduce_dir` support into
/// `out_dir` (created if missing): for each figure `figNN_name.svg`, `.png`
/// and `.csv` (the data drawn, tidy long format). Each file is written to a
/// hidden temporary file first and then renamed, so a failure leaves no half
/// file. Returns the figures written (file stems) and those skipped with the
/// reason (a missing input file, or "needs several μp").
pub fn write_all(reduce_dir: &Path, out_dir: &Path) -> Result<FiguresReport, FigureError> {
    let inputs = Inputs::load(reduce_dir)?;
    let mut c = Collector::default();
    snapshot::fig01_snapshot(&inputs, &mut c);
    profiles::fig02_profiles(&inputs, &mut c);
    profiles::fig03_stress(&inputs, &mut c);
    eos::fig04_eos(&inputs, &mut c);
    eos::fig05_dxy_tg(&inputs, &mut c);
    friction::fig06_mu(&inputs, &mut c);
    friction::fig07_shear(&inputs, &mut c);
    eos::fig08_eos_per_mu(&inputs, &mut c);
    friction::fig09_mu_per_mu(&inputs, &mut c);
    time_series::fig10_tg_series(&inputs, &mut c);
    profiles::fig11_velocity(&inputs, &mut c);
    ejecta::fig12_ejecta(&inputs, &mut c);

    fs::create_dir_all(out_dir).map_err(|e| io_err(out_dir, e))?;
    let mut written = Vec::new();
    for out in &c.outs {
        let render = |e: plot::PlotError| FigureError::Render {
            figure: out.stem.clone(),
            source: e,
        };
        // SVG text is laid out by the viewer: put the mark back after its base
        let svg = csv_text(&render_svg(&out.figure).map_err(render)?);
        let png = render_png(&out.figure).map_err(render)?;
        write_atomic(out_dir, &format!("{}.csv", out.stem), out.csv.as_bytes())?;
        write_atomic(out_dir, &format!("{}.svg", out.stem), svg.as_bytes())?;
        write_atomic(out_dir, &format!("{}.png", out.stem), &png)?;
        written.push(out.stem.clone());
    }
    Ok(FiguresReport {
        written,
        skipped: c.skipped,
    })
}

/// Writes `bytes` to `dir/name` atomically ([`crate::store::atomic::write_atomic`]).
fn write_atomic(dir: &Path, name: &str, bytes: &[u8]) -> Result<(), FigureError> {
    crate::store::atomic::write_atomic(&dir.join(name), bytes)
        .map_err(|e| io_err(&e.path, e.source))
}

#[cfg(test)]
mod tests;
