//! Self-collision: a cloth kept from passing through itself, as a pass after every substep of
//! any solver (Bridson, Fedkiw and Anderson 2002, the proximity part, with the side a particle
//! started on remembered so that a crossing within a substep is undone).
//!
//! For each particle p and triangle (a, b, c) not containing it whose swept bounding boxes meet
//! (a spatial hash of cell size ≈ the longest edge): with n the triangle's normal oriented
//! towards the side p was on at the substep's start, and q the closest point of the triangle (at
//! barycentric weights w), a separation s = (x_p − q)·n below the cloth's `thickness` is pushed
//! back to it, split by inverse mass (Δ = (h − s) / (1/m_p + Σ wᵢ²/mᵢ)), and the approaching
//! normal velocity removed the same way (inelastic). Repeated a few sweeps.
//!
//! A particle resting on a collider (within 1.25 of the contact's gap) has no inverse mass along
//! the collider's normal for a push into it: a layer lying on the floor carries the one above
//! instead of being pressed into the floor's gap, where the collider pass, run before this one,
//! cannot push it back within the substep (shock propagation, Guendelman, Bridson & Fedkiw
//! 2003). Without it, a folded sheet's lower layer sank 0.8 mm into the floor's 2 mm gap at four
//! substeps a frame (0.24 mm at 12), its upper half with it.
//!
//! Off unless the scene asks for it; a cloth without it never builds the hash.

use crate::collider::Collider;
use crate::model::ClothModel;
use crate::state::ClothState;
use crate::Vec3;

/// Sweeps of the pass per substep.
const SWEEPS: usize = 3;
/// A particle within this many gaps of a collider rests on it (see the module's doc).
const RESTING: f64 = 1.25;

#[derive(Clone, Debug, Default)]
pub struct SelfCollision {
    /// (cell key, triangle), sorted by key: the hash, rebuilt per substep in place.
    cells: Vec<(u64, u32)>,
    /// Pairs found closer than the thickness, summed over the run (a counter).
    pub pairs: usize,
    /// Positions at the substep's start.
    start: Vec<Vec3>,
    /// Each particle's mesh neighbours (CSR: `neighbours[first[i]..first[i + 1]]`, sorted): a
    /// triangle touching one of them is too close in the mesh to collide with it (in a crease the
    /// two sides are closer than the thickness by construction, and bending keeps them apart).
    first: Vec<u32>,
    neighbours: Vec<u32>,
    /// Per particle: the normal of the collider it rests on, or zero (see the module's doc).
    support: Vec<Vec3>,
}

/// The share of `push` (a direction) a particle with inverse mass `inv` and support normal `n`
/// moves by: `inv` push, less its part into the support.
fn mobility(inv: f64, n: &Vec3, push: Vec3) -> Vec3 {
    let into = push.dot(n);
    if into < 0.0 {
        (push - n * into) * inv
    } else {
        push * inv
    }
}

fn key(c: [i64; 3]) -> u64 {
    // Large primes mix the three cell coordinates (Teschner et al. 2003).
    (c[0].wrapping_mul(73_856_093) ^ c[1].wrapping_mul(19_349_663) ^ c[2].wrapping_mul(83_492_791))
        as u64
}

/// Closest point of triangle (a, b, c) to p, as barycentric weights (Ericson, Real-Time
/// Collision Detection, 5.1.5).
fn closest_weights(p: &Vec3, a: &Vec3, b: &Vec3, c: &Vec3) -> [f64; 3] {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return [1.0, 0.0, 0.0];
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return [0.0, 1.0, 0.0];
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return [1.0 - v, v, 0.0];
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return [0.0, 0.0, 1.0];
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return [1.0 - w, 0.0, w];
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return [0.0, 1.0 - w, w];
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    [1.0 - v - w, v, w]
}

impl SelfCollision {
    fn build_neighbours(&mut self, model: &ClothModel) {
        let n = model.particle_count();
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); n];
        for e in 0..model.edges.len() {
            let (a, b) = (model.edges.a[e], model.edges.b[e]);
            lists[a as usize].push(b);
            lists[b as usize].push(a);
        }
        self.first.clear();
        self.neighbours.clear();
        self.first.push(0);
        for mut l in lists {
            l.sort_unstable();
            l.dedup();
            self.neighbours.extend(l);
            self.first.push(self.neighbours.len() as u32);
        }
    }

    fn near_in_mesh(&self, p: usize, tri: &[u32; 3]) -> bool {
        let around = &self.neighbours[self.first[p] as usize..self.first[p + 1] as usize];
        tri.iter()
            .any(|&v| v as usize == p || around.binary_search(&v).is_ok())
    }

    /// Remembers the positions at the substep's start.
    pub fn begin(&mut self, state: &ClothState) {
        self.start.clear();
        self.start.extend_from_slice(&state.positions);
    }

    /// Particle `p` against the triangles hashed to cell `k`.
    fn resolve_cell(
        &self,
        model: &ClothModel,
        state: &mut ClothState,
        p: usize,
        k: u64,
        h: f64,
    ) -> usize {
        let inv_mass = |i: usize| {
            if model.pinned[i] {
                0.0
            } else {
                1.0 / model.lumped_mass[i]
            }
        };
        let mut found = 0;
        let mut at = self.cells.partition_point(|e| e.0 < k);
        while at < self.cells.len() && self.cells[at].0 == k {
            let t = self.cells[at].1 as usize;
            at += 1;
            let tri = model.triangles[t];
            if self.near_in_mesh(p, &tri) {
                continue;
            }
            let [a, b, c] = tri.map(|v| v as usize);
            let x = &state.positions;
            let Some(mut n) = (x[b] - x[a]).cross(&(x[c] - x[a])).try_normalize(1e-18) else {
                continue;
            };
            let w = closest_weights(&x[p], &x[a], &x[b], &x[c]);
            let q = x[a] * w[0] + x[b] * w[1] + x[c] * w[2];
            // Over the face (or over its edge or corner, as a particle right above a vertex of
            // an aligned layer is); beside the triangle, a neighbouring one answers.
            let offset = x[p] - q;
            if (offset - n * offset.dot(&n)).norm_squared() > 0.25 * h * h {
                continue;
            }
            // Oriented towards the side p started on, so a crossing within the substep is undone.
            let s0 = &self.start;
            let q0 = s0[a] * w[0] + s0[b] * w[1] + s0[c] * w[2];
            let n0 = (s0[b] - s0[a]).cross(&(s0[c] - s0[a]));
            if (s0[p] - q0).dot(&n0) < 0.0 {
                n = -n;
            }
            let s = (x[p] - q).dot(&n);
            // Close on its side, or crossed within the substep: no further beyond the face
            // than the pair moved towards each other.
            let moved = (x[p] - s0[p]).norm() + (q - q0).norm();
            if s >= h || s < -(moved + h) {
                continue;
            }
            // Each particle's move per unit of the pair's push, along n for p and −n for the
            // triangle's corners weighted by w; the push d closes the gap h − s.
            let (sup, ip, it) = (&self.support, inv_mass(p), [a, b, c].map(inv_mass));
            let mp = mobility(ip, &sup[p], n);
            let mt = [0, 1, 2].map(|k| mobility(it[k], &sup[[a, b, c][k]], -n));
            let denom = n.dot(&mp) - (0..3).map(|k| w[k] * w[k] * n.dot(&mt[k])).sum::<f64>();
            // Zero (up to rounding) where every particle is pinned or held by its support.
            if denom <= 1e-12 * (ip + it.iter().sum::<f64>()) {
                continue;
            }
            found += 1;
            let d = (h - s) / denom;
            state.positions[p] += mp * d;
            for (k, &v) in [a, b, c].iter().enumerate() {
                state.positions[v] += mt[k] * (d * w[k]);
            }
            let vel = &state.velocities;
            let vq = vel[a] * w[0] + vel[b] * w[1] + vel[c] * w[2];
            let approach = (vel[p] - vq).dot(&n);
            if approach < 0.0 {
                let j = -approach / denom;
                state.velocities[p] += mp * j;
                for (k, &v) in [a, b, c].iter().enumerate() {
                    state.velocities[v] += mt[k] * (j * w[k]);
                }
            }
        }
        found
    }

    /// Pushes apart every particle and triangle closer than the cloth's thickness (or that
    /// crossed during the substep), particles resting on `colliders` carrying the others.
    /// Returns the pairs resolved.
    pub fn resolve(
        &mut self,
        model: &ClothModel,
        state: &mut ClothState,
        colliders: &[Collider],
    ) -> usize {
        if self.first.len() != model.particle_count() + 1 {
            self.build_neighbours(model);
        }
        let h = model.material.thickness.max(1e-4);
        // Resting: within 1.25 of the contact's gap (the cloth's thickness plus the collider's).
        self.support.clear();
        self.support.extend(state.positions.iter().map(|p| {
            colliders
                .iter()
                .filter_map(|c| {
                    let resting = RESTING * (h + c.thickness);
                    if !c.may_touch(p, resting) {
                        return None;
                    }
                    let (d, n) = c.signed_distance(p);
                    (d < resting).then_some((d / resting, n))
                })
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .map_or(Vec3::zeros(), |(_, n)| n)
        }));
        let cell = (model.longest_edge * 1.5).max(4.0 * h);
        let coord = |p: &Vec3| -> [i64; 3] {
            [
                (p.x / cell).floor() as i64,
                (p.y / cell).floor() as i64,
                (p.z / cell).floor() as i64,
            ]
        };
        let mut resolved = 0;
        for _ in 0..SWEEPS {
            let x = &state.positions;
            // The hash: each triangle in every cell its swept box (start and end) touches.
            self.cells.clear();
            for (t, tri) in model.triangles.iter().enumerate() {
                let (mut lo, mut hi) =
                    (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY));
                for &v in tri {
                    for p in [&x[v as usize], &self.start[v as usize]] {
                        lo = lo.inf(p);
                        hi = hi.sup(p);
                    }
                }
                let (a, b) = (coord(&lo.add_scalar(-h)), coord(&hi.add_scalar(h)));
                for i in a[0]..=b[0] {
                    for j in a[1]..=b[1] {
                        for k in a[2]..=b[2] {
                            self.cells.push((key([i, j, k]), t as u32));
                        }
                    }
                }
            }
            self.cells.sort_unstable();
            let mut found = 0;
            for p in 0..x.len() {
                // The cells of the particle's own path over the substep.
                let (from, to) = (self.start[p], state.positions[p]);
                let (a0, b0) = (coord(&from.inf(&to)), coord(&from.sup(&to)));
                for ci in a0[0]..=b0[0] {
                    for cj in a0[1]..=b0[1] {
                        for ck in a0[2]..=b0[2] {
                            found += self.resolve_cell(model, state, p, key([ci, cj, ck]), h);
                        }
                    }
                }
            }
            resolved += found;
            if found == 0 {
                break;
            }
        }
        self.pairs += resolved;
        resolved
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_point_weights() {
        let (a, b, c) = (Vec3::zeros(), Vec3::x(), Vec3::z());
        let w = closest_weights(&Vec3::new(0.2, 0.5, 0.3), &a, &b, &c);
        assert!((w[1] - 0.2).abs() < 1e-12 && (w[2] - 0.3).abs() < 1e-12);
        assert_eq!(
            closest_weights(&Vec3::new(-1.0, 0.0, -1.0), &a, &b, &c),
            [1.0, 0.0, 0.0]
        );
    }
}
