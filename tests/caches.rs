//! Caches: every format a bake writes holds the same frames in the file's vertex order, and
//! converting between formats is lossless (float32).

use weft::caches;
use weft::{bake, demo};

#[test]
fn every_format_holds_the_same_frames_and_converts_losslessly() {
    let dir = tempfile::tempdir().unwrap();
    let mut loaded = demo::load("tablecloth", 6).unwrap();
    loaded.scene.frames = 4;
    loaded.scene.output.formats = weft::scene::FORMATS.iter().map(|f| f.to_string()).collect();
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
            assert!((p.x as f32 - q[0]).abs() < 1e-6 && (p.y as f32 - q[1]).abs() < 1e-6);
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
    loaded.scene.output.formats = vec!["pc2".into(), "mdd".into(), "mcc".into(), "usd".into()];
    loaded.scene.output.up = "z".into();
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
    let rest_obj = weft_importers::load(&out.join("tablecloth_rest.obj")).unwrap();
    assert!((rest_obj.mesh.positions[0].z - 110.0).abs() < 1e-3);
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
        assert!((p.y as f32 - pc2.frames[2][k][1]).abs() < 1e-6);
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
        loaded.scene.output.formats = vec!["gltf".into(), "pc2".into()];
        loaded.scene.output.up = up.into();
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
    loaded.scene.output.formats = vec!["gltf".into(), "usd".into()];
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
