//! Measurements of a cloth's state: strain, shadow area and the drape coefficient, penetration.

use crate::collider::Collider;
use crate::model::ClothModel;
use crate::Vec3;

/// Where a cloth is stretched most.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StrainSite {
    /// The edge spring between two vertices.
    Edge(u32, u32),
    /// A triangle (its vertices), along its warp or (`weft`) its weft.
    Triangle { vertices: [u32; 3], weft: bool },
}

impl std::fmt::Display for StrainSite {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StrainSite::Edge(a, b) => write!(f, "the edge between vertices {a} and {b}"),
            StrainSite::Triangle {
                vertices: [a, b, c],
                weft,
            } => write!(
                f,
                "the triangle of vertices {a}, {b} and {c} (along its {})",
                if *weft { "weft" } else { "warp" }
            ),
        }
    }
}

/// Every stretch strain of the cloth, measured as `max_strain` measures them: per triangle the
/// larger of its warp and weft elongation, or per edge `l/l₀ − 1` where the cloth has edge
/// springs. `out` is resized to the count and reused (no allocation once it has its length).
pub fn stretch_strains(model: &ClothModel, x: &[Vec3], out: &mut Vec<f64>) {
    use rayon::prelude::*;
    let te = &model.membrane;
    if measures_yarns(model) {
        out.resize(te.len(), 0.0);
        out.par_iter_mut()
            .enumerate()
            .with_min_len(crate::sparse::MIN_PAR_LEN)
            .for_each(|(t, e)| {
                let (warp, weft) = crate::elements::yarn_strains(te, t, x);
                *e = warp.max(weft);
            });
        return;
    }
    let s = &model.edges;
    out.resize(s.len(), 0.0);
    out.par_iter_mut()
        .enumerate()
        .with_min_len(crate::sparse::MIN_PAR_LEN)
        .for_each(|(i, e)| *e = edge_strain(s, i, x));
}

/// Whether the cloth's stretch strains are its yarns' (triangles with warp and weft
/// conditions, no edge springs) rather than its edges'.
fn measures_yarns(model: &ClothModel) -> bool {
    use crate::model::Condition;
    model.stretch().is_empty() && model.membrane.conditions.contains(&Condition::Warp)
}

/// `l/l₀ − 1` of edge `i`.
#[inline]
fn edge_strain(s: &crate::model::Springs, i: usize, x: &[Vec3]) -> f64 {
    (x[s.b[i] as usize] - x[s.a[i] as usize]).norm() / s.rest_length[i] - 1.0
}

/// The largest rise of any strain from `before` to `after` (as `stretch_strains` gives them);
/// infinite where a strain is no longer a number.
pub fn largest_rise(before: &[f64], after: &[f64]) -> f64 {
    before.iter().zip(after).fold(0.0, |worst: f64, (b, a)| {
        let rise = a - b;
        if rise.is_nan() {
            f64::INFINITY
        } else {
            worst.max(rise)
        }
    })
}

/// Largest stretch strain of the cloth and where it is: with edge springs `l/l₀ − 1` over the
/// edges, with triangles `|w_u| − 1` and `|w_v| − 1` (the elongation of the warp and weft
/// yarns), so that shear, which a woven fabric does at little force, does not count as strain.
pub fn max_strain(model: &ClothModel, x: &[Vec3]) -> (f64, StrainSite) {
    use crate::elements::condition;
    use crate::model::Condition;
    let te = &model.membrane;
    if measures_yarns(model) {
        let mut worst = (f64::NEG_INFINITY, 0, false);
        'search: for t in 0..te.len() {
            for (c, weft) in [(Condition::Warp, false), (Condition::Weft, true)] {
                let strain = condition(te, t, c, x).0;
                if strain > worst.0 || strain.is_nan() {
                    worst = (strain, t, weft);
                    if strain.is_nan() {
                        break 'search;
                    }
                }
            }
        }
        let site = StrainSite::Triangle {
            vertices: te.v.get(worst.1).copied().unwrap_or_default(),
            weft: worst.2,
        };
        return (worst.0, site);
    }
    let (strain, i) = max_edge_strain(model, x);
    let s = &model.edges;
    let site = StrainSite::Edge(
        s.a.get(i).copied().unwrap_or(0),
        s.b.get(i).copied().unwrap_or(0),
    );
    (strain, site)
}

/// Largest relative elongation `l/l₀ − 1` over the edges, and that edge's index.
pub fn max_edge_strain(model: &ClothModel, x: &[Vec3]) -> (f64, usize) {
    let s = &model.edges;
    let mut worst = (f64::NEG_INFINITY, 0);
    for i in 0..s.len() {
        let strain = edge_strain(s, i, x);
        if strain > worst.0 || strain.is_nan() {
            worst = (strain, i);
            if strain.is_nan() {
                break;
            }
        }
    }
    worst
}

/// Area of the shadow the triangles cast straight down (−Y) onto the XZ plane, m²: the union of
/// their projections, rasterised on square cells of side `cell` (m) at cell centres. The error is
/// about the shadow's perimeter × cell / 2 at most.
pub fn shadow_area(triangles: &[[u32; 3]], x: &[Vec3], cell: f64) -> f64 {
    let (mut x0, mut z0, mut x1, mut z1) = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    for p in x {
        x0 = x0.min(p.x);
        x1 = x1.max(p.x);
        z0 = z0.min(p.z);
        z1 = z1.max(p.z);
    }
    // A cloth flung past a kilometre has no shadow worth rasterising (and no grid that fits).
    const MAX_CELLS: f64 = 1e8;
    if !(x0.is_finite() && z0.is_finite() && x1.is_finite() && z1.is_finite())
        || ((x1 - x0) / cell + 1.0) * ((z1 - z0) / cell + 1.0) > MAX_CELLS
    {
        return f64::NAN;
    }
    let (w, h) = (
        ((x1 - x0) / cell).ceil() as usize + 1,
        ((z1 - z0) / cell).ceil() as usize + 1,
    );
    let mut covered = vec![false; w * h];
    for tri in triangles {
        let [a, b, c] = tri.map(|i| {
            let p = x[i as usize];
            [(p.x - x0) / cell, (p.z - z0) / cell]
        });
        let area2 = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]);
        if area2.abs() < 1e-12 {
            continue; // seen edge-on: it casts no area of its own
        }
        let s = area2.signum();
        let edge = |p: [f64; 2], q: [f64; 2], u: f64, v: f64| {
            s * ((q[0] - p[0]) * (v - p[1]) - (u - p[0]) * (q[1] - p[1]))
        };
        let (lo_i, hi_i) = (
            a[0].min(b[0]).min(c[0]).floor().max(0.0) as usize,
            a[0].max(b[0]).max(c[0]).ceil() as usize,
        );
        let (lo_j, hi_j) = (
            a[1].min(b[1]).min(c[1]).floor().max(0.0) as usize,
            a[1].max(b[1]).max(c[1]).ceil() as usize,
        );
        for j in lo_j..=hi_j.min(h - 1) {
            for i in lo_i..=hi_i.min(w - 1) {
                let (u, v) = (i as f64 + 0.5, j as f64 + 0.5);
                if edge(a, b, u, v) >= 0.0 && edge(b, c, u, v) >= 0.0 && edge(c, a, u, v) >= 0.0 {
                    covered[j * w + i] = true;
                }
            }
        }
    }
    covered.iter().filter(|&&c| c).count() as f64 * cell * cell
}

/// Stadler's (2005) Formula 1 (Cusick): D = (A − πR²) / (A₀ − πR²) × 100 %, with A the shadow area,
/// R the support's radius and A₀ the flat cloth's area.
pub fn drape_coefficient(shadow: f64, support_radius: f64, flat_area: f64) -> f64 {
    let support = std::f64::consts::PI * support_radius * support_radius;
    (shadow - support) / (flat_area - support) * 100.0
}

/// Deepest a particle is inside the collider, m (0 when none is).
pub fn penetration(collider: &Collider, x: &[Vec3]) -> f64 {
    x.iter()
        .filter(|p| collider.may_touch(p, 0.0))
        .map(|p| -collider.signed_distance(p).0)
        .fold(0.0, f64::max)
}

/// The root-mean-square distance between two configurations of the same particles, m.
pub fn rms_distance(a: &[Vec3], b: &[Vec3]) -> f64 {
    let sum: f64 = a.iter().zip(b).map(|(p, q)| (p - q).norm_squared()).sum();
    (sum / a.len() as f64).sqrt()
}

pub fn lowest_height(x: &[Vec3]) -> f64 {
    x.iter().map(|p| p.y).fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::grid;

    /// With triangles the strain is the yarns': a stretch along the weft counts, a shear (which
    /// lengthens the diagonals) does not; with edge springs the diagonal's elongation counts.
    #[test]
    fn strain_is_the_yarns_not_the_shear() {
        use crate::material::{Material, Membrane};
        use crate::model::BendingModel;
        let m = grid(1.0, 4, 0.0);
        let model = |membrane| {
            let material = Material {
                membrane,
                ..Material::cotton()
            };
            ClothModel::new(&m, &material, &[], BendingModel::Hinges).unwrap()
        };
        let (triangles, springs) = (model(Membrane::Triangles), model(Membrane::EdgeSprings));
        // x and z are the grid's axes: stretch z by 3 %, or shear x by 0.1 z.
        let stretched: Vec<Vec3> = m
            .positions
            .iter()
            .map(|p| Vec3::new(p.x, p.y, 1.03 * p.z))
            .collect();
        let sheared: Vec<Vec3> = m
            .positions
            .iter()
            .map(|p| Vec3::new(p.x + 0.1 * p.z, p.y, p.z))
            .collect();
        let (s, site) = max_strain(&triangles, &stretched);
        assert!((s - 0.03).abs() < 1e-9, "{s} at {site}");
        assert!(max_strain(&triangles, &sheared).0 < 0.0051);
        assert!(max_strain(&springs, &sheared).0 > 0.04);
    }

    #[test]
    fn shadow_of_a_flat_square_and_a_folded_one() {
        let m = grid(2.0, 8, 1.0);
        let a = shadow_area(&m.triangles, &m.positions, 0.005);
        assert!((a - 4.0).abs() < 0.03, "{a}");
        // Fold the half x > 0 over onto the other: the shadow halves.
        let folded: Vec<Vec3> = m
            .positions
            .iter()
            .map(|p| {
                if p.x > 0.0 {
                    Vec3::new(-p.x, p.y + 0.01, p.z)
                } else {
                    *p
                }
            })
            .collect();
        let b = shadow_area(&m.triangles, &folded, 0.005);
        assert!((b - 2.0).abs() < 0.03, "{b}");
        assert!((drape_coefficient(4.0, 0.5, 4.0) - 100.0).abs() < 1e-12);
    }

    /// Cusick's formula away from its fixed points (100 % flat, 0 % hanging straight down): a
    /// 0.9 m-radius table under a 2.4 m square (5.76 m²) casting a 4 m² shadow gives
    /// (4 − 0.81π) / (5.76 − 0.81π) = 1.4553 / 3.2153 = 45.26 %. Fails for a formula that drops
    /// the support's area from either side, or takes a radius for a diameter.
    #[test]
    fn the_drape_coefficient_between_its_limits() {
        let support = std::f64::consts::PI * 0.81;
        let d = drape_coefficient(4.0, 0.9, 5.76);
        assert!((d - 100.0 * (4.0 - support) / (5.76 - support)).abs() < 1e-12);
        assert!((d - 45.26).abs() < 0.01, "{d}");
        // A shadow no larger than the table: 0 %.
        assert!(drape_coefficient(support, 0.9, 5.76).abs() < 1e-12);
    }
}
