//! glTF 2.0 binary (`.glb`) with the cloth animated by morph targets: the rest pose is the mesh,
//! every later frame a target holding its displacement from rest, and one animation drives the
//! target weights (frame k's target at weight 1 at time t_k, linear between frames, so a viewer
//! plays the cache back exactly at the frames and interpolated between them). The weights are a
//! sparse accessor (8 bytes a frame; dense they would grow as frames²: 4 MB for 1000 frames), so
//! the size is that of the positions and normals: frames × vertices × 24 bytes.
//!
//! Two ways out: [`write`] makes a new GLB holding the cloth alone (input was OBJ), and
//! [`write_into`] writes the user's own glTF back as a GLB with everything it had (nodes,
//! materials, textures, other meshes, animations) and the cloth's primitives animated.

use std::path::{Path, PathBuf};

use base64::Engine;
use serde_json::{json, Value};
use weft_importers::{GltfLayout, ObjLayout};

use crate::obj::welded_vertex_normals;
use crate::{
    check_frame, write_atomically, BodyShape, BodyTrack, CacheHeader, CacheWriter, ExportError,
    Placement, Sample,
};

/// The largest file GLB can describe (its lengths are 32-bit).
const GLB_LIMIT: u64 = u32::MAX as u64;

fn push_f32s(buf: &mut Vec<u8>, values: impl Iterator<Item = f32>) {
    for v in values {
        buf.extend_from_slice(&v.to_le_bytes());
    }
}

fn bounds(points: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// The cloth of a new GLB: its name, polygons of file vertex indices (fanned into triangles),
/// the particle each file vertex follows (copies along a seam share a normal) and, if every
/// vertex has one, texture coordinates (glTF's convention: v down).
pub struct NewMesh<'a> {
    pub name: &'a str,
    pub faces: &'a [Vec<u32>],
    pub weld: Option<&'a [u32]>,
    pub uvs: Option<&'a [[f32; 2]]>,
}

/// Every frame as `check_frame` wants it: the rest's vertex count, finite positions.
fn check_frames(path: &Path, frames: &[Vec<[f32; 3]>]) -> Result<(), ExportError> {
    let vertices = frames.first().map_or(0, |f| f.len());
    frames
        .iter()
        .try_for_each(|f| check_frame(path, f, vertices))
}

/// Accessors and views being added to a binary chunk.
struct Bin {
    bytes: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Bin {
    fn align(&mut self) {
        while !self.bytes.len().is_multiple_of(4) {
            self.bytes.push(0);
        }
    }
    fn view(&mut self, start: usize, target: Option<u32>) -> usize {
        let mut v =
            json!({"buffer": 0, "byteOffset": start, "byteLength": self.bytes.len() - start});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.views.push(v);
        self.views.len() - 1
    }
    /// A VEC3 float accessor (with the bounds POSITION needs); returns its index.
    fn vec3(&mut self, values: &[[f32; 3]]) -> usize {
        self.align();
        let start = self.bytes.len();
        push_f32s(&mut self.bytes, values.iter().flatten().copied());
        let v = self.view(start, Some(34962));
        let (lo, hi) = bounds(values);
        self.accessors.push(json!({"bufferView": v, "componentType": 5126, "count": values.len(), "type": "VEC3", "min": lo, "max": hi}));
        self.accessors.len() - 1
    }
    fn floats(&mut self, values: &[f32], kind: &str, target: Option<u32>, bounds: bool) -> usize {
        self.align();
        let start = self.bytes.len();
        push_f32s(&mut self.bytes, values.iter().copied());
        let v = self.view(start, target);
        let width = match kind {
            "VEC2" => 2,
            "VEC3" => 3,
            "VEC4" => 4,
            _ => 1,
        };
        let mut a = json!({"bufferView": v, "componentType": 5126, "count": values.len() / width, "type": kind});
        if bounds && !values.is_empty() {
            let lo = values.iter().copied().fold(f32::INFINITY, f32::min);
            let hi = values.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            a["min"] = json!([lo]);
            a["max"] = json!([hi]);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }
    /// Keyframe weights, one-hot: at keyframe k ≥ 1 target `first + k − 1` has weight 1, all
    /// others (of `targets`) 0. Stored sparse: zeros plus one 1.0 per later keyframe.
    fn one_hot_weights(&mut self, keys: usize, targets: usize, first: usize) -> usize {
        self.align();
        let start = self.bytes.len();
        for k in 1..keys {
            let at = (k * targets + first + k - 1) as u32;
            self.bytes.extend_from_slice(&at.to_le_bytes());
        }
        let indices = self.view(start, None);
        let start = self.bytes.len();
        push_f32s(&mut self.bytes, (1..keys).map(|_| 1.0));
        let values = self.view(start, None);
        self.accessors.push(json!({
            "componentType": 5126,
            "count": keys * targets,
            "type": "SCALAR",
            "sparse": {
                "count": keys - 1,
                "indices": {"bufferView": indices, "componentType": 5125},
                "values": {"bufferView": values}
            }
        }));
        self.accessors.len() - 1
    }
}

fn sub(a: &[[f32; 3]], b: &[[f32; 3]]) -> Vec<[f32; 3]> {
    a.iter()
        .zip(b)
        .map(|(p, r)| [p[0] - r[0], p[1] - r[1], p[2] - r[2]])
        .collect()
}

/// A triangle mesh of a body's shape: (positions, normals, indices), Y the axis of
/// cylinders and capsules.
fn body_mesh(shape: &BodyShape) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<u32>) {
    let (mut p, mut n, mut idx) = (Vec::new(), Vec::new(), Vec::new());
    if let BodyShape::Box { half_extents: e } = shape {
        for axis in 0..3 {
            for sign in [-1.0f32, 1.0] {
                let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                let base = p.len() as u32;
                for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                    let mut q = [0.0f32; 3];
                    q[axis] = sign * e[axis];
                    q[u] = a * e[u];
                    q[v] = b * e[v];
                    p.push(q);
                    let mut m = [0.0f32; 3];
                    m[axis] = sign;
                    n.push(m);
                }
                // Counter-clockwise seen from outside.
                if sign > 0.0 {
                    idx.extend([base, base + 1, base + 2, base, base + 2, base + 3]);
                } else {
                    idx.extend([base, base + 2, base + 1, base, base + 3, base + 2]);
                }
            }
        }
        return (p, n, idx);
    }
    // A profile (radius, height, normal radial, normal up) turned about Y.
    let arc = |centre: f32, r: f32, from: f32, to: f32, steps: usize| -> Vec<[f32; 4]> {
        (0..=steps)
            .map(|i| {
                let t = from + (to - from) * i as f32 / steps as f32;
                [r * t.cos(), centre + r * t.sin(), t.cos(), t.sin()]
            })
            .collect()
    };
    let half = std::f32::consts::FRAC_PI_2;
    let profile: Vec<[f32; 4]> = match *shape {
        BodyShape::Sphere { radius } => arc(0.0, radius, -half, half, 12),
        BodyShape::Capsule {
            radius,
            half_height,
        } => {
            let mut a = arc(-half_height, radius, -half, 0.0, 6);
            a.extend(arc(half_height, radius, 0.0, half, 6));
            a
        }
        BodyShape::Cylinder {
            radius,
            half_height,
        } => vec![
            [0.0, -half_height, 0.0, -1.0],
            [radius, -half_height, 0.0, -1.0],
            [radius, -half_height, 1.0, 0.0],
            [radius, half_height, 1.0, 0.0],
            [radius, half_height, 0.0, 1.0],
            [0.0, half_height, 0.0, 1.0],
        ],
        BodyShape::Box { .. } => unreachable!(),
    };
    let segments = 24;
    for q in &profile {
        for s in 0..=segments {
            let a = std::f32::consts::TAU * s as f32 / segments as f32;
            let (sin, cos) = a.sin_cos();
            p.push([q[0] * cos, q[1], -q[0] * sin]);
            n.push([q[2] * cos, q[3], -q[2] * sin]);
        }
    }
    let ring = segments + 1;
    let area = |a: u32, b: u32, c: u32| {
        let (a, b, c) = (p[a as usize], p[b as usize], p[c as usize]);
        let (u, v) = (
            [b[0] - a[0], b[1] - a[1], b[2] - a[2]],
            [c[0] - a[0], c[1] - a[1], c[2] - a[2]],
        );
        let x = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
    };
    for j in 0..profile.len() as u32 - 1 {
        for s in 0..segments as u32 {
            let (a, b) = (j * ring as u32 + s, j * ring as u32 + s + 1);
            let (c, d) = (a + ring as u32, b + ring as u32);
            for t in [[a, b, d], [a, d, c]] {
                if area(t[0], t[1], t[2]) > 1e-12 {
                    idx.extend(t);
                }
            }
        }
    }
    (p, n, idx)
}

/// Adds every body as a node with a mesh of its shape, animated (translation and rotation at
/// each keyframe `input`), to `gltf` (its `nodes` and `meshes`), returning the new nodes.
fn add_bodies(
    gltf: &mut Value,
    bin: &mut Bin,
    bodies: &[BodyTrack],
    input: usize,
    samplers: &mut Vec<Value>,
    channels: &mut Vec<Value>,
) -> Vec<usize> {
    let mut added = Vec::new();
    for b in bodies {
        let (p, n, idx) = body_mesh(&b.shape);
        let position = bin.vec3(&p);
        let normal = bin.vec3(&n);
        bin.align();
        let start = bin.bytes.len();
        for i in &idx {
            bin.bytes.extend_from_slice(&i.to_le_bytes());
        }
        let view = bin.view(start, Some(34963));
        bin.accessors.push(json!({"bufferView": view, "componentType": 5125, "count": idx.len(), "type": "SCALAR"}));
        let indices = bin.accessors.len() - 1;
        if gltf.get("meshes").is_none() {
            gltf["meshes"] = json!([]);
        }
        let meshes = gltf["meshes"].as_array_mut().unwrap();
        meshes.push(json!({"name": b.name, "primitives": [{"attributes": {"POSITION": position, "NORMAL": normal}, "indices": indices, "mode": 4}]}));
        let mesh = meshes.len() - 1;
        let t: Vec<f32> = b.translations.iter().flatten().copied().collect();
        let r: Vec<f32> = b.rotations.iter().flatten().copied().collect();
        let translation = bin.floats(&t, "VEC3", None, false);
        let rotation = bin.floats(&r, "VEC4", None, false);
        if gltf.get("nodes").is_none() {
            gltf["nodes"] = json!([]);
        }
        let nodes = gltf["nodes"].as_array_mut().unwrap();
        nodes.push(json!({"name": b.name, "mesh": mesh, "translation": b.translations[0], "rotation": b.rotations[0]}));
        let node = nodes.len() - 1;
        for (output, path) in [(translation, "translation"), (rotation, "rotation")] {
            samplers.push(json!({"input": input, "output": output, "interpolation": "LINEAR"}));
            channels.push(
                json!({"sampler": samplers.len() - 1, "target": {"node": node, "path": path}}),
            );
        }
        added.push(node);
    }
    added
}

fn write_glb(path: &Path, gltf: &Value, mut bin: Vec<u8>) -> Result<(), ExportError> {
    let mut text =
        serde_json::to_vec(gltf).map_err(|e| ExportError::format(path, e.to_string()))?;
    while text.len() % 4 != 0 {
        text.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + text.len() as u64 + 8 + bin.len() as u64;
    if total > GLB_LIMIT {
        return Err(ExportError::format(
            path,
            format!("{total} bytes, past GLB's 4 GiB limit: bake fewer frames or use PC2, MDD, MCC or USD"),
        ));
    }
    write_atomically(path, |w| {
        use std::io::Write;
        w.write_all(b"glTF")?;
        w.write_all(&2u32.to_le_bytes())?;
        w.write_all(&(total as u32).to_le_bytes())?;
        w.write_all(&(text.len() as u32).to_le_bytes())?;
        w.write_all(b"JSON")?;
        w.write_all(&text)?;
        w.write_all(&(bin.len() as u32).to_le_bytes())?;
        w.write_all(b"BIN\0")?;
        w.write_all(&bin)
    })
}

fn check_size(path: &Path, vertices: usize, frames: usize) -> Result<(), ExportError> {
    let size = 24 * vertices as u64 * frames as u64;
    if size > GLB_LIMIT {
        return Err(ExportError::format(
            path,
            format!("{frames} frames of {vertices} vertices need {size} bytes, past GLB's 4 GiB limit: bake fewer frames or use PC2, MDD, MCC or USD"),
        ));
    }
    Ok(())
}

/// Writes the cloth as a new GLB: `frames[0]` is the rest pose, `times[k]` the time of frame k
/// (s). Normals are recomputed per frame and animated with the positions.
pub fn write(
    path: &Path,
    mesh: &NewMesh,
    times: &[f32],
    frames: &[Vec<[f32; 3]>],
    bodies: &[BodyTrack],
) -> Result<(), ExportError> {
    let fail = |m: String| ExportError::format(path, m);
    let rest = frames
        .first()
        .ok_or_else(|| fail("a cache with no frames".into()))?;
    let vertices = rest.len();
    if times.len() != frames.len() {
        return Err(fail(format!(
            "{} times for {} frames",
            times.len(),
            frames.len()
        )));
    }
    check_size(path, vertices, frames.len())?;
    check_frames(path, frames)?;
    let mut bin = Bin {
        bytes: Vec::with_capacity(24 * vertices * frames.len()),
        views: Vec::new(),
        accessors: Vec::new(),
    };
    let position = bin.vec3(rest);
    let rest_normals = welded_vertex_normals(rest, mesh.faces, mesh.weld);
    let normal = bin.vec3(&rest_normals);
    let mut attributes = json!({"POSITION": position, "NORMAL": normal});
    if let Some(uv) = mesh.uvs {
        if uv.len() != vertices {
            return Err(fail(format!("{} UVs for {vertices} vertices", uv.len())));
        }
        let flat: Vec<f32> = uv.iter().flatten().copied().collect();
        attributes["TEXCOORD_0"] = json!(bin.floats(&flat, "VEC2", Some(34962), false));
    }
    // Triangles.
    bin.align();
    let start = bin.bytes.len();
    let mut triangles = 0;
    for f in mesh.faces {
        for k in 1..f.len().saturating_sub(1) {
            for i in [f[0], f[k], f[k + 1]] {
                if i as usize >= vertices {
                    return Err(fail(format!("a face uses vertex {i} of {vertices}")));
                }
                bin.bytes.extend_from_slice(&i.to_le_bytes());
            }
            triangles += 1;
        }
    }
    let v = bin.view(start, Some(34963));
    bin.accessors.push(
        json!({"bufferView": v, "componentType": 5125, "count": triangles * 3, "type": "SCALAR"}),
    );
    let indices = bin.accessors.len() - 1;
    // One target per later frame: its displacement (positions and normals) from rest.
    let mut target_list = Vec::new();
    for frame in &frames[1..] {
        let p = bin.vec3(&sub(frame, rest));
        let n = welded_vertex_normals(frame, mesh.faces, mesh.weld);
        let n = bin.vec3(&sub(&n, &rest_normals));
        target_list.push(json!({"POSITION": p, "NORMAL": n}));
    }
    let targets = target_list.len();
    let mut primitive = json!({"attributes": attributes, "indices": indices, "mode": 4});
    let mut gltf_mesh = json!({"name": mesh.name, "primitives": []});
    let (mut samplers, mut channels) = (Vec::new(), Vec::new());
    let animated = targets > 0 || (!bodies.is_empty() && frames.len() > 1);
    let input = animated.then(|| bin.floats(times, "SCALAR", None, true));
    if targets > 0 {
        primitive["targets"] = json!(target_list);
        gltf_mesh["weights"] = json!(vec![0.0; targets]);
        let output = bin.one_hot_weights(frames.len(), targets, 0);
        samplers.push(json!({"input": input, "output": output, "interpolation": "LINEAR"}));
        channels.push(json!({"sampler": 0, "target": {"node": 0, "path": "weights"}}));
    }
    gltf_mesh["primitives"] = json!([primitive]);
    let mut gltf = json!({
        "asset": {"version": "2.0", "generator": "weft"},
        "scene": 0,
        "nodes": [{"name": mesh.name, "mesh": 0}],
        "meshes": [gltf_mesh],
    });
    let mut roots = vec![0];
    if let Some(input) = input {
        roots.extend(add_bodies(
            &mut gltf,
            &mut bin,
            bodies,
            input,
            &mut samplers,
            &mut channels,
        ));
    }
    gltf["scenes"] = json!([{ "nodes": roots }]);
    if !channels.is_empty() {
        gltf["animations"] = json!([{
            "name": format!("{} cache", mesh.name),
            "samplers": samplers,
            "channels": channels,
        }]);
    }
    gltf["buffers"] = json!([{"byteLength": bin.bytes.len()}]);
    gltf["bufferViews"] = json!(bin.views);
    gltf["accessors"] = json!(bin.accessors);
    write_glb(path, &gltf, bin.bytes)
}

/// The MIME type glTF wants for an image file embedded in a GLB.
fn mime_type(uri: &str) -> Option<&'static str> {
    let lower = uri.to_ascii_lowercase();
    [
        (".png", "image/png"),
        (".jpg", "image/jpeg"),
        (".jpeg", "image/jpeg"),
        (".ktx2", "image/ktx2"),
        (".webp", "image/webp"),
    ]
    .into_iter()
    .find(|(e, _)| lower.ends_with(e))
    .map(|(_, m)| m)
}

/// Writes the user's glTF (`layout.source`) back as one GLB holding everything it had, with the
/// cloth animated: every buffer and external or embedded image goes into the binary chunk, each
/// cloth primitive gets one morph target per later frame (position and, where it had normals,
/// normal displacement, in the primitive's own space) after any targets it had, and a new
/// animation drives the cloth nodes' weights (replacing weight channels they had). `frames` are
/// in the importer's file order and space; `frames[0]` is the rest pose. `place`, if given, is
/// the column-major matrix of the output's up axis and scale, put above the scene's roots.
#[allow(clippy::too_many_arguments)]
pub fn write_into(
    path: &Path,
    layout: &GltfLayout,
    weld: &[u32],
    faces: &[Vec<u32>],
    times: &[f32],
    frames: &[Vec<[f32; 3]>],
    bodies: &[BodyTrack],
    place: Option<[f64; 16]>,
) -> Result<(), ExportError> {
    let fail = |m: String| ExportError::format(path, m);
    let source = &layout.source;
    let raw = weft_importers::gltf::read_raw(source).map_err(|e| fail(e.to_string()))?;
    let rest = frames
        .first()
        .ok_or_else(|| fail("a cache with no frames".into()))?;
    if times.len() != frames.len() {
        return Err(fail(format!(
            "{} times for {} frames",
            times.len(),
            frames.len()
        )));
    }
    check_size(path, rest.len(), frames.len())?;
    check_frames(path, frames)?;
    let mut gltf = raw.json;
    for compressed in ["KHR_draco_mesh_compression", "EXT_meshopt_compression"] {
        if gltf["extensionsRequired"]
            .as_array()
            .is_some_and(|r| r.iter().any(|e| e == compressed))
        {
            return Err(fail(format!(
                "{} uses {compressed}; weft cannot write compressed meshes back: export it uncompressed",
                source.display()
            )));
        }
    }
    // All buffers, then the images kept beside the file or as data URIs, into one binary chunk.
    let mut bin = Bin {
        bytes: Vec::new(),
        views: Vec::new(),
        accessors: Vec::new(),
    };
    let mut offsets = Vec::new();
    for b in &raw.buffers {
        while !bin.bytes.len().is_multiple_of(16) {
            bin.bytes.push(0);
        }
        offsets.push(bin.bytes.len());
        bin.bytes.extend_from_slice(b);
    }
    let mut views: Vec<Value> = gltf["bufferViews"].as_array().cloned().unwrap_or_default();
    for v in &mut views {
        let b = v["buffer"].as_u64().unwrap_or(0) as usize;
        let offset = v["byteOffset"].as_u64().unwrap_or(0) as usize + offsets[b];
        v["buffer"] = json!(0);
        v["byteOffset"] = json!(offset);
    }
    bin.views = views;
    bin.accessors = gltf["accessors"].as_array().cloned().unwrap_or_default();
    if let Some(images) = gltf.get_mut("images").and_then(Value::as_array_mut) {
        for (i, image) in images.iter_mut().enumerate() {
            let Some(uri) = image["uri"].as_str().map(str::to_string) else {
                continue;
            };
            let (bytes, mime) = if let Some(rest) = uri.strip_prefix("data:") {
                let (mime, payload) = rest.split_once(";base64,").ok_or_else(|| {
                    fail(format!("image {i}: only base64 data URIs are supported"))
                })?;
                let bytes = base64::engine::general_purpose::STANDARD
                    .decode(payload)
                    .map_err(|e| fail(format!("image {i}: bad base64 data: {e}")))?;
                (bytes, mime.to_string())
            } else {
                let file = source.parent().unwrap_or(Path::new(".")).join(&uri);
                let bytes = std::fs::read(&file)
                    .map_err(|e| fail(format!("image {i}: {}: {e}", file.display())))?;
                let mime = image["mimeType"]
                    .as_str()
                    .or_else(|| mime_type(&uri))
                    .ok_or_else(|| fail(format!("image {i}: no MIME type for `{uri}`")))?;
                (bytes, mime.to_string())
            };
            bin.align();
            let start = bin.bytes.len();
            bin.bytes.extend_from_slice(&bytes);
            let view = bin.view(start, None);
            let object = image.as_object_mut().unwrap();
            object.remove("uri");
            object.insert("bufferView".into(), json!(view));
            object.insert("mimeType".into(), json!(mime));
        }
    }
    // A mesh used by two cloth nodes is copied, so that each node's cloth moves on its own.
    let mut mesh_of_node: std::collections::BTreeMap<usize, usize> = Default::default();
    let mut taken = std::collections::BTreeSet::new();
    for part in &layout.parts {
        if mesh_of_node.contains_key(&part.node) {
            continue;
        }
        let mesh = if taken.insert(part.mesh) {
            part.mesh
        } else {
            let meshes = gltf["meshes"]
                .as_array_mut()
                .ok_or_else(|| fail("no meshes".into()))?;
            let copy = meshes[part.mesh].clone();
            meshes.push(copy);
            let index = meshes.len() - 1;
            gltf["nodes"][part.node]["mesh"] = json!(index);
            index
        };
        mesh_of_node.insert(part.node, mesh);
    }
    // Targets: per cloth primitive and later frame, displacement in the primitive's space.
    let later = frames.len() - 1;
    let normals: Vec<Vec<[f32; 3]>> = if layout.parts.iter().any(|p| p.normals.is_some()) {
        frames
            .iter()
            .map(|f| welded_vertex_normals(f, faces, Some(weld)))
            .collect()
    } else {
        Vec::new()
    };
    for part in &layout.parts {
        let world = nalgebra::Matrix4::from_column_slice(&part.world);
        let linear = world.fixed_view::<3, 3>(0, 0).into_owned();
        let inverse = linear
            .try_inverse()
            .ok_or_else(|| fail(format!("node {}: its transform is singular", part.node)))?;
        let to_local = |v: [f32; 3], m: &nalgebra::Matrix3<f64>| {
            let l = m * nalgebra::Vector3::new(v[0] as f64, v[1] as f64, v[2] as f64);
            [l.x as f32, l.y as f32, l.z as f32]
        };
        let range = part.first as usize..(part.first + part.count) as usize;
        let transpose = linear.transpose();
        let local_normal = |n: [f32; 3]| {
            let l = to_local(n, &transpose);
            let len = (l[0] * l[0] + l[1] * l[1] + l[2] * l[2]).sqrt().max(1e-30);
            [l[0] / len, l[1] / len, l[2] / len]
        };
        let mut added = Vec::with_capacity(later);
        for k in 1..frames.len() {
            let d: Vec<[f32; 3]> = sub(&frames[k][range.clone()], &rest[range.clone()])
                .into_iter()
                .map(|d| to_local(d, &inverse))
                .collect();
            let mut target = json!({"POSITION": bin.vec3(&d)});
            if part.normals.is_some() && part.targets == 0 {
                // The authored normal plus how far the recomputed normal turned since rest.
                let dn: Vec<[f32; 3]> = range
                    .clone()
                    .map(|v| {
                        let (a, b) = (local_normal(normals[k][v]), local_normal(normals[0][v]));
                        [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
                    })
                    .collect();
                target["NORMAL"] = json!(bin.vec3(&dn));
            }
            added.push(target);
        }
        let mesh = mesh_of_node[&part.node];
        let primitive = &mut gltf["meshes"][mesh]["primitives"][part.primitive];
        match primitive.get_mut("targets").and_then(Value::as_array_mut) {
            Some(t) => t.extend(added),
            None => primitive["targets"] = json!(added),
        }
    }
    // Default weights and the animation.
    let input = bin.floats(times, "SCALAR", None, true);
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    let mut done = std::collections::BTreeSet::new();
    for part in &layout.parts {
        if !done.insert(part.node) {
            continue;
        }
        let mesh = mesh_of_node[&part.node];
        let m = &mut gltf["meshes"][mesh];
        let mut weights: Vec<Value> = m["weights"]
            .as_array()
            .cloned()
            .unwrap_or_else(|| vec![json!(0.0); part.targets]);
        weights.extend((0..later).map(|_| json!(0.0)));
        let total = weights.len();
        m["weights"] = json!(weights);
        let node = &mut gltf["nodes"][part.node];
        if let Some(w) = node.get_mut("weights").and_then(Value::as_array_mut) {
            w.extend((0..later).map(|_| json!(0.0)));
        }
        if later > 0 {
            let output = bin.one_hot_weights(frames.len(), total, part.targets);
            samplers.push(json!({"input": input, "output": output, "interpolation": "LINEAR"}));
            channels.push(json!({"sampler": samplers.len() - 1, "target": {"node": part.node, "path": "weights"}}));
        }
    }
    if let Some(animations) = gltf.get_mut("animations").and_then(Value::as_array_mut) {
        for a in animations.iter_mut() {
            if let Some(c) = a["channels"].as_array_mut() {
                c.retain(|c| {
                    !(c["target"]["path"] == "weights"
                        && c["target"]["node"]
                            .as_u64()
                            .is_some_and(|n| done.contains(&(n as usize))))
                });
            }
        }
        animations.retain(|a| a["channels"].as_array().is_some_and(|c| !c.is_empty()));
    }
    if frames.len() > 1 && !bodies.is_empty() {
        let added = add_bodies(
            &mut gltf,
            &mut bin,
            bodies,
            input,
            &mut samplers,
            &mut channels,
        );
        let scene = gltf["scene"].as_u64().unwrap_or(0) as usize;
        if let Some(roots) = gltf["scenes"][scene]["nodes"].as_array_mut() {
            roots.extend(added.into_iter().map(|n| json!(n)));
        }
    }
    if !channels.is_empty() {
        let animation =
            json!({"name": "weft cloth cache", "samplers": samplers, "channels": channels});
        match gltf.get_mut("animations").and_then(Value::as_array_mut) {
            Some(a) => a.push(animation),
            None => gltf["animations"] = json!([animation]),
        }
    }
    if gltf["animations"].as_array().is_some_and(|a| a.is_empty()) {
        gltf.as_object_mut().unwrap().remove("animations");
    }
    // The output's up axis and scale, as a root above the scene's own roots.
    if let Some(m) = place {
        let scene = gltf["scene"].as_u64().unwrap_or(0) as usize;
        let roots = gltf["scenes"][scene]["nodes"].clone();
        let nodes = gltf["nodes"]
            .as_array_mut()
            .ok_or_else(|| fail("no nodes".into()))?;
        nodes.push(json!({"name": "weft up axis and scale", "matrix": m, "children": roots}));
        gltf["scenes"][scene]["nodes"] = json!([nodes.len() - 1]);
    }
    gltf["bufferViews"] = json!(bin.views);
    gltf["accessors"] = json!(bin.accessors);
    gltf["buffers"] = json!([{"byteLength": bin.bytes.len()}]);
    let generator = gltf["asset"]["generator"]
        .as_str()
        .map_or("weft".to_string(), |g| {
            format!("weft (cloth baked into a file from {g})")
        });
    gltf["asset"]["generator"] = json!(generator);
    write_glb(path, &gltf, bin.bytes)
}

/// One texture coordinate per vertex (glTF's v-down convention), if every corner of a vertex
/// uses the same one: a glTF vertex has one, and splitting vertices would change the cache's
/// vertex order.
fn vertex_texcoords(
    layout: &ObjLayout,
    vertices: usize,
    faces: &[Vec<u32>],
) -> Option<Vec<[f32; 2]>> {
    let mut of: Vec<Option<u32>> = vec![None; vertices];
    for (face, corners) in faces.iter().zip(&layout.face_texcoords) {
        for (&v, t) in face.iter().zip(corners) {
            let t = (*t)?;
            match of[v as usize] {
                None => of[v as usize] = Some(t),
                Some(u) if layout.texcoords[u as usize] != layout.texcoords[t as usize] => {
                    return None
                }
                _ => {}
            }
        }
    }
    of.into_iter()
        .map(|t| {
            let uv = layout.texcoords[t? as usize];
            Some([uv[0] as f32, 1.0 - uv[1] as f32])
        })
        .collect()
}

/// The glTF cache of one cloth. glTF sizes its targets in its JSON, so the frames are held until
/// `finish` writes the file: into the input glTF (its own space, the placement on a root node)
/// where the cloth came from one, else a new GLB (positions placed like every other format's).
pub struct GltfWriter {
    path: PathBuf,
    name: String,
    vertices: usize,
    faces: Vec<Vec<u32>>,
    weld: Option<Vec<u32>>,
    uvs: Option<Vec<[f32; 2]>>,
    layout: Option<GltfLayout>,
    placement: Placement,
    times: Vec<f32>,
    frames: Vec<Vec<[f32; 3]>>,
}

impl GltfWriter {
    pub fn create(path: &Path, header: &CacheHeader) -> Result<Self, ExportError> {
        let faces = header.faces_for(path, "a glTF cache")?;
        let uvs = header
            .obj
            .and_then(|l| vertex_texcoords(l, header.vertices, faces));
        Ok(GltfWriter {
            path: path.to_path_buf(),
            name: header.name.to_string(),
            vertices: header.vertices,
            faces: faces.to_vec(),
            weld: header.weld.map(|w| w.to_vec()),
            uvs,
            layout: header.gltf.cloned(),
            placement: header.placement,
            times: Vec::new(),
            frames: Vec::new(),
        })
    }
}

impl CacheWriter for GltfWriter {
    fn files(&self) -> Vec<PathBuf> {
        vec![self.path.clone()]
    }

    fn write_frame(&mut self, sample: Sample, positions: &[[f32; 3]]) -> Result<(), ExportError> {
        check_frame(&self.path, positions, self.vertices)?;
        check_size(&self.path, self.vertices, self.frames.len() + 1)?;
        let frame = match self.layout {
            Some(_) => positions.to_vec(),
            None => positions.iter().map(|&p| self.placement.place(p)).collect(),
        };
        self.frames.push(frame);
        self.times.push(sample.time);
        Ok(())
    }

    fn finish(self: Box<Self>, bodies: &[BodyTrack]) -> Result<(), ExportError> {
        let g = *self;
        match &g.layout {
            Some(layout) => write_into(
                &g.path,
                layout,
                &g.weld
                    .clone()
                    .unwrap_or_else(|| (0..g.vertices as u32).collect()),
                &g.faces,
                &g.times,
                &g.frames,
                bodies,
                g.placement.matrix(),
            ),
            None => {
                let placed: Vec<BodyTrack> =
                    bodies.iter().map(|b| b.placed(&g.placement)).collect();
                let mesh = NewMesh {
                    name: &g.name,
                    faces: &g.faces,
                    weld: g.weld.as_deref(),
                    uvs: g.uvs.as_deref(),
                };
                write(&g.path, &mesh, &g.times, &g.frames, &placed)
            }
        }
    }
}

/// Keyframe times, s, and the positions at each.
pub type MorphAnimation = (Vec<f32>, Vec<Vec<[f32; 3]>>);

/// A morph-target animation as weft writes it (`weft_exporters::gltf`, into a new file or the
/// user's own), read back as frames in the importer's vertex order: every mesh node's primitives,
/// positions plus targets weighted at each keyframe by the channel driving that node's weights,
/// through the node's world transform. Where some nodes are animated, only those are read (the
/// cloth, not the table beside it); else every mesh node at rest. Returns (times, frames).
pub fn read_morph_animation(path: &Path) -> Result<MorphAnimation, ExportError> {
    let fail = |message: String| ExportError::format(path, message);
    let (document, buffers) = weft_importers::gltf::read_document(path).map_err(|e| match e {
        weft_importers::ImportError::Io { source, .. } => ExportError::io(path, source),
        e => fail(e.to_string()),
    })?;
    let data = |b: gltf::Buffer| Some(&buffers[b.index()][..]);
    // The weights channel of each node, and the keyframe times they share.
    let mut times: Option<Vec<f32>> = None;
    let mut weights_of = std::collections::BTreeMap::<usize, Vec<f32>>::new();
    for animation in document.animations() {
        for channel in animation.channels() {
            if channel.target().property() != gltf::animation::Property::MorphTargetWeights {
                continue;
            }
            let r = channel.reader(data);
            let input: Vec<f32> = r
                .read_inputs()
                .ok_or_else(|| fail("a weights channel without keyframe times".into()))?
                .collect();
            let w: Vec<f32> = match r.read_outputs() {
                Some(gltf::animation::util::ReadOutputs::MorphTargetWeights(w)) => {
                    w.into_f32().collect()
                }
                _ => return Err(fail("a weights channel without weights".into())),
            };
            match &times {
                Some(t) if *t != input => {
                    return Err(fail(format!(
                        "animation {}: weights channels with different keyframe times",
                        animation.index()
                    )))
                }
                _ => times = Some(input),
            }
            weights_of
                .entry(channel.target().node().index())
                .or_insert(w);
        }
    }
    let times = times.unwrap_or_else(|| vec![0.0]);
    let mut frames: Vec<Vec<[f32; 3]>> = vec![Vec::new(); times.len()];
    for (node, world) in weft_importers::gltf::mesh_nodes(&document) {
        // With an animation, the animated nodes are the cache (a table beside the cloth is not).
        if !weights_of.is_empty() && !weights_of.contains_key(&node.index()) {
            continue;
        }
        let mesh = node.mesh().unwrap();
        let weights = weights_of.get(&node.index());
        for prim in mesh.primitives() {
            let reader = prim.reader(data);
            let rest: Vec<[f32; 3]> = reader
                .read_positions()
                .ok_or_else(|| fail(format!("mesh {}: no POSITION", mesh.index())))?
                .collect();
            let targets: Vec<Vec<[f32; 3]>> = reader
                .read_morph_targets()
                .map(|(p, _, _)| p.map(|p| p.collect()).unwrap_or_default())
                .collect();
            let t = targets.len();
            if let Some(w) = weights {
                if w.len() != times.len() * t {
                    return Err(fail(format!(
                        "node {}: {} weights for {} keyframes of {t} targets",
                        node.index(),
                        w.len(),
                        times.len()
                    )));
                }
            }
            for (k, frame) in frames.iter_mut().enumerate() {
                let w = weights.map(|w| &w[k * t..(k + 1) * t]);
                for (v, r) in rest.iter().enumerate() {
                    let mut p = *r;
                    if let Some(w) = w {
                        for (j, target) in targets.iter().enumerate() {
                            if w[j] != 0.0 && !target.is_empty() {
                                for c in 0..3 {
                                    p[c] += w[j] * target[v][c];
                                }
                            }
                        }
                    }
                    let q = world
                        .transform_point(&nalgebra::Point3::new(p[0], p[1], p[2]).cast::<f64>());
                    frame.push([q.x as f32, q.y as f32, q.z as f32]);
                }
            }
        }
    }
    Ok((times, frames))
}
