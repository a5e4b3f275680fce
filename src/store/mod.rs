pub mod h5md;
