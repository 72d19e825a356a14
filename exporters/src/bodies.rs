//! Rigid bodies as caches carry them: a track of poses per body, placed into the files' frame,
//! and `bodies.json` (every body's pose per frame, for any package's script to read).

use std::path::Path;

use crate::{ExportError, Placement};

/// A rigid body as caches show it: its shape (in its own frame; cylinders and capsules stand
/// along Y) and its pose at every frame of the cache.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyTrack {
    pub name: String,
    pub shape: BodyShape,
    pub translations: Vec<[f32; 3]>,
    /// Unit quaternions (x, y, z, w).
    pub rotations: Vec<[f32; 4]>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BodyShape {
    Box { half_extents: [f32; 3] },
    Sphere { radius: f32 },
    Cylinder { radius: f32, half_height: f32 },
    Capsule { radius: f32, half_height: f32 },
}

impl BodyShape {
    fn scaled(self, s: f32) -> BodyShape {
        match self {
            BodyShape::Box { half_extents: e } => BodyShape::Box {
                half_extents: [e[0] * s, e[1] * s, e[2] * s],
            },
            BodyShape::Sphere { radius } => BodyShape::Sphere { radius: radius * s },
            BodyShape::Cylinder {
                radius,
                half_height,
            } => BodyShape::Cylinder {
                radius: radius * s,
                half_height: half_height * s,
            },
            BodyShape::Capsule {
                radius,
                half_height,
            } => BodyShape::Capsule {
                radius: radius * s,
                half_height: half_height * s,
            },
        }
    }
}

impl BodyTrack {
    /// The track in the files' units and up axis: x' = r x, q' = r q (the shape stays in the
    /// body's own frame, scaled).
    pub fn placed(&self, placement: &Placement) -> BodyTrack {
        let turn = placement.turn();
        BodyTrack {
            name: self.name.clone(),
            shape: self.shape.scaled(placement.scale as f32),
            translations: self
                .translations
                .iter()
                .map(|&t| placement.place(t))
                .collect(),
            rotations: self
                .rotations
                .iter()
                .map(|q| {
                    let q = nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
                        q[3] as f64,
                        q[0] as f64,
                        q[1] as f64,
                        q[2] as f64,
                    ));
                    let q = turn * q;
                    [q.i as f32, q.j as f32, q.k as f32, q.w as f32]
                })
                .collect(),
        }
    }
}

/// Writes `bodies.json`: for every frame, each body's translation (in the files' units and up
/// axis) and rotation as a unit quaternion (x, y, z, w). `bodies` are in weft's frame.
pub fn write_json(
    path: &Path,
    bodies: &[BodyTrack],
    fps: f64,
    placement: &Placement,
) -> Result<(), ExportError> {
    let placed: Vec<BodyTrack> = bodies.iter().map(|b| b.placed(placement)).collect();
    let frames = placed.first().map_or(0, |b| b.translations.len());
    let frames_json: Vec<serde_json::Value> = (0..frames)
        .map(|f| {
            serde_json::json!({
                "frame": f,
                "time": f as f64 * (1.0 / fps),
                "bodies": placed.iter().map(|t| serde_json::json!({
                    "translation": t.translations[f],
                    "rotation_xyzw": t.rotations[f],
                })).collect::<Vec<_>>(),
            })
        })
        .collect();
    let doc = serde_json::json!({
        "bodies": placed.iter().map(|b| b.name.as_str()).collect::<Vec<_>>(),
        "fps": fps,
        "up": placement.up,
        "units_per_metre": placement.scale,
        "note": "per frame, each body's translation (in the files' units and up axis) and rotation as a unit quaternion (x, y, z, w)",
        "frames": frames_json,
    });
    crate::write_atomically(path, |w| {
        serde_json::to_writer_pretty(&mut *w, &doc).map_err(std::io::Error::other)
    })
}
