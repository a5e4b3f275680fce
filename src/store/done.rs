//! The completion marker `DONE` of a job directory: what it records (the job
//! id, a few facts of the run and the size and SHA-256 of every product), and
//! the check of a directory's products against it.

use crate::store::atomic::write_atomic;
use crate::store::fault::IoFailure;
use sha2::{Digest, Sha256};
use std::io::Read;
use std::path::Path;

/// Size and SHA-256 (hex) of a file.
fn digest(path: &Path) -> std::io::Result<(u64, String)> {
    let mut f = std::fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    let mut n = 0u64;
    loop {
        let k = f.read(&mut buf)?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
        n += k as u64;
    }
    let hex = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
    Ok((n, hex))
}

/// The products a finished job lists in `DONE` with their size and SHA-256.
pub const PRODUCTS: [&str; 2] = ["frames.h5", "telemetry.mcap"];

/// What a job directory's `DONE` says, checked against the products.
#[derive(Clone, Debug, PartialEq)]
pub enum Finished {
    /// No `DONE`.
    No,
    /// Finished, and every product matches its size and SHA-256 in `DONE`
    /// (a `DONE` of an older granjet, without them, is taken as it is).
    Intact,
    /// Finished, but a product is missing or damaged, or `DONE` itself is
    /// unreadable: what is wrong.
    Damaged(String),
    /// `DONE` of another job (its id, if readable).
    OtherJob(Option<String>),
}

impl Finished {
    /// Why a finished job cannot be used as it is (damaged products, or a
    /// `DONE` of another job); `None` when it is not finished or intact.
    pub fn problem(self) -> Option<String> {
        match self {
            Finished::Damaged(p) => Some(p),
            Finished::OtherJob(id) => Some(format!(
                "DONE belongs to job {}",
                id.as_deref().unwrap_or("(unreadable id)")
            )),
            Finished::No | Finished::Intact => None,
        }
    }
}

/// Check the `DONE` of the job directory `dir` (of job `id`) against its
/// products: their sizes always, their SHA-256 too when `hash` is set (what
/// `granjet run` does before it skips a job; `granjet status` only with
/// `--verify`, since hashing reads every product).
pub fn finished(dir: &Path, id: &str, hash: bool) -> Finished {
    let done = dir.join("DONE");
    let text = match std::fs::read_to_string(&done) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Finished::No,
        Err(e) => return Finished::Damaged(format!("{} cannot be read: {e}", done.display())),
    };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
        return Finished::Damaged(format!("{} is not the JSON granjet writes", done.display()));
    };
    match v["job_id"].as_str() {
        Some(j) if j == id => {}
        other => return Finished::OtherJob(other.map(String::from)),
    }
    let Some(products) = v.get("products") else {
        return Finished::Intact;
    };
    for name in PRODUCTS {
        let path = dir.join(name);
        let want = (
            products[name]["bytes"].as_u64(),
            products[name]["sha256"].as_str(),
        );
        let (Some(bytes), Some(sha)) = want else {
            return Finished::Damaged(format!(
                "{} lists no size and SHA-256 of {name}",
                done.display()
            ));
        };
        let got = if hash {
            digest(&path)
        } else {
            std::fs::metadata(&path).map(|m| (m.len(), sha.to_string()))
        };
        match got {
            Err(e) => return Finished::Damaged(format!("{} cannot be read: {e}", path.display())),
            Ok((n, _)) if n != bytes => {
                return Finished::Damaged(format!(
                    "{} has {n} bytes, DONE recorded {bytes}",
                    path.display()
                ))
            }
            Ok((_, h)) if h != sha => {
                return Finished::Damaged(format!(
                    "{} does not match the SHA-256 DONE recorded",
                    path.display()
                ))
            }
            Ok(_) => {}
        }
    }
    Finished::Intact
}

/// The facts of a finished run that `DONE` records beside its products.
#[derive(Clone, Debug, PartialEq)]
pub struct RunFacts {
    /// Steps of the job.
    pub steps: u64,
    /// Frames written.
    pub frames: u64,
    /// Grains deleted at the exits.
    pub exits: usize,
    /// Grains left.
    pub grains_left: usize,
    /// Largest overlap, as a ratio to the smaller diameter.
    pub max_overlap: f64,
}

/// Write `DONE` in `dir` for job `id`, last: `facts` and the size and SHA-256
/// of each of [`PRODUCTS`], which must be in place and synced.
pub fn write_done(dir: &Path, id: &str, facts: &RunFacts) -> Result<(), IoFailure> {
    let mut products = serde_json::Map::new();
    for name in PRODUCTS {
        let p = dir.join(name);
        let (bytes, sha256) = digest(&p).map_err(IoFailure::of("read back", &p))?;
        products.insert(
            name.to_string(),
            serde_json::json!({ "bytes": bytes, "sha256": sha256 }),
        );
    }
    let done = serde_json::json!({
        "job_id": id,
        "steps": facts.steps,
        "frames": facts.frames,
        "exits": facts.exits,
        "grains_left": facts.grains_left,
        "max_overlap": facts.max_overlap,
        "products": products,
    });
    write_atomic(&dir.join("DONE"), format!("{done}\n").as_bytes())
}
