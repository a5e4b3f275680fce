pub mod atomic;
pub mod checkpoint;
pub mod done;
pub mod fault;
pub mod h5md;
pub mod segment;
pub mod telemetry;
