//! Wang, O'Brien & Ramamoorthi (2011), "Data-Driven Elastic Models for Cloth": ten measured
//! fabrics, as published with ARCSim (Narain, Samii & O'Brien 2012, `materials/*.json`) and as
//! ARCSim evaluates them (`src/dde.cpp`, `src/physics.cpp`, `src/conf.cpp`), turned into weft's
//! material: the same strip, sheared specimen and bent specimen give the same forces in both.
//!
//! What ARCSim does with the numbers:
//! - `stretching`: six rows (c11, c12, c22, c33). Row 0 holds at zero strain; rows 1–5 hold at a
//!   principal stretch of 7/6 along 0, 22.5, 45, 67.5 and 90° of the material's u axis. Between
//!   them the coefficients are interpolated linearly in the largest principal stretch w
//!   (weight s = 6 (w − 1), clamped to [0, 1]) and in that stretch's direction; each result is
//!   clamped at zero and doubled: k = 2 max(0, ·). The membrane's forces are those of the energy
//!   ½ k₀ G₀₀² + k₁ G₀₀ G₁₁ + ½ k₂ G₁₁² + k₃ G₀₁² per rest area, G the Green strain, with k
//!   held fixed (a secant law): `stretching_force` doubles the shear term against
//!   `stretching_energy`, and the force is what moves the cloth.
//! - `bending`: three rows (edges along u, at 45°, along v) of five samples at curvatures
//!   κ = 0, 10, 20, 30, 40 m⁻¹ (ARCSim's κ = θ l / (A₀ + A₁), halved and divided by 5 m⁻¹ to
//!   index them), linear between, the last held beyond. A hinge's energy is
//!   ke l² θ² / (8 (A₀ + A₁)), which on a uniformly bent mesh is ½ (ke / 4) κ² per area: the
//!   rigidity is B = ke / 4, moment M(κ) = ke(κ) κ / 4.
//!
//! So in weft (u is the warp: a mesh with the same UVs is cut the same way in both):
//! - warp tension of a strip with free sides, T(ε) = (1 + ε)(ε + ε²/2)(k₀ − k₁²/k₂), and the
//!   weft's with k₂ − k₁²/k₀, k at stretch 1 + ε along 0° (90°);
//! - shear under trellising (unit yarns, G₀₁ = sin φ / 2, principal stretch √(1 + sin φ) at
//!   45°): F(φ) = (k₃ / 2) sin φ;
//! - bending along the warp (an edge along v, curvature along u) from the 90° row, along the
//!   weft from the 0° row.
//!
//! Dropped, because weft's membrane has none of them: the Poisson coupling k₁ (only its effect on
//! a free strip is kept), the 22.5° and 67.5° rows, shear's dependence on stretch, the 45°
//! bending row (weft interpolates warp and weft), and compression's own law (tension mirrored).
//! The data's oddities are handled here and reported by `notes`: a negative c12 is clamped to
//! zero by ARCSim (navy-sparkle-sweat's non-positive-definite row 0 becomes positive definite),
//! and a bending sample whose moment falls below the one before (a falling moment has no stable
//! fold) is dropped: the rigidity of the last rising sample holds beyond it.

use serde::{Deserialize, Serialize};
use weft_core::material::{BendingCurve, Material, ShearCurve, StretchCurve};

/// The data of one fabric, as in its ARCSim file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wang2011 {
    /// Areal density, kg/m².
    pub density: f64,
    /// Rows (c11, c12, c22, c33), N/m: row 0 at rest, rows 1–5 at stretch 7/6 along 0–90°.
    pub stretching: [[f64; 4]; 6],
    /// Rows for edges along u, at 45° and along v; samples at κ = 0, 10, 20, 30, 40 m⁻¹; N·m.
    pub bending: [[f64; 5]; 3],
}

/// The principal stretch at which rows 1–5 hold.
pub const SAMPLE_STRETCH: f64 = 7.0 / 6.0;
/// The curvatures of the bending samples, 1/m.
pub const BENDING_CURVATURES: [f64; 5] = [0.0, 10.0, 20.0, 30.0, 40.0];

/// The warp is u: curvature along the warp bends edges along v (row 2), the weft's row 0.
const WARP_ROW: usize = 2;
const WEFT_ROW: usize = 0;

impl Wang2011 {
    /// ARCSim's k = 2 max(0, c) at largest principal stretch `w` along `row` (1 for 0°, 3 for
    /// 45°, 5 for 90°).
    pub fn coefficients(&self, w: f64, row: usize) -> [f64; 4] {
        let s = (6.0 * (w - 1.0)).clamp(0.0, 1.0);
        let (a, b) = (self.stretching[0], self.stretching[row]);
        [0, 1, 2, 3].map(|i| 2.0 * ((1.0 - s) * a[i] + s * b[i]).max(0.0))
    }

    /// Tension per width (N/m) of a strip with free sides at strain `e` ≥ 0, pulled along u
    /// (`weft` false) or v.
    pub fn tension(&self, e: f64, weft: bool) -> f64 {
        let (along, coupling, across) = self.strip(1.0 + e, weft);
        // Free sides: the cross Green strain −k₁ g / k_across, but a strip narrows at most to
        // 30 % of its width (a Poisson ratio above 1 at large strain would pass zero width).
        let g = e + 0.5 * e * e;
        let cross = if across > 0.0 {
            (-coupling * g / across).max(0.5 * (0.3f64 * 0.3 - 1.0))
        } else {
            0.0
        };
        (1.0 + e) * (along * g + coupling * cross)
    }

    /// k along the pull, k₁, and k across it, at stretch `w` along u (or v for the weft).
    fn strip(&self, w: f64, weft: bool) -> (f64, f64, f64) {
        let k = self.coefficients(w, if weft { 5 } else { 1 });
        if weft {
            (k[2], k[1], k[0])
        } else {
            (k[0], k[1], k[2])
        }
    }

    /// Shear force per length (N/m) under trellising by `phi` radians.
    pub fn shear_force(&self, phi: f64) -> f64 {
        let s = phi.sin().abs();
        0.5 * self.coefficients((1.0 + s).sqrt(), 3)[3] * s
    }

    /// The rigidity B = ke / 4 (N·m) of bending row `row` at curvature `k` as ARCSim reads it.
    pub fn rigidity(&self, row: usize, k: f64) -> f64 {
        let x = (k.abs() / 10.0).min(4.0);
        let i = (x as usize).min(3);
        let f = x - i as f64;
        let d = self.bending[row];
        0.25 * ((1.0 - f) * d[i] + f * d[i + 1]).max(0.0)
    }

    /// The samples of a bending row kept: those up to the first whose moment falls.
    pub fn kept_samples(&self, row: usize) -> usize {
        let m: Vec<f64> = (0..5)
            .map(|j| self.rigidity(row, BENDING_CURVATURES[j]) * BENDING_CURVATURES[j])
            .collect();
        (1..5).find(|&j| m[j] < m[j - 1]).unwrap_or(5)
    }

    /// What weft keeps of this data, and what it dropped, in words.
    pub fn notes(&self) -> Vec<String> {
        let mut notes = Vec::new();
        for (i, row) in self.stretching.iter().enumerate() {
            if row[1] < 0.0 {
                notes.push(format!(
                    "stretching row {i}: c12 = {} < 0 is clamped to 0 (as ARCSim does)",
                    row[1]
                ));
            }
            if row[3] < 0.0 {
                notes.push(format!(
                    "stretching row {i}: c33 = {} < 0 is clamped to 0 (as ARCSim does)",
                    row[3]
                ));
            }
        }
        for (row, name) in [(0, "0°"), (1, "45°"), (2, "90°")] {
            let kept = self.kept_samples(row);
            if kept < 5 {
                notes.push(format!(
                    "bending row {name}: the moment falls at κ = {} m⁻¹; the rigidity at {} m⁻¹ holds beyond",
                    BENDING_CURVATURES[kept],
                    BENDING_CURVATURES[kept - 1]
                ));
            }
        }
        notes
    }

    /// weft's material for this data. `base` gives what the data does not hold (damping,
    /// friction, thickness, bending hysteresis); everything the data holds is replaced.
    pub fn material(&self, base: &Material) -> Material {
        // Points dense where the laws curve most (near zero, where the interpolation in stretch
        // starts, and up to the knee at stretch 7/6), coarser beyond.
        let strains = grid(&[
            (0.01, 0.0005),
            (0.05, 0.0025),
            (1.0 / 6.0, 0.005),
            (0.5, 0.02),
        ]);
        let tensile = |weft: bool| StretchCurve {
            tension: monotone(strains.iter().map(|&e| self.tension(e, weft)).collect()),
            strain: strains.clone(),
            polynomial: Vec::new(),
        };
        // Shear angles in degrees: the knee is at sin φ = 0.3611 (21.2°).
        let angles = grid(&[(2.0, 0.1), (22.0, 0.5), (60.0, 2.0)]);
        let shear = ShearCurve {
            force: monotone(
                angles
                    .iter()
                    .map(|a| self.shear_force(a.to_radians()))
                    .collect(),
            ),
            angle: angles,
            polynomial: Vec::new(),
        };
        // Curvatures: M is quadratic between the samples; then a point far out so that the
        // last segment carries the held rigidity's slope.
        let mut curvatures = grid(&[(40.0, 0.5)]);
        curvatures.push(400.0);
        // B(κ) with the falling samples dropped: beyond the last kept one its rigidity holds.
        let bending = |row: usize| {
            let last = BENDING_CURVATURES[self.kept_samples(row) - 1];
            BendingCurve {
                moment: monotone(
                    curvatures
                        .iter()
                        .map(|&k| self.rigidity(row, k.min(last)) * k)
                        .collect(),
                ),
                curvature: curvatures.clone(),
                polynomial: Vec::new(),
            }
        };
        let warp = tensile(false);
        let weft = tensile(true);
        Material {
            density: self.density,
            stretch: self.tension_modulus(false),
            stretch_weft: Some(self.tension_modulus(true)),
            shear: self.coefficients(1.0, 3)[3] * 0.5,
            bending: self.rigidity(WARP_ROW, 0.0),
            bending_weft: Some(self.rigidity(WEFT_ROW, 0.0)),
            stretch_curve: Some(warp),
            stretch_curve_weft: Some(weft),
            shear_curve: Some(shear),
            bending_curve: Some(bending(WARP_ROW)),
            bending_curve_weft: Some(bending(WEFT_ROW)),
            stretch_law: Default::default(),
            quintic_strain: None,
            membrane: Default::default(),
            ..base.clone()
        }
    }

    /// The strip's modulus at zero strain, dT/dε (N/m).
    pub fn tension_modulus(&self, weft: bool) -> f64 {
        let (along, coupling, across) = self.strip(1.0, weft);
        if across > 0.0 {
            along - coupling * coupling / across
        } else {
            along
        }
    }
}

/// Points from 0 in steps of `step` up to each `end` in turn.
fn grid(spans: &[(f64, f64)]) -> Vec<f64> {
    let mut x = vec![0.0];
    for &(end, step) in spans {
        let from = *x.last().unwrap();
        let n = ((end - from) / step).round().max(1.0) as usize;
        x.extend((1..=n).map(|i| from + (end - from) * i as f64 / n as f64));
    }
    x
}

/// The running maximum: a response that would fall between points (a secant stiffness that
/// drops faster than the deformation grows) is held level instead.
fn monotone(mut y: Vec<f64>) -> Vec<f64> {
    for i in 1..y.len() {
        y[i] = y[i].max(y[i - 1]);
    }
    y
}

#[cfg(test)]
mod tests {
    //! Against ARCSim itself: its evaluation of the data (`evaluate_stretching_sample`,
    //! `bending_stiffness`) and its element forces (`stretching_force`, the hinge energy), ported
    //! line by line below and applied to a deformed patch; weft's curves must give the same
    //! tension, shear force and moment.
    use super::*;

    type M2 = [[f64; 2]; 2];
    /// A grid node by its (i, j).
    type Node = (i64, i64);

    /// `evaluate_stretching_sample`: the data's k at Green strain `g`.
    fn arcsim_sample(g: M2, d: &Wang2011) -> [f64; 4] {
        let (a, b, dd) = (2.0 * g[0][0] + 1.0, 2.0 * g[1][0], 2.0 * g[1][1] + 1.0);
        let det = (4.0 * b * b + (a - dd) * (a - dd)).sqrt();
        let l1 = 0.5 * (a + dd + det);
        let v = if b != 0.0 {
            let (v0, v1) = (l1 - dd, b);
            let n = (v0 * v0 + v1 * v1).sqrt();
            [v0 / n, v1 / n]
        } else if a >= dd {
            [1.0, 0.0]
        } else {
            [0.0, 1.0]
        };
        let w0 = l1.sqrt();
        let mut angle = (v[1].atan2(v[0]) / std::f64::consts::PI).abs() * 8.0;
        angle = angle.clamp(0.0, 4.0 - 1e-6);
        let angle_id = angle as usize;
        let aw = angle - angle_id as f64;
        let sw = ((w0 - 1.0) * 6.0).clamp(0.0, 1.0 - 1e-6);
        // d[0][*] is row 0 in every direction, d[1][i] row i + 1.
        let d0 = d.stretching[0];
        let (d1a, d1b) = (d.stretching[angle_id + 1], d.stretching[angle_id + 2]);
        [0, 1, 2, 3].map(|l| {
            let e = d0[l] * (1.0 - sw) * (1.0 - aw)
                + d1a[l] * sw * (1.0 - aw)
                + d0[l] * (1.0 - sw) * aw
                + d1b[l] * sw * aw;
            2.0 * e.max(0.0)
        })
    }

    /// `stretching_force` of one triangle with material coordinates `u` and world positions
    /// `x` (in the plane): the force on each vertex, −A ∇e.
    fn arcsim_force(u: [[f64; 2]; 3], x: [[f64; 2]; 3], d: &Wang2011) -> [[f64; 2]; 3] {
        // Dm = [u1 − u0, u2 − u0]; D = Dm⁻¹ applied to (x1 − x0, x2 − x0): F = Ds Dm⁻¹.
        let dm = [
            [u[1][0] - u[0][0], u[2][0] - u[0][0]],
            [u[1][1] - u[0][1], u[2][1] - u[0][1]],
        ];
        let det = dm[0][0] * dm[1][1] - dm[0][1] * dm[1][0];
        let inv = [
            [dm[1][1] / det, -dm[0][1] / det],
            [-dm[1][0] / det, dm[0][0] / det],
        ];
        // Rows of `derivative(face)`: ∂/∂u and ∂/∂v of the three vertices' weights.
        let du = [-(inv[0][0] + inv[1][0]), inv[0][0], inv[1][0]];
        let dv = [-(inv[0][1] + inv[1][1]), inv[0][1], inv[1][1]];
        let xu = [0, 1].map(|k| (0..3).map(|i| du[i] * x[i][k]).sum::<f64>());
        let xv = [0, 1].map(|k| (0..3).map(|i| dv[i] * x[i][k]).sum::<f64>());
        let dot = |p: [f64; 2], q: [f64; 2]| p[0] * q[0] + p[1] * q[1];
        let g = [
            [0.5 * (dot(xu, xu) - 1.0), 0.5 * dot(xu, xv)],
            [0.5 * dot(xu, xv), 0.5 * (dot(xv, xv) - 1.0)],
        ];
        let k = arcsim_sample(g, d);
        let area = 0.5 * det.abs();
        [0, 1, 2].map(|i| {
            let fuu = xu.map(|c| du[i] * c);
            let fvv = xv.map(|c| dv[i] * c);
            let fuv = [0, 1].map(|c| 0.5 * (du[i] * xv[c] + dv[i] * xu[c]));
            [0, 1].map(|c| {
                let grad = k[0] * g[0][0] * fuu[c]
                    + k[2] * g[1][1] * fvv[c]
                    + k[1] * (g[0][0] * fvv[c] + g[1][1] * fuu[c])
                    + 2.0 * k[3] * g[0][1] * fuv[c];
                -area * grad
            })
        })
    }

    /// A unit square of two triangles under the uniform map `f`: the force on the vertices of
    /// its edge u = 1 (x) and of its edge v = 1 (y), summed over the square's two triangles.
    fn square_forces(f: M2, d: &Wang2011) -> ([f64; 2], [f64; 2]) {
        let corners = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let map = |p: [f64; 2]| {
            [
                f[0][0] * p[0] + f[0][1] * p[1],
                f[1][0] * p[0] + f[1][1] * p[1],
            ]
        };
        let (mut right, mut top) = ([0.0; 2], [0.0; 2]);
        for tri in [[0, 1, 2], [0, 2, 3]] {
            let u = tri.map(|i| corners[i]);
            let forces = arcsim_force(u, u.map(map), d);
            for (j, &i) in tri.iter().enumerate() {
                for c in 0..2 {
                    if corners[i][0] == 1.0 {
                        right[c] += forces[j][c];
                    }
                    if corners[i][1] == 1.0 {
                        top[c] += forces[j][c];
                    }
                }
            }
        }
        (right, top)
    }

    /// ARCSim's strip with free sides stretched by `e` along u (or v): the cross stretch found
    /// by bisection so that the free side carries no force; the tension per width.
    fn arcsim_strip(e: f64, weft: bool, d: &Wang2011) -> f64 {
        let stretch = |cross: f64| {
            if weft {
                [[cross, 0.0], [0.0, 1.0 + e]]
            } else {
                [[1.0 + e, 0.0], [0.0, cross]]
            }
        };
        let side = |cross: f64| {
            let (right, top) = square_forces(stretch(cross), d);
            if weft {
                right[0]
            } else {
                top[1]
            }
        };
        let (mut lo, mut hi) = (0.3, 1.0 + 1e-12);
        for _ in 0..80 {
            let mid = 0.5 * (lo + hi);
            // Too narrow: the side is pulled out (positive force away from the strip).
            if side(mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let (right, top) = square_forces(stretch(0.5 * (lo + hi)), d);
        // The force holding the pulled edge is the opposite of the cloth's force on it.
        -if weft { top[1] } else { right[0] }
    }

    /// ARCSim under trellising by `phi`: the yarns along v turn, the force along u per length.
    fn arcsim_shear(phi: f64, d: &Wang2011) -> f64 {
        let (_, top) = square_forces([[1.0, phi.sin()], [0.0, phi.cos()]], d);
        -top[0]
    }

    /// `bending_stiffness` and the hinge energy ke l² θ² / 8A summed over a grid of split
    /// squares (`n` cells of side `h`) bent to curvature `k` about the v axis (`warp`, curvature
    /// along u) or the u axis: the rigidity it amounts to, 2E / (κ² A).
    fn arcsim_rigidity(k: f64, warp: bool, d: &Wang2011) -> f64 {
        let (n, h) = (8usize, 0.005);
        let uv = |i: usize, j: usize| [i as f64 * h, j as f64 * h];
        let place = |p: [f64; 2]| -> [f64; 3] {
            let (s, across) = if warp { (p[0], p[1]) } else { (p[1], p[0]) };
            let (a, b) = ((k * s).sin() / k, (1.0 - (k * s).cos()) / k);
            if warp {
                [a, across, b]
            } else {
                [across, a, b]
            }
        };
        let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        let cross = |a: [f64; 3], b: [f64; 3]| {
            [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ]
        };
        let dot3 = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let norm = |a: [f64; 3]| dot3(a, a).sqrt();
        // Triangles (material coordinates); each cell split along its diagonal.
        let mut tris: Vec<[[f64; 2]; 3]> = Vec::new();
        for i in 0..n {
            for j in 0..n {
                tris.push([uv(i, j), uv(i + 1, j), uv(i + 1, j + 1)]);
                tris.push([uv(i, j), uv(i + 1, j + 1), uv(i, j + 1)]);
            }
        }
        let key = |p: [f64; 2]| ((p[0] / h).round() as i64, (p[1] / h).round() as i64);
        let mut edges: std::collections::HashMap<(Node, Node), Vec<usize>> = Default::default();
        for (t, tri) in tris.iter().enumerate() {
            for e in 0..3 {
                let (a, b) = (key(tri[e]), key(tri[(e + 1) % 3]));
                edges.entry((a.min(b), a.max(b))).or_default().push(t);
            }
        }
        let normal = |t: usize| {
            let p = tris[t].map(place);
            let c = cross(sub(p[1], p[0]), sub(p[2], p[0]));
            let l = norm(c);
            (c.map(|x| x / l), 0.5 * h * h)
        };
        let mut energy = 0.0;
        for ((a, b), faces) in &edges {
            if faces.len() != 2 {
                continue;
            }
            let pa = place([a.0 as f64 * h, a.1 as f64 * h]);
            let pb = place([b.0 as f64 * h, b.1 as f64 * h]);
            let ((n0, a0), (n1, a1)) = (normal(faces[0]), normal(faces[1]));
            let l = norm(sub(pa, pb));
            let theta = (dot3(cross(n0, n1), sub(pa, pb)) / l)
                .abs()
                .atan2(dot3(n0, n1));
            // bending_stiffness: the curvature estimate, its sample, the edge's bias angle.
            let curv = theta * l / (a0 + a1);
            let value = (curv / 2.0 * 0.2).min(4.0);
            let vi = (value as usize).min(3);
            let vw = value - vi as f64;
            let du = [(b.0 - a.0) as f64, (b.1 - a.1) as f64];
            let mut bias = du[1].atan2(du[0]) * 4.0 / std::f64::consts::PI;
            bias = bias.abs();
            if bias > 4.0 {
                bias = 8.0 - bias;
            }
            if bias > 2.0 {
                bias = 4.0 - bias;
            }
            let bi = (bias as usize).min(1);
            let bw = bias - bi as f64;
            let r = d.bending;
            let ke = (r[bi][vi] * (1.0 - bw) * (1.0 - vw)
                + r[bi + 1][vi] * bw * (1.0 - vw)
                + r[bi][vi + 1] * (1.0 - bw) * vw
                + r[bi + 1][vi + 1] * bw * vw)
                .max(0.0);
            energy += ke * (l * l / (2.0 * (a0 + a1))) * theta * theta / 4.0;
        }
        // Only interior hinges bend: the area they cover is (n − 1) rows of n cells... in the
        // bending direction (n − 1) hinge lines, each across n cells.
        let area = (n - 1) as f64 * h * n as f64 * h;
        2.0 * energy / (k * k * area)
    }

    fn all() -> Vec<crate::Preset> {
        crate::built_in()
            .into_iter()
            .filter(|p| p.wang2011.is_some())
            .collect()
    }

    #[test]
    fn ten_measured_fabrics_load_under_their_own_names() {
        let names: Vec<String> = all().into_iter().map(|p| p.name).collect();
        assert_eq!(names.len(), 10, "{names:?}");
        assert!(names.contains(&"wang2011-11oz-black-denim".to_string()));
        // The data file's numbers as transcribed (denim's row 0 and its first bending sample).
        let denim = crate::get("wang2011-11oz-black-denim").unwrap();
        let d = denim.wang2011.as_ref().unwrap();
        assert_eq!(d.density, 0.324);
        assert_eq!(
            d.stretching[0],
            [205.352005, 10.234077, 1013.88629, 53.387184]
        );
        assert_eq!(d.bending[0][0], 64.196457e-6);
        assert_eq!(denim.material.density, 0.324);
    }

    /// Tension of a strip with free sides, warp and weft, from 0.1 % to 30 % strain: weft's
    /// curve against ARCSim's forces on a patch, within 0.5 % (the curve's points are a
    /// piecewise-linear fit of a smooth law).
    #[test]
    fn each_presets_tensile_curves_are_arcsims() {
        for p in all() {
            let d = p.wang2011.as_ref().unwrap();
            let (warp, weft) = p.material.stretch_curves().unwrap().unwrap();
            for e in [0.001, 0.005, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3] {
                for (curve, along_v) in [(&warp, false), (&weft, true)] {
                    let want = arcsim_strip(e, along_v, d);
                    let got = curve.eval(e).0;
                    assert!(
                        (got / want - 1.0).abs() < 5e-3,
                        "{} at {e} ({}): weft {got} vs ARCSim {want}",
                        p.name,
                        if along_v { "weft" } else { "warp" }
                    );
                }
            }
            // The curve's first segment is a secant over 0.25 % strain.
            assert!((warp.initial_slope() / p.material.stretch - 1.0).abs() < 0.02);
        }
    }

    /// Shear under trellising from 0.5° to 40°: weft's curve against ARCSim's forces within
    /// 0.5 %, where ARCSim's force falls held level. The curve's first segment (0.1°) is a
    /// secant: within 3 % of the data's modulus (white-dots-on-blk stiffens fivefold by 21°).
    #[test]
    fn each_presets_shear_curve_is_arcsims() {
        for p in all() {
            let d = p.wang2011.as_ref().unwrap();
            let curve = p.material.shear_curve.as_ref().unwrap().curve().unwrap();
            let mut highest: f64 = 0.0;
            for deg in [0.5, 1.0, 2.0, 4.0, 8.0, 12.0, 16.0, 20.0, 25.0, 30.0, 40.0] {
                let phi = f64::to_radians(deg);
                let want = arcsim_shear(phi, d);
                highest = highest.max(want);
                let got = curve.eval(phi).0;
                assert!(
                    (got / highest - 1.0).abs() < 5e-3,
                    "{} at {deg}°: weft {got} vs ARCSim {want} (highest so far {highest})",
                    p.name
                );
            }
            let ratio = curve.initial_slope() / p.material.shear;
            assert!((ratio - 1.0).abs() < 0.03, "{}: {ratio}", p.name);
        }
    }

    /// Bending along warp and weft at 2.5–60 m⁻¹: ARCSim's hinge energy on a bent grid amounts
    /// to weft's moment M(κ) within 1.5 %, where a falling sample was dropped with the last
    /// kept rigidity held beyond, and where the moment would fall between samples held level.
    #[test]
    fn each_presets_bending_curves_are_arcsims() {
        for p in all() {
            let d = p.wang2011.as_ref().unwrap();
            let (warp, weft) = p.material.bending_curves().unwrap().unwrap();
            for (curve, along_warp, row) in [(&warp, true, WARP_ROW), (&weft, false, WEFT_ROW)] {
                let last = BENDING_CURVATURES[d.kept_samples(row) - 1];
                // ARCSim's moment, held at its highest so far (weft's curve may not fall).
                let mut highest: f64 = 0.0;
                for step in 1..=24 {
                    let k = 2.5 * step as f64;
                    let m = if k <= last {
                        arcsim_rigidity(k, along_warp, d) * k
                    } else {
                        arcsim_rigidity(last, along_warp, d) * k
                    };
                    highest = highest.max(m);
                    let got = curve.eval(k).0;
                    assert!(
                        (got / highest - 1.0).abs() < 0.015,
                        "{} at {k} 1/m (row {row}, kept to {last}): weft M = {got} vs ARCSim {m}, held {highest}",
                        p.name
                    );
                }
            }
        }
    }

    /// The oddities the data file notes: navy-sparkle-sweat's row 0 is not positive definite
    /// as written (c11 c22 < c12²) and becomes so by ARCSim's clamp, which leaves a positive
    /// tensile modulus; most rows' fifth bending sample would make the moment fall.
    #[test]
    fn the_datas_oddities_are_handled_and_said() {
        let navy = crate::get("wang2011-navy-sparkle-sweat").unwrap();
        let d = navy.wang2011.as_ref().unwrap();
        let r = d.stretching[0];
        assert!(r[0] * r[2] < r[1] * r[1]);
        assert!(navy.material.stretch > 0.0 && navy.material.stretch_weft.unwrap() > 0.0);
        assert!(
            d.notes().iter().any(|n| n.contains("c12")),
            "{:?}",
            d.notes()
        );
        let denim = crate::get("wang2011-11oz-black-denim").unwrap();
        let notes = denim.wang2011.as_ref().unwrap().notes();
        assert!(notes.iter().any(|n| n.contains("κ = 40")), "{notes:?}");
    }
}
