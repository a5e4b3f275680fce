pub mod atomic;
pub mod checkpoint;
pub mod done;
pub mod fault;
pub mod frames;
pub mod telemetry;
