//! Scans of a job's products for non-finite numbers: every floating-point
//! dataset of an HDF5 file and every number of an MCAP telemetry file.
//! Shared by the tests and `benches/hard_cases.rs`.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// What a scan found.
#[derive(Debug, Default)]
pub struct Scan {
    /// Numbers looked at.
    pub values: u64,
    /// NaN in the slot of a grain that has left (`id = −1`): the H5MD fill
    /// value, documented, not a number of the simulation.
    pub empty_slots: u64,
    /// Any other NaN or ±inf, and JSON `null` where telemetry has a number.
    pub bad: u64,
    /// Where the bad values are (dataset or topic, first few).
    pub places: Vec<String>,
}

impl Scan {
    fn flag(&mut self, place: String, n: u64) {
        self.bad += n;
        if self.places.len() < 8 && !self.places.contains(&place) {
            self.places.push(place);
        }
    }

    /// Add another scan's counts.
    pub fn add(&mut self, o: Scan) {
        self.values += o.values;
        self.empty_slots += o.empty_slots;
        self.bad += o.bad;
        for p in o.places {
            if self.places.len() < 8 && !self.places.contains(&p) {
                self.places.push(p);
            }
        }
    }
}

fn datasets(g: &hdf5::Group, prefix: &str, out: &mut Vec<String>) -> hdf5::Result<()> {
    for name in g.member_names()? {
        let path = format!("{prefix}/{name}");
        if let Ok(sub) = g.group(&name) {
            datasets(&sub, &path, out)?;
        } else {
            out.push(path);
        }
    }
    Ok(())
}

/// Scan every float dataset of an HDF5 file. NaN is allowed only in the
/// per-grain data (`particles/<group>/<element>/value`) of slots whose id at
/// that frame is −1.
pub fn scan_h5(path: &Path) -> Result<Scan, String> {
    let err = |e: hdf5::Error| format!("{}: {e}", path.display());
    let file = hdf5::File::open(path).map_err(err)?;
    let mut names = Vec::new();
    datasets(&file, "", &mut names).map_err(err)?;
    let mut s = Scan::default();
    for name in names {
        let ds = file.dataset(&name).map_err(err)?;
        let dt = ds.dtype().map_err(err)?;
        if !(dt.is::<f64>() || dt.is::<f32>()) {
            continue;
        }
        let v: Vec<f64> = ds.read_raw().map_err(err)?;
        s.values += v.len() as u64;
        // particles/<group>/<element>/value: the slot ids of the same frames.
        let parts: Vec<&str> = name.trim_start_matches('/').split('/').collect();
        let ids: Option<Vec<i64>> = match parts.as_slice() {
            ["particles", g, elem, "value"] if *elem != "id" => file
                .dataset(&format!("particles/{g}/id/value"))
                .and_then(|d| d.read_raw())
                .ok(),
            _ => None,
        };
        let per = ids
            .as_ref()
            .filter(|ids| !ids.is_empty())
            .map(|ids| v.len() / ids.len());
        let mut bad = 0;
        for (k, x) in v.iter().enumerate() {
            if x.is_finite() {
                continue;
            }
            match (&ids, per) {
                (Some(ids), Some(per))
                    if x.is_nan() && per > 0 && ids.get(k / per) == Some(&-1) =>
                {
                    s.empty_slots += 1
                }
                _ => bad += 1,
            }
        }
        if bad > 0 {
            s.flag(format!("{}:{name}", path.display()), bad);
        }
    }
    Ok(s)
}

fn json_numbers(v: &serde_json::Value, topic: &str, s: &mut Scan) {
    match v {
        serde_json::Value::Null => s.flag(format!("telemetry {topic}: null"), 1),
        serde_json::Value::Number(n) => {
            s.values += 1;
            if !n.as_f64().is_some_and(f64::is_finite) {
                s.flag(format!("telemetry {topic}"), 1);
            }
        }
        serde_json::Value::Array(a) => a.iter().for_each(|x| json_numbers(x, topic, s)),
        serde_json::Value::Object(o) => o.values().for_each(|x| json_numbers(x, topic, s)),
        _ => {}
    }
}

/// Scan every message of a telemetry file (JSON has no NaN or inf; a
/// non-finite value would be written as `null`).
pub fn scan_mcap(path: &Path) -> Result<Scan, String> {
    let recs = granjet::store::telemetry::read_all(path).map_err(|e| e.to_string())?;
    let mut s = Scan::default();
    for r in &recs {
        json_numbers(&r.json, &r.topic, &mut s);
    }
    Ok(s)
}

/// The product files of a job directory: the joined `frames.h5` and
/// `telemetry.mcap` of a finished job (or of one that failed its health
/// check), else the segments written before it stopped (of which the scans
/// read the telemetry's).
pub fn product_files(dir: &Path) -> Vec<PathBuf> {
    let joined = [dir.join("frames.h5"), dir.join("telemetry.mcap")];
    if joined.iter().all(|p| p.exists()) {
        return joined.to_vec();
    }
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("segments"))
        .map(|rd| rd.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    v.sort();
    v
}

/// Scan every product of a job directory.
pub fn scan_job_dir(dir: &Path) -> Result<Scan, String> {
    let mut s = Scan::default();
    for p in product_files(dir) {
        match p.extension().and_then(|e| e.to_str()) {
            Some("h5") => s.add(scan_h5(&p)?),
            Some("mcap") => s.add(scan_mcap(&p)?),
            _ => {}
        }
    }
    Ok(s)
}
