//! The fuzz targets' shared entry point (see `inputs.rs`).
pub mod inputs;
