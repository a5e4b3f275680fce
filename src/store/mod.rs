pub mod checkpoint;
pub mod fault;
pub mod h5md;
pub mod segment;
pub mod telemetry;
