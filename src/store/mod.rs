pub mod checkpoint;
pub mod fault;
pub mod h5md;
pub mod telemetry;
