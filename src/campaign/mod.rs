//! Campaign files: one TOML file that expands into many jobs across seeds,
//! φ̃0, μp, dispersity and materials, each job named by a content hash.

pub mod file;
pub mod id;

pub use file::{Campaign, CampaignFile};
