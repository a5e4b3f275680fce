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

pub mod plot;

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Deserializer};

use plot::{
    render_png, render_svg, Color, Content, Corner, Disk, Figure, Panel, Segment, Series, Shape,
    Style, INSET_SIZE, PALETTE,
};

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

/// Why the figures could not be written.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FigureError {
    /// An input file exists but is malformed (no header, missing column,
    /// unparsable number, bad JSON).
    Input {
        /// The offending file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// Reading an input or writing an output failed.
    Io {
        /// The file or directory concerned.
        path: PathBuf,
        /// The operating-system error.
        message: String,
    },
    /// Rendering a figure failed.
    Render {
        /// File stem of the figure.
        figure: String,
        /// The renderer's error.
        message: String,
    },
}

impl fmt::Display for FigureError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FigureError::Input { path, message } => {
                write!(f, "{}: {message}; rerun granjet reduce", path.display())
            }
            FigureError::Io { path, message } => write!(f, "{}: {message}", path.display()),
            FigureError::Render { figure, message } => {
                write!(f, "figure {figure}: {message}")
            }
        }
    }
}

impl std::error::Error for FigureError {}

/// Writes every figure the reduce outputs in `reduce_dir` support into
/// `out_dir` (created if missing): for each figure `figNN_name.svg`, `.png`
/// and `.csv` (the data drawn, tidy long format). Each file is written to a
/// hidden temporary file first and then renamed, so a failure leaves no half
/// file. Returns the figures written (file stems) and those skipped with the
/// reason (a missing input file, or "needs several μp").
pub fn write_all(reduce_dir: &Path, out_dir: &Path) -> Result<FiguresReport, FigureError> {
    let inputs = Inputs::load(reduce_dir)?;
    let mut c = Collector::default();
    fig01_snapshot(&inputs, &mut c);
    fig02_profiles(&inputs, &mut c);
    fig03_stress(&inputs, &mut c);
    fig04_eos(&inputs, &mut c);
    fig05_dxy_tg(&inputs, &mut c);
    fig06_mu(&inputs, &mut c);
    fig07_shear(&inputs, &mut c);
    fig08_eos_per_mu(&inputs, &mut c);
    fig09_mu_per_mu(&inputs, &mut c);
    fig10_tg_series(&inputs, &mut c);
    fig11_velocity(&inputs, &mut c);
    fig12_ejecta(&inputs, &mut c);

    fs::create_dir_all(out_dir).map_err(|e| io_err(out_dir, e))?;
    let mut written = Vec::new();
    for out in &c.outs {
        let render = |e: plot::PlotError| FigureError::Render {
            figure: out.stem.clone(),
            message: e.to_string(),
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

// ---------------------------------------------------------------------------
// Small helpers: errors, files, ordered floats
// ---------------------------------------------------------------------------

fn io_err(path: &Path, e: std::io::Error) -> FigureError {
    FigureError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn input_err(path: &Path, message: impl Into<String>) -> FigureError {
    FigureError::Input {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Writes `bytes` to `dir/name` via `dir/.name.tmp` and a rename.
fn write_atomic(dir: &Path, name: &str, bytes: &[u8]) -> Result<(), FigureError> {
    let tmp = dir.join(format!(".{name}.tmp"));
    let dst = dir.join(name);
    let res = (|| -> std::io::Result<()> {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        fs::rename(&tmp, &dst)
    })();
    if let Err(e) = res {
        let _ = fs::remove_file(&tmp);
        return Err(io_err(&dst, e));
    }
    Ok(())
}

/// Reads a text file; `None` if it does not exist.
fn read_optional(path: &Path) -> Result<Option<String>, FigureError> {
    match fs::read(path) {
        Ok(bytes) => String::from_utf8(bytes)
            .map(Some)
            .map_err(|_| input_err(path, "not valid UTF-8 text")),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(io_err(path, e)),
    }
}

/// An `f64` with a total order (for map keys and sorting).
#[derive(Clone, Copy, Debug)]
struct F(f64);

impl PartialEq for F {
    fn eq(&self, o: &Self) -> bool {
        self.0.total_cmp(&o.0).is_eq()
    }
}
impl Eq for F {}
impl PartialOrd for F {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for F {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&o.0)
    }
}

/// Figure text for the control parameter φ̃0. The combining tilde comes
/// first because the bitmap text renderer places a zero-width mark over the
/// glyph that follows it; CSV and SVG text are converted back to the
/// standard order (mark after its base) with `csv_text`.
const PHI0: &str = "\u{303}φ0";

fn csv_text(s: &str) -> String {
    s.replace("\u{303}φ", "φ\u{303}")
}

/// Formats a number with 3 significant digits for legends (deterministic).
fn sig3(v: f64) -> String {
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

/// Keeps file names portable: letters, digits, `-` and `_`; anything else
/// becomes `-`.
fn sanitize(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '-'
            }
        })
        .collect()
}

// ---------------------------------------------------------------------------
// A tiny CSV reader
// ---------------------------------------------------------------------------

/// Splits one CSV line; fields may be quoted with `"` (a doubled `""` inside
/// quotes is a literal quote).
fn split_csv_line(line: &str) -> Result<Vec<String>, String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut chars = line.chars().peekable();
    let mut in_quotes = false;
    let mut was_quoted = false;
    while let Some(c) = chars.next() {
        if in_quotes {
            if c == '"' {
                if chars.peek() == Some(&'"') {
                    chars.next();
                    cur.push('"');
                } else {
                    in_quotes = false;
                }
            } else {
                cur.push(c);
            }
        } else if c == ',' {
            out.push(std::mem::take(&mut cur));
            was_quoted = false;
        } else if c == '"' && cur.is_empty() && !was_quoted {
            in_quotes = true;
            was_quoted = true;
        } else if was_quoted {
            return Err("text after a closing quote".into());
        } else {
            cur.push(c);
        }
    }
    if in_quotes {
        return Err("unterminated quoted field".into());
    }
    out.push(cur);
    Ok(out)
}

struct Row {
    line: usize,
    fields: Vec<String>,
}

struct Table {
    path: PathBuf,
    header: Vec<String>,
    rows: Vec<Row>,
}

impl Table {
    fn parse(path: &Path, text: &str) -> Result<Table, FigureError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim_end_matches('\r')))
            .filter(|(_, l)| !l.trim().is_empty());
        let (hl, header_line) = lines
            .next()
            .ok_or_else(|| input_err(path, "empty file (no header line)"))?;
        let header: Vec<String> = split_csv_line(header_line)
            .map_err(|m| input_err(path, format!("line {hl}: {m}")))?
            .into_iter()
            .map(|h| h.trim().to_string())
            .collect();
        let mut seen = BTreeSet::new();
        for h in &header {
            if !seen.insert(h.as_str()) {
                return Err(input_err(path, format!("duplicate column `{h}`")));
            }
        }
        let mut rows = Vec::new();
        for (ln, l) in lines {
            let fields =
                split_csv_line(l).map_err(|m| input_err(path, format!("line {ln}: {m}")))?;
            if fields.len() != header.len() {
                return Err(input_err(
                    path,
                    format!(
                        "line {ln}: {} fields, the header has {}",
                        fields.len(),
                        header.len()
                    ),
                ));
            }
            rows.push(Row { line: ln, fields });
        }
        Ok(Table {
            path: path.to_path_buf(),
            header,
            rows,
        })
    }

    fn col(&self, name: &str) -> Result<usize, FigureError> {
        self.header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| input_err(&self.path, format!("no column `{name}`")))
    }

    fn num(&self, row: &Row, col: usize) -> Result<f64, FigureError> {
        let s = row.fields[col].trim();
        if s.is_empty() {
            return Ok(f64::NAN);
        }
        s.parse::<f64>().map_err(|_| {
            input_err(
                &self.path,
                format!(
                    "line {}: column `{}`: `{s}` is not a number",
                    row.line, self.header[col]
                ),
            )
        })
    }

    fn text<'a>(&self, row: &'a Row, col: usize) -> &'a str {
        row.fields[col].trim()
    }

    /// Reads the three group columns of a row.
    fn group(&self, row: &Row, cols: (usize, usize, usize)) -> Result<Group, FigureError> {
        Ok(Group {
            dispersity: self.text(row, cols.0).to_string(),
            mu_p: F(self.num(row, cols.1)?),
            material: self.text(row, cols.2).to_string(),
        })
    }

    fn group_cols(&self) -> Result<(usize, usize, usize), FigureError> {
        Ok((
            self.col("dispersity")?,
            self.col("mu_p")?,
            self.col("material")?,
        ))
    }
}

// ---------------------------------------------------------------------------
// Inputs
// ---------------------------------------------------------------------------

/// A group of runs: (dispersity, μp, material).
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Group {
    dispersity: String,
    mu_p: F,
    material: String,
}

impl Group {
    /// File-name part, e.g. `bi_mu0p2_soft`.
    fn stem(&self) -> String {
        let mu = format!("{}", self.mu_p.0)
            .replace('.', "p")
            .replace('-', "m");
        format!(
            "{}_mu{}_{}",
            sanitize(&self.dispersity),
            sanitize(&mu),
            sanitize(&self.material)
        )
    }

    /// Human label, e.g. `bi, μp = 0.2, soft`.
    fn label(&self) -> String {
        format!(
            "{}, μp = {}, {}",
            self.dispersity, self.mu_p.0, self.material
        )
    }
}

/// Quantity columns of `meshes.csv` (each as `q_mean` and `q_std`), as the reduce stage writes them.
const QUANTITIES: [&str; 19] = crate::reduce::QUANTITIES;
const VX: usize = 0;
const ABS_VY: usize = 2;
const TG: usize = 3;
const SQRT_2TG: usize = 4;
const PHI: usize = 5;
const PHI_OVER_PHIMAX: usize = 6;
const SXX: usize = 7;
const SYY: usize = 8;
const SXY: usize = 9;
const I_T: usize = 12;
const I_S: usize = 13;
const MU_STAR: usize = 14;
const DXY_OVER_SQRT_TG: usize = 17;
const SHEAR_RATIO: usize = 18;
/// Quantities the figures draw: their columns are required.
const USED: [usize; 14] = [
    VX,
    ABS_VY,
    TG,
    SQRT_2TG,
    PHI,
    PHI_OVER_PHIMAX,
    SXX,
    SYY,
    SXY,
    I_T,
    I_S,
    MU_STAR,
    DXY_OVER_SQRT_TG,
    SHEAR_RATIO,
];

/// One row of `meshes.csv`.
#[derive(Clone, Debug)]
struct Mesh {
    group: Group,
    phi0: f64,
    layer: String,
    y: f64,
    in_fit: bool,
    mean: [f64; 19],
    std: [f64; 19],
}

fn parse_meshes(path: &Path, text: &str) -> Result<Vec<Mesh>, FigureError> {
    let t = Table::parse(path, text)?;
    let gc = t.group_cols()?;
    let c_phi0 = t.col("phi0")?;
    let c_layer = t.col("layer")?;
    let c_y = t.col("y")?;
    let c_fit = t.col("in_fit")?;
    let mut qc = [(None, None); 19];
    for &q in &USED {
        qc[q] = (
            Some(t.col(&format!("{}_mean", QUANTITIES[q]))?),
            Some(t.col(&format!("{}_std", QUANTITIES[q]))?),
        );
    }
    let mut out = Vec::with_capacity(t.rows.len());
    for row in &t.rows {
        let in_fit = match t.text(row, c_fit) {
            "1" | "true" => true,
            "0" | "false" => false,
            other => {
                return Err(input_err(
                    path,
                    format!(
                        "line {}: column `in_fit`: `{other}` is not 0 or 1",
                        row.line
                    ),
                ))
            }
        };
        let mut mean = [f64::NAN; 19];
        let mut std = [f64::NAN; 19];
        for q in 0..19 {
            if let (Some(m), Some(s)) = qc[q] {
                mean[q] = t.num(row, m)?;
                std[q] = t.num(row, s)?;
            }
        }
        out.push(Mesh {
            group: t.group(row, gc)?,
            phi0: t.num(row, c_phi0)?,
            layer: t.text(row, c_layer).to_string(),
            y: t.num(row, c_y)?,
            in_fit,
            mean,
            std,
        });
    }
    Ok(out)
}

/// `curves.csv`: (group, curve, layers) → points in file order.
type Curves = BTreeMap<(Group, String, String), Vec<(f64, f64)>>;

fn parse_curves(path: &Path, text: &str) -> Result<Curves, FigureError> {
    let t = Table::parse(path, text)?;
    let gc = t.group_cols()?;
    let (cl, cc, cx, cy) = (t.col("layers")?, t.col("curve")?, t.col("x")?, t.col("y")?);
    let mut out = Curves::new();
    for row in &t.rows {
        let key = (
            t.group(row, gc)?,
            t.text(row, cc).to_string(),
            t.text(row, cl).to_string(),
        );
        let p = (t.num(row, cx)?, t.num(row, cy)?);
        out.entry(key).or_default().push(p);
    }
    Ok(out)
}

/// Accepts a JSON number, `null` (NaN) or a numeric string such as "NaN".
fn de_num<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    use serde::de::Error;
    match serde_json::Value::deserialize(d)? {
        serde_json::Value::Number(n) => Ok(n.as_f64().unwrap_or(f64::NAN)),
        serde_json::Value::Null => Ok(f64::NAN),
        serde_json::Value::String(s) => s
            .trim()
            .parse::<f64>()
            .map_err(|_| D::Error::custom(format!("`{s}` is not a number"))),
        other => Err(D::Error::custom(format!("expected a number, got {other}"))),
    }
}

fn nan() -> f64 {
    f64::NAN
}

fn ok_status() -> String {
    "ok".into()
}

/// One fitted parameter of `fits.json`.
#[derive(Clone, Debug, Deserialize)]
struct Param {
    name: String,
    #[serde(deserialize_with = "de_num", default = "nan")]
    value: f64,
    #[serde(deserialize_with = "de_num", default = "nan")]
    error: f64,
}

/// One fit of `fits.json` (fields not used here are ignored).
#[derive(Clone, Debug, Deserialize)]
struct Fit {
    dispersity: String,
    #[serde(deserialize_with = "de_num")]
    mu_p: f64,
    material: String,
    layers: String,
    fit: String,
    #[serde(default)]
    params: Vec<Param>,
    #[serde(default = "ok_status")]
    status: String,
}

impl Fit {
    fn ok(&self) -> bool {
        self.status == "ok"
    }

    fn group(&self) -> Group {
        Group {
            dispersity: self.dispersity.clone(),
            mu_p: F(self.mu_p),
            material: self.material.clone(),
        }
    }

    /// A parameter by name (ASCII case-insensitive), or else the first whose
    /// name starts with `prefix`.
    fn param(&self, name: &str, prefix: &str) -> Option<&Param> {
        self.params
            .iter()
            .find(|p| p.name.eq_ignore_ascii_case(name))
            .or_else(|| {
                self.params
                    .iter()
                    .find(|p| p.name.to_ascii_lowercase().starts_with(prefix))
            })
    }
}

fn find_fit<'a>(fits: &'a [Fit], g: &Group, layers: &str, fit: &str) -> Option<&'a Fit> {
    fits.iter()
        .find(|f| f.layers == layers && f.fit == fit && &f.group() == g)
}

/// `tg_center.csv`: (group, tc, φ̃0, seed) → (t, Tg) sorted by t.
type TgSeries = BTreeMap<(Group, F, F, F), Vec<(f64, f64)>>;

fn parse_tg(path: &Path, text: &str) -> Result<TgSeries, FigureError> {
    let t = Table::parse(path, text)?;
    let gc = t.group_cols()?;
    let (ctc, cphi, cs, ct, ctg) = (
        t.col("tc")?,
        t.col("phi0")?,
        t.col("seed")?,
        t.col("t")?,
        t.col("tg")?,
    );
    let mut out = TgSeries::new();
    for row in &t.rows {
        let key = (
            t.group(row, gc)?,
            F(t.num(row, ctc)?),
            F(t.num(row, cphi)?),
            F(t.num(row, cs)?),
        );
        out.entry(key)
            .or_default()
            .push((t.num(row, ct)?, t.num(row, ctg)?));
    }
    for v in out.values_mut() {
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    Ok(out)
}

/// `bursts.csv` and `burst_peaks.csv` of the reduce stage: per run (the key
/// of [`TgSeries`]) the burst count and the peaks `(t, Tg)`.
#[derive(Default)]
struct Bursts {
    counts: BTreeMap<RunKey, u64>,
    peaks: BurstPeaks,
}

/// One run: (group, tc, φ̃0, seed).
type RunKey = (Group, F, F, F);

fn run_key(t: &Table, row: &Row) -> Result<RunKey, FigureError> {
    let gc = t.group_cols()?;
    Ok((
        t.group(row, gc)?,
        F(t.num(row, t.col("tc")?)?),
        F(t.num(row, t.col("phi0")?)?),
        F(t.num(row, t.col("seed")?)?),
    ))
}

fn parse_burst_counts(path: &Path, text: &str) -> Result<Bursts, FigureError> {
    let t = Table::parse(path, text)?;
    let cb = t.col("bursts")?;
    let mut out = Bursts::default();
    for row in &t.rows {
        let n = t.num(row, cb)?;
        if !(n >= 0.0 && n.fract() == 0.0) {
            return Err(input_err(
                path,
                format!("column `bursts` holds {n}, not a count"),
            ));
        }
        out.counts.insert(run_key(&t, row)?, n as u64);
    }
    Ok(out)
}

type BurstPeaks = BTreeMap<RunKey, Vec<(f64, f64)>>;

fn parse_burst_peaks(path: &Path, text: &str) -> Result<BurstPeaks, FigureError> {
    let t = Table::parse(path, text)?;
    let (ct, cg) = (t.col("t_peak")?, t.col("tg_peak")?);
    let mut out = BurstPeaks::new();
    for row in &t.rows {
        out.entry(run_key(&t, row)?)
            .or_default()
            .push((t.num(row, ct)?, t.num(row, cg)?));
    }
    Ok(out)
}

/// One histogram bin of `ejecta.csv`: (angle_lo, angle_hi, count, fraction).
type Bin = (f64, f64, f64, f64);
/// `ejecta.csv`: (group, φ̃0) → bins sorted by angle.
type Ejecta = BTreeMap<(Group, F), Vec<Bin>>;

fn parse_ejecta(path: &Path, text: &str) -> Result<Ejecta, FigureError> {
    let t = Table::parse(path, text)?;
    let gc = t.group_cols()?;
    let (cphi, clo, chi, cc, cf) = (
        t.col("phi0")?,
        t.col("angle_lo")?,
        t.col("angle_hi")?,
        t.col("count")?,
        t.col("fraction")?,
    );
    let mut out = Ejecta::new();
    for row in &t.rows {
        let key = (t.group(row, gc)?, F(t.num(row, cphi)?));
        out.entry(key).or_default().push((
            t.num(row, clo)?,
            t.num(row, chi)?,
            t.num(row, cc)?,
            t.num(row, cf)?,
        ));
    }
    for v in out.values_mut() {
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    Ok(out)
}

/// One grain of the stored frame.
#[derive(Clone, Debug)]
struct Grain {
    x: f64,
    y: f64,
    r: f64,
    species: f64,
    wall: bool,
}

/// One contact of the stored frame: centres and |F|.
#[derive(Clone, Debug)]
struct Contact {
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
    force: f64,
}

struct Snapshot {
    grains: Vec<Grain>,
    contacts: Vec<Contact>,
    title: String,
}

fn parse_grains(path: &Path, text: &str) -> Result<Vec<Grain>, FigureError> {
    let t = Table::parse(path, text)?;
    let (cx, cy, cr, cs, ck) = (
        t.col("x")?,
        t.col("y")?,
        t.col("r")?,
        t.col("species")?,
        t.col("kind")?,
    );
    let mut out = Vec::new();
    for row in &t.rows {
        let wall = match t.text(row, ck) {
            "wall" => true,
            "jet" => false,
            other => {
                return Err(input_err(
                    path,
                    format!(
                        "line {}: column `kind`: `{other}` is neither jet nor wall",
                        row.line
                    ),
                ))
            }
        };
        out.push(Grain {
            x: t.num(row, cx)?,
            y: t.num(row, cy)?,
            r: t.num(row, cr)?,
            species: t.num(row, cs)?,
            wall,
        });
    }
    Ok(out)
}

fn parse_contacts(path: &Path, text: &str) -> Result<Vec<Contact>, FigureError> {
    let t = Table::parse(path, text)?;
    let c = [
        t.col("x0")?,
        t.col("y0")?,
        t.col("x1")?,
        t.col("y1")?,
        t.col("force")?,
    ];
    let mut out = Vec::new();
    for row in &t.rows {
        out.push(Contact {
            x0: t.num(row, c[0])?,
            y0: t.num(row, c[1])?,
            x1: t.num(row, c[2])?,
            y1: t.num(row, c[3])?,
            force: t.num(row, c[4])?,
        });
    }
    Ok(out)
}

/// Title of the stored frame from `snapshot.json`, e.g.
/// "bi, μp = 0, φ̃0 = 0.9, seed 1, t = 300".
fn parse_snapshot_title(path: &Path, text: &str) -> Result<String, FigureError> {
    let v: serde_json::Value =
        serde_json::from_str(text).map_err(|e| input_err(path, format!("bad JSON: {e}")))?;
    let obj = v
        .as_object()
        .ok_or_else(|| input_err(path, "expected a JSON object"))?;
    let field = |k: &str| -> Result<String, FigureError> {
        match obj.get(k) {
            Some(serde_json::Value::String(s)) => Ok(s.clone()),
            Some(serde_json::Value::Number(n)) => Ok(format!("{}", n.as_f64().unwrap_or(f64::NAN))),
            Some(serde_json::Value::Null) => Ok("NaN".into()),
            Some(other) => Ok(other.to_string()),
            None => Err(input_err(path, format!("no field `{k}`"))),
        }
    };
    let mut title = format!(
        "{}, μp = {}, {PHI0} = {}, seed {}, t = {}",
        field("dispersity")?,
        field("mu_p")?,
        field("phi0")?,
        field("seed")?,
        field("t")?
    );
    if let Ok(m) = field("material") {
        title = format!("{title} ({m})");
    }
    Ok(title)
}

/// Everything read from the reduce directory; `None`: file missing.
struct Inputs {
    dir: PathBuf,
    meshes: Option<Vec<Mesh>>,
    fits: Option<Vec<Fit>>,
    curves: Option<Curves>,
    tg: Option<TgSeries>,
    /// Burst counts (and peaks, when `burst_peaks.csv` is there too).
    bursts: Option<Bursts>,
    ejecta: Option<Ejecta>,
    snapshot: Option<Snapshot>,
    /// Names of the snapshot files that are missing (for the skip reason).
    snapshot_missing: Vec<String>,
}

impl Inputs {
    fn load(dir: &Path) -> Result<Inputs, FigureError> {
        fn load<T>(
            dir: &Path,
            name: &str,
            f: impl Fn(&Path, &str) -> Result<T, FigureError>,
        ) -> Result<Option<T>, FigureError> {
            let path = dir.join(name);
            match read_optional(&path)? {
                Some(text) => f(&path, &text).map(Some),
                None => Ok(None),
            }
        }
        let fits = load(dir, "fits.json", |p, t| {
            serde_json::from_str::<Vec<Fit>>(t).map_err(|e| input_err(p, format!("bad JSON: {e}")))
        })?;
        let grains = load(dir, "snapshot_grains.csv", parse_grains)?;
        let contacts = load(dir, "snapshot_contacts.csv", parse_contacts)?;
        let title = load(dir, "snapshot.json", parse_snapshot_title)?;
        let mut snapshot_missing = Vec::new();
        for (name, present) in [
            ("snapshot_grains.csv", grains.is_some()),
            ("snapshot_contacts.csv", contacts.is_some()),
            ("snapshot.json", title.is_some()),
        ] {
            if !present {
                snapshot_missing.push(name.to_string());
            }
        }
        let snapshot = match (grains, contacts, title) {
            (Some(grains), Some(contacts), Some(title)) => Some(Snapshot {
                grains,
                contacts,
                title,
            }),
            _ => None,
        };
        let mut bursts = load(dir, "bursts.csv", parse_burst_counts)?;
        if let Some(b) = bursts.as_mut() {
            b.peaks = load(dir, "burst_peaks.csv", parse_burst_peaks)?.unwrap_or_default();
        }
        Ok(Inputs {
            dir: dir.to_path_buf(),
            bursts,
            meshes: load(dir, "meshes.csv", parse_meshes)?,
            fits,
            curves: load(dir, "curves.csv", parse_curves)?,
            tg: load(dir, "tg_center.csv", parse_tg)?,
            ejecta: load(dir, "ejecta.csv", parse_ejecta)?,
            snapshot,
            snapshot_missing,
        })
    }

    fn missing(&self, names: &[&str]) -> String {
        let list: Vec<String> = names
            .iter()
            .map(|n| self.dir.join(n).display().to_string())
            .collect();
        format!("needs {} (missing)", list.join(", "))
    }

    /// meshes grouped by group, in sorted order.
    fn groups(&self) -> BTreeMap<Group, Vec<&Mesh>> {
        let mut m: BTreeMap<Group, Vec<&Mesh>> = BTreeMap::new();
        for mesh in self.meshes.iter().flatten() {
            m.entry(mesh.group.clone()).or_default().push(mesh);
        }
        m
    }
}

// ---------------------------------------------------------------------------
// Figure assembly
// ---------------------------------------------------------------------------

/// A rendered-to-be figure with its CSV.
struct Out {
    stem: String,
    figure: Figure,
    csv: String,
}

#[derive(Default)]
struct Collector {
    outs: Vec<Out>,
    skipped: Vec<(String, String)>,
}

impl Collector {
    fn skip(&mut self, stem: impl Into<String>, reason: impl Into<String>) {
        self.skipped.push((stem.into(), reason.into()));
    }
}

/// A panel under construction: series carry a CSV name even when they stay
/// out of the legend; fitted or theory curves are marked so that the axis
/// ranges can follow the data rather than the (longer) curves.
struct PanelB {
    name: String,
    panel: Panel,
    series: Vec<(String, Series)>,
    /// Indices of the series that are curves (not data).
    curves: Vec<usize>,
    /// Whether `fit_ranges_to_data` applies (insets show whole curves).
    fit_to_data: bool,
    inset: Option<Box<PanelB>>,
}

/// (on the left, at the top) of a corner.
fn sides(corner: Corner) -> (bool, bool) {
    match corner {
        Corner::UpperLeft => (true, true),
        Corner::UpperRight => (false, true),
        Corner::LowerLeft => (true, false),
        Corner::LowerRight => (false, false),
    }
}

/// A panel's drawn points in axis units and its x and y spans ([`PanelB::frame`]).
type Frame = (Vec<(f64, f64)>, Span, Span);

/// How many of `pts` (axis units) fall in the `fw` × `fh` fraction of the
/// plotting area at `corner`.
fn covered(pts: &[(f64, f64)], xr: &Span, yr: &Span, corner: Corner, fw: f64, fh: f64) -> usize {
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
struct Span(f64, f64);

impl Span {
    fn empty() -> Self {
        Span(f64::INFINITY, f64::NEG_INFINITY)
    }
    fn add(&mut self, v: f64) {
        if v.is_finite() {
            self.0 = self.0.min(v);
            self.1 = self.1.max(v);
        }
    }
    fn ok(&self) -> bool {
        self.0 <= self.1
    }
    fn contains(&self, v: f64) -> bool {
        v >= self.0 && v <= self.1
    }
    /// Widened to whole decades (of log10 values), at least one, nudged
    /// outwards: a tick exactly on the axis end may lose its label.
    fn decades(&self) -> Span {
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

fn tr(v: f64, log: bool) -> f64 {
    if !v.is_finite() || (log && v <= 0.0) {
        f64::NAN
    } else if log {
        v.log10()
    } else {
        v
    }
}

fn untr(v: f64, log: bool) -> f64 {
    if log && v.fract() == 0.0 && v.abs() < 300.0 {
        10f64.powi(v as i32)
    } else if log {
        10f64.powf(v)
    } else {
        v
    }
}

impl PanelB {
    fn new(name: &str, title: &str, x_label: &str, y_label: &str) -> Self {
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
    fn push(&mut self, name: impl Into<String>, legend: bool, mut s: Series) {
        let name = name.into();
        s.label = if legend { name.clone() } else { String::new() };
        self.series.push((name, s));
    }

    /// Adds a fitted or theory curve.
    fn push_curve(&mut self, name: impl Into<String>, legend: bool, s: Series) {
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
    fn frame(&self) -> Option<Frame> {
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
    fn place_inset(&mut self, legend: Option<(f64, f64)>) {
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
    fn place_legend(&mut self, plot_px: (f64, f64), s: f64) -> Option<(f64, f64)> {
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

fn num(v: f64) -> String {
    format!("{v}")
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn csv_row(csv: &mut String, fields: &[&str]) {
    let line: Vec<String> = fields.iter().map(|f| csv_field(f)).collect();
    csv.push_str(&line.join(","));
    csv.push('\n');
}

/// A figure of series panels; CSV columns `panel,series,x,y,y_err`.
fn series_figure(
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

const SINGLE: (u32, u32) = (1200, 900);
const GRID22: (u32, u32) = (1200, 900);
const PAIR: (u32, u32) = (1400, 700);
const TRIPLE: (u32, u32) = (1800, 650);

/// Data colour i (the palette without black, which is kept for fits).
fn color(i: usize) -> Color {
    const ORDER: [usize; 7] = [0, 1, 2, 3, 4, 5, 7];
    PALETTE[ORDER[i % ORDER.len()]]
}

const BLACK: Color = PALETTE[6];

/// Marker shape for data colour index i (cycles once the colours repeat).
fn shape_for(i: usize) -> Shape {
    [Shape::Circle, Shape::Square, Shape::Triangle, Shape::Cross][(i / 7) % 4]
}

/// Marker shape of a layer.
fn layer_shape(layer: &str) -> Shape {
    match layer {
        "a" => Shape::Circle,
        "b" => Shape::Triangle,
        "c" => Shape::Square,
        _ => Shape::Cross,
    }
}

fn phi0_label(phi0: f64) -> String {
    format!("{PHI0} = {phi0}")
}

/// Distinct φ̃0 of the meshes, ascending.
fn phi0s(meshes: &[&Mesh]) -> Vec<f64> {
    let s: BTreeSet<F> = meshes.iter().map(|m| F(m.phi0)).collect();
    s.into_iter().map(|f| f.0).collect()
}

/// Distinct layers of the meshes, sorted.
fn layers_of(meshes: &[&Mesh]) -> Vec<String> {
    let s: BTreeSet<&str> = meshes.iter().map(|m| m.layer.as_str()).collect();
    s.into_iter().map(String::from).collect()
}

/// (x, y) points with y errors, sorted by x (stable).
fn xy_err(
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

fn styled(mut s: Series, style: Style) -> Series {
    s.style = style;
    s
}

fn line(color: Color, dashed: bool) -> Style {
    Style::Line { color, dashed }
}

/// A curve of `curves.csv` for the group: layers "ab" if present, else the
/// first layers value in sorted order.
fn pick_curve<'a>(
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

fn layers_text(l: &str) -> String {
    if l == "ab" {
        "a+b".into()
    } else {
        l.to_string()
    }
}

/// Adds the in-fit mesh points of a group to a panel: colour per φ̃0, marker
/// shape per layer; the first series of each φ̃0 carries the legend entry.
fn add_fit_points(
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
fn shapes_note(meshes: &[&Mesh]) -> String {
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
fn fit_label(kind: &str, fit: Option<&Fit>, layers: &str, shown: &[(&str, &str, &str)]) -> String {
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
fn failed_fit_note(p: &mut PanelB, fit: Option<&Fit>, what: &str) {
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

// ---------------------------------------------------------------------------
// Fig. 1: snapshot
// ---------------------------------------------------------------------------

fn fig01_snapshot(inp: &Inputs, c: &mut Collector) {
    let stem = "fig01_snapshot";
    let Some(snap) = &inp.snapshot else {
        let names: Vec<&str> = inp.snapshot_missing.iter().map(String::as_str).collect();
        c.skip(stem, inp.missing(&names));
        return;
    };
    let walls = snap.grains.iter().filter(|g| g.wall);
    let mut r = walls
        .map(|g| g.y.abs())
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    if r <= 0.0 {
        r = snap
            .grains
            .iter()
            .map(|g| g.y.abs())
            .filter(|v| v.is_finite())
            .fold(0.0f64, f64::max);
    }
    if r <= 0.0 {
        r = 10.0;
    }
    // the region near the target, shrunk to the grains actually there
    let (mut xr, mut yr) = ((-2.0f64, 40.0f64), (-1.3 * r, 1.3 * r));
    let mut ext = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for g in snap.grains.iter().filter(|g| {
        g.x.is_finite() && g.y.is_finite() && g.x >= xr.0 && g.x <= xr.1 && g.y.abs() <= yr.1
    }) {
        let rr = if g.r.is_finite() { g.r.max(0.0) } else { 0.0 };
        ext = (
            ext.0.min(g.x - rr),
            ext.1.max(g.x + rr),
            ext.2.min(g.y - rr),
            ext.3.max(g.y + rr),
        );
    }
    if ext.0 < ext.1 && ext.2 < ext.3 {
        xr = (xr.0.max(ext.0 - 1.0), xr.1.min(ext.1 + 1.0));
        yr = (yr.0.max(ext.2 - 1.0), yr.1.min(ext.3 + 1.0));
    }
    let inside = |x: f64, y: f64, pad: f64| {
        x >= xr.0 - pad && x <= xr.1 + pad && y >= yr.0 - pad && y <= yr.1 + pad
    };
    let grains: Vec<&Grain> = snap
        .grains
        .iter()
        .filter(|g| inside(g.x, g.y, g.r.max(0.0)))
        .collect();
    let contacts: Vec<&Contact> = snap
        .contacts
        .iter()
        .filter(|k| inside(k.x0, k.y0, 0.0) || inside(k.x1, k.y1, 0.0))
        .collect();
    let mut forces: Vec<f64> = contacts
        .iter()
        .map(|k| k.force)
        .filter(|f| f.is_finite() && *f > 0.0)
        .collect();
    forces.sort_by(f64::total_cmp);
    let median = if forces.is_empty() {
        1.0
    } else if forces.len() % 2 == 1 {
        forces[forces.len() / 2]
    } else {
        0.5 * (forces[forces.len() / 2 - 1] + forces[forces.len() / 2])
    };
    let width = |f: f64| {
        if f.is_finite() && f > 0.0 {
            (1.5 * f / median).min(6.0)
        } else {
            0.0
        }
    };
    let large = PALETTE[0];
    let small = PALETTE[3];
    let wall = Color(130, 130, 130);
    let mut csv = String::from("panel,kind,species,x,y,r,x1,y1,force,width\n");
    let mut disks = Vec::new();
    let mut faint = Vec::new();
    for g in &grains {
        let col = if g.wall {
            wall
        } else if g.species == 1.0 {
            small
        } else {
            large
        };
        disks.push(Disk {
            x: g.x,
            y: g.y,
            r: g.r,
            color: col,
        });
        faint.push(Disk {
            x: g.x,
            y: g.y,
            r: g.r,
            color: if g.wall {
                Color(200, 200, 200)
            } else {
                Color(236, 236, 236)
            },
        });
        let kind = if g.wall { "wall" } else { "jet" };
        csv_row(
            &mut csv,
            &[
                "grains",
                kind,
                &num(g.species),
                &num(g.x),
                &num(g.y),
                &num(g.r),
                "NaN",
                "NaN",
                "NaN",
                "NaN",
            ],
        );
    }
    let mut segments = Vec::new();
    for k in &contacts {
        let w = width(k.force);
        if w > 0.0 {
            segments.push(Segment {
                x0: k.x0,
                y0: k.y0,
                x1: k.x1,
                y1: k.y1,
                width: w,
                color: BLACK,
            });
        }
        csv_row(
            &mut csv,
            &[
                "contacts",
                "contact",
                "NaN",
                &num(k.x0),
                &num(k.y0),
                "NaN",
                &num(k.x1),
                &num(k.y1),
                &num(k.force),
                &num(w),
            ],
        );
    }
    let mut left = Panel::new(
        "grains",
        "x (d)",
        "y (d)",
        Content::Scene {
            disks,
            segments: Vec::new(),
            legend: vec![
                ("jet, d".into(), large),
                ("jet, 0.8 d".into(), small),
                ("wall".into(), wall),
            ],
        },
    );
    left.x_range = Some(xr);
    left.y_range = Some(yr);
    left.legend = Some(Corner::UpperRight);
    let mut right = Panel::new(
        format!("contact forces (median |F| = {})", sig3(median)),
        "x (d)",
        "y (d)",
        Content::Scene {
            disks: faint,
            segments,
            legend: Vec::new(),
        },
    );
    right.x_range = Some(xr);
    right.y_range = Some(yr);
    c.outs.push(Out {
        stem: stem.into(),
        figure: Figure {
            width: PAIR.0,
            height: PAIR.1,
            title: Some(snap.title.clone()),
            rows: 1,
            cols: 2,
            panels: vec![left, right],
        },
        csv,
    });
}

// ---------------------------------------------------------------------------
// Profiles (Figs. 2, 3, 11)
// ---------------------------------------------------------------------------

fn need_meshes(inp: &Inputs, c: &mut Collector, stem: &str) -> bool {
    need(inp, c, stem, &["meshes.csv"])
}

/// A profile series (quantity q against y) for the meshes.
fn profile(meshes: &[&Mesh], q: usize, style: Style) -> Series {
    styled(xy_err(meshes, |m| m.y, |m| m.mean[q], |m| m.std[q]), style)
}

fn fig02_profiles(inp: &Inputs, c: &mut Collector) {
    if !need_meshes(inp, c, "fig02_profiles_tg_phi") {
        return;
    }
    for (g, meshes) in inp.groups() {
        let mut panels = Vec::new();
        for layer in ["a", "b"] {
            let at: Vec<&Mesh> = meshes
                .iter()
                .copied()
                .filter(|m| m.layer == layer)
                .collect();
            for (q, qn, yl) in [
                (TG, "tg", "Tg (u0²)"),
                (PHI_OVER_PHIMAX, "phi_over_phimax", "φ/φ_max"),
            ] {
                let title = format!("({layer}) {}", yl.split(' ').next().unwrap_or(yl));
                let mut p = PanelB::new(&format!("{layer}_{qn}"), &title, "y (d)", yl);
                for (i, phi0) in phi0s(&meshes).into_iter().enumerate() {
                    let sel: Vec<&Mesh> = at.iter().copied().filter(|m| m.phi0 == phi0).collect();
                    if sel.is_empty() {
                        continue;
                    }
                    let st = Style::MarkersAndLine {
                        color: color(i),
                        shape: shape_for(i),
                    };
                    p.push(phi0_label(phi0), panels.is_empty(), profile(&sel, q, st));
                }
                if panels.is_empty() {
                    p.panel.legend = Some(Corner::UpperRight);
                }
                panels.push(p);
            }
        }
        c.outs.push(series_figure(
            format!("fig02_profiles_tg_phi_{}", g.stem()),
            format!("{}: profiles of Tg and φ/φ_max", g.label()),
            GRID22,
            (2, 2),
            panels,
        ));
    }
}

fn largest_phi0(meshes: &[&Mesh]) -> Option<f64> {
    phi0s(meshes).last().copied()
}

fn fig03_stress(inp: &Inputs, c: &mut Collector) {
    if !need_meshes(inp, c, "fig03_stress_profiles") {
        return;
    }
    for (g, meshes) in inp.groups() {
        let Some(phi0) = largest_phi0(&meshes) else {
            continue;
        };
        let mut panels = Vec::new();
        for layer in ["a", "b"] {
            let sel: Vec<&Mesh> = meshes
                .iter()
                .copied()
                .filter(|m| m.layer == layer && m.phi0 == phi0)
                .collect();
            let mut p = PanelB::new(layer, &format!("({layer})"), "y (d)", "σ (m u0²/d²)");
            for (i, (q, name)) in [(SXX, "σxx"), (SYY, "σyy"), (SXY, "σxy")]
                .into_iter()
                .enumerate()
            {
                let st = Style::MarkersAndLine {
                    color: color(i),
                    shape: [Shape::Circle, Shape::Square, Shape::Triangle][i],
                };
                p.push(name, true, profile(&sel, q, st));
            }
            p.panel.legend = Some(Corner::LowerRight);
            panels.push(p);
        }
        c.outs.push(series_figure(
            format!("fig03_stress_profiles_{}", g.stem()),
            format!("{}: stresses at {}", g.label(), phi0_label(phi0)),
            PAIR,
            (1, 2),
            panels,
        ));
    }
}

fn fig11_velocity(inp: &Inputs, c: &mut Collector) {
    if !need_meshes(inp, c, "fig11_velocity_profiles") {
        return;
    }
    for (g, meshes) in inp.groups() {
        let Some(phi0) = largest_phi0(&meshes) else {
            continue;
        };
        let mut panels = Vec::new();
        for (k, (q, qn, yl)) in [
            (SQRT_2TG, "sqrt_2tg", "√(2Tg/m) (u0)"),
            (VX, "vx", "⟨vx⟩ (u0)"),
            (ABS_VY, "abs_vy", "|⟨vy⟩| (u0)"),
        ]
        .into_iter()
        .enumerate()
        {
            let title = yl.rsplit_once(' ').map(|(a, _)| a).unwrap_or(yl);
            let mut p = PanelB::new(qn, title, "y (d)", yl);
            for (i, layer) in ["a", "b"].into_iter().enumerate() {
                let sel: Vec<&Mesh> = meshes
                    .iter()
                    .copied()
                    .filter(|m| m.layer == layer && m.phi0 == phi0)
                    .collect();
                let st = Style::MarkersAndLine {
                    color: color(i),
                    shape: layer_shape(layer),
                };
                p.push(format!("layer ({layer})"), k == 0, profile(&sel, q, st));
            }
            if k == 0 {
                p.panel.legend = Some(Corner::UpperRight);
            }
            panels.push(p);
        }
        c.outs.push(series_figure(
            format!("fig11_velocity_profiles_{}", g.stem()),
            format!("{}: velocity profiles at {}", g.label(), phi0_label(phi0)),
            TRIPLE,
            (1, 3),
            panels,
        ));
    }
}

// ---------------------------------------------------------------------------
// Rheology (Figs. 4–7)
// ---------------------------------------------------------------------------

/// Checks that the named inputs are present; otherwise records a skip.
fn need(inp: &Inputs, c: &mut Collector, stem: &str, names: &[&str]) -> bool {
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

fn fig04_eos(inp: &Inputs, c: &mut Collector) {
    if !need(
        inp,
        c,
        "fig04_eos",
        &["meshes.csv", "curves.csv", "fits.json"],
    ) {
        return;
    }
    let (curves, fits) = (inp.curves.as_ref().unwrap(), inp.fits.as_deref().unwrap());
    for (g, meshes) in inp.groups() {
        let note = shapes_note(&meshes);
        let mut panels = Vec::new();
        for (xq, xl, sym, fit_name, gap, phi_name, alpha_name) in [
            (
                I_T,
                "I_T = √(Tg/(P d²))",
                "I_T",
                "eos_t",
                "eos_t_gap",
                "phi_T",
                "alpha_T",
            ),
            (
                I_S,
                "I_s = |Dxy|√(m/P)",
                "I_s",
                "eos_s",
                "eos_s_gap",
                "phi_s",
                "alpha_s",
            ),
        ] {
            let mut p = PanelB::new(fit_name, &format!("φ against {sym}  ({note})"), xl, "φ");
            add_fit_points(
                &mut p,
                &meshes,
                |m| m.mean[xq],
                |m| m.mean[PHI],
                |m| m.std[PHI],
                true,
            );
            let fit = find_fit(fits, &g, "ab", fit_name);
            let (phis, alphas) = (format!("φ_{}", &sym[2..]), format!("α_{}", &sym[2..]));
            if let Some((layers, pts)) = pick_curve(curves, &g, fit_name) {
                let fit = find_fit(fits, &g, layers, fit_name);
                let label = fit_label(
                    "fit",
                    fit,
                    layers,
                    &[(phi_name, "phi", &phis), (alpha_name, "alpha", &alphas)],
                );
                p.push_curve(
                    label,
                    true,
                    Series::new("", line(BLACK, false), pts.to_vec()),
                );
            }
            failed_fit_note(&mut p, fit, "fit (a+b)");
            p.panel.legend = Some(Corner::UpperRight);
            // log–log inset of the gap to the jamming packing fraction
            let mut ins = PanelB::new(&format!("{fit_name}_gap"), "", sym, &format!("{phis} − φ"));
            ins.panel.x_log = true;
            ins.panel.y_log = true;
            ins.fit_to_data = false;
            if let Some(phic) = fit
                .filter(|f| f.ok())
                .and_then(|f| f.param(phi_name, "phi"))
                .map(|p| p.value)
                .filter(|v| v.is_finite())
            {
                add_fit_points(
                    &mut ins,
                    &meshes,
                    |m| m.mean[xq],
                    move |m| (phic - m.mean[PHI]).abs(),
                    |_| f64::NAN,
                    false,
                );
            }
            if let Some((layers, pts)) = pick_curve(curves, &g, gap) {
                ins.push_curve(
                    format!("{gap} ({})", layers_text(layers)),
                    false,
                    Series::new("", line(BLACK, false), pts.to_vec()),
                );
            }
            p.inset = Some(Box::new(ins));
            p.panel.inset_corner = Corner::LowerLeft;
            panels.push(p);
        }
        c.outs.push(series_figure(
            format!("fig04_eos_{}", g.stem()),
            format!("{}: equations of state", g.label()),
            PAIR,
            (1, 2),
            panels,
        ));
    }
}

fn fig05_dxy_tg(inp: &Inputs, c: &mut Collector) {
    if !need(inp, c, "fig05_dxy_tg", &["meshes.csv", "curves.csv"]) {
        return;
    }
    let curves = inp.curves.as_ref().unwrap();
    for (g, meshes) in inp.groups() {
        let note = shapes_note(&meshes);
        let mut p = PanelB::new(
            "dxy_tg",
            &format!("in-fit meshes: {note}"),
            "φ",
            "√(m d² Dxy²/Tg)",
        );
        add_fit_points(
            &mut p,
            &meshes,
            |m| m.mean[PHI],
            |m| m.mean[DXY_OVER_SQRT_TG],
            |m| m.std[DXY_OVER_SQRT_TG],
            true,
        );
        for (curve, label, dashed) in [
            ("derived_dxy_tg", "from the fits", false),
            ("kinetic_dxy_tg", "kinetic theory √(f_Tg/f_σ)", true),
        ] {
            if let Some((layers, pts)) = pick_curve(curves, &g, curve) {
                let label = if curve == "derived_dxy_tg" {
                    format!("{label} ({})", layers_text(layers))
                } else {
                    label.to_string()
                };
                p.push_curve(
                    label,
                    true,
                    Series::new("", line(BLACK, dashed), pts.to_vec()),
                );
            }
        }
        p.panel.legend = Some(Corner::UpperLeft);
        c.outs.push(series_figure(
            format!("fig05_dxy_tg_{}", g.stem()),
            format!("{}: shear rate over √Tg", g.label()),
            SINGLE,
            (1, 1),
            vec![p],
        ));
    }
}

fn fig06_mu(inp: &Inputs, c: &mut Collector) {
    if !need(inp, c, "fig06_mu", &["meshes.csv", "curves.csv"]) {
        return;
    }
    let (curves, fits) = (
        inp.curves.as_ref().unwrap(),
        inp.fits.as_deref().unwrap_or(&[]),
    );
    for (g, meshes) in inp.groups() {
        let note = shapes_note(&meshes);
        let mut p = PanelB::new(
            "mu",
            &format!("in-fit meshes: {note}"),
            "I_s = |Dxy|√(m/P)",
            "μ* = −σxy sgn(Dxy)/P",
        );
        p.panel.x_log = true;
        add_fit_points(
            &mut p,
            &meshes,
            |m| m.mean[I_S],
            |m| m.mean[MU_STAR],
            |m| m.std[MU_STAR],
            true,
        );
        for (curve, kind, dashed) in [
            ("mu_i", "μ(I) fit", false),
            ("mu_power", "power-law fit", true),
        ] {
            if let Some((layers, pts)) = pick_curve(curves, &g, curve) {
                let fit = find_fit(fits, &g, layers, curve);
                let label = fit_label(kind, fit, layers, &[]);
                p.push_curve(
                    label,
                    true,
                    Series::new("", line(BLACK, dashed), pts.to_vec()),
                );
            }
            failed_fit_note(&mut p, find_fit(fits, &g, "ab", curve), kind);
        }
        p.panel.legend = Some(Corner::UpperLeft);
        c.outs.push(series_figure(
            format!("fig06_mu_{}", g.stem()),
            format!("{}: effective friction", g.label()),
            SINGLE,
            (1, 1),
            vec![p],
        ));
    }
}

fn fig07_shear(inp: &Inputs, c: &mut Collector) {
    if !need(
        inp,
        c,
        "fig07_shear",
        &["meshes.csv", "curves.csv", "fits.json"],
    ) {
        return;
    }
    let (curves, fits) = (inp.curves.as_ref().unwrap(), inp.fits.as_deref().unwrap());
    for (g, meshes) in inp.groups() {
        let note = shapes_note(&meshes);
        let mut p = PanelB::new(
            "shear",
            &format!("in-fit meshes: {note}"),
            "φ",
            "−σxy sgn(Dxy)/(m Dxy²)",
        );
        p.panel.y_log = true;
        add_fit_points(
            &mut p,
            &meshes,
            |m| m.mean[PHI],
            |m| m.mean[SHEAR_RATIO],
            |m| m.std[SHEAR_RATIO],
            true,
        );
        if let Some((layers, pts)) = pick_curve(curves, &g, "shear_divergence") {
            p.push_curve(
                format!("from the fits ({})", layers_text(layers)),
                true,
                Series::new("", line(BLACK, false), pts.to_vec()),
            );
        }
        p.panel.legend = Some(Corner::LowerRight);
        let mut ins = PanelB::new("shear_gap", "", "φ_s − φ", "shear ratio");
        ins.panel.x_log = true;
        ins.panel.y_log = true;
        ins.fit_to_data = false;
        let fit = find_fit(fits, &g, "ab", "eos_s");
        failed_fit_note(&mut p, fit, "eos_s fit (a+b)");
        if let Some(phis) = fit
            .filter(|f| f.ok())
            .and_then(|f| f.param("phi_s", "phi"))
            .map(|p| p.value)
            .filter(|v| v.is_finite())
        {
            add_fit_points(
                &mut ins,
                &meshes,
                move |m| phis - m.mean[PHI],
                |m| m.mean[SHEAR_RATIO],
                |m| m.std[SHEAR_RATIO],
                false,
            );
        }
        if let Some((layers, pts)) = pick_curve(curves, &g, "shear_divergence_gap") {
            ins.push_curve(
                format!("shear_divergence_gap ({})", layers_text(layers)),
                false,
                Series::new("", line(BLACK, false), pts.to_vec()),
            );
        }
        p.inset = Some(Box::new(ins));
        p.panel.inset_corner = Corner::UpperLeft;
        c.outs.push(series_figure(
            format!("fig07_shear_{}", g.stem()),
            format!("{}: shear stress over m Dxy²", g.label()),
            SINGLE,
            (1, 1),
            vec![p],
        ));
    }
}

// ---------------------------------------------------------------------------
// Comparisons across groups (Figs. 8, 9)
// ---------------------------------------------------------------------------

fn fig08_eos_per_mu(inp: &Inputs, c: &mut Collector) {
    if !need(
        inp,
        c,
        "fig08_eos_per_mu",
        &["meshes.csv", "curves.csv", "fits.json"],
    ) {
        return;
    }
    let (curves, fits) = (inp.curves.as_ref().unwrap(), inp.fits.as_deref().unwrap());
    let groups = inp.groups();
    let dispersities: BTreeSet<&str> = groups.keys().map(|g| g.dispersity.as_str()).collect();
    for disp in dispersities {
        let stem = format!("fig08_eos_per_mu_{}", sanitize(disp));
        let gs: Vec<(&Group, &Vec<&Mesh>)> = groups
            .iter()
            .filter(|(g, _)| g.dispersity == disp)
            .collect();
        let mus: BTreeSet<F> = gs.iter().map(|(g, _)| g.mu_p).collect();
        if mus.len() < 2 {
            c.skip(
                stem,
                format!("needs several μp (found {} for {disp})", mus.len()),
            );
            continue;
        }
        let mut left = PanelB::new(
            "eos_s",
            "φ against I_s (solid: (a), dashed: (b))",
            "I_s = |Dxy|√(m/P)",
            "φ",
        );
        for (i, (g, meshes)) in gs.iter().enumerate() {
            for (j, layer) in ["a", "b"].into_iter().enumerate() {
                let sel: Vec<&Mesh> = meshes
                    .iter()
                    .copied()
                    .filter(|m| m.in_fit && m.layer == layer)
                    .collect();
                let s = styled(
                    xy_err(&sel, |m| m.mean[I_S], |m| m.mean[PHI], |m| m.std[PHI]),
                    Style::Markers {
                        color: color(i),
                        shape: layer_shape(layer),
                    },
                );
                let name = format!("μp = {}, {}, ({layer})", g.mu_p.0, g.material);
                if j == 0 {
                    left.push(format!("μp = {}, {}", g.mu_p.0, g.material), true, s);
                    if let Some((n, _)) = left.series.last_mut() {
                        *n = name;
                    }
                } else {
                    left.push(name, false, s);
                }
                let key = ((*g).clone(), "eos_s".to_string(), layer.to_string());
                if let Some(pts) = curves.get(&key) {
                    left.push_curve(
                        format!("eos_s fit ({layer}), μp = {}, {}", g.mu_p.0, g.material),
                        false,
                        Series::new("", line(color(i), j == 1), pts.clone()),
                    );
                }
            }
        }
        left.panel.legend = Some(Corner::UpperRight);
        let materials: BTreeSet<&str> = gs.iter().map(|(g, _)| g.material.as_str()).collect();
        let mut mids = Vec::new();
        for (pname, prefix, sym) in [("phi_s", "phi", "φ_s"), ("alpha_s", "alpha", "α_s")] {
            let mut p = PanelB::new(pname, &format!("{sym} (fit a+b)"), "μp", sym);
            for (i, mat) in materials.iter().enumerate() {
                let mut pts = Vec::new();
                let mut errs = Vec::new();
                for (g, _) in gs.iter().filter(|(g, _)| g.material == *mat) {
                    let par = find_fit(fits, g, "ab", "eos_s")
                        .filter(|f| f.ok())
                        .and_then(|f| f.param(pname, prefix));
                    if let Some(par) = par {
                        pts.push((g.mu_p.0, par.value));
                        errs.push(par.error);
                    }
                }
                let st = Style::MarkersAndLine {
                    color: if materials.len() == 1 {
                        BLACK
                    } else {
                        color(i)
                    },
                    shape: shape_for(i),
                };
                p.push(
                    mat.to_string(),
                    materials.len() > 1,
                    Series::new("", st, pts).with_y_err(errs),
                );
            }
            if materials.len() > 1 {
                p.panel.legend = Some(Corner::UpperRight);
            }
            mids.push(p);
        }
        let mut panels = vec![left];
        panels.extend(mids);
        c.outs.push(series_figure(
            stem,
            format!("{disp}: equation of state φ(I_s) for each μp"),
            TRIPLE,
            (1, 3),
            panels,
        ));
    }
}

fn fig09_mu_per_mu(inp: &Inputs, c: &mut Collector) {
    let stem = "fig09_mu_per_mu";
    if !need(inp, c, stem, &["meshes.csv", "curves.csv"]) {
        return;
    }
    let curves = inp.curves.as_ref().unwrap();
    let groups = inp.groups();
    if groups.len() < 2 {
        c.skip(
            stem,
            format!("needs several groups (found {})", groups.len()),
        );
        return;
    }
    let mut p = PanelB::new(
        "mu",
        "in-fit meshes, μ(I) fits",
        "I_s = |Dxy|√(m/P)",
        "μ* = −σxy sgn(Dxy)/P",
    );
    p.panel.x_log = true;
    for (i, (g, meshes)) in groups.iter().enumerate() {
        let sel: Vec<&Mesh> = meshes.iter().copied().filter(|m| m.in_fit).collect();
        let s = styled(
            xy_err(
                &sel,
                |m| m.mean[I_S],
                |m| m.mean[MU_STAR],
                |m| m.std[MU_STAR],
            ),
            Style::Markers {
                color: color(i),
                shape: shape_for(i),
            },
        );
        p.push(g.label(), true, s);
        if let Some((layers, pts)) = pick_curve(curves, g, "mu_i") {
            p.push_curve(
                format!("mu_i fit ({}), {}", layers_text(layers), g.label()),
                false,
                Series::new("", line(color(i), false), pts.to_vec()),
            );
        }
    }
    p.panel.legend = Some(Corner::UpperLeft);
    c.outs.push(series_figure(
        stem.into(),
        "Effective friction μ*(I_s) for each group".into(),
        SINGLE,
        (1, 1),
        vec![p],
    ));
}

// ---------------------------------------------------------------------------
// Time series and ejecta (Figs. 10, 12)
// ---------------------------------------------------------------------------

fn fig10_tg_series(inp: &Inputs, c: &mut Collector) {
    let stem = "fig10_tg_series";
    if !need(inp, c, stem, &["tg_center.csv"]) {
        return;
    }
    let tg = inp.tg.as_ref().unwrap();
    // (group, tc) → the largest φ̃0, then the first seed
    let mut pick: BTreeMap<(Group, F), (F, F)> = BTreeMap::new();
    for (g, tc, phi0, seed) in tg.keys() {
        let e = pick.entry((g.clone(), *tc)).or_insert((*phi0, *seed));
        if *phi0 > e.0 || (*phi0 == e.0 && *seed < e.1) {
            *e = (*phi0, *seed);
        }
    }
    let disps: BTreeSet<&str> = pick.keys().map(|(g, _)| g.dispersity.as_str()).collect();
    let mats: BTreeSet<(&str, F)> = pick
        .keys()
        .map(|(g, tc)| (g.material.as_str(), *tc))
        .collect();
    let label_of = |g: &Group, tc: F, phi0: F, seed: F| {
        let mut label = String::new();
        if disps.len() > 1 {
            label.push_str(&format!("{}, ", g.dispersity));
        }
        label.push_str(&format!("μp = {}, tc = {}", g.mu_p.0, sig3(tc.0)));
        let same_tc_other_mat = mats.iter().any(|(m, t)| *t == tc && *m != g.material);
        if same_tc_other_mat {
            label.push_str(&format!(", {}", g.material));
        }
        label.push_str(&format!(" ({PHI0} = {}, seed {})", phi0.0, seed.0));
        label
    };
    if let Some(bursts) = &inp.bursts {
        fig10_with_bursts(tg, bursts, &pick, &label_of, c);
        return;
    }
    let mut p = PanelB::new("tg", "", "t (d/u0)", "Tg (u0²)");
    p.panel.y_log = true;
    for (i, ((g, tc), (phi0, seed))) in pick.iter().enumerate() {
        let key = (g.clone(), *tc, *phi0, *seed);
        let pts = tg[&key].clone();
        let label = label_of(g, *tc, *phi0, *seed);
        p.push(label, true, Series::new("", line(color(i), false), pts));
    }
    p.panel.legend = Some(Corner::UpperRight);
    c.outs.push(series_figure(
        stem.into(),
        format!("Tg(t) near the centre, layer (a), largest {PHI0}, first seed"),
        SINGLE,
        (1, 1),
        vec![p],
    ));
}

/// Figure 10 with the reduce stage's burst counts: one panel per run, on
/// common axes, the detected bursts marked and counted in the legend.
fn fig10_with_bursts(
    tg: &TgSeries,
    bursts: &Bursts,
    pick: &BTreeMap<(Group, F), (F, F)>,
    label_of: &dyn Fn(&Group, F, F, F) -> String,
    c: &mut Collector,
) {
    let mut keys: Vec<RunKey> = pick
        .iter()
        .map(|((g, tc), (phi0, seed))| (g.clone(), *tc, *phi0, *seed))
        .collect();
    // Soft to hard within each dispersity and μp, the order a reader
    // compares them in (not the materials' names).
    keys.sort_by(|a, b| {
        let rank = |k: &RunKey| {
            (
                k.0.dispersity.clone(),
                k.0.mu_p,
                std::cmp::Reverse(k.1),
                k.0.material.clone(),
            )
        };
        rank(a).cmp(&rank(b))
    });
    // Common ranges: all of t, whole decades of the positive Tg.
    let (mut xs, mut ys) = (Span::empty(), Span::empty());
    for k in &keys {
        for &(t, v) in &tg[k] {
            if t.is_finite() && v.is_finite() && v > 0.0 {
                xs.add(t);
                ys.add(v.log10());
            }
        }
    }
    let cols = if keys.len() > 2 { 2 } else { 1 };
    let rows = keys.len().div_ceil(cols);
    let mut panels = Vec::new();
    for (i, k) in keys.iter().enumerate() {
        let (g, tc, phi0, seed) = k;
        let count = bursts.counts.get(k);
        let title = match count {
            Some(n) => format!(
                "{}: {n} burst{}",
                label_of(g, *tc, *phi0, *seed),
                if *n == 1 { "" } else { "s" }
            ),
            None => format!("{}: no burst count", label_of(g, *tc, *phi0, *seed)),
        };
        let mut p = PanelB::new(&format!("run{}", i + 1), &title, "t (d/u0)", "Tg (u0²)");
        p.panel.y_log = true;
        if xs.ok() && ys.ok() {
            let yd = ys.decades();
            p.panel.x_range = Some((xs.0.min(0.0), xs.1));
            p.panel.y_range = Some((10f64.powf(yd.0), 10f64.powf(yd.1)));
        }
        p.push(
            "Tg",
            true,
            Series::new("", line(color(i), false), tg[k].clone()),
        );
        p.push(
            format!("{} σ threshold", crate::reduce::bursts::BURST_SIGMAS),
            true,
            Series::new(
                "",
                line(BLACK, true),
                crate::reduce::bursts::burst_threshold(&tg[k]),
            ),
        );
        if let Some(n) = count {
            let peaks = bursts.peaks.get(k).cloned().unwrap_or_default();
            p.push(
                format!("bursts: {n}"),
                true,
                Series::new(
                    "",
                    Style::Markers {
                        color: BLACK,
                        shape: Shape::Triangle,
                    },
                    peaks,
                ),
            );
        }
        p.panel.legend = Some(Corner::UpperRight);
        panels.push(p);
    }
    let size = (1400, 350 * rows as u32);
    c.outs.push(series_figure(
        "fig10_tg_series".into(),
        format!(
            "Tg(t) near the centre, layer (a), largest {PHI0}, first seed; bursts: ln Tg above its running median (±{} d/u0) by {} σ (MAD), from t = {}",
            0.5 * crate::reduce::bursts::BURST_WINDOW,
            crate::reduce::bursts::BURST_SIGMAS,
            crate::reduce::bursts::BURST_SKIP
        ),
        size,
        (rows, cols),
        panels,
    ));
}

fn fig12_ejecta(inp: &Inputs, c: &mut Collector) {
    let stem = "fig12_ejecta";
    if !need(inp, c, stem, &["ejecta.csv"]) {
        return;
    }
    let ej = inp.ejecta.as_ref().unwrap();
    // largest φ̃0 of each group
    let mut pick: BTreeMap<&Group, F> = BTreeMap::new();
    for (g, phi0) in ej.keys() {
        let e = pick.entry(g).or_insert(*phi0);
        if *phi0 > *e {
            *e = *phi0;
        }
    }
    let many = pick.len() > 1;
    let mut p = PanelB::new(
        "ejecta",
        "",
        "ejecta angle ψ = atan2(vx, |vy|) (°)",
        "fraction",
    );
    p.panel.x_range = Some((-90.0, 90.0));
    for (i, (g, phi0)) in pick.iter().enumerate() {
        let bins = &ej[&((*g).clone(), *phi0)];
        let pts: Vec<(f64, f64)> = bins.iter().map(|b| (0.5 * (b.0 + b.1), b.3)).collect();
        let st = if many {
            Style::MarkersAndLine {
                color: color(i),
                shape: shape_for(i),
            }
        } else {
            Style::Bars { color: color(i) }
        };
        p.push(
            format!("{}, {}", g.label(), phi0_label(phi0.0)),
            true,
            Series::new("", st, pts),
        );
    }
    p.panel.legend = Some(Corner::UpperLeft);
    c.outs.push(series_figure(
        stem.into(),
        format!("Ejecta angles at the largest {PHI0} (summed over seeds)"),
        SINGLE,
        (1, 1),
        vec![p],
    ));
}

// ---------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    /// (dispersity, μp, material, tc) of a synthetic group.
    type G = (&'static str, f64, &'static str, f64);

    const PHI0S: [f64; 3] = [0.7, 0.8, 0.9];

    /// The synthetic constitutive model: I_T → (φ, I_s, μ*).
    fn model(mu: f64, it: f64) -> (f64, f64, f64) {
        let phit = 0.84 - 0.03 * mu;
        let phi = phit - 0.3 * it.powf(2.0 / 1.5);
        let is = 1.5 * it.powf(1.2);
        let mus = 0.1 + 0.04 * mu + 0.35 * is / (0.4 + is);
        (phi, is, mus)
    }

    fn write(dir: &Path, name: &str, text: &str) {
        fs::write(dir.join(name), text).unwrap();
    }

    /// Writes a plausible reduce directory for the given groups.
    fn synth(dir: &Path, groups: &[G]) {
        fs::create_dir_all(dir).unwrap();
        // meshes.csv
        let mut h = String::from(
            "dispersity,mu_p,material,tc,e,phi0,layer,bin,x,y,seeds,grain_samples_min,in_fit",
        );
        for q in QUANTITIES {
            h.push_str(&format!(",{q}_mean,{q}_std"));
        }
        let mut m = h + "\n";
        for &(d, mu, mat, tc) in groups {
            for phi0 in PHI0S {
                for (li, layer) in ["a", "b"].into_iter().enumerate() {
                    for bin in 0..10 {
                        let y = -4.5 + bin as f64;
                        let lf = 1.0 + 0.3 * li as f64;
                        let it = 0.25 * (1.3 - phi0) * (0.3 + 0.7 * y.abs() / 4.5) * lf;
                        let (phi, is, mus) = model(mu, it);
                        let tg = 0.002 * (1.0 + (y / 3.0).powi(2)) * (1.2 - phi0) * lf;
                        let p = tg / (it * it);
                        let sg = if y < 0.0 { -1.0 } else { 1.0 };
                        let dxy = sg * is * p.sqrt();
                        let vy = -0.5 * (1.0 - (y / 5.0).powi(2)) / lf;
                        let vals = [
                            0.3 * y / 4.5 * lf,
                            vy,
                            vy.abs(),
                            tg,
                            (2.0 * tg).sqrt(),
                            phi,
                            phi / (std::f64::consts::PI / (2.0 * 3f64.sqrt())),
                            -1.1 * p,
                            -0.9 * p,
                            -mus * p * sg,
                            p,
                            dxy,
                            it,
                            is,
                            mus,
                            3.0 + phi,
                            0.1,
                            is / it,
                            mus / (is * is),
                        ];
                        let in_fit = u8::from(y.abs() < 3.5);
                        m.push_str(&format!(
                            "{d},{mu},{mat},{tc},0.5,{phi0},{layer},{bin},{},{y},3,120,{in_fit}",
                            1.0 + 2.0 * li as f64
                        ));
                        for (q, v) in vals.into_iter().enumerate() {
                            let rel = if q == PHI || q == PHI_OVER_PHIMAX {
                                0.003
                            } else {
                                0.03
                            };
                            m.push_str(&format!(",{v},{}", rel * v.abs() + 1e-5));
                        }
                        m.push('\n');
                    }
                }
            }
        }
        write(dir, "meshes.csv", &m);
        // curves.csv and fits.json
        let mut cu = String::from("dispersity,mu_p,material,layers,curve,x,y\n");
        let mut fits = Vec::new();
        for &(d, mu, mat, _) in groups {
            let phit = 0.84 - 0.03 * mu;
            for k in 0..=60 {
                let it = 10f64.powf(-3.0 + 3.0 * k as f64 / 60.0);
                let (phi, is, mus) = model(mu, it);
                let rows = [
                    ("ab", "eos_t", it, phi),
                    ("ab", "eos_s", is, phi),
                    ("a", "eos_s", is, phi + 0.003),
                    ("b", "eos_s", is, phi - 0.003),
                    ("ab", "eos_t_gap", it, phit - phi),
                    ("ab", "eos_s_gap", is, phit - phi),
                    ("ab", "mu_i", is, mus),
                    ("ab", "mu_power", is, 0.1 + 0.04 * mu + 0.5 * is.powf(0.6)),
                    ("ab", "derived_dxy_tg", phi, is / it),
                    ("ab", "kinetic_dxy_tg", phi, 0.9 * is / it),
                    ("ab", "shear_divergence", phi, mus / (is * is)),
                    ("ab", "shear_divergence_gap", phit - phi, mus / (is * is)),
                ];
                for (l, c, x, y) in rows {
                    cu.push_str(&format!("{d},{mu},{mat},{l},{c},{x},{y}\n"));
                }
            }
            let fit = |layers: &str,
                       fit: &str,
                       x: &str,
                       y: &str,
                       params: &[(&str, f64)],
                       status: &str| {
                let ps: Vec<String> = params
                    .iter()
                    .map(|(n, v)| {
                        format!(r#"{{"name":"{n}","value":{v},"error":{}}}"#, v.abs() * 0.02)
                    })
                    .collect();
                format!(
                    r#"{{"dispersity":"{d}","mu_p":{mu},"material":"{mat}","layers":"{layers}","fit":"{fit}","x":"{x}","y":"{y}","formula":"phi = phi_T - a_T I_T^(2/alpha_T)","params":[{}],"fixed":[{{"name":"mu_s","value":0.0}}],"chi2":1.5,"dof":40,"reduced_chi2":null,"points":44,"status":"{status}"}}"#,
                    ps.join(",")
                )
            };
            fits.push(fit(
                "ab",
                "eos_t",
                "i_t",
                "phi",
                &[("phi_T", phit), ("a_T", 0.3), ("alpha_T", 1.5)],
                "ok",
            ));
            fits.push(fit(
                "ab",
                "eos_s",
                "i_s",
                "phi",
                &[("phi_s", phit), ("a_s", 0.2), ("alpha_s", 1.8 - 0.1 * mu)],
                "ok",
            ));
            fits.push(fit(
                "a",
                "eos_s",
                "i_s",
                "phi",
                &[("phi_s", phit + 0.003), ("a_s", 0.2), ("alpha_s", 1.8)],
                "ok",
            ));
            fits.push(fit(
                "ab",
                "mu_i",
                "i_s",
                "mu_star",
                &[("mu_s", 0.1), ("mu_2", 0.45), ("I_0", 0.4)],
                "ok",
            ));
            fits.push(fit(
                "ab",
                "mu_power",
                "i_s",
                "mu_star",
                &[("mu_s", 0.1), ("b", 0.5), ("n", 0.6)],
                "ok",
            ));
            fits.push(fit(
                "a",
                "mu_power",
                "i_s",
                "mu_star",
                &[],
                "did not converge after 200 iterations",
            ));
        }
        write(dir, "curves.csv", &cu);
        write(dir, "fits.json", &format!("[{}]", fits.join(",\n")));
        // tg_center.csv
        let mut tg = String::from("dispersity,mu_p,material,tc,phi0,seed,t,tg\n");
        for &(d, mu, mat, tc) in groups {
            for phi0 in PHI0S {
                for seed in [2, 1] {
                    for k in 0..=150 {
                        let t = 2.0 * k as f64;
                        let v = 0.003
                            * (1.2 - phi0)
                            * (1.0 + 2.0 * (-t / 30.0).exp())
                            * (1.0 + 0.1 * (t / 7.0 + seed as f64 + mu).sin());
                        tg.push_str(&format!("{d},{mu},{mat},{tc},{phi0},{seed},{t},{v}\n"));
                    }
                }
            }
        }
        write(dir, "tg_center.csv", &tg);
        // ejecta.csv
        let mut ej =
            String::from("dispersity,mu_p,material,phi0,angle_lo,angle_hi,count,fraction\n");
        for &(d, mu, mat, _) in groups {
            for phi0 in PHI0S {
                let counts: Vec<f64> = (0..36)
                    .map(|b| {
                        let c = -87.5 + 5.0 * b as f64;
                        (1000.0 * (-((c - 20.0 - 10.0 * mu) / (25.0 + 10.0 * phi0)).powi(2)).exp())
                            .round()
                    })
                    .collect();
                let total: f64 = counts.iter().sum();
                for (b, n) in counts.iter().enumerate() {
                    let lo = -90.0 + 5.0 * b as f64;
                    ej.push_str(&format!(
                        "{d},{mu},{mat},{phi0},{lo},{},{n},{}\n",
                        lo + 5.0,
                        n / total
                    ));
                }
            }
        }
        write(dir, "ejecta.csv", &ej);
        // snapshot: a wall column and a small jet block
        let mut gr = String::from("x,y,r,species,kind\n");
        let mut centres = Vec::new();
        for k in 0..9 {
            let y = -4.0 + k as f64;
            gr.push_str(&format!("-0.5,{y},0.5,0,wall\n"));
            centres.push((-0.5, y));
        }
        for i in 0..5 {
            for j in 0..8 {
                let x = 0.45 + 0.9 * i as f64;
                let y = -3.5 + j as f64 + if i % 2 == 1 { 0.3 } else { 0.0 };
                let sp = (i + j) % 2;
                let r = if sp == 0 { 0.5 } else { 0.4 };
                gr.push_str(&format!("{x},{y},{r},{sp},jet\n"));
                centres.push((x, y));
            }
        }
        write(dir, "snapshot_grains.csv", &gr);
        let mut co = String::from("x0,y0,x1,y1,force\n");
        let mut n = 0;
        'outer: for a in 0..centres.len() {
            for b in a + 1..centres.len() {
                let (p, q) = (centres[a], centres[b]);
                if ((p.0 - q.0).powi(2) + (p.1 - q.1).powi(2)).sqrt() < 1.05 {
                    let f = 1.0 + ((n * 37) % 11) as f64 * 0.3;
                    co.push_str(&format!("{},{},{},{},{f}\n", p.0, p.1, q.0, q.1));
                    n += 1;
                    if n == 40 {
                        break 'outer;
                    }
                }
            }
        }
        write(dir, "snapshot_contacts.csv", &co);
        write(
            dir,
            "snapshot.json",
            r#"{"dispersity":"bi","mu_p":0.0,"material":"soft","phi0":0.9,"seed":1,"t":300.0}"#,
        );
        write(dir, "steady.csv", "ignored\n");
    }

    const ONE: [G; 1] = [("bi", 0.0, "soft", 0.1)];

    #[test]
    fn deterministic_and_skips() {
        let tmp = tempfile::tempdir().unwrap();
        let red = tmp.path().join("reduce");
        synth(&red, &ONE);
        let (o1, o2) = (tmp.path().join("f1"), tmp.path().join("f2"));
        let r1 = write_all(&red, &o1).unwrap();
        let r2 = write_all(&red, &o2).unwrap();
        assert_eq!(r1, r2);
        let expect = [
            "fig01_snapshot",
            "fig02_profiles_tg_phi_bi_mu0_soft",
            "fig03_stress_profiles_bi_mu0_soft",
            "fig04_eos_bi_mu0_soft",
            "fig05_dxy_tg_bi_mu0_soft",
            "fig06_mu_bi_mu0_soft",
            "fig07_shear_bi_mu0_soft",
            "fig10_tg_series",
            "fig11_velocity_profiles_bi_mu0_soft",
            "fig12_ejecta",
        ];
        assert_eq!(r1.written, expect);
        let reason = |stem: &str| {
            r1.skipped
                .iter()
                .find(|(s, _)| s == stem)
                .map(|(_, r)| r.clone())
                .unwrap_or_else(|| panic!("{stem} not skipped: {:?}", r1.skipped))
        };
        assert!(reason("fig08_eos_per_mu_bi").contains("several μp"));
        assert!(reason("fig09_mu_per_mu").contains("several groups"));
        for stem in &r1.written {
            for ext in ["csv", "svg"] {
                let a = fs::read(o1.join(format!("{stem}.{ext}"))).unwrap();
                let b = fs::read(o2.join(format!("{stem}.{ext}"))).unwrap();
                assert!(a == b, "{stem}.{ext} differs");
                assert!(a.len() > 100, "{stem}.{ext} is tiny");
            }
            let a =
                plot::decode_png_rgb(&fs::read(o1.join(format!("{stem}.png"))).unwrap()).unwrap();
            let b =
                plot::decode_png_rgb(&fs::read(o2.join(format!("{stem}.png"))).unwrap()).unwrap();
            assert!(a == b, "{stem}.png pixels differ");
        }
        // no temporary files left behind
        for e in fs::read_dir(&o1).unwrap() {
            let name = e.unwrap().file_name().into_string().unwrap();
            assert!(!name.starts_with('.'), "left {name}");
        }
        // the CSV holds the drawn data, fit curves included
        let csv = fs::read_to_string(o1.join("fig04_eos_bi_mu0_soft.csv")).unwrap();
        assert!(csv.starts_with("panel,series,x,y,y_err\n"));
        assert!(csv.contains("eos_t_gap"));
        assert!(csv.contains("φ\u{303}0 = 0.9"));
        assert!(csv
            .lines()
            .any(|l| l.starts_with("eos_t,fit (a+b)") || l.starts_with("eos_t,\"fit (a+b)")));
    }

    #[test]
    fn the_inset_goes_where_it_hides_no_data_and_not_the_legend() {
        let dots = |pts: Vec<(f64, f64)>| {
            let style = Style::Markers {
                color: BLACK,
                shape: Shape::Circle,
            };
            Series::new("data", style, pts)
        };
        // Points along the diagonal, none near its middle: the upper-left and
        // lower-right corners are free, the other two are not.
        let diagonal: Vec<(f64, f64)> = (0..20)
            .filter(|k| !(7..13).contains(k))
            .map(|k| (k as f64, k as f64))
            .collect();
        for (legend, asked) in [
            (Corner::UpperRight, Corner::LowerLeft),
            (Corner::UpperLeft, Corner::UpperLeft),
            (Corner::LowerRight, Corner::UpperRight),
        ] {
            let mut p = PanelB::new("t", "t", "x", "y");
            p.push("d", true, dots(diagonal.clone()));
            let mut ins = PanelB::new("i", "", "a", "b");
            ins.push("i", false, dots(vec![(1.0, 1.0), (2.0, 3.0)]));
            p.inset = Some(Box::new(ins));
            p.panel.inset_corner = asked;
            p.panel.legend = Some(legend);
            let size = p.place_legend((600.0, 450.0), 1.0);
            p.place_inset(size);
            let (pts, xr, yr) = p.frame().unwrap();
            let (l, c) = (p.panel.legend.unwrap(), p.panel.inset_corner);
            assert!(
                matches!(l, Corner::UpperLeft | Corner::LowerRight),
                "legend at {l:?}"
            );
            assert_ne!(c, l, "the inset over the legend");
            let f = p.panel.inset_size + 0.03;
            assert_eq!(
                covered(&pts, &xr, &yr, c, f, f),
                0,
                "the inset at {c:?} hides data"
            );
        }
    }

    #[test]
    fn malformed_meshes_names_file_and_column() {
        let tmp = tempfile::tempdir().unwrap();
        let red = tmp.path().join("reduce");
        synth(&red, &ONE);
        let text = fs::read_to_string(red.join("meshes.csv")).unwrap();
        let header = text.lines().next().unwrap();
        let drop = header.split(',').position(|h| h == "tg_mean").unwrap();
        let cut: String = text
            .lines()
            .map(|l| {
                let f: Vec<&str> = l
                    .split(',')
                    .enumerate()
                    .filter(|(i, _)| *i != drop)
                    .map(|(_, f)| f)
                    .collect();
                f.join(",") + "\n"
            })
            .collect();
        write(&red, "meshes.csv", &cut);
        let err = write_all(&red, &tmp.path().join("out")).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("reduce/meshes.csv"), "{msg}");
        assert!(msg.contains("no column `tg_mean`"), "{msg}");
        assert!(msg.contains("rerun granjet reduce"), "{msg}");
        // a bad number names the line and column
        write(
            &red,
            "meshes.csv",
            &text.replacen(",0.5,0.7,a,0,", ",0.5,zz,a,0,", 1),
        );
        let msg = write_all(&red, &tmp.path().join("out"))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("line 2: column `phi0`: `zz` is not a number"),
            "{msg}"
        );
        // bad JSON is an error too
        write(&red, "meshes.csv", &text);
        write(&red, "fits.json", "[{\"dispersity\": 1");
        let msg = write_all(&red, &tmp.path().join("out"))
            .unwrap_err()
            .to_string();
        assert!(msg.contains("fits.json: bad JSON"), "{msg}");
    }

    #[test]
    fn missing_inputs_skip_figures() {
        let tmp = tempfile::tempdir().unwrap();
        let red = tmp.path().join("reduce");
        synth(&red, &ONE);
        for f in ["ejecta.csv", "snapshot.json", "curves.csv", "tg_center.csv"] {
            fs::remove_file(red.join(f)).unwrap();
        }
        let r = write_all(&red, &tmp.path().join("out")).unwrap();
        assert_eq!(
            r.written,
            [
                "fig02_profiles_tg_phi_bi_mu0_soft",
                "fig03_stress_profiles_bi_mu0_soft",
                "fig11_velocity_profiles_bi_mu0_soft"
            ]
        );
        let reasons: BTreeMap<&str, &str> = r
            .skipped
            .iter()
            .map(|(s, r)| (s.as_str(), r.as_str()))
            .collect();
        assert!(reasons["fig01_snapshot"].contains("snapshot.json"));
        assert!(reasons["fig04_eos"].contains("curves.csv"));
        assert!(reasons["fig12_ejecta"].contains("ejecta.csv"));
        assert!(reasons["fig10_tg_series"].contains("tg_center.csv"));
        // an empty directory writes nothing and skips everything
        let empty = tmp.path().join("empty");
        fs::create_dir_all(&empty).unwrap();
        let r = write_all(&empty, &tmp.path().join("out2")).unwrap();
        assert!(r.written.is_empty());
        assert_eq!(r.skipped.len(), 12);
        // a header-only meshes.csv skips the mesh figures with a reason
        let text = fs::read_to_string(red.join("meshes.csv")).unwrap();
        write(&empty, "meshes.csv", text.lines().next().unwrap());
        let r = write_all(&empty, &tmp.path().join("out3")).unwrap();
        assert!(r.written.is_empty());
        assert!(r.skipped.iter().any(
            |(s, why)| s == "fig02_profiles_tg_phi" && why.ends_with("meshes.csv has no rows")
        ));
    }

    #[test]
    fn csv_reader_handles_quotes() {
        assert_eq!(
            split_csv_line("a,\"b,c\",\"d \"\"e\"\"\",").unwrap(),
            ["a", "b,c", "d \"e\"", ""]
        );
        assert!(split_csv_line("\"open").is_err());
        assert!(split_csv_line("\"a\"b").is_err());
        let t = Table::parse(Path::new("x.csv"), "a,b\r\n1,NaN\r\n\r\n2,\n").unwrap();
        assert_eq!(t.rows.len(), 2);
        assert!(t.num(&t.rows[0], 1).unwrap().is_nan());
        assert!(t.num(&t.rows[1], 1).unwrap().is_nan());
        let e = Table::parse(Path::new("x.csv"), "a,b\n1\n").err().unwrap();
        assert!(e.to_string().contains("line 2: 1 fields"));
        let mut s = String::new();
        csv_row(&mut s, &["p", "μp = 0, soft", "q\"x"]);
        assert_eq!(s, "p,\"μp = 0, soft\",\"q\"\"x\"\n");
        assert_eq!(sig3(0.84123), "0.841");
        assert_eq!(sig3(1234.6), "1235");
        assert_eq!(sig3(-0.000123456), "\u{2212}0.000123");
        let g = Group {
            dispersity: "bi".into(),
            mu_p: F(0.2),
            material: "soft/x".into(),
        };
        assert_eq!(g.stem(), "bi_mu0p2_soft-x");
    }
}
