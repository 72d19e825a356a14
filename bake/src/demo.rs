//! Built-in scenes that need no input files.

use anyhow::{bail, Result};
use weft_core::mesh::{grid, sheet};
use weft_core::{TriMesh, Vec3};
use weft_importers::ImportedMesh;

use crate::scene::{
    BodySpec, ClothSpec, ColliderSpec, KeySpec, LoadedScene, MaterialOverrides, Output, Pin, Scene,
    ShapeSpec,
};

pub const NAMES: &[&str] = &["tablecloth", "hammock", "drop-on-box", "paddle", "flag"];

/// A generated sheet as if read from an OBJ of it (UVs included, so caches come textured).
fn imported(mesh: TriMesh, group: &str) -> ImportedMesh {
    let faces: Vec<Vec<u32>> = mesh.triangles.iter().map(|t| t.to_vec()).collect();
    let layout = mesh.uvs.as_ref().map(|uvs| weft_importers::ObjLayout {
        texcoords: uvs.clone(),
        face_texcoords: faces
            .iter()
            .map(|f| f.iter().map(|&v| Some(v)).collect())
            .collect(),
        normals: true,
        statements: vec![(0, format!("g {group}"))],
    });
    ImportedMesh {
        file_to_sim: (0..mesh.positions.len() as u32).collect(),
        triangle_face: (0..mesh.triangles.len() as u32).collect(),
        file_faces: faces,
        mesh,
        obj_layout: layout,
        gltf_layout: None,
        dropped_triangles: 0,
    }
}

fn cloth(name: &str, preset: &str, pin: Vec<Pin>) -> ClothSpec {
    ClothSpec {
        name: name.into(),
        mesh: format!("{name}.obj").into(),
        nodes: Vec::new(),
        preset: preset.into(),
        material: MaterialOverrides::default(),
        bending: Default::default(),
        pin,
        attach: Vec::new(),
        self_collision: false,
        edge_length: None,
    }
}

fn collider(name: &str, shape: ShapeSpec) -> ColliderSpec {
    ColliderSpec {
        name: name.into(),
        shape,
        translation: [0.0; 3],
        rotation: [0.0; 3],
        friction: None,
        thickness: 0.0,
        keys: Vec::new(),
    }
}

fn body(name: &str, shape: ShapeSpec, translation: [f64; 3], density: f64) -> BodySpec {
    BodySpec {
        name: name.into(),
        shape,
        translation,
        rotation: [0.0; 3],
        velocity: [0.0; 3],
        angular_velocity: [0.0; 3],
        density,
        friction: 0.5,
        restitution: 0.0,
        dynamic: true,
    }
}

fn scene(frames: usize, cloths: Vec<ClothSpec>) -> Scene {
    Scene {
        frames,
        fps: 25.0,
        gravity: [0.0, -9.81, 0.0],
        air: Default::default(),
        solver: Default::default(),
        output: Output::default(),
        cloths,
        colliders: Vec::new(),
        wind_keys: Vec::new(),
        bodies: Vec::new(),
        presets: Vec::new(),
    }
}

/// `hammock`: a canvas sheet 1.0 m wide, slung from its two ends (held straight, as on
/// spreader bars) 1.6 m apart and 1 m up (sagging 0.3 m: it is longer than the span), catches a
/// 4.2 kg ball (r = 0.15 m) dropped from 0.9 m above its lowest point; both settle. Hammocks are
/// canvas (cotton duck); held at four corners, any fabric is stretched without bound there.
pub fn hammock(n: usize) -> Result<(Scene, ImportedMesh)> {
    let mesh = sheet(n * 8 / 5, n, |u, v| {
        let sag = 0.3 * (std::f64::consts::PI * u).sin();
        Vec3::new(-0.8 + 1.6 * u, 1.0 - sag, -0.5 + v)
    });
    let mut s = scene(
        100,
        vec![cloth(
            "hammock",
            "cotton-canvas",
            vec![Pin::Group("edge_u0".into()), Pin::Group("edge_u1".into())],
        )],
    );
    let ball = body(
        "ball",
        ShapeSpec::Sphere { radius: 0.15 },
        [0.0, 1.6, 0.0],
        300.0,
    );
    s.bodies.push(ball);
    Ok((s, imported(mesh, "hammock")))
}

/// `drop-on-box`: a 1.2 m cotton square falls from 0.3 m onto a 0.5 m box of 25 kg resting on
/// the floor (rapier); both settle.
pub fn drop_on_box(n: usize) -> Result<(Scene, ImportedMesh)> {
    let mesh = grid(1.2, n, 0.8);
    let mut s = scene(75, vec![cloth("cloth", "cotton", vec![])]);
    let mut floor = collider(
        "floor",
        ShapeSpec::Plane {
            normal: Some([0.0, 1.0, 0.0]),
        },
    );
    floor.friction = Some(0.6);
    s.colliders.push(floor);
    let half_extents = [0.25, 0.25, 0.25];
    s.bodies.push(body(
        "box",
        ShapeSpec::Box { half_extents },
        [0.0, 0.25, 0.0],
        200.0,
    ));
    Ok((s, imported(mesh, "cloth")))
}

/// `paddle`: a 1 m cotton sheet hangs from its top edge; at 0.2 s a thin paddle (0.3 × 0.3 ×
/// 0.02 m, keyframed) sweeps through where it hangs at 11.7 m/s and on for 0.3 m.
pub fn paddle(n: usize) -> Result<(Scene, ImportedMesh)> {
    // u runs down from the top edge (group edge_u0), v across.
    let mesh = sheet(n, n, |u, v| Vec3::new(-0.5 + v, 1.5 - u, 0.0));
    let mut s = scene(
        25,
        vec![cloth("sheet", "cotton", vec![Pin::Group("edge_u0".into())])],
    );
    let mut p = collider(
        "paddle",
        ShapeSpec::Box {
            half_extents: [0.15, 0.15, 0.01],
        },
    );
    p.friction = Some(0.3);
    for (time, z) in [(0.0, -0.4), (0.2, -0.4), (0.26, 0.3)] {
        p.keys.push(KeySpec {
            time,
            translation: [0.0, 0.8, z],
            rotation: [0.0; 3],
        });
    }
    s.colliders.push(p);
    Ok((s, imported(mesh, "sheet")))
}

/// `flag`: a 1.2 × 0.8 m flag (silk preset) pinned along a 2 m pole flies in a wind that rises
/// from 2 to 6 m/s over the first second, with gusts of 1 m/s over half a metre.
pub fn flag(n: usize) -> Result<(Scene, ImportedMesh)> {
    // u along the flag from the pole (group edge_u0 at the pole), v down.
    let mesh = sheet(n * 3 / 2, n, |u, v| {
        Vec3::new(0.03 + 1.2 * u, 2.0 - 0.8 * v, 0.0)
    });
    let mut s = scene(
        100,
        vec![cloth("flag", "silk", vec![Pin::Group("edge_u0".into())])],
    );
    let shape = ShapeSpec::Capsule {
        radius: 0.025,
        half_height: 1.0,
    };
    let mut pole = collider("pole", shape);
    pole.translation = [0.0, 1.0, 0.0];
    s.colliders.push(pole);
    s.wind_keys = vec![
        crate::scene::WindKey {
            time: 0.0,
            velocity: [2.0, 0.0, 0.0],
        },
        crate::scene::WindKey {
            time: 1.0,
            velocity: [6.0, 0.0, 0.5],
        },
    ];
    s.air.gust = weft_core::solver::Gust {
        speed: 1.0,
        length: 0.5,
        period: 0.7,
        seed: 7,
    };
    Ok((s, imported(mesh, "flag")))
}

/// The reference scene (`docs/tablecloth.md`): a 2.40 m cotton square at y = 1.10,
/// subdivided `n` times a side, dropped onto a 0.90 m-radius tabletop (top face y = 0.90,
/// friction 0.8) for 100 frames at 25 fps.
pub fn tablecloth(n: usize) -> Result<(Scene, ImportedMesh)> {
    if n == 0 {
        bail!("--subdivisions must be at least 1");
    }
    let m = n as f64;
    crate::scene::check_size(
        &format!("the tablecloth at {n} subdivisions"),
        (m + 1.0) * (m + 1.0),
        2.0 * m * m,
        weft_core::Method::default(),
    )?;
    let mut s = scene(100, vec![cloth("tablecloth", "cotton", vec![])]);
    let shape = ShapeSpec::Cylinder {
        radius: 0.9,
        half_height: 0.05,
    };
    let mut top = collider("tabletop", shape);
    top.translation = [0.0, 0.85, 0.0];
    top.friction = Some(0.8);
    s.colliders.push(top);
    Ok((s, imported(grid(2.4, n, 1.1), "tablecloth")))
}

/// Specimen `seed` of the tablecloth: the reference scene with the cloth given the drapemeter
/// specimens' waviness (`weft_core::mesh::waviness`), growing as the square of the distance beyond the
/// tabletop's rim to ±0.2 mm at the corners. Which folds form is chaotic (a 0.1 mm change picks
/// others), so one run's drape is one sample; the ensemble over seeds is what converges. Seed 0
/// is the flat cloth of `tablecloth`.
pub fn tablecloth_specimen(n: usize, seed: u64) -> Result<(Scene, ImportedMesh)> {
    let (scene, mut mesh) = tablecloth(n)?;
    if seed > 0 {
        let (rim, corner) = (0.9, 1.2 * std::f64::consts::SQRT_2);
        for p in mesh.mesh.positions.iter_mut() {
            let r = (p.x * p.x + p.z * p.z).sqrt();
            if r > rim {
                let reach = (r - rim) / (corner - rim);
                p.y += reach * reach * weft_core::mesh::waviness(seed, p.z.atan2(p.x));
            }
        }
    }
    Ok((scene, mesh))
}

/// A demo's scene and cloth mesh by name.
pub fn scene_and_mesh(name: &str, subdivisions: usize) -> Result<(Scene, ImportedMesh)> {
    if subdivisions == 0 {
        bail!("--subdivisions must be at least 1");
    }
    // Every demo's cloth is a sheet of (a N + 1)(N + 1) particles (a = 1.6 for the hammock,
    // 1.5 for the flag, 1 else): refused before it is allocated if the machine cannot hold it.
    let (n, a) = (
        subdivisions as f64,
        match name {
            "hammock" => 1.6,
            "flag" => 1.5,
            _ => 1.0,
        },
    );
    crate::scene::check_size(
        &format!("the `{name}` demo at --subdivisions {subdivisions}"),
        (a * n + 1.0) * (n + 1.0),
        2.0 * a * n * n,
        weft_core::Method::default(),
    )?;
    match name {
        "tablecloth" => tablecloth(subdivisions),
        "hammock" => hammock(subdivisions),
        "drop-on-box" => drop_on_box(subdivisions),
        "paddle" => paddle(subdivisions),
        "flag" => flag(subdivisions),
        other => bail!("unknown demo `{other}` (known: {})", NAMES.join(", ")),
    }
}

/// A demo by name, loaded and ready to bake.
pub fn load(name: &str, subdivisions: usize) -> Result<LoadedScene> {
    match name {
        "tablecloth" | "hammock" | "drop-on-box" | "paddle" | "flag" => {
            let (scene, mesh) = scene_and_mesh(name, subdivisions)?;
            scene.build(vec![mesh])
        }
        other => bail!("unknown demo `{other}` (known: {})", NAMES.join(", ")),
    }
}
