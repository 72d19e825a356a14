//! weft-core: the cloth model (particles, springs, hinges, shear elements), its solvers and
//! contact. The model is built once (`ClothModel`), the state (`ClothState`) is what a solver
//! advances, and a `World` steps cloths against colliders frame by frame. `references` holds
//! the problems with analytic answers that every solver is tested against.

pub mod bodies;
pub mod collider;
pub mod contact;
pub mod elements;
pub mod forces;
pub mod hinge;
pub mod material;
pub mod mesh;
pub mod metrics;
pub mod model;
pub mod references;
pub mod self_collision;
pub mod solver;
pub mod sparse;
pub mod state;
pub mod world;

pub use bodies::{Bodies, BodyDesc};
pub use collider::{Collider, ColliderShape, Key, Track, VertexAnimation};
pub use material::Material;
pub use mesh::{MeshIssue, TriMesh};
pub use model::{BendingModel, ClothModel, ModelError};
pub use solver::{Air, Linearisation, Method, Solver, SolverSettings, StepStats};
pub use state::ClothState;
pub use world::{FrameStats, Remedy, StabilityLimits, Unstable, World};

/// weft's vector type: metres (or m/s, N), f64.
pub type Vec3 = nalgebra::Vector3<f64>;
