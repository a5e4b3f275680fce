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
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::io::BufRead;
use std::path::Path;

/// Largest grain-list file read (bytes): about three million grains.
pub const MAX_GRAIN_FILE: u64 = 512 << 20;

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
}

impl GrainList {
    /// Read and check a grain-list file.
    pub fn load(path: &Path) -> Result<Self> {
        let meta = std::fs::metadata(path).map_err(Error::io(path))?;
        if meta.len() > MAX_GRAIN_FILE {
            return Err(Error::input(
                path,
                None,
                format!(
                    "file is {} bytes, more than the {MAX_GRAIN_FILE} bytes a grain list may have; split the scene or check it is the right file",
                    meta.len()
                ),
            ));
        }
        let f = std::fs::File::open(path).map_err(Error::io(path))?;
        Self::read(path, std::io::BufReader::new(f))
    }

    /// Parse from a reader; `path` names the source in errors.
    pub fn read(path: &Path, mut r: impl BufRead) -> Result<Self> {
        let mut list = GrainList::default();
        let mut buf = Vec::new();
        let mut line_no = 0usize;
        let mut seen_record = false;
        loop {
            buf.clear();
            let n = r.read_until(b'\n', &mut buf).map_err(Error::io(path))?;
            if n == 0 {
                break;
            }
            line_no += 1;
            let at = |col: Option<usize>| {
                Some(match col {
                    Some(c) => format!("{line_no}:{c}"),
                    None => line_no.to_string(),
                })
            };
            let text = std::str::from_utf8(&buf).map_err(|e| {
                Error::input(
                    path,
                    at(Some(e.valid_up_to() + 1)),
                    "not valid UTF-8 text; save the file as UTF-8",
                )
            })?;
            let text = text.trim();
            if text.is_empty() {
                continue;
            }
            if !text.ends_with('}') && n == buf.len() && !buf.ends_with(b"\n") {
                return Err(Error::input(
                    path,
                    at(None),
                    "the file ends in the middle of a line: it was cut short",
                ));
            }
            let rec: Line = serde_json::from_str(text).map_err(|e| {
                let mut msg = e.to_string();
                // serde_json appends " at line L column C" for its own (single-line) input.
                if let Some(k) = msg.rfind(" at line ") {
                    msg.truncate(k);
                }
                let hint = if e.is_eof() {
                    " (the line is incomplete: was the file cut short?)"
                } else {
                    ""
                };
                Error::input(path, at(Some(e.column())), format!("{msg}{hint}"))
            })?;
            match rec {
                Line::Header(h) => {
                    if seen_record {
                        return Err(Error::input(
                            path,
                            at(None),
                            "`header` must be the first record of the file",
                        ));
                    }
                    if h.version != 1 {
                        return Err(Error::input(path, at(None), format!("header.version = {} is not supported; this granjet reads version 1", h.version)));
                    }
                    list.header = h;
                }
                Line::Grain(g) => list.grains.push((line_no, g)),
                Line::Tether(t) => list.tethers.push((line_no, t)),
                Line::Bond(b) => list.bonds.push((line_no, b)),
            }
            seen_record = true;
        }
        list.check(path)?;
        Ok(list)
    }

    /// Checks across records: ids, sizes, finiteness, references.
    fn check(&self, path: &Path) -> Result<()> {
        let err = |line: usize, msg: String| Error::input(path, Some(line.to_string()), msg);
        if self.grains.is_empty() {
            return Err(Error::input(
                path,
                None,
                "no `grain` record: a grain list needs at least one grain",
            ));
        }
        let mut seen: HashMap<u64, usize> = HashMap::new();
        for (line, g) in &self.grains {
            if let Some(first) = seen.insert(g.id, *line) {
                return Err(err(
                    *line,
                    format!(
                        "grain id {} is used again (first on line {first}); ids must be unique",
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
                        *line,
                        format!("grain {}: `{name}` = {v} is not finite", g.id),
                    ));
                }
            }
            if !(g.diameter.is_finite() && g.diameter > 0.0) {
                return Err(err(
                    *line,
                    format!(
                        "grain {}: `diameter` = {} must be a finite number > 0",
                        g.id, g.diameter
                    ),
                ));
            }
            if !(g.mass.is_finite() && g.mass > 0.0) {
                return Err(err(
                    *line,
                    format!(
                        "grain {}: `mass` = {} must be a finite number > 0",
                        g.id, g.mass
                    ),
                ));
            }
            if let Some(f) = g.body_force {
                if !(f[0].is_finite() && f[1].is_finite()) {
                    return Err(err(
                        *line,
                        format!("grain {}: `body_force` is not finite", g.id),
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
                    format!("{what} refers to grain {id}, which is not in the file"),
                ))
            }
        };
        for (line, t) in &self.tethers {
            known(*line, t.grain, "tether")?;
            if !(t.k.is_finite() && t.k >= 0.0 && t.eta.is_finite() && t.eta >= 0.0) {
                return Err(err(
                    *line,
                    "tether: `k` and `eta` must be finite and >= 0".into(),
                ));
            }
            if let Some(a) = t.anchor {
                if !(a[0].is_finite() && a[1].is_finite()) {
                    return Err(err(*line, "tether: `anchor` is not finite".into()));
                }
            }
        }
        for (line, b) in &self.bonds {
            known(*line, b.a, "bond")?;
            known(*line, b.b, "bond")?;
            if b.a == b.b {
                return Err(err(*line, format!("bond joins grain {} to itself", b.a)));
            }
            if !(b.k.is_finite() && b.k >= 0.0 && b.eta.is_finite() && b.eta >= 0.0) {
                return Err(err(
                    *line,
                    "bond: `k` and `eta` must be finite and >= 0".into(),
                ));
            }
            if let Some(r) = b.rest {
                if !(r.is_finite() && r > 0.0) {
                    return Err(err(
                        *line,
                        format!("bond: `rest` = {r} must be finite and > 0"),
                    ));
                }
            }
        }
        if let Some(p) = self.header.plane {
            let n = V2::new(p.normal[0], p.normal[1]);
            if !(n.is_finite() && n.norm() > 0.0 && p.point.iter().all(|v| v.is_finite())) {
                return Err(Error::input(
                    path,
                    Some("1".into()),
                    "header.plane: `normal` must be a finite non-zero vector and `point` finite",
                ));
            }
        }
        Ok(())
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
            .contains("g.jsonl:4: grain 2: `mass` = -1"));
        let missing = TWO.replace("\"b\": 2", "\"b\": 9");
        assert!(read(&missing)
            .unwrap_err()
            .to_string()
            .contains("g.jsonl:5: bond refers to grain 9"));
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
}
