//! Forces of the model's elements and their stiffness (−∂f/∂x), kept positive semi-definite so
//! that implicit solvers get a symmetric positive-definite system.

use nalgebra::Matrix3;

use crate::hinge;
use crate::model::{Hinges, ShearElements, Springs};
use crate::Vec3;

/// Spring `s`: force on `a` (the force on `b` is its negative) and the block `K_e` with
/// `K_aa = K_bb = K_e`, `K_ab = K_ba = −K_e`:
/// `f_a = k (l − l₀) d̂`, `K_e = k [d̂d̂ᵀ + max(0, 1 − l₀/l)(I − d̂d̂ᵀ)]` (the transverse term is
/// dropped in compression, where it would make the system indefinite).
#[inline]
pub fn spring(s: &Springs, i: usize, x: &[Vec3]) -> (Vec3, Matrix3<f64>) {
    let (a, b) = (s.a[i] as usize, s.b[i] as usize);
    let d = x[b] - x[a];
    let l = d.norm();
    let k = s.stiffness[i];
    let rest = s.rest_length[i];
    let n = d / l;
    let nn = n * n.transpose();
    let transverse = (1.0 - rest / l).max(0.0);
    let ke = (nn + (Matrix3::identity() - nn) * transverse) * k;
    (n * (k * (l - rest)), ke)
}

/// Hinge `h`: forces on its four vertices, f_i = −k (θ − θ₀) ∂θ/∂x_i, and the gradient g with
/// the Gauss–Newton stiffness K_ij = k g_i g_jᵀ.
#[inline]
pub fn hinge(hs: &Hinges, i: usize, x: &[Vec3]) -> ([Vec3; 4], [Vec3; 4], f64) {
    let v = hs.v[i];
    let p = v.map(|j| x[j as usize]);
    let (theta, g) = hinge::angle_and_gradient(&p);
    let k = hs.stiffness[i];
    let delta = hinge_excess(theta, hs.rest_angle[i]);
    (g.map(|gi| gi * (-k * delta)), g, k)
}

/// Shear element `t`: forces f_i = −k C ∇_i C with C = w_u·w_v, ∇_i C = du_i w_v + dv_i w_u,
/// and the gradient for the Gauss–Newton stiffness K_ij = k ∇_iC ∇_jCᵀ.
#[inline]
pub fn shear(se: &ShearElements, t: usize, x: &[Vec3]) -> ([Vec3; 3], [Vec3; 3], f64) {
    let (c, g) = shear_condition(se, t, x);
    let k = se.stiffness[t];
    (g.map(|gi| gi * (-k * c)), g, k)
}

/// The shear condition C = w_u·w_v of element `t` and its gradient ∇_i C.
#[inline]
pub fn shear_condition(se: &ShearElements, t: usize, x: &[Vec3]) -> (f64, [Vec3; 3]) {
    let v = se.v[t];
    let p = v.map(|j| x[j as usize]);
    let (du, dv) = (se.du[t], se.dv[t]);
    let wu = p[0] * du[0] + p[1] * du[1] + p[2] * du[2];
    let wv = p[0] * dv[0] + p[1] * dv[1] + p[2] * dv[2];
    (wu.dot(&wv), [0, 1, 2].map(|i| wv * du[i] + wu * dv[i]))
}

/// A hinge's angle away from its rest angle, the short way round (−π, π].
#[inline]
pub fn hinge_excess(theta: f64, rest: f64) -> f64 {
    let mut delta = theta - rest;
    if delta > std::f64::consts::PI {
        delta -= 2.0 * std::f64::consts::PI;
    } else if delta < -std::f64::consts::PI {
        delta += 2.0 * std::f64::consts::PI;
    }
    delta
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::Material;
    use crate::mesh::grid;
    use crate::model::{BendingModel, ClothModel};

    /// Total elastic energy, for checking forces against its finite-difference gradient.
    fn energy(m: &ClothModel, x: &[Vec3]) -> f64 {
        let mut e = 0.0;
        for i in 0..m.stretch.len() {
            let l = (x[m.stretch.b[i] as usize] - x[m.stretch.a[i] as usize]).norm();
            e += 0.5 * m.stretch.stiffness[i] * (l - m.stretch.rest_length[i]).powi(2);
        }
        for i in 0..m.hinges.v.len() {
            let p = m.hinges.v[i].map(|j| x[j as usize]);
            e += 0.5 * m.hinges.stiffness[i] * (hinge::angle(&p) - m.hinges.rest_angle[i]).powi(2);
        }
        for t in 0..m.shear.v.len() {
            let p = m.shear.v[t].map(|j| x[j as usize]);
            let wu: Vec3 = (0..3).map(|k| p[k] * m.shear.du[t][k]).sum();
            let wv: Vec3 = (0..3).map(|k| p[k] * m.shear.dv[t][k]).sum();
            e += 0.5 * m.shear.stiffness[t] * wu.dot(&wv).powi(2);
        }
        e
    }

    #[test]
    fn forces_are_minus_energy_gradient() {
        let mesh = grid(1.0, 3, 0.0);
        let m = ClothModel::new(&mesh, &Material::cotton(), &[], BendingModel::Hinges).unwrap();
        let x: Vec<Vec3> = m
            .rest_positions
            .iter()
            .enumerate()
            .map(|(i, p)| {
                p + Vec3::new(
                    0.01 * (i as f64 * 1.3).sin(),
                    0.05 * (i as f64 * 0.7).cos(),
                    0.02 * (i as f64).sin(),
                )
            })
            .collect();
        let mut f = vec![Vec3::zeros(); x.len()];
        for i in 0..m.stretch.len() {
            let (fa, _) = spring(&m.stretch, i, &x);
            f[m.stretch.a[i] as usize] += fa;
            f[m.stretch.b[i] as usize] -= fa;
        }
        for i in 0..m.hinges.v.len() {
            let (fh, _, _) = hinge(&m.hinges, i, &x);
            for (k, &j) in m.hinges.v[i].iter().enumerate() {
                f[j as usize] += fh[k];
            }
        }
        for t in 0..m.shear.v.len() {
            let (fs, _, _) = shear(&m.shear, t, &x);
            for (k, &j) in m.shear.v[t].iter().enumerate() {
                f[j as usize] += fs[k];
            }
        }
        let h = 1e-7;
        for i in [0usize, 5, 10] {
            for k in 0..3 {
                let (mut a, mut b) = (x.clone(), x.clone());
                a[i][k] += h;
                b[i][k] -= h;
                let fd = -(energy(&m, &a) - energy(&m, &b)) / (2.0 * h);
                assert!(
                    (fd - f[i][k]).abs() < 1e-5 * (1.0 + fd.abs()),
                    "vertex {i}, axis {k}: {fd} vs {}",
                    f[i][k]
                );
            }
        }
    }
}
