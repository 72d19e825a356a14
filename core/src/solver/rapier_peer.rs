//! The peer: rapier3d's own soft-body cloth (`SoftBodyBuilder`), fed weft's model so that the
//! chart can set weft's solvers against it. Each stretch spring becomes a rapier edge whose
//! softness gives it the same stiffness (natural frequency f = √(k/μ)/2π for the edge's reduced
//! mass μ, damping ratio ζ = β ω / 2 from the material's Rayleigh damping); hinges become
//! dihedral constraints at the mean hinge frequency; pins, masses, gravity, the contact gap
//! (particle radius = thickness) and friction carry over, and colliders become fixed rapier
//! colliders. Rapier steps its own world; this adapter copies the particles back (f32 → f64).
//! Shear elements, bending hysteresis and air drag have no rapier counterpart and are left out.

use rapier3d::prelude::*;

use super::{Environment, Solver, StepStats};
use crate::hinge;
use crate::model::ClothModel;
use crate::state::ClothState;
use crate::Vec3;

pub struct RapierCloth {
    iterations: usize,
    world: Option<(PhysicsWorld, SoftBodyHandle)>,
}

impl RapierCloth {
    pub fn new(iterations: usize) -> Self {
        RapierCloth {
            iterations: iterations.max(1),
            world: None,
        }
    }
}

fn to_rapier(v: &Vec3) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

fn from_rapier(v: Vector) -> Vec3 {
    Vec3::new(v.x as f64, v.y as f64, v.z as f64)
}

fn build(
    model: &ClothModel,
    state: &ClothState,
    env: &Environment,
    iterations: usize,
) -> (PhysicsWorld, SoftBodyHandle) {
    let mut world = PhysicsWorld::new();
    world.gravity = to_rapier(&env.gravity);
    world.integration_parameters.num_solver_iterations = iterations;
    let m = &model.lumped_mass;
    let beta = model.material.damping;
    let edges: Vec<[u32; 2]> = (0..model.edges.len())
        .map(|i| [model.edges.a[i], model.edges.b[i]])
        .collect();
    let softness: Vec<(u32, SpringCoefficients<f32>)> = (0..model.edges.len())
        .map(|i| {
            let (a, b) = (model.edges.a[i] as usize, model.edges.b[i] as usize);
            let reduced = m[a] * m[b] / (m[a] + m[b]);
            let omega = (model.edges.stiffness[i] / reduced).sqrt();
            (
                i as u32,
                SpringCoefficients::new(
                    (omega / std::f64::consts::TAU) as f32,
                    (beta * omega / 2.0) as f32,
                ),
            )
        })
        .collect();
    // Dihedrals share one softness: the mean hinge frequency ω² = k Σ |∂θ/∂xᵢ|² / mᵢ.
    let mut bend = (0.0, 0usize);
    for (h, v) in model.hinges.v.iter().enumerate() {
        let p = v.map(|j| model.rest_positions[j as usize]);
        let (_, g) = hinge::angle_and_gradient(&p);
        let w: f64 = (0..4).map(|k| g[k].norm_squared() / m[v[k] as usize]).sum();
        bend.0 += (model.hinges.stiffness[h] * w).sqrt();
        bend.1 += 1;
    }
    let bend_omega = if bend.1 > 0 {
        bend.0 / bend.1 as f64
    } else {
        0.0
    };
    let mut material = SoftBodyMaterial::default();
    if bend_omega > 0.0 {
        material.bend_softness = SpringCoefficients::new(
            (bend_omega / std::f64::consts::TAU) as f32,
            (beta * bend_omega / 2.0).max(0.0) as f32,
        );
    }
    let pinned: Vec<u32> = (0..model.particle_count() as u32)
        .filter(|&i| model.pinned[i as usize])
        .collect();
    let mut builder = SoftBodyBuilder::new(state.positions.iter().map(to_rapier).collect())
        .masses(m.iter().map(|&m| m as f32).collect())
        .pinned_particles(pinned)
        .edges(edges)
        .dihedrals(model.hinges.v.clone())
        .surface(model.triangles.clone())
        .material(material)
        .particle_radius(model.material.thickness as f32)
        .surface_collider(
            ColliderBuilder::ball(model.material.thickness as f32)
                .friction(model.material.friction as f32)
                .density(0.0),
        )
        .linear_damping(0.0);
    builder.edge_softness = softness;
    let handle = world.insert_soft_body(builder);
    for c in env.colliders {
        // A mesh rapier refuses has no triangles: no surface to collide with.
        let Ok(shape) = crate::bodies::rapier_shape(&c.shape) else {
            continue;
        };
        world.insert(
            RigidBodyBuilder::fixed()
                .translation(to_rapier(&c.translation()))
                .rotation(to_rapier(&c.rotation())),
            shape.friction(c.friction.unwrap_or(model.material.friction) as f32),
        );
    }
    (world, handle)
}

impl Solver for RapierCloth {
    fn name(&self) -> &'static str {
        "rapier"
    }

    /// Not restorable: the cloth lives in rapier's own soft-body world.
    fn carried(&self) -> Option<super::Carried> {
        None
    }

    /// Rapier keeps the particles in its own world: a halved substep could not send it back.
    fn steps_from_the_state(&self) -> bool {
        false
    }

    fn step(
        &mut self,
        model: &ClothModel,
        state: &mut ClothState,
        env: &Environment,
        h: f64,
    ) -> StepStats {
        let iterations = self.iterations;
        let (world, handle) = self
            .world
            .get_or_insert_with(|| build(model, state, env, iterations));
        world.integration_parameters.dt = h as f32;
        world.step();
        let body = &world.soft_bodies[*handle];
        for i in 0..model.particle_count() {
            state.positions[i] = from_rapier(body.particle_position(i));
            state.velocities[i] = from_rapier(body.particle_velocity(i));
        }
        StepStats {
            substeps: 1,
            newton_iterations: iterations,
            linear_iterations: 0,
            contacts: 0,
            truncated_solves: 0,
        }
    }
}
