//! The scene file (TOML): cloths with presets and pins, colliders, frames, fps, gravity, air,
//! solver settings and outputs. Unknown keys and wrong types are errors with line and column.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use weft_core::solver::Air;
use weft_core::{
    BendingModel, ClothModel, Collider, ColliderShape, Material, SolverSettings, Vec3,
};
use weft_exporters::{Format, Placement, Up};
use weft_importers::ImportedMesh;

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Frames to simulate after frame 0 (the rest pose).
    #[serde(default = "defaults::frames")]
    pub frames: usize,
    #[serde(default = "defaults::fps")]
    pub fps: f64,
    /// m/s².
    #[serde(default = "defaults::gravity")]
    pub gravity: [f64; 3],
    #[serde(default)]
    pub air: Air,
    #[serde(default)]
    pub solver: SolverSettings,
    #[serde(default)]
    pub output: Output,
    #[serde(default, rename = "cloth")]
    pub cloths: Vec<ClothSpec>,
    #[serde(default, rename = "collider")]
    pub colliders: Vec<ColliderSpec>,
    /// Wind keyframes: `[[wind]] time = 0.0, velocity = [6.0, 0.0, 0.0]`, linear between keys
    /// (the `[air] wind` when there are none); `[air.gust]` adds turbulence.
    #[serde(default, rename = "wind", skip_serializing_if = "Vec::is_empty")]
    pub wind_keys: Vec<WindKey>,
    /// Rigid bodies, simulated by rapier3d and coupled with the cloth both ways.
    #[serde(default, rename = "body", skip_serializing_if = "Vec::is_empty")]
    pub bodies: Vec<BodySpec>,
    /// Folders of user presets (`*.toml`, as in `presets/fabrics/`), relative to the scene file;
    /// a user preset replaces a built-in one of the same name.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub presets: Vec<PathBuf>,
}

impl Scene {
    /// The built-in presets plus those of the scene's preset folders.
    pub fn preset_library(&self) -> Result<weft_presets::Library> {
        let mut library = weft_presets::Library::built_in();
        for dir in &self.presets {
            library = library.with_folder(dir)?;
        }
        Ok(library)
    }
}

mod defaults {
    pub fn scale() -> f64 {
        1.0
    }
    pub fn frames() -> usize {
        100
    }
    pub fn fps() -> f64 {
        25.0
    }
    pub fn gravity() -> [f64; 3] {
        [0.0, -9.81, 0.0]
    }
    pub fn density() -> f64 {
        1000.0
    }
    pub fn body_friction() -> f64 {
        0.5
    }
    pub fn yes() -> bool {
        true
    }
    pub fn formats() -> Vec<super::Format> {
        vec![super::Format::Pc2, super::Format::Obj]
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// Cache formats besides the rest mesh (`weft_exporters::Format`: pc2, mdd, mcc, usd, abc,
    /// gltf, obj, obj-plain).
    #[serde(default = "defaults::formats")]
    pub formats: Vec<Format>,
    /// The up axis of the files written: "y" (weft's own, glTF's, Maya's) or "z" (Blender's,
    /// 3ds Max's, Houdini's option): Z-up maps (x, y, z) to (x, −z, y).
    #[serde(default)]
    pub up: Up,
    /// Units per metre in the files written (100 for centimetres).
    #[serde(default = "defaults::scale")]
    pub scale: f64,
}

impl Default for Output {
    fn default() -> Self {
        Output {
            formats: defaults::formats(),
            up: Up::Y,
            scale: defaults::scale(),
        }
    }
}

impl Output {
    /// How positions go into the files.
    pub fn placement(&self) -> Placement {
        Placement {
            up: self.up,
            scale: self.scale,
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClothSpec {
    pub name: String,
    /// Mesh file (OBJ, glTF or GLB), relative to the scene file.
    pub mesh: PathBuf,
    /// For a glTF: the mesh nodes (node or mesh names) that are this cloth; all if empty. The
    /// rest of the file (table, character, cameras) is written back untouched around it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub nodes: Vec<String>,
    #[serde(default = "default_preset")]
    pub preset: String,
    /// Per-parameter overrides of the preset.
    #[serde(default, skip_serializing_if = "MaterialOverrides::is_empty")]
    pub material: MaterialOverrides,
    #[serde(default)]
    pub bending: BendingModel,
    /// Vertex groups (by name) or vertex indices (in the file's order, from 0) held fixed.
    #[serde(default)]
    pub pin: Vec<Pin>,
    /// Particles carried by rigid bodies, `attach = [{ body = "pole", pin = ["edge"] }]`, or
    /// held on a mesh collider's surface, `attach = [{ collider = "body", pin = ["collar"] }]`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub attach: Vec<AttachSpec>,
    /// Keep the cloth from passing through itself (costs a spatial hash a substep).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub self_collision: bool,
    /// Simulate on the mesh split at its edges (`TriMesh::refine`) until its typical (median)
    /// edge is no longer than this, m. A mesh much coarser than the fabric's bending length cannot form its
    /// folds and drapes stiffer; the caches keep the file's vertices, which the split keeps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edge_length: Option<f64>,
}

fn default_preset() -> String {
    "cotton".into()
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Pin {
    Vertex(u32),
    Group(String),
}

/// Per-parameter overrides of a cloth's preset (`[cloth.material]`): any `Material` field by its
/// name, in a preset file's keys and units, merged over the preset's own. Kept as the table the
/// user wrote, so `Material` is the one place its fields are listed; a key `Material` does not
/// have, or a value of the wrong kind, is refused when the scene is read.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct MaterialOverrides(pub toml::Table);

impl MaterialOverrides {
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Overrides parameter `key` (a `Material` field) with `value`.
    pub fn set(&mut self, key: &str, value: impl Into<toml::Value>) {
        self.0.insert(key.to_string(), value.into());
    }

    /// `m` with these overrides: each key replaces the preset's value (a curve as a whole), and
    /// a linear constant replaces the preset's curve for it (`bending = 1e-5` on a measured
    /// preset means a linear 1e-5 along the warp, not its curve) unless the curve is given too.
    pub fn apply(&self, m: &Material) -> Result<Material, String> {
        if self.0.is_empty() {
            return Ok(m.clone());
        }
        let mut merged = toml::Table::try_from(m).map_err(|e| e.to_string())?;
        for (constant, curve) in [
            ("stretch", "stretch_curve"),
            ("stretch_weft", "stretch_curve_weft"),
            ("shear", "shear_curve"),
            ("bending", "bending_curve"),
            ("bending_weft", "bending_curve_weft"),
        ] {
            if self.0.contains_key(constant) && !self.0.contains_key(curve) {
                merged.remove(curve);
            }
        }
        merged.extend(self.0.iter().map(|(k, v)| (k.clone(), v.clone())));
        merged
            .try_into()
            .map_err(|e: toml::de::Error| e.message().to_string())
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ColliderSpec {
    pub name: String,
    /// `shape = "…"` and its own keys (`ShapeSpec`).
    #[serde(flatten)]
    pub shape: ShapeSpec,
    #[serde(default)]
    pub translation: [f64; 3],
    /// Axis × angle, radians.
    #[serde(default)]
    pub rotation: [f64; 3],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<f64>,
    #[serde(default)]
    pub thickness: f64,
    /// Keyframes of a kinematic collider (linear between keys, held outside them); its
    /// `translation` and `rotation` are then the first key's.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub keys: Vec<KeySpec>,
}

/// The shape of a collider or a body, tagged in the scene file by `shape = "…"` with the keys
/// of that shape beside it (lengths in m). Cylinders and capsules stand along +Y before
/// `rotation`. A key another shape uses is refused by name (serde's `deny_unknown_fields` on
/// each variant: the keys the spec itself does not know reach the shape, and only the shape's
/// own may be there).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "lowercase", deny_unknown_fields)]
pub enum ShapeSpec {
    /// A half-space through `translation` (colliders only); `normal` +Y unless given.
    Plane {
        #[serde(default, skip_serializing_if = "Option::is_none")]
        normal: Option<[f64; 3]>,
    },
    Box {
        half_extents: [f64; 3],
    },
    Sphere {
        radius: f64,
    },
    Cylinder {
        radius: f64,
        half_height: f64,
    },
    Capsule {
        radius: f64,
        half_height: f64,
    },
    /// A triangle mesh from a file (OBJ, glTF, GLB; colliders only), relative to the scene
    /// file, placed by `translation` and `rotation`; of a glTF, the mesh nodes named in
    /// `nodes` (all if empty); deformed over time by `animation`.
    Mesh {
        mesh: PathBuf,
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        nodes: Vec<String>,
        /// What deforms the mesh: a vertex cache over its vertices in the file's order (PC2,
        /// MDD, Maya cache, USD, Alembic, or a folder of OBJ frames; relative to the scene
        /// file), a character's body baked
        /// by the package that animated it; or a glTF's own animation (the mesh's file itself:
        /// skinned by its joints, morph targets, node transforms; sampled at the scene's fps).
        /// Its vertices are interpolated between samples at every substep; before the first and
        /// after the last, held.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        animation: Option<PathBuf>,
    },
}

impl ShapeSpec {
    /// Its name in the scene file.
    pub fn name(&self) -> &'static str {
        match self {
            ShapeSpec::Plane { .. } => "plane",
            ShapeSpec::Box { .. } => "box",
            ShapeSpec::Sphere { .. } => "sphere",
            ShapeSpec::Cylinder { .. } => "cylinder",
            ShapeSpec::Capsule { .. } => "capsule",
            ShapeSpec::Mesh { .. } => "mesh",
        }
    }

    /// What is out of range, named by its key: every length positive and finite, a plane's
    /// normal not zero.
    pub fn invalid(&self) -> Option<String> {
        let lengths: Vec<(&str, f64)> = match self {
            ShapeSpec::Plane { normal } => {
                let n = normal.unwrap_or([0.0, 1.0, 0.0]);
                let norm = Vec3::from(n).norm();
                return (!(norm.is_finite() && norm > 1e-12)).then(|| {
                    format!("the plane's `normal` must be a nonzero direction, got {n:?}")
                });
            }
            ShapeSpec::Box { half_extents } => {
                half_extents.iter().map(|&x| ("half_extents", x)).collect()
            }
            ShapeSpec::Sphere { radius } => vec![("radius", *radius)],
            ShapeSpec::Cylinder {
                radius,
                half_height,
            }
            | ShapeSpec::Capsule {
                radius,
                half_height,
            } => {
                vec![("radius", *radius), ("half_height", *half_height)]
            }
            ShapeSpec::Mesh { .. } => Vec::new(),
        };
        lengths
            .into_iter()
            .find(|(_, x)| !(x.is_finite() && *x > 0.0))
            .map(|(key, x)| format!("`{key}` must be a positive length in metres, got {x}"))
    }

    /// The primitive (a mesh is read by the collider that has it).
    fn primitive(&self) -> Option<ColliderShape> {
        Some(match *self {
            ShapeSpec::Plane { normal } => ColliderShape::Plane {
                normal: Vec3::from(normal.unwrap_or([0.0, 1.0, 0.0])).normalize(),
            },
            ShapeSpec::Box { half_extents } => ColliderShape::Box {
                half_extents: Vec3::from(half_extents),
            },
            ShapeSpec::Sphere { radius } => ColliderShape::Sphere { radius },
            ShapeSpec::Cylinder {
                radius,
                half_height,
            } => ColliderShape::Cylinder {
                radius,
                half_height,
            },
            ShapeSpec::Capsule {
                radius,
                half_height,
            } => ColliderShape::Capsule {
                radius,
                half_height,
            },
            ShapeSpec::Mesh { .. } => return None,
        })
    }
}

/// Cloth vertices carried by a rigid body (they follow it, and it feels them pull).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttachSpec {
    /// The `[[body]]` that carries them (its pose moves them, and they pull on it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body: Option<String>,
    /// Or the mesh `[[collider]]` whose surface holds them: each keeps to the point of the
    /// surface nearest it at rest as the mesh moves or deforms (a waistband on hips).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collider: Option<String>,
    /// Vertex groups or file vertex indices, as for `pin`.
    pub pin: Vec<Pin>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindKey {
    /// s.
    pub time: f64,
    /// m/s.
    pub velocity: [f64; 3],
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeySpec {
    /// s.
    pub time: f64,
    #[serde(default)]
    pub translation: [f64; 3],
    /// Axis × angle, radians.
    #[serde(default)]
    pub rotation: [f64; 3],
}

/// A rigid body: a shape (as for colliders), its pose and velocity, density and friction.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BodySpec {
    pub name: String,
    /// `shape = "…"` and its keys, as for colliders (not a plane or a mesh).
    #[serde(flatten)]
    pub shape: ShapeSpec,
    #[serde(default)]
    pub translation: [f64; 3],
    #[serde(default)]
    pub rotation: [f64; 3],
    /// m/s.
    #[serde(default)]
    pub velocity: [f64; 3],
    /// rad/s.
    #[serde(default)]
    pub angular_velocity: [f64; 3],
    /// kg/m³ (default 1000, water).
    #[serde(default = "defaults::density")]
    pub density: f64,
    #[serde(default = "defaults::body_friction")]
    pub friction: f64,
    #[serde(default)]
    pub restitution: f64,
    /// `false` for a body that stays put (others rest on it).
    #[serde(default = "defaults::yes")]
    pub dynamic: bool,
}

impl BodySpec {
    pub fn build(&self) -> Result<weft_core::BodyDesc> {
        let (ShapeSpec::Box { .. }
        | ShapeSpec::Sphere { .. }
        | ShapeSpec::Cylinder { .. }
        | ShapeSpec::Capsule { .. }) = self.shape
        else {
            bail!(
                "body `{}`: a {} cannot be a rigid body (use a [[collider]])",
                self.name,
                self.shape.name()
            );
        };
        if let Some(e) = self.shape.invalid() {
            bail!("body `{}`: {e}", self.name);
        }
        if !(self.density.is_finite() && self.density > 0.0) {
            bail!(
                "body `{}`: density must be positive (kg/m³), got {}",
                self.name,
                self.density
            );
        }
        let shape = self
            .shape
            .primitive()
            .expect("a body's shape is a primitive");
        Ok(weft_core::BodyDesc {
            name: self.name.clone(),
            shape,
            translation: Vec3::from(self.translation),
            rotation: Vec3::from(self.rotation),
            linear_velocity: Vec3::from(self.velocity),
            angular_velocity: Vec3::from(self.angular_velocity),
            density: self.density,
            friction: self.friction,
            restitution: self.restitution,
            dynamic: self.dynamic,
        })
    }
}

impl ColliderSpec {
    /// The collider, its animation's frame numbers (PC2, USD) read at `fps`.
    pub fn build(&self, fps: f64) -> Result<Collider> {
        self.build_noting(fps, &mut Vec::new())
    }

    /// `build`, adding what the user should hear about to `warnings` (a mesh's dropped
    /// degenerate triangles, its open or non-manifold edges).
    pub fn build_noting(&self, fps: f64, warnings: &mut Vec<String>) -> Result<Collider> {
        let name = &self.name;
        let v = |a: [f64; 3]| Vec3::new(a[0], a[1], a[2]);
        if let Some(e) = self.shape.invalid() {
            bail!("collider `{name}`: {e}");
        }
        let mut animation = None;
        let shape = match &self.shape {
            ShapeSpec::Mesh {
                mesh: path,
                nodes,
                animation: cache,
            } => {
                // Any triangles will do for a collider (open, non-manifold, in pieces).
                let m = weft_importers::load_nodes_as(path, nodes, weft_importers::Role::Collider)
                    .with_context(|| format!("collider `{name}`"))?;
                if m.dropped_triangles > 0 {
                    warnings.push(format!(
                        "collider `{name}`: {} dropped {} degenerate triangle(s) (no area)",
                        path.display(),
                        m.dropped_triangles
                    ));
                }
                let t = m.mesh.topology();
                if t.non_manifold_edges > 0 || t.boundary_edges > 0 {
                    warnings.push(format!("collider `{name}`: {} is not a closed surface ({} open and {} non-manifold edges, {} piece(s)): it collides as a two-sided surface, with no inside to push a deep particle out of", path.display(), t.boundary_edges, t.non_manifold_edges, t.pieces));
                }
                if let Some(cache) = cache {
                    animation = Some(vertex_animation(name, cache, nodes, &m, fps)?);
                }
                ColliderShape::Mesh {
                    vertices: m.mesh.positions,
                    triangles: m.mesh.triangles,
                }
            }
            primitive => primitive
                .primitive()
                .expect("every shape but a mesh is a primitive"),
        };
        let (translation, rotation) = match self.keys.first() {
            Some(k) => (v(k.translation), v(k.rotation)),
            None => (v(self.translation), v(self.rotation)),
        };
        let mut c = Collider::new(name, shape, translation, rotation);
        if let Some(a) = animation {
            if !self.keys.is_empty() {
                bail!("collider `{name}`: a deforming mesh cannot also have keys (bake its motion into the animation)");
            }
            c = c.with_animation(a, 0.0).map_err(|e| anyhow::anyhow!(e))?;
        }
        c.friction = self.friction;
        c.thickness = self.thickness;
        if !self.keys.is_empty() {
            if self.keys.windows(2).any(|w| w[1].time <= w[0].time) {
                bail!("collider `{name}`: keys must be in increasing time");
            }
            c.track = Some(weft_core::Track {
                keys: self
                    .keys
                    .iter()
                    .map(|k| weft_core::Key {
                        time: k.time,
                        translation: v(k.translation),
                        rotation: v(k.rotation),
                    })
                    .collect(),
            });
        }
        Ok(c)
    }
}

/// A collider mesh's vertex cache, from the file's vertex order onto the welded vertices the
/// collider has (a cache of another vertex count is refused, naming both files).
fn vertex_animation(
    name: &str,
    cache: &Path,
    nodes: &[String],
    mesh: &ImportedMesh,
    fps: f64,
) -> Result<weft_core::VertexAnimation> {
    let ext = cache
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let c = if ext == "gltf" || ext == "glb" {
        // The glTF's own animation (skinning, morph targets, node transforms), sampled at fps.
        let a = weft_importers::gltf::read_animation(cache, nodes, fps)
            .with_context(|| format!("collider `{name}`"))?
            .with_context(|| {
                format!("collider `{name}`: {} holds no animation", cache.display())
            })?;
        crate::caches::Cache {
            vertices: a.frames.first().map_or(0, |f| f.len()),
            times: a.times.iter().map(|&t| t as f32).collect(),
            frames: a
                .frames
                .iter()
                .map(|f| {
                    f.iter()
                        .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
                        .collect()
                })
                .collect(),
        }
    } else {
        crate::caches::read(cache, fps).with_context(|| format!("collider `{name}`"))?
    };
    if c.vertices != mesh.file_to_sim.len() {
        bail!(
            "collider `{name}`: {} moves {} vertices, but its mesh has {} in its file: the cache was not made for this mesh",
            cache.display(),
            c.vertices,
            mesh.file_to_sim.len()
        );
    }
    if c.frames.is_empty() {
        bail!("collider `{name}`: {} holds no frames", cache.display());
    }
    if c.times.windows(2).any(|w| w[1] <= w[0]) {
        bail!(
            "collider `{name}`: {}'s frames are not in increasing time",
            cache.display()
        );
    }
    // Each welded vertex takes the first file vertex that maps to it.
    let mut first = vec![0; mesh.mesh.positions.len()];
    for (k, &s) in mesh.file_to_sim.iter().enumerate().rev() {
        first[s as usize] = k;
    }
    let frames = c
        .frames
        .iter()
        .map(|f| {
            first
                .iter()
                .map(|&k| Vec3::new(f[k][0] as f64, f[k][1] as f64, f[k][2] as f64))
                .collect()
        })
        .collect();
    Ok(weft_core::VertexAnimation {
        times: c.times.iter().map(|&t| t as f64).collect(),
        frames,
    })
}

/// A cloth ready to simulate: its mesh as imported and the model built from it.
pub struct LoadedCloth {
    /// Particles carried by bodies: (body index, particles).
    pub attached: Vec<(usize, Vec<u32>)>,
    /// Particles held on mesh colliders' surfaces: (collider index, particles).
    pub bound: Vec<(usize, Vec<u32>)>,
    pub name: String,
    pub imported: ImportedMesh,
    /// The model, of the imported mesh or of its refinement (`edge_length`), whose first
    /// particles are the imported mesh's.
    pub model: ClothModel,
    /// A warning when the mesh is too coarse for the fabric's folds (see `COARSE_EDGES`).
    pub coarse: Option<String>,
}

/// Edges longer than this many bending lengths cannot resolve a fold's crest: measured on the
/// tablecloth (cotton, bending length 1.5 cm), the drape falls from 19 % at 12 cm edges to 10.7 %
/// at 3 cm and 5.9 % at 7.5 mm, changing by a point from 1.5 cm on.
pub const COARSE_EDGES: f64 = 2.0;

/// Memory a simulated particle takes, bytes, by solver (its share of the model, the state and the
/// solver's matrices). Measured as the peak resident size of `weft bake --demo tablecloth
/// --subdivisions N --frames 1` over its particles: implicit 5.9 kB at N = 320, quasi-Newton
/// 7.6 kB at N = 160 (its factor grows faster than the particles), VBD 2.6 kB, XPBD 2.2 kB; with
/// a margin.
fn bytes_per_particle(method: weft_core::Method) -> f64 {
    use weft_core::Method as M;
    match method {
        M::Implicit | M::Rapier => 8e3,
        M::QuasiNewton => 12e3,
        M::Explicit | M::Xpbd | M::Vbd => 3.5e3,
    }
}

/// The memory this machine has available, bytes (Linux's MemAvailable), if it can tell.
fn available_memory() -> Option<f64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}

/// Refuses, before anything is allocated, a simulation of `particles` and `triangles` that
/// would need more memory than the machine has available; the message gives the estimate.
pub fn check_size(
    what: &str,
    particles: f64,
    triangles: f64,
    method: weft_core::Method,
) -> Result<()> {
    let need = particles * bytes_per_particle(method);
    // Beyond what any index type here can count, whatever the memory.
    let too_many = particles > u32::MAX as f64 / 2.0 || triangles > u32::MAX as f64 / 2.0;
    match available_memory() {
        Some(have) if need > have || too_many => bail!(
            "{what}: {particles:.0} particles and {triangles:.0} triangles would need about {} for the {} solver, and this machine has {} available: use fewer subdivisions or a longer `edge_length`",
            human_bytes(need),
            method.name(),
            human_bytes(have)
        ),
        None if too_many => bail!(
            "{what}: {particles:.0} particles and {triangles:.0} triangles are more than weft can index (about {} of memory for the {} solver): use fewer subdivisions or a longer `edge_length`",
            human_bytes(need),
            method.name()
        ),
        _ => Ok(()),
    }
}

fn human_bytes(b: f64) -> String {
    match b {
        b if b >= 1e12 => format!("{:.1} TB", b / 1e12),
        b if b >= 1e9 => format!("{:.1} GB", b / 1e9),
        b => format!("{:.0} MB", b / 1e6),
    }
}

/// A scene with its meshes read and its models built.
pub struct LoadedScene {
    pub bodies: Vec<weft_core::BodyDesc>,
    pub scene: Scene,
    pub cloths: Vec<LoadedCloth>,
    pub colliders: Vec<Collider>,
    /// What the user should hear about the colliders (printed as warnings by the CLI).
    pub warnings: Vec<String>,
}

impl Scene {
    /// Parses scene text; `file` names it in errors (which carry line and column).
    pub fn parse(file: &Path, text: &str) -> Result<Scene> {
        let scene: Scene = toml::from_str(text)
            .map_err(|e| anyhow::anyhow!("{}: {}", file.display(), located(text, &e)))?;
        scene
            .validate()
            .map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
        Ok(scene)
    }

    /// The one check of a scene's data, made once it holds every override (a scene file's
    /// reader and the command line both end here): what is out of range, named by its key.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(format!("fps must be positive, got {}", self.fps));
        }
        if let Some((key, must)) = self.solver.invalid() {
            return Err(format!("[solver] {key} {must}"));
        }
        if let Some((key, must)) = self.air.invalid() {
            return Err(format!("[air] {key} {must}"));
        }
        if self.cloths.is_empty() {
            return Err("the scene has no [[cloth]]".into());
        }
        if let Some(i) = self
            .wind_keys
            .iter()
            .position(|k| !(k.time.is_finite() && k.velocity.iter().all(|v| v.is_finite())))
        {
            return Err(format!(
                "[[wind]] key {} must have a finite time (s) and velocity (m/s)",
                i + 1
            ));
        }
        if self.wind_keys.windows(2).any(|w| w[1].time <= w[0].time) {
            return Err("[[wind]] keys must be in increasing time".into());
        }
        if !(self.output.scale.is_finite() && self.output.scale > 0.0) {
            return Err(format!(
                "[output] scale must be a positive number of units per metre, got {}",
                self.output.scale
            ));
        }
        for c in &self.colliders {
            if let Some(e) = c.shape.invalid() {
                return Err(format!("collider `{}`: {e}", c.name));
            }
        }
        for b in &self.bodies {
            if let ShapeSpec::Plane { .. } | ShapeSpec::Mesh { .. } = b.shape {
                return Err(format!(
                    "body `{}`: a {} cannot be a rigid body (use a [[collider]])",
                    b.name,
                    b.shape.name()
                ));
            }
            if let Some(e) = b.shape.invalid() {
                return Err(format!("body `{}`: {e}", b.name));
            }
        }
        for c in &self.cloths {
            // Which preset is not known before the presets are loaded: any full material
            // shows an unknown key or a value of the wrong kind.
            if let Err(e) = c.material.apply(&Material::cotton()) {
                return Err(format!("cloth `{}`: [cloth.material]: {e}", c.name));
            }
        }
        Ok(())
    }

    /// Reads a scene file and everything it refers to.
    pub fn load(path: &Path) -> Result<LoadedScene> {
        Scene::load_with_presets(path, &[])
    }

    /// `load`, with more preset folders (from the command line) after the scene's own.
    pub fn load_with_presets(path: &Path, extra_presets: &[PathBuf]) -> Result<LoadedScene> {
        Scene::load_edited(path, extra_presets, |_| Ok(()))
    }

    /// `load_with_presets`, with `edit` (every override: the command line's) applied to the
    /// scene's data, then the one validation, then the models built: file → data → overrides →
    /// check → `LoadedScene`.
    pub fn load_edited(
        path: &Path,
        extra_presets: &[PathBuf],
        edit: impl FnOnce(&mut Scene) -> Result<()>,
    ) -> Result<LoadedScene> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read scene file {}", path.display()))?;
        let mut scene = Scene::parse(path, &text)?;
        let base = path.parent().unwrap_or(Path::new("."));
        let mut meshes = Vec::new();
        for c in &scene.cloths {
            meshes.push(weft_importers::load_nodes(&base.join(&c.mesh), &c.nodes)?);
        }
        for dir in &mut scene.presets {
            *dir = base.join(&*dir);
        }
        for c in &mut scene.colliders {
            if let ShapeSpec::Mesh {
                mesh, animation, ..
            } = &mut c.shape
            {
                *mesh = base.join(&*mesh);
                if let Some(a) = animation {
                    *a = base.join(&*a);
                }
            }
        }
        scene.presets.extend_from_slice(extra_presets);
        edit(&mut scene)?;
        scene
            .validate()
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        scene.build(meshes)
    }

    /// Builds models from already-imported meshes, one per `[[cloth]]`, in order.
    pub fn build(self, meshes: Vec<ImportedMesh>) -> Result<LoadedScene> {
        if self.solver.method == weft_core::Method::QuasiNewton && !self.bodies.is_empty() {
            bail!(
                "[solver] method = \"quasi-newton\" does not yet hand its contact impulses to rigid bodies, and this scene has [[body]] `{}`: use method = \"implicit\" for it",
                self.bodies[0].name
            );
        }
        let mut cloths = Vec::new();
        let library = self.preset_library()?;
        // Particles and triangles of the cloths so far (after any split), checked against memory.
        let mut planned = (0.0f64, 0.0f64);
        for (spec, imported) in self.cloths.iter().zip(meshes) {
            let preset = library
                .get(&spec.preset)
                .with_context(|| format!("cloth `{}`", spec.name))?;
            let material = spec
                .material
                .apply(&preset.material)
                .map_err(|e| anyhow::anyhow!("cloth `{}`: [cloth.material]: {e}", spec.name))?;
            let resolve = |list: &[Pin]| -> Result<Vec<u32>> {
                let mut out = Vec::new();
                for p in list {
                    match p {
                        Pin::Vertex(i) => match imported.file_to_sim.get(*i as usize) {
                            Some(&s) => out.push(s),
                            None => bail!("cloth `{}`: pinned vertex {i} does not exist (the mesh has {} vertices)", spec.name, imported.file_to_sim.len()),
                        },
                        Pin::Group(g) => match imported.mesh.groups.get(g) {
                            Some(vs) => out.extend_from_slice(vs),
                            None => bail!(
                                "cloth `{}`: no vertex group `{g}` in its mesh (groups: {})",
                                spec.name,
                                imported.mesh.groups.keys().cloned().collect::<Vec<_>>().join(", ")
                            ),
                        },
                    }
                }
                Ok(out)
            };
            let mut pins = resolve(&spec.pin)?;
            let mut attached = Vec::new();
            let mut bound = Vec::new();
            for a in &spec.attach {
                let names = |list: Vec<&str>| list.join(", ");
                let particles = resolve(&a.pin)?;
                pins.extend_from_slice(&particles);
                match (&a.body, &a.collider) {
                    (Some(body), None) => {
                        let i = self.bodies.iter().position(|b| &b.name == body).with_context(|| {
                            format!(
                                "cloth `{}`: attached to `{body}`, which is not a [[body]] (bodies: {})",
                                spec.name,
                                names(self.bodies.iter().map(|b| b.name.as_str()).collect())
                            )
                        })?;
                        attached.push((i, particles));
                    }
                    (None, Some(collider)) => {
                        let i = self.colliders.iter().position(|c| &c.name == collider).with_context(|| {
                            format!(
                                "cloth `{}`: attached to `{collider}`, which is not a [[collider]] (colliders: {})",
                                spec.name,
                                names(self.colliders.iter().map(|c| c.name.as_str()).collect())
                            )
                        })?;
                        if !matches!(self.colliders[i].shape, ShapeSpec::Mesh { .. }) {
                            bail!(
                                "cloth `{}`: attached to collider `{collider}`, a {}: only a mesh's surface can hold cloth",
                                spec.name,
                                self.colliders[i].shape.name()
                            );
                        }
                        bound.push((i, particles));
                    }
                    _ => bail!(
                        "cloth `{}`: each attach names one `body` or one `collider`",
                        spec.name
                    ),
                }
            }
            let levels = match spec.edge_length {
                Some(l) if l.is_finite() && l > 0.0 => imported.mesh.refine_levels(l),
                _ => 0,
            };
            let split = 4f64.powi(levels as i32);
            planned.0 += imported.mesh.positions.len() as f64 * split;
            planned.1 += imported.mesh.triangles.len() as f64 * split;
            check_size(
                &format!("cloth `{}`", spec.name),
                planned.0,
                planned.1,
                self.solver.method,
            )?;
            let refined = match spec.edge_length {
                Some(l) if l.is_finite() && l > 0.0 => {
                    let r = imported.mesh.refine(l);
                    pins = r.extend(&pins);
                    for (_, particles) in attached.iter_mut().chain(&mut bound) {
                        *particles = r.extend(particles);
                    }
                    Some(r)
                }
                Some(l) => bail!(
                    "cloth `{}`: edge_length must be a positive length in metres, got {l}",
                    spec.name
                ),
                None => None,
            };
            let mesh = refined.as_ref().map_or(&imported.mesh, |r| &r.mesh);
            let model = ClothModel::new(mesh, &material, &pins, spec.bending)
                .with_context(|| format!("cloth `{}`", spec.name))?;
            let gravity = Vec3::from(self.gravity).norm();
            let bending_length = material.bending_length(gravity);
            let edge = mesh.median_edge();
            let suggested = (COARSE_EDGES * bending_length * 1000.0).floor() / 1000.0;
            let coarse = (bending_length > 0.0 && edge > COARSE_EDGES * bending_length * (1.0 + 1e-9)).then(|| {
                format!(
                    "cloth `{}`: its edges ({:.1} cm) are {:.0}× the bending length of `{}` ({:.1} cm), too coarse for its folds: it will drape stiffer than the fabric does, and stiffer the coarser the mesh. `edge_length = {:.3}` in its [[cloth]] (or `weft bake --edge-length {:.3}`) simulates it finer (each halving of the edges costs about 4× the particles); the caches keep the file's vertices.",
                    spec.name,
                    edge * 100.0,
                    edge / bending_length,
                    spec.preset,
                    bending_length * 100.0,
                    suggested,
                    suggested,
                )
            });
            cloths.push(LoadedCloth {
                name: spec.name.clone(),
                imported,
                model,
                attached,
                bound,
                coarse,
            });
        }
        let mut warnings = Vec::new();
        let colliders = self
            .colliders
            .iter()
            .map(|c| c.build_noting(self.fps, &mut warnings))
            .collect::<Result<Vec<_>>>()?;
        let bodies = self
            .bodies
            .iter()
            .map(|b| b.build())
            .collect::<Result<Vec<_>>>()?;
        Ok(LoadedScene {
            bodies,
            scene: self,
            cloths,
            colliders,
            warnings,
        })
    }
}

/// The parse error with its line and column spelled out.
fn located(text: &str, e: &toml::de::Error) -> String {
    let message = e.message().trim().to_string();
    match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let column = before.len() - before.rfind('\n').map(|i| i + 1).unwrap_or(0) + 1;
            format!("line {line}, column {column}: {message}")
        }
        None => message,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use weft_core::solver::Swing;

    fn parse(extra: &str) -> Result<Scene> {
        let text = format!("[[cloth]]\nname = \"c\"\nmesh = \"c.obj\"\n{extra}");
        Scene::parse(Path::new("scene.toml"), &text)
    }

    /// Each `setting` in `[table]` (after the cloth's keys: its own table) is refused, with
    /// the file and `[table] key` named.
    fn refused(table: &str, cases: &[(&str, &str)]) {
        for (setting, key) in cases {
            let e = parse(&format!("[{table}]\n{setting}\n"))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("scene.toml") && e.contains(&format!("[{table}] {key} ")),
                "{setting}: {e}"
            );
        }
    }

    #[test]
    fn every_solver_setting_is_checked_when_the_scene_is_read() {
        assert!(parse("").is_ok());
        refused(
            "solver",
            &[
                ("substeps = 0", "substeps"),
                ("iterations = 0", "iterations"),
                ("newton_iterations = 0", "newton_iterations"),
                ("tolerance = 2.0", "tolerance"),
                ("max_halvings = 9", "max_halvings"),
                ("max_strain_change = 0.0", "max_strain_change"),
                ("max_strain_change = -0.01", "max_strain_change"),
            ],
        );
    }

    #[test]
    fn wind_keys_must_be_finite_and_in_increasing_time() {
        let key = |t: &str, v: &str| format!("[[wind]]\ntime = {t}\nvelocity = {v}\n");
        assert!(parse(&(key("0", "[1, 0, 0]") + &key("1", "[2, 0, 0]"))).is_ok());
        for (keys, says) in [
            (
                key("0", "[1, 0, 0]") + &key("nan", "[2, 0, 0]"),
                "key 2 must have a finite",
            ),
            (key("0", "[inf, 0, 0]"), "key 1 must have a finite"),
            (
                key("1", "[1, 0, 0]") + &key("0", "[2, 0, 0]"),
                "increasing time",
            ),
        ] {
            let e = parse(&keys).unwrap_err().to_string();
            assert!(e.contains("scene.toml") && e.contains(says), "{keys}: {e}");
        }
    }

    #[test]
    fn every_air_setting_is_checked_when_the_scene_is_read() {
        let scene = parse("[air.swing]\nspeed = 0.1\n").unwrap();
        assert_eq!(scene.air.swing.speed, 0.1);
        assert_eq!(scene.air.swing.width, Swing::default().width);
        refused(
            "air",
            &[
                ("density = -1.2", "density"),
                ("drag_coefficient = -1", "drag_coefficient"),
                ("viscosity = -0.5", "viscosity"),
                ("swing = { width = 0 }", "swing.width"),
                ("swing = { period = -1 }", "swing.period"),
                ("swing = { speed = nan }", "swing.speed"),
                ("gust = { speed = 1, length = 0 }", "gust.length"),
                ("gust = { period = 0 }", "gust.period"),
                // TOML reads `inf`: every key must be finite.
                ("density = inf", "density"),
                ("viscosity = inf", "viscosity"),
                ("wind = [0, nan, 0]", "wind"),
                ("gust = { speed = inf }", "gust.speed"),
                ("gust = { length = inf }", "gust.length"),
                ("swing = { width = inf }", "swing.width"),
            ],
        );
    }

    #[test]
    fn material_overrides_merge_over_the_preset_and_unknown_keys_are_refused() {
        let scene = parse("[cloth.material]\ndensity = 0.3\nbending = 2\n").unwrap();
        let cotton = Material::cotton();
        let m = scene.cloths[0].material.apply(&cotton).unwrap();
        assert_eq!(
            m,
            Material {
                density: 0.3,
                bending: 2.0,
                ..cotton.clone()
            }
        );
        let e = parse("[cloth.material]\nstiffnes = 3.0\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("cloth `c`") && e.contains("stiffnes") && e.contains("bending_hysteresis"),
            "{e}"
        );
        let e = parse("[cloth.material]\nbending = \"soft\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("bending") || e.contains("f64"), "{e}");
        assert_eq!(MaterialOverrides::default().apply(&cotton).unwrap(), cotton);
    }

    /// On a measured preset, overriding a constant replaces its curve; the other curves stay.
    #[test]
    fn a_constant_overrides_the_curve_it_stands_for() {
        let denim = weft_presets::get("wang2011-11oz-black-denim")
            .unwrap()
            .material;
        let mut o = MaterialOverrides::default();
        o.set("bending", 1e-5);
        let m = o.apply(&denim).unwrap();
        assert_eq!(m.bending, 1e-5);
        assert!(m.bending_curve.is_none());
        assert_eq!(m.bending_curve_weft, denim.bending_curve_weft);
        assert_eq!(m.stretch_curve, denim.stretch_curve);
        let (warp, _) = m.bending_curves().unwrap().unwrap();
        assert!((warp.eval(20.0).0 - 2e-4).abs() < 1e-15);
    }

    #[test]
    fn shapes_are_one_tagged_enum_and_keys_of_another_shape_are_refused() {
        let scene = parse(
            "[[collider]]\nname = \"top\"\nshape = \"cylinder\"\nradius = 0.9\nhalf_height = 0.05\ntranslation = [0, 0.85, 0]\n\
             [[collider]]\nname = \"floor\"\nshape = \"plane\"\n\
             [[body]]\nname = \"ball\"\nshape = \"sphere\"\nradius = 1\n",
        )
        .unwrap();
        assert_eq!(
            scene.colliders[0].shape,
            ShapeSpec::Cylinder {
                radius: 0.9,
                half_height: 0.05
            }
        );
        assert_eq!(scene.colliders[0].translation, [0.0, 0.85, 0.0]);
        assert_eq!(scene.colliders[1].shape, ShapeSpec::Plane { normal: None });
        assert_eq!(scene.bodies[0].shape, ShapeSpec::Sphere { radius: 1.0 });
        // Written and read again, the same shapes (the flags' `--write-scene`).
        let again: Scene = toml::from_str(&toml::to_string(&scene).unwrap()).unwrap();
        assert_eq!(again.colliders[0].shape, scene.colliders[0].shape);
        assert_eq!(again.bodies[0].shape, scene.bodies[0].shape);
        for (extra, words) in [
            // A key of another shape, a typo, a missing length, an unknown shape.
            (
                "shape = \"sphere\"\nradius = 1\nhalf_extents = [1, 1, 1]",
                &["half_extents"][..],
            ),
            ("shape = \"sphere\"\nradus = 1", &["radus"]),
            ("shape = \"capsule\"\nradius = 1", &["half_height"]),
            (
                "shape = \"cone\"\nradius = 1",
                &["cone", "cylinder", "capsule", "mesh"],
            ),
            ("radius = 1", &["shape"]),
            (
                "shape = \"box\"\nhalf_extents = [1, 0, 1]",
                &["collider `x`", "half_extents", "positive"],
            ),
            (
                "shape = \"plane\"\nnormal = [0, 0, 0]",
                &["collider `x`", "normal"],
            ),
        ] {
            let e = parse(&format!("[[collider]]\nname = \"x\"\n{extra}\n"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("scene.toml"), "{extra}: {e}");
            for w in words {
                assert!(e.contains(w), "{extra}: `{w}` not in: {e}");
            }
        }
        for (shape, words) in [
            (
                "shape = \"plane\"",
                &["body `b`", "plane", "[[collider]]"][..],
            ),
            ("shape = \"mesh\"\nmesh = \"m.obj\"", &["body `b`", "mesh"]),
            (
                "shape = \"sphere\"\nradius = 1\nthickness = 0.1",
                &["thickness"],
            ),
        ] {
            let e = parse(&format!("[[body]]\nname = \"b\"\n{shape}\n"))
                .unwrap_err()
                .to_string();
            for w in words {
                assert!(e.contains(w), "{shape}: `{w}` not in: {e}");
            }
        }
    }
}
