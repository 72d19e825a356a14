//! The quasi-Newton solver (`method = "quasi-newton"`, experimental): what it meets, where it
//! fails, and the guarantees every solver keeps (determinism, contact, refusals by name).

use weft::references;
use weft_core::metrics;
use weft_core::{Method, SolverSettings};

fn settings(substeps: usize, iterations: usize) -> SolverSettings {
    SolverSettings {
        method: Method::QuasiNewton,
        substeps,
        iterations,
        ..Default::default()
    }
}

/// Free fall is exact (the iteration starts at the Newmark prediction, where G = 0), and with
/// enough iterations it meets the static references: the catenary within 1 % and the
/// 20-segment cantilever within 3 % of the elastica at 4 substeps × 20 iterations.
#[test]
fn quasi_newton_falls_exactly_and_meets_the_static_references() {
    let fall = references::free_fall(&settings(1, 10), 8).unwrap();
    assert!(fall.relative_error < 1e-9, "{fall:?}");
    let sag = references::catenary(&settings(4, 20), 20, 1.2).unwrap();
    assert!(sag.relative_error < 0.01, "{sag:?}");
    let tip = references::cantilever(&settings(4, 20), 20).unwrap();
    assert!(tip.relative_error < 0.03, "{tip:?}");
}

/// Where it fails (README, Solvers): at one substep of ten iterations a frame the soft bending
/// of a cantilever does not converge within the step (its constant matrix carries the yarns'
/// stiffness in every direction), and the strip ends far from the elastica, or goes unstable.
#[test]
fn quasi_newton_fails_the_cantilever_at_one_substep() {
    match references::cantilever(&settings(1, 10), 20) {
        Ok(tip) => assert!(tip.relative_error > 0.1, "{tip:?}"),
        Err(unstable) => assert!(unstable.remedy.contains("substeps"), "{unstable:?}"),
    }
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
