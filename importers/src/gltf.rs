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
    let mut imported = weld(&positions, uvs, faces, groups);
    imported.gltf_layout = Some(GltfLayout {
        source: path.to_path_buf(),
        parts,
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
