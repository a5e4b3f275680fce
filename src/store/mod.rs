//! Files, knowing no physics: the frames (`frames`: H5MD 1.1 over HDF5, and the
//! segment files a running job writes), the telemetry (MCAP), the checkpoints,
//! crash-consistent writes (`atomic`), the completion marker `DONE` (`done`) and
//! the sorting of storage faults (`fault`), the observables archive of
//! finished jobs (`archive`), and the test suite's kill points (`kill_point`).
//! Nothing here imports the rest of the crate.

pub mod archive;
pub mod atomic;
pub mod checkpoint;
pub mod done;
pub mod fault;
pub mod frames;
pub mod kill_point;
pub mod telemetry;
