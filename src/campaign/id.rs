//! Job ids: a stable content hash of a job's fully resolved parameters and
//! [`crate::PHYSICS_VERSION`], so equal jobs share an id across campaigns and
//! a change of numerics never reuses an old product.

use crate::scene::job::JobSpec;
use sha2::{Digest, Sha256};

/// Hex digits of an id (64 bits).
pub const ID_LEN: usize = 16;

/// The id of `spec`. Its `name` is not part of the content.
pub fn job_id(spec: &JobSpec) -> String {
    let mut s = spec.clone();
    s.name = None;
    let text = serde_json::to_string(&s).expect("a job serialises");
    let mut h = Sha256::new();
    h.update(b"granjet job\0");
    h.update(crate::PHYSICS_VERSION.to_le_bytes());
    h.update(text.as_bytes());
    let d = h.finalize();
    d.iter()
        .take(ID_LEN / 2)
        .map(|b| format!("{b:02x}"))
        .collect()
}
