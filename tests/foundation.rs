//! End-to-end checks of the foundation: model from files, free fall, resting contact, the
//! tablecloth, and caches in the file's vertex order.

use std::path::Path;

use weft::scene::Scene;
use weft::{bake, bench, demo};
use weft_core::mesh::grid;
use weft_core::solver::Air;
use weft_core::*;

#[test]
fn obj_of_the_demo_grid_gives_the_same_model() {
    let dir = tempfile::tempdir().unwrap();
    let (_, mesh) = demo::tablecloth(8).unwrap();
    let rest = bake::as_f32(&mesh.mesh.positions);
    let path = dir.path().join("grid.obj");
    weft_exporters::obj::write(&path, &rest, &mesh.file_faces, "test").unwrap();
    let read = weft_importers::load(&path).unwrap();
    let m = Material::cotton();
    let a = ClothModel::new(&mesh.mesh, &m, &[], BendingModel::Hinges).unwrap();
    let b = ClothModel::new(&read.mesh, &m, &[], BendingModel::Hinges).unwrap();
    assert_eq!(a.particle_count(), b.particle_count());
    assert_eq!(
        (a.edges.len(), a.hinges.v.len(), a.membrane.len()),
        (b.edges.len(), b.hinges.v.len(), b.membrane.len())
    );
    assert!(
        (a.total_mass() - 0.15 * 2.4 * 2.4).abs() < 1e-9
            && (a.total_mass() - b.total_mass()).abs() < 1e-6
    );
    for (x, y) in a.edges.stiffness.iter().zip(&b.edges.stiffness) {
        assert!((x - y).abs() < 1e-3 * x);
    }
}

#[test]
fn free_fall_follows_the_parabola() {
    let mesh = grid(1.0, 10, 10.0);
    let model = ClothModel::new(&mesh, &Material::cotton(), &[], BendingModel::default()).unwrap();
    let mut world = World::new(
        Vec3::new(0.0, -9.81, 0.0),
        vec![],
        SolverSettings::default(),
    );
    world.air = Air::vacuum();
    world.add_cloth("sheet", model);
    let y0 = world.cloths[0]
        .state
        .centre_of_mass(&world.cloths[0].model)
        .y;
    for frame in 1..=25 {
        world.step_frame(0.04).unwrap();
        let t = frame as f64 * 0.04;
        let expected = y0 - 0.5 * 9.81 * t * t;
        let y = world.cloths[0]
            .state
            .centre_of_mass(&world.cloths[0].model)
            .y;
        assert!(
            ((y - expected) / expected).abs() < 1e-6,
            "t = {t}: {y} vs {expected}"
        );
    }
}

/// The reference scene's tabletop.
fn tabletop() -> Collider {
    Collider::new(
        "tabletop",
        ColliderShape::Cylinder {
            radius: 0.9,
            half_height: 0.05,
        },
        Vec3::new(0.0, 0.85, 0.0),
        Vec3::zeros(),
    )
    .with_friction(0.8)
}

#[test]
fn a_cloth_laid_on_the_tabletop_stays_and_comes_to_rest() {
    let m = Material::cotton();
    let mesh = grid(1.0, 16, 0.9 + m.thickness);
    let model = ClothModel::new(&mesh, &m, &[], BendingModel::default()).unwrap();
    let mut world = World::new(
        Vec3::new(0.0, -9.81, 0.0),
        vec![tabletop()],
        SolverSettings::default(),
    );
    world.add_cloth("napkin", model);
    let mut last = FrameStats::default();
    for _ in 0..100 {
        last = world.step_frame(0.04).unwrap();
        let low = metrics::lowest_height(&world.cloths[0].state.positions);
        assert!(
            low > 0.9 - 1e-3,
            "a vertex went {:.2} mm below the top face",
            (0.9 - low) * 1e3
        );
    }
    assert!(
        last.max_speed < 0.05,
        "still moving at {} m/s",
        last.max_speed
    );
}

#[test]
fn the_bake_writes_pc2_and_obj_frames_in_file_order() {
    let dir = tempfile::tempdir().unwrap();
    // Vertex 4 duplicates vertex 1 (a UV seam split): both must follow one particle in the cache.
    let obj = "v -0.5 1 -0.5\nv 0.5 1 -0.5\nv 0.5 1 0.5\nv -0.5 1 0.5\nv 0.5 1 -0.5\ng corner\nf 1 4 3\ng\nf 1 3 5\n";
    std::fs::write(dir.path().join("sheet.obj"), obj).unwrap();
    let scene =
        "frames = 5\n[[cloth]]\nname = \"sheet\"\nmesh = \"sheet.obj\"\npin = [\"corner\"]\n";
    let scene_path = dir.path().join("scene.toml");
    std::fs::write(&scene_path, scene).unwrap();
    let loaded = Scene::load(&scene_path).unwrap();
    let out = dir.path().join("out");
    bake::bake(&loaded, &out, |_, _| {}).unwrap();
    let cache = weft_exporters::pc2::read(&out.join("sheet.pc2")).unwrap();
    assert_eq!((cache.vertices, cache.frames.len()), (5, 6));
    assert_eq!(cache.frames[0][4], [0.5, 1.0, -0.5]);
    for f in &cache.frames {
        assert_eq!(f[1], f[4], "split copies of one vertex move together");
    }
    // The free corner (file vertex 1) fell; the pinned group's vertices did not.
    assert!(cache.frames[5][1][1] < 0.99 && cache.frames[5][0] == cache.frames[0][0]);
    let last = weft_importers::load(&out.join("sheet_obj").join("sheet_0005.obj")).unwrap();
    assert_eq!(last.file_to_sim.len(), 5);
    assert!(!std::fs::read_dir(&out).unwrap().any(|e| e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .ends_with(".tmp")));
}

/// `edge_length`: the cloth simulated on its mesh split at edge midpoints moves as the finer mesh
/// does, keeps a pinned edge pinned along its length, and its caches keep the file's vertices.
#[test]
fn a_refined_cloth_moves_as_the_finer_mesh_and_caches_the_files_vertices() {
    let dir = tempfile::tempdir().unwrap();
    let write = |n: usize, refine: Option<f64>| {
        let (_, mesh) = demo::tablecloth(n).unwrap();
        let name = format!("sheet{n}");
        let rest = bake::as_f32(&mesh.mesh.positions);
        let obj = dir.path().join(format!("{name}.obj"));
        weft_exporters::obj::write(&obj, &rest, &mesh.file_faces, "test").unwrap();
        // Hung from its first row (file vertices 0..=n), swinging down under gravity.
        let pins: Vec<String> = (0..=n).map(|i| i.to_string()).collect();
        let mut scene = format!(
            "frames = 10\n[output]\nformats = [\"pc2\"]\n[[cloth]]\nname = \"{name}\"\nmesh = \"{name}.obj\"\npin = [{}]\n",
            pins.join(", ")
        );
        if let Some(l) = refine {
            scene += &format!("edge_length = {l}\n");
        }
        let path = dir.path().join(format!("{name}.toml"));
        std::fs::write(&path, scene).unwrap();
        Scene::load(&path).unwrap()
    };
    let coarse = write(8, Some(0.075));
    let fine = write(32, None);
    let c = &coarse.cloths[0];
    // 0.3 m edges halved twice: the 32-subdivision grid's particles and its pinned row.
    assert_eq!(c.model.particle_count(), 33 * 33);
    assert_eq!(c.model.pinned.iter().filter(|&&p| p).count(), 33);
    assert!(c.coarse.as_deref().unwrap().contains("edge_length"));
    assert!(write(8, None).cloths[0].coarse.is_some());
    let out = dir.path().join("out");
    bake::bake(&coarse, &out, |_, _| {}).unwrap();
    let cache = weft_exporters::pc2::read(&out.join("sheet8.pc2")).unwrap();
    assert_eq!((cache.vertices, cache.frames.len()), (81, 11));
    let mut world = bake::world(&fine);
    for _ in 0..10 {
        world.step_frame(1.0 / 25.0).unwrap();
    }
    let x = &world.cloths[0].state.positions;
    let mut worst = 0.0f64;
    for j in 0..=8 {
        for i in 0..=8 {
            let a = cache.frames[10][j * 9 + i];
            let b = x[4 * j * 33 + 4 * i];
            let d = Vec3::new(a[0] as f64 - b.x, a[1] as f64 - b.y, a[2] as f64 - b.z);
            worst = worst.max(d.norm());
        }
    }
    // The hem fell about 0.5 m; only the sums' order (and f32 in the cache) differs.
    assert!(cache.frames[10][80][1] < 0.8, "{:?}", cache.frames[10][80]);
    assert!(worst < 1e-5, "refined and fine meshes differ by {worst} m");
}

#[test]
fn scene_errors_have_line_and_column() {
    let e = Scene::parse(
        Path::new("s.toml"),
        "frames = 10\n[solver]\nsubsteps = \"four\"\n",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("s.toml") && e.contains("line 3, column 12"),
        "{e}"
    );
    let e = Scene::parse(Path::new("s.toml"), "frames = 10\ncolour = 1\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("line 2, column 1") && e.contains("unknown field `colour`"),
        "{e}"
    );
    let e = demo::load("tablecloth", 4).and_then(|mut l| {
        l.scene.cloths[0].preset = "velvet".into();
        l.scene.build(vec![demo::tablecloth(4).unwrap().1])
    });
    assert!(format!("{:#}", e.err().unwrap()).contains("known presets: cotton"));
}

#[test]
fn an_unstable_bake_stops_with_frame_cause_and_remedy() {
    // Far too stiff for one substep of explicit-looking size: a tiny, very heavy load on a
    // nearly massless cloth, pinned at one corner, with a strain limit it must cross.
    let mesh = grid(1.0, 4, 1.0);
    let mat = Material {
        density: 1e-6,
        ..Material::cotton()
    };
    let model = ClothModel::new(&mesh, &mat, &[0], BendingModel::None).unwrap();
    let mut world = World::new(
        Vec3::new(0.0, -9.81e6, 0.0),
        vec![],
        SolverSettings {
            substeps: 1,
            ..Default::default()
        },
    );
    world.limits.max_strain = 0.01;
    world.add_cloth("sheet", model);
    let err = (0..10)
        .find_map(|_| world.step_frame(0.04).err())
        .expect("must go unstable");
    assert_eq!(err.frame, 1);
    let text = err.to_string();
    assert!(
        text.contains("frame 1") && text.contains("stretched") && text.contains("substeps"),
        "{text}"
    );
}

/// The reference scene at 20 and 40 subdivisions (issue 2's acceptance criteria): it drapes,
/// stays out of the tabletop, hardly stretches, settles, and converges with resolution: the
/// mean drape of N = 40 lies within 5 points of the 80 grid's (10.7 %, from any mesh at 3 cm
/// edges: the long test below) and closer to it than N = 20's (12 cm edges are too stiff to form
/// cotton's folds). Which folds form is chaotic (a 0.1 mm waviness picks others), so the drape
/// compared is the mean of three specimens, each with its own waviness
/// (`demo::tablecloth_specimen`). Measured with fold friction (issue 19): 19.5 % (19.45 / 19.70
/// / 19.30) at N = 20, 12.9 % (12.68 / 13.96 / 11.92) at N = 40; before it, with speculative
/// contacts (issue 16), 19.5 % (19.0 / 20.0 / 19.5) and 14.3 % (12.8 / 15.1 / 14.9). Before them, when the
/// tabletop's rim was met only after each solve and stretched the cloth there by 6 %, N = 40
/// draped 16.0 % (15.6 / 15.4 / 17.1), 5.3 points off, and this test asked only that N = 20 and
/// 40 agree within 5 points. With edge springs (`membrane = "edge-springs"`) 38.6 % and 25.0 %
/// (before).
#[test]
fn tablecloth_drapes_settles_and_agrees_across_resolutions() {
    let specimens = |n: usize| -> Vec<bench::BenchResult> {
        (1..=3)
            .map(|seed| bench::tablecloth_specimen(n, seed, |_| {}).unwrap().0)
            .collect()
    };
    let (coarse, fine) = (specimens(20), specimens(40));
    for r in coarse.iter().chain(&fine) {
        eprintln!("{}", serde_json::to_string(r).unwrap());
        assert!(r.unstable.is_none());
        assert!(
            r.max_penetration_m < 1e-3,
            "N = {}: penetration {} m",
            r.subdivisions,
            r.max_penetration_m
        );
        assert!(
            r.drape_coefficient < 60.0 && r.drape_coefficient > 5.0,
            "N = {}: drape coefficient {} %",
            r.subdivisions,
            r.drape_coefficient
        );
        assert!(
            r.max_strain < 0.02,
            "N = {}: strain {}",
            r.subdivisions,
            r.max_strain
        );
        // Settled as a whole: under 0.1 % of the kinetic energy at impact is left (the test
        // below asks the stricter bound of issue 16, on the largest speed).
        assert!(
            r.final_kinetic_energy_j < 1e-3 * r.peak_kinetic_energy_j,
            "N = {}: kinetic energy {} J of {} J at the peak",
            r.subdivisions,
            r.final_kinetic_energy_j,
            r.peak_kinetic_energy_j
        );
    }
    let mean = |rs: &[bench::BenchResult]| {
        rs.iter().map(|r| r.drape_coefficient).sum::<f64>() / rs.len() as f64
    };
    let (coarse, fine) = (mean(&coarse), mean(&fine));
    // The drape the 80 grid converges to (`tablecloth_at_one_edge_length_drapes_the_same_from_any_mesh`).
    const CONVERGED: f64 = 10.7;
    assert!(
        (fine - CONVERGED).abs() < 5.0 && (fine - CONVERGED).abs() < (coarse - CONVERGED).abs(),
        "drape {coarse} % at N = 20, {fine} % at N = 40 (converged: {CONVERGED} %)"
    );
}

/// Issue 16's rim spike: at long substeps the tablecloth used to meet the tabletop's rim only
/// after each solve (`collider::resolve_contacts` put the particles that ran into it back onto
/// its surface, where the springs around them could not answer), stretching the cloth at impact
/// by 8.0 % at N = 40 and 4 substeps (15 % at N = 80 and 2). The implicit solver now takes the
/// contacts a step will reach into its solve (speculative ones, from the inertial prediction).
/// Measured: 2.0 % at N = 40 and 4 substeps; without the speculative contacts 8.0 %.
#[test]
fn the_tablecloth_lands_on_the_rim_without_a_strain_spike_at_long_substeps() {
    let r = bench::tablecloth(40, |s| s.solver.substeps = 4).unwrap();
    eprintln!("{}", serde_json::to_string(&r).unwrap());
    assert!(r.unstable.is_none(), "{:?}", r.unstable);
    assert!(
        r.max_penetration_m < 1e-3,
        "penetration {} m",
        r.max_penetration_m
    );
    assert!(r.max_strain < 0.03, "peak strain {}", r.max_strain);
    assert!(
        r.drape_coefficient > 5.0 && r.drape_coefficient < 30.0,
        "drape {} %",
        r.drape_coefficient
    );
}

/// Issue 16: a substep is halved (up to three times, the default) where it would raise a
/// stretch strain by more than half a percent, so at two substeps a frame the tablecloth's
/// impact on the rim is taken in short steps and the rest of the bake in long ones. Measured at
/// N = 20: two fixed substeps stretch it by 2.4 % at impact, halved 0.68 %, with 11 halvings:
/// 222 solver substeps against 1 600 at 16 fixed substeps (before contacts were damped by
/// `contact::STEP_DAMPING`, 4.8 % and 0.82 % with 53 halvings: half the impact strain was
/// particles the rim's contacts bounced). Linearised at x₀, where it was
/// measured: at the prediction (the default) two substeps halve more (120 times here, 440 solver
/// substeps; docs/measurements.md, 2026-12-23), and long steps are what this test is about.
/// Fails if the halving does not fire, does not help, or fires every substep.
#[test]
fn halving_the_substeps_that_stretch_fast_keeps_the_impact_strain_at_a_fraction_of_the_solves() {
    let at_start = |s: &mut Scene| {
        s.solver.substeps = 2;
        s.solver.linearise_at = Linearisation::Start;
    };
    let fixed = bench::tablecloth(20, |s| {
        at_start(s);
        s.solver.max_halvings = 0;
    })
    .unwrap();
    let halved = bench::tablecloth(20, at_start).unwrap();
    for r in [&fixed, &halved] {
        eprintln!("{}", serde_json::to_string(r).unwrap());
        assert!(r.unstable.is_none(), "{:?}", r.unstable);
        assert!(r.max_penetration_m < 1e-3, "{}", r.max_penetration_m);
    }
    assert!(
        fixed.max_strain > 0.018,
        "two fixed substeps: {}",
        fixed.max_strain
    );
    assert!(
        halved.max_strain < 0.01 && halved.max_strain < fixed.max_strain / 2.5,
        "halved: {} against {} fixed",
        halved.max_strain,
        fixed.max_strain
    );
    assert!(
        halved.halvings > 0 && halved.solver_substeps < 2 * fixed.solver_substeps,
        "{} halvings, {} solver substeps",
        halved.halvings,
        halved.solver_substeps
    );
}

/// A substep whose linear solve stops at `max_iterations` short of its tolerance is halved
/// (issue 16): a cotton strip of 40 elements 0.7 mm long, 2.9 cm free, needs about 190 CG
/// iterations a substep at 8 substeps linearised at the prediction, near the default cap of
/// 200. Truncated solves act like explicit steps and the strip never settles: without the rule
/// it jittered by ±3° at 2–9 cm/s through 600 frames; with it, it comes to rest (under
/// 0.1 mm/s) at 40.22° below the horizontal, as with a cap of 2 000. Fails if capped substeps
/// are kept.
#[test]
fn a_substep_whose_solve_is_capped_is_halved_and_the_strip_comes_to_rest() {
    let m = Material {
        bending_hysteresis: 0.0,
        ..Material::cotton()
    };
    let (length, segments) = (0.029, 40);
    let expected = references::strip_elastica(length, segments, m.bending, m.density * 9.81).1;
    let defaults = SolverSettings {
        substeps: 8,
        linearise_at: Linearisation::Prediction,
        ..Default::default()
    };
    for settings in [
        defaults.clone(),
        SolverSettings {
            max_iterations: 2000,
            ..defaults.clone()
        },
    ] {
        let tip = references::settled_tip(&settings, segments, length, &m).unwrap();
        assert!(
            tip.final_speed < 1e-4,
            "cap {}: {tip:?}",
            settings.max_iterations
        );
        assert!(
            (tip.drop - expected.abs()).abs() < 0.01 * expected.abs(),
            "cap {}: drop {} m, the elastica's {expected}",
            settings.max_iterations,
            tip.drop
        );
    }
}

/// The guard on `linearise_at = "prediction"`: landing on the table, the prediction of the
/// overhang falling on past the rim stretches edges by 29–440 %, and one Newton iterate from
/// there overshoots (two fixed substeps at N = 20 went unstable at frame 22, 469 % strain).
/// Linearised at x₀ wherever the prediction would raise a strain by over 2 %, they stretch
/// 4.8 %, as `start` does; fails if that fallback goes.
#[test]
fn two_fixed_substeps_linearised_at_the_prediction_stay_stable() {
    let r = bench::tablecloth(20, |s| {
        s.solver.substeps = 2;
        s.solver.max_halvings = 0;
        s.solver.linearise_at = Linearisation::Prediction;
    })
    .unwrap();
    assert!(r.unstable.is_none(), "{:?}", r.unstable);
    assert!(r.max_strain < 0.06, "peak strain {}", r.max_strain);
    assert!(r.max_penetration_m < 1e-3, "{}", r.max_penetration_m);
}

/// Why resolution independence holds (the long test below bakes it): the 20 and 40 grids split
/// to 3 cm edges are the 80 grid, vertex for vertex and triangle for triangle (positions to
/// 1e-9 m; the quads' diagonals run the same way), so the bakes differ only in the vertices'
/// numbering. Fails if `refine` splits at anything but the midpoints of a flat mesh, flips a
/// diagonal, stops a level short or goes a level too far.
#[test]
fn meshes_split_to_one_edge_length_are_the_same_mesh() {
    use std::collections::BTreeSet;
    let key = |p: &weft_core::Vec3| [p.x, p.y, p.z].map(|c| (c * 1e9).round() as i64);
    let shape = |m: &weft_core::mesh::TriMesh| {
        let vertices: BTreeSet<_> = m.positions.iter().map(key).collect();
        let triangles: BTreeSet<_> = m
            .triangles
            .iter()
            .map(|t| {
                let mut corners = t.map(|i| key(&m.positions[i as usize]));
                corners.sort();
                corners
            })
            .collect();
        (vertices, triangles)
    };
    let fine = weft_core::mesh::grid(2.4, 80, 1.1);
    let (vertices, triangles) = shape(&fine);
    assert_eq!((vertices.len(), triangles.len()), (81 * 81, 2 * 80 * 80));
    for (n, levels) in [(20, 2), (40, 1), (80, 0)] {
        let r = weft_core::mesh::grid(2.4, n, 1.1).refine(0.03);
        assert_eq!(r.levels, levels, "N = {n}");
        let (v, t) = shape(&r.mesh);
        assert!(
            v == vertices && t == triangles,
            "N = {n} split to 3 cm is not the 80 grid"
        );
    }
}

/// Issue 3's resolution independence: the tablecloth from 20, 40 and 80 subdivisions, each
/// simulated at `edge_length = 0.03` (twice the bending length of cotton, so every one is split
/// to the 80-subdivision grid), drapes the same. On their own meshes they drape 19.5 / 14.3 /
/// 10.7 % (N = 40 draped 16.0 % before issue 16's speculative contacts; the coarse meshes cannot
/// form the folds). Three specimens each, at 4 substeps to keep
/// it short: measured 10.02 / 10.37 / 10.07 % with fold friction (before it 10.33 / 9.71 /
/// 9.85 %, single runs 9.5–11.1 %); at 16 substeps (before) 10.50 /
/// 10.86 / 10.74 % (`weft bench tablecloth --edge-length 0.03 --specimens 3`). At 4 substeps the
/// hanging corners still swing at frame 100, so settling is left to the test above.
#[test]
#[ignore = "long: nine tablecloth bakes on the 80 grid (about 2 minutes); the test above it checks the meshes"]
fn tablecloth_at_one_edge_length_drapes_the_same_from_any_mesh() {
    let mut means = Vec::new();
    for n in [20, 40, 80] {
        let mut sum = 0.0;
        for seed in 1..=3 {
            let (r, _) = bench::tablecloth_specimen(n, seed, |s| {
                s.solver.substeps = 4;
                s.cloths[0].edge_length = Some(0.03);
            })
            .unwrap();
            eprintln!("{}", serde_json::to_string(&r).unwrap());
            assert_eq!(r.vertices, 81 * 81, "N = {n} is simulated on the 80 grid");
            assert!(r.unstable.is_none(), "N = {n}: {:?}", r.unstable);
            assert!(
                r.max_penetration_m < 1e-3,
                "N = {n}: {}",
                r.max_penetration_m
            );
            assert!(r.final_strain < 0.01, "N = {n}: strain {}", r.final_strain);
            sum += r.drape_coefficient;
        }
        means.push(sum / 3.0);
    }
    let (lo, hi) = means
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &m| (a.min(m), b.max(m)));
    assert!(
        hi - lo < 1.5,
        "drape {means:?} % at N = 20, 40, 80 simulated at 3 cm edges"
    );
}

/// Issue 2's and 16's rest criterion: no particle faster than 5 cm/s in frame 100, at N = 40
/// and 80, and over the same bakes the strain under 2 % and no vertex 0.5 mm into the table.
/// What moved at frame 100 were the hanging corners, swinging along their normal at 0.14–0.21
/// m/s, their swing decaying like 1/t under the steady quadratic drag alone; the swing's drag
/// (`weft_core::solver::Swing`) settles them: measured on this flat cloth 0.011 m/s at N = 40
/// and 0.039 at N = 80 (three specimens: 0.016–0.031 and 0.015–0.036), against 0.187 and 0.171
/// without it.
#[test]
fn tablecloth_is_at_rest_by_frame_100() {
    for n in [40, 80] {
        let r = bench::tablecloth(n, |_| {}).unwrap();
        eprintln!("{}", serde_json::to_string(&r).unwrap());
        assert!(r.unstable.is_none(), "N = {n}: {:?}", r.unstable);
        assert!(
            r.final_max_speed < 0.05,
            "N = {n}: still moving at {} m/s",
            r.final_max_speed
        );
        assert!(r.max_strain < 0.02, "N = {n}: strain {}", r.max_strain);
        assert!(
            r.max_penetration_m < 5e-4,
            "N = {n}: penetration {} m",
            r.max_penetration_m
        );
    }
}

/// Colliders from any mesh (the Suzanne case): an open box (no lid) with a fin on one of its
/// bottom edges (three triangles on that edge), a duplicated triangle and a degenerate one. It
/// loads as a collider (the degenerate triangle dropped with a count, the defects reported) and
/// holds a cloth dropped into it: no vertex below the bottom by more than 0.5 mm, the cloth at
/// rest on the bottom. `inspect` reports the defects and that it cannot be a cloth.
#[test]
fn a_non_manifold_open_collider_mesh_holds_the_cloth() {
    let dir = tempfile::tempdir().unwrap();
    let obj = "\
v -0.5 0 -0.5\nv 0.5 0 -0.5\nv 0.5 0 0.5\nv -0.5 0 0.5\n\
v -0.5 0.2 -0.5\nv 0.5 0.2 -0.5\nv 0.5 0.2 0.5\nv -0.5 0.2 0.5\n\
v -0.8 0.1 0\nv 0 0 0\nv 0.1 0 0\nv 0.2 0 0\n\
f 1 4 3 2\n\
f 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n\
f 1 9 4\n\
f 1 4 3\n\
f 10 11 12\n";
    std::fs::write(dir.path().join("box.obj"), obj).unwrap();
    let scene = "frames = 40\n[output]\nformats = [\"pc2\"]\n\
        [[cloth]]\nname = \"sheet\"\nmesh = \"sheet.obj\"\n\
        [[collider]]\nname = \"box\"\nshape = \"mesh\"\nmesh = \"box.obj\"\n";
    std::fs::write(dir.path().join("scene.toml"), scene).unwrap();
    let sheet = weft_core::mesh::grid(0.6, 12, 0.15);
    let faces: Vec<Vec<u32>> = sheet.triangles.iter().map(|t| t.to_vec()).collect();
    let positions: Vec<[f32; 3]> = sheet
        .positions
        .iter()
        .map(|p| [p.x as f32, p.y as f32, p.z as f32])
        .collect();
    weft_exporters::obj::write(&dir.path().join("sheet.obj"), &positions, &faces, "sheet").unwrap();
    let loaded = weft::scene::Scene::load(&dir.path().join("scene.toml")).unwrap();
    let warnings = loaded.warnings.join("\n");
    assert!(
        warnings.contains("dropped 1 degenerate triangle"),
        "{warnings}"
    );
    assert!(
        warnings.contains("non-manifold edges") && !warnings.contains(" 0 non-manifold"),
        "{warnings}"
    );
    let out = dir.path().join("out");
    bake::bake(&loaded, &out, |_, _| {}).unwrap();
    let pc2 = weft::caches::read(&out.join("sheet.pc2"), 25.0).unwrap();
    let lowest = pc2
        .frames
        .iter()
        .flatten()
        .map(|p| p[1])
        .fold(f32::MAX, f32::min);
    assert!(lowest > -5e-4, "a vertex went {lowest} m below the bottom");
    let last = pc2.frames.last().unwrap();
    let mean = last.iter().map(|p| p[1]).sum::<f32>() / last.len() as f32;
    assert!(
        mean < 0.01,
        "the cloth did not come down onto the bottom (mean height {mean} m)"
    );
    let text = weft::caches::describe(&dir.path().join("box.obj"), 25.0).unwrap();
    assert!(
        text.contains("non-manifold edge(s)")
            && !text.contains(" 0 non-manifold")
            && text.contains("1 degenerate triangle(s)")
            && text.contains("a collider only, not a cloth"),
        "{text}"
    );
    let text = weft::caches::describe(&dir.path().join("sheet.obj"), 25.0).unwrap();
    assert!(text.contains("can be a cloth"), "{text}");
}
