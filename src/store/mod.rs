pub mod checkpoint;
pub mod h5md;
pub mod telemetry;
