pub mod checkpoint;
pub mod fault;
pub mod frames;
pub mod telemetry;
