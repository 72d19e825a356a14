//! weft: a cloth simulator and vertex-cache baker. This facade ties the crates together:
//! scene files (`scene`), built-in demos (`demo`), baking (`bake`), the bake protocol for hosts
//! (`protocol`) and the benchmark (`bench`).
//! The solver lives in `weft-core`, the readers in `weft-importers`, the caches in `weft-exporters`.

pub mod bake;
pub mod bench;
pub mod caches;
pub mod chart;
pub mod checkpoint;
pub mod demo;
pub mod protocol;
pub mod references;
pub mod scene;
pub mod stability;
pub mod textile;

pub use weft_core as core;
pub use weft_exporters as exporters;
pub use weft_importers as importers;
pub use weft_presets as presets;
