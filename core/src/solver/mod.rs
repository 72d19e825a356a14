//! Solvers advance a `ClothState` by one substep. They own only scratch buffers, so any solver
//! runs any model, and the same model can be charted against several solvers.

pub mod explicit;
mod implicit;
mod quasi_newton;
mod rapier_peer;
pub mod vbd;
mod xpbd;

pub use explicit::ExplicitEuler;
pub use implicit::ImplicitEuler;
pub use quasi_newton::QuasiNewton;
pub use rapier_peer::RapierCloth;
pub use vbd::VertexBlockDescent;
pub use xpbd::Xpbd;

use serde::{Deserialize, Serialize};

use crate::collider::Collider;
use crate::model::ClothModel;
use crate::state::ClothState;
use crate::Vec3;

/// What the world around a cloth is during a substep.
pub struct Environment<'a> {
    pub gravity: Vec3,
    pub colliders: &'a [Collider],
    pub air: Air,
    /// Set where rigid bodies take the cloth's contact impulses (two-way coupling).
    pub coupling: Option<Coupling<'a>>,
}

/// Where a substep reports what its contacts pushed onto the colliders.
pub struct Coupling<'a> {
    /// The cloth's velocities at the substep's start.
    pub start_velocities: &'a [Vec3],
    pub reactions: &'a std::sync::Mutex<Vec<crate::contact::Reaction>>,
    pub h: f64,
}

/// Air: every triangle feels the drag of the air moving past it, shared by its three particles.
/// With u = v̄ − w the triangle's velocity relative to the wind (w evaluated at its centre), n its
/// normal and A its area:
/// - `pressure` (default): f = −(½ ρ C_d |u·n| + η) A (u·n) n, the pressure on a plate, along
///   its normal (what lifts a flag and flutters it);
/// - `formula-17`: Stadler's (2005) Formula 17, F = C₃ A |n·U| U with U = −u and C₃ = ½ ρ C_d: drag
///   along the relative wind, proportional to the area it sees (plus η A (u·n) n).
///
/// Under both, the normal part's coefficient is at least the swing's drag η_s (`Swing`):
/// max(½ ρ C_d |u·n|, η_s) + η.
///
/// `density = 0` and `viscosity = 0` is vacuum. A large η settles a scene to its static
/// equilibrium quickly without changing that equilibrium (dynamic relaxation).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Air {
    /// kg/m³ (1.2 at sea level and 20 °C).
    pub density: f64,
    /// Pressure-drag coefficient of a plate moving along its normal (about 1.2 for a square plate).
    pub drag_coefficient: f64,
    /// Linear drag per area and normal speed, N·s/m³ (0 for real air at cloth speeds).
    pub viscosity: f64,
    /// The drag on cloth that swings back and forth, which the steady law underestimates.
    pub swing: Swing,
    /// The air's own velocity (wind), m/s: drag acts on the cloth's velocity relative to it.
    /// Keyframed by the scene's `[[wind]]` keys where it has them.
    pub wind: [f64; 3],
    pub model: AirModel,
    /// Turbulence added to the wind.
    pub gust: Gust,
    /// Simulated time, s (set by the world each substep; the gusts move with it).
    #[serde(skip)]
    pub time: f64,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AirModel {
    #[default]
    Pressure,
    #[serde(rename = "formula-17")]
    Formula17,
}

/// The air's drag on cloth that swings back and forth (Keulegan and Carpenter 1958). A plate
/// whose motion reverses before it has travelled far against its width D meets its own edge
/// vortices and feels more than the steady drag: C_d = 10 KC^(-1/3) at the Keulegan–Carpenter
/// number KC = U T / D (U the speed's amplitude, T the period; Graham 1980's exponent for a
/// sharp-edged plate, Luhar and Nepf 2016's fit for flat blades). Over a cycle that drag does
/// the work of a linear drag of
///
///   η_s = 4 / (3π) · ρ · 10 · U^(2/3) (D / T)^(1/3),
///
/// which `Air` takes, at `speed`, as the least coefficient of the normal drag. A swing faster
/// than `speed` meets more drag in real air than η_s (the floor understates it), a slower one
/// less (where the cloth counts as still); a steady fall slower than η_s / (½ ρ C_d) (0.7 m/s
/// at the defaults) meets η_s too, which in real air it would not. The defaults are a draped
/// cloth's swing, the tablecloth's hanging corner (about 0.5 m wide, period 1.2–1.4 s), at
/// 5 cm/s: η_s = 0.50 N·s/m³. `speed = 0` turns it off.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Swing {
    /// The width D of what swings, m.
    pub width: f64,
    /// Its period T, s.
    pub period: f64,
    /// The speed amplitude U at which the linear law matches the swing's drag, m/s.
    pub speed: f64,
}

impl Default for Swing {
    fn default() -> Self {
        Swing {
            width: 0.5,
            period: 1.3,
            speed: 0.05,
        }
    }
}

impl Swing {
    /// C_d KC^(1/3) of a flat blade in oscillating flow (Luhar and Nepf 2016).
    pub const COEFFICIENT: f64 = 10.0;

    /// η_s in air of `density` (kg/m³), N·s/m³.
    pub fn drag(&self, density: f64) -> f64 {
        4.0 / (3.0 * std::f64::consts::PI)
            * density
            * Self::COEFFICIENT
            * self.speed.powf(2.0 / 3.0)
            * (self.width / self.period).cbrt()
    }
}

/// Turbulence: a smooth random velocity field of about `speed` (m/s, RMS per axis), coherent
/// over `length` (m) and changing over `period` (s): a sum of travelling sine modes with
/// directions, wave vectors and phases drawn from `seed` (the same seed, the same gusts).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gust {
    pub speed: f64,
    pub length: f64,
    pub period: f64,
    pub seed: u64,
}

impl Default for Gust {
    fn default() -> Self {
        Gust {
            speed: 0.0,
            length: 1.0,
            period: 1.0,
            seed: 1,
        }
    }
}

/// splitmix64: a well-mixed 64-bit sequence from a seed (Steele et al. 2014).
fn splitmix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

impl Gust {
    const MODES: usize = 8;

    /// The gust velocity at `x` and time `t`, m/s.
    pub fn at(&self, x: &Vec3, t: f64) -> Vec3 {
        if self.speed == 0.0 {
            return Vec3::zeros();
        }
        let mut state = self.seed;
        let unit = |state: &mut u64| {
            let z = 2.0 * splitmix(state) - 1.0;
            let a = std::f64::consts::TAU * splitmix(state);
            let r = (1.0 - z * z).sqrt();
            Vec3::new(r * a.cos(), r * a.sin(), z)
        };
        let mut sum = Vec3::zeros();
        for _ in 0..Self::MODES {
            let d = unit(&mut state);
            let k = unit(&mut state)
                * (std::f64::consts::TAU / self.length * (0.5 + splitmix(&mut state)));
            let w = std::f64::consts::TAU / self.period * (0.5 + splitmix(&mut state));
            let phase = std::f64::consts::TAU * splitmix(&mut state);
            sum += d * (k.dot(x) - w * t + phase).sin();
        }
        // Each mode contributes ⟨sin²⟩ = ½ spread over three axes.
        sum * (self.speed * (6.0 / Self::MODES as f64).sqrt())
    }
}

impl Default for Air {
    fn default() -> Self {
        Air {
            density: 1.2,
            drag_coefficient: 1.2,
            viscosity: 0.0,
            swing: Swing::default(),
            wind: [0.0; 3],
            model: AirModel::Pressure,
            gust: Gust::default(),
            time: 0.0,
        }
    }
}

impl Air {
    pub fn vacuum() -> Self {
        Air {
            density: 0.0,
            drag_coefficient: 0.0,
            ..Air::default()
        }
    }

    /// Whether the air exerts any force.
    pub fn acts(&self) -> bool {
        self.density > 0.0 || self.viscosity > 0.0
    }

    /// The least normal drag coefficient, N·s/m³: the swing's (`Swing::drag`).
    pub fn swing_drag(&self) -> f64 {
        self.swing.drag(self.density)
    }

    /// The first key out of range and what it must be, if any. Every value must be finite:
    /// TOML reads `inf` and `nan`, and an infinite density or gust reaches the solver as NaN.
    pub fn invalid(&self) -> Option<(&'static str, &'static str)> {
        let (s, g) = (&self.swing, &self.gust);
        let at_least_0 = |v: f64| v >= 0.0 && v.is_finite();
        let over_0 = |v: f64| v > 0.0 && v.is_finite();
        [
            ("density", at_least_0(self.density), "must be ≥ 0 kg/m³"),
            (
                "drag_coefficient",
                at_least_0(self.drag_coefficient),
                "must be ≥ 0",
            ),
            (
                "viscosity",
                at_least_0(self.viscosity),
                "must be ≥ 0 N·s/m³",
            ),
            (
                "wind",
                self.wind.iter().all(|w| w.is_finite()),
                "must be a finite velocity, m/s",
            ),
            ("swing.width", over_0(s.width), "must be > 0 m"),
            ("swing.period", over_0(s.period), "must be > 0 s"),
            (
                "swing.speed",
                at_least_0(s.speed),
                "must be ≥ 0 m/s (0: off)",
            ),
            (
                "gust.speed",
                at_least_0(g.speed),
                "must be ≥ 0 m/s (0: off)",
            ),
            ("gust.length", over_0(g.length), "must be > 0 m"),
            ("gust.period", over_0(g.period), "must be > 0 s"),
        ]
        .into_iter()
        .find(|&(_, ok, _)| !ok)
        .map(|(key, _, must)| (key, must))
    }

    pub fn wind(&self) -> Vec3 {
        Vec3::from(self.wind)
    }

    /// The wind at `x` now: the (keyframed) wind plus the gusts.
    pub fn wind_at(&self, x: &Vec3) -> Vec3 {
        self.wind() + self.gust.at(x, self.time)
    }

    /// Whether the wind changes in space or time (the gusts).
    pub fn gusty(&self) -> bool {
        self.gust.speed != 0.0
    }
}

/// Work a substep did, summed over a frame for the statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StepStats {
    pub substeps: usize,
    pub newton_iterations: usize,
    pub linear_iterations: usize,
    pub contacts: usize,
    /// Linear solves that stopped at `SolverSettings::max_iterations` with their residual still
    /// over ten times their tolerance: a substep with one is taken again as two halves where
    /// halvings are left.
    pub truncated_solves: usize,
}

impl std::ops::AddAssign for StepStats {
    fn add_assign(&mut self, o: Self) {
        self.substeps += o.substeps;
        self.newton_iterations += o.newton_iterations;
        self.linear_iterations += o.linear_iterations;
        self.contacts += o.contacts;
        self.truncated_solves += o.truncated_solves;
    }
}

/// The end of every solver's substep: the continuous pass for the impacts the substep did not
/// stop (from `previous`, the positions at its start), and the substep's statistics. The
/// colliders' reactions take the contact law with the damping the solver gave it
/// (`contact::step_coefficients`: `step_damping` is `contact::STEP_DAMPING` for `implicit`, 0
/// for the others).
#[allow(clippy::too_many_arguments)]
pub(crate) fn finish_substep(
    model: &ClothModel,
    env: &Environment,
    previous: &[Vec3],
    state: &mut ClothState,
    contacts: &crate::contact::Contacts,
    step_damping: f64,
    newton_iterations: usize,
    linear_iterations: usize,
) -> StepStats {
    let mut reactions = env.coupling.as_ref().map(|c| {
        let mut r = c.reactions.lock().unwrap();
        contacts.add_reactions(
            model,
            env.colliders,
            previous,
            c.start_velocities,
            &state.positions,
            &state.velocities,
            c.h,
            step_damping,
            &mut r,
        );
        r
    });
    let impacts = crate::collider::resolve_contacts(
        env.colliders,
        previous,
        &mut state.positions,
        &mut state.velocities,
        &model.pinned,
        &model.lumped_mass,
        model.material.thickness,
        model.material.friction,
        reactions.as_deref_mut().map(|r| r.as_mut_slice()),
    );
    let edge_impacts = crate::collider::resolve_edge_impacts(
        env.colliders,
        (&model.edges.a, &model.edges.b),
        previous,
        &mut state.positions,
        &mut state.velocities,
        &model.pinned,
        &model.lumped_mass,
        model.material.thickness,
        reactions.as_deref_mut().map(|r| r.as_mut_slice()),
    );
    StepStats {
        substeps: 1,
        newton_iterations,
        linear_iterations,
        contacts: contacts.len() + contacts.edges.len() + impacts + edge_impacts,
        truncated_solves: 0,
    }
}

pub trait Solver: Send {
    /// The name used in scene files and on the command line.
    fn name(&self) -> &'static str;
    /// Advances `state` by `dt` seconds, contacts included.
    fn step(
        &mut self,
        model: &ClothModel,
        state: &mut ClothState,
        env: &Environment,
        dt: f64,
    ) -> StepStats;
    /// What of this solver's scratch carries from one substep into the next (a warm start), for
    /// a checkpoint; `None` where the solver cannot be restored bit for bit.
    fn carried(&self) -> Option<Carried> {
        Some(Carried::default())
    }
    /// Puts back what `carried` gave.
    fn restore(&mut self, _carried: &Carried) {}
    /// Whether the solver steps from the cloth's state as it finds it, so that a substep can be
    /// taken again from the state it started at (`SolverSettings::max_halvings`). A solver that
    /// steps a world of its own (the rapier peer) cannot be sent back, and steps fixed substeps.
    fn steps_from_the_state(&self) -> bool {
        true
    }
}

/// A solver's state that outlives a substep, as plain numbers (see `Solver::carried`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Carried {
    pub vectors: Vec<Vec<[f64; 3]>>,
    pub scalars: Vec<f64>,
}

impl Carried {
    pub fn of(vectors: &[&[Vec3]], scalars: &[f64]) -> Self {
        Carried {
            vectors: vectors
                .iter()
                .map(|v| v.iter().map(|x| [x.x, x.y, x.z]).collect())
                .collect(),
            scalars: scalars.to_vec(),
        }
    }

    /// Copies vector `k` into `out` (which keeps its length if the checkpoint's differs).
    pub fn vector_into(&self, k: usize, out: &mut [Vec3]) {
        if let Some(v) = self.vectors.get(k) {
            for (o, x) in out.iter_mut().zip(v) {
                *o = Vec3::from(*x);
            }
        }
    }
}

/// The solver methods weft offers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Symplectic Euler: cheapest per substep, stable only below `explicit::stable_step`.
    Explicit,
    /// Backward Euler, Newton step(s) per substep, filtered preconditioned conjugate gradients.
    #[default]
    Implicit,
    /// Extended position-based dynamics, `iterations` Gauss–Seidel sweeps per substep.
    Xpbd,
    /// Vertex block descent, `iterations` coloured sweeps of per-vertex Newton steps per substep.
    Vbd,
    /// The peer: rapier3d's own soft-body cloth, `iterations` solver iterations per substep.
    Rapier,
    /// The implicit step solved by L-BFGS on a constant prefactored matrix, contacts as
    /// constraints: built for one or two substeps a frame; `iterations` at most per substep.
    #[serde(rename = "quasi-newton")]
    QuasiNewton,
}

impl Method {
    pub const ALL: [Method; 6] = [
        Method::Explicit,
        Method::Implicit,
        Method::QuasiNewton,
        Method::Xpbd,
        Method::Vbd,
        Method::Rapier,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Method::Explicit => "explicit",
            Method::Implicit => "implicit",
            Method::Xpbd => "xpbd",
            Method::Vbd => "vbd",
            Method::Rapier => "rapier",
            Method::QuasiNewton => "quasi-newton",
        }
    }

    /// The method a scene file's `method = "…"` names (serde's own names, which `name` gives
    /// back: a test holds the two together).
    pub fn parse(name: &str) -> Option<Method> {
        by_serde_name(name)
    }
}

/// The most halvings `max_halvings` may ask for.
pub const MAX_HALVINGS: usize = 8;

/// Where implicit Euler's first Newton iterate linearises the forces (`[solver] linearise_at`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Linearisation {
    /// At the substep's start x₀ (Baraff & Witkin 1998).
    Start,
    /// At the inertial prediction x₀ + h v₀, which a long step lands nearer: Newton's first
    /// iterate from v₁ = v₀, at the same cost. The folds' friction stays linearised at x₀ (a
    /// slider sticking there can look slipping at the prediction, and the cloth would never
    /// settle), and a substep whose prediction stretches the cloth far is linearised at x₀.
    /// The default. At 12 substeps it draped the tablecloth as near the converged drape as
    /// `Start` at 16 or nearer, at 0.84–1.0× the CPU time (N = 40, three specimens: 12.42
    /// against 12.73, converged 12.24; N = 80: 9.58 against 9.61), but N = 20 (12 cm elements)
    /// fell into a stiff fold mode, 31.2 against `Start`'s 17.9, converged 16.9; at the default
    /// 4 substeps N = 20 drapes 21.2 (`docs/measurements.md`, 2026-12-25).
    #[default]
    Prediction,
}

impl Linearisation {
    pub const ALL: [Linearisation; 2] = [Linearisation::Start, Linearisation::Prediction];

    pub fn name(self) -> &'static str {
        match self {
            Linearisation::Start => "start",
            Linearisation::Prediction => "prediction",
        }
    }

    /// The setting a scene file's `linearise_at = "…"` names (serde's own names).
    pub fn parse(name: &str) -> Option<Linearisation> {
        by_serde_name(name)
    }
}

/// The unit variant serde names `name` (as a scene file would), or `None`.
fn by_serde_name<'de, T: Deserialize<'de>>(name: &'de str) -> Option<T> {
    use serde::de::IntoDeserializer;
    let text: serde::de::value::StrDeserializer<'de, serde::de::value::Error> =
        name.into_deserializer();
    T::deserialize(text).ok()
}

/// Solver settings shared by scene files and the command line.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSettings {
    pub method: Method,
    /// Substeps per frame (each halved where it changes a strain too fast, below). The default,
    /// 4, is `implicit`'s; the other methods are stable or accurate at other counts
    /// (`docs/model.md`, "Solvers").
    pub substeps: usize,
    /// A substep that changes any stretch strain (l/l₀ − 1 of a yarn or an edge) by more than
    /// this is taken again as two halves, each of which may be halved again, at most
    /// `max_halvings` times: the step follows the cloth's fastest stretching (an impact, a
    /// jerk), and a cloth that moves smoothly pays for its `substeps` alone.
    pub max_strain_change: f64,
    /// At most this many halvings of a substep (0: every substep as it is).
    pub max_halvings: usize,
    /// Relative residual at which the linear solve stops.
    pub tolerance: f64,
    /// Most linear iterations per Newton iteration. A substep whose solve stops here with its
    /// residual still over ten times `tolerance` is halved like one that stretches too fast
    /// (while halvings are left): the shorter step's system is better conditioned, and a
    /// truncated solve is no longer the implicit step.
    pub max_iterations: usize,
    /// Most Newton iterations per substep (implicit Euler).
    pub newton_iterations: usize,
    /// Sweeps per substep (xpbd, vbd).
    pub iterations: usize,
    /// Newton stops once its update moves no particle by more than this fraction of the
    /// shortest edge (quasi-Newton once it also changes no velocity by more than 0.1 mm/s).
    pub newton_tolerance: f64,
    /// Where implicit Euler's first Newton iterate linearises the forces.
    pub linearise_at: Linearisation,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            method: Method::Implicit,
            substeps: 4,
            max_strain_change: 0.005,
            max_halvings: 3,
            tolerance: 1e-3,
            max_iterations: 200,
            newton_iterations: 1,
            newton_tolerance: 1e-3,
            iterations: 10,
            linearise_at: Linearisation::Prediction,
        }
    }
}

impl SolverSettings {
    /// `method` at `substeps` a frame and `iterations` a substep, the rest at their defaults.
    pub fn of(method: Method, substeps: usize, iterations: usize) -> Self {
        SolverSettings {
            method,
            substeps,
            iterations,
            ..Default::default()
        }
    }

    /// The first setting out of its range, as (its `[solver]` key, what it must be), or `None`.
    /// Scene files and command-line flags are checked by this one rule, each worded by its reader.
    pub fn invalid(&self) -> Option<(&'static str, String)> {
        let counts = [
            ("substeps", self.substeps),
            ("iterations", self.iterations),
            ("newton_iterations", self.newton_iterations),
            ("max_iterations", self.max_iterations),
        ];
        if let Some((key, _)) = counts.iter().find(|(_, n)| *n == 0) {
            return Some((key, "must be at least 1".into()));
        }
        if self.max_halvings > MAX_HALVINGS {
            return Some((
                "max_halvings",
                format!(
                    "must be at most {MAX_HALVINGS} (a substep split {} ways), not {}",
                    1 << MAX_HALVINGS,
                    self.max_halvings
                ),
            ));
        }
        if !(self.max_strain_change > 0.0 && self.max_strain_change.is_finite()) {
            return Some((
                "max_strain_change",
                format!(
                    "must be a positive strain (0.005 is half a percent), not {}",
                    self.max_strain_change
                ),
            ));
        }
        for (key, t) in [
            ("tolerance", self.tolerance),
            ("newton_tolerance", self.newton_tolerance),
        ] {
            if !(t > 0.0 && t < 1.0) {
                return Some((
                    key,
                    format!("must lie between 0 and 1 (a relative residual), not {t}"),
                ));
            }
        }
        None
    }

    pub fn build(&self, model: &ClothModel) -> Box<dyn Solver> {
        match self.method {
            Method::Explicit => Box::new(ExplicitEuler::new(model)),
            Method::Xpbd => Box::new(Xpbd::new(model, self.iterations)),
            Method::Vbd => Box::new(VertexBlockDescent::new(model, self.iterations)),
            Method::Rapier => Box::new(RapierCloth::new(self.iterations)),
            Method::QuasiNewton => Box::new(QuasiNewton::new(
                model,
                self.iterations,
                self.newton_tolerance,
            )),
            Method::Implicit => Box::new(ImplicitEuler::new(
                model,
                self.tolerance,
                self.max_iterations,
                self.newton_iterations,
                self.newton_tolerance,
                self.linearise_at,
            )),
        }
    }
}

#[cfg(test)]
mod names {
    use super::{Linearisation, Method};

    /// `all` holds each variant once (`index` numbers them, `count` in all), and each `name`
    /// parses back to its variant.
    fn check_names<T: Copy + PartialEq + std::fmt::Debug>(
        all: &[T],
        count: usize,
        index: impl Fn(T) -> usize,
        name: impl Fn(T) -> &'static str,
        parse: impl Fn(&str) -> Option<T>,
    ) {
        let mut seen = vec![false; count];
        for &v in all {
            assert!(!std::mem::replace(&mut seen[index(v)], true), "{v:?} twice");
            assert_eq!(parse(name(v)), Some(v), "{}", name(v));
        }
        assert!(seen.iter().all(|&s| s), "{all:?} misses a variant");
    }

    /// Every method and linearisation is in `ALL` once (the matches fail to compile when a
    /// variant is added), and the name the CLI and the help print is the one a scene file's
    /// serde parses back to it; names serde does not know do not parse.
    #[test]
    fn every_name_is_the_one_scene_files_use() {
        let method_index = |m: Method| match m {
            Method::Explicit => 0,
            Method::Implicit => 1,
            Method::Xpbd => 2,
            Method::Vbd => 3,
            Method::Rapier => 4,
            Method::QuasiNewton => 5,
        };
        check_names(&Method::ALL, 6, method_index, Method::name, Method::parse);
        let linearisation_index = |l: Linearisation| match l {
            Linearisation::Start => 0,
            Linearisation::Prediction => 1,
        };
        check_names(
            &Linearisation::ALL,
            2,
            linearisation_index,
            Linearisation::name,
            Linearisation::parse,
        );
        for wrong in ["", "Implicit", "quasi_newton", "quasinewton", "newton"] {
            assert_eq!(Method::parse(wrong), None, "{wrong}");
        }
        assert_eq!(Linearisation::parse("Start"), None);
    }
}

/// What the solvers' matrix tests run on (`implicit.rs`, `vbd.rs`).
#[cfg(test)]
pub(crate) mod fixtures {
    use crate::material::{Material, Membrane};
    use crate::mesh::grid;
    use crate::model::{BendingModel, ClothModel};
    use crate::Vec3;

    /// One model at positions where Gauss–Newton's dropped terms vanish.
    pub(crate) struct Case {
        pub label: String,
        pub model: ClothModel,
        pub x: Vec<Vec3>,
        /// Bending by plates in the card-like material, where the plate's block is a majorant.
        pub plates: bool,
        /// The folds' friction sliders, where the hinges are (sticking, with no moment yet: a
        /// moment's τ ∂²θ/∂x² is a dropped term).
        pub anchors: Vec<f64>,
    }

    impl Case {
        /// The elastic and fold-friction force at `y`, no damping.
        pub fn force(&self, y: &[Vec3]) -> Vec<Vec3> {
            let n = self.model.particle_count();
            let mut f = vec![Vec3::zeros(); n];
            let (v, anchors) = (vec![Vec3::zeros(); n], Some(&self.anchors[..]));
            crate::forces::elastic_with(&self.model, y, &v, anchors, &mut f, &mut Vec::new());
            f
        }
    }

    /// A 5 × 5 grid bent into a quarter cylinder (its hinges have rest angles), at 1.01 × its
    /// rest positions: a uniform scale keeps every angle (hinge moments zero), stretches every
    /// yarn (the transverse parts live) and keeps the yarns orthogonal (no shear force). For
    /// edge springs and triangles, hinges and plates, in cotton and in a card-like plate (stiff
    /// in bending, soft in stretch, so bending carries the normal stiffness); with fold friction
    /// (sticking: its springs add to the bending stiffness), no damping.
    pub(crate) fn curved_cases() -> Vec<Case> {
        let mut mesh = grid(0.4, 5, 0.0);
        let r = 0.4 / std::f64::consts::FRAC_PI_2;
        for p in &mut mesh.positions {
            let a = (p.x + 0.2) / r;
            *p = Vec3::new(r * a.sin(), r * (1.0 - a.cos()), p.z);
        }
        let card = Material {
            bending: 0.5,
            stretch: 50.0,
            shear: 20.0,
            ..Material::cotton()
        };
        let mut cases = Vec::new();
        for membrane in [Membrane::EdgeSprings, Membrane::Triangles] {
            for (name, base) in [("cotton", Material::cotton()), ("card", card.clone())] {
                for bending in [BendingModel::Hinges, BendingModel::ShapeOperator] {
                    let material = Material {
                        membrane,
                        bending_hysteresis: 0.1 * base.bending,
                        damping: 0.0,
                        ..base.clone()
                    };
                    let model = ClothModel::new(&mesh, &material, &[], bending).unwrap();
                    let x = model.rest_positions.iter().map(|p| p * 1.01).collect();
                    let anchors = vec![0.0; model.hinges.v.len()];
                    cases.push(Case {
                        label: format!("{membrane:?}, {bending:?}, {name}"),
                        model,
                        x,
                        plates: bending == BendingModel::ShapeOperator && name == "card",
                        anchors,
                    });
                }
            }
        }
        cases
    }
}
