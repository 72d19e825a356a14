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
/// (each the mean of three specimens) change by under 3 points between 18 and 30 rings (19 and
/// 31 built; 1184 and 3136 particles). Measured with fold friction (2026-12-18): cotton 60.8 %
/// at 18 rings, 60.8 ± 1.0 % at 24; denim (re-based on the measured 11 oz denim) 75.7 % at 18,
/// 73.3 ± 1.2 % at 24. Between resolutions the coefficient moves with the number of folds the
/// mesh favours (before fold friction, cotton at 19 / 21 / 24 / 26 / 31 / 36 rings gave 55.5 /
/// 53.6 / 51.7 / 53.9 / 54.2 / 53.3 % with 8 / 7 / 6 / 7 / 7 / 7 nodes). With edge springs it
/// locked: 63.5 % at 19 rings.
fn drape(name: &str, rings: usize, specimens: usize) -> f64 {
    let library = weft_presets::Library::built_in();
    let preset = library.get(name).unwrap();
    let (r, _, _) = weft::textile::cusick(&preset, &Default::default(), rings, specimens).unwrap();
    assert!(r.final_speed < 0.01, "{name} settled: {}", r.final_speed);
    // A drapemeter's cloth hangs in folds: a coefficient near 100 % is a cloth that did not
    // bend, near 0 % one that fell off or through the support, and 4–12 nodes is what woven
    // fabrics of this size throw (cotton: 6–8 at every resolution measured).
    assert!(
        (20.0..95.0).contains(&r.drape_coefficient),
        "{name}: {} %",
        r.drape_coefficient
    );
    assert!((4..=12).contains(&r.nodes), "{name}: {} nodes", r.nodes);
    r.drape_coefficient
}

/// The ordering, from one specimen each (the gaps, about 11 and 15 points with fold friction:
/// 49.7 / 60.8 / 75.7 %, are several times a specimen's spread of 1–2 points): fails if bending
/// rigidity or weight stops mattering.
#[test]
fn the_cusick_drapemeter_orders_the_fabrics() {
    let (silk, cotton, denim) = (
        drape("silk", 18, 1),
        drape("cotton", 18, 1),
        drape("denim", 18, 1),
    );
    assert!(
        silk + 3.0 < cotton && cotton + 10.0 < denim,
        "silk {silk}, cotton {cotton}, denim {denim}"
    );
}

/// The folds' friction under `linearise_at = "prediction"`: linearised at the prediction, a fold
/// that sticks at x₀ could look slipping there and lose its spring, and no fabric came to rest
/// (silk's hem still moved at 0.053 m/s, with 8 times the CG work). Linearised at x₀ it settles
/// (6e-5 m/s) and drapes 50.4 % against `start`'s 49.7 %; fails if the friction follows the
/// prediction again.
#[test]
fn silk_linearised_at_the_prediction_settles_on_the_drapemeter() {
    let library = weft_presets::Library::built_in();
    let settings = weft_core::SolverSettings {
        linearise_at: weft_core::Linearisation::Prediction,
        ..Default::default()
    };
    let (r, _, _) = weft::textile::cusick(&library.get("silk").unwrap(), &settings, 18, 1).unwrap();
    assert!(r.final_speed < 0.01, "silk settled: {} m/s", r.final_speed);
    assert!(
        (46.0..54.0).contains(&r.drape_coefficient),
        "silk: {} %",
        r.drape_coefficient
    );
}

/// The long run (`cargo test --workspace -- --ignored`): three-specimen means move by under 3
/// points between 18 and 30 rings.
#[test]
#[ignore = "long: three specimens at 18 and 30 rings (about 75 s)"]
fn the_cusick_drapemeter_converges_with_resolution() {
    for name in ["cotton", "denim"] {
        let (coarse, fine) = (drape(name, 18, 3), drape(name, 30, 3));
        assert!(
            (fine - coarse).abs() < 3.0,
            "{name}: {coarse} at 18 rings, {fine} at 30"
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
        settled_drop(&settings, length, &m)
    };
    for (grain, b) in [(0.0, 5e-6), (90.0, 2e-5)] {
        let simulated = drop(grain);
        let expected = weft::references::strip_elastica(length, 40, b, w).1.abs();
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

/// The tip drop of a 40-element strip of `m` with `length` free, which must have come to rest
/// (a moving strip is not at its static shape).
fn settled_drop(settings: &weft_core::SolverSettings, length: f64, m: &weft_core::Material) -> f64 {
    let tip = weft::references::settled_tip(settings, 40, length, m).unwrap();
    assert!(tip.at_rest(), "{length} m of strip still moves: {tip:?}");
    tip.drop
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
        let simulated = settled_drop(&settings, length, &m);
        let expected = weft::references::strip_elastica(length, 40, m.bending, w)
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

/// A user preset with measured curves (TOML): the simulated Kawabata tests give them back, every
/// point within 3 %: shear (KES-FB1, trellising between clamps 5 cm apart) against F(φ), bending
/// (KES-FB2, uniform curvature held between clamps) against M(K), and the linear law against B K.
#[test]
fn kawabata_tests_give_back_a_nonlinear_presets_curves() {
    let dir = tempfile::tempdir().unwrap();
    let toml = r#"name = "stiffening"
description = "A fabric that stiffens in bending and jams in shear"
source = "test curves, made up"
[material]
membrane = "triangles"
density = 0.2
stretch = 3000.0
shear = 40.0
bending = 1e-5
damping = 2e-3
friction = 0.5
thickness = 1e-3
[material.bending_curve]
curvature = [0.0, 50.0, 150.0, 250.0]
moment = [0.0, 5e-4, 2.5e-3, 6e-3]
[material.shear_curve]
angle = [0.0, 2.0, 5.0, 8.0]
force = [0.0, 1.5, 5.0, 12.0]
"#;
    std::fs::write(dir.path().join("stiffening.toml"), toml).unwrap();
    let library = weft_presets::Library::built_in()
        .with_folder(dir.path())
        .unwrap();
    let preset = library.get("stiffening").unwrap();
    let s = weft_core::SolverSettings::default();
    gives_back(
        &weft::textile::kawabata_shear(&preset, &s, 8, 4, false).unwrap(),
        0.03,
    );
    let linear = weft_presets::Preset {
        material: weft_core::Material {
            bending_curve: None,
            ..preset.material.clone()
        },
        ..preset.clone()
    };
    for p in [&preset, &linear] {
        gives_back(
            &weft::textile::kawabata_bending(p, &s, 16, 5, false).unwrap(),
            0.03,
        );
    }
}

/// Every point of a simulated textile test within `tolerance` of the preset's own law.
fn gives_back(t: &weft::textile::KawabataTest, tolerance: f64) {
    for p in &t.points {
        assert!(
            (p.measured / p.expected - 1.0).abs() < tolerance,
            "{} {} {} at {}: {} vs {}",
            t.preset,
            t.test,
            t.direction,
            p.x,
            p.measured,
            p.expected
        );
    }
}

/// Stadler's (2005) quintic stretch law: a strip hanging under its own weight, tension T(y) =
/// ρ g (H − y) = E ε₀ (ε/ε₀)⁴, lengthens by ∫ ε dy = ε₀ (ρ g / E ε₀)^¼ H^{5/4} / (5/4), which
/// is much more than the linear law's ρ g H² / 2E: the quintic is soft below ε₀.
#[test]
fn the_quintic_law_hangs_as_its_integral_says() {
    use weft_core::{material::StretchLaw, mesh::sheet, Air, ClothModel, Material, Vec3, World};
    let (h, e, e0) = (0.4, 2000.0, 0.01);
    let material = Material {
        stretch: e,
        membrane: weft_core::material::Membrane::Triangles,
        stretch_law: StretchLaw::Quintic,
        quintic_strain: Some(e0),
        bending: 0.0,
        bending_hysteresis: 0.0,
        ..Material::cotton()
    };
    let mesh = sheet(1, 40, |u, v| Vec3::new(0.02 * u, 1.0 - h * v, 0.0));
    let top: Vec<u32> = (0..mesh.positions.len() as u32)
        .filter(|&i| mesh.positions[i as usize].y > 1.0 - 1e-9)
        .collect();
    let model = ClothModel::new(&mesh, &material, &top, Default::default()).unwrap();
    // The quintic has no stiffness at rest, so one Newton step cannot see the tension coming:
    // the implicit solver iterates Newton to convergence here.
    let settings = weft_core::SolverSettings {
        newton_iterations: 8,
        ..Default::default()
    };
    let mut w = World::new(Vec3::new(0.0, -9.81, 0.0), Vec::new(), settings);
    w.air = Air {
        viscosity: 1.0,
        ..Air::vacuum()
    };
    w.add_cloth("strip", model);
    for _ in 0..150 {
        w.step_frame(0.04).unwrap();
    }
    let x = &w.cloths[0].state.positions;
    let grown =
        weft::references::mean_drop(&mesh, x, &weft::references::at_or_below(&mesh, 1.0 - h));
    let rho_g = material.density * 9.81;
    let expected = e0 * (rho_g / (e * e0)).powf(0.25) * h.powf(1.25) / 1.25;
    assert!(
        (grown / expected - 1.0).abs() < 0.05,
        "grew {grown} m, expected {expected} m (linear law: {} m)",
        rho_g * h * h / (2.0 * e)
    );
}

/// Each of Wang et al. (2011)'s measured fabrics, simulated on weft's own instruments, gives
/// back the curves its data imply (the presets' curves, which the presets crate checks against
/// ARCSim's evaluation of the data), every point within 3 %, along warp and weft: the strip
/// tensile test to 20 % strain, the Kawabata shear test to 8° and the pure-bending test over
/// the data's range (to 40 m⁻¹). The Peirce cantilever (20 elements) finds the overhang the
/// elastica of the measured bending curve gives within 3 %, and the bending length it implies
/// lies inside the range of Feng et al. (2022)'s 618 fabrics (0.76–3.9 cm).
#[test]
fn each_measured_fabric_gives_back_its_data_on_weft_instruments() {
    let s = weft_core::SolverSettings::default();
    let within = |t: &weft::textile::KawabataTest| gives_back(t, 0.03);
    let measured: Vec<_> = weft_presets::built_in()
        .into_iter()
        .filter(|p| p.wang2011.is_some())
        .collect();
    assert_eq!(measured.len(), 10);
    for p in &measured {
        for weft in [false, true] {
            within(&weft::textile::tensile(p, &s, 8, 4, weft, 0.2).unwrap());
            within(&weft::textile::kawabata_shear(p, &s, 8, 4, weft).unwrap());
            within(&weft::textile::kawabata_bending_up_to(p, &s, 16, 4, weft, 40.0).unwrap());
        }
        let c = weft::textile::cantilever(p, &s, 20).unwrap();
        assert!(c.relative_error < 0.03, "{}: {c:?}", p.name);
        let cm = 100.0 * c.implied_bending_length_m;
        assert!((0.76..3.9).contains(&cm), "{}: {cm} cm", p.name);
    }
}
