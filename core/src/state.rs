//! What a cloth is *doing*: positions and velocities, advanced by a solver.

use crate::model::ClothModel;
use crate::Vec3;

#[derive(Clone, Debug, PartialEq)]
pub struct ClothState {
    pub positions: Vec<Vec3>,
    pub velocities: Vec<Vec3>,
    /// Each hinge's plastic fold angle, where its friction's slider sits
    /// (`elements::fold_friction`), rad: what a fold held by friction keeps.
    pub fold_anchors: Vec<f64>,
}

impl ClothState {
    /// The cloth at its rest shape, not moving.
    pub fn at_rest(model: &ClothModel) -> Self {
        ClothState {
            positions: model.rest_positions.clone(),
            velocities: vec![Vec3::zeros(); model.particle_count()],
            fold_anchors: vec![0.0; model.hinges.v.len()],
        }
    }

    /// Mass-weighted centre.
    pub fn centre_of_mass(&self, model: &ClothModel) -> Vec3 {
        let mut sum = Vec3::zeros();
        for (x, m) in self.positions.iter().zip(&model.lumped_mass) {
            sum += x * *m;
        }
        sum / model.total_mass()
    }

    pub fn kinetic_energy(&self, model: &ClothModel) -> f64 {
        self.velocities
            .iter()
            .zip(&model.lumped_mass)
            .map(|(v, m)| 0.5 * m * v.norm_squared())
            .sum()
    }

    pub fn max_speed(&self) -> f64 {
        self.velocities.iter().map(|v| v.norm()).fold(0.0, f64::max)
    }
}
