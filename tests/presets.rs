//! Presets: user folders next to the built-in ones, in scene files and on the command line.

#[test]
fn a_scene_uses_a_user_preset_and_a_bad_one_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let fabrics = dir.path().join("fabrics");
    std::fs::create_dir(&fabrics).unwrap();
    let felt = "name = \"felt\"\ndescription = \"Wool felt\"\nsource = \"estimated\"\n[material]\ndensity = 0.6\nstretch = 3000.0\nshear = 200.0\nbending = 2e-4\ndamping = 2e-3\nfriction = 0.9\nthickness = 3e-3\n";
    std::fs::write(fabrics.join("felt.toml"), felt).unwrap();
    std::fs::write(
        dir.path().join("sheet.obj"),
        "v 0 1 0\nv 1 1 0\nv 1 1 1\nv 0 1 1\nf 1 2 3 4\n",
    )
    .unwrap();
    let scene = "presets = [\"fabrics\"]\n[[cloth]]\nname = \"s\"\nmesh = \"sheet.obj\"\npreset = \"felt\"\n";
    std::fs::write(dir.path().join("scene.toml"), scene).unwrap();
    let loaded = weft::scene::Scene::load(&dir.path().join("scene.toml")).unwrap();
    assert_eq!(loaded.cloths[0].model.material.density, 0.6);
    // A user preset of a built-in name replaces it; a bad one names its file and parameter.
    std::fs::write(
        fabrics.join("bad.toml"),
        felt.replace("felt", "cotton")
            .replace("density = 0.6", "density = -1.0"),
    )
    .unwrap();
    let err = weft::scene::Scene::load(&dir.path().join("scene.toml"))
        .err()
        .expect("a bad preset must be refused");
    let text = format!("{err:#}");
    assert!(
        text.contains("bad.toml") && text.contains("density"),
        "{text}"
    );
    let library = weft_presets::Library::built_in();
    assert!(library.get("cotton").unwrap().describe().contains("N·m/m"));
}

/// The Peirce / ASTM D1388 cantilever test on the presets: the simulated overhang matches the
/// elastica's within 3 % at 10, 20 and 40 elements, the recovered rigidity G = W c³ is the
/// preset's bending rigidity within 10 % (Peirce's formula is itself an approximation), and the
/// stiffer fabric needs the longer overhang.
#[test]
fn the_cantilever_test_recovers_each_presets_rigidity() {
    let settings = weft_core::SolverSettings::default();
    let mut overhangs = Vec::new();
    for name in ["silk", "cotton", "denim"] {
        let preset = weft_presets::get(name).unwrap();
        for n in [10, 20, 40] {
            let r = weft::textile::cantilever(&preset, &settings, n).unwrap();
            assert!(r.relative_error < 0.03, "{name} at {n}: {r:?}");
            let ratio = r.flexural_rigidity_nm / r.preset_bending_nm;
            assert!((ratio - 1.0).abs() < 0.1, "{name} at {n}: G/B = {ratio}");
            if n == 20 {
                overhangs.push(r.overhang_m);
            }
        }
    }
    assert!(
        overhangs[0] < overhangs[1] && overhangs[1] < overhangs[2],
        "{overhangs:?}"
    );
}

/// The Cusick drapemeter orders the fabrics as they drape (silk below cotton below denim), the
/// shadow is bounded by the disc and the flat specimen, and cotton's and denim's coefficients
/// change by under 3 points between two mesh resolutions.
#[test]
fn the_cusick_drapemeter_orders_the_fabrics() {
    let library = weft_presets::Library::built_in();
    let dc = |name: &str, rings: usize| {
        let (r, _, _) =
            weft::textile::cusick(&library.get(name).unwrap(), &Default::default(), rings).unwrap();
        assert!(r.final_speed < 0.01, "{name} settled: {}", r.final_speed);
        assert!(
            (0.0..100.0).contains(&r.drape_coefficient),
            "{name}: {}",
            r.drape_coefficient
        );
        assert!((3..=20).contains(&r.nodes), "{name}: {} nodes", r.nodes);
        r.drape_coefficient
    };
    let (silk, cotton, denim) = (dc("silk", 18), dc("cotton", 18), dc("denim", 18));
    assert!(
        silk < cotton && cotton < denim,
        "silk {silk}, cotton {cotton}, denim {denim}"
    );
    for (name, coarse) in [("cotton", cotton), ("denim", denim)] {
        let fine = dc(name, 24);
        assert!(
            (fine - coarse).abs() < 3.0,
            "{name}: {coarse} at 18 rings, {fine} at 24"
        );
    }
}

/// Anisotropy: a strip cut along the warp bends with the warp's rigidity, one cut along the weft
/// (grain turned 90°) with the weft's, each matching the large-deflection elastica within 3 %
/// (measured: −1.7 % and −0.8 %), and a bias cut (45°) lies between them.
#[test]
fn warp_and_weft_bend_with_their_own_rigidities() {
    let settings = weft_core::SolverSettings::default();
    let base = weft_core::Material {
        bending: 5e-6,
        bending_weft: Some(2e-5),
        bending_hysteresis: 0.0,
        ..weft_core::Material::cotton()
    };
    let w = base.density * 9.81;
    // Long enough to bend far (L / c = 2.7 along the warp), short enough for the elastica's
    // shooting (the tip well above vertical).
    let length = 0.04;
    let drop = |grain: f64| {
        let m = weft_core::Material {
            grain_angle: grain,
            ..base.clone()
        };
        weft::references::settled_tip(&settings, 40, length, &m)
            .unwrap()
            .1
    };
    for (grain, b) in [(0.0, 5e-6), (90.0, 2e-5)] {
        let simulated = drop(grain);
        let expected = weft::references::elastica_tip_position(length, b, w)
            .1
            .abs();
        assert!(
            (simulated - expected).abs() < 0.03 * expected,
            "grain {grain}°: tip drop {simulated} m, elastica for B = {b} gives {expected}"
        );
    }
    let (warp, weft, bias) = (drop(0.0), drop(90.0), drop(45.0));
    assert!(
        weft < bias && bias < warp,
        "warp {warp}, bias {bias}, weft {weft}"
    );
}

/// Scale: the same preset on a strip twice as long (the same mesh, every length doubled, gravity
/// unchanged) bends as the elastica of the longer strip says, not as a scaled copy of the shorter:
/// no constant of the model hides a length or a vertex count. Both within 3 %.
#[test]
fn a_preset_on_a_mesh_scaled_twice_bends_as_physics_says() {
    let settings = weft_core::SolverSettings::default();
    let m = weft_core::Material {
        bending_hysteresis: 0.0,
        ..weft_core::Material::cotton()
    };
    let w = m.density * 9.81;
    let mut drops = Vec::new();
    for length in [0.02, 0.04] {
        let simulated = weft::references::settled_tip(&settings, 40, length, &m)
            .unwrap()
            .1;
        let expected = weft::references::elastica_tip_position(length, m.bending, w)
            .1
            .abs();
        assert!(
            (simulated - expected).abs() < 0.03 * expected,
            "{length} m: tip drop {simulated}, elastica {expected}"
        );
        drops.push(simulated);
    }
    // Far from a scaled copy: the longer strip droops proportionally much more.
    assert!(drops[1] > 3.0 * drops[0], "{drops:?}");
}
