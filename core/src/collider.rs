//! Colliders as parry shapes (static, keyframed, driven by a rapier rigid body, or a triangle mesh
//! that deforms over time, as a character's body does), and the continuous contact pass every
//! solver runs after its update.
//!
//! This file is the seam to parry (glam types, f32): everything else in weft is nalgebra f64.

use nalgebra::UnitQuaternion;
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::math::{Pose, Vector};
use parry3d::query::{PointQueryWithLocation, Ray};
use std::sync::Arc;

use parry3d::shape::{
    Ball, Capsule, Cuboid, Cylinder, HalfSpace, Segment, Shape, TriMesh, TriMeshFlags,
};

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
    /// A triangle mesh (from an OBJ or glTF): closed, or a surface the cloth meets from the side
    /// its triangles face (counter-clockwise); behind a face counts as inside.
    Mesh {
        vertices: Vec<Vec3>,
        triangles: Vec<[u32; 3]>,
    },
}

/// A keyframe of a kinematic collider: where it is at `time` (s), rotation as axis × angle (rad).
#[derive(Clone, Debug, PartialEq)]
pub struct Key {
    pub time: f64,
    pub translation: Vec3,
    pub rotation: Vec3,
}

/// Keyframes, linear in translation and spherical-linear in rotation between them, held before the
/// first and after the last.
#[derive(Clone, Debug, PartialEq)]
pub struct Track {
    pub keys: Vec<Key>,
}

impl Track {
    /// Translation and rotation (axis × angle) at time `t`.
    pub fn pose_at(&self, t: f64) -> (Vec3, Vec3) {
        let (a, b, s) = bracket(&self.keys, |k| k.time, t);
        let (a, b) = (&self.keys[a], &self.keys[b]);
        if std::ptr::eq(a, b) {
            return (a.translation, a.rotation);
        }
        let (qa, qb) = (
            UnitQuaternion::from_scaled_axis(a.rotation),
            UnitQuaternion::from_scaled_axis(b.rotation),
        );
        let q = qa.try_slerp(&qb, s, 1e-9).unwrap_or(qa);
        (a.translation.lerp(&b.translation, s), q.scaled_axis())
    }
}

/// The two of `keys` (in increasing `time`) around `t`, and how far from the first to the second
/// it lies (0..=1); before the first key and after the last, that key twice (held).
pub fn bracket<K>(keys: &[K], time: impl Fn(&K) -> f64, t: f64) -> (usize, usize, f64) {
    let after = keys.partition_point(|k| time(k) <= t);
    if after == 0 {
        return (0, 0, 0.0);
    }
    if after == keys.len() {
        return (after - 1, after - 1, 0.0);
    }
    let (ta, tb) = (time(&keys[after - 1]), time(&keys[after]));
    (after - 1, after, ((t - ta) / (tb - ta)).clamp(0.0, 1.0))
}

/// A mesh collider's vertices over time (a vertex cache over its mesh, in its own frame): one
/// frame of positions per time (s, increasing), linear between them, held outside them.
#[derive(Clone, Debug, PartialEq)]
pub struct VertexAnimation {
    pub times: Vec<f64>,
    pub frames: Vec<Vec<Vec3>>,
}

impl VertexAnimation {
    /// The vertices at time `t`, into `out`.
    pub fn at(&self, t: f64, out: &mut Vec<Vec3>) {
        let (a, b, s) = bracket(&self.times, |t| *t, t);
        out.clear();
        out.extend(
            self.frames[a]
                .iter()
                .zip(&self.frames[b])
                .map(|(p, q)| p.lerp(q, s)),
        );
    }
}

/// Where a deforming mesh is: its vertices now and at the substep's start (in the collider's
/// frame), the times of both, and the shape it had then.
#[derive(Clone)]
struct Deformation {
    animation: Arc<VertexAnimation>,
    triangles: Vec<[u32; 3]>,
    previous: Vec<Vec3>,
    current: Vec<Vec3>,
    times: (f64, f64),
    previous_parry: Arc<dyn Shape>,
}

/// A collider's pose and motion, exactly (see `Collider::motion`).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ColliderMotion {
    pub translation: [f64; 3],
    pub rotation: [f64; 3],
    /// The pose at the substep's start as parry holds it: translation and quaternion (x, y, z, w).
    pub previous: ([f32; 3], [f32; 4]),
    pub linear_velocity: [f64; 3],
    pub angular_velocity: [f64; 3],
    /// A deforming mesh's times at the substep's start and end (its vertices follow from them).
    /// Always written: checkpoints are not self-describing.
    pub deformation_times: Option<(f64, f64)>,
}

/// A collider: a shape placed at `translation` with rotation `rotation` (axis × angle, rad). One
/// that moves (a keyframed `track`, or a rigid `body`) also knows where it was at the start of
/// the substep and its velocity, so contact acts on the cloth's velocity relative to its surface
/// and the continuous pass follows the motion of both.
#[derive(Clone)]
pub struct Collider {
    pub name: String,
    pub shape: ColliderShape,
    /// Coulomb friction against cloth; `None` takes the cloth material's.
    pub friction: Option<f64>,
    /// Extra distance kept off this surface, added to the cloth's own thickness, m.
    pub thickness: f64,
    /// Keyframes, for a kinematic collider.
    pub track: Option<Track>,
    /// The rigid body (index into the world's bodies) this collider is the surface of.
    pub body: Option<usize>,
    translation: Vec3,
    rotation: Vec3,
    parry: Arc<dyn Shape>,
    pose: Pose,
    previous_pose: Pose,
    /// Bounds of the shape over the substep's motion.
    aabb: Aabb,
    linear_velocity: Vec3,
    angular_velocity: Vec3,
    /// The step of the last `move_to`, s.
    last_step: f64,
    /// A mesh's edges, each once (for the edge–edge pass of a moving mesh).
    mesh_edges: Vec<[u32; 2]>,
    deformation: Option<Box<Deformation>>,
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
            ColliderShape::Mesh {
                vertices,
                triangles,
            } => triangle_mesh(vertices, triangles),
        };
        let pose = Pose::new(to_parry(&translation), to_parry(&rotation));
        let aabb = parry.compute_aabb(&pose);
        let mesh_edges = match &shape {
            ColliderShape::Mesh { triangles, .. } => unique_edges(triangles),
            _ => Vec::new(),
        };
        Collider {
            name: name.into(),
            shape,
            friction: None,
            thickness: 0.0,
            track: None,
            body: None,
            translation,
            rotation,
            parry,
            pose,
            previous_pose: pose,
            aabb,
            linear_velocity: Vec3::zeros(),
            angular_velocity: Vec3::zeros(),
            last_step: 0.0,
            mesh_edges,
            deformation: None,
        }
    }

    /// A mesh collider whose vertices follow `animation` (in the collider's frame, placed by
    /// its translation and rotation); it starts as the animation is at time `t`. An animation
    /// of another vertex count than the mesh, or on another shape, is refused.
    pub fn with_animation(mut self, animation: VertexAnimation, t: f64) -> Result<Self, String> {
        let ColliderShape::Mesh {
            vertices,
            triangles,
        } = &self.shape
        else {
            return Err(format!("collider `{}`: only a mesh can deform", self.name));
        };
        if animation.frames.is_empty() || animation.frames.len() != animation.times.len() {
            return Err(format!(
                "collider `{}`: an animation needs a time per frame",
                self.name
            ));
        }
        if let Some(f) = animation.frames.iter().find(|f| f.len() != vertices.len()) {
            return Err(format!(
                "collider `{}`: its animation moves {} vertices, its mesh has {}",
                self.name,
                f.len(),
                vertices.len()
            ));
        }
        let mut current = Vec::new();
        animation.at(t, &mut current);
        let triangles = triangles.clone();
        self.parry = triangle_mesh(&current, &triangles);
        self.aabb = self.parry.compute_aabb(&self.pose);
        self.deformation = Some(Box::new(Deformation {
            animation: Arc::new(animation),
            triangles,
            previous: current.clone(),
            current,
            times: (t, t),
            previous_parry: self.parry.clone(),
        }));
        Ok(self)
    }

    /// Whether the collider's vertices follow an animation.
    pub fn deforms(&self) -> bool {
        self.deformation.is_some()
    }

    /// Moves a deforming mesh's vertices to where its animation has them at `t1`, a step of
    /// `h` after the last: the shape it had becomes the step's start.
    pub fn deform_to(&mut self, t1: f64, h: f64) {
        let Some(d) = self.deformation.as_deref_mut() else {
            return;
        };
        std::mem::swap(&mut d.previous, &mut d.current);
        d.animation.at(t1, &mut d.current);
        d.times = (t1 - h, t1);
        d.previous_parry =
            std::mem::replace(&mut self.parry, triangle_mesh(&d.current, &d.triangles));
        self.aabb = d
            .previous_parry
            .compute_aabb(&self.pose)
            .merged(&self.parry.compute_aabb(&self.pose));
    }

    /// A moving mesh's edges in world coordinates at the step's start and now (each edge
    /// once); `None` for other shapes and for a mesh that stands still.
    fn moving_edges(&self) -> Option<Vec<([Vec3; 2], [Vec3; 2])>> {
        if self.mesh_edges.is_empty() || !self.moves() {
            return None;
        }
        let (start, now) = (self.mesh_vertices(true)?, self.mesh_vertices(false)?);
        let place = |local: &Vec3, start: bool| {
            if start && self.previous_pose != self.pose {
                from_parry(self.previous_pose.transform_point(to_parry(local)))
            } else {
                self.translation + UnitQuaternion::from_scaled_axis(self.rotation) * local
            }
        };
        Some(
            self.mesh_edges
                .iter()
                .map(|&[a, b]| {
                    let (a, b) = (a as usize, b as usize);
                    (
                        [place(&start[a], true), place(&start[b], true)],
                        [place(&now[a], false), place(&now[b], false)],
                    )
                })
                .collect(),
        )
    }

    /// The length of the step the collider last moved over, s (0 before it moved).
    fn step_time(&self) -> f64 {
        match &self.deformation {
            Some(d) => d.times.1 - d.times.0,
            None => self.last_step,
        }
    }

    /// The animation a deforming mesh follows.
    pub fn animation(&self) -> Option<&VertexAnimation> {
        self.deformation.as_ref().map(|d| &*d.animation)
    }

    /// Where on a mesh collider's surface `p` is nearest, now: the triangle, the barycentric
    /// weights of the nearest point, and `p`'s offset from it in the triangle's own frame
    /// (along its first edge, its normal, and their cross product), which `surface_point`
    /// rebuilds as the surface moves. `None` for other shapes.
    pub fn nearest_on_surface(&self, p: &Vec3) -> Option<(usize, [f64; 3], Vec3)> {
        let vertices = self.mesh_vertices(false)?;
        let mesh = self.parry.as_trimesh()?;
        let (_, (triangle, _)) = mesh.project_local_point_and_get_location(
            self.pose.inverse_transform_point(to_parry(p)),
            false,
        );
        let [a, b, c] = *self.triangles()?.get(triangle as usize)?;
        let (a, b, c) = (
            &vertices[a as usize],
            &vertices[b as usize],
            &vertices[c as usize],
        );
        // In f64 from here: parry found the triangle, the point on it is ours.
        let local =
            UnitQuaternion::from_scaled_axis(self.rotation).inverse() * (p - self.translation);
        let w = barycentric(&local, a, b, c);
        let (t, n, s) = triangle_frame(a, b, c)?;
        let d = local - (a * w[0] + b * w[1] + c * w[2]);
        Some((
            triangle as usize,
            w,
            Vec3::new(d.dot(&t), d.dot(&n), d.dot(&s)),
        ))
    }

    /// The point at `offset` (in the triangle's frame) from the surface point with barycentric
    /// weights `w` of `triangle` (see `nearest_on_surface`), in world coordinates, where the
    /// surface was at the step's start (`start`) or is now.
    pub fn surface_point(&self, triangle: usize, w: [f64; 3], offset: Vec3, start: bool) -> Vec3 {
        let (Some(vertices), Some(triangles)) = (self.mesh_vertices(start), self.triangles())
        else {
            return self.translation;
        };
        let [a, b, c] = triangles[triangle];
        let (a, b, c) = (
            &vertices[a as usize],
            &vertices[b as usize],
            &vertices[c as usize],
        );
        let (t, n, s) = triangle_frame(a, b, c).unwrap_or((Vec3::x(), Vec3::y(), Vec3::z()));
        let local = a * w[0] + b * w[1] + c * w[2] + t * offset.x + n * offset.y + s * offset.z;
        if start && self.previous_pose != self.pose {
            // A rigid motion's start is known as parry holds it (f32).
            return from_parry(self.previous_pose.transform_point(to_parry(&local)));
        }
        self.translation + UnitQuaternion::from_scaled_axis(self.rotation) * local
    }

    /// A mesh collider's vertices (in its frame) at the step's start or now.
    fn mesh_vertices(&self, start: bool) -> Option<&[Vec3]> {
        match (&self.deformation, &self.shape) {
            (Some(d), _) => Some(if start { &d.previous } else { &d.current }),
            (None, ColliderShape::Mesh { vertices, .. }) => Some(vertices),
            _ => None,
        }
    }

    fn triangles(&self) -> Option<&[[u32; 3]]> {
        match &self.shape {
            ColliderShape::Mesh { triangles, .. } => Some(triangles),
            _ => None,
        }
    }

    /// Whether the collider moves (keyframed, a rigid body, or deforming).
    pub fn moves(&self) -> bool {
        self.track.is_some() || self.body.is_some() || self.deformation.is_some()
    }

    /// Moves the collider to `translation` and `rotation` (axis × angle) over a step of `h`
    /// seconds: the pose it had becomes the step's start, and its velocity that of the motion
    /// (v = Δx / h, ω = axis-angle of q₁ q₀⁻¹ / h).
    pub fn move_to(&mut self, translation: Vec3, rotation: Vec3, h: f64) {
        let q0 = UnitQuaternion::from_scaled_axis(self.rotation);
        let q1 = UnitQuaternion::from_scaled_axis(rotation);
        self.linear_velocity = (translation - self.translation) / h;
        self.angular_velocity = (q1 * q0.inverse()).scaled_axis() / h;
        self.last_step = h;
        self.previous_pose = self.pose;
        self.translation = translation;
        self.rotation = rotation;
        self.pose = Pose::new(to_parry(&translation), to_parry(&rotation));
        self.aabb = self
            .parry
            .compute_aabb(&self.previous_pose)
            .merged(&self.parry.compute_aabb(&self.pose));
    }

    /// Where the collider is and how it moves, for a checkpoint.
    pub fn motion(&self) -> ColliderMotion {
        let pose = |p: &Pose| {
            let (t, q) = (p.translation, p.rotation);
            ([t.x, t.y, t.z], [q.x, q.y, q.z, q.w])
        };
        ColliderMotion {
            translation: self.translation.into(),
            rotation: self.rotation.into(),
            previous: pose(&self.previous_pose),
            linear_velocity: self.linear_velocity.into(),
            angular_velocity: self.angular_velocity.into(),
            deformation_times: self.deformation.as_ref().map(|d| d.times),
        }
    }

    /// Puts back what `motion` gave (the bounds follow from the two poses).
    pub fn set_motion(&mut self, m: &ColliderMotion) {
        self.translation = Vec3::from(m.translation);
        self.rotation = Vec3::from(m.rotation);
        self.linear_velocity = Vec3::from(m.linear_velocity);
        self.angular_velocity = Vec3::from(m.angular_velocity);
        self.pose = Pose::new(to_parry(&self.translation), to_parry(&self.rotation));
        let (t, q) = m.previous;
        self.previous_pose = Pose::from_parts(
            glam::Vec3::from(t),
            glam::Quat::from_xyzw(q[0], q[1], q[2], q[3]),
        );
        self.aabb = self
            .parry
            .compute_aabb(&self.previous_pose)
            .merged(&self.parry.compute_aabb(&self.pose));
        if let (Some(d), Some((t0, t1))) = (self.deformation.as_deref_mut(), m.deformation_times) {
            d.animation.at(t0, &mut d.previous);
            d.animation.at(t1, &mut d.current);
            d.times = (t0, t1);
            d.previous_parry = triangle_mesh(&d.previous, &d.triangles);
            self.parry = triangle_mesh(&d.current, &d.triangles);
            self.aabb = d
                .previous_parry
                .compute_aabb(&self.pose)
                .merged(&self.parry.compute_aabb(&self.pose));
        }
    }

    /// Velocity of the collider's surface at world point `p`: v + ω × (p − x) for a rigid one
    /// (zero for one that has never moved); for a deforming mesh, its vertices' velocities
    /// over the step interpolated at the nearest point of its surface (barycentric).
    #[inline]
    pub fn velocity_at(&self, p: &Vec3) -> Vec3 {
        match &self.deformation {
            None => self.linear_velocity + self.angular_velocity.cross(&(p - self.translation)),
            Some(d) => {
                let h = d.times.1 - d.times.0;
                if h <= 0.0 {
                    return Vec3::zeros();
                }
                let local = from_parry(self.pose.inverse_transform_point(to_parry(p)));
                let u = self.surface_displacement(
                    &self.parry,
                    &d.current,
                    &d.previous,
                    &d.current,
                    &local,
                );
                from_parry(self.pose.rotation * to_parry(&(u / h)))
            }
        }
    }

    /// How the surface point of `shape` nearest `local` (in the collider's frame) moved from
    /// `from` to `to` (the vertices at the step's two ends), interpolated over its triangle;
    /// `shape` is the mesh at `from` or at `to`, whose vertices `at` are.
    fn surface_displacement(
        &self,
        shape: &Arc<dyn Shape>,
        at: &[Vec3],
        from: &[Vec3],
        to: &[Vec3],
        local: &Vec3,
    ) -> Vec3 {
        let (Some(mesh), Some(d)) = (shape.as_trimesh(), self.deformation.as_deref()) else {
            return Vec3::zeros();
        };
        let (proj, (triangle, _)) =
            mesh.project_local_point_and_get_location(to_parry(local), false);
        let Some(&[a, b, c]) = d.triangles.get(triangle as usize) else {
            return Vec3::zeros();
        };
        let (a, b, c) = (a as usize, b as usize, c as usize);
        let w = barycentric(&from_parry(proj.point), &at[a], &at[b], &at[c]);
        (to[a] - from[a]) * w[0] + (to[b] - from[b]) * w[1] + (to[c] - from[c]) * w[2]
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

    /// Whether anything in the box `lo`–`hi` can come within `margin` of the shape (the broad
    /// phase: a collider the cloth cannot reach costs one test a substep).
    pub fn may_reach(&self, lo: &Vec3, hi: &Vec3, margin: f64) -> bool {
        let m = margin as f32;
        let (a, b) = (self.aabb.mins, self.aabb.maxs);
        (0..3).all(|k| hi[k] as f32 >= a[k] - m && lo[k] as f32 <= b[k] + m)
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
        self.signed_distance_in(&*self.parry, &self.pose, p)
    }

    /// `signed_distance` from `shape` at `pose`.
    fn signed_distance_in(&self, shape: &dyn Shape, pose: &Pose, p: &Vec3) -> (f64, Vec3) {
        let local = pose.inverse_transform_point(to_parry(p));
        let (proj, feature) = shape.project_local_point_and_get_feature(local);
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
            shape
                .feature_normal_at_point(0, feature, proj.point)
                .map(from_parry)
                .unwrap_or_else(|| from_parry(local).try_normalize(1e-12).unwrap_or(Vec3::y()))
        };
        let normal = from_parry(pose.rotation * to_parry(&local_normal));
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

    /// The path `from → to` in the shape's own frame: `from` against the shape where it was at
    /// the step's start, `to` against where it is. For a deforming mesh, `from` is carried by
    /// the motion of the surface point nearest it (the surface's local motion over the step,
    /// as a rigid collider's frame carries a point), so a fast limb meets the cloth it sweeps.
    fn path_in_frame(&self, from: &Vec3, to: &Vec3) -> (Vector, Vector) {
        let mut a = self.previous_pose.inverse_transform_point(to_parry(from));
        let b = self.pose.inverse_transform_point(to_parry(to));
        if let Some(d) = &self.deformation {
            let u = self.surface_displacement(
                &d.previous_parry,
                &d.previous,
                &d.previous,
                &d.current,
                &from_parry(a),
            );
            a += to_parry(&u);
        }
        (a, b)
    }

    /// Where the straight path `from → to` first enters the shape, with the outward normal there.
    /// For a moving collider the path is taken in the shape's own frame (`from` against where
    /// it was at the step's start, `to` against where it is), so a particle cannot slip through
    /// a fast or thin collider; the point returned is on the shape where it is now.
    pub fn first_hit(&self, from: &Vec3, to: &Vec3) -> Option<(Vec3, Vec3)> {
        let (a, b) = self.path_in_frame(from, to);
        let ray = Ray::new(a, b - a);
        let hit = self.parry.cast_local_ray_and_get_normal(&ray, 1.0, true)?;
        let local = a + (b - a) * hit.time_of_impact;
        Some((
            from_parry(self.pose.transform_point(local)),
            from_parry(self.pose.rotation * hit.normal),
        ))
    }
}

/// The impacts a substep did not stop: a particle that ended inside a collider is put back `gap`
/// off the face its path entered (continuous, so it cannot pass a thin part or come out of the far
/// face; one that started inside goes out along the nearest normal), its velocity into the
/// surface is removed (impulse `j_n = m Δv_n`, no bounce) and its tangential velocity reduced by at
/// most `μ Δv_n` (Coulomb). Particles within the gap but outside are left to the contact springs
/// of `contact`. Returns the number of impacts.
#[allow(clippy::too_many_arguments)]
pub fn resolve_contacts(
    colliders: &[Collider],
    previous: &[Vec3],
    positions: &mut [Vec3],
    velocities: &mut [Vec3],
    pinned: &[bool],
    masses: &[f64],
    cloth_thickness: f64,
    cloth_friction: f64,
    mut reactions: Option<&mut [crate::contact::Reaction]>,
) -> usize {
    let mut contacts = 0;
    if colliders.is_empty() {
        return 0;
    }
    let (lo, hi) = bounds(previous.iter().chain(positions.iter()));
    for (ci, c) in colliders.iter().enumerate() {
        let gap = cloth_thickness + c.thickness;
        if !c.may_reach(&lo, &hi, gap) {
            continue;
        }
        let mu = c.friction.unwrap_or(cloth_friction);
        for (i, (((x, v), &pin), x0)) in positions
            .iter_mut()
            .zip(velocities.iter_mut())
            .zip(pinned)
            .zip(previous)
            .enumerate()
        {
            if pin || !c.may_cross(x0, x, gap) {
                continue;
            }
            let (d, mut n) = c.signed_distance(x);
            let hit = if d < 0.0 {
                match c.first_hit(x0, x) {
                    Some(hit) if c.was_outside(x0) => Some(hit),
                    _ => None,
                }
            } else {
                // Ended outside: did it pass through on the way?
                match c.crossed(x0, x, d) {
                    Some(hit) => Some(hit),
                    None => continue,
                }
            };
            contacts += 1;
            match hit {
                Some((entry, normal)) => {
                    // Onto the entered face's plane, keeping the motion along it (friction below
                    // decides how much of that survives).
                    n = normal;
                    *x += n * (gap - (*x - entry).dot(&n));
                }
                None => *x += n * (gap - d),
            }
            // Velocity relative to the surface: no approach, tangential slip reduced (Coulomb).
            let vs = c.velocity_at(x);
            let u = *v - vs;
            let un = u.dot(&n);
            if un < 0.0 {
                let mut ut = u - n * un;
                let st = ut.norm();
                ut = if st <= mu * -un {
                    Vec3::zeros()
                } else {
                    ut * (1.0 + mu * un / st)
                };
                let before = *v;
                *v = vs + ut;
                if let Some(r) = reactions.as_deref_mut() {
                    let j = (*v - before) * masses[i];
                    r[ci].impulse -= j;
                    r[ci].angular_impulse -= (*x - c.translation).cross(&j);
                }
            }
        }
    }
    contacts
}

/// Edge–edge impacts of a substep between the cloth's edges and the edges of moving mesh
/// colliders (a limb thinner than the cloth's triangles passes between its vertices, where
/// `resolve_contacts` sees nothing). Both edges move linearly over the substep; they meet where
/// their four points are coplanar and the segments cross (the cubic of Provot 1997, solved as
/// in Bridson, Fedkiw & Anderson 2002). At the first such time the cloth edge's side of the
/// collider edge is known, and the cloth edge's ends are pushed along the pair's normal until
/// its crossing point ends `gap` on that side (weighted by the crossing's position, pinned ends
/// held), their velocity into the collider's edge removed; a body collider takes the opposite
/// impulse in `reactions`. Returns the number of impacts.
#[allow(clippy::too_many_arguments)]
pub fn resolve_edge_impacts(
    colliders: &[Collider],
    edges: (&[u32], &[u32]),
    previous: &[Vec3],
    positions: &mut [Vec3],
    velocities: &mut [Vec3],
    pinned: &[bool],
    masses: &[f64],
    cloth_thickness: f64,
    mut reactions: Option<&mut [crate::contact::Reaction]>,
) -> usize {
    let mut impacts = 0;
    let (lo, hi) = bounds(previous.iter().chain(positions.iter()));
    for (ci, c) in colliders.iter().enumerate().filter(|(_, c)| c.moves()) {
        let gap = cloth_thickness + c.thickness;
        let Some(moving) = c.moving_edges() else {
            continue;
        };
        if !c.may_reach(&lo, &hi, gap) {
            continue;
        }
        // Broad phase: the collider's swept edge boxes, sorted by their low x.
        let mut boxes: Vec<(Vec3, Vec3, usize)> = moving
            .iter()
            .enumerate()
            .map(|(k, (s, e))| {
                let (l, h) = bounds([s[0], s[1], e[0], e[1]].iter());
                (l.add_scalar(-gap), h.add_scalar(gap), k)
            })
            .collect();
        boxes.sort_by(|a, b| a.0.x.total_cmp(&b.0.x));
        let widest = boxes.iter().map(|b| b.1.x - b.0.x).fold(0.0, f64::max);
        for (&i, &j) in edges.0.iter().zip(edges.1) {
            let (i, j) = (i as usize, j as usize);
            if pinned[i] && pinned[j] {
                continue;
            }
            let (l, h) = bounds([previous[i], previous[j], positions[i], positions[j]].iter());
            let first = boxes.partition_point(|b| b.0.x < l.x - widest);
            for b in &boxes[first..] {
                if b.0.x > h.x {
                    break;
                }
                if (0..3).any(|k| b.0[k] > h[k] || b.1[k] < l[k]) {
                    continue;
                }
                let (s, e) = &moving[b.2];
                let cloth = ([previous[i], previous[j]], [positions[i], positions[j]]);
                let Some((u, w, n)) = edge_impact(&cloth, &(*s, *e)) else {
                    continue;
                };
                // Where the crossing points are at the end, and how far short of `gap`.
                let p = positions[i].lerp(&positions[j], u);
                let q = e[0].lerp(&e[1], w);
                let short = gap - (p - q).dot(&n);
                if short <= 0.0 {
                    continue;
                }
                let weights = [
                    if pinned[i] { 0.0 } else { 1.0 - u },
                    if pinned[j] { 0.0 } else { u },
                ];
                let norm = weights[0] * weights[0] + weights[1] * weights[1];
                if norm <= 1e-12 {
                    continue;
                }
                // The collider edge's velocity at the crossing.
                let vq = ((e[0] - s[0]).lerp(&(e[1] - s[1]), w)) / c.step_time().max(1e-12);
                for (k, &wk) in [i, j].iter().zip(&weights) {
                    if wk == 0.0 {
                        continue;
                    }
                    positions[*k] += n * (short * wk / norm);
                    let un = (velocities[*k] - vq).dot(&n);
                    if un < 0.0 {
                        velocities[*k] -= n * un;
                        // What the cloth took, the collider gives (a body feels it).
                        if let Some(r) = reactions.as_deref_mut() {
                            let j = n * (-un * masses[*k]);
                            r[ci].impulse -= j;
                            r[ci].angular_impulse -= (positions[*k] - c.translation).cross(&j);
                        }
                    }
                }
                impacts += 1;
            }
        }
    }
    impacts
}

/// Where two edges moving linearly over a step first cross: the parameters of the crossing
/// along each (u on `a`, w on `b`) and the unit normal of the pair pointing from `b` to `a`'s
/// side at the step's start. `a` and `b` are (start ends, end ends).
fn edge_impact(a: &([Vec3; 2], [Vec3; 2]), b: &([Vec3; 2], [Vec3; 2])) -> Option<(f64, f64, Vec3)> {
    let at = |e: &([Vec3; 2], [Vec3; 2]), k: usize, t: f64| e.0[k].lerp(&e.1[k], t);
    // f(t) = (a1 − a0) × (b0 − a0) · (b1 − a0): zero when the four points are coplanar.
    let f = |t: f64| {
        let (p, q, r, s) = (at(a, 0, t), at(a, 1, t), at(b, 0, t), at(b, 1, t));
        (q - p).cross(&(r - p)).dot(&(s - p))
    };
    // The cubic's roots in [0, 1], bracketed on a fine enough grid and bisected.
    const PIECES: usize = 8;
    let mut t0 = 0.0;
    let mut f0 = f(0.0);
    for k in 1..=PIECES {
        let t1 = k as f64 / PIECES as f64;
        let f1 = f(t1);
        if f0 == 0.0 || f0.signum() != f1.signum() {
            let (mut lo, mut hi, mut flo) = (t0, t1, f0);
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                let fm = f(mid);
                if flo == 0.0 || flo.signum() != fm.signum() {
                    hi = mid;
                } else {
                    lo = mid;
                    flo = fm;
                }
            }
            let t = 0.5 * (lo + hi);
            let (p, q, r, s) = (at(a, 0, t), at(a, 1, t), at(b, 0, t), at(b, 1, t));
            let (u, w) = closest_on_segments(&p, &q, &r, &s);
            let gap = (p.lerp(&q, u) - r.lerp(&s, w)).norm();
            let scale = (q - p).norm().max((s - r).norm());
            if gap <= 1e-6 * scale.max(1e-3) && u > 0.0 && u < 1.0 && w > 0.0 && w < 1.0 {
                // The side: from b's crossing point to a's, at the start.
                let n = (q - p).cross(&(s - r)).try_normalize(1e-12)?;
                let side =
                    at(a, 0, 0.0).lerp(&at(a, 1, 0.0), u) - at(b, 0, 0.0).lerp(&at(b, 1, 0.0), w);
                return Some((u, w, if side.dot(&n) < 0.0 { -n } else { n }));
            }
        }
        t0 = t1;
        f0 = f1;
    }
    None
}

/// The parameters of the closest points of segments `p q` and `r s`, each in [0, 1].
fn closest_on_segments(p: &Vec3, q: &Vec3, r: &Vec3, s: &Vec3) -> (f64, f64) {
    let (d1, d2, e) = (q - p, s - r, p - r);
    let (a, b, c, d, f) = (
        d1.dot(&d1),
        d1.dot(&d2),
        d2.dot(&d2),
        d1.dot(&e),
        d2.dot(&e),
    );
    let det = a * c - b * b;
    let mut u = if det > 1e-20 {
        ((b * f - c * d) / det).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut w = if c > 1e-20 {
        ((b * u + f) / c).clamp(0.0, 1.0)
    } else {
        0.0
    };
    if a > 1e-20 {
        u = ((b * w - d) / a).clamp(0.0, 1.0);
    }
    if c > 1e-20 {
        w = ((b * u + f) / c).clamp(0.0, 1.0);
    }
    (u, w)
}

/// The bounding box of some points.
pub fn bounds<'a>(points: impl Iterator<Item = &'a Vec3>) -> (Vec3, Vec3) {
    points.fold(
        (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.inf(p), hi.sup(p)),
    )
}

impl Collider {
    /// Whether `p` was outside the shape (or on it) where it stood at the step's start, by the
    /// same projection as `signed_distance` (parry's containment test disagrees with it on some
    /// boundary points, and such a particle must not be sent through to a far face).
    fn was_outside(&self, p: &Vec3) -> bool {
        let shape = self
            .deformation
            .as_ref()
            .map_or(&self.parry, |d| &d.previous_parry);
        self.signed_distance_in(&**shape, &self.previous_pose, p).0 >= 0.0
    }

    /// Signed distance and normal of a particle at `p` from a collider that may have moved over
    /// it during the step: a point the shape swept over (outside where it was, inside where it
    /// is) belongs to the face that swept it, not to the nearest one (which, for a thin or fast
    /// collider, is the far face: it would push the cloth through).
    pub fn moving_distance(&self, p: &Vec3) -> (f64, Vec3) {
        let (d, n) = self.signed_distance(p);
        if d >= 0.0 || !self.moves() || !self.was_outside(p) {
            return (d, n);
        }
        match self.first_hit(p, p) {
            Some((entry, normal)) => ((p - entry).dot(&normal), normal),
            None => (d, n),
        }
    }

    /// Where a particle moving `from → to` went through the shape during the step although it
    /// ended outside (a thin plate, a fast paddle), with the normal of the face it entered. A
    /// path that only clips an edge or corner (it leaves through a face at an angle to the one it
    /// entered, as a particle sliding over a rim does) is not a crossing.
    fn crossed(&self, from: &Vec3, to: &Vec3, distance: f64) -> Option<(Vec3, Vec3)> {
        // The path (in the shape's frame) cannot reach the shape if it is shorter than the
        // distance from its end to the surface.
        let (a, b) = self.path_in_frame(from, to);
        if ((b - a).length() as f64) < distance || !self.was_outside(from) {
            return None;
        }
        let entry = self.first_hit(from, to)?;
        let back = self
            .parry
            .cast_local_ray_and_get_normal(&Ray::new(b, a - b), 1.0, true)?;
        let exit = from_parry(self.pose.rotation * back.normal);
        (entry.1.dot(&exit) < -0.5).then_some(entry)
    }

    /// For solvers that hold contact as a constraint: where a particle that moved `from → to`
    /// meets the surface, as the signed distance of `to` from the surface it met and that
    /// surface's outward normal; `None` when it ends farther than `gap` and crossed nothing. A
    /// path that ends inside takes the face it entered (a particle landing on a rim takes the
    /// top face, not the side nearest its end); one that ends outside takes the distance
    /// field's normal, which is continuous outside a convex shape; one that went through a thin
    /// part takes the face it entered.
    pub fn path_contact(&self, from: &Vec3, to: &Vec3, gap: f64) -> Option<(f64, Vec3)> {
        if !self.may_cross(from, to, gap) {
            return None;
        }
        let (d, n) = self.signed_distance(to);
        if d < 0.0 {
            return match self.first_hit(from, to) {
                Some((entry, normal)) if self.was_outside(from) => {
                    Some(((to - entry).dot(&normal), normal))
                }
                _ => Some(self.moving_distance(to)),
            };
        }
        if let Some((entry, normal)) = self.crossed(from, to, d) {
            return Some(((to - entry).dot(&normal), normal));
        }
        (d < gap).then_some((d, n))
    }

    /// Whether the path `from → to` can come within `margin` of the shape (bounding boxes).
    fn may_cross(&self, from: &Vec3, to: &Vec3, margin: f64) -> bool {
        let m = margin as f32;
        let (lo, hi) = (self.aabb.mins, self.aabb.maxs);
        (0..3).all(|k| {
            let (a, b) = (from[k] as f32, to[k] as f32);
            a.max(b) >= lo[k] - m && a.min(b) <= hi[k] + m
        })
    }
}

/// A triangle mesh as parry holds it: oriented (pseudo-normals: behind the surface is inside)
/// where the mesh allows, its triangles in the given order and on the given vertices (so a
/// deforming mesh's triangle `i` is ours).
fn triangle_mesh(vertices: &[Vec3], triangles: &[[u32; 3]]) -> Arc<dyn Shape> {
    let v: Vec<Vector> = vertices.iter().map(to_parry).collect();
    match TriMesh::with_flags(v.clone(), triangles.to_vec(), TriMeshFlags::ORIENTED) {
        Ok(m) => Arc::new(m),
        Err(_) => {
            Arc::new(TriMesh::new(v, triangles.to_vec()).expect("a mesh checked by its importer"))
        }
    }
}

/// Every edge of `triangles` once, as (smaller, larger) vertex index.
fn unique_edges(triangles: &[[u32; 3]]) -> Vec<[u32; 2]> {
    let mut edges: Vec<[u32; 2]> = triangles
        .iter()
        .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
        .map(|(a, b)| [a.min(b), a.max(b)])
        .collect();
    edges.sort_unstable();
    edges.dedup();
    edges
}

/// A triangle's orthonormal frame: along its first edge, its normal (counter-clockwise), and
/// their cross product; `None` for a triangle without area.
fn triangle_frame(a: &Vec3, b: &Vec3, c: &Vec3) -> Option<(Vec3, Vec3, Vec3)> {
    let t = (b - a).try_normalize(1e-20)?;
    let n = (b - a).cross(&(c - a)).try_normalize(1e-20)?;
    Some((t, n, t.cross(&n)))
}

/// Barycentric coordinates of `p` (on or near the triangle `a b c`), clamped to the triangle.
fn barycentric(p: &Vec3, a: &Vec3, b: &Vec3, c: &Vec3) -> [f64; 3] {
    let (e1, e2, r) = (b - a, c - a, p - a);
    let (d11, d12, d22) = (e1.dot(&e1), e1.dot(&e2), e2.dot(&e2));
    let det = d11 * d22 - d12 * d12;
    if det.abs() < 1e-30 {
        return [1.0, 0.0, 0.0];
    }
    let (r1, r2) = (r.dot(&e1), r.dot(&e2));
    let v = ((d22 * r1 - d12 * r2) / det).clamp(0.0, 1.0);
    let w = ((d11 * r2 - d12 * r1) / det).clamp(0.0, 1.0 - v);
    [1.0 - v - w, v, w]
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
        resolve_contacts(
            &[plate],
            &previous,
            &mut x,
            &mut v,
            &[false],
            &[1.0],
            0.001,
            0.3,
            None,
        );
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
                &[1.0],
                0.002,
                0.5,
                None,
            ),
            1
        );
        assert!((x[0].y - 0.002).abs() < 1e-6);
        assert_eq!(v[0], Vec3::zeros());
    }
}
