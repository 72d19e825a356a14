//! Wedges, as Houdini's PDG/TOPs wedging: one scene expanded into variants (`expand`), each its
//! own scene file, output folder and `weft bake` command in a manifest (`Manifest`); the tasks
//! run here (`run`) or as a Slurm job array (`slurm`), their state read back from what the bakes
//! leave (`status`: each bake's `bake.json`, each task's exit record), and the variants compared
//! in one table and a contact sheet (`report`).
//!
//! The manifest is the interface to any farm: every task's `command` runs as it is, in the
//! manifest's folder, and a bake is complete when its `bake.json` says so.

pub mod expand;
pub mod report;
pub mod run;
pub mod slurm;
pub mod status;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

pub use expand::{expand, Combine, Vary};

/// The manifest's file name in a wedge's folder.
pub const MANIFEST: &str = "manifest.json";
/// The manifest format's version.
pub const VERSION: u32 = 1;

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Manifest {
    pub weft_wedge: u32,
    /// The scene the variants come from (absolute).
    pub scene: PathBuf,
    /// How the lists combine: `product` or `zip`.
    pub combine: Combine,
    /// The keys varied and their values, in the order given.
    pub vary: Vec<Vary>,
    pub tasks: Vec<Task>,
    /// The wedge's folder (absolute when read back; not stored).
    #[serde(skip)]
    pub root: PathBuf,
}

/// One variant. Paths are relative to the manifest's folder, where `command` runs.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Task {
    /// The variant's number (the Slurm array index), from 0.
    pub index: usize,
    /// Its folder name under `tasks/`.
    pub id: String,
    /// Each varied key and its value here, in the order of `vary`.
    pub values: Vec<(String, toml::Value)>,
    /// The exact command that bakes it (`weft` on the PATH), run in the manifest's folder.
    pub command: Vec<String>,
    /// What it reads: its scene file and the files that scene names.
    pub inputs: Vec<PathBuf>,
    /// Its output folder (the caches and `bake.json`).
    pub output: PathBuf,
    /// Its log and exit record (written by `weft wedge run` and `weft wedge task`).
    pub log: PathBuf,
    pub exit: PathBuf,
    /// The cost: particles × frames × substeps, and that at implicit Euler's rate on the 2-core
    /// development machine (`WORK_SECONDS`): for ordering and planning, not a promise.
    pub work: f64,
    pub estimate_s: f64,
}

/// Seconds per particle-substep of implicit Euler (the tablecloth at N = 40, 16 substeps,
/// 11.1 s for 1 681 particles × 100 frames, 2026-12-17, README benchmark).
pub const WORK_SECONDS: f64 = 4.1e-6;

impl Task {
    /// The task's values as `key=value`, comma-separated (a label).
    pub fn label(&self) -> String {
        label(&self.values)
    }
}

/// Values as `key=value`, comma-separated.
fn label(values: &[(String, toml::Value)]) -> String {
    values
        .iter()
        .map(|(k, v)| format!("{k}={}", expand::show(v)))
        .collect::<Vec<_>>()
        .join(", ")
}

impl Manifest {
    /// Reads a manifest (its path, or the wedge folder holding `manifest.json`).
    pub fn read(path: &Path) -> Result<Manifest> {
        let file = if path.is_dir() {
            path.join(MANIFEST)
        } else {
            path.to_path_buf()
        };
        let text = std::fs::read_to_string(&file)
            .with_context(|| format!("cannot read wedge manifest {}", file.display()))?;
        let mut m: Manifest = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a weft wedge manifest", file.display()))?;
        if m.weft_wedge != VERSION {
            anyhow::bail!(
                "{}: wedge manifest version {} (this weft reads {VERSION})",
                file.display(),
                m.weft_wedge
            );
        }
        let dir = file.parent().unwrap_or(Path::new("."));
        m.root = std::path::absolute(dir)
            .with_context(|| format!("cannot resolve {}", dir.display()))?;
        Ok(m)
    }

    /// Writes `root/manifest.json` atomically.
    pub fn write(&self) -> Result<PathBuf> {
        let path = self.root.join(MANIFEST);
        let text = serde_json::to_string_pretty(self)?;
        weft_exporters::write_atomically(&path, |w| {
            use std::io::Write;
            w.write_all(text.as_bytes())?;
            w.write_all(b"\n")
        })?;
        Ok(path)
    }

    /// A path of the manifest (relative to its folder) made absolute.
    pub fn at(&self, p: &Path) -> PathBuf {
        self.root.join(p)
    }

    /// The task with number `index`.
    pub fn task(&self, index: usize) -> Result<&Task> {
        self.tasks.get(index).with_context(|| {
            format!(
                "the wedge has tasks 0–{}, not {index}",
                self.tasks.len().saturating_sub(1)
            )
        })
    }
}
