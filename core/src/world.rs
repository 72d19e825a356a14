//! The world: cloths, colliders and gravity, stepped frame by frame with stability checks.

use std::sync::Mutex;

use crate::bodies::{Bodies, BodyDesc};
use crate::collider::Collider;
use crate::contact::Reaction;
use crate::metrics;
use crate::model::ClothModel;
use crate::self_collision::SelfCollision;
use crate::solver::{Air, Coupling, Environment, Method, Solver, SolverSettings, StepStats};
use crate::state::ClothState;
use crate::Vec3;

pub struct Cloth {
    pub name: String,
    pub model: ClothModel,
    pub state: ClothState,
    /// Set to keep the cloth from passing through itself (off by default: it costs a hash a
    /// substep).
    pub self_collision: Option<SelfCollision>,
    solver: Box<dyn Solver>,
    halving: Halving,
}

/// What a substep that may be halved keeps: the state to go back to, one per level of halving
/// (the buffers are reused, so a bake allocates them once), and the stretch strains at the
/// substep's start and end.
#[derive(Default)]
struct Halving {
    saved: Vec<ClothState>,
    /// The strains of the current state (when `known`), and of the one before the last
    /// measured substep.
    now: Vec<f64>,
    before: Vec<f64>,
    known: bool,
}

impl Cloth {
    /// One substep: the solver, then the self-collision pass where it is on. Returns whether
    /// a linear solve stopped at its iteration cap far short of its tolerance
    /// (`StepStats::truncated_solves`).
    fn step(&mut self, env: &Environment, h: f64, stats: &mut FrameStats) -> bool {
        if let Some(sc) = &mut self.self_collision {
            sc.begin(&self.state);
        }
        let work = self.solver.step(&self.model, &mut self.state, env, h);
        stats.work += work;
        if let Some(sc) = &mut self.self_collision {
            stats.self_collision_pairs += sc.resolve(&self.model, &mut self.state, env.colliders);
        }
        if self.model.hinges.have_friction() {
            let s = &mut self.state;
            crate::elements::slide_fold_anchors(
                &self.model.hinges,
                &s.positions,
                &mut s.fold_anchors,
            );
        }
        work.truncated_solves > 0
    }

    /// One substep, and how much it raised the cloth's fastest-rising stretch strain where
    /// `measure` asks (else 0; infinite where a linear solve stopped at its cap far short of
    /// its tolerance, so that the substep is halved). The strains it ends with are those the next one starts from, so a
    /// run of measured substeps measures once each.
    fn step_measured(
        &mut self,
        env: &Environment,
        h: f64,
        stats: &mut FrameStats,
        measure: bool,
    ) -> f64 {
        if !measure {
            self.step(env, h, stats);
            self.forget_strains();
            return 0.0;
        }
        if !self.halving.known {
            metrics::stretch_strains(&self.model, &self.state.positions, &mut self.halving.now);
        }
        let truncated = self.step(env, h, stats);
        let halving = &mut self.halving;
        std::mem::swap(&mut halving.now, &mut halving.before);
        metrics::stretch_strains(&self.model, &self.state.positions, &mut halving.now);
        halving.known = true;
        if truncated {
            return f64::INFINITY;
        }
        metrics::largest_rise(&halving.before, &halving.now)
    }

    /// The state changed other than by a measured substep: its strains are to be measured again.
    fn forget_strains(&mut self) {
        self.halving.known = false;
    }

    /// Keeps the state to go back to at halving level `level`.
    fn keep(&mut self, level: usize) {
        let saved = &mut self.halving.saved;
        if saved.len() <= level {
            saved.resize_with(level + 1, || self.state.clone());
        }
        saved[level].clone_from(&self.state);
    }

    /// Back to the state kept at `level`, which the substep just measured started from (the
    /// world's path forgets those strains again where attachments or bindings move the cloth
    /// before a substep).
    fn go_back(&mut self, level: usize) {
        let halving = &mut self.halving;
        self.state.clone_from(&halving.saved[level]);
        std::mem::swap(&mut halving.now, &mut halving.before);
    }

    /// A substep of a cloth on its own (everything else stands still): taken again as two halves
    /// where it raises a stretch strain by more than `max_change`, while `halvings` are left.
    fn step_adaptive(
        &mut self,
        env: &Environment,
        h: f64,
        halvings: usize,
        max_change: f64,
        stats: &mut FrameStats,
    ) {
        if halvings > 0 {
            self.keep(halvings - 1);
        }
        let rise = self.step_measured(env, h, stats, halvings > 0);
        if halvings > 0 && rise > max_change {
            stats.halvings += 1;
            self.go_back(halvings - 1);
            for _ in 0..2 {
                self.step_adaptive(env, 0.5 * h, halvings - 1, max_change, stats);
            }
        }
    }
}

fn unrestorable(c: &Cloth) -> String {
    format!(
        "the {} solver cannot resume a bake (it keeps state a checkpoint does not hold)",
        c.solver.name()
    )
}

/// Where a bake is judged to have gone unstable.
#[derive(Clone, Debug, PartialEq)]
pub struct StabilityLimits {
    /// Largest edge strain (l/l₀ − 1) that a cloth may reach.
    pub max_strain: f64,
    /// Largest particle speed, m/s.
    pub max_speed: f64,
}

impl Default for StabilityLimits {
    fn default() -> Self {
        StabilityLimits {
            max_strain: 1.0,
            max_speed: 200.0,
        }
    }
}

/// A bake that went unstable: where, why, and what to change.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error(
    "the simulation went unstable at frame {frame} (cloth `{cloth}`): {cause}. Remedy: {remedy}"
)]
pub struct Unstable {
    pub frame: usize,
    pub cloth: String,
    pub cause: String,
    pub remedy: Box<Remedy>,
}

/// What would let an unstable bake hold, as settings: the scene file and the command line each
/// word it in their own terms (`Display` gives the scene file's `[solver]` keys).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Remedy {
    /// Substeps a frame to raise to.
    pub substeps: usize,
    /// Whether that is the least that holds (explicit Euler's step bound), not a doubling.
    pub substeps_at_least: bool,
    /// Or iterations a substep above this (position-based solvers, quasi-Newton).
    pub iterations_above: Option<usize>,
    /// Or linear-solver iterations above this (implicit Euler).
    pub max_iterations_above: Option<usize>,
    /// Or one of these methods.
    pub methods: Vec<Method>,
    /// The largest stable step, s, where it is known (explicit Euler).
    pub stable_step: Option<f64>,
    /// Whether pins and colliders may be squeezing the cloth between them.
    pub check_constraints: bool,
}

impl Remedy {
    /// The remedy in words: as `[solver]` keys of a scene file, or as `weft bake`'s flags.
    pub fn words(&self, flags: bool) -> String {
        let key = |name: &str| {
            if flags {
                format!("--{}", name.replace('_', "-"))
            } else {
                format!("[solver] {name}")
            }
        };
        let mut text = String::new();
        if let Some(h) = self.stable_step {
            text.push_str(&format!(
                "explicit Euler is stable only below h = {h:.2e} s here: "
            ));
        }
        text.push_str(&format!(
            "raise {} to {}{}",
            key("substeps"),
            if self.substeps_at_least {
                "at least "
            } else {
                ""
            },
            self.substeps
        ));
        let mut or = Vec::new();
        if let Some(n) = self.max_iterations_above {
            or.push(format!("{} above {n}", key("max_iterations")));
        }
        if let Some(n) = self.iterations_above {
            or.push(format!("{} above {n}", key("iterations")));
        }
        if !self.methods.is_empty() {
            let names: Vec<String> = self
                .methods
                .iter()
                .map(|m| format!("\"{}\"", m.name()))
                .collect();
            or.push(format!(
                "switch to {} {}",
                if flags { "--solver" } else { "method =" },
                names.join(" or ")
            ));
        }
        if !or.is_empty() {
            text.push_str(&format!(", or {}", or.join(", or ")));
        }
        if self.check_constraints {
            text.push_str(", or check pins and colliders for a cloth caught between them");
        }
        text
    }
}

impl std::fmt::Display for Remedy {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(&self.words(false))
    }
}

/// Per-frame statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct FrameStats {
    pub work: StepStats,
    pub max_strain: f64,
    pub max_speed: f64,
    /// rapier steps of the rigid bodies (0 in a scene without bodies: their code never runs).
    pub rigid_body_steps: usize,
    /// Collider moves of keyframed colliders and bodies (0 where everything stands still).
    pub collider_moves: usize,
    /// Particle–triangle pairs the self-collision pass pushed apart (0 where it is off).
    pub self_collision_pairs: usize,
    /// Substeps taken again as two halves (`SolverSettings::max_strain_change`); their first
    /// try's work is in `work` too.
    pub halvings: usize,
}

/// A cloth particle carried by a rigid body: a point fixed in the body's frame.
#[derive(Clone, Debug)]
struct Attachment {
    cloth: usize,
    particle: usize,
    body: usize,
    /// The body's collider (its pose is the body's).
    collider: usize,
    local: Vec3,
    velocity: Vec3,
}

/// A cloth particle held on a mesh collider's surface (see `World::bind`).
struct Binding {
    cloth: usize,
    particle: usize,
    collider: usize,
    triangle: usize,
    weights: [f64; 3],
    offset: Vec3,
}

/// Everything about a world that changes as it steps, exactly: with the scene it was built from,
/// enough to go on bit for bit (see `World::checkpoint`).
#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct WorldCheckpoint {
    pub frame: usize,
    pub time: f64,
    pub air_time: f64,
    pub wind: [f64; 3],
    pub cloths: Vec<ClothCheckpoint>,
    /// Per collider: its motion, where it moves (keyframed or a body's).
    pub colliders: Vec<Option<crate::collider::ColliderMotion>>,
    pub bodies: Option<crate::bodies::BodiesCheckpoint>,
    /// Per attachment: the carried particle's velocity at the last substep.
    pub attachments: Vec<[f64; 3]>,
}

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ClothCheckpoint {
    pub name: String,
    pub positions: Vec<[f64; 3]>,
    pub velocities: Vec<[f64; 3]>,
    pub fold_anchors: Vec<f64>,
    pub solver: crate::solver::Carried,
    pub self_collision_pairs: Option<usize>,
}

pub struct World {
    pub cloths: Vec<Cloth>,
    pub colliders: Vec<Collider>,
    pub gravity: Vec3,
    pub air: Air,
    pub settings: SolverSettings,
    pub limits: StabilityLimits,
    /// Frames stepped so far, and the simulated time, s.
    pub frame: usize,
    pub time: f64,
    /// Rigid bodies, coupled both ways; `None` in a scene without them.
    pub bodies: Option<Bodies>,
    /// Wind keyframes (time s, velocity m/s), linear between them, held outside; empty: the
    /// air's own `wind` throughout.
    pub wind_keys: Vec<(f64, Vec3)>,
    /// Cloth particles carried by rigid bodies (pinned in their cloth's model).
    attachments: Vec<Attachment>,
    /// Cloth particles bound to a mesh collider's surface (pinned in their cloth's model).
    bindings: Vec<Binding>,
    elastic_scratch: Vec<Vec3>,
    angle_scratch: Vec<f64>,
    reactions: Mutex<Vec<Reaction>>,
    start_velocities: Vec<Vec3>,
    /// Per halving level: the moving colliders' motions and the attachments' velocities at the
    /// substep's start, to go back to.
    saved_motion: Vec<(Vec<Option<crate::collider::ColliderMotion>>, Vec<Vec3>)>,
}

impl World {
    pub fn new(gravity: Vec3, colliders: Vec<Collider>, settings: SolverSettings) -> Self {
        World {
            cloths: Vec::new(),
            colliders,
            gravity,
            air: Air::default(),
            settings,
            limits: StabilityLimits::default(),
            frame: 0,
            time: 0.0,
            bodies: None,
            wind_keys: Vec::new(),
            attachments: Vec::new(),
            bindings: Vec::new(),
            elastic_scratch: Vec::new(),
            angle_scratch: Vec::new(),
            reactions: Mutex::new(Vec::new()),
            start_velocities: Vec::new(),
            saved_motion: Vec::new(),
        }
    }

    /// Adds rigid bodies (a rapier world is built only if there are any); each gets a collider
    /// the cloth touches. A shape rapier cannot build (a mesh with no triangles) is an error
    /// naming its body or collider, and the world is left without bodies.
    pub fn add_bodies(&mut self, bodies: &[BodyDesc]) -> Result<(), String> {
        if bodies.is_empty() {
            return Ok(());
        }
        // Bodies::new appends the bodies' colliders; on an error they are dropped again.
        let scene_colliders = self.colliders.len();
        match Bodies::new(self.gravity, bodies, &mut self.colliders) {
            Ok(b) => {
                self.bodies = Some(b);
                Ok(())
            }
            Err(e) => {
                self.colliders.truncate(scene_colliders);
                Err(e)
            }
        }
    }

    /// Carries `particles` of cloth `cloth` (pinned in its model) on rigid body `body` (added by
    /// `add_bodies`) where they are now. The body pulls them along and feels what they pull:
    /// each substep the impulse h f + h m g − m Δv of every carried particle goes to the body.
    pub fn attach(&mut self, cloth: usize, particles: &[usize], body: usize) -> Result<(), String> {
        let b = self
            .bodies
            .as_ref()
            .ok_or("there are no rigid bodies to attach to")?;
        let collider = *b
            .colliders
            .get(body)
            .ok_or_else(|| format!("no body {body}"))?;
        let c = &self.cloths[cloth];
        let (origin, r) = b.pose(body);
        let q = nalgebra::UnitQuaternion::from_scaled_axis(r);
        for &i in particles {
            if !c.model.pinned[i] {
                return Err(format!(
                    "cloth `{}`: particle {i} must be pinned in its model to be carried",
                    c.name
                ));
            }
            let local = q.inverse() * (c.state.positions[i] - origin);
            self.attachments.push(Attachment {
                cloth,
                particle: i,
                body,
                collider,
                local,
                velocity: Vec3::zeros(),
            });
        }
        Ok(())
    }

    /// Binds `particles` of cloth `cloth` (pinned in its model) to the surface of mesh collider
    /// `collider` where they are now: each keeps to the nearest point of its surface (a point of
    /// a triangle, by its barycentric weights) and its offset from it in the triangle's frame,
    /// as the mesh moves or deforms (a waistband on hips, a collar on shoulders).
    pub fn bind(
        &mut self,
        cloth: usize,
        particles: &[usize],
        collider: usize,
    ) -> Result<(), String> {
        let c = &self.cloths[cloth];
        let surface = self
            .colliders
            .get(collider)
            .ok_or_else(|| format!("no collider {collider}"))?;
        for &i in particles {
            if !c.model.pinned[i] {
                return Err(format!(
                    "cloth `{}`: particle {i} must be pinned in its model to be bound",
                    c.name
                ));
            }
            let (triangle, weights, offset) = surface
                .nearest_on_surface(&c.state.positions[i])
                .ok_or_else(|| {
                    format!(
                        "collider `{}` is not a mesh: only a mesh's surface can hold cloth",
                        surface.name
                    )
                })?;
            self.bindings.push(Binding {
                cloth,
                particle: i,
                collider,
                triangle,
                weights,
                offset,
            });
        }
        Ok(())
    }

    /// Puts bound particles on their surfaces where they were at the substep's start, moving at
    /// the velocity that brings them to where the surfaces are at its end.
    fn follow(&mut self, h: f64) {
        for b in &self.bindings {
            let c = &self.colliders[b.collider];
            let from = c.surface_point(b.triangle, b.weights, b.offset, true);
            let to = c.surface_point(b.triangle, b.weights, b.offset, false);
            let s = &mut self.cloths[b.cloth].state;
            s.positions[b.particle] = from;
            s.velocities[b.particle] = (to - from) / h;
        }
    }

    /// Puts carried particles where their bodies are now, moving with them: the solvers move a
    /// pin at its velocity over the substep.
    fn carry(&mut self) {
        let Some(bodies) = &self.bodies else { return };
        for a in &mut self.attachments {
            let (x, r) = bodies.pose(a.body);
            let (v, w) = bodies.velocity(a.body);
            let p = x + nalgebra::UnitQuaternion::from_scaled_axis(r) * a.local;
            let s = &mut self.cloths[a.cloth].state;
            s.positions[a.particle] = p;
            s.velocities[a.particle] = v + w.cross(&(p - bodies.centre_of_mass(a.body)));
        }
    }

    /// What the carried particles of cloth `k` pulled on their bodies over a substep `h`.
    fn carried_reactions(&mut self, k: usize, h: f64) {
        if !self.attachments.iter().any(|a| a.cloth == k) {
            return;
        }
        let cloth = &self.cloths[k];
        self.elastic_scratch.clear();
        self.elastic_scratch
            .resize(cloth.model.particle_count(), Vec3::zeros());
        let anchors = (cloth.model.hinges.have_friction()).then_some(&cloth.state.fold_anchors[..]);
        crate::forces::elastic_with(
            &cloth.model,
            &cloth.state.positions,
            &cloth.state.velocities,
            anchors,
            &mut self.elastic_scratch,
            &mut self.angle_scratch,
        );
        let mut r = self.reactions.lock().unwrap();
        for a in self.attachments.iter_mut().filter(|a| a.cloth == k) {
            let i = a.particle;
            let m = cloth.model.lumped_mass[i];
            let v = cloth.state.velocities[i];
            let j = (self.elastic_scratch[i] + self.gravity * m) * h - (v - a.velocity) * m;
            a.velocity = v;
            let arm = cloth.state.positions[i] - self.colliders[a.collider].translation();
            r[a.collider].impulse += j;
            r[a.collider].angular_impulse += arm.cross(&j);
        }
    }

    /// The keyframed wind at time `t`.
    fn wind_at(&self, t: f64) -> Vec3 {
        let (a, b, s) = crate::collider::bracket(&self.wind_keys, |k| k.0, t);
        self.wind_keys[a].1.lerp(&self.wind_keys[b].1, s)
    }

    /// Moves keyframed colliders to time `t1`, deforming meshes to their shape at `t1`, and
    /// bodies' colliders to where they will be after `h`; returns how many moved.
    fn move_colliders(&mut self, t1: f64, h: f64) -> usize {
        let mut moved = 0;
        for c in &mut self.colliders {
            if let Some(track) = &c.track {
                let (x, r) = track.pose_at(t1);
                c.move_to(x, r, h);
                moved += 1;
            }
            if c.deforms() {
                c.deform_to(t1, h);
                moved += 1;
            }
        }
        if let Some(b) = &self.bodies {
            b.predict(&mut self.colliders, h);
            moved += b.len();
        }
        moved
    }

    /// The world's changing state, for a checkpoint; an error names a solver that cannot be
    /// restored bit for bit.
    pub fn checkpoint(&self) -> Result<WorldCheckpoint, String> {
        let arrays = |v: &[Vec3]| v.iter().map(|&x| x.into()).collect();
        let cloths = self
            .cloths
            .iter()
            .map(|c| {
                let solver = c.solver.carried().ok_or_else(|| unrestorable(c))?;
                Ok(ClothCheckpoint {
                    name: c.name.clone(),
                    positions: arrays(&c.state.positions),
                    velocities: arrays(&c.state.velocities),
                    fold_anchors: c.state.fold_anchors.clone(),
                    solver,
                    self_collision_pairs: c.self_collision.as_ref().map(|s| s.pairs),
                })
            })
            .collect::<Result<_, String>>()?;
        Ok(WorldCheckpoint {
            frame: self.frame,
            time: self.time,
            air_time: self.air.time,
            wind: self.air.wind,
            cloths,
            colliders: self
                .colliders
                .iter()
                .map(|c| c.moves().then(|| c.motion()))
                .collect(),
            bodies: self.bodies.as_ref().map(|b| b.checkpoint()).transpose()?,
            attachments: self.attachments.iter().map(|a| a.velocity.into()).collect(),
        })
    }

    /// Whether `checkpoint` can hold this world (every solver's state), without taking one.
    pub fn resumable(&self) -> Result<(), String> {
        match self.cloths.iter().find(|c| c.solver.carried().is_none()) {
            Some(c) => Err(unrestorable(c)),
            None => Ok(()),
        }
    }

    /// Puts back a checkpoint of a world built from the same scene.
    pub fn restore(&mut self, c: WorldCheckpoint) -> Result<(), String> {
        let differs = |what: &str| Err(format!("the checkpoint's {what} are not this scene's"));
        if c.cloths.len() != self.cloths.len() {
            return differs("cloths");
        }
        if c.colliders.len() != self.colliders.len() {
            return differs("colliders");
        }
        if c.attachments.len() != self.attachments.len() {
            return differs("attachments");
        }
        for (cloth, saved) in self.cloths.iter().zip(&c.cloths) {
            if cloth.name != saved.name
                || saved.positions.len() != cloth.state.positions.len()
                || saved.velocities.len() != cloth.state.velocities.len()
                || saved.fold_anchors.len() != cloth.state.fold_anchors.len()
            {
                return differs("cloths");
            }
        }
        match (&mut self.bodies, c.bodies) {
            (Some(b), Some(saved)) => b.restore(saved)?,
            (None, None) => {}
            _ => return differs("rigid bodies"),
        }
        for (cloth, saved) in self.cloths.iter_mut().zip(c.cloths) {
            for (x, s) in cloth.state.positions.iter_mut().zip(&saved.positions) {
                *x = Vec3::from(*s);
            }
            for (v, s) in cloth.state.velocities.iter_mut().zip(&saved.velocities) {
                *v = Vec3::from(*s);
            }
            cloth.state.fold_anchors.clone_from(&saved.fold_anchors);
            cloth.solver.restore(&saved.solver);
            if let (Some(sc), Some(pairs)) = (&mut cloth.self_collision, saved.self_collision_pairs)
            {
                sc.pairs = pairs;
            }
        }
        for (collider, motion) in self.colliders.iter_mut().zip(&c.colliders) {
            if let Some(m) = motion {
                collider.set_motion(m);
            }
        }
        for (a, v) in self.attachments.iter_mut().zip(&c.attachments) {
            a.velocity = Vec3::from(*v);
        }
        self.frame = c.frame;
        self.time = c.time;
        self.air.time = c.air_time;
        self.air.wind = c.wind;
        Ok(())
    }

    pub fn add_cloth(&mut self, name: impl Into<String>, model: ClothModel) {
        let state = ClothState::at_rest(&model);
        let solver = self.settings.build(&model);
        self.cloths.push(Cloth {
            name: name.into(),
            model,
            state,
            self_collision: None,
            solver,
            halving: Halving::default(),
        });
    }

    /// One substep from `t0` to `t1` (`h` long) of a world where something moves: colliders
    /// move, cloths step against them, bodies take the cloths' contact impulses and step. Where a
    /// cloth's stretch strain rose by more than `max_strain_change` and `halvings` are left, the
    /// cloths and colliders go back to `t0` before the bodies step, and the substep is taken as
    /// two halves.
    fn substep(&mut self, t0: f64, t1: f64, h: f64, halvings: usize, stats: &mut FrameStats) {
        let level = halvings.checked_sub(1);
        if let Some(level) = level {
            self.keep(level);
        }
        let coupled = self.bodies.is_some();
        self.air.time = t0;
        if !self.wind_keys.is_empty() {
            self.air.wind = self.wind_at(t0).into();
        }
        stats.collider_moves += self.move_colliders(t1, h);
        if !self.attachments.is_empty() {
            self.carry();
        }
        if !self.bindings.is_empty() {
            self.follow(h);
        }
        if !self.attachments.is_empty() || !self.bindings.is_empty() {
            self.cloths.iter_mut().for_each(Cloth::forget_strains);
        }
        {
            let mut r = self.reactions.lock().unwrap();
            r.clear();
            r.resize(self.colliders.len(), Reaction::default());
        }
        let mut rise = 0.0f64;
        for k in 0..self.cloths.len() {
            let cloth = &mut self.cloths[k];
            if coupled {
                self.start_velocities.clear();
                self.start_velocities
                    .extend_from_slice(&cloth.state.velocities);
            }
            let env = Environment {
                gravity: self.gravity,
                colliders: &self.colliders,
                air: self.air,
                coupling: coupled.then(|| Coupling {
                    start_velocities: &self.start_velocities,
                    reactions: &self.reactions,
                    h,
                }),
            };
            rise = rise.max(cloth.step_measured(&env, h, stats, level.is_some()));
            if coupled {
                self.carried_reactions(k, h);
            }
        }
        if let Some(level) = level.filter(|_| rise > self.settings.max_strain_change) {
            stats.halvings += 1;
            self.go_back(level);
            let middle = 0.5 * (t0 + t1);
            self.substep(t0, middle, 0.5 * h, level, stats);
            self.substep(middle, t1, 0.5 * h, level, stats);
            return;
        }
        if let Some(b) = &mut self.bodies {
            let r = self.reactions.lock().unwrap();
            b.step(&self.colliders, &r, h);
            stats.rigid_body_steps += 1;
        }
    }

    /// Keeps what a halved substep goes back to at halving level `level`: the cloths, the moving
    /// colliders' motions, the attachments' velocities (the bodies have not stepped yet).
    fn keep(&mut self, level: usize) {
        for cloth in &mut self.cloths {
            cloth.keep(level);
        }
        if self.saved_motion.len() <= level {
            self.saved_motion.resize_with(level + 1, Default::default);
        }
        let (motions, velocities) = &mut self.saved_motion[level];
        motions.clear();
        motions.extend(self.colliders.iter().map(|c| c.moves().then(|| c.motion())));
        velocities.clear();
        velocities.extend(self.attachments.iter().map(|a| a.velocity));
    }

    fn go_back(&mut self, level: usize) {
        for cloth in &mut self.cloths {
            cloth.go_back(level);
        }
        let (motions, velocities) = &self.saved_motion[level];
        for (c, m) in self.colliders.iter_mut().zip(motions) {
            if let Some(m) = m {
                c.set_motion(m);
            }
        }
        for (a, v) in self.attachments.iter_mut().zip(velocities) {
            a.velocity = *v;
        }
    }

    /// Advances every cloth by one frame of `frame_time` seconds in `settings.substeps` substeps.
    /// On instability the state is left as it was stepped and the error names frame and cause.
    pub fn step_frame(&mut self, frame_time: f64) -> Result<FrameStats, Unstable> {
        // The whole frame runs on a worker of the thread pool: the solvers' many small parallel
        // loops then start from a worker (run inline or split) instead of each being handed
        // from this thread to the pool and waited for (a futex round trip per loop).
        rayon::scope(|_| self.step_frame_on_worker(frame_time))
    }

    fn step_frame_on_worker(&mut self, frame_time: f64) -> Result<FrameStats, Unstable> {
        let substeps = self.settings.substeps.max(1);
        let h = frame_time / substeps as f64;
        let mut stats = FrameStats::default();
        self.frame += 1;
        // Whatever was done to the cloths between frames, their strains are measured afresh.
        self.cloths.iter_mut().for_each(Cloth::forget_strains);
        let moving = self.bodies.is_some()
            || self
                .colliders
                .iter()
                .any(|c| c.track.is_some() || c.deforms())
            || !self.wind_keys.is_empty()
            || self.air.gusty();
        if !moving {
            // Everything stands still: each cloth steps its substeps on its own.
            let env = Environment {
                gravity: self.gravity,
                colliders: &self.colliders,
                air: self.air,
                coupling: None,
            };
            let max_change = self.settings.max_strain_change;
            for cloth in &mut self.cloths {
                let halvings = if cloth.solver.steps_from_the_state() {
                    self.settings.max_halvings
                } else {
                    0
                };
                for _ in 0..substeps {
                    cloth.step_adaptive(&env, h, halvings, max_change, &mut stats);
                }
            }
            self.time += frame_time;
        } else {
            // Substep by substep: colliders move, cloths step against them, bodies take the
            // cloths' contact impulses and step. The world goes back as a whole, so it halves
            // only where every cloth's solver can go back.
            let halvings = if self.cloths.iter().all(|c| c.solver.steps_from_the_state()) {
                self.settings.max_halvings
            } else {
                0
            };
            for s in 0..substeps {
                let t0 = self.time + frame_time * s as f64 / substeps as f64;
                let t1 = self.time + frame_time * (s + 1) as f64 / substeps as f64;
                self.substep(t0, t1, h, halvings, &mut stats);
            }
            self.time += frame_time;
        }
        for cloth in &mut self.cloths {
            let (strain, site) = metrics::max_strain(&cloth.model, &cloth.state.positions);
            let speed = cloth.state.max_speed();
            stats.max_strain = stats.max_strain.max(strain);
            stats.max_speed = stats.max_speed.max(speed);
            let finite = cloth
                .state
                .positions
                .iter()
                .chain(&cloth.state.velocities)
                .all(|v| v.iter().all(|c| c.is_finite()));
            let cause = if !finite || strain.is_nan() {
                Some("a position or velocity is no longer a finite number".to_string())
            } else if strain > self.limits.max_strain {
                Some(format!(
                    "{site} is stretched by {:.0} % (limit {:.0} %)",
                    strain * 100.0,
                    self.limits.max_strain * 100.0
                ))
            } else if speed > self.limits.max_speed {
                Some(format!(
                    "a particle moves at {speed:.1} m/s (limit {:.1} m/s)",
                    self.limits.max_speed
                ))
            } else {
                None
            };
            if let Some(cause) = cause {
                let plain = Remedy {
                    substeps: substeps * 2,
                    substeps_at_least: false,
                    iterations_above: None,
                    max_iterations_above: None,
                    methods: Vec::new(),
                    stable_step: None,
                    check_constraints: false,
                };
                let remedy = match self.settings.method {
                    Method::Explicit => {
                        let stable = crate::solver::explicit::stable_step(&cloth.model);
                        Remedy {
                            substeps: (frame_time / stable).ceil() as usize,
                            substeps_at_least: true,
                            methods: vec![Method::Implicit, Method::Vbd],
                            stable_step: Some(stable),
                            ..plain
                        }
                    }
                    Method::Implicit => Remedy {
                        max_iterations_above: Some(self.settings.max_iterations),
                        check_constraints: true,
                        ..plain
                    },
                    Method::Xpbd | Method::Vbd | Method::Rapier | Method::QuasiNewton => Remedy {
                        iterations_above: Some(self.settings.iterations),
                        ..plain
                    },
                };
                return Err(Unstable {
                    frame: self.frame,
                    cloth: cloth.name.clone(),
                    cause,
                    remedy: Box::new(remedy),
                });
            }
        }
        Ok(stats)
    }
}
