//! Contact between cloth particles and colliders, the same for every solver: a stiff one-sided
//! penalty spring inside the gap (thickness) with critical damping, and regularised Coulomb
//! friction bounded by the penalty's normal force. Impacts that get through a whole substep are
//! caught afterwards by `collider::resolve_contacts` (continuous, inelastic).
//!
//! Per particle in contact (depth δ = gap − d > 0, outward normal n, mass m, velocity u relative
//! to the collider's surface, which moves for keyframed colliders and rigid bodies):
//!   f_n = k δ n − c (n·u) n,   k = m ω²,   c = 2 m ω   (ω = `CONTACT_FREQUENCY`),
//!   f_t = −μ k δ u_t / max(|u_t|, `STICK_SPEED`).
//! k scales with the particle's mass, so the contact sags the same (g/ω² = 2.5 µm under gravity)
//! at every resolution, and a cloth resting on a surface feels its weight carried exactly. A
//! solver whose positions take the trapezoidal rule damps the normal by at least
//! `STEP_DAMPING` h k over a substep of h (`step_coefficients`), or the spring reflects the
//! normal velocity at long steps; `implicit` also solves a substep again with the damper of
//! a contact on a still collider that broke Coulomb's law at its end (stuck where its friction
//! impulse could have stopped it, sliding where the lagged damper held it harder than μ f_n),
//! which f_t lagged at the substep's start misses at long steps.

use rayon::prelude::*;

use crate::collider::Collider;
use crate::model::ClothModel;
use crate::sparse::MIN_PAR_LEN;
use crate::Vec3;

/// Angular frequency of the contact spring, rad/s (stiff next to cloth modes; implicit solvers
/// take it in their stride, explicit ones need h < 2/ω).
pub const CONTACT_FREQUENCY: f64 = 2000.0;
/// Tangential speed below which friction acts as sticking: a stuck particle creeps at most this
/// fast under a load above μ f_n (the regularisation of Coulomb's law), m/s.
pub const STICK_SPEED: f64 = 1e-4;

/// The contacts of one cloth at the start of a substep, as arrays over the touching particles
/// and over the edges that touch between their ends (a sharp rim under a long edge).
#[derive(Clone, Debug, Default)]
pub struct Contacts {
    pub particle: Vec<u32>,
    pub normal: Vec<Vec3>,
    /// Depth into the gap, m: > 0 inside it, < 0 for a speculative contact (the distance a step
    /// is predicted to close before it touches).
    pub depth: Vec<f64>,
    pub friction: Vec<f64>,
    /// Index of the collider touched, and its surface's velocity there (m/s).
    pub collider: Vec<u32>,
    pub surface_velocity: Vec<Vec3>,
    pub edges: EdgeContacts,
    /// Scratch per particle for the collider at hand: signed distance (∞ when far) and normal.
    distance: Vec<f64>,
    distance_normal: Vec<Vec3>,
    best: Vec<(f64, Vec3, f64, u32)>,
    /// Scratch per mesh edge for the collider at hand: where it touches between its ends
    /// (t, distance, normal), found in parallel and then taken in edge order.
    edge_hit: Vec<Option<(f64, f64, Vec3)>>,
    /// Scratch per particle for `add_path_contacts`: whether it is in contact already.
    touching: Vec<bool>,
}

/// Contacts at a point inside an edge: mesh edge `edge` (an index into `ClothModel::edges`), at
/// `t` from its end a to b.
#[derive(Clone, Debug, Default)]
pub struct EdgeContacts {
    pub edge: Vec<u32>,
    pub t: Vec<f64>,
    pub normal: Vec<Vec3>,
    pub depth: Vec<f64>,
    pub friction: Vec<f64>,
    pub collider: Vec<u32>,
    pub surface_velocity: Vec<Vec3>,
}

impl EdgeContacts {
    pub fn len(&self) -> usize {
        self.edge.len()
    }

    pub fn is_empty(&self) -> bool {
        self.edge.is_empty()
    }

    fn clear(&mut self) {
        self.edge.clear();
        self.t.clear();
        self.normal.clear();
        self.depth.clear();
        self.friction.clear();
        self.collider.clear();
        self.surface_velocity.clear();
    }
}

/// A lower bound of the distance from a convex shape along the segment a→b, from the distances
/// and normals at its ends (the distance is convex along a line, so it lies above its tangents).
fn segment_distance_bound(da: f64, db: f64, sa: f64, sb: f64) -> f64 {
    // f₁(t) = da + sa t (tangent at a), f₂(t) = db − sb (1 − t) (tangent at b); min of max.
    let mut bound = da.max(db - sb).min((da + sa).max(db));
    if (sa - sb).abs() > 1e-12 {
        let t = (db - sb - da) / (sa - sb);
        if (0.0..=1.0).contains(&t) {
            bound = bound.min(da + sa * t);
        }
    }
    bound
}

/// How far below the chord of its ends' distances an edge's inside must come to be a contact, m.
const EDGE_DIP: f64 = 1e-6;

/// The most the distance along a→b can dip below the chord between its ends' distances: the
/// tangent at a leaves the chord at rate p = (db − da) − sa, the tangent at b at q = sb − (db − da)
/// (both ≥ 0 by convexity), and the distance lies above both tangents, so the dip is at most
/// p q / (p + q). Zero where both ends see one face with the same normal (a cloth lying on a
/// tabletop), so such edges need no query.
fn largest_dip(da: f64, db: f64, sa: f64, sb: f64) -> f64 {
    let (p, q) = ((db - da - sa).max(0.0), (sb - (db - da)).max(0.0));
    if p + q > 0.0 {
        p * q / (p + q)
    } else {
        0.0
    }
}

/// Ends of an edge contact closer than this (as a fraction of the edge) are left to the
/// particle's own contact.
const EDGE_END: f64 = 0.02;

impl Contacts {
    pub fn len(&self) -> usize {
        self.particle.len()
    }

    pub fn is_empty(&self) -> bool {
        self.particle.is_empty()
    }

    /// Finds every free particle within its gap (the cloth's thickness plus the collider's) of a
    /// collider, keeping the deepest contact of each, and every stretch edge whose inside comes
    /// within the gap deeper than its ends do (edges across a rim or corner).
    pub fn find(&mut self, colliders: &[Collider], model: &ClothModel, x: &[Vec3]) {
        self.find_ahead(colliders, model, x, None);
    }

    /// `find`, and with `ahead = (v, g, h)` also every particle whose inertial prediction
    /// x + h v + ½ h² g reaches its gap within the step: a speculative contact (Catto's
    /// speculative margin) of negative depth, the distance still to go. So a long step lands
    /// the particle on the surface inside the solve instead of leaving it to
    /// `collider::resolve_contacts` after it, where the springs around it cannot answer (the
    /// rim spike at impact). The spring is linear in x₁: it pushes once the step has closed that
    /// distance, and pulls, for that one substep, a particle the solve stops short of the surface
    /// (releasing those and solving again, an active set, cost 1.2–2.7× the CG work on the
    /// tablecloth, and a higher peak strain at N = 80: `docs/measurements.md`).
    pub fn find_ahead(
        &mut self,
        colliders: &[Collider],
        model: &ClothModel,
        x: &[Vec3],
        ahead: Option<(&[Vec3], Vec3, f64)>,
    ) {
        self.particle.clear();
        self.normal.clear();
        self.depth.clear();
        self.friction.clear();
        self.collider.clear();
        self.surface_velocity.clear();
        self.edges.clear();
        if colliders.is_empty() {
            return;
        }
        let n = x.len();
        self.distance.resize(n, f64::INFINITY);
        self.distance_normal.resize(n, Vec3::zeros());
        self.best.clear();
        self.best
            .resize(n, (f64::NEG_INFINITY, Vec3::zeros(), 0.0, 0));
        let material = &model.material;
        let springs = &model.edges;
        // An edge stretched by half still reaches this far from its ends.
        let longest = model.longest_edge * 1.5;
        let (lo, hi) = crate::collider::bounds(x.iter());
        for (ci, c) in colliders.iter().enumerate() {
            let gap = material.thickness + c.thickness;
            if !c.may_reach(&lo, &hi, gap + longest) {
                continue;
            }
            let mu = c.friction.unwrap_or(material.friction);
            // Each particle's distance in parallel, into its own slots.
            let near = self
                .distance
                .par_iter_mut()
                .zip(self.distance_normal.par_iter_mut())
                .zip(self.best.par_iter_mut())
                .enumerate()
                .with_min_len(MIN_PAR_LEN)
                .map(|(i, ((distance, distance_normal), best))| {
                    *distance = f64::INFINITY;
                    let p = &x[i];
                    // The inertial prediction's displacement over the step, relative to the
                    // surface.
                    let step =
                        ahead.map(|(v, g, h)| (v[i] - c.velocity_at(p)) * h + g * (0.5 * h * h));
                    let reach = step.map_or(0.0, |s| s.norm());
                    if model.pinned[i] || !c.may_touch(p, gap + longest + reach) {
                        return false;
                    }
                    let (d, nrm) = c.moving_distance(p);
                    *distance = d;
                    *distance_normal = nrm;
                    let closing = step.map_or(0.0, |s| (-nrm.dot(&s)).max(0.0));
                    let depth = gap - d;
                    if depth + closing > 0.0 && depth > best.0 {
                        *best = (depth, nrm, mu, ci as u32);
                    }
                    true
                })
                .filter(|&near| near)
                .count();
            if near == 0 {
                continue;
            }
            let (distance, normal) = (&self.distance, &self.distance_normal);
            self.edge_hit.resize(springs.len(), None);
            self.edge_hit
                .par_iter_mut()
                .enumerate()
                .with_min_len(MIN_PAR_LEN)
                .for_each(|(e, hit)| {
                    *hit = None;
                    let (a, b) = (springs.a[e] as usize, springs.b[e] as usize);
                    let (da, db) = (distance[a], distance[b]);
                    if !(da.is_finite() && db.is_finite()) {
                        return;
                    }
                    let ab = x[b] - x[a];
                    let (sa, sb) = (normal[a].dot(&ab), normal[b].dot(&ab));
                    if segment_distance_bound(da, db, sa, sb) >= gap
                        || largest_dip(da, db, sa, sb) <= EDGE_DIP
                    {
                        return;
                    }
                    let Some((t, d, nrm)) = c.segment_contact(&x[a], &x[b], gap) else {
                        return;
                    };
                    // Only where the edge dips below what its two ends already hold.
                    if t > EDGE_END
                        && t < 1.0 - EDGE_END
                        && d < gap
                        && d < (1.0 - t) * da + t * db - EDGE_DIP
                    {
                        *hit = Some((t, d, nrm));
                    }
                });
            for (e, hit) in self.edge_hit.iter().enumerate() {
                let Some((t, d, nrm)) = *hit else { continue };
                self.edges.edge.push(e as u32);
                self.edges.t.push(t);
                self.edges.normal.push(nrm);
                self.edges.depth.push(gap - d);
                self.edges.friction.push(mu);
                self.edges.collider.push(ci as u32);
                let (a, b) = (springs.a[e] as usize, springs.b[e] as usize);
                let p = x[a].lerp(&x[b], t);
                self.edges.surface_velocity.push(c.velocity_at(&p));
            }
        }
        for (i, &(depth, nrm, mu, ci)) in self.best.iter().enumerate() {
            if depth > f64::NEG_INFINITY {
                self.particle.push(i as u32);
                self.normal.push(nrm);
                self.depth.push(depth);
                self.friction.push(mu);
                self.collider.push(ci);
                let c = &colliders[ci as usize];
                self.surface_velocity.push(c.velocity_at(&x[i]));
            }
        }
    }

    /// Adds the particles not yet in contact whose path `x0 → x1` (a solve's end of step) ends
    /// inside a collider: the contacts a long step would otherwise meet only in
    /// `collider::resolve_contacts`, after the solve, where its springs cannot answer. Each takes
    /// the surface its path met (`Collider::path_contact`) and its depth at `x0` along that
    /// surface's normal, negative while it is still above it (a speculative contact: the
    /// constraint is linear in x₁, so the next solve stops it at the surface, not at x₀).
    /// Returns how many were added that end deeper than `deep` inside (the ones worth another
    /// solve: `resolve_contacts` would move them far enough to strain their edges).
    pub fn add_path_contacts(
        &mut self,
        colliders: &[Collider],
        model: &ClothModel,
        x0: &[Vec3],
        x1: &[Vec3],
        deep: f64,
    ) -> usize {
        if colliders.is_empty() {
            return 0;
        }
        let n = x0.len();
        let mut touching = std::mem::take(&mut self.touching);
        touching.clear();
        touching.resize(n, false);
        for &i in &self.particle {
            touching[i as usize] = true;
        }
        let mut met = 0;
        let material = &model.material;
        let (lo0, hi0) = crate::collider::bounds(x0.iter());
        let (lo1, hi1) = crate::collider::bounds(x1.iter());
        let (lo, hi) = (lo0.inf(&lo1), hi0.sup(&hi1));
        for (ci, c) in colliders.iter().enumerate() {
            let gap = material.thickness + c.thickness;
            if !c.may_reach(&lo, &hi, gap) {
                continue;
            }
            let mu = c.friction.unwrap_or(material.friction);
            for i in 0..n {
                if touching[i] || model.pinned[i] {
                    continue;
                }
                let Some((d1, nrm)) = c.path_contact(&x0[i], &x1[i], gap) else {
                    continue;
                };
                // Only a path that ends inside the surface: one that ends in the gap is met by
                // the next substep's `find` with the springs' help.
                if d1 >= 0.0 {
                    continue;
                }
                touching[i] = true;
                met += (d1 < -deep) as usize;
                self.particle.push(i as u32);
                self.normal.push(nrm);
                self.depth.push(gap - (d1 - nrm.dot(&(x1[i] - x0[i]))));
                self.friction.push(mu);
                self.collider.push(ci as u32);
                self.surface_velocity.push(c.velocity_at(&x1[i]));
            }
        }
        self.touching = touching;
        met
    }

    /// The impulses these contacts gave the cloth over a substep of `h` from (`x0`, `v0`) to
    /// (`x1`, `v1`), by the contact law at the step's end (the law the implicit solver
    /// linearises, exactly: it is linear in x₁ and v₁; depths are against the collider where it
    /// is at the step's end; the damping at least `step_damping` h k, as the solver took it),
    /// added with the opposite sign to each collider's `reactions` (impulse, and angular impulse
    /// about the collider's origin).
    #[allow(clippy::too_many_arguments)]
    pub fn add_reactions(
        &self,
        model: &ClothModel,
        colliders: &[Collider],
        x0: &[Vec3],
        v0: &[Vec3],
        x1: &[Vec3],
        v1: &[Vec3],
        h: f64,
        step_damping: f64,
        reactions: &mut [Reaction],
    ) {
        let mut push = |ci: u32,
                        p: Vec3,
                        m: f64,
                        depth: f64,
                        n: &Vec3,
                        mu: f64,
                        dx: Vec3,
                        u: Vec3,
                        u0: Vec3| {
            let (k, c, fnorm) = step_coefficients(m, depth, h, step_damping);
            let un = n.dot(&u);
            let normal = k * (depth - n.dot(&dx)) - c * un;
            let ut = u - n * un;
            let ut0 = u0 - n * n.dot(&u0);
            // Friction as the solver takes it: none at a speculative contact (δ < 0).
            let ct = mu * fnorm.max(0.0) / ut0.norm().max(STICK_SPEED);
            let j = (n * normal - ut * ct) * h;
            let r = &mut reactions[ci as usize];
            let arm = p - colliders[ci as usize].translation();
            r.impulse -= j;
            r.angular_impulse -= arm.cross(&j);
        };
        for j in 0..self.len() {
            let i = self.particle[j] as usize;
            let vs = self.surface_velocity[j];
            push(
                self.collider[j],
                x1[i],
                model.lumped_mass[i],
                self.depth[j],
                &self.normal[j],
                self.friction[j],
                x1[i] - x0[i],
                v1[i] - vs,
                v0[i] - vs,
            );
        }
        let e = &self.edges;
        for j in 0..e.len() {
            let s = e.edge[j] as usize;
            let (a, b) = (model.edges.a[s] as usize, model.edges.b[s] as usize);
            let t = e.t[j];
            let m = (1.0 - t) * model.lumped_mass[a] + t * model.lumped_mass[b];
            let vs = e.surface_velocity[j];
            let (p0, p1) = (x0[a].lerp(&x0[b], t), x1[a].lerp(&x1[b], t));
            let (vp0, vp) = (v0[a].lerp(&v0[b], t), v1[a].lerp(&v1[b], t));
            push(
                e.collider[j],
                p1,
                m,
                e.depth[j],
                &e.normal[j],
                e.friction[j],
                p1 - p0,
                vp - vs,
                vp0 - vs,
            );
        }
    }

    /// Adds the contact forces at velocities `v`, for a solver that takes them explicitly over a
    /// step `h`: the penalty push (never a pull) and friction, limited to what stops the
    /// tangential motion within the step rather than reversing it.
    pub fn add_forces(&self, model: &ClothModel, v: &[Vec3], h: f64, f: &mut [Vec3]) {
        // `v` relative to the collider's surface.
        let force = |m: f64, depth: f64, n: &Vec3, mu: f64, v: &Vec3| {
            let (_, c, fnorm) = coefficients(m, depth);
            let push = (fnorm - c * n.dot(v)).max(0.0);
            let vt = v - n * n.dot(v);
            let speed = vt.norm();
            let friction = if speed > 0.0 {
                -vt * ((mu * fnorm.max(0.0)).min(m * speed / h) / speed)
            } else {
                Vec3::zeros()
            };
            n * push + friction
        };
        for j in 0..self.len() {
            let i = self.particle[j] as usize;
            f[i] += force(
                model.lumped_mass[i],
                self.depth[j],
                &self.normal[j],
                self.friction[j],
                &(v[i] - self.surface_velocity[j]),
            );
        }
        let e = &self.edges;
        for j in 0..e.len() {
            let s = e.edge[j] as usize;
            let (a, b) = (model.edges.a[s] as usize, model.edges.b[s] as usize);
            let t = e.t[j];
            let m = (1.0 - t) * model.lumped_mass[a] + t * model.lumped_mass[b];
            let vp = v[a] * (1.0 - t) + v[b] * t - e.surface_velocity[j];
            let fp = force(m, e.depth[j], &e.normal[j], e.friction[j], &vp);
            f[a] += fp * (1.0 - t);
            f[b] += fp * t;
        }
    }
}

/// What the cloth pushed onto one collider over a substep: impulse (N·s) and angular impulse
/// about the collider's origin (N·m·s).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Reaction {
    pub impulse: Vec3,
    pub angular_impulse: Vec3,
}

/// Spring stiffness k, damping c and normal force k δ of a contact of depth δ carrying mass `m`.
#[inline]
pub fn coefficients(m: f64, depth: f64) -> (f64, f64, f64) {
    let k = m * CONTACT_FREQUENCY * CONTACT_FREQUENCY;
    (k, 2.0 * m * CONTACT_FREQUENCY, k * depth)
}

/// The least damping, in units of h k, that a solver whose positions take the trapezoidal rule
/// (`implicit`: x₁ = x₀ + ½ h (v₀ + v₁)) gives a contact over a substep of h. With k and c alone,
/// a particle the spring holds at the surface leaves the substep with
/// v₁ = v₀ (1 − ½ h²ω²) / (1 + ½ h²ω² + h c/m) along the normal, which goes to −v₀ once
/// h ω ≫ c/(m ω) (h ω = 20 at four substeps a frame): the spring reflects the velocity while the
/// position stays put, the next substep's prediction lifts the particle off, and the contact set
/// at the tabletop's rim flickered in a cycle that kept the cloth moving at 0.2–1 m/s
/// (`docs/measurements.md`, 2026-12-25). With c ≥ 2 h k the reflected part is at most
/// −½/(½ + 2) = −0.2 of v₀. Below h = 1/(ω · `STEP_DAMPING`) (0.25 ms) critical damping is the
/// larger, so the law tends to the same one as h → 0.
pub const STEP_DAMPING: f64 = 2.0;

/// `coefficients` for a substep of `h` with the damping at least `step_damping` h k
/// (`STEP_DAMPING` for a trapezoidal solver, 0 for the others). Speculative contacts (δ < 0)
/// take it too: a contact the particle reaches within the substep reflects it the same way. The
/// price is a brake before the touch: a particle that would reach the surface at mid-substep
/// stops 0.4 h u short of it (u its approach speed) and lands a substep later. Measured
/// against damping only the contacts in the gap at the substep's start, or only the part of
/// the substep after the particle arrives: those drape the tablecloth 0.5–1.2 and 0.5–2.5
/// points further from the converged cloth (`docs/measurements.md`, 2026-12-25).
#[inline]
pub fn step_coefficients(m: f64, depth: f64, h: f64, step_damping: f64) -> (f64, f64, f64) {
    let (k, c, fnorm) = coefficients(m, depth);
    (k, c.max(step_damping * h * k), fnorm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collider::ColliderShape;
    use crate::material::Material;
    use crate::mesh::grid;
    use crate::model::{BendingModel, ClothModel};

    /// A cloth 1 cm above a tabletop, falling at `speed`, over a step of `h`: `find` sees no
    /// contact; `find_ahead` takes every particle over the top whose prediction reaches the gap,
    /// at the depth still to go (negative), and none that moves away or falls too slowly to
    /// arrive within the step. The path check adds what a solve ran into.
    #[test]
    fn speculative_contacts_are_the_ones_a_step_reaches() {
        let top = Collider::new(
            "top",
            ColliderShape::Box {
                half_extents: Vec3::new(1.0, 0.05, 1.0),
            },
            Vec3::new(0.0, 0.85, 0.0),
            Vec3::zeros(),
        );
        let model = ClothModel::new(
            &grid(0.4, 4, 0.91),
            &Material::cotton(),
            &[],
            BendingModel::Hinges,
        )
        .unwrap();
        let gap = model.material.thickness + top.thickness;
        let x = &model.rest_positions;
        let n = x.len();
        let g = Vec3::new(0.0, -9.81, 0.0);
        let mut c = Contacts::default();
        c.find(std::slice::from_ref(&top), &model, x);
        assert!(c.is_empty());
        let h = 0.01;
        // Falling at 2 m/s: 2 cm in the step, more than the 1 cm (less the gap) to go.
        let falling = vec![Vec3::new(0.0, -2.0, 0.0); n];
        c.find_ahead(
            std::slice::from_ref(&top),
            &model,
            x,
            Some((&falling, g, h)),
        );
        assert_eq!(c.len(), n);
        for j in 0..c.len() {
            assert!((c.depth[j] - (gap - 0.01)).abs() < 1e-6, "{}", c.depth[j]);
            assert!((c.normal[j] - Vec3::y()).norm() < 1e-9);
        }
        // Rising, or falling from rest (½ g h² = 0.5 mm), reaches nothing.
        for v in [Vec3::new(0.0, 2.0, 0.0), Vec3::zeros()] {
            let v = vec![v; n];
            c.find_ahead(std::slice::from_ref(&top), &model, x, Some((&v, g, h)));
            assert!(c.is_empty(), "{} contacts", c.len());
        }
        // A solve that went 2 cm down ran into the top: the path check adds all of them (their
        // ends lie 1 cm − gap inside, deeper than 1 mm).
        let x1: Vec<Vec3> = x.iter().map(|p| p - Vec3::new(0.0, 0.02, 0.0)).collect();
        let met = c.add_path_contacts(std::slice::from_ref(&top), &model, x, &x1, 1e-3);
        assert_eq!((met, c.len()), (n, n));
        assert!((c.depth[0] - (gap - 0.01)).abs() < 1e-6, "{}", c.depth[0]);
        // Already held: added once only.
        assert_eq!(
            c.add_path_contacts(std::slice::from_ref(&top), &model, x, &x1, 1e-3),
            0
        );
    }

    #[test]
    fn the_bound_lies_below_the_distance_along_a_rim() {
        // A box corner at the origin (faces x = 0 and y = 0, inside x < 0, y < 0); an edge from
        // the top face (−0.05, 0.002) to the side face (0.002, −0.05) cuts the corner.
        let (a, b) = (Vec3::new(-0.05, 0.002, 0.0), Vec3::new(0.002, -0.05, 0.0));
        let ab = b - a;
        let bound = segment_distance_bound(0.002, 0.002, Vec3::y().dot(&ab), Vec3::x().dot(&ab));
        assert!(bound < -0.02, "{bound}");
        // Flat: both ends on the top face, the edge along it.
        let ab = Vec3::new(0.05, 0.0, 0.0);
        assert_eq!(
            segment_distance_bound(0.002, 0.002, 0.0, Vec3::y().dot(&ab)),
            0.002
        );
    }
}
