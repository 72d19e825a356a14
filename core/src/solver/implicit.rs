//! Implicit (backward) Euler after Baraff & Witkin 1998: one Newton step per substep,
//!
//!   (M + h D + h² K) Δv = h (f(x₀) + M g − D v₀ − h K v₀),   D = β K (Rayleigh damping),
//!
//! solved by conjugate gradients with a block-Jacobi preconditioner, filtered (Baraff–Witkin's
//! modified PCG) so that pinned particles do not move and particles resting on a collider cannot
//! move into it: their normal Δv is prescribed and CG works in the tangent plane. The impulse each
//! such constraint applied, λ = n·(A Δv − b), bounds their friction (|Δv_t| ≤ μ λ / m) and, when it
//! pulls (λ < 0), releases the particle for the next substep. Gravity, being constant, is integrated exactly: x₁ = x₀ + h v₁ − ½ h² g,
//! so free fall has no time-step error. Stiffness is the PSD part of −∂f/∂x (see `elements`).

use rayon::prelude::*;

use super::{Environment, Solver, StepStats};
use crate::collider::resolve_contacts;
use crate::elements;
use crate::model::ClothModel;
use crate::sparse::{self, Block, BlockPattern, MIN_PAR_LEN};
use crate::state::ClothState;
use crate::Vec3;

pub struct ImplicitEuler {
    tolerance: f64,
    max_iterations: usize,
    pattern: BlockPattern,
    /// Slots of each spring's (aa, ab, ba, bb) blocks; stretch springs first, then bend springs.
    spring_slots: Vec<[u32; 4]>,
    hinge_slots: Vec<[u32; 16]>,
    shear_slots: Vec<[u32; 9]>,
    values: Vec<Block>,
    force: Vec<Vec3>,
    rhs: Vec<Vec3>,
    dv: Vec<Vec3>,
    r: Vec<Vec3>,
    c: Vec<Vec3>,
    q: Vec<Vec3>,
    s: Vec<Vec3>,
    preconditioner: Vec<Block>,
    previous: Vec<Vec3>,
    /// Per particle: 0 free, 1 resting on a collider (normal constrained), 2 pinned.
    constraint: Vec<u8>,
    contact_normal: Vec<Vec3>,
    /// Prescribed Δv along the normal for resting particles.
    contact_dvn: Vec<f64>,
    contact_friction: Vec<f64>,
    /// Particles whose contact pulled last substep: free for this one.
    released: Vec<bool>,
    /// Per particle: area-weighted normal (length = its share of area, m²).
    area_normal: Vec<Vec3>,
}

const FREE: u8 = 0;
const RESTING: u8 = 1;
const PINNED: u8 = 2;
/// How far beyond its gap a particle still counts as resting, m.
const CONTACT_MARGIN: f64 = 1e-4;

/// Applies the filter S: zero for pinned rows, the tangent-plane projection for resting ones.
fn filter(v: &mut [Vec3], constraint: &[u8], normal: &[Vec3]) {
    v.par_iter_mut()
        .zip(constraint)
        .zip(normal)
        .with_min_len(MIN_PAR_LEN)
        .for_each(|((x, &c), n)| match c {
            FREE => {}
            RESTING => *x -= n * n.dot(x),
            _ => *x = Vec3::zeros(),
        });
}

impl ImplicitEuler {
    pub fn new(model: &ClothModel, tolerance: f64, max_iterations: usize) -> Self {
        let n = model.particle_count();
        let springs = [&model.stretch, &model.bend_springs];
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
                .chain(model.shear.v.iter().map(|v| &v[..])),
        );
        let spring_slots = pairs
            .iter()
            .map(|p| pattern.element_slots::<2, 4>(p))
            .collect();
        let hinge_slots = model
            .hinges
            .v
            .iter()
            .map(|v| pattern.element_slots::<4, 16>(v))
            .collect();
        let shear_slots = model
            .shear
            .v
            .iter()
            .map(|v| pattern.element_slots::<3, 9>(v))
            .collect();
        let nnz = pattern.cols.len();
        let zeros = || vec![Vec3::zeros(); n];
        ImplicitEuler {
            tolerance,
            max_iterations,
            pattern,
            spring_slots,
            hinge_slots,
            shear_slots,
            values: vec![Block::zeros(); nnz],
            force: zeros(),
            rhs: zeros(),
            dv: zeros(),
            r: zeros(),
            c: zeros(),
            q: zeros(),
            s: zeros(),
            preconditioner: vec![Block::zeros(); n],
            previous: zeros(),
            constraint: vec![FREE; n],
            contact_normal: zeros(),
            contact_dvn: vec![0.0; n],
            contact_friction: vec![0.0; n],
            released: vec![false; n],
            area_normal: zeros(),
        }
    }

    /// Marks particles touching a collider (within their gap) as resting, with the normal Δv that
    /// stops their approach.
    fn find_resting_contacts(
        &mut self,
        model: &ClothModel,
        x: &[Vec3],
        v: &[Vec3],
        env: &Environment,
    ) {
        let m = &model.material;
        for i in 0..x.len() {
            self.constraint[i] = if model.pinned[i] { PINNED } else { FREE };
            if model.pinned[i] || self.released[i] {
                continue;
            }
            let mut deepest = f64::INFINITY;
            for c in env.colliders {
                let gap = m.thickness + c.thickness;
                if !c.may_touch(&x[i], gap + CONTACT_MARGIN) {
                    continue;
                }
                let (d, n) = c.signed_distance(&x[i]);
                if d < gap + CONTACT_MARGIN && d - gap < deepest {
                    deepest = d - gap;
                    self.constraint[i] = RESTING;
                    self.contact_normal[i] = n;
                    // Stop the approach; the contact pass after the update restores the gap.
                    self.contact_dvn[i] = -v[i].dot(&n);
                    self.contact_friction[i] = c.friction.unwrap_or(m.friction);
                }
            }
        }
    }

    /// Each particle's normal scaled by one third of its triangles' area.
    fn area_normals(&mut self, model: &ClothModel, x: &[Vec3]) {
        self.area_normal.iter_mut().for_each(|a| *a = Vec3::zeros());
        for t in &model.triangles {
            let [a, b, c] = t.map(|i| x[i as usize]);
            let share = (b - a).cross(&(c - a)) / 6.0;
            for &i in t {
                self.area_normal[i as usize] += share;
            }
        }
    }

    /// Elastic forces into `force` and stiffness K into `values`.
    fn assemble(&mut self, model: &ClothModel, x: &[Vec3]) {
        self.force.iter_mut().for_each(|f| *f = Vec3::zeros());
        self.values
            .par_iter_mut()
            .with_min_len(MIN_PAR_LEN)
            .for_each(|b| *b = Block::zeros());
        let (f, k) = (&mut self.force, &mut self.values);
        let mut slots = self.spring_slots.iter();
        for springs in [&model.stretch, &model.bend_springs] {
            for i in 0..springs.len() {
                let (fa, ke) = elements::spring(springs, i, x);
                f[springs.a[i] as usize] += fa;
                f[springs.b[i] as usize] -= fa;
                let s = slots.next().unwrap();
                k[s[0] as usize] += ke;
                k[s[1] as usize] -= ke;
                k[s[2] as usize] -= ke;
                k[s[3] as usize] += ke;
            }
        }
        for (i, s) in self.hinge_slots.iter().enumerate() {
            let (fh, g, kh) = elements::hinge(&model.hinges, i, x);
            let v = model.hinges.v[i];
            for a in 0..4 {
                f[v[a] as usize] += fh[a];
                let ga = g[a] * kh;
                for b in 0..4 {
                    k[s[a * 4 + b] as usize] += ga * g[b].transpose();
                }
            }
        }
        for (t, s) in self.shear_slots.iter().enumerate() {
            let (fs, g, ks) = elements::shear(&model.shear, t, x);
            let v = model.shear.v[t];
            for a in 0..3 {
                f[v[a] as usize] += fs[a];
                let ga = g[a] * ks;
                for b in 0..3 {
                    k[s[a * 3 + b] as usize] += ga * g[b].transpose();
                }
            }
        }
    }

    /// Filtered, block-Jacobi preconditioned CG on A Δv = rhs, warm-started from the last Δv.
    fn solve(&mut self) -> usize {
        let p = &self.pattern;
        for (i, m) in self.preconditioner.iter_mut().enumerate() {
            *m = self.values[p.diagonal[i] as usize]
                .try_inverse()
                .unwrap_or_else(Block::identity);
        }
        let (constraint, normal) = (&self.constraint, &self.contact_normal);
        let filter = |v: &mut [Vec3]| filter(v, constraint, normal);
        // Start from z + S Δv_previous: the prescribed part plus the last solution's free part.
        filter(&mut self.dv);
        for (i, dv) in self.dv.iter_mut().enumerate() {
            if constraint[i] == RESTING {
                *dv += normal[i] * self.contact_dvn[i];
            }
        }
        sparse::multiply(p, &self.values, &self.dv, &mut self.q);
        self.r
            .par_iter_mut()
            .zip(&self.rhs)
            .zip(&self.q)
            .with_min_len(MIN_PAR_LEN)
            .for_each(|((r, b), q)| *r = b - q);
        filter(&mut self.r);
        let precondition = |pre: &[Block], r: &[Vec3], out: &mut [Vec3]| {
            out.par_iter_mut()
                .zip(pre)
                .zip(r)
                .with_min_len(MIN_PAR_LEN)
                .for_each(|((o, m), r)| *o = m * r);
        };
        precondition(&self.preconditioner, &self.r, &mut self.c);
        let mut delta = sparse::dot(&self.r, &self.c);
        // Stop on the preconditioned residual relative to that of the right-hand side.
        precondition(&self.preconditioner, &self.rhs, &mut self.s);
        filter(&mut self.s);
        let target = self.tolerance * self.tolerance * sparse::dot(&self.rhs, &self.s);
        let mut iterations = 0;
        while iterations < self.max_iterations && delta > target {
            sparse::multiply(p, &self.values, &self.c, &mut self.q);
            filter(&mut self.q);
            let cq = sparse::dot(&self.c, &self.q);
            if cq <= 0.0 {
                break;
            }
            let alpha = delta / cq;
            self.dv
                .par_iter_mut()
                .zip(&self.c)
                .with_min_len(MIN_PAR_LEN)
                .for_each(|(x, c)| *x += c * alpha);
            self.r
                .par_iter_mut()
                .zip(&self.q)
                .with_min_len(MIN_PAR_LEN)
                .for_each(|(r, q)| *r -= q * alpha);
            precondition(&self.preconditioner, &self.r, &mut self.s);
            let next = sparse::dot(&self.r, &self.s);
            let beta = next / delta;
            delta = next;
            self.c
                .par_iter_mut()
                .zip(&self.s)
                .with_min_len(MIN_PAR_LEN)
                .for_each(|(c, s)| *c = s + *c * beta);
            filter(&mut self.c);
            iterations += 1;
        }
        iterations
    }
}

impl Solver for ImplicitEuler {
    fn name(&self) -> &'static str {
        "implicit"
    }

    fn step(
        &mut self,
        model: &ClothModel,
        state: &mut ClothState,
        env: &Environment,
        h: f64,
    ) -> StepStats {
        let beta = model.material.damping;
        let n = model.particle_count();
        self.find_resting_contacts(model, &state.positions, &state.velocities, env);
        self.assemble(model, &state.positions);
        // q = K v₀, then rhs = h (f + M g) − h (β + h) K v₀.
        sparse::multiply(&self.pattern, &self.values, &state.velocities, &mut self.q);
        let g = env.gravity;
        self.rhs
            .par_iter_mut()
            .zip(&self.force)
            .zip(&self.q)
            .zip(&model.lumped_mass)
            .with_min_len(MIN_PAR_LEN)
            .for_each(|(((b, f), kv), &m)| *b = (f + g * m) * h - kv * (h * (beta + h)));
        // A = M + (h² + h β) K + h D_air, with the air's drag linearised at v₀ (f = −D_air v).
        let scale = h * h + h * beta;
        self.values
            .par_iter_mut()
            .with_min_len(MIN_PAR_LEN)
            .for_each(|b| *b *= scale);
        let drag = 0.5 * env.air.density * env.air.drag_coefficient;
        if drag > 0.0 {
            self.area_normals(model, &state.positions);
        }
        for (i, &m) in model.lumped_mass.iter().enumerate() {
            let d = self.pattern.diagonal[i] as usize;
            self.values[d] += Block::identity() * m;
            if drag > 0.0 {
                let an = self.area_normal[i];
                let area = an.norm();
                if area > 0.0 {
                    let n = an / area;
                    let vn = state.velocities[i].dot(&n);
                    let c = drag * area * vn.abs();
                    self.values[d] += n * n.transpose() * (h * c);
                    self.rhs[i] -= n * (h * c * vn);
                }
            }
        }
        let iterations = self.solve();
        // Constraint impulses λ = n·(A Δv − b): friction and release of resting particles.
        sparse::multiply(&self.pattern, &self.values, &self.dv, &mut self.q);
        for i in 0..n {
            if self.constraint[i] != RESTING {
                self.released[i] = false;
                continue;
            }
            let nrm = self.contact_normal[i];
            let lambda = nrm.dot(&(self.q[i] - self.rhs[i]));
            self.released[i] = lambda < 0.0;
            if lambda > 0.0 {
                let v = state.velocities[i] + self.dv[i];
                let vt = v - nrm * nrm.dot(&v);
                let (speed, stop) = (
                    vt.norm(),
                    self.contact_friction[i] * lambda / model.lumped_mass[i],
                );
                self.dv[i] -= if speed <= stop {
                    vt
                } else {
                    vt * (stop / speed)
                };
            }
        }

        let half_h2g = g * (0.5 * h * h);
        self.previous.copy_from_slice(&state.positions);
        state
            .positions
            .par_iter_mut()
            .zip(state.velocities.par_iter_mut())
            .zip(&self.dv)
            .zip(&self.constraint)
            .with_min_len(MIN_PAR_LEN)
            .for_each(|(((x, v), dv), &constraint)| match constraint {
                FREE => {
                    *v += dv;
                    *x += *v * h - half_h2g;
                }
                // Held by its contact, a resting particle's gravity is carried by the surface.
                RESTING => {
                    *v += dv;
                    *x += *v * h;
                }
                _ => {}
            });
        let contacts = resolve_contacts(
            env.colliders,
            &self.previous,
            &mut state.positions,
            &mut state.velocities,
            &model.pinned,
            model.material.thickness,
            model.material.friction,
        );
        StepStats {
            substeps: 1,
            linear_iterations: iterations,
            contacts,
        }
    }
}
