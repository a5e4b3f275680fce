pub mod checkpoint;
pub mod h5md;
