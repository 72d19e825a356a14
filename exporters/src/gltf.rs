//! glTF 2.0 binary (`.glb`) with the cloth animated by morph targets: the rest pose is the mesh,
//! every later frame a target holding its displacement from rest, and one animation drives the
//! target weights (frame k's target at weight 1 at time t_k, linear between frames, so a viewer
//! plays the cache back exactly at the frames and interpolated between them). The weights are a
//! sparse accessor (8 bytes a frame; dense they would grow as frames²: 4 MB for 1000 frames), so
//! the size is that of the positions: frames × vertices × 12 bytes.

use std::path::Path;

use serde_json::json;

use crate::{write_atomically, ExportError};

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

/// Writes `name` as a GLB: `frames[0]` is the rest pose, `times[k]` the time of frame k (s),
/// `faces` polygons of vertex indices (fanned into triangles).
pub fn write(
    path: &Path,
    name: &str,
    faces: &[Vec<u32>],
    times: &[f32],
    frames: &[Vec<[f32; 3]>],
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
    let targets = frames.len() - 1;
    let size = 12 * vertices as u64 * frames.len() as u64
        + 12 * frames.len() as u64
        + 12 * faces.len() as u64 * 3;
    if size > GLB_LIMIT {
        return Err(fail(format!(
            "{} frames of {vertices} vertices need {size} bytes, past GLB's 4 GiB limit: bake fewer frames or use PC2, MDD or USD",
            frames.len()
        )));
    }
    if let Some(bad) = frames
        .iter()
        .flatten()
        .position(|p| p.iter().any(|c| !c.is_finite()))
    {
        return Err(fail(format!(
            "refusing to write a non-finite position (value {bad})"
        )));
    }
    let mut bin: Vec<u8> = Vec::with_capacity(size as usize);
    let mut views = Vec::new();
    let mut accessors = Vec::new();
    let mut view = |bin: &mut Vec<u8>, start: usize, target: Option<u32>| {
        let mut v = json!({"buffer": 0, "byteOffset": start, "byteLength": bin.len() - start});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        views.push(v);
        views.len() - 1
    };
    // Rest positions.
    let start = bin.len();
    push_f32s(&mut bin, rest.iter().flatten().copied());
    let v = view(&mut bin, start, Some(34962));
    let (lo, hi) = bounds(rest);
    accessors.push(json!({"bufferView": v, "componentType": 5126, "count": vertices, "type": "VEC3", "min": lo, "max": hi}));
    // Triangles.
    let start = bin.len();
    let mut triangles = 0;
    for f in faces {
        for k in 1..f.len().saturating_sub(1) {
            for i in [f[0], f[k], f[k + 1]] {
                if i as usize >= vertices {
                    return Err(fail(format!("a face uses vertex {i} of {vertices}")));
                }
                bin.extend_from_slice(&i.to_le_bytes());
            }
            triangles += 1;
        }
    }
    let v = view(&mut bin, start, Some(34963));
    accessors.push(
        json!({"bufferView": v, "componentType": 5125, "count": triangles * 3, "type": "SCALAR"}),
    );
    // One target per later frame: its displacement from rest.
    let mut target_list = Vec::new();
    for frame in &frames[1..] {
        let start = bin.len();
        let d: Vec<[f32; 3]> = frame
            .iter()
            .zip(rest)
            .map(|(p, r)| [p[0] - r[0], p[1] - r[1], p[2] - r[2]])
            .collect();
        push_f32s(&mut bin, d.iter().flatten().copied());
        let v = view(&mut bin, start, Some(34962));
        let (lo, hi) = bounds(&d);
        accessors.push(json!({"bufferView": v, "componentType": 5126, "count": vertices, "type": "VEC3", "min": lo, "max": hi}));
        target_list.push(json!({"POSITION": accessors.len() - 1}));
    }
    let mut primitive = json!({"attributes": {"POSITION": 0}, "indices": 1, "mode": 4});
    let mut mesh = json!({"name": name, "primitives": []});
    let mut animations = json!([]);
    if targets > 0 {
        primitive["targets"] = json!(target_list);
        mesh["weights"] = json!(vec![0.0; targets]);
        // Keyframe times and one-hot weights: frame k (k ≥ 1) is target k − 1 at weight 1.
        let start = bin.len();
        push_f32s(&mut bin, times.iter().copied());
        let v = view(&mut bin, start, None);
        let (t0, t1) = (times[0], times[times.len() - 1]);
        accessors.push(json!({"bufferView": v, "componentType": 5126, "count": times.len(), "type": "SCALAR", "min": [t0], "max": [t1]}));
        let input = accessors.len() - 1;
        // The weights are one-hot: stored sparse (zeros, plus one 1.0 per later frame at index
        // k·targets + k − 1), which keeps them at 8 bytes a frame instead of 4 × targets.
        let start = bin.len();
        for k in 1..frames.len() {
            bin.extend_from_slice(&((k * targets + k - 1) as u32).to_le_bytes());
        }
        let indices = view(&mut bin, start, None);
        let start = bin.len();
        push_f32s(&mut bin, (1..frames.len()).map(|_| 1.0));
        let values = view(&mut bin, start, None);
        accessors.push(json!({
            "componentType": 5126,
            "count": frames.len() * targets,
            "type": "SCALAR",
            "sparse": {
                "count": targets,
                "indices": {"bufferView": indices, "componentType": 5125},
                "values": {"bufferView": values}
            }
        }));
        let output = accessors.len() - 1;
        animations = json!([{
            "name": format!("{name} cache"),
            "samplers": [{"input": input, "output": output, "interpolation": "LINEAR"}],
            "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]
        }]);
    }
    mesh["primitives"] = json!([primitive]);
    let gltf = json!({
        "asset": {"version": "2.0", "generator": "weft"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": name, "mesh": 0}],
        "meshes": [mesh],
        "animations": animations,
        "buffers": [{"byteLength": bin.len()}],
        "bufferViews": views,
        "accessors": accessors,
    });
    let mut text = serde_json::to_vec(&gltf).map_err(|e| fail(e.to_string()))?;
    while text.len() % 4 != 0 {
        text.push(b' ');
    }
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let total = 12 + 8 + text.len() + 8 + bin.len();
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
