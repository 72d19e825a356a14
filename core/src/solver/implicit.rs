//! Implicit Euler in the manner of Baraff & Witkin 1998, with Newton iterations. The velocity
//! is backward Euler, v₁ = v₀ + h M⁻¹ f(x₁, v₁); the position takes the mean of the two
//! velocities, x₁ = x₀ + ½ h (v₀ + v₁) (Newmark with γ = 1, β = ½). That keeps backward
//! Euler's unconditional stability and is exact where backward Euler is not: under a constant
//! force (free fall has no time-step error) and at rest (a cloth in static equilibrium has zero
//! velocity). It does not keep backward Euler's damping of stiff modes: as h ω → ∞ a mode's
//! position goes to zero, but its velocity is multiplied by −(h − 2β)/(h + 2β) a substep, β the
//! Rayleigh damping (alternating in sign where h > 2β; 0.23 in size at 16 substeps a frame, 0.67
//! at 2, with β = 2 ms; Newmark with γ = 2β_N has no high-frequency dissipation of its own). At two
//! substeps the tablecloth keeps an alternating velocity to frame 100 (0.07–0.28 m/s, its
//! positions within 2 mm) that ten times the Rayleigh damping does not remove; keeping the last
//! substep's acceleration (Newmark β_N = 0.6, ρ∞ = 0.41) stops it but raises the drape by 2–4
//! points (`docs/measurements.md`, 2026-12-24, night). Most of that rise is the single Newton
//! iterate's: at four substeps capped at three iterates, N = 40 drapes within 0.3 points of
//! the converged cloth, but let converge (4.6 iterates a substep) 0.5 points over it, and no
//! long step with more iterates comes to rest, with or without β_N = 0.6 (2026-12-25).
//! One linearisation at x₀ gives Baraff–Witkin's system with ½ h² in place of h²:
//!
//!   (M + h D + ½ h² K) Δv = h (f(x₀) + M g − D v₀ − h K v₀),   D = β K (Rayleigh damping),
//!
//! solved by conjugate gradients preconditioned by symmetric Gauss–Seidel in colour order
//! (`sparse::GaussSeidel`), filtered (Baraff–Witkin's modified PCG) so that pinned particles do
//! not move. Contact (see `contact`) enters the same
//! system: its penalty spring and damping along the normal, and friction as a tangential damping
//! that can stop a particle but never reverse it, so the springs around a particle know it is held.
//! Stiffness is the PSD part of −∂f/∂x (see `elements`).

use rayon::prelude::*;

use super::{Environment, Linearisation, Solver, StepStats};
use crate::contact::{self, Contacts, STICK_SPEED};
use crate::metrics;
use crate::model::ClothModel;
use crate::sparse::{self, Block, BlockPattern, Lists, MIN_PAR_LEN};
use crate::state::ClothState;
use crate::Vec3;
use crate::{elements, forces};

/// The velocity error (mass-weighted RMS, m/s) below which CG stops whatever its relative
/// tolerance asks: the preconditioned residual rᵀ P r ≈ Σ mᵢ |δvᵢ|² of the error δv. A cloth at
/// rest (a fold held by friction, a settled drape) has a right-hand side near zero, and solving
/// that to a relative tolerance chases rounding: the denim drapemeter took 3.5 times the CG
/// iterations without a floor, for the same drape to 0.001 points. The floor is that low because
/// P underweights slow modes where h²K ≫ M, and each substep's error gathers in a weakly damped
/// swing: at 1e-6 the static references kept moving at 0.2–5 mm/s after 500 frames, the
/// catenaries' speed growing; at 1e-8 every one of them comes to rest (under 0.1 mm/s), for 5–9 %
/// more CG iterations on the tablecloth (docs/measurements.md, 2026-12-24).
const VELOCITY_FLOOR: f64 = 1e-8;
/// `Linearisation::Prediction` linearises at x₀ instead in a substep whose prediction x₀ + h v₀
/// would raise any stretch strain by more than this: one iterate from a prediction stretched
/// far (an overhang falling on past the table's rim: 29–440 %) overshoots, and two fixed
/// substeps of the tablecloth went unstable. At 2 % they are as stable as at x₀, and the
/// drape keeps most of the prediction's gain (0.5 % keeps little of it).
const PREDICTION_REACH: f64 = 0.02;
/// A solve stopped at `max_iterations` with its preconditioned residual still over this many
/// times its target is a truncated step, and its substep is halved (`StepStats::truncated_solves`);
/// one nearer has all but converged. Measured at the cap of 200: the 0.7 mm elements of the
/// cantilever strips stopped mostly at 4–80 times (median 12–41) and jittered unless halved; the
/// tablecloth at two substeps stopped at 1.0–1.7 times (N = 80) and 1.0–17 (N = 160, median
/// 2.2), where halving them all doubled the bake's CG iterations for no lower strain.
const TRUNCATED: f64 = 10.0;
/// Extra solves a substep may take for contacts its step runs into.
const CONTACT_PASSES: usize = 2;
/// A contact the step runs into deeper than this fraction of the shortest edge gets another
/// solve (shallower ones are left to `collider::resolve_contacts`: its move strains an edge by
/// at most about this fraction).
const DEEP: f64 = 0.005;
/// A contact whose friction damper pulled harder than Coulomb's bound μ N by more than this
/// fraction is solved again sliding (`ImplicitEuler::stick`).
const RELEASE: f64 = 0.1;

pub struct ImplicitEuler {
    tolerance: f64,
    max_iterations: usize,
    newton_iterations: usize,
    newton_tolerance: f64,
    linearise_at: Linearisation,
    /// The contacts' least damping in units of h k (`contact::STEP_DAMPING`; the tests set 0
    /// to see the undamped law).
    step_damping: f64,
    /// Stretch strains at x₀ and at the prediction (for `PREDICTION_REACH`).
    strains_start: Vec<f64>,
    strains_ahead: Vec<f64>,
    pattern: BlockPattern,
    /// Every mesh edge's upper slots (for edge contacts; the triangles put every edge in the
    /// pattern): its ends' diagonal blocks (a, a) and (b, b), and the block between them.
    edge_slots: Vec<[u32; 3]>,
    rhs: Vec<Vec3>,
    dv: Vec<Vec3>,
    r: Vec<Vec3>,
    c: Vec<Vec3>,
    q: Vec<Vec3>,
    s: Vec<Vec3>,
    /// The solve's vectors in colour order (`colouring`): x = Δv, and the sweeps' outputs.
    x: Vec<Vec3>,
    t: Vec<Vec3>,
    u: Vec<Vec3>,
    w: Vec<Vec3>,
    colouring: sparse::Colouring,
    gauss_seidel: sparse::GaussSeidel,
    previous: Vec<Vec3>,
    /// The Newton iterate v₁ and its end-of-substep positions x₁.
    velocity: Vec<Vec3>,
    x1: Vec<Vec3>,
    /// The system's diagonal blocks and right-hand side without the particles' contacts, and
    /// the iterate it was linearised at: a solve redone for a changed contact set starts from
    /// them instead of assembling again (empty in a scene without colliders).
    base_diagonal: Vec<Block>,
    base_rhs: Vec<Vec3>,
    base_velocity: Vec<Vec3>,
    contacts: Contacts,
    /// Per particle contact: the friction damper (N·s/m) `stick` set for it this substep, 0
    /// where the law's holds; and whether it was released (set sliding).
    damper: Vec<f64>,
    released: Vec<bool>,
    /// Who adds to each particle's right-hand side and to each block (see `Gather`).
    gather: Gather,
    /// Per spring (stretch, then bend): its right-hand side on end a, and its block of A.
    spring_rhs: Vec<Vec3>,
    spring_block: Vec<Block>,
    /// ∂θ/∂x of each hinge at the last assembly, its θ − θ₀, its right-hand-side factor σ
    /// (rhs on vertex k is −h σ gₖ) and its matrix factor μ (block (a, b) is μ g_a g_bᵀ).
    hinge_grad: Vec<[Vec3; 4]>,
    angles: Vec<f64>,
    hinge_sigma: Vec<f64>,
    hinge_mu: Vec<f64>,
    /// Every hinge's moment and stiffness from the plates at the last assembly.
    moments: Vec<(f64, f64)>,
    /// Every plate's ∂w/∂S and ∂²w/∂S² at the last assembly (`elements::plate_moments`).
    plate_laws: Vec<[[f64; 3]; 2]>,
    /// Every hinge's θ − θ₀ at the substep's start, where `Linearisation::Prediction`
    /// linearises the folds' friction (empty without fold friction).
    start_angles: Vec<f64>,
    /// Whether any hinge has fold friction (the model's, fixed for the solver's life).
    fold_friction: bool,
    /// Per membrane triangle: its right-hand side on each vertex.
    triangle_rhs: Vec<[Vec3; 3]>,
    /// Each triangle's stiffness in `MembraneStiffness`'s form (P, Q, R, scaled by s): a
    /// block is formed where the gather adds it, which reads a third of the bytes that the
    /// nine blocks would take.
    triangle_stiffness: Vec<[Block; 3]>,
    /// A itself, as its blocks on and above the diagonal (`Gather::upper` of them, numbered
    /// as `Gather::source`): the assembly sums them, the air and the contacts add to them, and
    /// the Gauss–Seidel sweeps copy their triangles from them.
    upper_values: Vec<Block>,
    /// The air's drag law per particle, at the substep's start.
    drag: forces::AirDrag,
}

const NOT_DIAGONAL: u32 = u32::MAX;

/// Which element contributions each particle's right-hand side and each block of A's upper
/// triangle sums: springs as `e << 1 | sign` (the b end, or an off-diagonal block, takes −),
/// hinges as `h << 2 | k` (vertex k) and `h << 4 | a << 2 | b` (block (a, b)), membrane
/// triangles as `t << 2 | k` and `t << 4 | 3a + b`. A is symmetric and every element's block
/// (b, a) is its block (a, b) transposed, so A is kept as its blocks on and above the diagonal
/// (`upper` of them): half the sums, and the sweeps copy L from them transposed (`source`).
struct Gather {
    particle_springs: Lists<u32>,
    particle_hinges: Lists<u32>,
    particle_triangles: Lists<u32>,
    /// How many slots lie on and above the diagonal (column ≥ row); the lists below and
    /// `diagonal_particle` number them in slot order.
    upper: usize,
    slot_springs: Lists<u32>,
    slot_hinges: Lists<u32>,
    slot_triangles: Lists<u32>,
    /// The particle whose diagonal block an upper slot is, or NOT_DIAGONAL.
    diagonal_particle: Vec<u32>,
    /// Particle i's diagonal block among the upper slots.
    particle_diagonal: Vec<u32>,
    /// For every slot of the pattern, the upper slot that holds it (`sparse::upper_sources`).
    source: Vec<(u32, bool)>,
}

impl Gather {
    fn new(
        pattern: &BlockPattern,
        springs: &[[u32; 2]],
        spring_slots: &[[u32; 4]],
        hinges: &[[u32; 4]],
        hinge_slots: &[[u32; 16]],
        triangles: &[[u32; 3]],
        triangle_slots: &[[u32; 9]],
    ) -> Self {
        let spring_ends = springs.iter().enumerate().flat_map(|(e, p)| {
            [
                (p[0] as usize, (e as u32) << 1),
                (p[1] as usize, (e as u32) << 1 | 1),
            ]
        });
        let hinge_vertices = hinges
            .iter()
            .enumerate()
            .flat_map(|(h, v)| (0..4).map(move |k| (v[k] as usize, (h as u32) << 2 | k as u32)));
        let spring_blocks = spring_slots.iter().enumerate().flat_map(|(e, s)| {
            (0..4).map(move |k| (s[k] as usize, (e as u32) << 1 | (k == 1 || k == 2) as u32))
        });
        let hinge_blocks = hinge_slots
            .iter()
            .enumerate()
            .flat_map(|(h, s)| (0..16).map(move |k| (s[k] as usize, (h as u32) << 4 | k as u32)));
        let triangle_vertices = triangles
            .iter()
            .enumerate()
            .flat_map(|(t, v)| (0..3).map(move |k| (v[k] as usize, (t as u32) << 2 | k as u32)));
        let triangle_blocks = triangle_slots
            .iter()
            .enumerate()
            .flat_map(|(t, s)| (0..9).map(move |k| (s[k] as usize, (t as u32) << 4 | k as u32)));
        let n = pattern.rows();
        let source = sparse::upper_sources(pattern);
        let upper = source
            .iter()
            .filter(|&&(_, transposed)| !transposed)
            .count();
        let on_upper = |items: &mut dyn Iterator<Item = (usize, u32)>| -> Vec<(usize, u32)> {
            items
                .filter(|&(slot, _)| !source[slot].1)
                .map(|(slot, item)| (source[slot].0 as usize, item))
                .collect()
        };
        let (spring_blocks, hinge_blocks, triangle_blocks) = (
            on_upper(&mut spring_blocks.into_iter()),
            on_upper(&mut hinge_blocks.into_iter()),
            on_upper(&mut triangle_blocks.into_iter()),
        );
        let mut diagonal_particle = vec![NOT_DIAGONAL; upper];
        let particle_diagonal: Vec<u32> = pattern
            .diagonal
            .iter()
            .map(|&d| source[d as usize].0)
            .collect();
        for (i, &u) in particle_diagonal.iter().enumerate() {
            diagonal_particle[u as usize] = i as u32;
        }
        let m = upper;
        Gather {
            particle_springs: Lists::build(n, spring_ends),
            particle_hinges: Lists::build(n, hinge_vertices),
            particle_triangles: Lists::build(n, triangle_vertices),
            slot_springs: Lists::build(m, spring_blocks.into_iter()),
            slot_hinges: Lists::build(m, hinge_blocks.into_iter()),
            slot_triangles: Lists::build(m, triangle_blocks.into_iter()),
            upper: m,
            diagonal_particle,
            particle_diagonal,
            source,
        }
    }
}

/// Zeroes the rows of pinned particles (the filter S of Baraff–Witkin).
fn filter(v: &mut [Vec3], pinned: &[bool]) {
    v.par_iter_mut()
        .zip(pinned)
        .with_min_len(MIN_PAR_LEN)
        .for_each(|(x, &p)| {
            if p {
                *x = Vec3::zeros()
            }
        });
}

impl ImplicitEuler {
    pub fn new(
        model: &ClothModel,
        tolerance: f64,
        max_iterations: usize,
        newton_iterations: usize,
        newton_tolerance: f64,
        linearise_at: Linearisation,
    ) -> Self {
        let n = model.particle_count();
        let springs = [model.stretch(), &model.bend_springs];
        let pairs: Vec<[u32; 2]> = springs
            .iter()
            .flat_map(|s| s.a.iter().zip(&s.b).map(|(&a, &b)| [a, b]))
            .collect();
        let pattern = BlockPattern::from_elements(
            n,
            pairs
                .iter()
                .map(|p| &p[..])
                .chain(model.hinges.v.iter().map(|v| &v[..]))
                .chain(model.membrane.v.iter().map(|v| &v[..])),
        );
        // Rows in colour order, so that each colour's rows, and each row's blocks below and
        // above its diagonal (L and U), lie together for the Gauss–Seidel sweeps.
        let colouring = sparse::Colouring::new(&pattern);
        let pattern = pattern.renumbered(&colouring.order);
        let spring_slots: Vec<[u32; 4]> = pairs
            .iter()
            .map(|p| pattern.element_slots::<2, 4>(p))
            .collect();
        let hinge_slots: Vec<[u32; 16]> = model
            .hinges
            .v
            .iter()
            .map(|v| pattern.element_slots::<4, 16>(v))
            .collect();
        let triangle_slots: Vec<[u32; 9]> = model
            .membrane
            .v
            .iter()
            .map(|v| pattern.element_slots::<3, 9>(v))
            .collect();
        let gather = Gather::new(
            &pattern,
            &pairs,
            &spring_slots,
            &model.hinges.v,
            &hinge_slots,
            &model.membrane.v,
            &triangle_slots,
        );
        let zeros = || vec![Vec3::zeros(); n];
        let upper_values = vec![Block::zeros(); gather.upper];
        let edge_slots = (0..model.edges.len())
            .map(|e| {
                let s = pattern.element_slots::<2, 4>(&[model.edges.a[e], model.edges.b[e]]);
                // (a, b) or (b, a), whichever lies above the diagonal: the same upper block.
                [s[0], s[1], s[3]].map(|slot| gather.source[slot as usize].0)
            })
            .collect();
        ImplicitEuler {
            tolerance,
            max_iterations,
            newton_iterations: newton_iterations.max(1),
            newton_tolerance,
            linearise_at,
            step_damping: contact::STEP_DAMPING,
            strains_start: Vec::new(),
            strains_ahead: Vec::new(),
            pattern,
            edge_slots,
            rhs: zeros(),
            dv: zeros(),
            r: zeros(),
            c: zeros(),
            q: zeros(),
            s: zeros(),
            x: zeros(),
            t: zeros(),
            u: zeros(),
            w: zeros(),
            colouring,
            gauss_seidel: Default::default(),
            previous: zeros(),
            velocity: zeros(),
            x1: zeros(),
            base_diagonal: Vec::new(),
            base_rhs: Vec::new(),
            base_velocity: Vec::new(),
            contacts: Contacts::default(),
            damper: Vec::new(),
            released: Vec::new(),
            gather,
            spring_rhs: vec![Vec3::zeros(); pairs.len()],
            spring_block: vec![Block::zeros(); pairs.len()],
            hinge_grad: vec![[Vec3::zeros(); 4]; model.hinges.v.len()],
            angles: vec![0.0; model.hinges.v.len()],
            hinge_sigma: vec![0.0; model.hinges.v.len()],
            hinge_mu: vec![0.0; model.hinges.v.len()],
            moments: Vec::with_capacity(model.hinges.v.len()),
            plate_laws: Vec::new(),
            start_angles: Vec::new(),
            fold_friction: model.hinges.hysteresis.iter().any(|&m| m > 0.0),
            triangle_rhs: vec![[Vec3::zeros(); 3]; model.membrane.len()],
            triangle_stiffness: vec![[Block::zeros(); 3]; model.membrane.len()],
            upper_values,
            drag: forces::AirDrag::new(n),
        }
    }

    /// The friction damper c_t of particle contact `j` with normal force `fnorm` (k δ) and
    /// tangential speed `vt0` at the substep's start: μ f_n / max(|v_t₀|, v_stick) by the law,
    /// or the damper `stick` set for it this substep.
    fn friction_damping(&self, j: usize, fnorm: f64, vt0: f64) -> f64 {
        match self.damper[j] {
            c if c > 0.0 => c,
            _ => self.contacts.friction[j] * fnorm.max(0.0) / vt0.max(STICK_SPEED),
        }
    }

    /// Sets the friction damper of the particle contacts whose damper after the solve (v₁, x₁)
    /// broke Coulomb's law, for the solve again. The damper lagged at the substep's start,
    /// c_t = μ k δ / |u_t₀|, breaks it at long steps in two ways:
    /// - too weak where friction could have stopped the particle within the substep,
    ///   μ j_n ≥ h c_t |u_t₁| + m |u_t₁| (j_n = h N the normal impulse the contact law gave over
    ///   the substep, at its end as `Contacts::add_reactions` takes it): while a particle
    ///   slows, μ N |u_t₁|/|u_t₀| falls short of μ N and the speed decays by only tan θ/μ a
    ///   substep on a slope (a patch on a 20° slope crept 5.3 mm at four substeps a frame).
    ///   Such a contact is solved as stuck, c_t = μ N / v_stick;
    /// - too strong where its force c_t |u_t₁| passes μ N by more than `RELEASE`: a particle
    ///   speeding up, above all one stuck at the substep's start (|u_t₀| ≈ v_stick), whose
    ///   speed otherwise grows only by the ratio of the pull to μ N a substep. Such a contact
    ///   is solved sliding at the speed the excess would give it,
    ///   c_t = μ N / (|u_t₁| + h (c_t |u_t₁| − μ N)/m).
    ///
    /// A first touch (k δ = 0 at the substep's start) keeps the law's zero friction for its
    /// first substep: solved as stuck on its landing's impulse, the tablecloth at four substeps
    /// draped 15.0 against the converged 12.2 (N = 40, three specimens), 13.1 without
    /// (`docs/measurements.md`, 2026-12-25). Solved again, the springs around the contact
    /// answer (setting the velocity after the solve instead rang the stretch modes: a sliding
    /// patch strained 0.7 %, and the hammock's momentum balance missed by 4.8 %). A released
    /// contact is not stuck again within the substep. Contacts on a moving collider (a rigid
    /// body, a keyframed or deforming shape) keep the law: its surface velocity is the substep
    /// start's, and a cloth carried by a spinning box, stuck to it, lost 3 % of the pair's
    /// momentum balance (bar 1 %; 0.34 % with the law): the stuck damper underweights its row
    /// in the CG's preconditioned residual, and that row's residual force is momentum the box
    /// never feels. Returns how many changed.
    fn stick(
        &mut self,
        model: &ClothModel,
        colliders: &[crate::collider::Collider],
        x0: &[Vec3],
        v0: &[Vec3],
        h: f64,
    ) -> usize {
        // The path check may have added contacts since the solve (too shallow to solve again).
        self.damper.resize(self.contacts.len(), 0.0);
        self.released.resize(self.contacts.len(), false);
        let c = &self.contacts;
        let mut count = 0;
        for j in 0..c.len() {
            let i = c.particle[j] as usize;
            if model.pinned[i] || self.released[j] || colliders[c.collider[j] as usize].moves() {
                continue;
            }
            let (n, vs, m, mu) = (
                c.normal[j],
                c.surface_velocity[j],
                model.lumped_mass[i],
                c.friction[j],
            );
            let (k, cn, fnorm) = contact::step_coefficients(m, c.depth[j], h, self.step_damping);
            let (u0, u1) = (v0[i] - vs, self.velocity[i] - vs);
            let normal = k * (c.depth[j] - n.dot(&(self.x1[i] - x0[i]))) - cn * n.dot(&u1);
            let bound = mu * normal.max(fnorm);
            let speed = (u1 - n * n.dot(&u1)).norm();
            let ct = self.friction_damping(j, fnorm, (u0 - n * n.dot(&u0)).norm());
            if bound <= 0.0 {
                continue;
            }
            // A first touch is left to the law (see above).
            let first_touch = fnorm <= 0.0;
            if !first_touch
                && self.damper[j] == 0.0
                && speed > STICK_SPEED
                && h * bound >= (ct * h + m) * speed
            {
                self.damper[j] = bound / STICK_SPEED;
                count += 1;
            } else if ct * speed > bound * (1.0 + RELEASE) {
                let slip = speed + h * (ct * speed - bound) / m;
                self.damper[j] = bound / slip.max(STICK_SPEED);
                self.released[j] = true;
                count += 1;
            }
        }
        count
    }

    /// x₁ = x₀ + ½ h (v₀ + v₁); a pin moves at the velocity it is driven with (a body carrying
    /// it; zero for a fixed pin).
    fn predict(&mut self, model: &ClothModel, x0: &[Vec3], v0: &[Vec3], h: f64) {
        self.x1
            .par_iter_mut()
            .zip(x0)
            .zip(v0)
            .zip(&self.velocity)
            .zip(&model.pinned)
            .with_min_len(MIN_PAR_LEN)
            .for_each(|((((x, x0), v0), v1), &pinned)| {
                *x = if pinned {
                    x0 + v0 * h
                } else {
                    x0 + (v0 + v1) * (0.5 * h)
                }
            });
    }

    /// The system's elastic, fold-friction, gravity and mass parts at positions `x`: into
    /// `rhs`, h (f(x) + M g) − h φ K u − h (φ − β) K_f u, and into `upper_values`,
    /// A = M + s K + ½h² K_f, with s = ½h² + hβ (K_f the fold friction's springs, which the
    /// Rayleigh damping leaves out: a sticking fold holds, it does not creep). Every element is
    /// evaluated in parallel into its own slots, then each particle and each block on and above
    /// the diagonal sums what its elements left, in a fixed order (deterministic at any thread
    /// count); the blocks below are those blocks' transposes. With `friction_at`
    /// (each hinge's θ − θ₀ elsewhere) the folds' friction is linearised there instead of at `x`:
    /// τ(δ₀) + k(δ₀) (δ − δ₀).
    #[allow(clippy::too_many_arguments)]
    fn assemble(
        &mut self,
        model: &ClothModel,
        x: &[Vec3],
        u: &[Vec3],
        anchors: &[f64],
        friction_at: Option<&[f64]>,
        phi: f64,
        h: f64,
        scale: f64,
        g: &Vec3,
    ) {
        self.spring_rhs
            .par_iter_mut()
            .zip(self.spring_block.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_PAR_LEN)
            .for_each(|(e, (r, block))| {
                let (springs, i) = model.solver_spring(e);
                let (fa, ke) = elements::spring(springs, i, x);
                let (a, b) = (springs.a[i] as usize, springs.b[i] as usize);
                *r = (fa - ke * (u[a] - u[b]) * phi) * h;
                *block = ke * scale;
            });
        let (hs, beta) = (&model.hinges, model.material.damping);
        elements::hinge_geometry(hs, x, &mut self.hinge_grad, &mut self.angles);
        elements::plate_moments(hs, &self.angles, &mut self.plate_laws, &mut self.moments);
        let (angles, moments, grads) = (&self.angles, &self.moments, &self.hinge_grad);
        self.hinge_sigma
            .par_iter_mut()
            .zip(self.hinge_mu.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_PAR_LEN)
            .for_each(|(i, (sigma, mu))| {
                let (tau, k) = match moments.get(i) {
                    Some(&m) => m,
                    None => elements::hinge_law(hs, i, angles[i], angles),
                };
                let gi = &grads[i];
                let v = hs.v[i].map(|j| j as usize);
                let rate: f64 = (0..4).map(|a| gi[a].dot(&u[v[a]])).sum();
                let (tf, kf) = match friction_at {
                    Some(at) => {
                        let (tf, kf) = elements::fold_friction(hs, i, at[i], anchors[i]);
                        (tf + kf * (angles[i] - at[i]), kf)
                    }
                    None => elements::fold_friction(hs, i, angles[i], anchors[i]),
                };
                *sigma = tau + tf + (phi * k + (phi - beta) * kf) * rate;
                *mu = scale * k + (scale - h * beta) * kf;
            });
        // The membrane triangles: K_ab = W″ g_a g_bᵀ (+ the stretched yarn's transverse part)
        // summed over each triangle's conditions, in `MembraneStiffness`'s form.
        let te = &model.membrane;
        self.triangle_rhs
            .par_iter_mut()
            .zip(self.triangle_stiffness.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_PAR_LEN)
            .for_each(|(t, (r, stiffness))| {
                let v = te.v[t].map(|j| j as usize);
                let (du, dv) = (&te.du[t], &te.dv[t]);
                let m = elements::membrane_stiffness(te, t, x);
                let ku = m.times(du, dv, &v.map(|j| u[j]));
                for a in 0..3 {
                    r[a] = (m.force(du, dv, a) - ku[a] * phi) * h;
                }
                *stiffness = [m.p * scale, m.q * scale, m.r * scale];
            });
        let gather = &self.gather;
        let (spring_rhs, sigma) = (&self.spring_rhs, &self.hinge_sigma);
        let triangle_rhs = &self.triangle_rhs;
        self.rhs
            .par_iter_mut()
            .enumerate()
            .with_min_len(MIN_PAR_LEN)
            .for_each(|(i, r)| {
                let mut acc = g * (model.lumped_mass[i] * h);
                for &item in gather.particle_springs.of(i) {
                    let f = spring_rhs[(item >> 1) as usize];
                    acc += if item & 1 == 0 { f } else { -f };
                }
                for &item in gather.particle_hinges.of(i) {
                    let (hinge, k) = ((item >> 2) as usize, (item & 3) as usize);
                    acc -= grads[hinge][k] * (h * sigma[hinge]);
                }
                for &item in gather.particle_triangles.of(i) {
                    acc += triangle_rhs[(item >> 2) as usize][(item & 3) as usize];
                }
                *r = acc;
            });
        let (spring_block, mu) = (&self.spring_block, &self.hinge_mu);
        let triangle_stiffness = &self.triangle_stiffness;
        let diagonal_of = &gather.diagonal_particle;
        self.upper_values
            .par_iter_mut()
            .enumerate()
            .with_min_len(MIN_PAR_LEN)
            .for_each(|(u, out)| {
                let mut acc = match diagonal_of[u] {
                    NOT_DIAGONAL => Block::zeros(),
                    i => Block::identity() * model.lumped_mass[i as usize],
                };
                for &item in gather.slot_springs.of(u) {
                    let b = &spring_block[(item >> 1) as usize];
                    if item & 1 == 0 {
                        acc += b;
                    } else {
                        acc -= b;
                    }
                }
                for &item in gather.slot_hinges.of(u) {
                    let hinge = (item >> 4) as usize;
                    let (a, b) = (((item >> 2) & 3) as usize, (item & 3) as usize);
                    let gi = &grads[hinge];
                    acc += gi[a] * (gi[b] * mu[hinge]).transpose();
                }
                for &item in gather.slot_triangles.of(u) {
                    let (t, k) = ((item >> 4) as usize, (item & 15) as usize);
                    let [p, q, r] = &triangle_stiffness[t];
                    acc += elements::membrane_block(p, q, r, &te.du[t], &te.dv[t], k / 3, k % 3);
                }
                *out = acc;
            });
    }

    /// Filtered CG on A Δv = rhs, preconditioned by symmetric Gauss–Seidel in colour order
    /// (`sparse::GaussSeidel`, by Eisenstat's trick), warm-started from `dv`, to the
    /// preconditioned residual rᵀ M⁻¹ r `tolerance` × that of rhs, or `floor` if that is
    /// larger. Returns the iterations, the target, and whether it stopped at `max_iterations`
    /// with its residual still over `TRUNCATED` times the target's. Against block-Jacobi it
    /// takes half the iterations (the tablecloth: 1.9–2.1× fewer at N = 40 to 160) at about
    /// 1.7× the time an iteration (`docs/measurements.md`, 2026-12-24). A `redo` (the last
    /// solve's system with another contact set) changed only the diagonal blocks, so the
    /// sweeps keep their triangles.
    fn solve(&mut self, pinned: &[bool], floor: f64, redo: bool) -> (usize, f64, bool) {
        let (p, k) = (&self.pattern, &self.colouring);
        let gs = &mut self.gauss_seidel;
        gs.update(p, &self.upper_values, &self.gather.source, k, pinned, redo);
        // The residual of the warm start, b − A Δv (pinned rows zero), in colour order, and
        // r̂ = (D + L)⁻¹ r, the residual of the split system.
        filter(&mut self.dv, pinned);
        k.gather(&self.dv, &mut self.x);
        gs.times(&self.x, &mut self.q);
        k.gather(&self.rhs, &mut self.w);
        self.t
            .par_iter_mut()
            .zip(&self.w)
            .zip(&self.q)
            .with_min_len(MIN_PAR_LEN)
            .for_each(|((r, b), q)| *r = b - q);
        // Pinned rows are zero in every sweep's output (their D⁻¹ is zero).
        gs.forward(k, &self.t, &mut self.r);
        // The target, from b̂ = (D + L)⁻¹ b: b̂ᵀ D b̂ = bᵀ M⁻¹ b.
        std::mem::swap(&mut self.w, &mut self.t);
        gs.forward(k, &self.t, &mut self.w);
        let b_norm = gs.precondition_dot(&self.w, &mut self.s);
        let target = (self.tolerance * self.tolerance * b_norm).max(floor);
        let mut delta = gs.precondition_dot(&self.r, &mut self.s);
        // The first direction is s itself (β = 0 on a zeroed c).
        self.c.fill(Vec3::zeros());
        let mut beta = 0.0;
        let mut iterations = 0;
        while iterations < self.max_iterations && delta > target {
            // Three passes an iteration: c ← s + β c with t = (D + U)⁻¹ c; Â c = t + w with
            // w = (D + L)⁻¹ (c − D t) and cᵀ Â c; the update with rᵀ D r.
            gs.backward_direction(k, &self.s, beta, &mut self.c, &mut self.t, &mut self.u);
            let cq = gs.forward_dot(k, &self.u, &self.t, &self.c, &mut self.w);
            if cq <= 0.0 {
                break;
            }
            let alpha = delta / cq;
            let next = gs.step(
                alpha,
                &self.t,
                &self.w,
                &mut self.x,
                &mut self.r,
                &mut self.s,
            );
            beta = next / delta;
            delta = next;
            iterations += 1;
        }
        k.scatter(&self.x, &mut self.dv);
        // delta and target are squared residuals.
        let truncated = iterations >= self.max_iterations && delta > TRUNCATED * TRUNCATED * target;
        (iterations, target, truncated)
    }
}

impl Solver for ImplicitEuler {
    fn name(&self) -> &'static str {
        "implicit"
    }

    /// The warm start: the last substep's Δv.
    fn carried(&self) -> Option<super::Carried> {
        Some(super::Carried::of(&[&self.dv], &[]))
    }

    fn restore(&mut self, carried: &super::Carried) {
        carried.vector_into(0, &mut self.dv);
    }

    fn step(
        &mut self,
        model: &ClothModel,
        state: &mut ClothState,
        env: &Environment,
        h: f64,
    ) -> StepStats {
        let beta = model.material.damping;
        let g = env.gravity;
        let (x0, v0, anchors) = (&state.positions, &state.velocities, &state.fold_anchors);
        self.contacts
            .find_ahead(env.colliders, model, x0, Some((v0, env.gravity, h)));
        let air = env.air.acts();
        if air {
            self.drag.update(&env.air, model, x0, v0);
        }
        self.velocity.copy_from_slice(v0);
        let at_prediction = self.linearise_at == Linearisation::Prediction && {
            self.predict(model, x0, v0, h);
            metrics::stretch_strains(model, x0, &mut self.strains_start);
            metrics::stretch_strains(model, &self.x1, &mut self.strains_ahead);
            metrics::largest_rise(&self.strains_start, &self.strains_ahead) <= PREDICTION_REACH
        };
        let hs = &model.hinges;
        self.start_angles.clear();
        if at_prediction && self.fold_friction {
            // A fold's friction is a slider: linearised at the prediction, a fold sticking at x₀
            // can look slipping there and lose its spring, and a cloth never settles (the
            // drapemeter's hem fluttered at 0.05–0.16 m/s). So it keeps x₀'s linearisation.
            self.start_angles.resize(hs.v.len(), 0.0);
            self.start_angles
                .par_iter_mut()
                .enumerate()
                .with_min_len(MIN_PAR_LEN)
                .for_each(|(i, delta)| *delta = elements::hinge_delta(hs, i, x0));
        }
        let (mut iterations, mut newton, mut passes, mut truncated) = (0, 0, 0, 0);
        let (mut first_target, mut redo, mut sticks) = (0.0, false, 0);
        self.damper.clear();
        self.released.clear();
        let colliders = !env.colliders.is_empty();
        // Newton on M(v₁ − v₀) = h f(x₁) + h M g − h D v₁: the first iterate linearises f at x₀
        // (Baraff–Witkin's one step), or with `Linearisation::Prediction` at x₀ + h v₀ (Newton
        // from v₁ = v₀); later ones at the current x₁, until the update moves no particle by
        // more than `newton_tolerance` of the shortest edge.
        // A = M + (½h² + h β) K + h D_air, the air's drag linearised at v₀ (f = −D_air v).
        let scale = 0.5 * h * h + h * beta;
        let mut first = true;
        loop {
            if redo {
                // The same linearisation, another contact set: the last solve again.
                for (&d, b) in self
                    .gather
                    .particle_diagonal
                    .iter()
                    .zip(&self.base_diagonal)
                {
                    self.upper_values[d as usize] = *b;
                }
                self.rhs.copy_from_slice(&self.base_rhs);
                self.velocity.copy_from_slice(&self.base_velocity);
                if !first {
                    self.predict(model, x0, v0, h);
                }
            } else {
                first = newton == 0 && !at_prediction;
                if first {
                    // rhs = h (f + M g) − h (β + h) K v₀.
                    self.assemble(model, x0, v0, anchors, None, beta + h, h, scale, &g);
                } else {
                    // rhs = h (f(x₁) + M g) − h β K v₁ − M (v₁ − v₀) (at the prediction,
                    // v₁ = v₀ and x₁ = x₀ + h v₀).
                    self.predict(model, x0, v0, h);
                    let (x1, v1) = (
                        std::mem::take(&mut self.x1),
                        std::mem::take(&mut self.velocity),
                    );
                    let at = std::mem::take(&mut self.start_angles);
                    let friction_at = (!at.is_empty()).then_some(&at[..]);
                    self.assemble(model, &x1, &v1, anchors, friction_at, beta, h, scale, &g);
                    (self.x1, self.velocity, self.start_angles) = (x1, v1, at);
                    self.rhs
                        .par_iter_mut()
                        .zip(&model.lumped_mass)
                        .zip(self.velocity.par_iter().zip(v0))
                        .with_min_len(MIN_PAR_LEN)
                        .for_each(|((b, &m), (v1, v0))| *b -= (v1 - v0) * m);
                }
                if air {
                    for i in 0..model.particle_count() {
                        // f = b − D v₁: D into the matrix, b − D v into the right-hand side.
                        let d = self.gather.particle_diagonal[i] as usize;
                        let drag = &self.drag.particles[i];
                        self.upper_values[d] += drag.d * h;
                        self.rhs[i] += (drag.b - drag.d * self.velocity[i]) * h;
                    }
                }
                // Edge contacts: the same at a point x_p = (1 − t) x_a + t x_b of the edge, the
                // force shared by its ends with weights w = (1 − t, t), the stiffness as w wᵀ ⊗ K.
                let edges = &self.contacts.edges;
                for j in 0..edges.len() {
                    let e = edges.edge[j] as usize;
                    let ends = [model.edges.a[e] as usize, model.edges.b[e] as usize];
                    let t = edges.t[j];
                    let w = [1.0 - t, t];
                    let point = |v: &[Vec3]| v[ends[0]] * w[0] + v[ends[1]] * w[1];
                    let m = w[0] * model.lumped_mass[ends[0]] + w[1] * model.lumped_mass[ends[1]];
                    let nrm = edges.normal[j];
                    let nn = nrm * nrm.transpose();
                    let tangent = Block::identity() - nn;
                    let vs = edges.surface_velocity[j];
                    let (vp0, vp) = (point(v0) - vs, point(&self.velocity) - vs);
                    let (k, c, fnorm) =
                        contact::step_coefficients(m, edges.depth[j], h, self.step_damping);
                    let normal_rhs = if first {
                        fnorm - h * k * nrm.dot(&(vp0 + vs)) - c * nrm.dot(&vp0)
                    } else {
                        fnorm - k * nrm.dot(&(point(&self.x1) - point(x0))) - c * nrm.dot(&vp)
                    };
                    let ct = edges.friction[j] * fnorm / (tangent * vp0).norm().max(STICK_SPEED);
                    let block = nn * (0.5 * h * h * k + h * c) + tangent * (h * ct);
                    // The block is symmetric: (a, b) and (b, a) take the same one.
                    let slots = self.edge_slots[e];
                    for (s, (p, q)) in slots.iter().zip([(0, 0), (0, 1), (1, 1)]) {
                        self.upper_values[*s as usize] += block * (w[p] * w[q]);
                    }
                    let f = nrm * (h * normal_rhs) - tangent * vp * (h * ct);
                    self.rhs[ends[0]] += f * w[0];
                    self.rhs[ends[1]] += f * w[1];
                }
                if colliders {
                    // What a redone solve starts from: all but the particles' contacts, which
                    // touch only the diagonal blocks and the right-hand side.
                    let diagonal = &self.gather.particle_diagonal;
                    self.base_diagonal.clear();
                    self.base_diagonal
                        .extend(diagonal.iter().map(|&d| self.upper_values[d as usize]));
                    copy_into(&mut self.base_rhs, &self.rhs);
                    copy_into(&mut self.base_velocity, &self.velocity);
                }
            }
            self.damper.resize(self.contacts.len(), 0.0);
            self.released.resize(self.contacts.len(), false);
            // Contacts, linearised at x₀: f = (k δ − k n·(x₁ − x₀)) n − c (n·v₁) n with
            // c = max(2 m ω, `STEP_DAMPING` h k) (the trapezoidal rule's reflection damped), and
            // friction f_t = −c_t v_t with c_t = μ k δ / max(|v_t₀|, v_stick).
            for j in 0..self.contacts.len() {
                let i = self.contacts.particle[j] as usize;
                let nrm = self.contacts.normal[j];
                // Damping and friction act on the velocity relative to the surface (v_s).
                let vs = self.contacts.surface_velocity[j];
                let (k, c, fnorm) = contact::step_coefficients(
                    model.lumped_mass[i],
                    self.contacts.depth[j],
                    h,
                    self.step_damping,
                );
                let nn = nrm * nrm.transpose();
                let d = self.gather.particle_diagonal[i] as usize;
                self.upper_values[d] += nn * (0.5 * h * h * k + h * c);
                let normal_rhs = if first {
                    fnorm - (h * k + c) * nrm.dot(&v0[i]) + c * nrm.dot(&vs)
                } else {
                    fnorm
                        - k * nrm.dot(&(self.x1[i] - x0[i]))
                        - c * nrm.dot(&(self.velocity[i] - vs))
                };
                self.rhs[i] += nrm * (h * normal_rhs);
                let tangent = Block::identity() - nn;
                let vt0 = (tangent * (v0[i] - vs)).norm();
                // A speculative contact (δ < 0: still above the surface at x₀) has no normal
                // force to bound friction by; its friction starts with the next substep.
                let ct = self.friction_damping(j, fnorm, vt0);
                self.upper_values[d] += tangent * (h * ct);
                self.rhs[i] -= tangent * (self.velocity[i] - vs) * (h * ct);
            }
            if newton > 0 && !redo {
                // A correction: start it from zero (a redone solve starts from its last answer;
                // a first solve, from the last substep's Δv).
                self.dv.iter_mut().for_each(|d| *d = Vec3::zeros());
            }
            // A solve redone for contacts that joined is a local correction: it needs the
            // residual only as small as the first solve left it (inexact Newton), not smaller
            // by `tolerance` again. Any solve may stop at `VELOCITY_FLOOR`.
            let floor = if redo {
                first_target
            } else {
                VELOCITY_FLOOR * VELOCITY_FLOOR * model.total_mass()
            };
            let (its, target, cut_short) = self.solve(&model.pinned, floor, redo);
            iterations += its;
            truncated += usize::from(cut_short);
            if newton == 0 && !redo {
                first_target = target;
            }
            newton += 1;
            let mut largest = 0.0f64;
            for (v, dv) in self.velocity.iter_mut().zip(&self.dv) {
                *v += dv;
                largest = largest.max(dv.norm_squared());
            }
            // Contacts the step ran into deeper than `DEEP` join the system, which is solved
            // again with them (at most `CONTACT_PASSES` more solves a substep).
            let mut met = 0;
            if passes < CONTACT_PASSES {
                self.predict(model, x0, v0, h);
                met = self.contacts.add_path_contacts(
                    env.colliders,
                    model,
                    x0,
                    &self.x1,
                    DEEP * model.shortest_edge,
                );
                passes += 1;
            }
            let converged = newton >= self.newton_iterations
                || largest.sqrt() * h <= self.newton_tolerance * model.shortest_edge;
            // Contacts whose friction broke Coulomb's law are solved again with the damper
            // `stick` sets (at most `CONTACT_PASSES` more solves a substep).
            let mut stuck = 0;
            if met == 0 && converged && sticks < CONTACT_PASSES {
                self.predict(model, x0, v0, h);
                stuck = self.stick(model, env.colliders, x0, v0, h);
                sticks += 1;
            }
            if met == 0 && stuck == 0 && converged {
                break;
            }
            // Converged but for the contacts: the same solve with the new set. Otherwise the
            // next Newton iterate, with the new set.
            redo = (met > 0 || stuck > 0) && converged;
        }
        // Warm start of the next substep: this substep's whole Δv.
        self.dv
            .par_iter_mut()
            .zip(&self.velocity)
            .zip(v0)
            .with_min_len(MIN_PAR_LEN)
            .for_each(|((dv, v1), v0)| *dv = v1 - v0);
        self.previous.copy_from_slice(x0);
        self.predict(model, x0, v0, h);
        state.positions.copy_from_slice(&self.x1);
        for (i, v) in state.velocities.iter_mut().enumerate() {
            if !model.pinned[i] {
                *v = self.velocity[i];
            }
        }
        let stats = super::finish_substep(
            model,
            env,
            &self.previous,
            state,
            &self.contacts,
            self.step_damping,
            newton,
            iterations,
        );
        StepStats {
            truncated_solves: truncated,
            ..stats
        }
    }
}

/// `dst = src`, sizing `dst` on first use.
fn copy_into<T: Copy>(dst: &mut Vec<T>, src: &[T]) {
    dst.clear();
    dst.extend_from_slice(src);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::fixtures::curved_cases;

    /// One long step (40 ms, a frame at 25 fps) of a 1 m cotton sheet swinging down about its
    /// pinned edge at 4 rad/s: the rotation carries each row along an arc, which the forces
    /// linearised at the start (x₀) miss by the edges' turn, and those linearised at the inertial
    /// prediction x₀ + h v₀ miss by less. Each one-iterate step is compared with the same step
    /// solved to Newton's convergence; fails if `Linearisation::Prediction` does not start
    /// Newton from v₁ = v₀ (then it is the start's step, or worse).
    #[test]
    fn a_long_step_linearised_at_the_prediction_lands_nearer_newtons_answer() {
        use crate::material::Material;
        let mesh = crate::mesh::sheet(12, 12, |u, v| Vec3::new(u, 1.0, v));
        let edge: Vec<u32> = (0..mesh.positions.len() as u32)
            .filter(|&i| mesh.positions[i as usize].z < 1e-9)
            .collect();
        let model = ClothModel::new(&mesh, &Material::cotton(), &edge, Default::default()).unwrap();
        let env = Environment {
            gravity: Vec3::new(0.0, -9.81, 0.0),
            colliders: &[],
            air: crate::Air::vacuum(),
            coupling: None,
        };
        let mut start = ClothState::at_rest(&model);
        for (v, p) in start.velocities.iter_mut().zip(&mesh.positions) {
            // ω × r about the pinned edge (the x axis at y = 1), ω = 4 rad/s: down at 4 z m/s.
            *v = Vec3::new(0.0, -4.0 * p.z, 0.0);
        }
        for &i in &edge {
            start.velocities[i as usize] = Vec3::zeros();
        }
        let h = 0.04;
        let step = |linearise_at, newton, tolerance| {
            let mut solver =
                ImplicitEuler::new(&model, tolerance, 10_000, newton, 1e-9, linearise_at);
            let mut state = start.clone();
            solver.step(&model, &mut state, &env, h);
            state.positions
        };
        let converged = step(Linearisation::Start, 50, 1e-10);
        let again = step(Linearisation::Prediction, 50, 1e-10);
        let off = |x: &[Vec3], y: &[Vec3]| {
            x.iter()
                .zip(y)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max)
        };
        assert!(
            off(&converged, &again) < 1e-6,
            "Newton converges to one answer from either start"
        );
        let (at_start, at_prediction) = (
            off(&step(Linearisation::Start, 1, 1e-10), &converged),
            off(&step(Linearisation::Prediction, 1, 1e-10), &converged),
        );
        eprintln!("one iterate off Newton's answer: {at_start:.3e} m at the start, {at_prediction:.3e} m at the prediction");
        assert!(
            at_prediction < 0.5 * at_start,
            "at the prediction {at_prediction:.3e} m off, at the start {at_start:.3e} m"
        );
    }

    /// What the step does to a stiff mode (h ω ≫ 1): a strip 10 cm long, pinned along one end,
    /// its free end started along the strip at 1 cm/s, no gravity, 20 ms substeps (its stretch
    /// modes far stiffer than that). The step's eigenvalues tend to 0 and −(h − 2β)/(h + 2β) (β the
    /// Rayleigh damping): positions go to zero, while what is left of the velocity alternates
    /// in sign and shrinks by |h − 2β|/(h + 2β) a substep, by nothing without Rayleigh damping
    /// (Newmark with γ = 2β_N = 1 has no high-frequency dissipation of its own). Measured
    /// within 0.03 (the finite h ω) at β = 0, 2 and 5 ms; fails if the position update or
    /// the damping's place in the system changes.
    #[test]
    fn a_stiff_mode_alternates_and_only_the_rayleigh_damping_shrinks_it() {
        use crate::material::Material;
        let mesh = crate::mesh::sheet(4, 1, |u, v| Vec3::new(0.1 * u, 1.0, 0.02 * v));
        let pinned: Vec<u32> = (0..mesh.positions.len() as u32)
            .filter(|&i| mesh.positions[i as usize].x < 1e-9)
            .collect();
        let env = Environment {
            gravity: Vec3::zeros(),
            colliders: &[],
            air: crate::Air::vacuum(),
            coupling: None,
        };
        let h = 0.02;
        for beta in [0.0, 2e-3, 5e-3] {
            let material = Material {
                damping: beta,
                bending_hysteresis: 0.0,
                ..Material::cotton()
            };
            let model = ClothModel::new(&mesh, &material, &pinned, Default::default()).unwrap();
            let mut state = ClothState::at_rest(&model);
            for (v, p) in state.velocities.iter_mut().zip(&mesh.positions) {
                if p.x > 0.099 {
                    *v = Vec3::new(0.01, 0.0, 0.0);
                }
            }
            let mut solver = ImplicitEuler::new(&model, 1e-12, 1000, 1, 1e-3, Linearisation::Start);
            // Two steps to leave the start's mix of modes, then the ratio of one substep's
            // velocity to the last's.
            let mut last = Vec::new();
            let mut ratio = 0.0;
            for _ in 0..4 {
                last.clone_from(&state.velocities);
                solver.step(&model, &mut state, &env, h);
                let dot: f64 = state
                    .velocities
                    .iter()
                    .zip(&last)
                    .map(|(a, b)| a.dot(b))
                    .sum();
                let norm: f64 = last.iter().map(|v| v.norm_squared()).sum();
                ratio = dot / norm;
            }
            let expected = -(h - 2.0 * beta) / (h + 2.0 * beta);
            eprintln!("β = {beta} s: velocity ratio a substep {ratio:.4}, expected {expected:.4}");
            assert!(
                (ratio - expected).abs() < 0.03,
                "β = {beta} s: {ratio:.4} a substep, expected {expected:.4}"
            );
        }
    }

    /// The path contacts behind the speculative ones: a strip 1 m long, stretched by 10 %, whose
    /// ends (outside a 20 cm bar under its middle, 5 mm below it) are driven down at 3 m/s. At
    /// rest, the middle predicts no contact; in one step of 10 ms the tension drags it into the
    /// bar, and the solve redone with the contacts it ran into stops it on the bar: the strip
    /// runs on from the bar's rim with a drop of 1.5 mm to the next particle. Fails if the path
    /// contacts are not taken in or the solve is not redone: `resolve_contacts` then lifts the
    /// particles over the bar back after the solve, and the drop there is 6.8 mm. The step is
    /// taken without the contacts' step damping, which brakes a particle before it touches: with
    /// it the strip stops 2.3 mm over the gap after this one step (`contact::step_coefficients`).
    #[test]
    fn a_step_that_runs_into_a_collider_is_solved_again_with_it() {
        use crate::collider::{Collider, ColliderShape};
        use crate::material::Material;
        use crate::model::ClothModel;
        let mesh = crate::mesh::sheet(20, 2, |u, v| Vec3::new(u - 0.5, 1.0, 0.1 * v - 0.05));
        let ends: Vec<u32> = (0..mesh.positions.len() as u32)
            .filter(|&i| mesh.positions[i as usize].x.abs() > 0.499)
            .collect();
        let model = ClothModel::new(&mesh, &Material::cotton(), &ends, Default::default()).unwrap();
        let bar = Collider::new(
            "bar",
            ColliderShape::Box {
                half_extents: Vec3::new(0.1, 0.05, 0.5),
            },
            Vec3::new(0.0, 1.0 - 0.005 - 0.05, 0.0),
            Vec3::zeros(),
        );
        let gap = model.material.thickness + bar.thickness;
        assert!(gap < 0.004, "the strip starts outside the gap");
        let env = Environment {
            gravity: Vec3::new(0.0, -9.81, 0.0),
            colliders: std::slice::from_ref(&bar),
            air: crate::Air::vacuum(),
            coupling: None,
        };
        let mut state = ClothState::at_rest(&model);
        for p in &mut state.positions {
            p.x *= 1.1;
        }
        for &i in &ends {
            state.velocities[i as usize] = Vec3::new(0.0, -3.0, 0.0);
        }
        let mut solver = ImplicitEuler::new(&model, 1e-6, 1000, 1, 1e-3, Linearisation::Start);
        solver.step_damping = 0.0;
        let stats = solver.step(&model, &mut state, &env, 0.01);
        assert_eq!(
            stats.newton_iterations, 2,
            "solved once, then again with the contacts"
        );
        let top = 1.0 - 0.005;
        let height = |x: f64| {
            let i = (0..state.positions.len())
                .find(|&i| (state.positions[i].x - x).abs() < 1e-6 && state.positions[i].z < -0.04)
                .unwrap();
            state.positions[i].y
        };
        // Particles at x = 0, ±0.055 are over the bar; ±0.11 just past its rims (±0.1).
        for x in [-0.055, 0.0, 0.055] {
            let y = height(x);
            assert!((y - (top + gap)).abs() < 1e-3, "{x}: {y} off the bar");
        }
        for side in [-1.0, 1.0] {
            let drop = height(0.055 * side) - height(0.11 * side);
            assert!(drop > 0.0 && drop < 0.003, "drop at the rim {drop}");
        }
    }

    /// A long substep of the trapezoidal rule reflects the velocity of a particle its contact
    /// holds; the step damping (`contact::STEP_DAMPING`) takes most of that out. A sheet in the
    /// gap over a box (δ = 1 µm), moving into it at 0.1 m/s without gravity, so that its springs
    /// carry no load and every particle is the one-dimensional law: over h = 10 ms,
    /// m (v₁ − v₀) = h (k (δ − ½ h (v₀ + v₁)) − c v₁), so
    /// v₁ = (v₀ (1 − ½ h²ω²) + h ω² δ) / (1 + ½ h²ω² + h c/m): −0.83 v₀ with c = 2 m ω,
    /// −0.20 v₀ with c = 2 h k. Fails if the damping is dropped or taken at another size.
    #[test]
    fn a_long_step_does_not_reflect_the_velocity_of_a_contact() {
        use crate::collider::{Collider, ColliderShape};
        use crate::contact::{CONTACT_FREQUENCY, STEP_DAMPING};
        use crate::material::Material;
        use crate::model::ClothModel;
        let material = Material::cotton();
        let (top, depth) = (0.5, 1e-6);
        let height = top + material.thickness - depth;
        let mesh = crate::mesh::sheet(2, 2, |u, v| Vec3::new(0.1 * u, height, 0.1 * v));
        let model = ClothModel::new(&mesh, &material, &[], Default::default()).unwrap();
        let table = Collider::new(
            "table",
            ColliderShape::Box {
                half_extents: Vec3::new(1.0, 0.25, 1.0),
            },
            Vec3::new(0.0, top - 0.25, 0.0),
            Vec3::zeros(),
        );
        let env = Environment {
            gravity: Vec3::zeros(),
            colliders: std::slice::from_ref(&table),
            air: crate::Air::vacuum(),
            coupling: None,
        };
        let (h, v0, w) = (0.01, -0.1, CONTACT_FREQUENCY);
        for (step_damping, c_over_m, reflected) in [
            (0.0, 2.0 * w, -0.827),
            (STEP_DAMPING, STEP_DAMPING * h * w * w, -0.199),
        ] {
            let mut state = ClothState::at_rest(&model);
            state.velocities.iter_mut().for_each(|v| v.y = v0);
            let mut solver = ImplicitEuler::new(&model, 1e-12, 1000, 1, 1e-3, Linearisation::Start);
            solver.step_damping = step_damping;
            solver.step(&model, &mut state, &env, h);
            let hw2 = 0.5 * h * h * w * w;
            let v1 = (v0 * (1.0 - hw2) + h * w * w * depth) / (1.0 + hw2 + h * c_over_m);
            assert!((v1 / v0 - reflected).abs() < 1e-3, "{} v₀", v1 / v0);
            for (i, v) in state.velocities.iter().enumerate() {
                assert!(
                    (v.y - v1).abs() < 1e-4 * v0.abs() && v.x.abs() + v.z.abs() < 1e-9,
                    "damping {step_damping}, particle {i}: {v} against {v1}"
                );
            }
        }
    }

    /// The matrix the implicit solver assembles is the exact stiffness K = −∂f/∂x where its
    /// dropped terms vanish (`curved_cases`; for plates, a majorant of it, see below): K v is
    /// compared with central differences of the force along v, and the right side with the
    /// force. Fails if a Hessian block drops a term (the transverse parts, a hinge's or a
    /// plate's k g gᵀ), has a wrong gradient or stiffness, or lands in the wrong slot.
    #[test]
    fn assembled_stiffness_is_minus_the_force_derivative() {
        for case in curved_cases() {
            let (m, x, label) = (&case.model, &case.x, &case.label);
            let n = m.particle_count();
            let zero = vec![Vec3::zeros(); n];
            let mut solver = ImplicitEuler::new(m, 1e-3, 100, 1, 1e-3, Linearisation::Start);
            solver.assemble(
                m,
                x,
                &zero,
                &case.anchors,
                None,
                0.0,
                1.0,
                1.0,
                &Vec3::zeros(),
            );
            let dir: Vec<Vec3> = (0..n)
                .map(|i| {
                    let t = i as f64;
                    Vec3::new((1.3 * t).sin(), (0.7 * t).cos(), (2.1 * t + 0.4).sin())
                })
                .collect();
            // The pattern's rows are in colour order.
            let (mut dp, mut ap, mut av) = (
                vec![Vec3::zeros(); n],
                vec![Vec3::zeros(); n],
                vec![Vec3::zeros(); n],
            );
            solver.colouring.gather(&dir, &mut dp);
            // A as the solve multiplies by it: the triangles copied from the upper blocks.
            let gs = &mut solver.gauss_seidel;
            let (p, source) = (&solver.pattern, &solver.gather.source);
            gs.update(
                p,
                &solver.upper_values,
                source,
                &solver.colouring,
                &vec![false; n],
                false,
            );
            gs.times(&dp, &mut ap);
            solver.colouring.scatter(&ap, &mut av);
            let kv: Vec<Vec3> = (0..n).map(|i| av[i] - dir[i] * m.lumped_mass[i]).collect();
            let force_at = |step: f64| {
                let y: Vec<Vec3> = x.iter().zip(&dir).map(|(x, d)| x + d * step).collect();
                case.force(&y)
            };
            let eps = 1e-7;
            let (fp, fm) = (force_at(eps), force_at(-eps));
            let hv: Vec<Vec3> = (0..n).map(|i| -(fp[i] - fm[i]) / (2.0 * eps)).collect();
            if case.plates {
                // A plate couples its three hinges; the solver gives each hinge the plate's
                // row sum |M_ej| (Gershgorin), a per-hinge majorant of the plate's Hessian
                // that keeps the matrix's pattern and PSD: vᵀ K v ≥ vᵀ H v, not equality.
                let (vkv, vhv) = (crate::sparse::dot(&dir, &kv), crate::sparse::dot(&dir, &hv));
                assert!(
                    vkv >= vhv * (1.0 - 1e-6) && vhv > 0.0,
                    "{label}: vᵀKv = {vkv:.4e} below vᵀHv = {vhv:.4e}"
                );
            } else {
                let largest = kv.iter().map(|v| v.norm()).fold(0.0, f64::max);
                let worst = (0..n).map(|i| (kv[i] - hv[i]).norm()).fold(0.0, f64::max);
                assert!(
                    worst < 1e-5 * largest,
                    "{label}: K v is {worst:.3e} from −∂f/∂x v (|K v| up to {largest:.3e})"
                );
            }
            let f = force_at(0.0);
            let off = (0..n)
                .map(|i| (solver.rhs[i] - f[i]).norm())
                .fold(0.0, f64::max);
            let fmax = f.iter().map(|v| v.norm()).fold(0.0, f64::max);
            assert!(
                off < 1e-9 * fmax,
                "{label}: right side {off:.3e} from the force"
            );
        }
    }
}
