//! weft: a cloth simulator and vertex-cache baker. This facade is the `weft` command's library:
//! the baker (`weft-bake`: `scene`, `demo`, `bake`, `checkpoint`, `caches`, `protocol`), the lab
//! (`weft-lab`: `bench`, `chart`, `stability`, `textile`) and the references the solvers are
//! held to (`weft_core::references`), and the wedges (`weft-wedge`: variants of a scene run here
//! or on Slurm). The solver lives in `weft-core`, the mesh readers in
//! `weft-importers`, the cache formats in `weft-exporters`.

pub use weft_bake::{bake, caches, checkpoint, demo, protocol, scene, summary};
pub use weft_core::references;
pub use weft_lab::{bench, chart, drape_chart, stability, textile};

pub use weft_core as core;
pub use weft_exporters as exporters;
pub use weft_importers as importers;
pub use weft_presets as presets;
pub use weft_wedge as wedge;
