//! Vertex Block Descent (Chen, Macklin et al. 2024): backward Euler as the minimisation of the
//! incremental potential G(x) = Σ m/(2h²) |x − y|² + E(x), y = x₀ + h v₀ + h² g, by block
//! coordinate descent: each vertex in turn takes one 3×3 Newton step on G with the others held,
//!
//!   Δxᵢ = Hᵢ⁻¹ fᵢ,   fᵢ = −(mᵢ/h²)(xᵢ − yᵢ) − ∂E/∂xᵢ,   Hᵢ = mᵢ/h² I + ∂²E/∂xᵢ²,
//!
//! over the elements around the vertex (springs, hinges, shear, contact). Vertices are coloured
//! so that no two of one colour share an element; a colour is updated in parallel; sweeps are
//! accelerated by Chebyshev's semi-iterative method (Wang 2015), as in the paper. Damping is
//! Rayleigh (f = −(β/h) Hₑ (x − x₀)), friction the lagged IPC form (bounded by the normal force at
//! the start of the substep), both the same physics as the other solvers.

use rayon::prelude::*;

use super::{Environment, Solver, StepStats};
use crate::contact::{self, Contacts, STICK_SPEED};
use crate::elements;
use crate::forces;
use crate::model::ClothModel;
use crate::sparse::{Block, Lists, MIN_PAR_LEN};
use crate::state::ClothState;
use crate::Vec3;

/// Spectral-radius estimate of the Chebyshev acceleration. Measured on a hanging strip (64
/// substeps × 50 sweeps): 0.9 settles it in 43 frames instead of 168, to the same elongation.
const CHEBYSHEV_RHO: f64 = 0.9;

/// The elements around one vertex, as (element, the vertex's place in it).
type Around = Lists<(u32, u8)>;

fn around(n: usize, elements: impl Iterator<Item = Vec<u32>>) -> Around {
    let entries: Vec<(usize, (u32, u8))> = elements
        .enumerate()
        .flat_map(|(e, vs)| {
            vs.into_iter()
                .enumerate()
                .map(move |(k, v)| (v as usize, (e as u32, k as u8)))
        })
        .collect();
    Lists::build(n, entries.into_iter())
}

/// Greedy colouring: vertices that share an element get different colours.
pub fn colour_vertices(model: &ClothModel) -> Vec<Vec<u32>> {
    let n = model.particle_count();
    let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); n];
    let mut link = |vs: &[u32]| {
        for &a in vs {
            for &b in vs {
                if a != b {
                    neighbours[a as usize].push(b);
                }
            }
        }
    };
    for s in [model.stretch(), &model.bend_springs] {
        for i in 0..s.len() {
            link(&[s.a[i], s.b[i]]);
        }
    }
    model.hinges.v.iter().for_each(|v| link(v));
    model.membrane.v.iter().for_each(|v| link(v));
    let mut colour = vec![u32::MAX; n];
    let mut colours: Vec<Vec<u32>> = Vec::new();
    let mut taken = Vec::new();
    for i in 0..n {
        taken.clear();
        taken.extend(neighbours[i].iter().map(|&j| colour[j as usize]));
        let c = (0..).find(|c| !taken.contains(c)).unwrap();
        colour[i] = c;
        if c as usize == colours.len() {
            colours.push(Vec::new());
        }
        colours[c as usize].push(i as u32);
    }
    colours
}

pub struct VertexBlockDescent {
    iterations: usize,
    colours: Vec<Vec<u32>>,
    springs: Around,
    bend_springs: Around,
    hinges: Around,
    triangles: Around,
    inertia_target: Vec<Vec3>,
    previous: Vec<Vec3>,
    /// Air drag coefficient, normal and the wind along it per particle, from v₀.
    drag: forces::AirDrag,
    /// Every hinge's angle at the start of the colour at hand (for plates).
    angles: Vec<f64>,
    /// Edge-contact force and Hessian gathered per particle for the colour at hand.
    extra_force: Vec<Vec3>,
    extra_hessian: Vec<Block>,
    contact_of: Vec<u32>,
    update: Vec<Vec3>,
    /// The iterate x, and the iterates before it (for the acceleration).
    current: Vec<Vec3>,
    older: Vec<Vec3>,
    before: Vec<Vec3>,
    /// Whether `extra_*` hold edge contacts from an earlier pass.
    extra_dirty: bool,
    /// Velocities at the start of the previous substep (for the adaptive initialisation), and
    /// that substep's length (0 before the first).
    last_velocity: Vec<Vec3>,
    last_h: f64,
    contacts: Contacts,
}

const NO_CONTACT: u32 = u32::MAX;

impl VertexBlockDescent {
    pub fn new(model: &ClothModel, iterations: usize) -> Self {
        let n = model.particle_count();
        let pairs = |s: &crate::model::Springs| -> Vec<Vec<u32>> {
            (0..s.len()).map(|i| vec![s.a[i], s.b[i]]).collect()
        };
        VertexBlockDescent {
            iterations: iterations.max(1),
            colours: colour_vertices(model),
            springs: around(n, pairs(model.stretch()).into_iter()),
            bend_springs: around(n, pairs(&model.bend_springs).into_iter()),
            hinges: around(n, model.hinges.v.iter().map(|v| v.to_vec())),
            triangles: around(n, model.membrane.v.iter().map(|v| v.to_vec())),
            inertia_target: vec![Vec3::zeros(); n],
            previous: vec![Vec3::zeros(); n],
            drag: forces::AirDrag::new(n),
            angles: Vec::with_capacity(model.hinges.v.len()),
            extra_force: vec![Vec3::zeros(); n],
            extra_hessian: vec![Block::zeros(); n],
            contact_of: vec![NO_CONTACT; n],
            update: vec![Vec3::zeros(); n],
            current: vec![Vec3::zeros(); n],
            older: vec![Vec3::zeros(); n],
            before: vec![Vec3::zeros(); n],
            extra_dirty: false,
            last_velocity: vec![Vec3::zeros(); n],
            last_h: 0.0,
            contacts: Contacts::default(),
        }
    }

    /// Force and Hessian block of vertex `i` at positions `x` (its Newton step is H⁻¹ f), the
    /// folds' friction sliders at `anchors`.
    fn local_system(
        &self,
        model: &ClothModel,
        i: usize,
        x: &[Vec3],
        anchors: &[f64],
        h: f64,
    ) -> (Vec3, Block) {
        let m = model.lumped_mass[i];
        let x0 = &self.previous;
        let beta_h = model.material.damping / h;
        let mut f = -(x[i] - self.inertia_target[i]) * (m / (h * h));
        let mut hess = Block::identity() * (m / (h * h));
        for (springs, around) in [
            (model.stretch(), &self.springs),
            (&model.bend_springs, &self.bend_springs),
        ] {
            for &(e, end) in around.of(i) {
                let e = e as usize;
                let (fa, ke) = elements::spring(springs, e, x);
                let (a, b) = (springs.a[e] as usize, springs.b[e] as usize);
                // Rayleigh damping of the element: −(β/h) Kₑ (Δx_a − Δx_b) on a.
                let damp = ke * ((x[a] - x0[a]) - (x[b] - x0[b])) * beta_h;
                f += if end == 0 { fa - damp } else { -fa + damp };
                hess += ke * (1.0 + beta_h);
            }
        }
        for &(e, k) in self.hinges.of(i) {
            let e = e as usize;
            let (fh, g, kh, delta) = elements::hinge(&model.hinges, e, x, &self.angles);
            let vs = model.hinges.v[e];
            let moved: f64 = (0..4)
                .map(|a| g[a].dot(&(x[vs[a] as usize] - x0[vs[a] as usize])))
                .sum();
            // Fold friction (undamped: a sticking fold holds, it does not creep).
            let (tf, kf) = elements::fold_friction(&model.hinges, e, delta, anchors[e]);
            let k = k as usize;
            f += fh[k] - g[k] * (moved * kh * beta_h + tf);
            hess += g[k] * g[k].transpose() * (kh * (1.0 + beta_h) + kf);
        }
        let te = &model.membrane;
        for &(e, k) in self.triangles.of(i) {
            let e = e as usize;
            let vs = te.v[e];
            let k = k as usize;
            for &c in &te.conditions {
                let (fs, g, ks) = elements::membrane(te, e, c, x);
                let moved: f64 = (0..3)
                    .map(|a| g[a].dot(&(x[vs[a] as usize] - x0[vs[a] as usize])))
                    .sum();
                f += fs[k] - g[k] * (moved * ks * beta_h);
                hess += g[k] * g[k].transpose() * (ks * (1.0 + beta_h));
                if let Some((block, w)) = elements::membrane_transverse(te, e, c, x) {
                    hess += block * (w[k] * w[k]);
                }
            }
        }
        // Air: f = b − D v with v = (x − x₀)/h.
        let drag = &self.drag.particles[i];
        f += drag.b - drag.d * ((x[i] - x0[i]) / h);
        hess += drag.d / h;
        let j = self.contact_of[i];
        if j != NO_CONTACT {
            let j = j as usize;
            let (df, dh) = contact_at(
                m,
                self.contacts.depth[j],
                &self.contacts.normal[j],
                self.contacts.friction[j],
                &(x[i] - x0[i]),
                &(self.contacts.surface_velocity[j] * h),
                h,
            );
            f += df;
            hess += dh;
        }
        (f + self.extra_force[i], hess + self.extra_hessian[i])
    }
}

/// Contact of depth δ₀ (at x₀) for a point of mass `m` displaced by `u` in the substep: the
/// penalty spring along n (one-sided), its damping, and lagged friction f_t = −μ k δ₀ u_t / max(|u_t|, h v_stick).
/// `us` is the surface's own displacement over the substep (v_s h): damping and friction act on
/// the displacement relative to it.
fn contact_at(m: f64, depth: f64, n: &Vec3, mu: f64, u: &Vec3, us: &Vec3, h: f64) -> (Vec3, Block) {
    let (k, c, fnorm) = contact::coefficients(m, depth);
    let nn = n * n.transpose();
    let un = n.dot(u);
    let rel = u - us;
    let mut f = Vec3::zeros();
    let mut hess = Block::zeros();
    if depth - un > 0.0 {
        f += n * (k * (depth - un) - c / h * n.dot(&rel));
        hess += nn * (k + c / h);
    }
    let ut = rel - n * n.dot(&rel);
    let ct = mu * fnorm / ut.norm().max(STICK_SPEED * h);
    f -= ut * ct;
    hess += (Block::identity() - nn) * ct;
    (f, hess)
}

impl Solver for VertexBlockDescent {
    fn name(&self) -> &'static str {
        "vbd"
    }

    /// The last substep's start velocities and length (the gravity the sweeps must undo).
    fn carried(&self) -> Option<super::Carried> {
        Some(super::Carried::of(&[&self.last_velocity], &[self.last_h]))
    }

    fn restore(&mut self, carried: &super::Carried) {
        carried.vector_into(0, &mut self.last_velocity);
        self.last_h = carried.scalars.first().copied().unwrap_or(0.0);
    }

    fn step(
        &mut self,
        model: &ClothModel,
        state: &mut ClothState,
        env: &Environment,
        h: f64,
    ) -> StepStats {
        let n = model.particle_count();
        self.previous.copy_from_slice(&state.positions);
        self.contacts.find(env.colliders, model, &state.positions);
        self.contact_of.iter_mut().for_each(|c| *c = NO_CONTACT);
        for (j, &i) in self.contacts.particle.iter().enumerate() {
            self.contact_of[i as usize] = j as u32;
        }
        let (x0, v0) = (&state.positions, &state.velocities);
        for i in 0..n {
            self.inertia_target[i] = if model.pinned[i] {
                // A pin moves as it is driven (a body carrying it); a fixed one has v = 0.
                x0[i] + v0[i] * h
            } else {
                x0[i] + v0[i] * h + env.gravity * (h * h)
            };
        }
        if env.air.acts() {
            self.drag.update(&env.air, model, x0, v0);
        } else {
            self.drag
                .particles
                .iter_mut()
                .for_each(|d| *d = Default::default());
        }
        // Start from VBD's adaptive initialisation x₀ + h v₀ + h² ã, with ã the last substep's
        // acceleration along gravity, clamped to [0, |g|]: a falling cloth starts at y (exact for
        // free fall), a resting one where it rests. Starting a resting cloth at y instead would
        // ask the sweeps to undo a fall of h² g each substep, which they never quite do on a
        // stiff strip: it settles too low.
        let g = env.gravity;
        let g_norm = g.norm();
        let g_hat = if g_norm > 0.0 {
            g / g_norm
        } else {
            Vec3::zeros()
        };
        let mut x = std::mem::take(&mut self.current);
        for i in 0..n {
            let along = if self.last_h > 0.0 {
                ((v0[i] - self.last_velocity[i]).dot(&g_hat) / self.last_h).clamp(0.0, g_norm)
            } else {
                g_norm
            };
            x[i] = if model.pinned[i] {
                self.inertia_target[i]
            } else {
                x0[i] + v0[i] * h + g_hat * (along * h * h)
            };
        }
        self.last_velocity.copy_from_slice(v0);
        self.last_h = h;
        let mut update = std::mem::take(&mut self.update);
        let mut older = std::mem::take(&mut self.older);
        let mut before = std::mem::take(&mut self.before);
        let rho = CHEBYSHEV_RHO;
        let mut omega = 1.0;
        for iteration in 0..self.iterations {
            before.copy_from_slice(&x);
            for colour in 0..self.colours.len() {
                self.gather_edge_contacts(model, &x, h);
                elements::hinge_angles(&model.hinges, &x, &mut self.angles);
                let members = &self.colours[colour];
                let out = &mut update[..members.len()];
                out.par_iter_mut()
                    .zip(members.par_iter())
                    .with_min_len(MIN_PAR_LEN / 4)
                    .for_each(|(d, &i)| {
                        let i = i as usize;
                        *d = if model.pinned[i] {
                            Vec3::zeros()
                        } else {
                            let (f, hess) = self.local_system(model, i, &x, &state.fold_anchors, h);
                            hess.try_inverse().map(|inv| inv * f).unwrap_or_default()
                        };
                    });
                for (&i, d) in members.iter().zip(out.iter()) {
                    x[i as usize] += d;
                }
            }
            // Chebyshev semi-iterative acceleration (Wang 2015, as in the VBD paper):
            // x ← ω (x̃ − x_{k−1}) + x_{k−1}, ω₂ = 2/(2 − ρ²), ω_{k+1} = 4/(4 − ρ² ω_k).
            if rho > 0.0 && iteration > 0 {
                omega = if iteration == 1 {
                    2.0 / (2.0 - rho * rho)
                } else {
                    4.0 / (4.0 - rho * rho * omega)
                };
                for ((x, old), &pinned) in x.iter_mut().zip(&older).zip(&model.pinned) {
                    if !pinned {
                        *x = (*x - old) * omega + old;
                    }
                }
            }
            std::mem::swap(&mut older, &mut before);
        }
        self.older = older;
        self.before = before;
        for i in 0..n {
            if !model.pinned[i] {
                state.velocities[i] = (x[i] - self.previous[i]) / h;
                state.positions[i] = x[i];
            }
        }
        self.current = x;
        self.update = update;
        super::finish_substep(
            model,
            env,
            &self.previous,
            state,
            &self.contacts,
            0.0,
            self.iterations,
            0,
        )
    }
}

impl VertexBlockDescent {
    /// Each edge contact's force and Hessian on its two ends at the current positions, with the
    /// other end held (the block-descent view of a contact inside an edge).
    fn gather_edge_contacts(&mut self, model: &ClothModel, x: &[Vec3], h: f64) {
        let e = &self.contacts.edges;
        if e.is_empty() && !self.extra_dirty {
            return;
        }
        self.extra_force.iter_mut().for_each(|f| *f = Vec3::zeros());
        self.extra_hessian
            .iter_mut()
            .for_each(|b| *b = Block::zeros());
        self.extra_dirty = !e.is_empty();
        for j in 0..e.len() {
            let s = e.edge[j] as usize;
            let ends = [model.edges.a[s] as usize, model.edges.b[s] as usize];
            let t = e.t[j];
            let w = [1.0 - t, t];
            let m = w[0] * model.lumped_mass[ends[0]] + w[1] * model.lumped_mass[ends[1]];
            let u = (x[ends[0]] - self.previous[ends[0]]) * w[0]
                + (x[ends[1]] - self.previous[ends[1]]) * w[1];
            let us = e.surface_velocity[j] * h;
            let (f, hess) = contact_at(m, e.depth[j], &e.normal[j], e.friction[j], &u, &us, h);
            for k in 0..2 {
                self.extra_force[ends[k]] += f * w[k];
                self.extra_hessian[ends[k]] += hess * (w[k] * w[k]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::fixtures::curved_cases;

    /// Each vertex's Newton system, f_i and H_ii = m/h² + Σ K_ii, against the elastic force and
    /// central differences of f_i in x_i, where the dropped terms vanish (`curved_cases`;
    /// plates give a majorant). Fails if a vertex block drops a term (the transverse parts, a
    /// hinge's or a plate's g gᵀ k) or its force misses an element.
    #[test]
    fn local_systems_are_the_force_and_its_derivative() {
        for case in curved_cases() {
            let (m, x, label) = (&case.model, &case.x, &case.label);
            let h = 1e-3;
            let mut solver = VertexBlockDescent::new(m, 1);
            solver.previous = x.clone();
            solver.inertia_target = x.clone();
            elements::hinge_angles(&m.hinges, x, &mut solver.angles);
            let f = case.force(x);
            for i in [0usize, 7, 12, 18] {
                let (fi, hii) = solver.local_system(m, i, x, &case.anchors, h);
                assert!(
                    (fi - f[i]).norm() < 1e-9 * (1.0 + f[i].norm()),
                    "{label}, vertex {i}: force {fi:?} vs {:?}",
                    f[i]
                );
                let k = hii - Block::identity() * (m.lumped_mass[i] / (h * h));
                let eps = 1e-7;
                let mut fd = Block::zeros();
                for c in 0..3 {
                    let force_at = |step: f64| {
                        let mut y = x.clone();
                        y[i][c] += step;
                        case.force(&y)[i]
                    };
                    fd.set_column(c, &(-(force_at(eps) - force_at(-eps)) / (2.0 * eps)));
                }
                if case.plates {
                    // Plates: a per-hinge majorant (see the implicit solver's test), so the
                    // vertex block is at least the true one: K_ii − H_ii positive semi-definite.
                    let gap = (k - fd).symmetric_eigenvalues().min();
                    assert!(
                        gap > -1e-6 * fd.norm(),
                        "{label}, vertex {i}: K_ii − H_ii has eigenvalue {gap:.3e}"
                    );
                } else {
                    let off = (k - fd).norm();
                    assert!(
                        off < 1e-5 * fd.norm(),
                        "{label}, vertex {i}: H_ii {k:?} vs −∂f_i/∂x_i {fd:?}"
                    );
                }
            }
        }
    }
}
