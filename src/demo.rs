//! Built-in scenes that need no input files.

use anyhow::{bail, Result};
use weft_core::mesh::grid;
use weft_importers::ImportedMesh;

use crate::scene::{ClothSpec, ColliderSpec, LoadedScene, MaterialOverrides, Output, Scene};

pub const NAMES: &[&str] = &["tablecloth"];

/// The reference scene (`shared/scenes/tablecloth.md`): a 2.40 m cotton square at y = 1.10,
/// subdivided `n` times a side, dropped onto a 0.90 m-radius tabletop (top face y = 0.90,
/// friction 0.8) for 100 frames at 25 fps.
pub fn tablecloth(n: usize) -> Result<(Scene, ImportedMesh)> {
    if n == 0 {
        bail!("--subdivisions must be at least 1");
    }
    let mesh = grid(2.4, n, 1.1);
    let faces: Vec<Vec<u32>> = mesh.triangles.iter().map(|t| t.to_vec()).collect();
    // The grid's UVs, as an OBJ of it would carry them, so the demo's caches come textured.
    let layout = mesh.uvs.as_ref().map(|uvs| weft_importers::ObjLayout {
        texcoords: uvs.clone(),
        face_texcoords: faces
            .iter()
            .map(|f| f.iter().map(|&v| Some(v)).collect())
            .collect(),
        normals: true,
        statements: vec![(0, "g tablecloth".into())],
    });
    let imported = ImportedMesh {
        file_to_sim: (0..mesh.positions.len() as u32).collect(),
        triangle_face: (0..mesh.triangles.len() as u32).collect(),
        file_faces: faces,
        mesh,
        obj_layout: layout,
        gltf_layout: None,
    };
    let scene = Scene {
        frames: 100,
        fps: 25.0,
        gravity: [0.0, -9.81, 0.0],
        air: Default::default(),
        solver: Default::default(),
        output: Output::default(),
        cloths: vec![ClothSpec {
            name: "tablecloth".into(),
            mesh: "tablecloth.obj".into(),
            nodes: Vec::new(),
            preset: "cotton".into(),
            material: MaterialOverrides::default(),
            bending: Default::default(),
            pin: vec![],
        }],
        colliders: vec![ColliderSpec {
            name: "tabletop".into(),
            shape: "cylinder".into(),
            radius: Some(0.9),
            half_height: Some(0.05),
            half_extents: None,
            normal: None,
            translation: [0.0, 0.85, 0.0],
            rotation: [0.0; 3],
            friction: Some(0.8),
            thickness: 0.0,
        }],
        presets: Vec::new(),
    };
    Ok((scene, imported))
}

/// A demo by name, loaded and ready to bake.
pub fn load(name: &str, subdivisions: usize) -> Result<LoadedScene> {
    match name {
        "tablecloth" => {
            let (scene, mesh) = tablecloth(subdivisions)?;
            scene.build(vec![mesh])
        }
        other => bail!("unknown demo `{other}` (known: {})", NAMES.join(", ")),
    }
}
