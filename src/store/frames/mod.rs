pub mod h5md;
pub mod segment;
