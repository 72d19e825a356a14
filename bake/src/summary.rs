//! `OUT/bake.json`: what a bake did, in one JSON object written last and atomically. A farm, a
//! wedge (`weft wedge`) or a pipeline script reads a bake as complete when its `status` is
//! `"complete"`; a stale summary is removed when a bake of the same folder starts, so a bake
//! killed part way leaves none.

use std::io::Write;
use std::path::Path;

use anyhow::Result;
use serde::{Deserialize, Serialize};
use weft_core::{metrics, Vec3, World};

use crate::scene::{LoadedScene, ShapeSpec};

pub const FILE: &str = "bake.json";
/// Side of the cells the shadow is rasterised on, m (the tablecloth benchmark's).
const SHADOW_CELL: f64 = 0.002;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    Complete,
    Failed,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    /// The bake protocol's version (`weft --version`).
    pub protocol: u32,
    pub status: Status,
    /// Why a failed bake stopped (its frame, cause and remedy).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    pub frames: usize,
    /// The last frame simulated and written (frames when complete).
    pub last_frame: usize,
    pub simulation_s: f64,
    pub wall_s: f64,
    /// Largest edge strain (l/l₀ − 1) of any cloth over the bake.
    pub peak_strain: f64,
    /// Largest particle speed at the last frame, m/s.
    pub final_max_speed: f64,
    pub cloths: Vec<ClothSummary>,
}

/// One cloth at the last frame simulated.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ClothSummary {
    pub name: String,
    pub particles: usize,
    /// Area of the flat cloth (its rest triangles), m².
    pub flat_area_m2: f64,
    /// Area of the shadow it casts straight down, m² (absent where a position is not finite).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shadow_m2: Option<f64>,
    /// Stadler's (2005) Formula 1 over `support`: the scene's first upright cylinder collider,
    /// as a drapemeter's disc (absent without one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drape_percent: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub support: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lowest_m: Option<f64>,
}

/// Removes a summary left by an earlier bake of `out`.
pub fn clear(out: &Path) {
    let _ = std::fs::remove_file(out.join(FILE));
}

fn triangle_area(x: &[Vec3], t: &[u32; 3]) -> f64 {
    let [a, b, c] = t.map(|i| x[i as usize]);
    0.5 * (b - a).cross(&(c - a)).norm()
}

/// Every cloth's shape measures at the world's current state.
pub fn cloths(loaded: &LoadedScene, world: &World) -> Vec<ClothSummary> {
    // The drapemeter's support: an upright cylinder (no rotation, not animated).
    let support = loaded.scene.colliders.iter().find_map(|c| match c.shape {
        ShapeSpec::Cylinder { radius, .. } if c.rotation == [0.0; 3] && c.keys.is_empty() => {
            Some((c.name.clone(), radius))
        }
        _ => None,
    });
    world
        .cloths
        .iter()
        .zip(&loaded.cloths)
        .map(|(c, spec)| {
            let x = &c.state.positions;
            let flat: f64 = c
                .model
                .triangles
                .iter()
                .map(|t| triangle_area(&c.model.rest_positions, t))
                .sum();
            let shadow = Some(metrics::shadow_area(&c.model.triangles, x, SHADOW_CELL))
                .filter(|s| s.is_finite());
            ClothSummary {
                name: spec.name.clone(),
                particles: c.model.particle_count(),
                flat_area_m2: flat,
                shadow_m2: shadow,
                drape_percent: support
                    .as_ref()
                    .zip(shadow)
                    .map(|((_, r), s)| metrics::drape_coefficient(s, *r, flat))
                    .filter(|d| d.is_finite()),
                support: support.as_ref().map(|(n, _)| n.clone()),
                lowest_m: Some(metrics::lowest_height(x)).filter(|h| h.is_finite()),
            }
        })
        .collect()
}

/// Writes `out/bake.json` atomically.
pub fn write(out: &Path, summary: &Summary) -> Result<()> {
    let path = out.join(FILE);
    weft_exporters::write_atomically(&path, |w| {
        serde_json::to_writer_pretty(&mut *w, summary)?;
        w.write_all(b"\n")
    })?;
    Ok(())
}

/// Reads `out/bake.json`: None where there is none (a bake not run, running, or killed).
pub fn read(out: &Path) -> Result<Option<Summary>> {
    let path = out.join(FILE);
    match std::fs::read_to_string(&path) {
        Ok(text) => Ok(Some(serde_json::from_str(&text).map_err(|e| {
            anyhow::anyhow!("{}: not a weft bake summary: {e}", path.display())
        })?)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(anyhow::anyhow!("cannot read {}: {e}", path.display())),
    }
}
