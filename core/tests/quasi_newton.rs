//! The quasi-Newton solver (`method = "quasi-newton"`, experimental) against theory: what it
//! meets and where it fails. Its guarantees on scenes are in the workspace's `tests/`.

use weft_core::{metrics, references};
use weft_core::{Method, SolverSettings};

fn settings(substeps: usize, iterations: usize) -> SolverSettings {
    SolverSettings::of(Method::QuasiNewton, substeps, iterations)
}

/// Free fall is exact (the iteration starts at the Newmark prediction, where G = 0), and with
/// enough iterations it meets the static references: the catenary within 1 % and the
/// 20-segment cantilever within 3 % of the elastica at 4 substeps × 20 iterations, and both
/// come to rest, as does a fold held by friction (the 10-segment hysteresis cantilever).
/// Before the iteration stopped on the velocity its update makes (0.1 mm/s), the catenary
/// still moved at 1.6 cm/s after 500 frames and the held fold at 1.5 cm/s.
#[test]
fn quasi_newton_falls_exactly_meets_the_static_references_and_comes_to_rest() {
    let fall = references::free_fall(&settings(1, 10), 8).unwrap();
    assert!(fall.relative_error < 1e-9, "{fall:?}");
    let sag = references::catenary(&settings(4, 20), 20, 1.2).unwrap();
    assert!(sag.relative_error < 0.01 && sag.at_rest(), "{sag:?}");
    let tip = references::cantilever(&settings(4, 20), 20).unwrap();
    assert!(tip.relative_error < 0.03 && tip.at_rest(), "{tip:?}");
    let held = references::hysteresis_cantilever(&settings(4, 20), 10, 0.005).unwrap();
    assert!(held.at_rest(), "{held:?}");
}

/// Short steps converge to the same motion: the stability map's swinging sheet (k = 10 and
/// 100 N/m, 10 frames) at 128 and 512 substeps ends within 1 % of its size (RMS) of implicit
/// Euler at 2048. At short steps H₀ ≈ (2/h²) M and the first direction, the forces' whole
/// effect on the substep, is far under the stopping tolerance; an iteration that stopped
/// before taking it let the sheet fall freely until it tore (124 % strain), at k = 10 from
/// 128 substeps (0.31 ms) down.
#[test]
fn quasi_newton_converges_at_short_steps_on_a_soft_sheet() {
    for stiffness in [10.0, 100.0] {
        let model = references::sheet_model(stiffness, 0.0);
        let converged = references::swing(
            &model,
            &SolverSettings {
                substeps: 2048,
                max_halvings: 0,
                ..Default::default()
            },
        )
        .unwrap();
        for substeps in [128, 512] {
            let run = SolverSettings {
                max_halvings: 0,
                ..settings(substeps, 10)
            };
            let x = references::swing(&model, &run)
                .unwrap_or_else(|e| panic!("k = {stiffness}, {substeps} substeps: {e}"));
            let rms = metrics::rms_distance(&x, &converged) / references::SWING_SIZE;
            assert!(rms < 0.01, "k = {stiffness}, {substeps} substeps: {rms}");
        }
    }
}

/// Where it fails (README, Solvers): at one substep of ten iterations a frame the soft bending
/// of a cantilever does not converge within the step (its constant matrix carries the yarns'
/// stiffness in every direction), and the strip never comes to rest (still swinging at
/// 0.26 m/s after 500 frames, where its tip passes within 7–64 % of the elastica's, depending
/// on the last bits), ends far from the elastica, or goes unstable.
#[test]
fn quasi_newton_fails_the_cantilever_at_one_substep() {
    match references::cantilever(&settings(1, 10), 20) {
        Ok(tip) => assert!(!tip.at_rest() || tip.relative_error > 0.1, "{tip:?}"),
        Err(unstable) => assert!(
            unstable.remedy.to_string().contains("substeps"),
            "{unstable:?}"
        ),
    }
}
