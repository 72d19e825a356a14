//! Meshes from files into weft's one triangle mesh type, with a map back to the file's own
//! vertex order (caches are written in that order) and errors that name the file and element.

pub mod gltf;
pub mod obj;

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use weft_core::{MeshIssue, TriMesh};

/// A mesh as read from a file, welded for simulation.
#[derive(Clone, Debug)]
pub struct ImportedMesh {
    pub mesh: TriMesh,
    /// For each vertex of the file, in the file's order, the simulated particle it follows.
    pub file_to_sim: Vec<u32>,
    /// The file's faces as it gave them (polygons, 0-based file vertex indices), for writing back.
    pub file_faces: Vec<Vec<u32>>,
    /// For each triangle of `mesh`, the file face it came from (for error messages).
    pub triangle_face: Vec<u32>,
    /// For an OBJ, what it had besides positions, so frames can be written back textured.
    pub obj_layout: Option<ObjLayout>,
    /// For a glTF, where each primitive's vertices came from, so the cache can be written back
    /// into the user's own file.
    pub gltf_layout: Option<GltfLayout>,
    /// Degenerate triangles dropped (a collider's; a cloth's are refused).
    pub dropped_triangles: usize,
}

/// What a mesh is read for: the checks differ.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Role {
    /// A cloth: a manifold surface (every edge in one or two triangles), no degenerate triangle.
    #[default]
    Cloth,
    /// A collider: any triangles (open, non-manifold, self-intersecting, in pieces), its
    /// degenerate triangles dropped.
    Collider,
}

/// Checks `imported` for `role`; a collider's degenerate triangles are dropped (and counted).
pub(crate) fn check_for(imported: &mut ImportedMesh, role: Role) -> Result<(), MeshIssue> {
    match role {
        Role::Cloth => imported.mesh.check(),
        Role::Collider => {
            let before = imported.mesh.triangles.len();
            let kept = imported.mesh.keep_proper_triangles()?;
            imported.triangle_face = kept.iter().map(|&t| imported.triangle_face[t]).collect();
            imported.dropped_triangles = before - kept.len();
            Ok(())
        }
    }
}

/// The glTF a mesh was read from and, per primitive read, its place in that file.
#[derive(Clone, Debug, PartialEq)]
pub struct GltfLayout {
    pub source: PathBuf,
    pub parts: Vec<GltfPart>,
    /// TEXCOORD_0 per file vertex (v flipped to OBJ's convention, 0 at the bottom), where every
    /// primitive has one.
    pub uvs: Option<Vec<[f64; 2]>>,
}

/// One triangle primitive of one mesh node: file vertices `first..first + count` are its
/// vertices in accessor order.
#[derive(Clone, Debug, PartialEq)]
pub struct GltfPart {
    pub node: usize,
    pub mesh: usize,
    pub primitive: usize,
    pub first: u32,
    pub count: u32,
    /// The node's world transform (column-major 4×4) that took the accessor's positions to the
    /// positions simulated.
    pub world: [f64; 16],
    /// The primitive's own NORMAL attribute (local space), if it had one.
    pub normals: Option<Vec<[f32; 3]>>,
    /// How many morph targets the primitive already had.
    pub targets: usize,
}

/// What an OBJ holds besides its positions and faces: texture coordinates, which of them each
/// face corner uses, whether it had normals, and its `mtllib`, `usemtl`, `g`, `o` and `s`
/// statements with the number of faces before each (so they go back where they were).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ObjLayout {
    pub texcoords: Vec<[f64; 2]>,
    pub face_texcoords: Vec<Vec<Option<u32>>>,
    pub normals: bool,
    pub statements: Vec<(usize, String)>,
}

#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}:{line}: {message}")]
    Syntax {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: face {face} (line {line}): {issue}")]
    Face {
        path: PathBuf,
        face: usize,
        line: usize,
        issue: MeshIssue,
    },
    #[error("{path}: {issue}")]
    Mesh { path: PathBuf, issue: MeshIssue },
    /// A glTF problem, with where it is (`mesh 0 ("cloth"), primitive 1: …`).
    #[error("{path}: {message}")]
    Gltf { path: PathBuf, message: String },
    #[error("{path}: unsupported mesh format (expected .obj, .gltf or .glb)")]
    Unsupported { path: PathBuf },
}

/// Reads a cloth mesh, choosing the reader by extension.
pub fn load(path: &Path) -> Result<ImportedMesh, ImportError> {
    load_nodes(path, &[])
}

/// Reads a cloth mesh; from a glTF, only the mesh nodes named in `nodes` (all if empty).
pub fn load_nodes(path: &Path, nodes: &[String]) -> Result<ImportedMesh, ImportError> {
    load_nodes_as(path, nodes, Role::Cloth)
}

/// Reads a mesh for `role`; from a glTF, only the mesh nodes named in `nodes` (all if empty).
pub fn load_nodes_as(
    path: &Path,
    nodes: &[String],
    role: Role,
) -> Result<ImportedMesh, ImportError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    if !nodes.is_empty() && !matches!(ext.as_deref(), Some("gltf") | Some("glb")) {
        return Err(ImportError::Gltf {
            path: path.to_path_buf(),
            message: "choosing mesh nodes (`nodes = [...]`) needs a glTF file".into(),
        });
    }
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .as_deref()
    {
        Some("obj") => obj::load_as(path, role),
        Some("gltf") | Some("glb") => gltf::load_nodes_as(path, nodes, role),
        _ => Err(ImportError::Unsupported {
            path: path.to_path_buf(),
        }),
    }
}

/// Welds file vertices at exactly the same position into one particle (what a package splits
/// for UV or normal seams) and triangulates polygons as fans. Returns the mesh and the maps.
pub(crate) fn weld(
    positions: &[[f64; 3]],
    uvs: Option<Vec<[f64; 2]>>,
    faces: Vec<Vec<u32>>,
    groups: BTreeMap<String, Vec<u32>>,
) -> ImportedMesh {
    let mut sim_of: HashMap<[u64; 3], u32> = HashMap::with_capacity(positions.len());
    let mut sim_positions = Vec::with_capacity(positions.len());
    let mut sim_uvs: Vec<[f64; 2]> = Vec::new();
    let mut file_to_sim = Vec::with_capacity(positions.len());
    for (k, p) in positions.iter().enumerate() {
        let key = p.map(|c| if c == 0.0 { 0 } else { c.to_bits() });
        let id = *sim_of.entry(key).or_insert_with(|| {
            sim_positions.push(weft_core::Vec3::new(p[0], p[1], p[2]));
            if let Some(uv) = &uvs {
                sim_uvs.push(uv[k]);
            }
            (sim_positions.len() - 1) as u32
        });
        file_to_sim.push(id);
    }
    let mut triangles = Vec::new();
    let mut triangle_face = Vec::new();
    for (f, face) in faces.iter().enumerate() {
        for k in 1..face.len().saturating_sub(1) {
            triangles.push(
                [face[0], face[k], face[k + 1]]
                    .map(|i| file_to_sim.get(i as usize).copied().unwrap_or(u32::MAX)),
            );
            triangle_face.push(f as u32);
        }
    }
    let groups = groups
        .into_iter()
        .map(|(name, vs)| {
            let mut sim: Vec<u32> = vs.iter().map(|&v| file_to_sim[v as usize]).collect();
            sim.sort_unstable();
            sim.dedup();
            (name, sim)
        })
        .collect();
    let mesh = TriMesh {
        positions: sim_positions,
        triangles,
        uvs: uvs.map(|_| sim_uvs),
        groups,
    };
    ImportedMesh {
        mesh,
        file_to_sim,
        file_faces: faces,
        triangle_face,
        obj_layout: None,
        gltf_layout: None,
        dropped_triangles: 0,
    }
}
