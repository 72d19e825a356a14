//! weft's baker, read top to bottom: a scene file (`scene`, or a built-in `demo`) is loaded into
//! a `LoadedScene` (meshes read, presets resolved, models built), `bake` steps its `World` frame
//! by frame and hands every frame to the cache writers of `weft_exporters`, `checkpoint` lets an
//! interrupted bake go on, `caches` reads and converts caches for `weft inspect` and `convert`,
//! `protocol` speaks to a host (`--progress json`), and `summary` is the `bake.json` a
//! bake leaves for farms and wedges. It links none of the lab (`weft-lab`).

pub mod bake;
pub mod caches;
pub mod checkpoint;
pub mod demo;
pub mod protocol;
pub mod scene;
pub mod summary;
