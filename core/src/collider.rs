//! Static colliders as parry shapes, and the contact pass every solver runs after its update.
//!
//! This file is the seam to parry (glam types, f32): everything else in weft is nalgebra f64.

use parry3d::bounding_volume::Aabb;
use parry3d::math::{Pose, Vector};
use parry3d::query::Ray;
use std::sync::Arc;

use parry3d::shape::{Ball, Capsule, Cuboid, Cylinder, HalfSpace, Segment, Shape};

use crate::Vec3;

/// A collider's geometry, in its own frame (cylinders and capsules along +Y).
#[derive(Clone, Debug, PartialEq)]
pub enum ColliderShape {
    /// Everything below the plane through the origin with this (unit) outward normal.
    Plane {
        normal: Vec3,
    },
    Box {
        half_extents: Vec3,
    },
    Sphere {
        radius: f64,
    },
    Cylinder {
        radius: f64,
        half_height: f64,
    },
    Capsule {
        radius: f64,
        half_height: f64,
    },
}

#[derive(Clone)]
/// A static collider: a shape placed at `translation` with rotation `rotation` (axis × angle, rad).
pub struct Collider {
    pub name: String,
    pub shape: ColliderShape,
    /// Coulomb friction against cloth; `None` takes the cloth material's.
    pub friction: Option<f64>,
    /// Extra distance kept off this surface, added to the cloth's own thickness, m.
    pub thickness: f64,
    translation: Vec3,
    rotation: Vec3,
    parry: Arc<dyn Shape>,
    pose: Pose,
    aabb: Aabb,
}

fn to_parry(v: &Vec3) -> Vector {
    glam::Vec3::from(v.cast::<f32>())
}

fn from_parry(v: Vector) -> Vec3 {
    nalgebra::Vector3::<f32>::from(v).cast::<f64>()
}

impl Collider {
    pub fn new(
        name: impl Into<String>,
        shape: ColliderShape,
        translation: Vec3,
        rotation: Vec3,
    ) -> Self {
        let parry: Arc<dyn Shape> = match &shape {
            ColliderShape::Plane { normal } => {
                Arc::new(HalfSpace::new(to_parry(&normal.normalize())))
            }
            ColliderShape::Box { half_extents } => Arc::new(Cuboid::new(to_parry(half_extents))),
            ColliderShape::Sphere { radius } => Arc::new(Ball::new(*radius as f32)),
            ColliderShape::Cylinder {
                radius,
                half_height,
            } => Arc::new(Cylinder::new(*half_height as f32, *radius as f32)),
            ColliderShape::Capsule {
                radius,
                half_height,
            } => Arc::new(Capsule::new_y(*half_height as f32, *radius as f32)),
        };
        let pose = Pose::new(to_parry(&translation), to_parry(&rotation));
        let aabb = parry.compute_aabb(&pose);
        Collider {
            name: name.into(),
            shape,
            friction: None,
            thickness: 0.0,
            translation,
            rotation,
            parry,
            pose,
            aabb,
        }
    }

    /// Where the shape's frame sits, m.
    pub fn translation(&self) -> Vec3 {
        self.translation
    }

    /// The shape frame's rotation as axis × angle, rad.
    pub fn rotation(&self) -> Vec3 {
        self.rotation
    }

    pub fn with_friction(mut self, friction: f64) -> Self {
        self.friction = Some(friction);
        self
    }

    /// Whether a point can be within `margin` of the surface (a bounding-box test, the broad phase).
    #[inline]
    pub fn may_touch(&self, p: &Vec3, margin: f64) -> bool {
        let m = margin as f32;
        let (lo, hi) = (self.aabb.mins, self.aabb.maxs);
        let (x, y, z) = (p.x as f32, p.y as f32, p.z as f32);
        x >= lo.x - m
            && x <= hi.x + m
            && y >= lo.y - m
            && y <= hi.y + m
            && z >= lo.z - m
            && z <= hi.z + m
    }

    /// Signed distance from the surface (negative inside) and the outward normal there.
    pub fn signed_distance(&self, p: &Vec3) -> (f64, Vec3) {
        let local = self.pose.inverse_transform_point(to_parry(p));
        let (proj, feature) = self.parry.project_local_point_and_get_feature(local);
        let offset = from_parry(local) - from_parry(proj.point);
        let d = offset.norm();
        let local_normal = if d > 1e-9 {
            if proj.is_inside {
                -offset / d
            } else {
                offset / d
            }
        } else {
            // On the surface: the feature's normal, else away from the shape's centre.
            self.parry
                .feature_normal_at_point(0, feature, proj.point)
                .map(from_parry)
                .unwrap_or_else(|| from_parry(local).try_normalize(1e-12).unwrap_or(Vec3::y()))
        };
        let normal = from_parry(self.pose.rotation * to_parry(&local_normal));
        (if proj.is_inside { -d } else { d }, normal)
    }
}

impl Collider {
    /// The point of segment `a b` nearest to (or deepest in) the shape, as the segment parameter
    /// t ∈ [0, 1], with its signed distance from the surface and the shape's outward normal there;
    /// `None` when the segment is farther than `prediction` from it.
    pub fn segment_contact(&self, a: &Vec3, b: &Vec3, prediction: f64) -> Option<(f64, f64, Vec3)> {
        let segment = Segment::new(to_parry(a), to_parry(b));
        let c = parry3d::query::contact(
            &Pose::IDENTITY,
            &segment,
            &self.pose,
            &*self.parry,
            prediction as f32,
        )
        .ok()??;
        let (p, ab) = (from_parry(c.point1), b - a);
        let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
        Some((t, c.dist as f64, from_parry(c.normal2)))
    }

    /// Where the straight path `from → to` first enters the shape, with the outward normal there.
    pub fn first_hit(&self, from: &Vec3, to: &Vec3) -> Option<(Vec3, Vec3)> {
        let ray = Ray::new(to_parry(from), to_parry(&(to - from)));
        let hit = self
            .parry
            .cast_ray_and_get_normal(&self.pose, &ray, 1.0, true)?;
        Some((
            from + (to - from) * hit.time_of_impact as f64,
            from_parry(hit.normal),
        ))
    }
}

/// The impacts a substep did not stop: a particle that ended inside a collider is put back `gap`
/// off the face its path entered (continuous, so it cannot pass a thin part or come out of the far
/// face; one that started inside goes out along the nearest normal), its velocity into the
/// surface is removed (impulse `j_n = m Δv_n`, no bounce) and its tangential velocity reduced by at
/// most `μ Δv_n` (Coulomb). Particles within the gap but outside are left to the contact springs
/// of `contact`. Returns the number of impacts.
pub fn resolve_contacts(
    colliders: &[Collider],
    previous: &[Vec3],
    positions: &mut [Vec3],
    velocities: &mut [Vec3],
    pinned: &[bool],
    cloth_thickness: f64,
    cloth_friction: f64,
) -> usize {
    let mut contacts = 0;
    for c in colliders {
        let gap = cloth_thickness + c.thickness;
        let mu = c.friction.unwrap_or(cloth_friction);
        for (((x, v), &pin), x0) in positions
            .iter_mut()
            .zip(velocities.iter_mut())
            .zip(pinned)
            .zip(previous)
        {
            if pin || !c.may_touch(x, gap) {
                continue;
            }
            let (d, mut n) = c.signed_distance(x);
            if d >= 0.0 {
                continue;
            }
            contacts += 1;
            match c.first_hit(x0, x) {
                Some((entry, normal)) if c.signed_distance(x0).0 >= 0.0 => {
                    // Onto the entered face's plane, keeping the motion along it (friction below
                    // decides how much of that survives).
                    n = normal;
                    *x += n * (gap - (*x - entry).dot(&n));
                }
                _ => *x += n * (gap - d),
            }
            let vn = v.dot(&n);
            if vn < 0.0 {
                let dvn = -vn;
                let mut vt = *v - n * vn;
                let st = vt.norm();
                vt = if st <= mu * dvn {
                    Vec3::zeros()
                } else {
                    vt * (1.0 - mu * dvn / st)
                };
                *v = vt;
            }
        }
    }
    contacts
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference scene's tabletop: top face at y = 0.9, rim radius 0.9.
    fn tabletop() -> Collider {
        Collider::new(
            "top",
            ColliderShape::Cylinder {
                radius: 0.9,
                half_height: 0.05,
            },
            Vec3::new(0.0, 0.85, 0.0),
            Vec3::zeros(),
        )
    }

    #[test]
    fn cylinder_distance_and_normal() {
        let c = tabletop();
        let (d, n) = c.signed_distance(&Vec3::new(0.1, 1.0, 0.2));
        assert!((d - 0.1).abs() < 1e-6 && (n - Vec3::y()).norm() < 1e-6);
        let (d, n) = c.signed_distance(&Vec3::new(0.0, 0.88, 0.0));
        assert!(
            (d + 0.02).abs() < 1e-6 && (n - Vec3::y()).norm() < 1e-6,
            "{d} {n:?}"
        );
        let (d, n) = c.signed_distance(&Vec3::new(1.0, 0.85, 0.0));
        assert!((d - 0.1).abs() < 1e-6 && (n - Vec3::x()).norm() < 1e-6);
        assert!(!c.may_touch(&Vec3::new(0.0, 1.0, 0.0), 0.01));
    }

    #[test]
    fn a_fast_particle_comes_back_on_the_side_it_came_from() {
        let plate = Collider::new(
            "plate",
            ColliderShape::Box {
                half_extents: Vec3::new(1.0, 0.0025, 1.0),
            },
            Vec3::zeros(),
            Vec3::zeros(),
        );
        let previous = [Vec3::new(0.0, 0.05, 0.0)];
        let mut x = vec![Vec3::new(0.0, -0.0024, 0.0)];
        let mut v = vec![Vec3::new(0.0, -20.0, 0.0)];
        resolve_contacts(&[plate], &previous, &mut x, &mut v, &[false], 0.001, 0.3);
        assert!((x[0].y - 0.0035).abs() < 1e-6, "{:?}", x[0]);
        assert!(v[0].y.abs() < 1e-9);
    }

    #[test]
    fn an_edge_across_the_rim_touches_it_between_its_ends() {
        let top = tabletop();
        let (a, b) = (Vec3::new(0.85, 0.902, 0.0), Vec3::new(0.902, 0.85, 0.0));
        let (t, d, n) = top.segment_contact(&a, &b, 0.002).unwrap();
        // The chord cuts the corner: its middle lies about 1.4 cm inside the rim.
        assert!((t - 0.5).abs() < 0.01 && d < -0.01, "{t} {d}");
        assert!(
            (n - Vec3::new(1.0, 1.0, 0.0).normalize()).norm() < 0.05,
            "{n:?}"
        );
        assert!(top
            .segment_contact(&Vec3::new(0.0, 1.0, 0.0), &Vec3::new(0.1, 1.0, 0.0), 0.002)
            .is_none());
    }

    #[test]
    fn contact_stops_and_holds_with_friction() {
        let floor = Collider::new(
            "floor",
            ColliderShape::Plane { normal: Vec3::y() },
            Vec3::zeros(),
            Vec3::zeros(),
        );
        let mut x = vec![Vec3::new(0.0, -0.01, 0.0)];
        let mut v = vec![Vec3::new(0.1, -1.0, 0.0)];
        assert_eq!(
            resolve_contacts(
                &[floor],
                &[Vec3::new(0.0, 0.0, 0.0)],
                &mut x,
                &mut v,
                &[false],
                0.002,
                0.5
            ),
            1
        );
        assert!((x[0].y - 0.002).abs() < 1e-6);
        assert_eq!(v[0], Vec3::zeros());
    }
}
