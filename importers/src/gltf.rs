//! glTF 2.0 reader (`.gltf` with external or embedded buffers, and `.glb`).
//!
//! Every triangle primitive of every mesh node in the default scene (else the first) is read in
//! node order, its positions put through the node's world transform. The file's vertex order is
//! the primitives' vertices one after another, in that order; caches are written in it. Node names
//! and mesh names become vertex groups for pinning. Buffers, views and accessors are checked
//! against their sizes before anything is read, so a truncated file is an error, not a panic.

use std::collections::BTreeMap;
use std::path::Path;

use base64::Engine;
use gltf::mesh::Mode;
use nalgebra::{Matrix4, Point3};

use crate::{check_for, weld, GltfLayout, GltfPart, ImportError, ImportedMesh, Role};

/// Where in the file a primitive is, for messages.
fn primitive_name(mesh: &gltf::Mesh, p: usize) -> String {
    match mesh.name() {
        Some(n) => format!("mesh {} (\"{n}\"), primitive {p}", mesh.index()),
        None => format!("mesh {}, primitive {p}", mesh.index()),
    }
}

/// Reads only the mesh nodes named in `nodes` (by node or mesh name; all if empty), for `role`:
/// the cloth of a scene that also holds a table, a character, a camera (a collider may be any
/// triangles).
pub fn load_nodes_as(
    path: &Path,
    nodes: &[String],
    role: Role,
) -> Result<ImportedMesh, ImportError> {
    let bytes = std::fs::read(path).map_err(|source| ImportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_nodes(path, &bytes, nodes, role)
}

pub fn parse(path: &Path, bytes: &[u8]) -> Result<ImportedMesh, ImportError> {
    parse_nodes(path, bytes, &[], Role::Cloth)
}

fn parse_nodes(
    path: &Path,
    bytes: &[u8],
    wanted: &[String],
    role: Role,
) -> Result<ImportedMesh, ImportError> {
    let fail = |message: String| ImportError::Gltf {
        path: path.to_path_buf(),
        message,
    };
    let gltf = from_slice(bytes).map_err(fail)?;
    let buffers = load_buffers(path, &gltf).map_err(fail)?;
    check_accessors(&gltf.document, &buffers).map_err(fail)?;
    check_attribute_types(&gltf.document).map_err(fail)?;

    let mut positions: Vec<[f64; 3]> = Vec::new();
    let mut uvs: Vec<[f64; 2]> = Vec::new();
    let mut all_uvs = true;
    let mut faces: Vec<Vec<u32>> = Vec::new();
    let mut groups: BTreeMap<String, Vec<u32>> = BTreeMap::new();
    // (first face, first vertex, name) of each primitive, to name the element of a mesh issue.
    let mut primitives: Vec<(usize, u32, String)> = Vec::new();
    let doc = &gltf.document;
    let mut parts = Vec::new();
    let all = mesh_nodes(doc);
    let named = |n: &gltf::Node, name: &String| {
        n.name() == Some(name.as_str()) || n.mesh().and_then(|m| m.name()) == Some(name.as_str())
    };
    if let Some(missing) = wanted
        .iter()
        .find(|w| !all.iter().any(|(n, _)| named(n, w)))
    {
        let names: Vec<&str> = all.iter().filter_map(|(n, _)| n.name()).collect();
        return Err(fail(format!(
            "no mesh node or mesh named `{missing}` in the scene (mesh nodes: {})",
            if names.is_empty() {
                "none named".to_string()
            } else {
                names.join(", ")
            }
        )));
    }
    for (node, world) in all {
        if !wanted.is_empty() && !wanted.iter().any(|w| named(&node, w)) {
            continue;
        }
        let Some(mesh) = node.mesh() else { continue };
        let first_of_node = positions.len() as u32;
        for (p, prim) in mesh.primitives().enumerate() {
            let here = primitive_name(&mesh, p);
            if prim.mode() != Mode::Triangles {
                return Err(fail(format!(
                    "{here}: mode {:?} is not supported (cloth needs triangles)",
                    prim.mode()
                )));
            }
            // glTF: every primitive of a mesh has the same number of morph targets (the mesh's
            // weights drive them all); the cloth's frames are appended after them.
            let (first_targets, these) = (
                mesh.primitives()
                    .next()
                    .map_or(0, |q| q.morph_targets().len()),
                prim.morph_targets().len(),
            );
            if these != first_targets {
                return Err(fail(format!(
                    "{here}: has {these} morph targets, but the mesh's first primitive has {first_targets} (glTF requires the same number in every primitive of a mesh)"
                )));
            }
            let reader = prim.reader(|b| Some(&buffers[b.index()][..]));
            let base = positions.len() as u32;
            primitives.push((faces.len(), base, here.clone()));
            let read = reader
                .read_positions()
                .ok_or_else(|| fail(format!("{here}: has no POSITION attribute")))?;
            for (k, p) in read.enumerate() {
                let q = world.transform_point(&Point3::new(p[0], p[1], p[2]).cast::<f64>());
                if !q.iter().all(|c| c.is_finite()) {
                    return Err(fail(format!(
                        "{here}: vertex {k} has a coordinate that is not finite"
                    )));
                }
                positions.push([q.x, q.y, q.z]);
            }
            let count = positions.len() as u32 - base;
            let normals: Option<Vec<[f32; 3]>> = reader.read_normals().map(|n| n.collect());
            if normals.as_ref().is_some_and(|n| n.len() != count as usize) {
                return Err(fail(format!(
                    "{here}: NORMAL and POSITION have different counts"
                )));
            }
            parts.push(GltfPart {
                node: node.index(),
                mesh: mesh.index(),
                primitive: p,
                first: base,
                count,
                world: world.as_slice().try_into().unwrap(),
                normals,
                targets: prim.morph_targets().len(),
            });
            match reader.read_tex_coords(0) {
                Some(t) => uvs.extend(t.into_f32().map(|t| [t[0] as f64, 1.0 - t[1] as f64])),
                None => all_uvs = false,
            }
            let indices: Vec<u32> = match reader.read_indices() {
                Some(i) => i.into_u32().collect(),
                None => (0..count).collect(),
            };
            if !indices.len().is_multiple_of(3) {
                return Err(fail(format!(
                    "{here}: {} indices do not make whole triangles",
                    indices.len()
                )));
            }
            for (t, tri) in indices.chunks(3).enumerate() {
                if let Some(bad) = tri.iter().find(|&&i| i >= count) {
                    return Err(fail(format!(
                        "{here}: triangle {t} uses vertex {bad}, but the primitive has {count}"
                    )));
                }
                faces.push(tri.iter().map(|i| base + i).collect());
            }
        }
        let range: Vec<u32> = (first_of_node..positions.len() as u32).collect();
        for name in [node.name(), mesh.name()].into_iter().flatten() {
            groups.entry(name.to_string()).or_default().extend(&range);
        }
    }
    if positions.is_empty() {
        return Err(fail("the scene has no mesh with triangles".into()));
    }
    let uvs = (all_uvs && uvs.len() == positions.len()).then_some(uvs);
    let layout_uvs = uvs.clone();
    let mut imported = weld(&positions, uvs, faces, groups);
    imported.gltf_layout = Some(GltfLayout {
        source: path.to_path_buf(),
        parts,
        uvs: layout_uvs,
    });
    check_for(&mut imported, role).map_err(|issue| {
        let at = |face: usize| {
            let p = primitives.partition_point(|q| q.0 <= face) - 1;
            format!("{}, triangle {}", primitives[p].2, face - primitives[p].0)
        };
        match issue.triangle() {
            Some(t) => fail(format!(
                "{}: {issue}",
                at(imported.triangle_face[t] as usize)
            )),
            None => fail(issue.to_string()),
        }
    })?;
    Ok(imported)
}

/// The mesh nodes of the default scene (else the first), depth first in file order, each with
/// its world transform: the order in which the file's vertices are numbered.
pub fn mesh_nodes(doc: &gltf::Document) -> Vec<(gltf::Node<'_>, Matrix4<f64>)> {
    let scene = doc.default_scene().or_else(|| doc.scenes().next());
    let mut stack: Vec<(gltf::Node, Matrix4<f64>)> = match scene {
        Some(s) => s.nodes().map(|n| (n, Matrix4::identity())).collect(),
        None => Vec::new(),
    };
    stack.reverse();
    let mut out = Vec::new();
    while let Some((node, parent)) = stack.pop() {
        let world = parent * Matrix4::from(node.transform().matrix()).cast::<f64>();
        let mut children: Vec<_> = node.children().map(|c| (c, world)).collect();
        children.reverse();
        stack.extend(children);
        if node.mesh().is_some() {
            out.push((node, world));
        }
    }
    out
}

/// A glTF file as it is: its JSON, untouched, and the bytes of each of its buffers (for writing
/// the file back with the cloth animated).
pub struct RawGltf {
    pub json: serde_json::Value,
    pub buffers: Vec<Vec<u8>>,
}

/// A glTF file's bytes, document and buffers.
type Opened = (Vec<u8>, gltf::Gltf, Vec<Vec<u8>>);

/// A glTF file read whole: its bytes, its document and its buffers (checked against their views
/// and accessors).
fn open(path: &Path) -> Result<Opened, ImportError> {
    let fail = |message: String| ImportError::Gltf {
        path: path.to_path_buf(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|source| ImportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let gltf = from_slice(&bytes).map_err(fail)?;
    let buffers = load_buffers(path, &gltf).map_err(fail)?;
    check_accessors(&gltf.document, &buffers).map_err(fail)?;
    check_attribute_types(&gltf.document).map_err(fail)?;
    Ok((bytes, gltf, buffers))
}

/// A glTF file's document and the bytes of its buffers, checked as the importer checks them
/// (for reading a cache back from it).
pub fn read_document(path: &Path) -> Result<(gltf::Document, Vec<Vec<u8>>), ImportError> {
    let (_, gltf, buffers) = open(path)?;
    Ok((gltf.document, buffers))
}

pub fn read_raw(path: &Path) -> Result<RawGltf, ImportError> {
    let fail = |message: String| ImportError::Gltf {
        path: path.to_path_buf(),
        message,
    };
    let (bytes, _, buffers) = open(path)?;
    let text: Vec<u8> = if bytes.starts_with(b"glTF") {
        gltf::Glb::from_slice(&bytes)
            .map_err(|e| fail(e.to_string()))?
            .json
            .into_owned()
    } else {
        bytes
    };
    let json = serde_json::from_slice(&text).map_err(|e| fail(e.to_string()))?;
    Ok(RawGltf { json, buffers })
}

/// The bytes of every buffer: the GLB's binary chunk, a base64 data URI, or a file beside the glTF.
fn load_buffers(path: &Path, gltf: &gltf::Gltf) -> Result<Vec<Vec<u8>>, String> {
    let mut out = Vec::new();
    for b in gltf.document.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => gltf.blob.clone().ok_or_else(|| {
                format!(
                    "buffer {} refers to a GLB binary chunk that is missing",
                    b.index()
                )
            })?,
            gltf::buffer::Source::Uri(uri) => {
                if let Some(rest) = uri.strip_prefix("data:") {
                    let (_, payload) = rest.split_once(";base64,").ok_or_else(|| {
                        format!("buffer {}: only base64 data URIs are supported", b.index())
                    })?;
                    base64::engine::general_purpose::STANDARD
                        .decode(payload)
                        .map_err(|e| format!("buffer {}: bad base64 data: {e}", b.index()))?
                } else {
                    // Only the declared length, from a regular file that holds it: a URI naming
                    // a device (/dev/zero) or a byteLength past the file reads nothing.
                    let file = path.parent().unwrap_or(Path::new(".")).join(uri);
                    let at = |e: std::io::Error| {
                        format!("buffer {}: {}: {e}", b.index(), file.display())
                    };
                    let meta = std::fs::metadata(&file).map_err(at)?;
                    if !meta.is_file() || meta.len() < b.length() as u64 {
                        return Err(format!(
                            "buffer {}: {} is not a file of at least {} bytes (its byteLength)",
                            b.index(),
                            file.display(),
                            b.length()
                        ));
                    }
                    let mut data = Vec::with_capacity(b.length());
                    std::io::Read::read_to_end(
                        &mut std::io::Read::take(
                            std::fs::File::open(&file).map_err(at)?,
                            b.length() as u64,
                        ),
                        &mut data,
                    )
                    .map_err(at)?;
                    data
                }
            }
        };
        if data.len() < b.length() {
            return Err(format!(
                "buffer {} is truncated: {} bytes of {}",
                b.index(),
                data.len(),
                b.length()
            ));
        }
        out.push(data);
    }
    Ok(out)
}

/// `gltf::Gltf::from_slice`, safe on any input: gltf-json's validator indexes a primitive's
/// POSITION accessor before it checks that the index exists (and panics, found by fuzzing), so
/// every accessor a primitive names is checked first.
fn from_slice(bytes: &[u8]) -> Result<gltf::Gltf, String> {
    let raw = gltf::Gltf::from_slice_without_validation(bytes).map_err(|e| e.to_string())?;
    let json = raw.document.into_json();
    let count = json.accessors.len();
    for (m, mesh) in json.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            let targets = prim.targets.iter().flatten();
            let named = prim
                .attributes
                .values()
                .chain(&prim.indices)
                .chain(targets.flat_map(|t| {
                    [&t.positions, &t.normals, &t.tangents]
                        .into_iter()
                        .flatten()
                }));
            if let Some(bad) = named.map(|i| i.value()).find(|&i| i >= count) {
                return Err(format!(
                    "mesh {m}, primitive {p}: accessor {bad} does not exist (the file has {count})"
                ));
            }
        }
    }
    let document = gltf::Document::from_json(json).map_err(|e| e.to_string())?;
    Ok(gltf::Gltf {
        document,
        blob: raw.blob,
    })
}

/// The attributes weft reads have the component types and shapes glTF allows them (the gltf
/// crate's readers assume so and panic otherwise): POSITION and NORMAL, also in morph targets,
/// float VEC3; TEXCOORD_n float, unsigned byte or short VEC2; indices unsigned SCALAR.
fn check_attribute_types(doc: &gltf::Document) -> Result<(), String> {
    use gltf::accessor::{DataType as D, Dimensions as S};
    use gltf::Semantic;
    for mesh in doc.meshes() {
        for (p, prim) in mesh.primitives().enumerate() {
            let here = primitive_name(&mesh, p);
            let bad = |what: &str, a: &gltf::Accessor| {
                format!(
                    "{here}: {what} is {:?} {:?}, which glTF does not allow there",
                    a.data_type(),
                    a.dimensions()
                )
            };
            for (semantic, a) in prim.attributes() {
                let ok = match &semantic {
                    Semantic::Positions | Semantic::Normals => {
                        a.data_type() == D::F32 && a.dimensions() == S::Vec3
                    }
                    Semantic::TexCoords(_) => {
                        matches!(a.data_type(), D::F32 | D::U8 | D::U16)
                            && a.dimensions() == S::Vec2
                    }
                    _ => true,
                };
                if !ok {
                    return Err(bad(&format!("{semantic:?}"), &a));
                }
            }
            if let Some(a) = prim.indices() {
                if !matches!(a.data_type(), D::U8 | D::U16 | D::U32) || a.dimensions() != S::Scalar
                {
                    return Err(bad("its indices", &a));
                }
            }
            for (t, target) in prim.morph_targets().enumerate() {
                for a in [target.positions(), target.normals()].into_iter().flatten() {
                    if a.data_type() != D::F32 || a.dimensions() != S::Vec3 {
                        return Err(bad(&format!("morph target {t}"), &a));
                    }
                }
            }
        }
    }
    Ok(())
}

/// Every view lies inside its buffer and every accessor inside its view.
fn check_accessors(doc: &gltf::Document, buffers: &[Vec<u8>]) -> Result<(), String> {
    for v in doc.views() {
        let len = buffers[v.buffer().index()].len();
        if v.offset() + v.length() > len {
            return Err(format!(
                "buffer view {} ends at byte {}, past its buffer's {len}",
                v.index(),
                v.offset() + v.length()
            ));
        }
    }
    for a in doc.accessors() {
        if let Some(sp) = a.sparse() {
            // Sparse entries: index and value views must hold `count` of each.
            let (iv, vv) = (sp.indices().view(), sp.values().view());
            let index_size = sp.indices().index_type().size();
            if sp.indices().offset() + sp.count() * index_size > iv.length()
                || sp.values().offset() + sp.count() * a.size() > vv.length()
            {
                return Err(format!(
                    "accessor {}: its {} sparse entries do not fit their buffer views",
                    a.index(),
                    sp.count()
                ));
            }
        }
        let Some(v) = a.view() else { continue };
        let stride = v.stride().unwrap_or(a.size());
        let end = if a.count() == 0 {
            0
        } else {
            a.offset() + stride * (a.count() - 1) + a.size()
        };
        if end > v.length() {
            return Err(format!(
                "accessor {} needs {end} bytes of buffer view {}, which has {}",
                a.index(),
                v.index(),
                v.length()
            ));
        }
    }
    Ok(())
}

/// The vertices of a glTF's mesh nodes as its own animations move them: frames at `fps` from 0 s
/// to the last key, in the importer's vertex order (the primitives of the mesh nodes named in
/// `nodes`, all if empty). Each node's translation, rotation, scale and morph weights follow
/// their channels (linear, step or cubic-spline keys; held outside them); morph targets are
/// added to the positions, and a skinned mesh is linear-blend skinned by its joints
/// (v' = Σ w_k J_k B_k v: the joint's world matrix J and inverse bind matrix B, weights
/// normalised); an unskinned node goes through its world transform. `None` when the file has
/// no animation.
pub fn read_animation(
    path: &Path,
    nodes: &[String],
    fps: f64,
) -> Result<Option<VertexFrames>, ImportError> {
    let fail = |message: String| ImportError::Gltf {
        path: path.to_path_buf(),
        message,
    };
    let (_, gltf, buffers) = open(path)?;
    let doc = &gltf.document;
    let data = |b: gltf::Buffer| Some(&buffers[b.index()][..]);
    let mut channels = Vec::new();
    for anim in doc.animations() {
        for ch in anim.channels() {
            let r = ch.reader(data);
            let inputs: Vec<f32> = r
                .read_inputs()
                .ok_or_else(|| {
                    fail(format!(
                        "animation {}: a channel without key times",
                        anim.index()
                    ))
                })?
                .collect();
            use gltf::animation::util::ReadOutputs as O;
            let values: Vec<Vec<f32>> = match r.read_outputs() {
                Some(O::Translations(t)) => t.map(|v| v.to_vec()).collect(),
                Some(O::Scales(t)) => t.map(|v| v.to_vec()).collect(),
                Some(O::Rotations(t)) => t.into_f32().map(|v| v.to_vec()).collect(),
                Some(O::MorphTargetWeights(w)) => {
                    let w: Vec<f32> = w.into_f32().collect();
                    let per = match ch.sampler().interpolation() {
                        gltf::animation::Interpolation::CubicSpline => 3 * inputs.len(),
                        _ => inputs.len(),
                    };
                    let n = w.len().checked_div(per).unwrap_or(0);
                    w.chunks(n.max(1)).map(|c| c.to_vec()).collect()
                }
                None => {
                    return Err(fail(format!(
                        "animation {}: a channel without values",
                        anim.index()
                    )))
                }
            };
            let cubic = ch.sampler().interpolation() == gltf::animation::Interpolation::CubicSpline;
            if inputs.is_empty() || values.len() != inputs.len() * if cubic { 3 } else { 1 } {
                return Err(fail(format!(
                    "animation {}: {} key times for {} values",
                    anim.index(),
                    inputs.len(),
                    values.len()
                )));
            }
            channels.push(Channel {
                node: ch.target().node().index(),
                property: ch.target().property(),
                interpolation: ch.sampler().interpolation(),
                inputs,
                values,
            });
        }
    }
    if channels.is_empty() {
        return Ok(None);
    }
    let end = channels
        .iter()
        .flat_map(|c| c.inputs.last().copied())
        .fold(0.0f32, f32::max) as f64;
    let count = (end * fps - 1e-9).ceil().max(0.0) as usize + 1;
    // The mesh nodes read, as the importer reads them, with each primitive's positions, morph
    // targets, joints and weights.
    let selected: Vec<gltf::Node> = mesh_nodes(doc)
        .into_iter()
        .map(|(n, _)| n)
        .filter(|n| {
            nodes.is_empty()
                || nodes.iter().any(|w| {
                    n.name() == Some(w.as_str())
                        || n.mesh().and_then(|m| m.name()) == Some(w.as_str())
                })
        })
        .collect();
    let mut parts = Vec::new();
    for node in &selected {
        let mesh = node.mesh().expect("mesh nodes have a mesh");
        for prim in mesh.primitives() {
            let r = prim.reader(data);
            let positions: Vec<[f32; 3]> =
                r.read_positions().map(|p| p.collect()).unwrap_or_default();
            let targets: Vec<Vec<[f32; 3]>> = r
                .read_morph_targets()
                .map(|(p, _, _)| {
                    p.map(|p| p.collect())
                        .unwrap_or_else(|| vec![[0.0; 3]; positions.len()])
                })
                .collect();
            let joints: Option<Vec<[u16; 4]>> = r.read_joints(0).map(|j| j.into_u16().collect());
            let weights: Option<Vec<[f32; 4]>> = r.read_weights(0).map(|w| w.into_f32().collect());
            if targets.iter().any(|t| t.len() != positions.len())
                || joints.as_ref().is_some_and(|j| j.len() != positions.len())
                || weights.as_ref().is_some_and(|w| w.len() != positions.len())
            {
                return Err(fail(format!(
                    "{}: its morph targets, JOINTS_0 or WEIGHTS_0 do not match its POSITION count",
                    primitive_name(&mesh, prim.index())
                )));
            }
            parts.push((node.clone(), positions, targets, joints, weights));
        }
    }
    let skins: Vec<Option<Skin>> = selected
        .iter()
        .map(|n| {
            n.skin().map(|skin| {
                let joints: Vec<usize> = skin.joints().map(|j| j.index()).collect();
                let ibm: Vec<Matrix4<f64>> = skin
                    .reader(data)
                    .read_inverse_bind_matrices()
                    .map(|m| m.map(|m| Matrix4::from(m).cast::<f64>()).collect())
                    .unwrap_or_else(|| vec![Matrix4::identity(); joints.len()]);
                (joints, ibm)
            })
        })
        .collect();
    if let Some(bad) = skins.iter().flatten().find(|(j, b)| j.len() != b.len()) {
        return Err(fail(format!(
            "a skin of {} joints has {} inverse bind matrices",
            bad.0.len(),
            bad.1.len()
        )));
    }
    let mut out = VertexFrames {
        times: Vec::with_capacity(count),
        frames: Vec::with_capacity(count),
    };
    for k in 0..count {
        let t = (k as f64 / fps).min(end);
        let (world, weights) = pose_at(doc, &channels, t as f32);
        let mut frame = Vec::new();
        for (node, positions, targets, joints, vertex_weights) in &parts {
            let ni = selected
                .iter()
                .position(|n| n.index() == node.index())
                .expect("selected");
            let morph = &weights[node.index()];
            let skin = skins[ni].as_ref().map(|(joints, ibm)| {
                joints
                    .iter()
                    .zip(ibm)
                    .map(|(&j, b)| world[j] * b)
                    .collect::<Vec<Matrix4<f64>>>()
            });
            for (v, p) in positions.iter().enumerate() {
                let mut q = nalgebra::Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                for (target, w) in targets.iter().zip(morph) {
                    q += nalgebra::Vector3::new(
                        target[v][0] as f64,
                        target[v][1] as f64,
                        target[v][2] as f64,
                    ) * (*w as f64);
                }
                let q = Point3::from(q);
                let placed = match (&skin, joints, vertex_weights) {
                    (Some(m), Some(j), Some(w)) => {
                        let total: f64 = w[v].iter().map(|&x| x as f64).sum();
                        let mut acc = nalgebra::Vector3::zeros();
                        for i in 0..4 {
                            let ji = j[v][i] as usize;
                            let Some(mj) = m.get(ji) else {
                                return Err(fail(format!(
                                    "a vertex weighted to joint {ji} of a skin of {}",
                                    m.len()
                                )));
                            };
                            acc +=
                                mj.transform_point(&q).coords * (w[v][i] as f64 / total.max(1e-30));
                        }
                        Point3::from(acc)
                    }
                    _ => world[node.index()].transform_point(&q),
                };
                frame.push([placed.x, placed.y, placed.z]);
            }
        }
        if let Some(v) = frame.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
            return Err(fail(format!(
                "its animation at {:.3} s puts vertex {v} at a coordinate that is not finite (a zero rotation or scale?)",
                k as f64 / fps
            )));
        }
        out.times.push(k as f64 / fps);
        out.frames.push(frame);
    }
    Ok(Some(out))
}

/// A skin's joints (node indices) and their inverse bind matrices.
type Skin = (Vec<usize>, Vec<Matrix4<f64>>);

/// Frames of vertex positions at their times, s.
#[derive(Clone, Debug, PartialEq)]
pub struct VertexFrames {
    pub times: Vec<f64>,
    pub frames: Vec<Vec<[f64; 3]>>,
}

/// One animation channel: a node's property, its key times and values (three a key for a
/// cubic spline: in-tangent, value, out-tangent).
struct Channel {
    node: usize,
    property: gltf::animation::Property,
    interpolation: gltf::animation::Interpolation,
    inputs: Vec<f32>,
    values: Vec<Vec<f32>>,
}

impl Channel {
    /// The channel's value at `t` (held before the first key and after the last).
    fn at(&self, t: f32) -> Vec<f32> {
        use gltf::animation::Interpolation as I;
        let cubic = self.interpolation == I::CubicSpline;
        let value = |k: usize| {
            if cubic {
                &self.values[3 * k + 1]
            } else {
                &self.values[k]
            }
        };
        let after = self.inputs.partition_point(|&x| x <= t);
        if after == 0 {
            return value(0).clone();
        }
        if after == self.inputs.len() {
            return value(after - 1).clone();
        }
        let (k, t0, t1) = (after - 1, self.inputs[after - 1], self.inputs[after]);
        let dt = t1 - t0;
        let s = if dt > 0.0 { (t - t0) / dt } else { 0.0 };
        let rotation = self.property == gltf::animation::Property::Rotation;
        let mut v: Vec<f32> = match self.interpolation {
            I::Step => value(k).clone(),
            I::Linear if rotation => {
                let q = |v: &Vec<f32>| {
                    nalgebra::UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
                        v[3], v[0], v[1], v[2],
                    ))
                };
                let (a, b) = (q(value(k)), q(value(k + 1)));
                let r = a.try_slerp(&b, s, 1e-6).unwrap_or(a);
                vec![r.i, r.j, r.k, r.w]
            }
            I::Linear => value(k)
                .iter()
                .zip(value(k + 1))
                .map(|(a, b)| a + (b - a) * s)
                .collect(),
            I::CubicSpline => {
                // Hermite: p(s) = (2s³−3s²+1) v₀ + (s³−2s²+s) dt b₀ + (−2s³+3s²) v₁ + (s³−s²) dt a₁.
                let (s2, s3) = (s * s, s * s * s);
                let (out0, in1) = (&self.values[3 * k + 2], &self.values[3 * (k + 1)]);
                (0..value(k).len())
                    .map(|i| {
                        (2.0 * s3 - 3.0 * s2 + 1.0) * value(k)[i]
                            + (s3 - 2.0 * s2 + s) * dt * out0[i]
                            + (-2.0 * s3 + 3.0 * s2) * value(k + 1)[i]
                            + (s3 - s2) * dt * in1[i]
                    })
                    .collect()
            }
        };
        if rotation {
            let n = v.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-30);
            v.iter_mut().for_each(|x| *x /= n);
        }
        v
    }
}

/// Every node's world matrix, and every node's morph weights, at time `t`.
fn pose_at(
    doc: &gltf::Document,
    channels: &[Channel],
    t: f32,
) -> (Vec<Matrix4<f64>>, Vec<Vec<f32>>) {
    let n = doc.nodes().len();
    let mut trs: Vec<([f32; 3], [f32; 4], [f32; 3])> = doc
        .nodes()
        .map(|node| node.transform().decomposed())
        .collect();
    let mut weights: Vec<Vec<f32>> = doc
        .nodes()
        .map(|node| {
            node.weights()
                .map(|w| w.to_vec())
                .or_else(|| node.mesh().and_then(|m| m.weights().map(|w| w.to_vec())))
                .unwrap_or_default()
        })
        .collect();
    use gltf::animation::Property as P;
    for c in channels {
        let v = c.at(t);
        let (tr, r, s) = &mut trs[c.node];
        match c.property {
            P::Translation if v.len() == 3 => *tr = [v[0], v[1], v[2]],
            P::Rotation if v.len() == 4 => *r = [v[0], v[1], v[2], v[3]],
            P::Scale if v.len() == 3 => *s = [v[0], v[1], v[2]],
            P::MorphTargetWeights => weights[c.node] = v,
            _ => {}
        }
    }
    let local = |i: usize| {
        let (t, r, s) = trs[i];
        let q = nalgebra::UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
            r[3], r[0], r[1], r[2],
        ));
        nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(t[0], t[1], t[2]), q)
            .to_homogeneous()
            .cast::<f64>()
            * Matrix4::new_nonuniform_scaling(
                &nalgebra::Vector3::new(s[0], s[1], s[2]).cast::<f64>(),
            )
    };
    let mut world = vec![Matrix4::identity(); n];
    let mut stack: Vec<(gltf::Node, Matrix4<f64>)> = doc
        .scenes()
        .flat_map(|s| s.nodes())
        .map(|node| (node, Matrix4::identity()))
        .collect();
    let mut seen = vec![false; n];
    while let Some((node, parent)) = stack.pop() {
        if std::mem::replace(&mut seen[node.index()], true) {
            continue;
        }
        let w = parent * local(node.index());
        world[node.index()] = w;
        stack.extend(node.children().map(|c| (c, w)));
    }
    (world, weights)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use base64::Engine;

    /// A glTF with one node (named, translated by `offset`) holding one triangle primitive.
    pub(crate) fn gltf_json(positions: &[[f32; 3]], indices: &[u32], offset: [f32; 3]) -> String {
        let mut bin: Vec<u8> = Vec::new();
        positions
            .iter()
            .flatten()
            .for_each(|c| bin.extend(c.to_le_bytes()));
        let index_start = bin.len();
        indices.iter().for_each(|i| bin.extend(i.to_le_bytes()));
        let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
        for p in positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let data = base64::engine::general_purpose::STANDARD.encode(&bin);
        format!(
            r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
"nodes":[{{"name":"sheet","mesh":0,"translation":[{},{},{}]}}],
"meshes":[{{"name":"cloth","primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],
"buffers":[{{"byteLength":{},"uri":"data:application/octet-stream;base64,{data}"}}],
"bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":{index_start}}},{{"buffer":0,"byteOffset":{index_start},"byteLength":{}}}],
"accessors":[{{"bufferView":0,"componentType":5126,"count":{},"type":"VEC3","min":{lo:?},"max":{hi:?}}},
{{"bufferView":1,"componentType":5125,"count":{},"type":"SCALAR"}}]}}"#,
            offset[0],
            offset[1],
            offset[2],
            bin.len(),
            bin.len() - index_start,
            positions.len(),
            indices.len()
        )
    }

    fn square() -> (Vec<[f32; 3]>, Vec<u32>) {
        (
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 0.0, 1.0],
                [0.0, 0.0, 1.0],
            ],
            vec![0, 1, 2, 0, 2, 3],
        )
    }

    fn parse_str(text: &str) -> Result<ImportedMesh, ImportError> {
        parse(Path::new("test.gltf"), text.as_bytes())
    }

    #[test]
    fn node_transforms_are_applied_and_names_become_groups() {
        let (p, i) = square();
        let m = parse_str(&gltf_json(&p, &i, [0.0, 2.0, 0.0])).unwrap();
        assert_eq!(m.mesh.triangles.len(), 2);
        assert_eq!(m.file_to_sim, vec![0, 1, 2, 3]);
        assert!(m.mesh.positions.iter().all(|x| (x.y - 2.0).abs() < 1e-12));
        assert_eq!(m.mesh.groups["sheet"], vec![0, 1, 2, 3]);
        assert_eq!(m.mesh.groups["cloth"], vec![0, 1, 2, 3]);
    }

    #[test]
    fn obj_and_gltf_of_one_grid_give_the_same_model() {
        use weft_core::{mesh::grid, BendingModel, ClothModel, Material};
        let g = grid(2.4, 8, 1.1);
        let lifted = 0.5f32;
        let positions: Vec<[f32; 3]> = g
            .positions
            .iter()
            .map(|p| [p.x as f32, p.y as f32 - lifted, p.z as f32])
            .collect();
        let indices: Vec<u32> = g.triangles.iter().flatten().copied().collect();
        let from_gltf = parse_str(&gltf_json(&positions, &indices, [0.0, lifted, 0.0])).unwrap();
        let mut obj = String::new();
        for p in &g.positions {
            obj += &format!("v {} {} {}\n", p.x as f32, p.y as f32, p.z as f32);
        }
        for t in &g.triangles {
            obj += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
        }
        let from_obj = crate::obj::parse(Path::new("grid.obj"), &obj).unwrap();
        let m = Material::cotton();
        let a = ClothModel::new(&from_obj.mesh, &m, &[], BendingModel::Hinges).unwrap();
        let b = ClothModel::new(&from_gltf.mesh, &m, &[], BendingModel::Hinges).unwrap();
        assert_eq!(a.particle_count(), b.particle_count());
        assert_eq!(
            (a.edges.len(), a.hinges.v.len(), a.membrane.len()),
            (b.edges.len(), b.hinges.v.len(), b.membrane.len())
        );
        for (x, y) in a.rest_positions.iter().zip(&b.rest_positions) {
            assert!((x - y).norm() < 1e-6, "{x:?} {y:?}");
        }
        for (x, y) in a.lumped_mass.iter().zip(&b.lumped_mass) {
            assert!((x - y).abs() < 1e-6 * x);
        }
        for (x, y) in a.edges.stiffness.iter().zip(&b.edges.stiffness) {
            assert!((x - y).abs() < 1e-5 * x);
        }
    }

    #[test]
    fn a_glb_reads_the_same() {
        let (p, i) = square();
        let json = gltf_json(&p, &i, [0.0; 3]);
        // Move the buffer into the binary chunk.
        let start = json.find("\"uri\"").unwrap();
        let end = json[start..].find('}').unwrap() + start;
        let data = &json[json.find("base64,").unwrap() + 7..end - 1];
        let bin = base64::engine::general_purpose::STANDARD
            .decode(data)
            .unwrap();
        let mut json = format!("{}{}", &json[..start - 1], &json[end..]);
        while json.len() % 4 != 0 {
            json.push(' ');
        }
        let mut glb = Vec::new();
        let total = 12 + 8 + json.len() + 8 + bin.len().next_multiple_of(4);
        glb.extend(b"glTF");
        glb.extend(2u32.to_le_bytes());
        glb.extend((total as u32).to_le_bytes());
        glb.extend((json.len() as u32).to_le_bytes());
        glb.extend(b"JSON");
        glb.extend(json.as_bytes());
        glb.extend((bin.len().next_multiple_of(4) as u32).to_le_bytes());
        glb.extend(b"BIN\0");
        glb.extend(&bin);
        glb.resize(total, 0);
        let m = parse(Path::new("test.glb"), &glb).unwrap();
        assert_eq!(m.mesh.triangles.len(), 2);
    }

    #[test]
    fn errors_name_file_and_element() {
        let (mut p, i) = square();
        let e = parse_str(&gltf_json(&p, &[0, 1, 7], [0.0; 3]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("test.gltf")
                && e.contains("mesh 0 (\"cloth\"), primitive 0: triangle 0 uses vertex 7"),
            "{e}"
        );
        let e = parse_str(&gltf_json(&p, &[0, 1, 1, 0, 2, 3], [0.0; 3]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("primitive 0, triangle 0") && e.contains("degenerate"),
            "{e}"
        );
        p[2][1] = f32::NAN;
        let e = parse_str(&gltf_json(&p, &i, [0.0; 3]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("vertex 2") && e.contains("not finite"), "{e}");
        // A buffer shorter than it says.
        let json = gltf_json(&square().0, &i, [0.0; 3])
            .replace("\"byteLength\":72,\"uri\"", "\"byteLength\":96,\"uri\"");
        let e = parse_str(&json).unwrap_err().to_string();
        assert!(e.contains("buffer 0 is truncated: 72 bytes of 96"), "{e}");
        let e = parse_str("{\"asset\":").unwrap_err().to_string();
        assert!(e.starts_with("test.gltf: "), "{e}");
        let e = load_nodes_as(Path::new("/nonexistent/cloth.glb"), &[], Role::Cloth)
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/cloth.glb"), "{e}");
    }
}
