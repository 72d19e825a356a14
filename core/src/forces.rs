//! Forces evaluated directly from the state, for the solvers that take them explicitly (explicit
//! Euler) and for the parts every solver shares (air drag). The implicit solver assembles the same
//! elements with their stiffness in `solver::implicit`.

use crate::elements;
use crate::model::ClothModel;
use crate::solver::Air;
use crate::Vec3;

/// Adds the elastic forces of every spring, hinge and shear element at `x`, each with its
/// Rayleigh damping −β K_e v (β = the material's damping, K_e the element's stiffness).
pub fn elastic(model: &ClothModel, x: &[Vec3], v: &[Vec3], f: &mut [Vec3]) {
    let beta = model.material.damping;
    for springs in [&model.stretch, &model.bend_springs] {
        for i in 0..springs.len() {
            let (a, b) = (springs.a[i] as usize, springs.b[i] as usize);
            let (fa, ke) = elements::spring(springs, i, x);
            let fa = fa + ke * (v[b] - v[a]) * beta;
            f[a] += fa;
            f[b] -= fa;
        }
    }
    for i in 0..model.hinges.v.len() {
        let (fh, g, k) = elements::hinge(&model.hinges, i, x);
        let vs = model.hinges.v[i].map(|j| j as usize);
        let rate: f64 = (0..4).map(|a| g[a].dot(&v[vs[a]])).sum();
        for a in 0..4 {
            f[vs[a]] += fh[a] - g[a] * (beta * k * rate);
        }
    }
    for t in 0..model.shear.v.len() {
        let (fs, g, k) = elements::shear(&model.shear, t, x);
        let vs = model.shear.v[t].map(|j| j as usize);
        let rate: f64 = (0..3).map(|a| g[a].dot(&v[vs[a]])).sum();
        for a in 0..3 {
            f[vs[a]] += fs[a] - g[a] * (beta * k * rate);
        }
    }
}

/// Each particle's normal scaled by one third of its triangles' area (m²).
pub fn area_normals(model: &ClothModel, x: &[Vec3], out: &mut [Vec3]) {
    out.iter_mut().for_each(|a| *a = Vec3::zeros());
    for t in &model.triangles {
        let [a, b, c] = t.map(|i| x[i as usize]);
        let share = (b - a).cross(&(c - a)) / 6.0;
        for &i in t {
            out[i as usize] += share;
        }
    }
}

/// The air's drag coefficient on a particle: f = −c (v·n) n with c = (½ ρ C_d |v·n| + η) A.
/// Returns (c, n); c = 0 in vacuum.
#[inline]
pub fn drag(air: &Air, area_normal: &Vec3, v: &Vec3) -> (f64, Vec3) {
    let area = area_normal.norm();
    if !air.acts() || area == 0.0 {
        return (0.0, Vec3::zeros());
    }
    let n = area_normal / area;
    let c = (0.5 * air.density * air.drag_coefficient * v.dot(&n).abs() + air.viscosity) * area;
    (c, n)
}
