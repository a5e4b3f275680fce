//! Exports of a job's scene to other engines, for side-by-side comparisons.

pub mod lammps;
