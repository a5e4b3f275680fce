//! Grain-list files: a scene given grain by grain, in JSON Lines.
//!
//! Each non-blank line is one JSON object with one key saying what it is:
//! an optional `header` (first), then `grain`, `tether` and `bond` records
//! in any order. The schema of a line is `schemas/grainlist-line.schema.json`.
//! Errors name the file and the line.

use crate::dem::grains::Kind;
use crate::error::{Error, Result};
use crate::math::{Real, V2};
use crate::scene::job::ExitBoxSpec;
use crate::scene::MAX_GRAINS;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::io::{BufRead, Read};
use std::path::Path;

/// Most records (grains, tethers and bonds together) of a grain list.
pub const MAX_RECORDS: usize = 2 * MAX_GRAINS;

/// Longest line (bytes): a record with every field at full precision takes
/// about 300.
pub const MAX_LINE: usize = 4096;

/// Largest grain-list file read (bytes), refused before reading: 128 bytes
/// for each of [`MAX_RECORDS`] records, 512 MiB.
pub const MAX_GRAIN_FILE: u64 = 128 * MAX_RECORDS as u64;

/// The domain: every grain's centre lies within `|x|, |y| <=` this (d), and
/// within the exit box if the header gives one.
pub const MAX_COORD: Real = 1e6;

/// Smallest and largest diameter (d) accepted: a million-fold range of sizes
/// around the unit grain.
pub const DIAMETER_RANGE: [Real; 2] = [1e-3, 1e3];

/// How many of the worst initial overlaps an error lists.
pub const WORST_SHOWN: usize = 5;

const GRAIN_FILE_LIMIT: &str = "a grain list (128 bytes for each of at most 4194304 records: 2097152 grains and their tethers and bonds)";

/// One line of a grain-list file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum Line {
    /// Scene-wide options; optional, and only as the first record.
    Header(Header),
    /// A grain.
    Grain(GrainLine),
    /// A tether of a grain to a fixed anchor.
    Tether(TetherLine),
    /// A central bond between two grains.
    Bond(BondLine),
}

/// Scene-wide options of a grain list.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Header {
    /// Format version; 1.
    pub version: u32,
    /// Test-only: a flat immovable plane.
    #[serde(default)]
    pub plane: Option<PlaneLine>,
    /// Exit box; none by default.
    #[serde(default)]
    pub exit_box: Option<ExitBoxSpec>,
    /// Test-only: `false` switches every tether off.
    #[serde(default = "yes")]
    pub tethers: bool,
    /// Test-only: `false` switches every bond off.
    #[serde(default = "yes")]
    pub bonds: bool,
}

fn yes() -> bool {
    true
}

impl Default for Header {
    fn default() -> Self {
        Header {
            version: 1,
            plane: None,
            exit_box: None,
            tethers: true,
            bonds: true,
        }
    }
}

/// A flat test plane.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlaneLine {
    /// A point of the plane.
    pub point: [Real; 2],
    /// Normal pointing towards the grains (normalised on reading).
    pub normal: [Real; 2],
}

/// A grain.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GrainLine {
    /// Unique id (written to frames).
    pub id: u64,
    /// Centre x (d).
    pub x: Real,
    /// Centre y (d).
    pub y: Real,
    /// Velocity x (u0).
    #[serde(default)]
    pub vx: Real,
    /// Velocity y (u0).
    #[serde(default)]
    pub vy: Real,
    /// Angular velocity (u0/d) (jet grains only).
    #[serde(default)]
    pub omega: Real,
    /// Diameter (d).
    pub diameter: Real,
    /// Mass (m).
    pub mass: Real,
    /// `jet`, `wall` or `fixed`.
    pub kind: Kind,
    /// Species index written to frames; default 0.
    #[serde(default)]
    pub species: u8,
    /// Constant body force (m u0²/d); default none.
    #[serde(default)]
    pub body_force: Option<[Real; 2]>,
}

/// A tether.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TetherLine {
    /// Id of the grain.
    pub grain: u64,
    /// Spring constant.
    pub k: Real,
    /// Dashpot on the absolute velocity.
    pub eta: Real,
    /// Anchor; default the grain's initial centre.
    #[serde(default)]
    pub anchor: Option<[Real; 2]>,
}

/// A bond.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BondLine {
    /// Id of the first grain.
    pub a: u64,
    /// Id of the second grain.
    pub b: u64,
    /// Spring constant.
    pub k: Real,
    /// Dashpot on the relative velocity along the line of centres.
    pub eta: Real,
    /// Rest length; default the initial distance.
    #[serde(default)]
    pub rest: Option<Real>,
}

/// A grain list read and checked, with the line of each record.
#[derive(Clone, Debug, Default)]
pub struct GrainList {
    /// Options.
    pub header: Header,
    /// Grains, in file order, with their line numbers.
    pub grains: Vec<(usize, GrainLine)>,
    /// Tethers with line numbers.
    pub tethers: Vec<(usize, TetherLine)>,
    /// Bonds with line numbers.
    pub bonds: Vec<(usize, BondLine)>,
    /// Line of the header record (0: none).
    pub header_line: usize,
}

/// One of the worst initial overlaps of a grain list.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Overlap {
    /// Overlap as a fraction of the smaller diameter of the two.
    pub fraction: Real,
    /// Index in [`GrainList::grains`] of the first grain.
    pub a: usize,
    /// Index of the second grain (greater than `a`); `None`: the header's plane.
    pub b: Option<usize>,
}

/// The overlaps of a grain list at the start, between grains that interact
/// (at least one of each pair a jet grain) and of grains with the plane.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overlaps {
    /// The worst ones, worst first (ties: by index).
    pub worst: Vec<Overlap>,
    /// How many exceed the bound asked for.
    pub over_bound: usize,
    /// `false` if the grains are piled up so densely that the search stopped
    /// early; `worst` is then the worst found until then.
    pub complete: bool,
}

/// Why a grain list is too large, for the message.
fn too_large(path: &Path, len: Option<u64>) -> Error {
    let size = len.map_or_else(|| "more than that".to_string(), |n| format!("{n} bytes"));
    Error::input(
        path,
        None,
        format!(
            "the file is too large ({size}): {GRAIN_FILE_LIMIT} may have at most {MAX_GRAIN_FILE} bytes; check it is the right file, or split the scene"
        ),
    )
}

/// Where a JSON mistake is and what it is, as an error at `line`.
fn json_error(
    path: &Path,
    line: usize,
    text: &str,
    lead: usize,
    e: &serde_json::Error,
    last: bool,
) -> Error {
    let at = Some(format!("{line}:{}", e.column() + lead));
    if e.is_eof() || (last && !text.ends_with('}')) {
        let msg = if last {
            "the line looks truncated: the file ends inside this record (it has no closing `}`), so it was probably cut short while being written or copied; write or copy it again"
        } else {
            "the record is incomplete: the line ends before its closing `}`; complete it (one record per line)"
        };
        return Error::input(path, at, msg);
    }
    let mut msg = e.to_string();
    // serde_json appends " at line L column C" for its own (single-line) input.
    if let Some(k) = msg.rfind(" at line ") {
        msg.truncate(k);
    }
    // The key whose value the parser was reading, if any.
    let off = e.column().saturating_sub(1).min(text.len());
    let before = text.get(..off).unwrap_or(text);
    let key = before.rfind(':').and_then(|c| {
        let k = before[..c].trim_end().strip_suffix('"')?;
        Some(&k[k.rfind('"')? + 1..])
    });
    let value = text.get(off..).unwrap_or("").trim_start();
    let non_finite = ["NaN", "nan", "Infinity", "-Infinity", "inf", "-inf", "+inf"]
        .iter()
        .any(|w| value.starts_with(w));
    let field = key.map(|k| format!("field `{k}`: ")).unwrap_or_default();
    let msg = if non_finite {
        format!(
            "{field}`{}` is not a finite number (JSON has no NaN or infinity); give a finite value",
            value.split([',', '}', ' ']).next().unwrap_or(value)
        )
    } else if msg.contains("number out of range") {
        format!("{field}the number is too large for a 64-bit float (it would be infinite); give a finite value")
    } else if e.classify() == serde_json::error::Category::Data && !msg.contains("field `") {
        format!("{field}{msg}")
    } else {
        msg
    };
    Error::input(path, at, msg)
}

impl GrainList {
    /// Read and check a grain-list file. A file larger than
    /// [`MAX_GRAIN_FILE`] is refused before anything is read.
    pub fn load(path: &Path) -> Result<Self> {
        let meta = std::fs::metadata(path).map_err(Error::io(path))?;
        if meta.is_dir() {
            return Err(Error::input(
                path,
                None,
                "this is a directory, not a grain list; give the file's path",
            ));
        }
        if meta.len() > MAX_GRAIN_FILE {
            return Err(too_large(path, Some(meta.len())));
        }
        let f = std::fs::File::open(path).map_err(Error::io(path))?;
        Self::read(path, std::io::BufReader::new(f))
    }

    /// Parse and check the bytes of a grain list; `path` names it in errors.
    pub fn parse(path: &Path, bytes: &[u8]) -> Result<Self> {
        Self::read(path, bytes)
    }

    /// Parse from a reader; `path` names the source in errors. At most
    /// [`MAX_GRAIN_FILE`] bytes and lines of at most [`MAX_LINE`] bytes are
    /// read, so neither an endless stream nor a line without end is held in memory.
    pub fn read(path: &Path, r: impl BufRead) -> Result<Self> {
        let mut r = r.take(MAX_GRAIN_FILE + 1);
        let mut list = GrainList::default();
        let mut buf = Vec::new();
        let mut line_no = 0usize;
        let mut total = 0u64;
        let mut seen_record = false;
        loop {
            buf.clear();
            let n = (&mut r)
                .take(MAX_LINE as u64 + 1)
                .read_until(b'\n', &mut buf)
                .map_err(Error::io(path))?;
            if n == 0 {
                break;
            }
            total += n as u64;
            if total > MAX_GRAIN_FILE {
                return Err(too_large(path, None));
            }
            line_no += 1;
            let err = |msg: String| Error::input(path, Some(line_no.to_string()), msg);
            if buf.len() > MAX_LINE {
                if line_no == 1 && (buf.starts_with(b"\xFF\xFE") || buf.starts_with(b"\xFE\xFF")) {
                    // A UTF-16 file is one long line to a UTF-8 reader: say what it is.
                    super::input::utf8_line(path, 1, &buf[..2])?;
                }
                return Err(err(format!(
                    "the line is longer than {MAX_LINE} bytes, but a record is one short JSON object on one line; is this a grain list?"
                )));
            }
            let last = !buf.ends_with(b"\n");
            let raw = super::input::utf8_line(path, line_no, &buf)?;
            let text = raw.trim();
            if text.is_empty() {
                continue;
            }
            let lead = raw.len() - raw.trim_start().len();
            if list.grains.len() + list.tethers.len() + list.bonds.len() >= MAX_RECORDS {
                return Err(err(format!(
                    "more than {MAX_RECORDS} records: a grain list may hold at most {MAX_GRAINS} grains and {MAX_RECORDS} records in all; split the scene"
                )));
            }
            let rec: Line = serde_json::from_str(text)
                .map_err(|e| json_error(path, line_no, text, lead, &e, last))?;
            match rec {
                Line::Header(h) => {
                    if seen_record {
                        return Err(err(
                            "`header` must be the first record of the file; move it to the top"
                                .into(),
                        ));
                    }
                    if h.version != 1 {
                        return Err(err(format!("field `header.version` = {} is not supported; this granjet reads version 1", h.version)));
                    }
                    list.header = h;
                    list.header_line = line_no;
                }
                Line::Grain(g) => {
                    if list.grains.len() == MAX_GRAINS {
                        return Err(err(format!(
                            "more than {MAX_GRAINS} grains, the most a grain list may hold; split the scene"
                        )));
                    }
                    list.grains.push((line_no, g))
                }
                Line::Tether(t) => list.tethers.push((line_no, t)),
                Line::Bond(b) => list.bonds.push((line_no, b)),
            }
            seen_record = true;
        }
        list.check(path)?;
        Ok(list)
    }

    /// Checks across records: ids, sizes, finiteness, the domain, references.
    fn check(&self, path: &Path) -> Result<()> {
        let err = |line: usize, msg: String| Error::input(path, Some(line.to_string()), msg);
        let fin = |v: &[Real]| v.iter().all(|x| x.is_finite());
        if self.grains.is_empty() {
            return Err(Error::input(
                path,
                None,
                "no `grain` record: a grain list needs at least one grain",
            ));
        }
        let hl = self.header_line.max(1);
        if let Some(b) = self.header.exit_box {
            if !(fin(&[b.x_min, b.x_max, b.y_abs_max]) && b.x_min < b.x_max && b.y_abs_max > 0.0) {
                return Err(err(hl, format!(
                    "field `header.exit_box` = (x_min {}, x_max {}, y_abs_max {}) must be finite with x_min < x_max and y_abs_max > 0",
                    b.x_min, b.x_max, b.y_abs_max
                )));
            }
        }
        if let Some(p) = self.header.plane {
            let n = V2::new(p.normal[0], p.normal[1]);
            if !(n.is_finite() && n.norm() > 0.0 && fin(&p.point)) {
                return Err(err(
                    hl,
                    "field `header.plane`: `normal` must be a finite non-zero vector and `point` finite".into(),
                ));
            }
        }
        let [dmin, dmax] = DIAMETER_RANGE;
        let mut seen: HashMap<u64, usize> = HashMap::with_capacity(self.grains.len());
        for (line, g) in &self.grains {
            let line = *line;
            if let Some(first) = seen.insert(g.id, line) {
                return Err(err(
                    line,
                    format!(
                        "field `id`: grain id {} is used again (first on line {first}); ids must be unique: renumber one of them",
                        g.id
                    ),
                ));
            }
            for (name, v) in [
                ("x", g.x),
                ("y", g.y),
                ("vx", g.vx),
                ("vy", g.vy),
                ("omega", g.omega),
            ] {
                if !v.is_finite() {
                    return Err(err(
                        line,
                        format!(
                            "grain {}: field `{name}` = {v} is not finite; give a finite value",
                            g.id
                        ),
                    ));
                }
            }
            for (name, v) in [("x", g.x), ("y", g.y)] {
                if v.abs() > MAX_COORD {
                    return Err(err(
                        line,
                        format!(
                            "grain {}: field `{name}` = {v} is outside the domain |x|, |y| <= {MAX_COORD:e} d; move the grain (lengths are in grain diameters)",
                            g.id
                        ),
                    ));
                }
            }
            if let Some(b) = self.header.exit_box {
                if !(g.x >= b.x_min && g.x <= b.x_max && g.y.abs() <= b.y_abs_max) {
                    return Err(err(
                        line,
                        format!(
                            "grain {} at ({}, {}) starts outside the exit box (x from {} to {}, |y| <= {}, header on line {hl}), so it would leave at once; move it or widen `header.exit_box`",
                            g.id, g.x, g.y, b.x_min, b.x_max, b.y_abs_max
                        ),
                    ));
                }
            }
            if g.diameter.is_nan() || g.diameter <= 0.0 {
                return Err(err(
                    line,
                    format!(
                        "grain {}: field `diameter` = {} must be > 0; give the grain's diameter (in d)",
                        g.id, g.diameter
                    ),
                ));
            }
            if !(g.diameter >= dmin && g.diameter <= dmax) {
                return Err(err(
                    line,
                    format!(
                        "grain {}: field `diameter` = {} is outside the accepted range {dmin} to {dmax} (in d, the unit grain's diameter); check the units",
                        g.id, g.diameter
                    ),
                ));
            }
            if !(g.mass.is_finite() && g.mass > 0.0) {
                return Err(err(
                    line,
                    format!(
                        "grain {}: field `mass` = {} must be a finite number > 0; give the grain's mass (in m)",
                        g.id, g.mass
                    ),
                ));
            }
            if let Some(f) = g.body_force {
                if !fin(&f) {
                    return Err(err(
                        line,
                        format!(
                            "grain {}: field `body_force` is not finite; give finite components",
                            g.id
                        ),
                    ));
                }
            }
        }
        let known = |line: usize, id: u64, what: &str| -> Result<()> {
            if seen.contains_key(&id) {
                Ok(())
            } else {
                Err(err(
                    line,
                    format!("{what} refers to grain {id}, which is not in the file; add that grain or fix the id"),
                ))
            }
        };
        let springs = |line: usize, what: &str, k: Real, eta: Real| -> Result<()> {
            if fin(&[k, eta]) && k >= 0.0 && eta >= 0.0 {
                Ok(())
            } else {
                Err(err(
                    line,
                    format!("{what}: fields `k` = {k} and `eta` = {eta} must be finite and >= 0"),
                ))
            }
        };
        for (line, t) in &self.tethers {
            known(*line, t.grain, "tether: field `grain`")?;
            springs(*line, "tether", t.k, t.eta)?;
            if let Some(a) = t.anchor {
                if !fin(&a) {
                    return Err(err(
                        *line,
                        "tether: field `anchor` is not finite; give finite coordinates".into(),
                    ));
                }
            }
        }
        for (line, b) in &self.bonds {
            known(*line, b.a, "bond: field `a`")?;
            known(*line, b.b, "bond: field `b`")?;
            if b.a == b.b {
                return Err(err(
                    *line,
                    format!(
                        "bond joins grain {} to itself; `a` and `b` must be two grains",
                        b.a
                    ),
                ));
            }
            springs(*line, "bond", b.k, b.eta)?;
            if let Some(r) = b.rest {
                if !(r.is_finite() && r > 0.0) {
                    return Err(err(
                        *line,
                        format!("bond: field `rest` = {r} must be finite and > 0"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The overlaps at the start of a checked list: the `k` worst, and how
    /// many exceed `bound` (a fraction of the smaller diameter). A cell list
    /// per size class (cells of side `2^l`, holding the grains of diameter
    /// in `(2^(l-1), 2^l]`, jet and other grains apart) finds them in time
    /// linear in the number of grains for any mixture of sizes: each grain
    /// looks at the 3 × 3 cells around it in the grid of its own and every
    /// larger class. Grains piled up far beyond any real packing stop the
    /// search early (see [`Overlaps::complete`]).
    pub fn overlaps(&self, bound: Real, k: usize) -> Overlaps {
        struct Class {
            jet: bool,
            side: Real,
            /// `(cell x, cell y, index)`, sorted.
            cells: Vec<(i64, i64, usize)>,
        }
        let g = &self.grains;
        let cell = |v: Real, side: Real| (v / side).floor() as i64;
        let mut by_class: std::collections::BTreeMap<(i32, bool), Vec<usize>> = Default::default();
        for (i, (_, gr)) in g.iter().enumerate() {
            let level = gr.diameter.log2().ceil().clamp(-64.0, 64.0) as i32;
            by_class
                .entry((level, gr.kind == Kind::Jet))
                .or_default()
                .push(i);
        }
        let classes: Vec<Class> = by_class
            .into_iter()
            .map(|((level, jet), members)| {
                let side = (2.0 as Real).powi(level);
                let mut cells: Vec<(i64, i64, usize)> = members
                    .into_iter()
                    .map(|i| (cell(g[i].1.x, side), cell(g[i].1.y, side), i))
                    .collect();
                cells.sort_unstable();
                Class { jet, side, cells }
            })
            .collect();
        let n = g.len();
        let (max_candidates, max_touching) = (4096 * n + 1_000_000, 64 * n + 1024);
        let (mut candidates, mut touching) = (0usize, 0usize);
        let mut out = Overlaps {
            complete: true,
            ..Default::default()
        };
        let note = |o: Overlap, out: &mut Overlaps| {
            if o.fraction > bound {
                out.over_bound += 1;
            }
            let key = |o: &Overlap| (o.a, o.b.map_or(usize::MAX, |b| b));
            let pos = out.worst.partition_point(|w| {
                w.fraction > o.fraction || (w.fraction == o.fraction && key(w) < key(&o))
            });
            if pos < k {
                out.worst.insert(pos, o);
                out.worst.truncate(k);
            }
        };
        'search: for (ia, ca) in classes.iter().enumerate() {
            for (ib, cb) in classes.iter().enumerate().skip(ia) {
                if !(ca.jet || cb.jet) {
                    continue;
                }
                for &(_, _, a) in &ca.cells {
                    let ga = &g[a].1;
                    let (cx, cy) = (cell(ga.x, cb.side), cell(ga.y, cb.side));
                    for qx in [cx.saturating_sub(1), cx, cx.saturating_add(1)] {
                        let lo = cb
                            .cells
                            .partition_point(|c| (c.0, c.1) < (qx, cy.saturating_sub(1)));
                        let hi = cb
                            .cells
                            .partition_point(|c| (c.0, c.1) <= (qx, cy.saturating_add(1)));
                        for &(_, _, b) in &cb.cells[lo..hi] {
                            if ia == ib && b <= a {
                                continue;
                            }
                            candidates += 1;
                            let gb = &g[b].1;
                            let dist = V2::new(ga.x - gb.x, ga.y - gb.y).norm();
                            let delta = 0.5 * (ga.diameter + gb.diameter) - dist;
                            if delta > 0.0 {
                                touching += 1;
                                let (a, b) = (a.min(b), a.max(b));
                                note(
                                    Overlap {
                                        fraction: delta / ga.diameter.min(gb.diameter),
                                        a,
                                        b: Some(b),
                                    },
                                    &mut out,
                                );
                            }
                        }
                    }
                    if candidates > max_candidates || touching > max_touching {
                        out.complete = false;
                        break 'search;
                    }
                }
            }
        }
        if let Some(p) = self.header.plane {
            let nrm = V2::new(p.normal[0], p.normal[1]);
            let nrm = (1.0 / nrm.norm()) * nrm;
            let pt = V2::new(p.point[0], p.point[1]);
            for (a, (_, gr)) in g.iter().enumerate() {
                let delta = 0.5 * gr.diameter - (V2::new(gr.x, gr.y) - pt).dot(nrm);
                if delta > 0.0 {
                    note(
                        Overlap {
                            fraction: delta / gr.diameter,
                            a,
                            b: None,
                        },
                        &mut out,
                    );
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(s: &str) -> Result<GrainList> {
        GrainList::read(Path::new("g.jsonl"), s.as_bytes())
    }

    const TWO: &str = r#"{"header": {"version": 1, "tethers": false}}
{"grain": {"id": 1, "x": 0, "y": 0, "diameter": 1, "mass": 1, "kind": "jet"}}

{"grain": {"id": 2, "x": 2, "y": 0, "vx": -1, "diameter": 0.8, "mass": 1, "kind": "wall"}}
{"bond": {"a": 1, "b": 2, "k": 10, "eta": 1}}
"#;

    #[test]
    fn reads_records_with_lines() {
        let l = read(TWO).unwrap();
        assert_eq!(l.grains.len(), 2);
        assert_eq!(l.grains[1].0, 4);
        assert!(!l.header.tethers && l.header.bonds);
    }

    #[test]
    fn errors_name_the_line() {
        let dup = TWO.replace("\"id\": 2", "\"id\": 1");
        let e = read(&dup).unwrap_err().to_string();
        assert!(
            e.starts_with("g.jsonl:4:") && e.contains("used again (first on line 2)"),
            "{e}"
        );
        let bad = TWO.replace(
            "\"mass\": 1, \"kind\": \"wall\"",
            "\"mass\": -1, \"kind\": \"wall\"",
        );
        assert!(read(&bad)
            .unwrap_err()
            .to_string()
            .contains("g.jsonl:4: grain 2: field `mass` = -1"));
        let missing = TWO.replace("\"b\": 2", "\"b\": 9");
        assert!(read(&missing)
            .unwrap_err()
            .to_string()
            .contains("g.jsonl:5: bond: field `b` refers to grain 9"));
        let cut = &TWO[..TWO.len() - 20];
        let e = read(cut).unwrap_err().to_string();
        assert!(e.starts_with("g.jsonl:5") && e.contains("cut short"), "{e}");
        let nan = TWO.replace("\"x\": 2", "\"x\": NaN");
        assert!(read(&nan)
            .unwrap_err()
            .to_string()
            .starts_with("g.jsonl:4:"));
        let typo = TWO.replace("\"vx\"", "\"v_x\"");
        assert!(read(&typo)
            .unwrap_err()
            .to_string()
            .contains("unknown field `v_x`"));
    }

    #[test]
    fn refuses_bad_utf8() {
        let mut b = TWO.as_bytes().to_vec();
        b[60] = 0xff;
        let e = GrainList::read(Path::new("g.jsonl"), &b[..])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("g.jsonl:2:") && e.contains("UTF-8"), "{e}");
    }

    /// The overlaps of `list` by looking at every pair.
    fn brute(list: &GrainList, bound: Real) -> (Vec<(u64, u64, Real)>, usize) {
        let g = &list.grains;
        let mut all = Vec::new();
        for a in 0..g.len() {
            for b in a + 1..g.len() {
                let (p, q) = (&g[a].1, &g[b].1);
                if p.kind != Kind::Jet && q.kind != Kind::Jet {
                    continue;
                }
                let d = V2::new(p.x - q.x, p.y - q.y).norm();
                let delta = 0.5 * (p.diameter + q.diameter) - d;
                if delta > 0.0 {
                    all.push((a, b, delta / p.diameter.min(q.diameter)));
                }
            }
        }
        let over = all.iter().filter(|o| o.2 > bound).count();
        all.sort_by(|x, y| y.2.total_cmp(&x.2).then((x.0, x.1).cmp(&(y.0, y.1))));
        let ids = all
            .iter()
            .map(|&(a, b, f)| (g[a].1.id, g[b].1.id, f))
            .collect();
        (ids, over)
    }

    #[test]
    fn overlaps_match_every_pair_for_mixed_sizes_and_kinds() {
        // Sizes over five size classes, three kinds, a crowded square: the
        // cell list finds exactly the pairs a look at every pair finds.
        let mut rng = crate::dem::rng::Rng::new(7);
        let mut uniform = move || (rng.next_u64() >> 11) as Real / (1u64 << 53) as Real;
        let mut rng = crate::dem::rng::Rng::new(8);
        for round in 0..20 {
            let n = 150 + 10 * round;
            let mut text = String::new();
            for id in 0..n {
                let d = [0.1, 0.3, 0.8, 1.0, 2.5][(rng.next_u64() % 5) as usize];
                let kind = ["jet", "jet", "wall", "fixed"][(rng.next_u64() % 4) as usize];
                let x = 12.0 * uniform() - 6.0;
                let y = 12.0 * uniform() - 6.0;
                text += &format!("{{\"grain\": {{\"id\": {id}, \"x\": {x}, \"y\": {y}, \"diameter\": {d}, \"mass\": 1, \"kind\": \"{kind}\"}}}}\n");
            }
            let list = read(&text).unwrap();
            let (all, over) = brute(&list, 0.2);
            let o = list.overlaps(0.2, WORST_SHOWN);
            assert!(o.complete);
            assert_eq!(o.over_bound, over, "round {round}");
            assert!(
                over > WORST_SHOWN,
                "round {round}: too few overlaps to test"
            );
            let got: Vec<(u64, u64, Real)> = o
                .worst
                .iter()
                .map(|w| {
                    (
                        list.grains[w.a].1.id,
                        list.grains[w.b.unwrap()].1.id,
                        w.fraction,
                    )
                })
                .collect();
            assert_eq!(got, all[..WORST_SHOWN].to_vec(), "round {round}");
        }
    }

    #[test]
    fn a_pile_stops_the_overlap_search() {
        // Many jet grains on one spot: every pair overlaps fully; the search
        // stops at its budget instead of looking at all n²/2 pairs.
        let mut text = String::new();
        for id in 0..3000 {
            text += &format!("{{\"grain\": {{\"id\": {id}, \"x\": 1, \"y\": 2, \"diameter\": 1, \"mass\": 1, \"kind\": \"jet\"}}}}\n");
        }
        let o = read(&text).unwrap().overlaps(0.2, WORST_SHOWN);
        assert!(!o.complete);
        assert!(o.over_bound > 64 * 3000 && o.over_bound < 3000 * 2999 / 2);
        assert_eq!(o.worst[0].fraction, 1.0);
    }

    #[test]
    fn the_plane_counts() {
        let t = "{\"header\": {\"version\": 1, \"plane\": {\"point\": [0, 0], \"normal\": [0, 2]}}}\n{\"grain\": {\"id\": 5, \"x\": 0, \"y\": 0.25, \"diameter\": 1, \"mass\": 1, \"kind\": \"jet\"}}\n";
        let o = read(t).unwrap().overlaps(0.2, WORST_SHOWN);
        assert_eq!((o.over_bound, o.worst.len()), (1, 1));
        assert_eq!(o.worst[0].b, None);
        assert!((o.worst[0].fraction - 0.25).abs() < 1e-12);
    }

    #[test]
    fn limits_and_truncation() {
        let long = format!("{}\n", " ".repeat(MAX_LINE + 1));
        let e = read(&long).unwrap_err().to_string();
        assert!(
            e.starts_with("g.jsonl:1: the line is longer than 4096"),
            "{e}"
        );
        let e = read(&TWO[..TWO.len() - 3]).unwrap_err().to_string();
        assert!(
            e.starts_with("g.jsonl:5:") && e.contains("looks truncated"),
            "{e}"
        );
        // A complete last record without its newline is fine.
        assert_eq!(read(TWO.trim_end()).unwrap().bonds.len(), 1);
        let e = read(&TWO.replace("\"x\": 2", "\"x\": -1e7"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("g.jsonl:4: grain 2: field `x` = -10000000 is outside the domain"),
            "{e}"
        );
    }
}
