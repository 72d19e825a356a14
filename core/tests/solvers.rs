//! The solvers against what theory says about them: accuracy references (catenary,
//! elastica cantilever, static stretch, free fall) and stability where each method fails.

use weft_core::forces::{highest_frequency, total_energy};
use weft_core::references::{self, sheet_model, swing};
use weft_core::solver::Air;
use weft_core::{Method, SolverSettings, Vec3, World};

fn settings(method: Method, substeps: usize, iterations: usize) -> SolverSettings {
    SolverSettings::of(method, substeps, iterations)
}

/// `o`, which must have come to rest: a static reference measured on a moving cloth is not a
/// measurement of its static shape.
fn at_rest(o: references::Outcome) -> references::Outcome {
    assert!(o.at_rest(), "not at rest: {o:?}");
    o
}

/// The implicit solver at its defaults meets every reference.
#[test]
fn implicit_meets_the_references() {
    let s = SolverSettings::default();
    let fall = references::free_fall(&s, 8).unwrap();
    assert!(fall.relative_error < 1e-6, "{fall:?}");
    let sag = at_rest(references::catenary(&s, 40, 1.2).unwrap());
    assert!(sag.relative_error < 0.01, "{sag:?}");
    let sag = at_rest(references::catenary(&s, 40, 1.5).unwrap());
    assert!(sag.relative_error < 0.01, "{sag:?}");
    let stretch = at_rest(references::static_stretch(&s, 40).unwrap());
    assert!(stretch.relative_error < 0.02, "{stretch:?}");
    // The cantilever against the clamp-corrected elastica (`strip_elastica`): 3 % at 20, 40
    // and 80 segments.
    let tips: Vec<_> = [20, 40, 80]
        .map(|n| at_rest(references::cantilever(&s, n).unwrap()))
        .into_iter()
        .collect();
    for t in &tips {
        assert!(t.relative_error < 0.03, "{t:?}");
    }
    // And against the plain large-deflection elastica, without that correction: the error
    // falls as 1/N (each halving of the elements halves it), and the Richardson extrapolation
    // 2 d₈₀ − d₄₀, which removes the 1/N term, lies within 0.5 % of it. Measured: 6.68 / 3.36 /
    // 1.65 % at 20 / 40 / 80 (ratios 0.50, 0.49), extrapolated 0.05 % from the elastica's
    // 109.58 mm. Fails if the strip converges to anything but the elastica (a rigidity off by
    // any factor, or a correction that hides an error that does not vanish with N).
    let m = references::cantilever_material();
    let elastica = references::elastica_tip(0.2, m.bending, m.density * 9.81).abs();
    let drops: Vec<f64> = tips.iter().map(|t| t.measured.abs()).collect();
    let errors: Vec<f64> = drops.iter().map(|d| (d - elastica) / elastica).collect();
    for k in 1..3 {
        let ratio = errors[k] / errors[k - 1];
        assert!(
            (0.4..0.6).contains(&ratio),
            "the error against the elastica ({errors:?} at 20, 40, 80) does not fall as 1/N"
        );
    }
    let extrapolated = 2.0 * drops[2] - drops[1];
    eprintln!("cantilever: elastica {elastica} m, drops {drops:?}, errors {errors:?}, extrapolated {extrapolated}");
    assert!(
        (extrapolated - elastica).abs() < 0.005 * elastica,
        "extrapolated {extrapolated} m, elastica {elastica} m (drops {drops:?})"
    );
}

/// XPBD and VBD are exact in free fall up to backward Euler's O(h) position error (h / t), and
/// XPBD meets the catenary with enough substeps.
#[test]
fn position_based_solvers_fall_and_hang() {
    for method in [Method::Xpbd, Method::Vbd] {
        let s = settings(method, 16, 10);
        let fall = references::free_fall(&s, 8).unwrap();
        let h_over_t = (1.0 / 25.0 / 16.0) / 2.0;
        assert!(
            (fall.relative_error - h_over_t).abs() < 0.1 * h_over_t,
            "{method:?}: {fall:?}"
        );
    }
    let sag = references::catenary(&settings(Method::Xpbd, 128, 10), 20, 1.2).unwrap();
    assert!(sag.relative_error < 0.01, "{sag:?}");
}

/// Explicit Euler: free fall with symplectic Euler's O(h) error.
#[test]
fn explicit_falls() {
    let s = settings(Method::Explicit, 64, 1);
    let fall = references::free_fall(&s, 8).unwrap();
    let h_over_t = (1.0 / 25.0 / 64.0) / 2.0;
    assert!(
        (fall.relative_error - h_over_t).abs() < 0.1 * h_over_t,
        "{fall:?}"
    );
}

/// Explicit Euler's stability boundary is the analytic 2/ω_max (within 20 %), and a step above
/// it is caught as unstable with a remedy.
#[test]
fn explicit_euler_fails_where_theory_says() {
    // At fixed substeps: halving them where the strain runs away (the default) holds explicit
    // Euler at up to 8 × its stable step (measured 1.8e-3 s against 2.3e-4 s), by stepping
    // eighths.
    let settings = |method, substeps, iterations| SolverSettings {
        max_halvings: 0,
        ..settings(method, substeps, iterations)
    };
    let model = sheet_model(1e4, 0.0);
    let omega = highest_frequency(&model, &model.rest_positions);
    let analytic = 2.0 / omega;
    // The fewest substeps per 40 ms frame that do not explode, by bisection.
    let stable = |s: usize| swing(&model, &settings(Method::Explicit, s, 1)).is_ok();
    let (mut lo, mut hi) = (1usize, 4096usize);
    assert!(stable(hi) && !stable(lo));
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if stable(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let boundary = 0.04 / hi as f64;
    eprintln!("explicit: largest stable step {boundary:.3e} s, 2/ω = {analytic:.3e} s");
    assert!(
        (boundary - analytic).abs() < 0.2 * analytic,
        "largest stable step {boundary:.3e} s, 2/ω = {analytic:.3e} s"
    );
    // The estimate the remedy uses is on the safe side.
    assert!(weft_core::solver::explicit::stable_step(&model) <= boundary * 1.05);
    // A step half again above the boundary fails, and says what to do.
    let above = (0.04 / (1.5 * analytic)).floor() as usize;
    let err = swing(&model, &settings(Method::Explicit, above.max(1), 1)).unwrap_err();
    assert!(!err.is_empty());
    let mut w = World::new(
        Vec3::new(0.0, -9.81, 0.0),
        vec![],
        settings(Method::Explicit, above.max(1), 1),
    );
    w.air = Air::vacuum();
    w.add_cloth("sheet", model.clone());
    let e = (0..10)
        .find_map(|_| w.step_frame(0.04).err())
        .expect("unstable");
    assert!(
        e.remedy.to_string().contains("substeps to at least"),
        "{}",
        e.remedy
    );
    // The same remedy as settings: at least the substeps whose step the bound allows, and in
    // the command line's words.
    let bound = e.remedy.stable_step.unwrap();
    assert!(e.remedy.substeps_at_least && 0.04 / e.remedy.substeps as f64 <= bound);
    let flags = e.remedy.words(true);
    assert!(
        flags.contains("--substeps to at least") && flags.contains("--solver \"implicit\""),
        "{flags}"
    );
}

/// XPBD and VBD meet the static references at their recommended settings. VBD: 16 substeps × 20
/// sweeps (its adaptive start keeps a resting strip at rest, so the sweeps only refine). XPBD:
/// small steps, 2048 × 1, where each element is soft against inertia within a substep
/// (h² W″ Σ w|∇C|² ≪ 1) and one sweep is accurate; its damping is a separate implicit sweep, so
/// it does not stall the projection. Measured at 20 segments: XPBD's stretch strip is 0.71 %
/// off at 2048 × 1 and 4.0 % at 1024 × 1 (the substeps it needs grow as the segments squared).
#[test]
fn position_based_solvers_meet_the_static_references() {
    for (s, tolerance) in [
        (settings(Method::Vbd, 16, 20), 0.03),
        (settings(Method::Xpbd, 2048, 1), 0.03),
    ] {
        let tip = at_rest(references::cantilever(&s, 20).unwrap());
        assert!(tip.relative_error < tolerance, "{tip:?}");
        let stretch = at_rest(references::static_stretch(&s, 20).unwrap());
        assert!(stretch.relative_error < tolerance, "{stretch:?}");
        let sag = at_rest(references::catenary(&s, 20, 1.2).unwrap());
        assert!(sag.relative_error < 0.01, "{sag:?}");
    }
}

/// Explicit Euler just above its stability limit (1.1 × the substeps `stable_step` asks for)
/// meets the static references too: slowly (tens of thousands of substeps per frame on these
/// fine strips), but exactly as far as the discretisation allows (the stretch strip at 20
/// segments is 2.2 % off for every solver).
#[test]
fn explicit_meets_the_static_references() {
    use weft_core::references::model;
    use weft_core::solver::explicit::stable_step;
    let at_limit = |name: &str, segments: usize| {
        let needed = (1.0 / 25.0 / stable_step(&model(name, segments).unwrap())).ceil();
        settings(Method::Explicit, (1.1 * needed) as usize, 1)
    };
    let tip = at_rest(references::cantilever(&at_limit("cantilever", 10), 10).unwrap());
    assert!(tip.relative_error < 0.03, "{tip:?}");
    let stretch = at_rest(references::static_stretch(&at_limit("stretch", 20), 20).unwrap());
    assert!(stretch.relative_error < 0.03, "{stretch:?}");
    let sag = at_rest(references::catenary(&at_limit("catenary", 20), 20, 1.2).unwrap());
    assert!(sag.relative_error < 0.01, "{sag:?}");
}

/// XPBD with too few iterations is softer than its stiffness says: at 4 substeps × 1 iteration
/// the hanging strip stretches hundreds of times further than F/k (measured 4.7 cm against
/// 0.059 mm), while small steps (1024 × 1) meet F/k (0.06 % off at 10 segments).
#[test]
fn xpbd_with_few_iterations_is_soft() {
    let few = references::static_stretch(&settings(Method::Xpbd, 4, 1), 10).unwrap();
    let converged = references::static_stretch(&settings(Method::Xpbd, 1024, 1), 10).unwrap();
    eprintln!(
        "xpbd stretch: 4 × 1 {:.3e} m, 1024 × 1 {:.3e} m, F/k {:.3e} m",
        few.measured, converged.measured, few.expected
    );
    assert!(
        few.measured > 10.0 * few.expected,
        "{} vs {}",
        few.measured,
        few.expected
    );
    assert!(converged.relative_error < 0.03, "{converged:?}");
}

/// Energy: implicit Euler loses it (its numerical damping), explicit Euler below its limit keeps
/// it. An undamped sheet swings from horizontal for 0.4 s.
#[test]
fn implicit_euler_loses_energy_and_explicit_keeps_it() {
    let model = sheet_model(1e3, 0.0);
    let g = Vec3::new(0.0, -9.81, 0.0);
    let drift = |method: Method, substeps: usize| {
        let mut w = World::new(g, vec![], settings(method, substeps, 10));
        w.air = Air::vacuum();
        w.add_cloth("sheet", model.clone());
        let c = &w.cloths[0];
        let e0 = total_energy(&c.model, &c.state.positions, &c.state.velocities, &g);
        for _ in 0..10 {
            w.step_frame(0.04).unwrap();
        }
        let c = &w.cloths[0];
        (total_energy(&c.model, &c.state.positions, &c.state.velocities, &g) - e0)
            / (c.model.total_mass() * 9.81 * 0.5)
    };
    let implicit = drift(Method::Implicit, 4);
    let explicit = drift(Method::Explicit, 200);
    eprintln!(
        "energy drift over the swing (of m g L): implicit {implicit:.4}, explicit {explicit:.4}"
    );
    assert!(implicit < -0.01, "implicit {implicit}");
    assert!(
        explicit.abs() < implicit.abs() / 5.0,
        "explicit {explicit}, implicit {implicit}"
    );
}

/// Air: a flat sheet falling in still air reaches the terminal speed √(2 ρ_cloth g / (ρ C_d))
/// (1.4296 m/s for cotton), in every solver; in an updraft of that speed it hovers.
#[test]
fn a_falling_sheet_reaches_terminal_speed_and_hovers_in_an_updraft() {
    let terminal = (2.0f64 * 0.15 * 9.81 / (1.2 * 1.2)).sqrt();
    let fall = |method: Method, substeps: usize, wind: f64| {
        let mesh = weft_core::mesh::grid(1.0, 8, 100.0);
        let model = weft_core::ClothModel::new(
            &mesh,
            &weft_core::Material::cotton(),
            &[],
            weft_core::BendingModel::default(),
        )
        .unwrap();
        let mut w = World::new(
            Vec3::new(0.0, -9.81, 0.0),
            vec![],
            settings(method, substeps, 10),
        );
        w.air = Air {
            wind: [0.0, wind, 0.0],
            ..Air::default()
        };
        w.add_cloth("sheet", model);
        // 1.2 s, eight time constants (v_t / g = 0.15 s). Later a falling plate begins to
        // flutter and side-slip (it is unstable, as paper is), first in the least exact solver.
        for _ in 0..30 {
            w.step_frame(0.04).unwrap();
        }
        let c = &w.cloths[0];
        let v =
            c.state.velocities.iter().map(|v| v.y).sum::<f64>() / c.state.velocities.len() as f64;
        -v
    };
    // VBD: 3 %. Its Chebyshev acceleration overshoots what one sweep already solves exactly (the
    // drag is per particle) and 10 sweeps leave about 1 % of a step's correction.
    for (method, substeps, tolerance) in [
        (Method::Implicit, 16, 0.01),
        (Method::Xpbd, 16, 0.01),
        (Method::Vbd, 16, 0.03),
        (Method::Explicit, 400, 0.01),
    ] {
        let v = fall(method, substeps, 0.0);
        assert!(
            (v - terminal).abs() < tolerance * terminal,
            "{method:?}: {v} m/s, expected {terminal}"
        );
        let hover = fall(method, substeps, terminal);
        assert!(
            hover.abs() < tolerance * terminal,
            "{method:?} in the updraft: {hover} m/s"
        );
    }
}

/// The rapier peer (rapier3d's own soft-body cloth fed weft's model). Free fall: rapier splits
/// each step into `iterations` substeps of symplectic Euler, so after t its drop is
/// ½ g t² (1 + h/(i t)) with h the weft substep and i the iterations (measured: 2.54e-4 at
/// i = 10 and 5.10e-4 at i = 5, against 2.50e-4 and 5.00e-4). Fails if the adapter loses gravity,
/// the masses or the time step. The catenary (a 1.2 m strip pinned over a 1 m span) within
/// 4 % (measured 3.06 %): fails if the pins let go or the edges stop carrying the weight.
#[test]
fn the_rapier_peer_falls_and_hangs() {
    let t = 2.0; // `free_fall` drops for 50 frames at 25 fps
    for iterations in [5, 10] {
        let fall = references::free_fall(&settings(Method::Rapier, 8, iterations), 8).unwrap();
        let h = 1.0 / 25.0 / 8.0;
        let theory = h / (iterations as f64 * t);
        assert!(
            (fall.relative_error - theory).abs() < 0.1 * theory,
            "{iterations} iterations: {fall:?}, symplectic Euler's error {theory}"
        );
    }
    let sag = references::catenary(&settings(Method::Rapier, 8, 10), 20, 1.2).unwrap();
    assert!(sag.relative_error < 0.04, "{sag:?}");
}

/// Known gap, found by this test: the peer stretches ten times more than weft's stiffness says
/// (0.61 mm against 0.059 mm in the static stretch): its edges' spring frequency does not carry
/// cotton's 2000 N/m. Run with `cargo test -- --ignored`.
#[test]
#[ignore = "known gap: rapier's edges are 10x softer than weft's stretch stiffness"]
fn the_rapier_peer_stretches_as_the_material_says() {
    let stretch = references::static_stretch(&settings(Method::Rapier, 8, 10), 20).unwrap();
    assert!(stretch.relative_error < 0.05, "{stretch:?}");
}

/// `[solver] max_halvings`: a halved substep is two substeps of half its length, bit for bit.
/// The swinging sheet with every substep halved once (a strain change of the smallest positive
/// number halves any substep in which some yarn lengthens) is the same sheet at twice the
/// substeps, for the solvers that carry nothing from one substep to the next (explicit Euler,
/// XPBD). Fails if a halving does not put the cloth back where the substep began, steps the
/// halves at the wrong length, or counts them wrong.
#[test]
fn a_halved_substep_is_two_substeps_of_half_its_length() {
    let model = sheet_model(1e3, 0.0);
    let run = |method: Method, substeps: usize, halvings: usize| {
        let s = SolverSettings {
            max_halvings: halvings,
            max_strain_change: f64::MIN_POSITIVE,
            ..settings(method, substeps, 10)
        };
        let mut w = World::new(Vec3::new(0.0, -9.81, 0.0), Vec::new(), s);
        w.air = Air::vacuum();
        w.add_cloth("sheet", model.clone());
        let mut halved = 0;
        for _ in 0..5 {
            halved += w.step_frame(0.04).unwrap().halvings;
        }
        (w.cloths[0].state.positions.clone(), halved)
    };
    for (method, substeps) in [(Method::Explicit, 200), (Method::Xpbd, 8)] {
        let (halved, count) = run(method, substeps, 1);
        assert_eq!(count, 5 * substeps, "{method:?}: every substep halves once");
        let (fixed, none) = run(method, 2 * substeps, 0);
        assert_eq!(none, 0);
        assert_eq!(halved, fixed, "{method:?}");
    }
}

/// The rapier peer steps a world of its own, which a halved substep could not send back, so it
/// steps fixed substeps whatever `max_halvings` says. Fails if it is halved: the halves would
/// go on from the rejected try's particles, and the sheet would swing elsewhere.
#[test]
fn the_rapier_peer_is_never_halved() {
    let model = sheet_model(1e3, 0.0);
    let with = |halvings: usize| SolverSettings {
        max_halvings: halvings,
        max_strain_change: f64::MIN_POSITIVE,
        ..settings(Method::Rapier, 4, 10)
    };
    let (halved, fixed) = (
        swing(&model, &with(3)).unwrap(),
        swing(&model, &with(0)).unwrap(),
    );
    let apart = halved
        .iter()
        .zip(&fixed)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    assert!(apart == 0.0, "the sheets end {apart} m apart");
}
