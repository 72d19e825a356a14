//! Quasi-Newton implicit integration for large steps (Liu, Bouaziz & Kavan 2017). Experimental:
//! see `docs/quasi-newton.md` for what it meets and where it fails. Each substep minimises the
//! incremental potential of the step `implicit` solves (Newmark γ = 1, β = ½: free fall and rest
//! are exact, and a preset means the same cloth),
//!
//!   G(x) = (2/h²) M (x − y) − f(x) + D v₁(x) = 0,   y = x₀ + h v₀ + ½ h² g,   v₁ = 2 (x − x₀)/h − v₀,
//!
//! f the elastic forces of every element (membrane, plates or hinges, springs, nonlinear curves),
//! D the dissipation frozen at the substep's start as `implicit` linearises it there (Rayleigh
//! β K_e(x₀), the air's drag). Frozen, every term is the gradient of a potential, so the merit
//! Φ(x) = (1/h²)|x − y|²_M + E(x) + Σ c (κa²/2h − r₀a), E with the folds' friction
//! (`elements::fold_friction`, sliders held where the substep began),
//! guards each step (Armijo backtracking, and a trust region of half an edge).
//!
//! Directions are L-BFGS's, with a constant initial Hessian factored once per step length
//! (faer's sparse Cholesky, AMD ordering, symbolic analysis kept):
//!
//!   H₀ = (2/h²) M + (1 + 2β/h) L,   L = Σ_t A (E_warp du duᵀ + E_weft dv dvᵀ + ½G (du duᵀ + dv dvᵀ))
//!                                       + Σ_hinges k ĝ ĝᵀ + Σ_springs k (e_a − e_b)(e_a − e_b)ᵀ,
//!
//! a scalar Laplacian of the yarns and of the bending at rest (ĝ the hinge's angle gradient along
//! the normal: Wardetzky et al. 2007's quadratic bending), the matrix of projective dynamics
//! (Bouaziz et al. 2014) and of Liu et al. 2013's fast mass-springs. L gives motion along the
//! normal the yarns' whole stiffness, which a flat cloth does not have, so every other iteration
//! splits the direction by each particle's normal n: the in-plane part through H₀, the part along
//! n through (2/h²) M + (1 + 2β/h)(L_bend + γ L_yarns), γ = `TRANSVERSE`. (The split alone
//! leaves the yarns' stiff modes unconverged wherever the cloth is curved, and a step left
//! unconverged there behaves like an explicit one: it went unstable; alternating is stable.)
//!
//! Contact is a constraint of the iteration, not a penalty (Baraff & Witkin 1998's filter, with
//! positions): after each update every particle whose path from x₀ ends within the gap of a
//! collider is put back onto the surface it met (`Collider::path_contact`: the face its path
//! entered, so a particle landing on a rim takes the top face; outside, the distance field's
//! normal, continuous for a convex shape). The next direction is filtered: a particle pressed
//! onto a surface (n·G > 0) keeps its normal coordinate; it sticks while the tangential force is
//! within Coulomb's cone, |G_t| ≤ μ n·G, and slides otherwise with μ n·G taken off its tangential
//! force. Held particles are Dirichlet rows of the factor (refactored when the held set changes),
//! contacts are released only at a substep's start, and a substep whose projected prediction is
//! worse than standing still starts from x₀. `finish_substep`'s continuous pass still catches
//! what a path crossed.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{factorize_symbolic_cholesky, LltRef, SymbolicCholesky};
use faer::sparse::{SparseColMat, Triplet};
use faer::{Conj, Mat, Par, Side};
use rayon::prelude::*;

use super::{Environment, Solver, StepStats};
use crate::contact::Contacts;
use crate::elements;
use crate::forces;
use crate::hinge;
use crate::model::ClothModel;
use crate::sparse::{Block, Lists, MIN_PAR_LEN};
use crate::state::ClothState;
use crate::Vec3;

/// Rows per fixed chunk of the merit's sums (deterministic at any thread count).
const CHUNK: usize = 1024;
/// Armijo's sufficient decrease, and the most halvings of a step.
const ARMIJO: f64 = 1e-4;
const HALVINGS: usize = 12;
/// Curvature pairs L-BFGS keeps.
const HISTORY: usize = 6;
/// How far past the gap a particle still counts as touching, m (parry measures in f32: 0.1 µm
/// at a metre).
const CONTACT_SLACK: f64 = 1e-5;
/// How many particles the held set may differ by from the factored one before H₀ is factored
/// again (at least; or n/400).
const REFACTOR_CHANGES: usize = 4;
/// The most an iteration moves a particle, in shortest edges.
const TRUST: f64 = 0.5;
/// The velocity's weight on the step's displacement: v₁ = κ (x₁ − x₀)/h − (κ − 1) v₀ (2:
/// Newmark, 1: backward Euler).
const KAPPA: f64 = 2.0;
/// The iteration stops once its update changes no particle's velocity by more than this, m/s,
/// and moves none by more than `newton_tolerance` of the shortest edge (the tighter of the two
/// only at steps over 20 s per metre of edge: 0.5 s at 2.5 cm). A tenth of
/// `references::AT_REST`: with an edge's fraction alone the catenary (20 segments, 4 × 20) still
/// moved at 1.6 cm/s after 500 frames and the held fold at 1.5 cm/s; at 1e-3 m/s the cantilever
/// did not settle (7 mm/s); at 1e-4 all three come to rest under 0.1 mm/s, and 1e-5 changes
/// nothing more (2026-12-24).
const VELOCITY_TOLERANCE: f64 = 1e-4;
/// The share of the yarns' stiffness that H₀ gives motion along the normal.
const TRANSVERSE: f64 = 1e-2;
/// No collider, in `contact_collider`.
const FREE: u32 = u32::MAX;

/// What the filter leaves a particle free to do in the next direction.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Hold {
    Free,
    /// Held along this normal (pressed onto a surface, sliding along it).
    Normal(Vec3),
    /// Held in all three (pinned, or stuck by friction).
    All,
}

impl Hold {
    #[inline]
    fn apply(&self, v: Vec3) -> Vec3 {
        match self {
            Hold::Free => v,
            Hold::Normal(n) => v - n * n.dot(&v),
            Hold::All => Vec3::zeros(),
        }
    }
}

/// The constant matrix H₀ (lower triangle) for one step length and held set, factored.
struct Factor {
    h: f64,
    held: Vec<bool>,
    matrix: SparseColMat<u32, f64>,
    /// L's value in each of `matrix`'s slots.
    base: Vec<f64>,
    symbolic: SymbolicCholesky<u32>,
    values: Vec<f64>,
    buffer: MemBuffer,
    rhs: Mat<f64>,
}

impl Factor {
    /// The pattern of L plus the diagonal, its symbolic analysis and scratch.
    fn new(model: &ClothModel, laplacian: &[(u32, u32, f64)], columns: usize) -> Self {
        let n = model.particle_count();
        let mut triplets: Vec<Triplet<u32, u32, f64>> =
            (0..n as u32).map(|i| Triplet::new(i, i, 0.0)).collect();
        triplets.extend(laplacian.iter().map(|&(r, c, w)| Triplet::new(r, c, w)));
        let matrix = SparseColMat::<u32, f64>::try_new_from_triplets(n, n, &triplets)
            .expect("the constant matrix's triplets lie inside it");
        let base = matrix.val().to_vec();
        let symbolic = factorize_symbolic_cholesky(
            matrix.symbolic(),
            Side::Lower,
            Default::default(),
            Default::default(),
        )
        .expect("symbolic Cholesky of the constant matrix");
        let req = symbolic
            .factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default())
            .or(symbolic.solve_in_place_scratch::<f64>(columns, Par::Seq));
        Factor {
            h: f64::NAN,
            held: vec![false; n],
            values: vec![0.0; symbolic.len_val()],
            buffer: MemBuffer::new(req),
            matrix,
            base,
            symbolic,
            rhs: Mat::zeros(n, columns),
        }
    }

    /// Numeric factorization of w M + s L with the `held` rows Dirichlet.
    fn refactor(&mut self, model: &ClothModel, w: f64, s: f64, held: &[bool]) {
        let n = model.particle_count();
        let (col_ptr, row_idx) = (
            self.matrix.col_ptr().to_vec(),
            self.matrix.row_idx().to_vec(),
        );
        let values = self.matrix.val_mut();
        for c in 0..n {
            for slot in col_ptr[c] as usize..col_ptr[c + 1] as usize {
                let r = row_idx[slot] as usize;
                let diagonal = r == c;
                values[slot] = if diagonal {
                    s * self.base[slot] + w * model.lumped_mass[c]
                } else if held[r] || held[c] {
                    0.0
                } else {
                    s * self.base[slot]
                };
            }
        }
        self.symbolic
            .factorize_numeric_llt::<f64>(
                &mut self.values,
                self.matrix.as_ref(),
                Side::Lower,
                LltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut self.buffer),
                Default::default(),
            )
            .expect("the constant matrix is positive definite (mass plus a Laplacian)");
        self.held.copy_from_slice(held);
    }

    /// Solves in place on `self.rhs`.
    fn solve(&mut self) {
        LltRef::new(&self.symbolic, &self.values).solve_in_place_with_conj(
            Conj::No,
            self.rhs.as_mut(),
            Par::Seq,
            MemStack::new(&mut self.buffer),
        );
    }
}

/// A dissipative term frozen at the substep's start: coefficient c, gradient direction g₀ and
/// rate r₀ = g₀·v₀ (force −c g₀ (g₀·v₁)).
#[derive(Clone, Copy, Debug)]
struct Frozen<const N: usize> {
    g: [Vec3; N],
    c: f64,
    r0: f64,
}

impl<const N: usize> Default for Frozen<N> {
    fn default() -> Self {
        Frozen {
            g: [Vec3::zeros(); N],
            c: 0.0,
            r0: 0.0,
        }
    }
}

/// Who adds to each particle's force: springs as `e << 1 | sign`, hinges as `h << 2 | k`,
/// membrane triangles as `t << 2 | k` (summed in this fixed order: deterministic at any thread
/// count).
struct Gather {
    springs: Lists<u32>,
    hinges: Lists<u32>,
    triangles: Lists<u32>,
}

pub struct QuasiNewton {
    max_iterations: usize,
    tolerance: f64,
    /// H₀ for in-plane motion (the whole L) and for motion along the normal (the bending and
    /// `TRANSVERSE` of the yarns).
    factor: Option<(Factor, Factor)>,
    /// Area-weighted unit normal per particle at the substep's start.
    normal: Vec<Vec3>,
    /// This substep falls back to the isotropic H₀ (a split step failed its line search).
    isotropic: bool,
    /// This iteration takes the isotropic H₀ (every other one does: see the module header).
    alternate: bool,
    /// Per fixed chunk of particles: the air's potential and the inertia (merit partial sums).
    partials: Vec<(f64, f64)>,
    /// Per collider: whether the cloth can reach it this evaluation.
    reach: Vec<bool>,
    gather: Gather,
    // Per-element scratch: forces, energies, and the terms frozen at the substep's start.
    spring_f: Vec<Vec3>,
    spring_energy: Vec<f64>,
    spring_damp: Vec<Block>,
    triangle_f: Vec<[Vec3; 3]>,
    triangle_energy: Vec<f64>,
    triangle_damp: Vec<[Frozen<3>; 3]>,
    plate_energy: Vec<f64>,
    hinge_grad: Vec<[Vec3; 4]>,
    angles: Vec<f64>,
    moments: Vec<(f64, f64)>,
    plate_laws: Vec<[[f64; 3]; 2]>,
    hinge_f: Vec<[Vec3; 4]>,
    hinge_energy: Vec<f64>,
    hinge_damp: Vec<Frozen<4>>,
    /// The folds' friction sliders at the substep's start (`ClothState::fold_anchors`).
    anchors: Vec<f64>,
    drag: forces::AirDrag,
    // Per-particle scratch.
    y: Vec<Vec3>,
    x: Vec<Vec3>,
    previous: Vec<Vec3>,
    velocity: Vec<Vec3>,
    force: Vec<Vec3>,
    /// G at the iterate, and G with friction taken off the sliding particles.
    raw_gradient: Vec<Vec3>,
    gradient: Vec<Vec3>,
    previous_gradient: Vec<Vec3>,
    /// The iterate before the line search's trial.
    base: Vec<Vec3>,
    direction: Vec<Vec3>,
    hold: Vec<Hold>,
    /// Pinned or held at the substep's first evaluation (the factor's Dirichlet rows).
    held: Vec<bool>,
    /// Numeric factorizations so far.
    factorizations: usize,
    contact_normal: Vec<Vec3>,
    contact_collider: Vec<u32>,
    /// L-BFGS history (s, y, 1/sᵀy), oldest first, in a ring.
    s_history: Vec<Vec<Vec3>>,
    y_history: Vec<Vec<Vec3>>,
    rho: Vec<f64>,
    alpha: Vec<f64>,
    stored: usize,
    next: usize,
    empty_contacts: Contacts,
}

impl QuasiNewton {
    pub fn new(model: &ClothModel, max_iterations: usize, tolerance: f64) -> Self {
        let n = model.particle_count();
        let springs = [model.stretch(), &model.bend_springs];
        let spring_count: usize = springs.iter().map(|s| s.len()).sum();
        let pairs: Vec<[u32; 2]> = springs
            .iter()
            .flat_map(|s| s.a.iter().zip(&s.b).map(|(&a, &b)| [a, b]))
            .collect();
        let gather = Gather {
            springs: Lists::build(
                n,
                pairs.iter().enumerate().flat_map(|(e, p)| {
                    [
                        (p[0] as usize, (e as u32) << 1),
                        (p[1] as usize, (e as u32) << 1 | 1),
                    ]
                }),
            ),
            hinges: Lists::build(
                n,
                model.hinges.v.iter().enumerate().flat_map(|(h, v)| {
                    (0..4).map(move |k| (v[k] as usize, (h as u32) << 2 | k as u32))
                }),
            ),
            triangles: Lists::build(
                n,
                model.membrane.v.iter().enumerate().flat_map(|(t, v)| {
                    (0..3).map(move |k| (v[k] as usize, (t as u32) << 2 | k as u32))
                }),
            ),
        };
        let zeros = || vec![Vec3::zeros(); n];
        let hinge_count = model.hinges.v.len();
        QuasiNewton {
            max_iterations: max_iterations.max(1),
            tolerance,
            factor: None,
            normal: vec![Vec3::y(); n],
            isotropic: false,
            alternate: false,
            partials: vec![(0.0, 0.0); n.div_ceil(CHUNK)],
            reach: Vec::new(),
            gather,
            spring_f: vec![Vec3::zeros(); spring_count],
            spring_energy: vec![0.0; spring_count],
            spring_damp: vec![Block::zeros(); spring_count],
            triangle_f: vec![[Vec3::zeros(); 3]; model.membrane.len()],
            triangle_energy: vec![0.0; model.membrane.len()],
            triangle_damp: vec![[Frozen::default(); 3]; model.membrane.len()],
            plate_energy: vec![0.0; model.hinges.plates.as_ref().map_or(0, |p| p.area.len())],
            hinge_grad: vec![[Vec3::zeros(); 4]; hinge_count],
            angles: vec![0.0; hinge_count],
            moments: Vec::with_capacity(hinge_count),
            plate_laws: Vec::new(),
            hinge_f: vec![[Vec3::zeros(); 4]; hinge_count],
            hinge_energy: vec![0.0; hinge_count],
            hinge_damp: vec![Frozen::default(); hinge_count],
            anchors: vec![0.0; hinge_count],
            drag: forces::AirDrag::new(n),
            y: zeros(),
            x: zeros(),
            previous: zeros(),
            velocity: zeros(),
            force: zeros(),
            raw_gradient: zeros(),
            gradient: zeros(),
            previous_gradient: zeros(),
            base: zeros(),
            direction: zeros(),
            hold: vec![Hold::Free; n],
            held: model.pinned.clone(),
            factorizations: 0,
            contact_normal: zeros(),
            contact_collider: vec![FREE; n],
            s_history: (0..HISTORY).map(|_| zeros()).collect(),
            y_history: (0..HISTORY).map(|_| zeros()).collect(),
            rho: vec![0.0; HISTORY],
            alpha: vec![0.0; HISTORY],
            stored: 0,
            next: 0,
            empty_contacts: Contacts::default(),
        }
    }

    /// Factors H₀ for step `h` with the particles in `held` (pins, contacts) as Dirichlet rows:
    /// their couplings dropped and their diagonal kept, so the direction for the others is the
    /// constrained one and a held particle's own is a Jacobi step along the surface. Refactored
    /// (numerically: the symbolic analysis is kept) when the step length changes or the held set
    /// moves by more than `REFACTOR_CHANGES` particles.
    fn factor(&mut self, model: &ClothModel, h: f64) {
        let n = model.particle_count();
        if let Some((f, _)) = &self.factor {
            if f.h == h {
                let changed = f
                    .held
                    .iter()
                    .zip(&self.held)
                    .filter(|(a, b)| a != b)
                    .count();
                if changed <= REFACTOR_CHANGES.max(n / 400) {
                    return;
                }
            }
        }
        let s = 1.0 + KAPPA * model.material.damping / h;
        let w = KAPPA / (h * h);
        let (tangent, normal) = self.factor.get_or_insert_with(|| {
            (
                Factor::new(model, &laplacian(model, true), 3),
                Factor::new(model, &normal_laplacian(model), 1),
            )
        });
        tangent.refactor(model, w, s, &self.held);
        normal.refactor(model, w, s, &self.held);
        tangent.h = h;
        self.factorizations += 1;
    }

    /// Freezes the dissipative terms at the substep's start (x₀, v₀), as `implicit` linearises
    /// them there: each element's Rayleigh damping β K_e(x₀), with its gradient directions and
    /// rates r₀ = g₀·v₀. Frozen,
    /// each is the gradient of a quadratic in x, so the whole step is a minimisation with a merit
    /// function for the line search.
    fn freeze(&mut self, model: &ClothModel, x0: &[Vec3], v0: &[Vec3]) {
        let beta = model.material.damping;
        self.spring_damp
            .par_iter_mut()
            .enumerate()
            .with_min_len(MIN_PAR_LEN)
            .for_each(|(e, k)| {
                let (springs, i) = model.solver_spring(e);
                *k = elements::spring(springs, i, x0).1 * beta;
            });
        let hs = &model.hinges;
        let mut angles = std::mem::take(&mut self.angles);
        elements::hinge_geometry(hs, x0, &mut self.hinge_grad, &mut angles);
        elements::plate_moments(hs, &angles, &mut self.plate_laws, &mut self.moments);
        let (moments, grads) = (&self.moments, &self.hinge_grad);
        let ang = &angles;
        self.hinge_damp
            .par_iter_mut()
            .enumerate()
            .with_min_len(MIN_PAR_LEN)
            .for_each(|(i, d)| {
                let k = match moments.get(i) {
                    Some(&m) => m.1,
                    None => elements::hinge_law(hs, i, ang[i], ang).1,
                };
                let g = grads[i];
                let r0: f64 = (0..4).map(|a| g[a].dot(&v0[hs.v[i][a] as usize])).sum();
                *d = Frozen { g, c: beta * k, r0 };
            });
        self.angles = angles;
        let te = &model.membrane;
        self.triangle_damp
            .par_iter_mut()
            .enumerate()
            .with_min_len(MIN_PAR_LEN)
            .for_each(|(t, out)| {
                let vs = te.v[t].map(|j| j as usize);
                for (slot, &c) in out.iter_mut().zip(&te.conditions) {
                    let (value, g) = elements::condition(te, t, c, x0);
                    let k = elements::membrane_law(te, t, c, value).1;
                    let r0: f64 = (0..3).map(|a| g[a].dot(&v0[vs[a]])).sum();
                    *slot = Frozen { g, c: beta * k, r0 };
                }
            });
    }

    /// Every particle's force at `x` (elastic, and the frozen damping and hysteresis at
    /// v₁ = 2 (x − x₀)/h − v₀) into `self.force`; returns the elastic energy plus the frozen
    /// terms' potential, J. Elements run in parallel into their own slots, then each particle
    /// sums its elements in a fixed order (the same bits at any thread count).
    fn forces(&mut self, model: &ClothModel, x: &[Vec3], x0: &[Vec3], v0: &[Vec3], h: f64) -> f64 {
        let damp = &self.spring_damp;
        // A frozen term c g₀ (g₀·v₁) with a = g₀·(x − x₀): force −c g₀ (2a/h − r₀), potential
        // c (a²/h − r₀ a).
        self.spring_f
            .par_iter_mut()
            .zip(self.spring_energy.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_PAR_LEN)
            .for_each(|(e, (f, energy))| {
                let (springs, i) = model.solver_spring(e);
                let (a, b) = (springs.a[i] as usize, springs.b[i] as usize);
                let l = (x[b] - x[a]).norm();
                let (fa, _) = elements::spring(springs, i, x);
                let d = (x[b] - x0[b]) - (x[a] - x0[a]);
                let (kd, k0) = (damp[e] * d, damp[e] * (v0[b] - v0[a]));
                *f = fa + kd * (KAPPA / h) - k0 * (KAPPA - 1.0);
                *energy = elements::spring_energy(springs, i, l) + 0.5 * KAPPA * d.dot(&kd) / h
                    - (KAPPA - 1.0) * k0.dot(&d);
            });
        let hs = &model.hinges;
        elements::hinge_geometry(hs, x, &mut self.hinge_grad, &mut self.angles);
        elements::plate_moments(hs, &self.angles, &mut self.plate_laws, &mut self.moments);
        let (angles, moments, grads) = (&self.angles, &self.moments, &self.hinge_grad);
        let (hinge_damp, anchors) = (&self.hinge_damp, &self.anchors);
        let plates = hs.plates.is_some();
        self.hinge_f
            .par_iter_mut()
            .zip(self.hinge_energy.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_PAR_LEN)
            .for_each(|(i, (f, energy))| {
                let tau = match moments.get(i) {
                    Some(&m) => m.0,
                    None => elements::hinge_law(hs, i, angles[i], angles).0,
                } + elements::fold_friction(hs, i, angles[i], anchors[i]).0;
                let d = &hinge_damp[i];
                let v = hs.v[i].map(|j| j as usize);
                let a: f64 = (0..4).map(|k| d.g[k].dot(&(x[v[k]] - x0[v[k]]))).sum();
                let rate = KAPPA * a / h - (KAPPA - 1.0) * d.r0;
                let g = &grads[i];
                *f = [0, 1, 2, 3].map(|k| -(g[k] * tau) - d.g[k] * (d.c * rate));
                let elastic = if plates {
                    0.0
                } else {
                    elements::hinge_energy(hs, i, angles[i])
                } + elements::fold_friction_energy(hs, i, angles[i], anchors[i]);
                *energy = elastic + d.c * (0.5 * KAPPA * a * a / h - (KAPPA - 1.0) * d.r0 * a);
            });
        let te = &model.membrane;
        let triangle_damp = &self.triangle_damp;
        self.triangle_f
            .par_iter_mut()
            .zip(self.triangle_energy.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_PAR_LEN)
            .for_each(|(t, (f, energy))| {
                let vs = te.v[t].map(|j| j as usize);
                *f = [Vec3::zeros(); 3];
                let mut e = 0.0;
                for (d, &c) in triangle_damp[t].iter().zip(&te.conditions) {
                    let (value, g) = elements::condition(te, t, c, x);
                    let (force, _) = elements::membrane_law(te, t, c, value);
                    let a: f64 = (0..3).map(|k| d.g[k].dot(&(x[vs[k]] - x0[vs[k]]))).sum();
                    let rate = KAPPA * a / h - (KAPPA - 1.0) * d.r0;
                    for k in 0..3 {
                        f[k] -= g[k] * force + d.g[k] * (d.c * rate);
                    }
                    e += elements::membrane_energy(te, t, c, value)
                        + d.c * (0.5 * KAPPA * a * a / h - (KAPPA - 1.0) * d.r0 * a);
                }
                *energy = e;
            });
        if let Some(p) = &hs.plates {
            let angles = &self.angles;
            self.plate_energy
                .par_iter_mut()
                .enumerate()
                .with_min_len(MIN_PAR_LEN)
                .for_each(|(t, e)| *e = elements::plate_energy_of(p, t, angles));
        }
        let gather = &self.gather;
        let (spring_f, hinge_f, triangle_f) = (&self.spring_f, &self.hinge_f, &self.triangle_f);
        self.force
            .par_iter_mut()
            .enumerate()
            .with_min_len(MIN_PAR_LEN)
            .for_each(|(i, out)| {
                let mut acc = Vec3::zeros();
                for &item in gather.springs.of(i) {
                    let f = spring_f[(item >> 1) as usize];
                    acc += if item & 1 == 0 { f } else { -f };
                }
                for &item in gather.hinges.of(i) {
                    acc += hinge_f[(item >> 2) as usize][(item & 3) as usize];
                }
                for &item in gather.triangles.of(i) {
                    acc += triangle_f[(item >> 2) as usize][(item & 3) as usize];
                }
                *out = acc;
            });
        self.spring_energy.iter().sum::<f64>()
            + self.hinge_energy.iter().sum::<f64>()
            + self.triangle_energy.iter().sum::<f64>()
            + self.plate_energy.iter().sum::<f64>()
    }

    /// G(x) at the iterate `self.x` into `self.raw_gradient` and `self.gradient`; returns the
    /// merit Φ(x) = (1/h²)(x − y)ᵀM(x − y) + E(x) + the frozen terms' potential, J.
    fn gradient(&mut self, model: &ClothModel, x0: &[Vec3], v0: &[Vec3], h: f64, air: bool) -> f64 {
        let x = std::mem::take(&mut self.x);
        let mut merit = self.forces(model, &x, x0, v0, h);
        let w = KAPPA / (h * h);
        let (y, force, drag) = (&self.y, &self.force, &self.drag.particles);
        // Air, frozen at the start (f = b − D v₁): gradient D v₁ − b, potential
        // (1/h) ΔxᵀDΔx − (D v₀ + b)·Δx.
        self.raw_gradient
            .par_chunks_mut(CHUNK)
            .zip(self.partials.par_iter_mut())
            .enumerate()
            .for_each(|(chunk, (gs, partial))| {
                let (mut e, mut p) = (0.0, 0.0);
                for (k, g) in gs.iter_mut().enumerate() {
                    let i = chunk * CHUNK + k;
                    let m = model.lumped_mass[i];
                    let r = x[i] - y[i];
                    let mut out = r * (w * m) - force[i];
                    p += 0.5 * w * m * r.norm_squared();
                    if air {
                        let dx = x[i] - x0[i];
                        let (d, b) = (&drag[i].d, &drag[i].b);
                        let ddx = d * dx;
                        let dv0 = d * v0[i] * (KAPPA - 1.0);
                        out += ddx * (KAPPA / h) - dv0 - b;
                        e += 0.5 * KAPPA * dx.dot(&ddx) / h - (dv0 + b).dot(&dx);
                    }
                    *g = out;
                }
                *partial = (e, p);
            });
        merit += self.partials.iter().map(|p| p.0).sum::<f64>()
            + self.partials.iter().map(|p| p.1).sum::<f64>();
        self.gradient.copy_from_slice(&self.raw_gradient);
        self.x = x;
        merit
    }

    /// Puts every free particle whose path from `x0` ends within a collider's gap back onto the
    /// surface it met; records the normal and collider. Returns how many.
    fn project_contacts(&mut self, model: &ClothModel, env: &Environment, x0: &[Vec3]) -> usize {
        let colliders = env.colliders;
        if colliders.is_empty() {
            return 0;
        }
        let thickness = model.material.thickness;
        let (lo, hi) = crate::collider::bounds(x0.iter().chain(self.x.iter()));
        let mut reach = std::mem::take(&mut self.reach);
        reach.clear();
        reach.extend(
            colliders
                .iter()
                .map(|c| c.may_reach(&lo, &hi, thickness + c.thickness)),
        );
        if !reach.iter().any(|&r| r) {
            self.reach = reach;
            self.contact_collider.iter_mut().for_each(|c| *c = FREE);
            return 0;
        }
        self.x
            .par_iter_mut()
            .zip(self.contact_normal.par_iter_mut())
            .zip(self.contact_collider.par_iter_mut())
            .enumerate()
            .with_min_len(256)
            .for_each(|(i, ((x, normal), which))| {
                *which = FREE;
                if model.pinned[i] {
                    return;
                }
                for (ci, c) in colliders.iter().enumerate() {
                    if !reach[ci] {
                        continue;
                    }
                    let gap = thickness + c.thickness;
                    // A particle put onto the surface by the last projection stays in contact
                    // (rounding must not release it).
                    if let Some((d, n)) = c.path_contact(&x0[i], x, gap + CONTACT_SLACK) {
                        *x += n * (gap - d).max(0.0);
                        *normal = n;
                        *which = ci as u32;
                    }
                }
            });
        self.reach = reach;
        self.contact_collider.iter().filter(|&&c| c != FREE).count()
    }

    /// The filter for the next direction from the gradient at the iterate, and friction taken off
    /// the gradient of the particles that slide.
    /// Returns whether any particle's kind of hold changed (the history then no longer
    /// describes the constrained problem).
    /// Contacts are released only where `may_release` (the substep's first evaluation: within a
    /// substep a contact, once made, holds, which keeps the active set from chattering).
    fn hold_and_friction(
        &mut self,
        model: &ClothModel,
        env: &Environment,
        may_release: bool,
    ) -> bool {
        let colliders = env.colliders;
        let friction = model.material.friction;
        let (which, normals) = (&self.contact_collider, &self.contact_normal);
        self.hold
            .par_iter_mut()
            .zip(self.gradient.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_PAR_LEN)
            .map(|(i, (hold, g))| {
                let before = *hold == Hold::Free;
                Self::hold_one(
                    i,
                    hold,
                    g,
                    model,
                    colliders,
                    friction,
                    which,
                    normals,
                    may_release,
                );
                before != (*hold == Hold::Free)
            })
            .reduce(|| false, |a, b| a || b)
    }

    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn hold_one(
        i: usize,
        hold: &mut Hold,
        g: &mut Vec3,
        model: &ClothModel,
        colliders: &[crate::collider::Collider],
        friction: f64,
        which: &[u32],
        normals: &[Vec3],
        may_release: bool,
    ) {
        if model.pinned[i] {
            *hold = Hold::All;
            return;
        }
        let ci = which[i];
        if ci == FREE {
            *hold = Hold::Free;
            return;
        }
        let n = normals[i];
        let pressed = n.dot(g);
        if pressed <= 0.0 {
            // Pulled off the surface: free to leave (at the substep's start), or held
            // without friction.
            *hold = if may_release {
                Hold::Free
            } else {
                Hold::Normal(n)
            };
            return;
        }
        let mu = colliders[ci as usize].friction.unwrap_or(friction);
        let gt = *g - n * pressed;
        let st = gt.norm();
        if st <= mu * pressed {
            *hold = Hold::All;
        } else {
            *hold = Hold::Normal(n);
            *g -= gt * (mu * pressed / st);
        }
    }

    /// The L-BFGS direction −H⁻¹ S G, filtered, into `self.direction`.
    fn direction(&mut self) {
        let (hold, g) = (&self.hold, &self.gradient);
        let q = &mut self.direction;
        q.par_iter_mut()
            .zip(g)
            .zip(hold)
            .with_min_len(MIN_PAR_LEN)
            .for_each(|((q, g), hold)| *q = hold.apply(*g));
        // The stored pairs, newest first.
        let (stored, next) = (self.stored, self.next);
        let order = move |k: usize| (next + HISTORY - 1 - k) % HISTORY;
        for j in (0..stored).map(order) {
            let a = self.rho[j] * dot(&self.s_history[j], q);
            self.alpha[j] = a;
            axpy(q, -a, &self.y_history[j]);
        }
        // H₀⁻¹ split by each particle's normal: the in-plane part through the whole L, the
        // normal part through the bending alone (the yarns do not resist it at rest).
        let (tangent, normal) = self
            .factor
            .as_mut()
            .expect("factored before the first direction");
        let nrm = &self.normal;
        let isotropic = self.isotropic || self.alternate;
        for (i, v) in q.iter().enumerate() {
            let along = if isotropic { 0.0 } else { nrm[i].dot(v) };
            let t = v - nrm[i] * along;
            for k in 0..3 {
                tangent.rhs[(i, k)] = t[k];
            }
            normal.rhs[(i, 0)] = along;
        }
        tangent.solve();
        normal.solve();
        for (i, v) in q.iter_mut().enumerate() {
            let t = Vec3::new(
                tangent.rhs[(i, 0)],
                tangent.rhs[(i, 1)],
                tangent.rhs[(i, 2)],
            );
            *v = if isotropic {
                t
            } else {
                t - nrm[i] * nrm[i].dot(&t) + nrm[i] * normal.rhs[(i, 0)]
            };
        }
        for j in (0..stored).rev().map(order) {
            let b = self.rho[j] * dot(&self.y_history[j], q);
            axpy(q, self.alpha[j] - b, &self.s_history[j]);
        }
        q.par_iter_mut()
            .zip(hold)
            .with_min_len(MIN_PAR_LEN)
            .for_each(|(q, hold)| *q = -hold.apply(*q));
    }
}

#[inline]
fn dot(a: &[Vec3], b: &[Vec3]) -> f64 {
    a.iter().zip(b).map(|(a, b)| a.dot(b)).sum()
}

#[inline]
fn axpy(y: &mut [Vec3], a: f64, x: &[Vec3]) {
    y.iter_mut().zip(x).for_each(|(y, x)| *y += x * a);
}

/// The Laplacian for motion along the normal: the bending, and the yarns at `TRANSVERSE` of
/// their stiffness (a flat cloth's yarns resist it only through their tension).
fn normal_laplacian(model: &ClothModel) -> Vec<(u32, u32, f64)> {
    let bending = laplacian(model, false);
    let whole = laplacian(model, true);
    let mut out = whole;
    let mut b = bending.iter().peekable();
    for e in &mut out {
        let mut add = 0.0;
        while let Some(&&(r, c, w)) = b.peek() {
            if (c, r) < (e.1, e.0) {
                b.next();
            } else {
                if (r, c) == (e.0, e.1) {
                    add = w;
                    b.next();
                }
                break;
            }
        }
        e.2 = add + TRANSVERSE * (e.2 - add);
    }
    out
}

/// The scalar Laplacian L of the module header (`in_plane`), or its bending part alone, lower
/// triangle, column-major order.
fn laplacian(model: &ClothModel, in_plane: bool) -> Vec<(u32, u32, f64)> {
    let mut entries: std::collections::BTreeMap<(u32, u32), f64> = Default::default();
    let mut add = |a: u32, b: u32, w: f64| {
        let (r, c) = (a.max(b), a.min(b));
        *entries.entry((c, r)).or_insert(0.0) += w;
    };
    for i in 0..model.particle_count() as u32 {
        add(i, i, 0.0);
    }
    let te = &model.membrane;
    for t in (0..te.len()).filter(|_| in_plane) {
        let v = te.v[t];
        let (du, dv) = (te.du[t], te.dv[t]);
        let shear = 0.5 * te.shear[t];
        for a in 0..3 {
            for b in 0..=a {
                let w = (te.warp[t] + shear) * du[a] * du[b] + (te.weft[t] + shear) * dv[a] * dv[b];
                add(v[a], v[b], w);
            }
        }
    }
    let hs = &model.hinges;
    for (i, v) in hs.v.iter().enumerate() {
        let p = v.map(|j| model.rest_positions[j as usize]);
        let (_, g) = hinge::angle_and_gradient(&p);
        let n = g[2].try_normalize(1e-12).unwrap_or(Vec3::y());
        let s = g.map(|gi| gi.dot(&n));
        // With the fold friction's spring, stiff while the fold sticks (as it mostly does).
        let k = hs.stiffness[i] + elements::fold_friction(hs, i, 0.0, 0.0).1;
        for a in 0..4 {
            for b in 0..=a {
                add(v[a], v[b], k * s[a] * s[b]);
            }
        }
    }
    let springs = if in_plane {
        vec![model.stretch(), &model.bend_springs]
    } else {
        vec![&model.bend_springs]
    };
    for springs in springs {
        for e in 0..springs.len() {
            let (a, b, k) = (springs.a[e], springs.b[e], springs.stiffness[e]);
            add(a, a, k);
            add(b, b, k);
            add(a, b, -k);
        }
    }
    // Column-major lower triangle: key (col, row) with row ≥ col.
    entries.into_iter().map(|((c, r), w)| (r, c, w)).collect()
}

impl Solver for QuasiNewton {
    fn name(&self) -> &'static str {
        "quasi-newton"
    }

    /// Not restorable: which particles the factor holds depends on every substep before.
    fn carried(&self) -> Option<super::Carried> {
        None
    }

    fn step(
        &mut self,
        model: &ClothModel,
        state: &mut ClothState,
        env: &Environment,
        h: f64,
    ) -> StepStats {
        let g = env.gravity;
        let (x0, v0) = (&state.positions, &state.velocities);
        let air = env.air.acts();
        if air {
            self.drag.update(&env.air, model, x0, v0);
        }
        self.freeze(model, x0, v0);
        self.anchors.copy_from_slice(&state.fold_anchors);
        self.normal.iter_mut().for_each(|n| *n = Vec3::zeros());
        for t in &model.triangles {
            let [a, b, c] = t.map(|i| i as usize);
            let an = (x0[b] - x0[a]).cross(&(x0[c] - x0[a]));
            for i in [a, b, c] {
                self.normal[i] += an;
            }
        }
        for n in &mut self.normal {
            *n = n.try_normalize(1e-20).unwrap_or(Vec3::y());
        }
        // The inertial prediction, and the first iterate: y itself (pins move as driven).
        self.y
            .par_iter_mut()
            .zip(self.x.par_iter_mut())
            .zip(x0.par_iter().zip(v0))
            .zip(&model.pinned)
            .with_min_len(MIN_PAR_LEN)
            .for_each(|(((y, x), (x0, v0)), &pinned)| {
                *y = if pinned {
                    x0 + v0 * h
                } else {
                    x0 + v0 * h + g * (h * h / KAPPA)
                };
                *x = *y;
            });
        self.stored = 0;
        self.next = 0;
        self.isotropic = false;
        let mut contacts = self.project_contacts(model, env, x0);
        let mut merit = self.gradient(model, x0, v0, h, air);
        // Where the prediction lands a cloth on a surface, the projected prediction can be far
        // worse than standing still (the rim stretched by the whole step): start from x₀ then
        // (pins at y: they move as driven).
        if contacts > 0 {
            self.base.copy_from_slice(&self.x);
            // Standing still, except for the pins, which move as driven.
            for (i, x) in self.x.iter_mut().enumerate() {
                if !model.pinned[i] {
                    *x = x0[i];
                }
            }
            let still_contacts = self.project_contacts(model, env, x0);
            let still = self.gradient(model, x0, v0, h, air);
            if still < merit {
                (merit, contacts) = (still, still_contacts);
            } else {
                self.x.copy_from_slice(&self.base);
                contacts = self.project_contacts(model, env, x0);
                merit = self.gradient(model, x0, v0, h, air);
            }
        }
        self.hold_and_friction(model, env, true);
        for (held, hold) in self.held.iter_mut().zip(&self.hold) {
            *held = *hold != Hold::Free;
        }
        self.factor(model, h);
        // An update d changes the velocity by κ d / h: a fraction of an edge alone leaves
        // centimetres a second at 4 substeps, and the catenary never came to rest.
        let limit = (self.tolerance * model.shortest_edge).min(VELOCITY_TOLERANCE * h / KAPPA);
        let mut iterations = 0;
        while iterations < self.max_iterations {
            self.alternate = iterations % 2 == 0;
            self.direction();
            let slope = dot(&self.gradient, &self.direction);
            let largest = self
                .direction
                .iter()
                .map(|d| d.norm_squared())
                .fold(0.0, f64::max)
                .sqrt();
            // The first iteration is always taken: at short steps H₀ ≈ (2/h²) M and the first
            // direction, ≈ ½h² M⁻¹ f, is the whole effect of the forces on the substep, far under
            // any fraction of an edge (0.5 µm at 0.3 ms); stopping before it drops the elastic
            // forces, and the sheet fell freely until it tore (the stability map, 2026-12-24).
            if (iterations > 0 && largest <= limit) || slope >= 0.0 {
                break;
            }
            iterations += 1;
            // Backtracking (Armijo) on the merit, each trial projected onto the surfaces.
            self.base.copy_from_slice(&self.x);
            self.previous_gradient.copy_from_slice(&self.raw_gradient);
            // A trust region: no particle moves more than `TRUST` edges in one iteration.
            let mut alpha = (TRUST * model.shortest_edge / largest).min(1.0);
            let mut halvings = 0;
            let trial = loop {
                for ((x, b), d) in self.x.iter_mut().zip(&self.base).zip(&self.direction) {
                    *x = b + d * alpha;
                }
                contacts = self.project_contacts(model, env, x0);
                let trial = self.gradient(model, x0, v0, h, air);
                if trial <= merit + ARMIJO * alpha * slope {
                    break Some(trial);
                }
                if halvings == HALVINGS {
                    break None;
                }
                alpha *= 0.5;
                halvings += 1;
            };
            let Some(trial) = trial else {
                // No decrease along this direction: back to the last iterate, and the rest of the
                // substep with the isotropic H₀ and no history (projective dynamics' step, which
                // descends for the yarns); if that fails too, the substep ends here.
                self.x.copy_from_slice(&self.base);
                contacts = self.project_contacts(model, env, x0);
                merit = self.gradient(model, x0, v0, h, air);
                self.hold_and_friction(model, env, false);
                self.stored = 0;
                self.next = 0;
                if self.isotropic {
                    break;
                }
                self.isotropic = true;
                continue;
            };
            merit = trial;
            // s = x₊ − x (after projection), y = S (G₊ − G).
            let slot = self.next;
            let (s, yk) = (&mut self.s_history[slot], &mut self.y_history[slot]);
            for i in 0..s.len() {
                let hold = self.hold[i];
                s[i] = hold.apply(self.x[i] - self.base[i]);
                yk[i] = hold.apply(self.raw_gradient[i] - self.previous_gradient[i]);
            }
            let sy = dot(s, yk);
            let accept = sy > 1e-14 * dot(s, s).sqrt() * dot(yk, yk).sqrt() && sy > 0.0;
            if self.hold_and_friction(model, env, false) {
                self.stored = 0;
                self.next = 0;
            } else if accept {
                self.rho[slot] = 1.0 / sy;
                self.next = (slot + 1) % HISTORY;
                self.stored = (self.stored + 1).min(HISTORY);
            }
        }
        // Velocities: Newmark's v₁ = 2 (x₁ − x₀)/h − v₀ in free flight; a particle on a surface
        // takes its mean velocity over the step (x₁ − x₀)/h relative to the surface, with no
        // approach left (no bounce, no reversal by the constraint).
        let colliders = env.colliders;
        for i in 0..model.particle_count() {
            if model.pinned[i] {
                continue;
            }
            let ci = self.contact_collider[i];
            self.velocity[i] = if ci == FREE {
                (self.x[i] - x0[i]) * (KAPPA / h) - v0[i] * (KAPPA - 1.0)
            } else {
                let c = &colliders[ci as usize];
                let n = self.contact_normal[i];
                let vs = c.velocity_at(&self.x[i]);
                let u = (self.x[i] - x0[i]) / h - vs;
                let un = u.dot(&n);
                vs + if un < 0.0 { u - n * un } else { u }
            };
        }
        self.previous.copy_from_slice(&state.positions);
        state.positions.copy_from_slice(&self.x);
        for (i, v) in state.velocities.iter_mut().enumerate() {
            if !model.pinned[i] {
                *v = self.velocity[i];
            }
        }
        let mut stats = super::finish_substep(
            model,
            env,
            &self.previous,
            state,
            &self.empty_contacts,
            0.0,
            iterations,
            iterations,
        );
        stats.contacts += contacts;
        stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::Material;
    use crate::mesh::grid;
    use crate::model::BendingModel;

    /// The merit's gradient is G (finite differences), so the line search and L-BFGS see one
    /// function.
    #[test]
    fn merit_gradient_is_g() {
        let mesh = grid(1.0, 6, 0.0);
        let mut material = Material::cotton();
        material.damping = 0.01;
        let model =
            ClothModel::new(&mesh, &material, &[0, 6], BendingModel::ShapeOperator).unwrap();
        let n = model.particle_count();
        let mut qn = QuasiNewton::new(&model, 10, 1e-3);
        let h = 0.02;
        // A bent, stretched, moving state.
        let x0: Vec<Vec3> = model
            .rest_positions
            .iter()
            .map(|p| Vec3::new(p.x * 1.01, 0.1 * (3.0 * p.x).sin() * p.z, p.z))
            .collect();
        let v0: Vec<Vec3> = (0..n)
            .map(|i| Vec3::new(0.01 * (i as f64).sin(), 0.02, 0.0))
            .collect();
        qn.freeze(&model, &x0, &v0);
        for i in 0..n {
            qn.y[i] = x0[i] + v0[i] * h;
            qn.x[i] = x0[i]
                + Vec3::new(
                    0.001 * (i as f64 * 0.7).cos(),
                    0.002 * (i as f64).sin(),
                    0.0005,
                );
        }
        let base = qn.x.clone();
        let merit = qn.gradient(&model, &x0, &v0, h, false);
        let g = qn.raw_gradient.clone();
        let eps = 1e-7;
        for i in [1usize, 8, 20, 30] {
            for k in 0..3 {
                qn.x = base.clone();
                qn.x[i][k] += eps;
                let plus = qn.gradient(&model, &x0, &v0, h, false);
                qn.x = base.clone();
                qn.x[i][k] -= eps;
                let minus = qn.gradient(&model, &x0, &v0, h, false);
                let fd = (plus - minus) / (2.0 * eps);
                assert!(
                    (fd - g[i][k]).abs() < 1e-4 * g[i][k].abs().max(1e-2),
                    "particle {i} axis {k}: finite difference {fd} against G {} (merit {merit})",
                    g[i][k]
                );
            }
        }
    }
}
