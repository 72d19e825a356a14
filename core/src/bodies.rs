//! Rigid bodies in a rapier3d world, stepped in lockstep with the cloth and coupled both ways.
//!
//! Each substep of length h:
//! 1. every body's collider is moved, for the cloth, to where the body will be at t + h if it
//!    keeps its velocity (x + v h, q ⊗ exp(ω h)); the cloth's contacts see that surface and its
//!    velocity (damping and friction act on the relative velocity);
//! 2. the cloth steps; the impulse its contacts gave each particle (by the contact law at the
//!    step's end, plus the continuous pass's impulses) is summed per body, J and the angular
//!    impulse about the body's centre of mass;
//! 3. −J (and the angular impulse) is applied to the body, and rapier steps the bodies by h,
//!    with gravity and their contacts with each other and the fixed world.
//!
//! The cloth gains exactly the momentum the bodies lose (Newton's third law, staggered by one
//! substep, as rapier couples its own soft bodies). A scene without bodies never builds the
//! rapier world.

use rapier3d::prelude::*;

use crate::collider::{Collider, ColliderShape};
use crate::contact::Reaction;
use crate::Vec3;

/// A rigid body of a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyDesc {
    pub name: String,
    pub shape: ColliderShape,
    pub translation: Vec3,
    /// Axis × angle, rad.
    pub rotation: Vec3,
    pub linear_velocity: Vec3,
    pub angular_velocity: Vec3,
    /// kg/m³.
    pub density: f64,
    /// Friction against other bodies (rapier) and against cloth (weft).
    pub friction: f64,
    pub restitution: f64,
    /// `false`: a fixed body (a floor, a table) that other bodies rest on.
    pub dynamic: bool,
}

/// The bodies' state in a checkpoint.
#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct BodiesCheckpoint {
    /// The rapier world, serialised by rapier (postcard).
    pub world: Vec<u8>,
    pub steps: usize,
    pub received: Vec<[f64; 3]>,
}

/// The bodies and their rapier world.
pub struct Bodies {
    world: PhysicsWorld,
    handles: Vec<RigidBodyHandle>,
    /// Keyframed colliders as kinematic rapier bodies (they push bodies too): (collider, body).
    kinematic: Vec<(usize, RigidBodyHandle)>,
    /// Index of each body's collider in the world's collider list.
    pub colliders: Vec<usize>,
    /// rapier steps taken (a counter: scenes without bodies take none).
    pub steps: usize,
    /// Impulse each body has received from the cloth so far, N·s.
    pub received: Vec<Vec3>,
}

fn to_rapier(v: &Vec3) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

fn from_rapier(v: Vector) -> Vec3 {
    Vec3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// The rapier collider of a shape; rapier refuses a mesh only where it has no triangles (or,
/// with topology checks, which weft does not ask for, a broken one), and says why.
pub(crate) fn rapier_shape(shape: &ColliderShape) -> Result<ColliderBuilder, String> {
    Ok(match shape {
        ColliderShape::Plane { normal } => {
            ColliderBuilder::new(SharedShape::halfspace(to_rapier(&normal.normalize())))
        }
        ColliderShape::Box { half_extents: e } => {
            ColliderBuilder::cuboid(e.x as f32, e.y as f32, e.z as f32)
        }
        ColliderShape::Sphere { radius } => ColliderBuilder::ball(*radius as f32),
        ColliderShape::Cylinder {
            radius,
            half_height,
        } => ColliderBuilder::cylinder(*half_height as f32, *radius as f32),
        ColliderShape::Capsule {
            radius,
            half_height,
        } => ColliderBuilder::capsule_y(*half_height as f32, *radius as f32),
        ColliderShape::Mesh {
            vertices,
            triangles,
        } => ColliderBuilder::trimesh(vertices.iter().map(to_rapier).collect(), triangles.clone())
            .map_err(|e| {
                format!(
                    "rapier refuses its mesh ({} vertices, {} triangles): {e}",
                    vertices.len(),
                    triangles.len()
                )
            })?,
    })
}

impl Bodies {
    /// Builds the rapier world: the bodies, and the scene's static colliders as fixed bodies so
    /// that bodies rest on them too. Appends one weft collider per body to `colliders`. A shape
    /// rapier cannot build is an error naming its body or collider.
    pub fn new(
        gravity: Vec3,
        descs: &[BodyDesc],
        colliders: &mut Vec<Collider>,
    ) -> Result<Self, String> {
        let mut world = PhysicsWorld::new();
        world.gravity = to_rapier(&gravity);
        let mut kinematic = Vec::new();
        for (i, c) in colliders.iter().enumerate() {
            let keyed = c.track.is_some();
            let body = if keyed {
                RigidBodyBuilder::kinematic_position_based()
            } else {
                RigidBodyBuilder::fixed()
            };
            let (h, _) = world.insert(
                body.translation(to_rapier(&c.translation()))
                    .rotation(to_rapier(&c.rotation())),
                rapier_shape(&c.shape)
                    .map_err(|e| format!("collider `{}`: {e}", c.name))?
                    .friction(c.friction.unwrap_or(0.5) as f32),
            );
            if keyed {
                kinematic.push((i, h));
            }
        }
        let mut handles = Vec::new();
        let mut indices = Vec::new();
        for (k, d) in descs.iter().enumerate() {
            let body = if d.dynamic {
                RigidBodyBuilder::dynamic()
            } else {
                RigidBodyBuilder::fixed()
            }
            .translation(to_rapier(&d.translation))
            .rotation(to_rapier(&d.rotation))
            .linvel(to_rapier(&d.linear_velocity))
            .angvel(to_rapier(&d.angular_velocity))
            .ccd_enabled(true)
            .can_sleep(false);
            let (h, _) = world.insert(
                body,
                rapier_shape(&d.shape)
                    .map_err(|e| format!("body `{}`: {e}", d.name))?
                    .density(d.density as f32)
                    .friction(d.friction as f32)
                    .restitution(d.restitution as f32),
            );
            handles.push(h);
            let mut c = Collider::new(&d.name, d.shape.clone(), d.translation, d.rotation);
            c.friction = Some(d.friction);
            c.body = Some(k);
            colliders.push(c);
            indices.push(colliders.len() - 1);
        }
        Ok(Bodies {
            world,
            handles,
            kinematic,
            received: vec![Vec3::zeros(); indices.len()],
            colliders: indices,
            steps: 0,
        })
    }

    pub fn len(&self) -> usize {
        self.handles.len()
    }

    /// The rapier world and the counters, for a checkpoint (rapier's own serialisation: every
    /// body, contact manifold and warm-start impulse, so the next step is the same bits).
    pub fn checkpoint(&self) -> Result<BodiesCheckpoint, String> {
        Ok(BodiesCheckpoint {
            world: postcard::to_stdvec(&self.world)
                .map_err(|e| format!("cannot serialise the rigid bodies: {e}"))?,
            steps: self.steps,
            received: self.received.iter().map(|&v| v.into()).collect(),
        })
    }

    /// Puts back what `checkpoint` gave; the scene must have built the same bodies.
    pub fn restore(&mut self, c: BodiesCheckpoint) -> Result<(), String> {
        let world: PhysicsWorld = postcard::from_bytes(&c.world)
            .map_err(|e| format!("the checkpoint's rigid bodies do not read: {e}"))?;
        if c.received.len() != self.received.len() || world.bodies.len() != self.world.bodies.len()
        {
            return Err("the checkpoint's rigid bodies are not this scene's".into());
        }
        self.world = world;
        self.steps = c.steps;
        self.received = c.received.into_iter().map(Vec3::from).collect();
        Ok(())
    }

    pub fn is_empty(&self) -> bool {
        self.handles.is_empty()
    }

    /// Body `k`'s translation and rotation (axis × angle) now.
    pub fn pose(&self, k: usize) -> (Vec3, Vec3) {
        let b = &self.world.bodies[self.handles[k]];
        (
            from_rapier(b.translation()),
            from_rapier(b.rotation().to_scaled_axis()),
        )
    }

    /// Body `k`'s linear and angular velocity.
    pub fn velocity(&self, k: usize) -> (Vec3, Vec3) {
        let b = &self.world.bodies[self.handles[k]];
        (from_rapier(b.linvel()), from_rapier(b.angvel()))
    }

    /// The bodies' names, in order.
    pub fn names(&self, colliders: &[Collider]) -> Vec<String> {
        self.colliders
            .iter()
            .map(|&c| colliders[c].name.clone())
            .collect()
    }

    /// Body `k`'s centre of mass, world frame.
    pub fn centre_of_mass(&self, k: usize) -> Vec3 {
        from_rapier(self.world.bodies[self.handles[k]].center_of_mass())
    }

    pub fn mass(&self, k: usize) -> f64 {
        self.world.bodies[self.handles[k]].mass() as f64
    }

    /// Puts each body's collider where the body will be after `h` at its present velocity.
    pub fn predict(&self, colliders: &mut [Collider], h: f64) {
        for (k, &c) in self.colliders.iter().enumerate() {
            let b = &self.world.bodies[self.handles[k]];
            let (x, v, w) = (
                from_rapier(b.translation()),
                from_rapier(b.linvel()),
                from_rapier(b.angvel()),
            );
            let q = nalgebra::UnitQuaternion::from_scaled_axis(from_rapier(
                b.rotation().to_scaled_axis(),
            ));
            let q1 = nalgebra::UnitQuaternion::from_scaled_axis(w * h) * q;
            colliders[c].move_to(x + v * h, q1.scaled_axis(), h);
        }
    }

    /// Applies what the cloth pushed onto the bodies (`reactions`, per world collider, angular
    /// impulses about each collider's origin) and steps the bodies by `h`.
    pub fn step(&mut self, colliders: &[Collider], reactions: &[Reaction], h: f64) {
        for (k, &c) in self.colliders.iter().enumerate() {
            let r = reactions[c];
            let b = &mut self.world.bodies[self.handles[k]];
            if !b.is_dynamic() {
                continue;
            }
            self.received[k] += r.impulse;
            // About the centre of mass: L_c = L_o − (c − o) × J.
            let arm = from_rapier(b.center_of_mass()) - colliders[c].translation();
            let angular = r.angular_impulse - arm.cross(&r.impulse);
            b.apply_impulse(to_rapier(&r.impulse), true);
            b.apply_torque_impulse(to_rapier(&angular), true);
        }
        for &(c, handle) in &self.kinematic {
            let pose = Pose::new(
                to_rapier(&colliders[c].translation()),
                to_rapier(&colliders[c].rotation()),
            );
            self.world.bodies[handle].set_next_kinematic_position(pose);
        }
        self.world.integration_parameters.dt = h as f32;
        self.world.step();
        self.steps += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A body whose mesh rapier refuses (no triangles) is an error that names it, not a body
    /// of zero size; the world is left as it was.
    #[test]
    fn a_body_rapier_cannot_build_is_an_error_naming_it() {
        let empty = ColliderShape::Mesh {
            vertices: vec![Vec3::zeros(), Vec3::x(), Vec3::y()],
            triangles: Vec::new(),
        };
        let desc = BodyDesc {
            name: "crate".into(),
            shape: empty,
            translation: Vec3::zeros(),
            rotation: Vec3::zeros(),
            linear_velocity: Vec3::zeros(),
            angular_velocity: Vec3::zeros(),
            density: 500.0,
            friction: 0.5,
            restitution: 0.0,
            dynamic: true,
        };
        let mut world =
            crate::World::new(Vec3::new(0.0, -9.81, 0.0), Vec::new(), Default::default());
        let err = world.add_bodies(&[desc]).unwrap_err();
        assert!(
            err.starts_with("body `crate`: rapier refuses its mesh"),
            "{err}"
        );
        assert!(err.contains("0 triangles"), "{err}");
        assert!(world.colliders.is_empty());
    }
}
