//! The reduce stage's tables as the figures read them: a tiny CSV reader,
//! a parser per file, and [`Inputs`], everything read from the reduce
//! directory. Every column is looked up by its name in the file's header; a
//! missing one is an error that names the column and the file.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Deserializer};

use super::error::{input_err, io_err, FigureError};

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
pub(super) struct F(pub(super) f64);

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
pub(super) const PHI0: &str = "\u{303}φ0";

pub(super) fn csv_text(s: &str) -> String {
    s.replace("\u{303}φ", "φ\u{303}")
}
/// Keeps file names portable: letters, digits, `-` and `_`; anything else
/// becomes `-`.
pub(super) fn sanitize(s: &str) -> String {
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
pub(super) fn split_csv_line(line: &str) -> Result<Vec<String>, String> {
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

pub(super) struct Row {
    pub(super) line: usize,
    pub(super) fields: Vec<String>,
}

pub(super) struct Table {
    pub(super) path: PathBuf,
    pub(super) header: Vec<String>,
    pub(super) rows: Vec<Row>,
}

impl Table {
    pub(super) fn parse(path: &Path, text: &str) -> Result<Table, FigureError> {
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

    pub(super) fn num(&self, row: &Row, col: usize) -> Result<f64, FigureError> {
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
pub(super) struct Group {
    pub(super) dispersity: String,
    pub(super) mu_p: F,
    pub(super) material: String,
}

impl Group {
    /// File-name part, e.g. `bi_mu0p2_soft`.
    pub(super) fn stem(&self) -> String {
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
    pub(super) fn label(&self) -> String {
        format!(
            "{}, μp = {}, {}",
            self.dispersity, self.mu_p.0, self.material
        )
    }
}

/// A quantity of `meshes.csv` that the figures draw, read from the columns
/// `{name}_mean` and `{name}_std` under the name the reduce stage gives it
/// (one of [`crate::reduce::QUANTITIES`]): figures ask for quantities by
/// name, never by their place in reduce's list.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Quantity {
    /// ⟨vx⟩.
    Vx,
    /// |⟨vy⟩|.
    AbsVy,
    /// Granular temperature Tg.
    Tg,
    /// √(2Tg/m).
    Sqrt2Tg,
    /// Packing fraction φ.
    Phi,
    /// φ/φ_max.
    PhiOverPhimax,
    /// σxx.
    Sxx,
    /// σyy.
    Syy,
    /// σxy.
    Sxy,
    /// I_T = √(Tg/(P d²)).
    It,
    /// I_s = |Dxy|√(m/P).
    Is,
    /// μ* = −σxy sgn(Dxy)/P.
    MuStar,
    /// √(m d² Dxy²/Tg).
    DxyOverSqrtTg,
    /// −σxy sgn(Dxy)/(m Dxy²).
    ShearRatio,
}

impl Quantity {
    /// Quantities the figures draw, in declaration order: their columns are
    /// required.
    pub(super) const ALL: [Quantity; 14] = [
        Quantity::Vx,
        Quantity::AbsVy,
        Quantity::Tg,
        Quantity::Sqrt2Tg,
        Quantity::Phi,
        Quantity::PhiOverPhimax,
        Quantity::Sxx,
        Quantity::Syy,
        Quantity::Sxy,
        Quantity::It,
        Quantity::Is,
        Quantity::MuStar,
        Quantity::DxyOverSqrtTg,
        Quantity::ShearRatio,
    ];

    /// The name the reduce stage writes the quantity under.
    pub(super) fn name(self) -> &'static str {
        match self {
            Quantity::Vx => "vx",
            Quantity::AbsVy => "abs_vy",
            Quantity::Tg => "tg",
            Quantity::Sqrt2Tg => "sqrt_2tg",
            Quantity::Phi => "phi",
            Quantity::PhiOverPhimax => "phi_over_phimax",
            Quantity::Sxx => "sxx",
            Quantity::Syy => "syy",
            Quantity::Sxy => "sxy",
            Quantity::It => "i_t",
            Quantity::Is => "i_s",
            Quantity::MuStar => "mu_star",
            Quantity::DxyOverSqrtTg => "dxy_over_sqrt_tg",
            Quantity::ShearRatio => "shear_ratio",
        }
    }
}

// `Mesh` keeps its values in `Quantity::ALL` order, indexed by the variant.
const _: () = {
    let mut i = 0;
    while i < Quantity::ALL.len() {
        assert!(Quantity::ALL[i] as usize == i);
        i += 1;
    }
};

/// One row of `meshes.csv`.
#[derive(Clone, Debug)]
pub(super) struct Mesh {
    pub(super) group: Group,
    pub(super) phi0: f64,
    pub(super) layer: String,
    pub(super) y: f64,
    pub(super) in_fit: bool,
    mean: [f64; Quantity::ALL.len()],
    std: [f64; Quantity::ALL.len()],
}

impl Mesh {
    /// Mean over seeds of `q`.
    pub(super) fn mean(&self, q: Quantity) -> f64 {
        self.mean[q as usize]
    }

    /// Standard deviation over seeds of `q`.
    pub(super) fn std(&self, q: Quantity) -> f64 {
        self.std[q as usize]
    }
}

fn parse_meshes(path: &Path, text: &str) -> Result<Vec<Mesh>, FigureError> {
    let t = Table::parse(path, text)?;
    let gc = t.group_cols()?;
    let c_phi0 = t.col("phi0")?;
    let c_layer = t.col("layer")?;
    let c_y = t.col("y")?;
    let c_fit = t.col("in_fit")?;
    let mut qc = Vec::with_capacity(Quantity::ALL.len());
    for q in Quantity::ALL {
        qc.push((
            t.col(&format!("{}_mean", q.name()))?,
            t.col(&format!("{}_std", q.name()))?,
        ));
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
        let mut mean = [f64::NAN; Quantity::ALL.len()];
        let mut std = [f64::NAN; Quantity::ALL.len()];
        for (q, &(m, s)) in qc.iter().enumerate() {
            mean[q] = t.num(row, m)?;
            std[q] = t.num(row, s)?;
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
pub(super) type Curves = BTreeMap<(Group, String, String), Vec<(f64, f64)>>;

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
pub(super) struct Param {
    pub(super) name: String,
    #[serde(deserialize_with = "de_num", default = "nan")]
    pub(super) value: f64,
    #[serde(deserialize_with = "de_num", default = "nan")]
    pub(super) error: f64,
}

/// One fit of `fits.json` (fields not used here are ignored).
#[derive(Clone, Debug, Deserialize)]
pub(super) struct Fit {
    pub(super) dispersity: String,
    #[serde(deserialize_with = "de_num")]
    pub(super) mu_p: f64,
    pub(super) material: String,
    pub(super) layers: String,
    pub(super) fit: String,
    #[serde(default)]
    pub(super) params: Vec<Param>,
    #[serde(default = "ok_status")]
    pub(super) status: String,
}

impl Fit {
    pub(super) fn ok(&self) -> bool {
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
    pub(super) fn param(&self, name: &str, prefix: &str) -> Option<&Param> {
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

pub(super) fn find_fit<'a>(fits: &'a [Fit], g: &Group, layers: &str, fit: &str) -> Option<&'a Fit> {
    fits.iter()
        .find(|f| f.layers == layers && f.fit == fit && &f.group() == g)
}

/// `tg_center.csv`: (group, tc, φ̃0, seed) → (t, Tg) sorted by t.
pub(super) type TgSeries = BTreeMap<(Group, F, F, F), Vec<(f64, f64)>>;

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
pub(super) struct Bursts {
    pub(super) counts: BTreeMap<RunKey, u64>,
    pub(super) peaks: BurstPeaks,
}

/// One run: (group, tc, φ̃0, seed).
pub(super) type RunKey = (Group, F, F, F);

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

pub(super) type BurstPeaks = BTreeMap<RunKey, Vec<(f64, f64)>>;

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
pub(super) type Bin = (f64, f64, f64, f64);
/// `ejecta.csv`: (group, φ̃0) → bins sorted by angle.
pub(super) type Ejecta = BTreeMap<(Group, F), Vec<Bin>>;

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
pub(super) struct Grain {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) r: f64,
    pub(super) species: f64,
    pub(super) wall: bool,
}

/// One contact of the stored frame: centres and |F|.
#[derive(Clone, Debug)]
pub(super) struct Contact {
    pub(super) x0: f64,
    pub(super) y0: f64,
    pub(super) x1: f64,
    pub(super) y1: f64,
    pub(super) force: f64,
}

pub(super) struct Snapshot {
    pub(super) grains: Vec<Grain>,
    pub(super) contacts: Vec<Contact>,
    pub(super) title: String,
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
pub(super) struct Inputs {
    pub(super) dir: PathBuf,
    pub(super) meshes: Option<Vec<Mesh>>,
    pub(super) fits: Option<Vec<Fit>>,
    pub(super) curves: Option<Curves>,
    pub(super) tg: Option<TgSeries>,
    /// Burst counts (and peaks, when `burst_peaks.csv` is there too).
    pub(super) bursts: Option<Bursts>,
    pub(super) ejecta: Option<Ejecta>,
    pub(super) snapshot: Option<Snapshot>,
    /// Names of the snapshot files that are missing (for the skip reason).
    pub(super) snapshot_missing: Vec<String>,
}

impl Inputs {
    pub(super) fn load(dir: &Path) -> Result<Inputs, FigureError> {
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

    pub(super) fn missing(&self, names: &[&str]) -> String {
        let list: Vec<String> = names
            .iter()
            .map(|n| self.dir.join(n).display().to_string())
            .collect();
        format!("needs {} (missing)", list.join(", "))
    }

    /// meshes grouped by group, in sorted order.
    pub(super) fn groups(&self) -> BTreeMap<Group, Vec<&Mesh>> {
        let mut m: BTreeMap<Group, Vec<&Mesh>> = BTreeMap::new();
        for mesh in self.meshes.iter().flatten() {
            m.entry(mesh.group.clone()).or_default().push(mesh);
        }
        m
    }
}
