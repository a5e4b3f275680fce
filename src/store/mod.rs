pub mod h5md;
pub mod checkpoint;
