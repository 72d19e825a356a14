//! weft's baker, read top to bottom: a scene file (`scene`, or a built-in `demo`) is loaded into
//! a `LoadedScene` (meshes read, presets resolved, models built), `bake` steps its `World` frame
//! by frame and hands every frame to the cache writers of `weft_exporters`, `checkpoint` lets an
//! interrupted bake go on, `caches` reads and converts caches for `weft inspect` and `convert`,
//! and `protocol` speaks to a host (`--progress json`). It links none of the lab (`weft-lab`).

pub mod bake;
pub mod caches;
pub mod checkpoint;
pub mod demo;
pub mod protocol;
pub mod scene;
