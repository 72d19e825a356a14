//! Extended position-based dynamics (Macklin, Müller & Chentanez 2016) with substeps: every
//! element is a constraint C(x) = 0 with compliance α = 1/k, so the stiffness is the material's
//! whatever the iteration count once it converges. Per substep:
//!
//!   x̃ = x₀ + h (v₀ + h g);  λ = 0;  repeat: Δλ = (−C − α̃ λ) / (Σ wᵢ|∇ᵢC|² + α̃),
//!   λ += Δλ, xᵢ += wᵢ ∇ᵢC Δλ;  v = (x − x₀)/h,
//!
//! with α̃ = α/h² and wᵢ = 1/mᵢ. λ is accumulated across the iterations of a substep (resetting
//! it each iteration is the known bug that makes stiffness depend on the iteration count).
//!
//! Rayleigh damping (f = −β K v) is a separate implicit sweep over the elements on the
//! velocities before the prediction, ∇C·Δv = −h β W″ ∇C·v / (1 + h β W″ Σ wᵢ|∇ᵢC|²) per
//! element, not XPBD's γ = β/h inside the projection: that γ grows as 1/h and slows every
//! projection by 1/(1 + γ), so the damped solve never reached a stiff strip's static shape (a
//! cantilever sagged 47 % too far at 256 substeps × 1 iteration; with the separate sweep it is
//! 0.9 % off at 1024 × 1). XPBD converges as the substeps grow, once h² W″ Σ wᵢ|∇ᵢC|² ≪ 1 for
//! the stiffest element; on a fine, stiff strip that is thousands of substeps a frame.
//!
//! Contact is the same penalty spring as elsewhere, as a one-sided constraint of compliance
//! 1/(m ω²), and friction is positional Coulomb bounded by its λ. Constraints are projected in
//! Gauss–Seidel order, one after another (serial).

use super::{Environment, Solver, StepStats};
use crate::contact::{Contacts, CONTACT_FREQUENCY};
use crate::elements;
use crate::forces;
use crate::hinge;
use crate::model::ClothModel;
use crate::state::ClothState;
use crate::Vec3;

pub struct Xpbd {
    iterations: usize,
    lambda_springs: Vec<f64>,
    lambda_bend: Vec<f64>,
    lambda_hinges: Vec<f64>,
    lambda_triangles: Vec<f64>,
    lambda_contacts: Vec<f64>,
    lambda_edges: Vec<f64>,
    inverse_mass: Vec<f64>,
    /// Every hinge's angle at the start of the iteration (for plates).
    angles: Vec<f64>,
    previous: Vec<Vec3>,
    drag: forces::AirDrag,
    contacts: Contacts,
}

impl Xpbd {
    pub fn new(model: &ClothModel, iterations: usize) -> Self {
        let n = model.particle_count();
        Xpbd {
            iterations: iterations.max(1),
            lambda_springs: vec![0.0; model.stretch().len()],
            lambda_bend: vec![0.0; model.bend_springs.len()],
            lambda_hinges: vec![0.0; model.hinges.v.len()],
            lambda_triangles: vec![0.0; model.membrane.len() * model.membrane.conditions.len()],
            lambda_contacts: Vec::new(),
            lambda_edges: Vec::new(),
            angles: Vec::with_capacity(model.hinges.v.len()),
            inverse_mass: model
                .lumped_mass
                .iter()
                .zip(&model.pinned)
                .map(|(m, &p)| if p { 0.0 } else { 1.0 / m })
                .collect(),
            previous: vec![Vec3::zeros(); n],
            drag: forces::AirDrag::new(n),
            contacts: Contacts::default(),
        }
    }
}

/// One implicit damping update of an element with gradients `g` and stiffness W″ on the
/// velocities: M Δv = −h β W″ ∇C (∇C·(v + Δv)) along ∇C.
#[inline]
fn damp<const N: usize>(
    v: &mut [Vec3],
    w: &[f64],
    vs: [usize; N],
    stiffness: f64,
    g: [Vec3; N],
    hb: f64,
) {
    let mut mobility = 0.0;
    let mut rate = 0.0;
    for k in 0..N {
        mobility += w[vs[k]] * g[k].norm_squared();
        rate += g[k].dot(&v[vs[k]]);
    }
    let c = hb * stiffness;
    let denominator = 1.0 + c * mobility;
    if mobility <= 0.0 || !denominator.is_finite() {
        return;
    }
    let mu = -c * rate / denominator;
    for k in 0..N {
        v[vs[k]] += g[k] * (w[vs[k]] * mu);
    }
}

/// One XPBD update of an element over vertices `vs` with gradients `g` of its condition C,
/// whose energy has W′(C) = `force` and W″(C) = `stiffness` at the current positions (for a
/// linear element, W′ = C/α and W″ = 1/α); returns Δλ after moving the vertices.
/// Newton on h² W′(C(x)) + λ = 0 along the gradient:
/// Δλ = −(h² W′ + λ) / (1 + h² W″ Σ wᵢ|∇ᵢC|²), which is the usual (−C − α̃λ) / (Σ wᵢ|∇ᵢC|² + α̃)
/// for a linear element and stays finite where W″ = 0 (the quintic law at rest).
#[inline]
#[allow(clippy::too_many_arguments)]
fn project<const N: usize>(
    x: &mut [Vec3],
    w: &[f64],
    vs: [usize; N],
    force: f64,
    stiffness: f64,
    g: [Vec3; N],
    h2: f64,
    lambda: f64,
) -> f64 {
    let mobility: f64 = (0..N).map(|k| w[vs[k]] * g[k].norm_squared()).sum();
    let denominator = 1.0 + h2 * stiffness * mobility;
    if mobility <= 0.0 || !denominator.is_finite() {
        return 0.0;
    }
    let dl = -(h2 * force + lambda) / denominator;
    for k in 0..N {
        x[vs[k]] += g[k] * (w[vs[k]] * dl);
    }
    dl
}

impl Xpbd {
    /// Rayleigh damping, one Gauss–Seidel sweep of `damp` over every element at positions `x`.
    fn damp_velocities(&mut self, model: &ClothModel, x: &[Vec3], v: &mut [Vec3], hb: f64) {
        let w = &self.inverse_mass;
        for springs in [model.stretch(), &model.bend_springs] {
            for e in 0..springs.len() {
                let (a, b) = (springs.a[e] as usize, springs.b[e] as usize);
                let d = x[b] - x[a];
                let l = d.norm();
                if l > 0.0 {
                    let dir = d / l;
                    let stiffness = elements::spring_law(springs, e, l).1;
                    damp(v, w, [a, b], stiffness, [-dir, dir], hb);
                }
            }
        }
        let te = &model.membrane;
        for e in 0..te.len() {
            let vs = te.v[e].map(|j| j as usize);
            for &cond in &te.conditions {
                let (c, g) = elements::condition(te, e, cond, x);
                let stiffness = elements::membrane_law(te, e, cond, c).1;
                damp(v, w, vs, stiffness, g, hb);
            }
        }
        elements::hinge_angles(&model.hinges, x, &mut self.angles);
        for e in 0..model.hinges.v.len() {
            let vs = model.hinges.v[e].map(|j| j as usize);
            let (theta, g) = hinge::angle_and_gradient(&vs.map(|j| x[j]));
            let c = elements::hinge_excess(theta, model.hinges.rest_angle[e]);
            let stiffness = elements::hinge_law(&model.hinges, e, c, &self.angles).1;
            damp(v, w, vs, stiffness, g, hb);
        }
    }
}

impl Solver for Xpbd {
    fn name(&self) -> &'static str {
        "xpbd"
    }

    fn step(
        &mut self,
        model: &ClothModel,
        state: &mut ClothState,
        env: &Environment,
        h: f64,
    ) -> StepStats {
        let n = model.particle_count();
        let (x, v, anchors) = (
            &mut state.positions,
            &mut state.velocities,
            &state.fold_anchors,
        );
        self.previous.copy_from_slice(x);
        self.contacts.find(env.colliders, model, x);
        let air = env.air.acts();
        if air {
            self.drag.update(&env.air, model, x, v);
        }
        for i in 0..n {
            if model.pinned[i] {
                continue;
            }
            let m = model.lumped_mass[i];
            // Gravity, and the drag implicitly (never overshoots the wind).
            v[i] = if air {
                self.drag.particles[i].step(m, &v[i], &(env.gravity * m), h)
            } else {
                v[i] + env.gravity * h
            };
        }
        // Rayleigh damping on the velocities before the prediction, as PBD damps: damping the
        // projected velocities afterwards would move the vertices off the constraints they were
        // just projected onto, and that feeds back (it went unstable).
        let hb = h * model.material.damping;
        if hb > 0.0 {
            self.damp_velocities(model, x, v, hb);
        }
        // A pin moves as it is driven (a body carrying it); a fixed one has v = 0.
        for i in 0..n {
            x[i] += v[i] * h;
        }
        for l in [
            &mut self.lambda_springs,
            &mut self.lambda_bend,
            &mut self.lambda_hinges,
            &mut self.lambda_triangles,
        ] {
            l.iter_mut().for_each(|l| *l = 0.0);
        }
        self.lambda_contacts.clear();
        self.lambda_contacts.resize(self.contacts.len(), 0.0);
        self.lambda_edges.clear();
        self.lambda_edges.resize(self.contacts.edges.len(), 0.0);
        let (x0, w) = (&self.previous, &self.inverse_mass);
        let h2 = h * h;
        for _ in 0..self.iterations {
            elements::hinge_angles(&model.hinges, x, &mut self.angles);
            for (springs, lambda) in [
                (model.stretch(), &mut self.lambda_springs),
                (&model.bend_springs, &mut self.lambda_bend),
            ] {
                for e in 0..springs.len() {
                    let (a, b) = (springs.a[e] as usize, springs.b[e] as usize);
                    let d = x[b] - x[a];
                    let l = d.norm();
                    if l == 0.0 {
                        continue;
                    }
                    let dir = d / l;
                    let (force, stiffness) = elements::spring_law(springs, e, l);
                    lambda[e] +=
                        project(x, w, [a, b], force, stiffness, [-dir, dir], h2, lambda[e]);
                }
            }
            let te = &model.membrane;
            let per = te.conditions.len();
            for e in 0..te.len() {
                let vs = te.v[e].map(|j| j as usize);
                for (j, &cond) in te.conditions.iter().enumerate() {
                    let (c, g) = elements::condition(te, e, cond, x);
                    let (force, stiffness) = elements::membrane_law(te, e, cond, c);
                    let l = &mut self.lambda_triangles[e * per + j];
                    *l += project(x, w, vs, force, stiffness, g, h2, *l);
                }
            }
            for e in 0..model.hinges.v.len() {
                let vs = model.hinges.v[e].map(|j| j as usize);
                let (theta, g) = hinge::angle_and_gradient(&vs.map(|j| x[j]));
                let c = elements::hinge_excess(theta, model.hinges.rest_angle[e]);
                let (force, stiffness) = elements::hinge_law(&model.hinges, e, c, &self.angles);
                // With its fold friction: one energy in the same angle, the slider held where
                // the substep began.
                let (tf, kf) = elements::fold_friction(&model.hinges, e, c, anchors[e]);
                let (force, stiffness) = (force + tf, stiffness + kf);
                self.lambda_hinges[e] +=
                    project(x, w, vs, force, stiffness, g, h2, self.lambda_hinges[e]);
            }
            // Contacts: C = n·(x − x₀) − δ₀ ≥ 0 with the contact spring's compliance; λ ≥ 0.
            let omega2 = CONTACT_FREQUENCY * CONTACT_FREQUENCY;
            for j in 0..self.contacts.len() {
                let i = self.contacts.particle[j] as usize;
                let nrm = self.contacts.normal[j];
                let c = nrm.dot(&(x[i] - x0[i])) - self.contacts.depth[j];
                let alpha = w[i] / (omega2 * h2);
                let l = self.lambda_contacts[j];
                let dl = ((-c - alpha * l) / (w[i] + alpha)).max(-l);
                self.lambda_contacts[j] += dl;
                x[i] += nrm * (w[i] * dl);
            }
            let e = &self.contacts.edges;
            for j in 0..e.len() {
                let s = e.edge[j] as usize;
                let ends = [model.edges.a[s] as usize, model.edges.b[s] as usize];
                let t = e.t[j];
                let wt = [1.0 - t, t];
                let nrm = e.normal[j];
                let u = (x[ends[0]] - x0[ends[0]]) * wt[0] + (x[ends[1]] - x0[ends[1]]) * wt[1];
                let c = nrm.dot(&u) - e.depth[j];
                let m = wt[0] * model.lumped_mass[ends[0]] + wt[1] * model.lumped_mass[ends[1]];
                let alpha = 1.0 / (m * omega2 * h2);
                let denominator = wt[0] * wt[0] * w[ends[0]] + wt[1] * wt[1] * w[ends[1]] + alpha;
                let l = self.lambda_edges[j];
                let dl = ((-c - alpha * l) / denominator).max(-l);
                self.lambda_edges[j] += dl;
                for k in 0..2 {
                    x[ends[k]] += nrm * (wt[k] * w[ends[k]] * dl);
                }
            }
        }
        // Coulomb friction on the substep's tangential motion, bounded by μ times the normal
        // correction λ w (static when the bound is not reached).
        for j in 0..self.contacts.len() {
            let i = self.contacts.particle[j] as usize;
            let nrm = self.contacts.normal[j];
            let u = x[i] - x0[i] - self.contacts.surface_velocity[j] * h;
            let ut = u - nrm * nrm.dot(&u);
            let (slip, limit) = (
                ut.norm(),
                self.contacts.friction[j] * self.lambda_contacts[j] * w[i],
            );
            if slip > 0.0 {
                x[i] -= ut * (limit / slip).min(1.0);
            }
        }
        for i in 0..n {
            if !model.pinned[i] {
                v[i] = (x[i] - x0[i]) / h;
            }
        }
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
