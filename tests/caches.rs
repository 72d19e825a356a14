//! Caches: every format a bake writes holds the same frames in the file's vertex order, and
//! converting between formats is lossless (float32).

use weft::caches;
use weft::{bake, demo};

#[test]
fn every_format_holds_the_same_frames_and_converts_losslessly() {
    let dir = tempfile::tempdir().unwrap();
    let mut loaded = demo::load("tablecloth", 6).unwrap();
    loaded.scene.frames = 4;
    loaded.scene.output.formats = weft_exporters::Format::ALL.to_vec();
    let out = dir.path().join("out");
    bake::bake(&loaded, &out, |_, _| {}).unwrap();
    let pc2 = caches::read(&out.join("tablecloth.pc2"), 25.0).unwrap();
    let mdd = caches::read(&out.join("tablecloth.mdd"), 25.0).unwrap();
    assert_eq!(pc2, mdd, "PC2 and MDD hold the same frames and times");
    let usd = caches::read(&out.join("tablecloth.usda"), 25.0).unwrap();
    assert_eq!(pc2, usd, "the USD stage holds the same frames and times");
    let mcc = caches::read(&out.join("tablecloth.xml"), 25.0).unwrap();
    assert_eq!(pc2, mcc, "the Maya cache holds the same frames and times");
    // glTF stores displacements from rest: equal to float32 rounding of rest + (x − rest).
    let glb = caches::read(&out.join("tablecloth.glb"), 25.0).unwrap();
    assert_eq!(
        (glb.vertices, glb.times.clone()),
        (pc2.vertices, pc2.times.clone())
    );
    for (a, b) in glb.frames.iter().flatten().zip(pc2.frames.iter().flatten()) {
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() < 1e-6, "{a:?} vs {b:?}");
        }
    }
    // The OBJ frames as a sequence: the same frames to the digits OBJ keeps.
    let objs = caches::read(&out.join("tablecloth_obj_plain"), 25.0).unwrap();
    assert_eq!(
        (objs.vertices, objs.times.clone()),
        (pc2.vertices, pc2.times.clone())
    );
    for (a, b) in objs
        .frames
        .iter()
        .flatten()
        .zip(pc2.frames.iter().flatten())
    {
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() < 1e-6, "{a:?} vs {b:?}");
        }
    }
    let abc = caches::read(&out.join("tablecloth.abc"), 25.0).unwrap();
    assert_eq!(
        pc2, abc,
        "the Alembic archive holds the same frames and times"
    );
    // The glTF's animation read as any glTF's (morph targets and their weights, sampled at
    // 25 fps): the same frames.
    let anim = weft_importers::gltf::read_animation(&out.join("tablecloth.glb"), &[], 25.0)
        .unwrap()
        .expect("an animated GLB");
    assert_eq!(anim.frames.len(), pc2.frames.len());
    for (a, b) in anim
        .frames
        .iter()
        .flatten()
        .zip(pc2.frames.iter().flatten())
    {
        for k in 0..3 {
            assert!((a[k] - b[k] as f64).abs() < 1e-6, "{a:?} vs {b:?}");
        }
    }
    assert_eq!((pc2.vertices, pc2.frames.len()), (49, 5));
    assert_eq!(pc2.times, vec![0.0, 0.04, 0.08, 0.12, 0.16]);
    // The OBJ frames say the same, to the digits OBJ keeps.
    for (k, frame) in pc2.frames.iter().enumerate() {
        let obj = weft_importers::load(
            &out.join("tablecloth_obj")
                .join(weft_exporters::obj::frame_name("tablecloth", k)),
        )
        .unwrap();
        for (p, q) in obj.mesh.positions.iter().zip(frame) {
            let p = [p.x as f32, p.y as f32, p.z as f32];
            assert!(
                (0..3).all(|k| (p[k] - q[k]).abs() < 1e-6),
                "frame {k}: {p:?} vs {q:?}"
            );
        }
    }
    // Conversion between every pair of formats is lossless in float32 (GLB: within 1e-6 m, it
    // stores displacements from rest).
    let rest = weft_importers::load(&out.join("tablecloth_rest.obj")).unwrap();
    let formats = ["pc2", "mdd", "xml", "usda", "glb"];
    for from in formats {
        let source = caches::read(&out.join(format!("tablecloth.{from}")), 25.0).unwrap();
        for to in formats {
            let path = out.join(format!("from_{from}.{to}"));
            caches::write(&path, &source, 25.0, Some(&rest.file_faces)).unwrap();
            let back = caches::read(&path, 25.0).unwrap();
            assert_eq!(
                (back.vertices, back.frames.len()),
                (source.vertices, source.frames.len())
            );
            for (a, b) in back.times.iter().zip(&source.times) {
                assert!((a - b).abs() < 1e-6, "{from} → {to}: times {a} vs {b}");
            }
            for (a, b) in back
                .frames
                .iter()
                .flatten()
                .zip(source.frames.iter().flatten())
            {
                for k in 0..3 {
                    let tolerance = if from == "glb" || to == "glb" {
                        1e-6
                    } else {
                        0.0
                    };
                    assert!(
                        (a[k] - b[k]).abs() <= tolerance,
                        "{from} → {to}: {a:?} vs {b:?}"
                    );
                }
            }
        }
    }
    // An OBJ sequence needs the rest mesh's faces.
    let err = caches::write(&out.join("seq"), &pc2, 25.0, None).unwrap_err();
    assert!(err.to_string().contains("--rest"), "{err}");
    // Bad input names the file and what is wrong.
    let bytes = std::fs::read(out.join("tablecloth.mdd")).unwrap();
    std::fs::write(out.join("cut.mdd"), &bytes[..bytes.len() - 7]).unwrap();
    let err = caches::read(&out.join("cut.mdd"), 25.0)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("cut.mdd") && err.contains("truncated"),
        "{err}"
    );
    let err = caches::describe(&out.join("missing.pc2"), 25.0)
        .unwrap_err()
        .to_string();
    assert!(err.contains("missing.pc2"), "{err}");
}

/// `--up z --scale 100` turns and scales every file the same way, and USD says so in its header.
#[test]
fn up_axis_and_scale_apply_to_every_format() {
    let dir = tempfile::tempdir().unwrap();
    let mut loaded = demo::load("tablecloth", 4).unwrap();
    loaded.scene.frames = 1;
    loaded.scene.output.formats = ["pc2", "mdd", "mcc", "usd", "gltf", "obj"]
        .map(|f| f.parse().unwrap())
        .to_vec();
    loaded.scene.output.up = weft_exporters::Up::Z;
    loaded.scene.output.scale = 100.0;
    let out = dir.path().join("out");
    bake::bake(&loaded, &out, |_, _| {}).unwrap();
    let rest = &loaded.cloths[0].model.rest_positions;
    let pc2 = caches::read(&out.join("tablecloth.pc2"), 25.0).unwrap();
    for (p, q) in rest.iter().zip(&pc2.frames[0]) {
        let want = [p.x * 100.0, -p.z * 100.0, p.y * 100.0];
        for k in 0..3 {
            assert!((q[k] as f64 - want[k]).abs() < 1e-4, "{q:?} vs {want:?}");
        }
    }
    assert_eq!(
        caches::read(&out.join("tablecloth.mdd"), 25.0).unwrap(),
        pc2
    );
    assert_eq!(
        caches::read(&out.join("tablecloth.usda"), 25.0).unwrap(),
        pc2
    );
    assert_eq!(
        caches::read(&out.join("tablecloth.xml"), 25.0).unwrap(),
        pc2
    );
    // A new GLB is placed like the other files (no root node turning it).
    let glb = caches::read(&out.join("tablecloth.glb"), 25.0).unwrap();
    for (a, b) in glb.frames.iter().flatten().zip(pc2.frames.iter().flatten()) {
        assert!(
            (0..3).all(|k| (a[k] - b[k]).abs() < 1e-4),
            "GLB {a:?} vs PC2 {b:?}"
        );
    }
    // The rest mesh and the OBJ frames too, every coordinate.
    let obj_frame = |path: std::path::PathBuf| {
        let m = weft_importers::load(&path).unwrap();
        m.file_to_sim
            .iter()
            .map(|&s| {
                let p = m.mesh.positions[s as usize];
                [p.x as f32, p.y as f32, p.z as f32]
            })
            .collect::<Vec<_>>()
    };
    for (k, path) in [
        out.join("tablecloth_rest.obj"),
        out.join("tablecloth_obj")
            .join(weft_exporters::obj::frame_name("tablecloth", 1)),
    ]
    .into_iter()
    .enumerate()
    {
        for (a, b) in obj_frame(path).iter().zip(&pc2.frames[k]) {
            assert!(
                (0..3).all(|i| (a[i] - b[i]).abs() < 1e-3),
                "OBJ {a:?} vs PC2 {b:?}"
            );
        }
    }
    let usda = std::fs::read_to_string(out.join("tablecloth.usda")).unwrap();
    assert!(
        usda.contains("upAxis = \"Z\"") && usda.contains("metersPerUnit = 0.01"),
        "{}",
        &usda[..300]
    );
}

/// OBJ frames keep what the input OBJ had: material library, materials, groups, texture
/// coordinates (with a UV seam), and normals recomputed per frame; the plain variant has none.
#[test]
fn obj_frames_keep_the_inputs_texture_groups_and_materials() {
    let dir = tempfile::tempdir().unwrap();
    let obj =
        "mtllib cloth.mtl\nv -0.5 1 -0.5\nv 0.5 1 -0.5\nv 0.5 1 0.5\nv -0.5 1 0.5\nv 0.5 1 -0.5\n\
               vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0.9 0\nvn 0 1 0\ng sheet\nusemtl cotton\n\
               f 1/1/1 4/4/1 3/3/1\ng corner\nf 1/1/1 3/3/1 5/5/1\n";
    std::fs::write(dir.path().join("sheet.obj"), obj).unwrap();
    let scene = "frames = 2\n[output]\nformats = [\"obj\", \"obj-plain\", \"pc2\"]\n[[cloth]]\nname = \"sheet\"\nmesh = \"sheet.obj\"\npin = [\"corner\"]\n";
    std::fs::write(dir.path().join("scene.toml"), scene).unwrap();
    let loaded = weft::scene::Scene::load(&dir.path().join("scene.toml")).unwrap();
    let out = dir.path().join("out");
    bake::bake(&loaded, &out, |_, _| {}).unwrap();
    let frame = std::fs::read_to_string(out.join("sheet_obj").join("sheet_0002.obj")).unwrap();
    assert!(
        frame.contains("mtllib cloth.mtl") && frame.contains("usemtl cotton"),
        "{frame}"
    );
    assert!(
        frame.contains("g sheet") && frame.contains("g corner"),
        "{frame}"
    );
    assert_eq!(frame.lines().filter(|l| l.starts_with("vt ")).count(), 5);
    assert_eq!(frame.lines().filter(|l| l.starts_with("vn ")).count(), 5);
    assert!(
        frame.contains("f 1/1/1 4/4/4 3/3/3") && frame.contains("f 1/1/1 3/3/3 5/5/5"),
        "{frame}"
    );
    // Its positions are the cache's, and it reads back as the same mesh.
    let back = weft_importers::load(&out.join("sheet_obj").join("sheet_0002.obj")).unwrap();
    let pc2 = caches::read(&out.join("sheet.pc2"), 25.0).unwrap();
    for (k, &sim) in back.file_to_sim.iter().enumerate() {
        let p = back.mesh.positions[sim as usize];
        let p = [p.x as f32, p.y as f32, p.z as f32];
        assert!(
            (0..3).all(|i| (p[i] - pc2.frames[2][k][i]).abs() < 1e-6),
            "{p:?}"
        );
    }
    let plain =
        std::fs::read_to_string(out.join("sheet_obj_plain").join("sheet_0002.obj")).unwrap();
    assert!(!plain.contains("vt ") && !plain.contains("usemtl") && plain.contains("f 1 4 3"));
}

/// A cloth read from the user's glTF is written back into that file: the table, the camera,
/// materials and textures (external and embedded) stay, the cloth node's mesh gains one morph
/// target (position and normal) per frame, and the GLB plays back the simulated positions; with
/// `--up z --scale 100` the whole scene turns and scales under one new root.
#[test]
fn a_gltf_cloth_is_written_back_into_its_own_file() {
    let scene =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/gltf-table/scene.toml");
    for (up, scale) in [("y", 1.0), ("z", 100.0)] {
        let dir = tempfile::tempdir().unwrap();
        let mut loaded = weft::scene::Scene::load(&scene).unwrap();
        loaded.scene.frames = 5;
        loaded.scene.output.formats = vec!["gltf".parse().unwrap(), "pc2".parse().unwrap()];
        loaded.scene.output.up = up.parse().unwrap();
        loaded.scene.output.scale = scale;
        bake::bake(&loaded, dir.path(), |_, _| {}).unwrap();
        let glb = dir.path().join("cloth.glb");
        let pc2 = caches::read(&dir.path().join("cloth.pc2"), 25.0).unwrap();
        let played = caches::read(&glb, 25.0).unwrap();
        assert_eq!(
            (played.vertices, played.times.clone()),
            (169, pc2.times.clone())
        );
        for (a, b) in played
            .frames
            .iter()
            .flatten()
            .zip(pc2.frames.iter().flatten())
        {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 2e-6 * scale as f32, "{a:?} vs {b:?}");
            }
        }
        // The cloth moved (it fell onto the table) and the GLB shows it moving.
        let h = if up == "y" { 1 } else { 2 };
        assert!(played.frames[5][0][h] < played.frames[0][0][h] - 0.01 * scale as f32);
        let raw = weft_importers::gltf::read_raw(&glb).unwrap().json;
        let names: Vec<&str> = raw["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|n| n["name"].as_str())
            .collect();
        assert!(
            names.starts_with(&["Table", "Cloth", "Camera"]),
            "{names:?}"
        );
        assert_eq!(raw["materials"].as_array().unwrap().len(), 2);
        assert_eq!(raw["cameras"].as_array().unwrap().len(), 1);
        for image in raw["images"].as_array().unwrap() {
            assert!(
                image["bufferView"].is_u64()
                    && image["mimeType"] == "image/png"
                    && image.get("uri").is_none()
            );
        }
        let cloth = &raw["meshes"][0]["primitives"][0];
        assert_eq!(cloth["targets"].as_array().unwrap().len(), 5);
        assert!(
            cloth["targets"][0]["NORMAL"].is_u64() && cloth["attributes"]["TEXCOORD_0"].is_u64()
        );
        assert!(
            raw["meshes"][1]["primitives"][0].get("targets").is_none(),
            "the table is untouched"
        );
        let root = raw["scenes"][0]["nodes"].as_array().unwrap();
        assert_eq!(root.len(), if up == "y" { 3 } else { 1 });
    }
}

/// Rigid bodies go to the caches that have nodes: in the GLB as a node with a mesh of the body's
/// shape and translation/rotation tracks; in USD as a stage of time-sampled xforms; and as JSON.
#[test]
fn bodies_are_written_as_animated_nodes() {
    let dir = tempfile::tempdir().unwrap();
    let mut loaded = demo::load("hammock", 8).unwrap();
    loaded.scene.frames = 12;
    loaded.scene.output.formats = vec!["gltf".parse().unwrap(), "usd".parse().unwrap()];
    bake::bake(&loaded, dir.path(), |_, _| {}).unwrap();
    let raw = weft_importers::gltf::read_raw(&dir.path().join("hammock.glb"))
        .unwrap()
        .json;
    let nodes = raw["nodes"].as_array().unwrap();
    let ball = nodes
        .iter()
        .position(|n| n["name"] == "ball")
        .expect("a node for the ball");
    assert!(nodes[ball]["mesh"].is_u64());
    let channels = raw["animations"][0]["channels"].as_array().unwrap();
    for path in ["translation", "rotation"] {
        let c = channels
            .iter()
            .find(|c| c["target"]["node"] == ball && c["target"]["path"] == path)
            .unwrap_or_else(|| panic!("no {path} track for the ball"));
        let sampler = &raw["animations"][0]["samplers"][c["sampler"].as_u64().unwrap() as usize];
        let output = &raw["accessors"][sampler["output"].as_u64().unwrap() as usize];
        assert_eq!(output["count"], 13);
    }
    // The cloth still reads back as the cache (the ball's node is not part of it).
    let cache = caches::read(&dir.path().join("hammock.glb"), 25.0).unwrap();
    assert_eq!(cache.frames.len(), 13);
    assert_eq!(cache.vertices, loaded.cloths[0].imported.file_to_sim.len());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("bodies.json")).unwrap())
            .unwrap();
    assert_eq!(json["frames"].as_array().unwrap().len(), 13);
    let usda = std::fs::read_to_string(dir.path().join("bodies.usda")).unwrap();
    assert!(usda.contains("def Sphere \"shape\"") && usda.contains("xformOp:orient.timeSamples"));
}

/// `--up z --scale 100` for rigid bodies: each translation (x, y, z) becomes 100 (x, −z, y)
/// and each rotation q becomes r q, r the quarter turn about +X that takes +Y up to +Z. Fails
/// if the bodies skip the up axis or the scale, or turn the other way.
#[test]
fn bodies_follow_the_up_axis_and_scale() {
    let bake_bodies = |up: &str, scale: f64| {
        let dir = tempfile::tempdir().unwrap();
        let mut loaded = demo::load("hammock", 6).unwrap();
        loaded.scene.frames = 3;
        loaded.scene.output.formats = vec!["pc2".parse().unwrap()];
        loaded.scene.output.up = up.parse().unwrap();
        loaded.scene.output.scale = scale;
        bake::bake(&loaded, dir.path(), |_, _| {}).unwrap();
        let text = std::fs::read_to_string(dir.path().join("bodies.json")).unwrap();
        serde_json::from_str::<serde_json::Value>(&text).unwrap()
    };
    let (y_up, z_up) = (bake_bodies("y", 1.0), bake_bodies("z", 100.0));
    let h = std::f64::consts::FRAC_1_SQRT_2;
    for (a, b) in y_up["frames"]
        .as_array()
        .unwrap()
        .iter()
        .zip(z_up["frames"].as_array().unwrap())
    {
        let f = |v: &serde_json::Value| -> Vec<f64> {
            v.as_array()
                .unwrap()
                .iter()
                .map(|c| c.as_f64().unwrap())
                .collect()
        };
        let (t, u) = (
            f(&a["bodies"][0]["translation"]),
            f(&b["bodies"][0]["translation"]),
        );
        let want = [100.0 * t[0], -100.0 * t[2], 100.0 * t[1]];
        assert!(
            (0..3).all(|k| (u[k] - want[k]).abs() < 1e-3),
            "{u:?} vs {want:?}"
        );
        // r = (sin 45°, 0, 0, cos 45°) as (x, y, z, w); r q by the Hamilton product.
        let (q, p) = (
            f(&a["bodies"][0]["rotation_xyzw"]),
            f(&b["bodies"][0]["rotation_xyzw"]),
        );
        let (qx, qy, qz, qw) = (q[0], q[1], q[2], q[3]);
        let want = [
            h * qw + h * qx,
            h * qy - h * qz,
            h * qz + h * qy,
            h * qw - h * qx,
        ];
        assert!(
            (0..4).all(|k| (p[k] - want[k]).abs() < 1e-5),
            "{p:?} vs {want:?}"
        );
    }
    assert_eq!(z_up["up"], "z");
    assert_eq!(z_up["units_per_metre"], 100.0);
}

/// A bake that goes unstable, through `bake` as the CLI runs it: every file it leaves is valid
/// and holds the frames before the instability and no other, USD's `endTimeCode` included (it
/// was fixed at the scene's frame count when the stage opened), and no temporary file is left.
#[test]
fn an_unstable_bake_leaves_every_file_valid_and_consistent() {
    let dir = tempfile::tempdir().unwrap();
    let mut loaded = demo::load("tablecloth", 8).unwrap();
    loaded.scene.frames = 30;
    loaded.scene.output.formats = weft_exporters::Format::ALL.to_vec();
    // Symplectic Euler at one 40 ms step a frame: far past its limit for cotton.
    loaded.scene.solver.method = weft_core::Method::Explicit;
    loaded.scene.solver.substeps = 1;
    let out = dir.path().join("out");
    let err = bake::bake(&loaded, &out, |_, _| {})
        .err()
        .expect("the bake goes unstable");
    let unstable = err
        .chain()
        .find_map(|c| c.downcast_ref::<weft_core::Unstable>())
        .expect("the error is the instability")
        .clone();
    let held = unstable.frame; // frames 0..held−1 were written
    assert!((1..30).contains(&held), "unstable at frame {held}");
    let pc2 = caches::read(&out.join("tablecloth.pc2"), 25.0).unwrap();
    assert_eq!(
        pc2.frames.len(),
        held,
        "PC2: the rest pose and frames 1..{}",
        held - 1
    );
    assert!(pc2.frames.iter().flatten().flatten().all(|c| c.is_finite()));
    for file in [
        "tablecloth.mdd",
        "tablecloth.usda",
        "tablecloth.xml",
        "tablecloth.glb",
    ] {
        let cache = caches::read(&out.join(file), 25.0).unwrap();
        assert_eq!(cache.frames.len(), held, "{file}");
        assert_eq!(cache.times, pc2.times, "{file}");
    }
    let usda = std::fs::read_to_string(out.join("tablecloth.usda")).unwrap();
    let end: usize = usda
        .lines()
        .find_map(|l| l.trim().strip_prefix("endTimeCode = "))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert_eq!(
        end,
        held - 1,
        "USD's endTimeCode is the last frame it holds"
    );
    let objs = std::fs::read_dir(out.join("tablecloth_obj"))
        .unwrap()
        .count();
    assert_eq!(objs, held);
    let leftovers: Vec<_> = walk(&out)
        .into_iter()
        .filter(|p| p.file_name().unwrap().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            out.extend(walk(&path));
        }
        out.push(path);
    }
    out
}

/// An injected write error: the PC2's temporary file is /dev/full, so its writes fail as on a
/// full disk. The bake stops with an error naming the file, the cause and the frames kept (no
/// panic); the PC2 leaves nothing behind (no final file, no temporary one), and the other caches
/// are completed, valid, with the frames before the failure.
#[cfg(target_os = "linux")]
#[test]
fn a_full_disk_stops_the_bake_naming_the_file_and_the_cause() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    let pc2 = out.join("tablecloth.pc2");
    std::os::unix::fs::symlink("/dev/full", weft_exporters::temporary_path(&pc2)).unwrap();
    let mut loaded = demo::load("tablecloth", 8).unwrap();
    loaded.scene.frames = 40;
    loaded.scene.output.formats = vec![
        "pc2".parse().unwrap(),
        "usd".parse().unwrap(),
        "mdd".parse().unwrap(),
    ];
    let err = bake::bake(&loaded, &out, |_, _| {})
        .err()
        .expect("the write fails");
    let message = format!("{err:#}");
    assert!(
        message.contains("tablecloth.pc2")
            && message.contains("No space left")
            && message.contains("writing frame"),
        "{message}"
    );
    assert!(!pc2.exists(), "no PC2 under its final name");
    let leftovers: Vec<_> = walk(&out)
        .into_iter()
        .filter(|p| p.file_name().unwrap().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    // No checkpoint was due yet (one every 30 s): nothing to resume, no journal left.
    assert!(
        !out.join(".weft-resume").exists(),
        "a journal without a checkpoint"
    );
    let usd = caches::read(&out.join("tablecloth.usda"), 25.0).unwrap();
    let mdd = caches::read(&out.join("tablecloth.mdd"), 25.0).unwrap();
    assert!(
        usd.frames.len() >= 2 && usd.frames.len() < 41,
        "{} frames",
        usd.frames.len()
    );
    assert_eq!(usd, mdd, "the kept caches agree");
}

/// A cloth made of three primitives on two nodes (one node scaled and moved, one mesh's two
/// primitives with a morph target of their own, as glTF wants: the same count in a mesh) written back into its glTF: the GLB plays back the PC2 cache (the
/// nodes' transforms undone into each primitive's space), the existing target stays first and
/// unchanged, each primitive gains one target per later frame, and every node keeps its name and
/// transform. A copy goes to CARGO_TARGET_TMPDIR for the Khronos validator in CI.
#[test]
fn a_multi_primitive_multi_node_gltf_cloth_is_written_back() {
    let dir = tempfile::tempdir().unwrap();
    let quad = |x0: f32| -> Vec<f32> {
        [
            [x0, 1.0, 0.0],
            [x0 + 0.2, 1.0, 0.0],
            [x0 + 0.2, 1.0, 0.2],
            [x0, 1.0, 0.2],
        ]
        .concat()
    };
    let lift: Vec<f32> = [[0.0, 0.01, 0.0]; 4].concat();
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    for floats in [quad(0.0), lift.clone(), quad(0.4), quad(-0.6)] {
        views.push(serde_json::json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": 48, "target": 34962}));
        bin.extend(floats.iter().flat_map(|f| f.to_le_bytes()));
    }
    views.push(serde_json::json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": 12, "target": 34963}));
    bin.extend([0u16, 1, 2, 0, 2, 3].iter().flat_map(|i| i.to_le_bytes()));
    let position = |view: usize, x0: f32| {
        serde_json::json!({"bufferView": view, "componentType": 5126, "count": 4, "type": "VEC3",
            "min": [x0, 1.0, 0.0], "max": [x0 + 0.2, 1.0, 0.2]})
    };
    let gltf = serde_json::json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [
            {"name": "left", "mesh": 0},
            {"name": "right", "mesh": 1, "translation": [0.0, 0.5, 0.0], "scale": [2.0, 2.0, 2.0]}
        ],
        "meshes": [
            {"name": "pair", "weights": [0.0], "primitives": [
                {"attributes": {"POSITION": 0}, "indices": 4, "targets": [{"POSITION": 1}]},
                {"attributes": {"POSITION": 2}, "indices": 4, "targets": [{"POSITION": 1}]}
            ]},
            {"name": "single", "primitives": [{"attributes": {"POSITION": 3}, "indices": 4}]}
        ],
        "accessors": [
            position(0, 0.0),
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [0.0, 0.01, 0.0], "max": [0.0, 0.01, 0.0]},
            position(2, 0.4),
            position(3, -0.6),
            {"bufferView": 4, "componentType": 5123, "count": 6, "type": "SCALAR"}
        ],
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len(), "uri": "pieces.bin"}]
    });
    std::fs::write(dir.path().join("pieces.bin"), &bin).unwrap();
    std::fs::write(dir.path().join("pieces.gltf"), gltf.to_string()).unwrap();
    let scene = "frames = 3\n[output]\nformats = [\"gltf\", \"pc2\"]\n[[cloth]]\nname = \"pieces\"\nmesh = \"pieces.gltf\"\n";
    std::fs::write(dir.path().join("scene.toml"), scene).unwrap();
    let loaded = weft::scene::Scene::load(&dir.path().join("scene.toml")).unwrap();
    let out = dir.path().join("out");
    bake::bake(&loaded, &out, |_, _| {}).unwrap();
    let glb = out.join("pieces.glb");
    let pc2 = caches::read(&out.join("pieces.pc2"), 25.0).unwrap();
    let played = caches::read(&glb, 25.0).unwrap();
    assert_eq!((played.vertices, played.frames.len()), (12, 4));
    for (a, b) in played
        .frames
        .iter()
        .flatten()
        .zip(pc2.frames.iter().flatten())
    {
        assert!(
            (0..3).all(|k| (a[k] - b[k]).abs() < 2e-6),
            "GLB {a:?} vs PC2 {b:?}"
        );
    }
    // The scaled node's piece starts at its world place, 2 × (−0.6 … −0.4) + 0.5 up, and falls.
    let right = &pc2.frames[0][8..12];
    assert!(
        (right[0][0] + 1.2).abs() < 1e-6 && (right[0][1] - 2.5).abs() < 1e-6,
        "{right:?}"
    );
    assert!(pc2.frames[3][8][1] < pc2.frames[0][8][1] - 0.01);
    let raw = weft_importers::gltf::read_raw(&glb).unwrap().json;
    let meshes = raw["meshes"].as_array().unwrap();
    let targets = |m: usize, p: usize| {
        raw["meshes"][m]["primitives"][p]["targets"]
            .as_array()
            .unwrap()
            .len()
    };
    assert_eq!((targets(0, 0), targets(0, 1), targets(1, 0)), (4, 4, 3));
    assert_eq!(meshes[0]["weights"].as_array().unwrap().len(), 4);
    // The user's own target is still the first, with its data.
    let first = raw["meshes"][0]["primitives"][0]["targets"][0]["POSITION"]
        .as_u64()
        .unwrap();
    let accessor = &raw["accessors"][first as usize];
    assert_eq!(
        (accessor["max"][1].as_f64(), accessor["count"].as_u64()),
        (Some(0.01), Some(4))
    );
    let nodes = raw["nodes"].as_array().unwrap();
    let right = nodes.iter().find(|n| n["name"] == "right").unwrap();
    assert_eq!(right["scale"], serde_json::json!([2.0, 2.0, 2.0]));
    assert!(nodes.iter().any(|n| n["name"] == "left"));
    let keep = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("multi-primitive.glb");
    std::fs::copy(&glb, keep).unwrap();
    // A mesh whose primitives disagree on their number of targets is not glTF: refused by name.
    let mut bad = gltf.clone();
    bad["meshes"][0]["primitives"][1]
        .as_object_mut()
        .unwrap()
        .remove("targets");
    std::fs::write(dir.path().join("pieces.gltf"), bad.to_string()).unwrap();
    let err = weft::scene::Scene::load(&dir.path().join("scene.toml"))
        .err()
        .unwrap();
    let message = format!("{err:#}");
    assert!(
        message.contains("pieces.gltf") && message.contains("0 morph targets"),
        "{message}"
    );
}
