//! Garments on animated bodies, at the scene level: a mesh collider deformed by a vertex cache
//! that Blender wrote (`scenes/cape/`: an Alembic of a skinned, walking and twisting body), the
//! cape's collar held on its shoulders, and the refusals a user can meet. Blender itself checks
//! the whole bake against the body in CI (`tests/cape_check.py`).

use std::path::Path;

use weft::scene::Scene;

fn cape_scene() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/cape/scene.toml")
}

/// Twenty frames of the cape: the body's vertices follow the Alembic (it walks +z), the collar
/// stays on the shoulders (bound particles are where their surface points are), and the rest of
/// the cape comes along.
#[test]
fn the_cape_follows_a_body_that_blender_animated() {
    let loaded = Scene::load_edited(&cape_scene(), &[], |s| {
        s.frames = 20;
        Ok(())
    })
    .unwrap();
    assert!(loaded.colliders[0].deforms());
    assert_eq!(loaded.cloths[0].bound.len(), 1);
    let mut world = weft::bake::world(&loaded);
    let collar = &loaded.cloths[0].bound[0].1;
    let off = |w: &weft_core::World, i: u32| {
        w.colliders[0]
            .signed_distance(&w.cloths[0].state.positions[i as usize])
            .0
    };
    let rest: Vec<f64> = collar.iter().map(|&i| off(&world, i)).collect();
    let z0: f64 = {
        let x = &world.cloths[0].state.positions;
        x.iter().map(|p| p.z).sum::<f64>() / x.len() as f64
    };
    for _ in 0..20 {
        world.step_frame(0.04).unwrap();
    }
    // The hips walk 1 m in 3 s: 0.267 m by 0.8 s.
    let x = &world.cloths[0].state.positions;
    let z1 = x.iter().map(|p| p.z).sum::<f64>() / x.len() as f64;
    assert!(
        (z1 - z0 - 0.267).abs() < 0.05,
        "the cape moved {} m forward",
        z1 - z0
    );
    for (&i, d0) in collar.iter().zip(&rest) {
        let d = off(&world, i);
        assert!(
            *d0 > 0.0 && (d - d0).abs() < 1e-3,
            "collar particle {i} is {d} m off the body, {d0} m at rest"
        );
    }
}

/// A cache of another vertex count, a collar on a primitive or on nothing, and an attach that
/// names both kinds are refused, naming what is wrong.
#[test]
fn garment_mistakes_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    for f in ["body.obj", "body.abc", "cape.obj"] {
        std::fs::copy(cape_scene().with_file_name(f), dir.path().join(f)).unwrap();
    }
    let text = std::fs::read_to_string(cape_scene()).unwrap();
    let bake = |edit: &str, with: &str| {
        let file = dir.path().join("scene.toml");
        std::fs::write(&file, text.replace(edit, with)).unwrap();
        Scene::load_edited(&file, &[], |_| Ok(()))
            .map(|_| ())
            .unwrap_err()
            .to_string()
    };
    // The cape's own mesh as the body's animation: 425 vertices against 250.
    let e = bake("animation = \"body.abc\"", "animation = \"cape.obj\"");
    assert!(e.contains("collider `body`"), "{e}");
    std::fs::write(dir.path().join("short.pc2"), {
        let mut b = b"POINTCACHE2\0".to_vec();
        for v in [1i32, 3] {
            b.extend(v.to_le_bytes());
        }
        b.extend(0f32.to_le_bytes());
        b.extend(1f32.to_le_bytes());
        b.extend(1i32.to_le_bytes());
        b.extend([0u8; 36]);
        b
    })
    .unwrap();
    let e = bake("animation = \"body.abc\"", "animation = \"short.pc2\"");
    assert!(
        e.contains("short.pc2") && e.contains("3 vertices") && e.contains("250"),
        "{e}"
    );
    let e = bake(
        "attach = [{ collider = \"body\", pin = [\"collar\"] }]",
        "attach = [{ collider = \"mannequin\", pin = [\"collar\"] }]",
    );
    assert!(e.contains("mannequin") && e.contains("body"), "{e}");
    let e = bake(
        "attach = [{ collider = \"body\", pin = [\"collar\"] }]",
        "attach = [{ collider = \"body\", body = \"body\", pin = [\"collar\"] }]",
    );
    assert!(e.contains("one `body` or one `collider`"), "{e}");
    let e = bake(
        "shape = \"mesh\"\nmesh = \"body.obj\"\nanimation = \"body.abc\"",
        "shape = \"sphere\"\nradius = 0.3",
    );
    assert!(e.contains("a sphere") && e.contains("only a mesh"), "{e}");
    let e = bake(
        "animation = \"body.abc\"",
        "animation = \"body.abc\"\nkeys = [{ time = 0.0 }]",
    );
    assert!(e.contains("cannot also have keys"), "{e}");
}

/// A cape bake killed mid-way resumes to the same bytes: a deforming collider's checkpoint holds
/// its animation's two times, from which its vertices follow.
#[test]
fn a_cape_bake_killed_mid_way_resumes_to_bit_identical_caches() {
    let dir = tempfile::tempdir().unwrap();
    let bake = |out: &Path, extra: &[&str], fault: Option<&str>| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_weft"));
        c.arg("bake")
            .arg(cape_scene())
            .args([
                "--frames",
                "12",
                "--format",
                "pc2,abc",
                "--progress",
                "none",
            ])
            .args(["--checkpoint-every", "4", "-o"])
            .arg(out)
            .args(extra);
        match fault {
            Some(f) => c.env("WEFT_FAULT", f),
            None => c.env_remove("WEFT_FAULT"),
        };
        c.output().unwrap()
    };
    let reference = dir.path().join("reference");
    let done = bake(&reference, &[], None);
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    let out = dir.path().join("killed");
    assert!(!bake(&out, &[], Some("frame:10")).status.success());
    let resumed = bake(&out, &["--resume"], None);
    let log = String::from_utf8_lossy(&resumed.stderr);
    assert!(
        resumed.status.success() && log.contains("resumed after frame 8 "),
        "{log}"
    );
    for f in ["cape.pc2", "cape.abc", "cape_rest.obj"] {
        assert!(
            std::fs::read(reference.join(f)).unwrap() == std::fs::read(out.join(f)).unwrap(),
            "{f} differs after the resume"
        );
    }
}

/// Blender's glTF of the same rig (`body.glb`: the mesh, its skin of two joints, their sampled
/// animation), skinned by weft, is where Blender's own Alembic of the deformation has the body:
/// within 0.1 mm at each of the 76 frames. And a collider animated by that glTF deforms.
#[test]
fn weft_skins_blenders_gltf_where_blender_deforms_the_body() {
    let dir = cape_scene().parent().unwrap().to_path_buf();
    let skinned = weft_importers::gltf::read_animation(&dir.join("body.glb"), &[], 25.0)
        .unwrap()
        .expect("the glTF is animated");
    let blender = weft_exporters::abc::read_meshes(&dir.join("body.abc"))
        .unwrap()
        .remove(0);
    assert_eq!(skinned.frames.len(), blender.samples.len());
    // The glTF's vertices against the Alembic's, matched by where they are at frame 0.
    let rest = &blender.samples[0];
    let near = |p: &[f64; 3], q: &[f32; 3]| {
        (0..3)
            .map(|k| (p[k] - q[k] as f64).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let map: Vec<usize> = skinned.frames[0]
        .iter()
        .map(|p| {
            let (j, d) = rest
                .iter()
                .enumerate()
                .map(|(j, q)| (j, near(p, q)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            assert!(
                d < 1e-5,
                "a glTF vertex {d} m from every Alembic vertex at rest"
            );
            j
        })
        .collect();
    let mut worst = 0.0f64;
    for (f, (frame, times)) in skinned.frames.iter().zip(&skinned.times).enumerate() {
        assert!((times - blender.times[f]).abs() < 1e-6);
        for (p, &j) in frame.iter().zip(&map) {
            worst = worst.max(near(p, &blender.samples[f][j]));
        }
    }
    eprintln!("weft skinning against Blender deformation: worst {worst:.2e} m");
    assert!(
        worst < 1e-4,
        "weft skinning is {worst} m from Blender deformation"
    );

    let text = std::fs::read_to_string(cape_scene()).unwrap().replace(
        "mesh = \"body.obj\"\nanimation = \"body.abc\"",
        "mesh = \"body.glb\"\nanimation = \"body.glb\"",
    );
    let file = dir.join("scene-glb.toml");
    let scene = Scene::parse(&file, &text).unwrap();
    let mut s = scene.clone();
    if let weft::scene::ShapeSpec::Mesh {
        mesh, animation, ..
    } = &mut s.colliders[0].shape
    {
        *mesh = dir.join(&*mesh);
        *animation = animation.as_ref().map(|a| dir.join(a));
    }
    let body = s.colliders[0].build(25.0).unwrap();
    assert!(body.deforms());
    let frames = &body.animation().unwrap().frames;
    let lift = frames[40]
        .iter()
        .zip(&frames[0])
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    assert!(lift > 0.2, "the body moved {lift} m by frame 40");
}
