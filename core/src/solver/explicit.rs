//! Symplectic (semi-implicit) Euler: v₁ = v₀ + h M⁻¹ f(x₀, v₀), x₁ = x₀ + h v₁.
//!
//! The cheap baseline: one force evaluation per substep and no linear solve, but only
//! conditionally stable. An undamped spring of frequency ω is stable for h < 2/ω, so the stiffest
//! element (a short stretch spring, ω² ≈ 4k/m, or the contact spring) sets the substep; damping
//! lowers the bound further. `stable_step` estimates it for a model.

use super::{Environment, Solver, StepStats};
use crate::contact::{Contacts, CONTACT_FREQUENCY};
use crate::forces;
use crate::model::ClothModel;
use crate::model::Condition;
use crate::state::ClothState;
use crate::Vec3;

pub struct ExplicitEuler {
    force: Vec<Vec3>,
    drag: forces::AirDrag,
    previous: Vec<Vec3>,
    contacts: Contacts,
    angles: Vec<f64>,
}

impl ExplicitEuler {
    pub fn new(model: &ClothModel) -> Self {
        let n = model.particle_count();
        ExplicitEuler {
            force: vec![Vec3::zeros(); n],
            drag: forces::AirDrag::new(n),
            previous: vec![Vec3::zeros(); n],
            contacts: Contacts::default(),
            angles: Vec::new(),
        }
    }
}

/// The largest stable substep of symplectic Euler for `model`, s: 2/ω_max with ω_max from
/// Gershgorin's bound on M⁻¹K (each particle: Σ over its springs of 2 k / m), bounded by the
/// contact spring's 2/ω_c. Damping (β) lowers it: h < 2/ω · (√(1 + ζ²) − ζ) with ζ = β ω / 2.
pub fn stable_step(model: &ClothModel) -> f64 {
    let mut row = vec![0.0f64; model.particle_count()];
    for springs in [model.stretch(), &model.bend_springs] {
        for i in 0..springs.len() {
            row[springs.a[i] as usize] += 2.0 * springs.stiffness[i];
            row[springs.b[i] as usize] += 2.0 * springs.stiffness[i];
        }
    }
    // Triangle conditions: K_ij = W″ g_i g_jᵀ with |g_i| ≤ |du_i| (+ |dv_i| for shear) at rest;
    // the quintic law's stiffness taken at its reference strain (4 E there).
    let te = &model.membrane;
    // A measured tensile curve: its steepest slope up to 30 % strain over its initial one.
    let law = match (&te.stretch_curves, te.tension) {
        (Some((w, f)), _) => [w, f]
            .iter()
            .map(|c| c.max_slope(0.3) / c.initial_slope().max(f64::MIN_POSITIVE))
            .fold(1.0, f64::max),
        (None, crate::material::Tension::Linear) => 1.0,
        (None, crate::material::Tension::Quintic { .. }) => 4.0,
    };
    for t in 0..te.len() {
        let (du, dv) = (te.du[t].map(f64::abs), te.dv[t].map(f64::abs));
        let (su, sv): (f64, f64) = (du.iter().sum(), dv.iter().sum());
        for (k, &i) in te.v[t].iter().enumerate() {
            for &c in &te.conditions {
                row[i as usize] += match c {
                    Condition::Warp => law * te.warp[t] * du[k] * su,
                    Condition::Weft => law * te.weft[t] * dv[k] * sv,
                    Condition::Shear => te.shear[t] * (du[k] + dv[k]) * (su + sv),
                };
            }
        }
    }
    let omega = row
        .iter()
        .zip(&model.lumped_mass)
        .map(|(k, m)| (k / m).sqrt())
        .fold(CONTACT_FREQUENCY, f64::max);
    let zeta = model.material.damping * omega / 2.0;
    2.0 / omega * ((1.0 + zeta * zeta).sqrt() - zeta)
}

impl Solver for ExplicitEuler {
    fn name(&self) -> &'static str {
        "explicit"
    }

    fn step(
        &mut self,
        model: &ClothModel,
        state: &mut ClothState,
        env: &Environment,
        h: f64,
    ) -> StepStats {
        let (x, v) = (&mut state.positions, &mut state.velocities);
        self.contacts.find(env.colliders, model, x);
        for (f, m) in self.force.iter_mut().zip(&model.lumped_mass) {
            *f = env.gravity * *m;
        }
        let anchors = model
            .hinges
            .have_friction()
            .then_some(&state.fold_anchors[..]);
        forces::elastic_with(model, x, v, anchors, &mut self.force, &mut self.angles);
        let air = env.air.acts();
        if air {
            self.drag.update(&env.air, model, x, v);
        }
        self.contacts.add_forces(model, v, h, &mut self.force);
        self.previous.copy_from_slice(x);
        for i in 0..x.len() {
            if model.pinned[i] {
                // A pin moves as it is driven (a body carrying it); a fixed one has v = 0.
                x[i] += v[i] * h;
            } else {
                let m = model.lumped_mass[i];
                // Drag implicitly per particle (it may at most bring it to the wind's speed).
                v[i] = if air {
                    self.drag.particles[i].step(m, &v[i], &self.force[i], h)
                } else {
                    v[i] + self.force[i] * (h / m)
                };
                x[i] += v[i] * h;
            }
        }
        super::finish_substep(model, env, &self.previous, state, &self.contacts, 0.0, 0, 0)
    }
}
