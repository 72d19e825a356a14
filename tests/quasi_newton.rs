//! The quasi-Newton solver (`method = "quasi-newton"`, experimental) on scenes: the guarantees
//! every solver keeps (determinism, contact, refusals by name). What it meets against theory and
//! where it fails is `weft-core`'s own test (`core/tests/quasi_newton.rs`).

use weft_core::metrics;
use weft_core::{Method, SolverSettings};

fn settings(substeps: usize, iterations: usize) -> SolverSettings {
    SolverSettings::of(Method::QuasiNewton, substeps, iterations)
}

/// The same bits at one and two threads (4225 particles: the parallel paths split), past the
/// first contact.
#[test]
fn quasi_newton_is_deterministic_across_thread_counts() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let (mut scene, mesh) = weft::demo::tablecloth(64).unwrap();
            scene.solver = settings(2, 10);
            let loaded = scene.build(vec![mesh]).unwrap();
            let mut w = weft::bake::world(&loaded);
            for _ in 0..8 {
                w.step_frame(0.04).unwrap();
            }
            w.cloths[0].state.positions.clone()
        })
    };
    let one = run(1);
    assert_eq!(one, run(1), "run to run");
    assert_eq!(one, run(2), "1 vs 2 threads");
}

/// Contact is a constraint of the iteration: the tablecloth (N = 20, 2 substeps) lands and
/// lies on the tabletop without going into it (0.5 mm), stays finite, and every frame's
/// yarns stretch less than 5 %.
#[test]
fn quasi_newton_lands_the_tablecloth_without_penetration() {
    let (mut scene, mesh) = weft::demo::tablecloth(20).unwrap();
    scene.solver = settings(2, 10);
    let loaded = scene.build(vec![mesh]).unwrap();
    let mut w = weft::bake::world(&loaded);
    let top = loaded.colliders[0].clone();
    let mut worst: f64 = 0.0;
    for _ in 0..100 {
        let stats = w.step_frame(0.04).unwrap();
        assert!(stats.max_strain < 0.05, "{stats:?}");
        worst = worst.max(metrics::penetration(&top, &w.cloths[0].state.positions));
    }
    assert!(worst < 5e-4, "{worst} m into the tabletop");
}

/// A scene with rigid bodies is refused by name (the solver does not hand contact impulses to
/// bodies yet), not baked with one-way coupling.
#[test]
fn quasi_newton_refuses_rigid_bodies_by_name() {
    let (mut scene, mesh) = weft::demo::hammock(8).unwrap();
    scene.solver = settings(2, 10);
    let body = scene.bodies[0].name.clone();
    let err = scene.build(vec![mesh]).err().expect("refused").to_string();
    assert!(
        err.contains("quasi-newton") && err.contains(&body) && err.contains("implicit"),
        "{err}"
    );
}
