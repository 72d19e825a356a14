//! The one triangle-mesh type that importers produce and the cloth model is built from.

use std::collections::{BTreeMap, HashMap};

use crate::Vec3;

/// A welded triangle mesh in metres, +Y up.
///
/// `positions` are the simulation's particles; `triangles` index them counter-clockwise.
/// `uvs`, when present, are one per welded vertex (the first copy the file gave) and only orient
/// the warp/weft frame, so UV seams do not matter. `groups` name vertex sets (for pinning).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    pub uvs: Option<Vec<[f64; 2]>>,
    pub groups: BTreeMap<String, Vec<u32>>,
}

/// How a mesh's triangles meet (`TriMesh::topology`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Topology {
    /// Edges of one triangle: the mesh is open there.
    pub boundary_edges: usize,
    /// Edges of three or more triangles: not a manifold surface (a collider may be; a cloth not).
    pub non_manifold_edges: usize,
    /// Connected pieces.
    pub pieces: usize,
}

/// What is wrong with a mesh, naming the element; importers add the file and the file's own numbering.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MeshIssue {
    #[error("the mesh has no triangles")]
    Empty,
    #[error("vertex {vertex} has a non-finite coordinate ({x}, {y}, {z})")]
    NonFinite {
        vertex: usize,
        x: f64,
        y: f64,
        z: f64,
    },
    #[error("triangle {triangle} refers to vertex {index}, but there are only {count} vertices")]
    IndexOutOfRange {
        triangle: usize,
        index: u32,
        count: usize,
    },
    #[error("triangle {triangle} is degenerate (area {area:.3e} m²)")]
    Degenerate { triangle: usize, area: f64 },
    #[error(
        "the edge between vertices {a} and {b} is shared by more than two triangles ({triangles:?}); cloth must be a manifold surface"
    )]
    NonManifoldEdge {
        a: u32,
        b: u32,
        triangles: Vec<usize>,
    },
}

impl MeshIssue {
    /// The triangle the issue is about, if it is about one (importers map it to the file's face).
    pub fn triangle(&self) -> Option<usize> {
        match self {
            MeshIssue::IndexOutOfRange { triangle, .. }
            | MeshIssue::Degenerate { triangle, .. } => Some(*triangle),
            MeshIssue::NonManifoldEdge { triangles, .. } => triangles.last().copied(),
            _ => None,
        }
    }
}

/// An undirected edge with the (one or two) triangles on it and the vertex opposite it in each.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge {
    pub v: [u32; 2],
    /// `(triangle, opposite vertex)` for the first and (for an interior edge) second triangle.
    pub faces: [(u32, u32); 2],
    pub face_count: u8,
}

impl TriMesh {
    pub fn triangle_area(&self, t: usize) -> f64 {
        let [a, b, c] = self.triangles[t].map(|i| self.positions[i as usize]);
        0.5 * (b - a).cross(&(c - a)).norm()
    }

    pub fn area(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| self.triangle_area(t))
            .sum()
    }

    /// Checks everything the cloth model relies on, so that building the model cannot panic.
    pub fn check(&self) -> Result<(), MeshIssue> {
        if self.triangles.is_empty() {
            return Err(MeshIssue::Empty);
        }
        self.check_finite()?;
        self.check_indices()?;
        // Degenerate means area tiny against the triangle's own longest edge squared.
        for (triangle, tri) in self.triangles.iter().enumerate() {
            if self.is_degenerate(triangle) {
                let [a, b, c] = tri.map(|i| self.positions[i as usize]);
                let area = 0.5 * (b - a).cross(&(c - a)).norm();
                return Err(MeshIssue::Degenerate { triangle, area });
            }
        }
        self.edges().map(|_| ())
    }

    /// For a collider, which may be any triangle soup (open, non-manifold, in pieces): checks
    /// what every shape needs (finite positions, indices in range) and drops the degenerate
    /// triangles, which carry no surface. Returns, for each triangle kept, its index before;
    /// fails if none is left.
    pub fn keep_proper_triangles(&mut self) -> Result<Vec<usize>, MeshIssue> {
        self.check_finite()?;
        self.check_indices()?;
        let mut kept = Vec::with_capacity(self.triangles.len());
        for triangle in 0..self.triangles.len() {
            if !self.is_degenerate(triangle) {
                kept.push(triangle);
            }
        }
        self.triangles = kept.iter().map(|&t| self.triangles[t]).collect();
        if self.triangles.is_empty() {
            return Err(MeshIssue::Empty);
        }
        Ok(kept)
    }

    /// Every position finite, else the first vertex that is not.
    fn check_finite(&self) -> Result<(), MeshIssue> {
        match self
            .positions
            .iter()
            .position(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
        {
            Some(vertex) => {
                let p = self.positions[vertex];
                Err(MeshIssue::NonFinite {
                    vertex,
                    x: p.x,
                    y: p.y,
                    z: p.z,
                })
            }
            None => Ok(()),
        }
    }

    /// Every triangle's corners name existing vertices, else the first that does not.
    fn check_indices(&self) -> Result<(), MeshIssue> {
        let count = self.positions.len();
        for (triangle, tri) in self.triangles.iter().enumerate() {
            if let Some(&index) = tri.iter().find(|&&i| i as usize >= count) {
                return Err(MeshIssue::IndexOutOfRange {
                    triangle,
                    index,
                    count,
                });
            }
        }
        Ok(())
    }

    /// Whether triangle `t` has a repeated corner or an area tiny against its longest edge
    /// squared (indices must be in range).
    fn is_degenerate(&self, t: usize) -> bool {
        let tri = self.triangles[t];
        let [a, b, c] = tri.map(|i| self.positions[i as usize]);
        let area = 0.5 * (b - a).cross(&(c - a)).norm();
        let longest = (b - a)
            .norm_squared()
            .max((c - b).norm_squared())
            .max((a - c).norm_squared());
        tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] || area <= 1e-9 * longest
    }

    /// How the triangles meet: edges with one triangle (open boundary), edges with three or
    /// more (non-manifold), and the connected pieces.
    pub fn topology(&self) -> Topology {
        let mut count: HashMap<(u32, u32), u32> = HashMap::with_capacity(self.triangles.len() * 2);
        for tri in &self.triangles {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                *count.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        // Pieces: union-find over the triangles' vertices.
        let mut parent: Vec<u32> = (0..self.positions.len() as u32).collect();
        fn root(parent: &mut [u32], mut i: u32) -> u32 {
            while parent[i as usize] != i {
                parent[i as usize] = parent[parent[i as usize] as usize];
                i = parent[i as usize];
            }
            i
        }
        for tri in &self.triangles {
            for k in 1..3 {
                let (a, b) = (root(&mut parent, tri[0]), root(&mut parent, tri[k]));
                parent[a.max(b) as usize] = a.min(b);
            }
        }
        let mut roots: Vec<u32> = self
            .triangles
            .iter()
            .map(|t| root(&mut parent, t[0]))
            .collect();
        roots.sort_unstable();
        roots.dedup();
        Topology {
            boundary_edges: count.values().filter(|&&c| c == 1).count(),
            non_manifold_edges: count.values().filter(|&&c| c > 2).count(),
            pieces: roots.len(),
        }
    }

    /// The unique edges, in order of first appearance; fails on an edge with three or more triangles.
    pub fn edges(&self) -> Result<Vec<Edge>, MeshIssue> {
        let mut index: HashMap<(u32, u32), usize> =
            HashMap::with_capacity(self.triangles.len() * 2);
        let mut edges: Vec<Edge> = Vec::with_capacity(self.triangles.len() * 3 / 2 + 8);
        let mut extra: HashMap<usize, Vec<usize>> = HashMap::new();
        for (t, tri) in self.triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b, o) = (tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]);
                let key = (a.min(b), a.max(b));
                match index.get(&key) {
                    None => {
                        index.insert(key, edges.len());
                        edges.push(Edge {
                            v: [a, b],
                            faces: [(t as u32, o), (u32::MAX, u32::MAX)],
                            face_count: 1,
                        });
                    }
                    Some(&e) => {
                        let edge = &mut edges[e];
                        if edge.face_count == 1 {
                            edge.faces[1] = (t as u32, o);
                            edge.face_count = 2;
                        } else {
                            let list = extra.entry(e).or_default();
                            list.push(t);
                            let mut triangles =
                                vec![edge.faces[0].0 as usize, edge.faces[1].0 as usize];
                            triangles.extend(list.iter().copied());
                            return Err(MeshIssue::NonManifoldEdge {
                                a: key.0,
                                b: key.1,
                                triangles,
                            });
                        }
                    }
                }
            }
        }
        Ok(edges)
    }

    /// Axis-aligned bounds `(min, max)`.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::repeat(f64::INFINITY);
        let mut hi = Vec3::repeat(f64::NEG_INFINITY);
        for p in &self.positions {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        (lo, hi)
    }
}

/// A mesh refined for simulation: each level splits every triangle into four at its edges'
/// midpoints. The original vertices keep their indices and come first, so anything indexed by
/// them (pins, a file's vertex order, caches) still holds; `parents` gives, for each vertex
/// after them, the ends of the edge it was made at.
#[derive(Clone, Debug, PartialEq)]
pub struct Refinement {
    pub mesh: TriMesh,
    pub original_vertices: usize,
    pub parents: Vec<[u32; 2]>,
    pub levels: u32,
}

impl Refinement {
    /// A vertex set of the original mesh on the refined one: a new vertex joins when both ends of
    /// its edge belong (so a pinned edge stays pinned along its length, a lone pin stays a point).
    pub fn extend(&self, set: &[u32]) -> Vec<u32> {
        let n = self.mesh.positions.len();
        let mut member = vec![false; n];
        for &v in set {
            member[v as usize] = true;
        }
        let mut out = set.to_vec();
        for (k, [a, b]) in self.parents.iter().enumerate() {
            let v = self.original_vertices + k;
            if member[*a as usize] && member[*b as usize] {
                member[v] = true;
                out.push(v as u32);
            }
        }
        out
    }
}

impl TriMesh {
    /// The median edge length, m: the mesh's typical element size (a grid's sides, not its
    /// diagonals).
    pub fn median_edge(&self) -> f64 {
        let mut lengths: Vec<f64> = self
            .edges()
            .unwrap_or_default()
            .iter()
            .map(|e| (self.positions[e.v[0] as usize] - self.positions[e.v[1] as usize]).norm())
            .collect();
        if lengths.is_empty() {
            return 0.0;
        }
        let mid = lengths.len() / 2;
        *lengths.select_nth_unstable_by(mid, f64::total_cmp).1
    }

    /// For every edge, how far its split point lies off the midpoint, along the surface's normal
    /// there: the normal part of Dyn, Levin and Gregory's butterfly point, ½(a + b) + ⅛(c + d) − 1⁄16(e + f + g + h) (c, d opposite
    /// the edge, e…h opposite the four edges beside it), and on the boundary the four-point
    /// scheme 9⁄16(a + b) − 1⁄16(a′ + b′). Only the normal part is kept, so a flat mesh (of any
    /// triangulation) splits exactly at its midpoints and a curved one is rounded. A missing
    /// neighbour (at the boundary, or past a boundary corner of 60° or more) is the
    /// point a regular mesh would have there: across edge (x, y) from z, x + y − z.
    fn butterfly(&self) -> HashMap<(u32, u32), Vec3> {
        let edges = self.edges().unwrap_or_default();
        let key = |a: u32, b: u32| (a.min(b), a.max(b));
        let index: HashMap<(u32, u32), usize> = edges
            .iter()
            .enumerate()
            .map(|(i, e)| (key(e.v[0], e.v[1]), i))
            .collect();
        let mut boundary: HashMap<u32, Vec<u32>> = HashMap::new();
        for e in edges.iter().filter(|e| e.face_count == 1) {
            boundary.entry(e.v[0]).or_default().push(e.v[1]);
            boundary.entry(e.v[1]).or_default().push(e.v[0]);
        }
        let p = |i: u32| self.positions[i as usize];
        // Adds w × (the vertex across edge (x, y) from z) to the sum.
        let across = |sum: &mut Vec3, x: u32, y: u32, z: u32, w: f64| {
            let e = &edges[index[&key(x, y)]];
            match (0..e.face_count as usize)
                .map(|k| e.faces[k].1)
                .find(|&o| o != z)
            {
                Some(o) => *sum += p(o) * w,
                None => {
                    *sum += p(x) * w;
                    *sum += p(y) * w;
                    *sum += p(z) * -w;
                }
            }
        };
        // Adds w × (the boundary vertex before a, seen from b) to the sum: its other boundary
        // neighbour if the boundary turns by under 60° there, else the reflection 2a − b.
        let before = |sum: &mut Vec3, a: u32, b: u32, w: f64| {
            if let Some(n) = boundary.get(&a).filter(|n| n.len() == 2) {
                let other = if n[0] == b { n[1] } else { n[0] };
                let (out, back) = ((p(b) - p(a)).normalize(), (p(a) - p(other)).normalize());
                if out.dot(&back) > 0.5 {
                    *sum += p(other) * w;
                    return;
                }
            }
            *sum += p(a) * (2.0 * w);
            *sum += p(b) * -w;
        };
        let mut out = HashMap::with_capacity(edges.len());
        for e in &edges {
            let [a, b] = e.v;
            let mut point = Vec3::zeros();
            if e.face_count == 2 {
                let (c, d) = (e.faces[0].1, e.faces[1].1);
                point += p(a) * 0.5 + p(b) * 0.5 + p(c) * 0.125 + p(d) * 0.125;
                for (x, y, z) in [(a, c, b), (b, c, a), (a, d, b), (b, d, a)] {
                    across(&mut point, x, y, z, -1.0 / 16.0);
                }
            } else {
                point += p(a) * (9.0 / 16.0) + p(b) * (9.0 / 16.0);
                before(&mut point, a, b, -1.0 / 16.0);
                before(&mut point, b, a, -1.0 / 16.0);
            }
            let offset = point - (p(a) + p(b)) * 0.5;
            let normal = (0..e.face_count as usize).fold(Vec3::zeros(), |n, k| {
                let [i, j, l] = self.triangles[e.faces[k].0 as usize].map(p);
                n + (j - i).cross(&(l - i)).normalize()
            });
            let normal = normal.try_normalize(1e-12).unwrap_or_else(Vec3::zeros);
            out.insert(key(a, b), normal * normal.dot(&offset));
        }
        out
    }

    /// How many times `refine` splits for `edge_length` (each level: 4× the triangles, about 4×
    /// the vertices; at most 12), computed before anything is allocated.
    pub fn refine_levels(&self, edge_length: f64) -> u32 {
        let mut levels = 0;
        let mut median = self.median_edge();
        // A hair of slack, so that 2.4 m / 20 halved twice counts as 3 cm.
        while median > edge_length * (1.0 + 1e-9) && levels < 12 {
            median *= 0.5;
            levels += 1;
        }
        levels
    }

    /// Splits every triangle into four at its edges' midpoints, as often as it takes for the
    /// median edge to be no longer than `edge_length` (each level halves every edge). The new
    /// vertices are moved off the midpoints along the normal by the butterfly scheme
    /// (`butterfly`), which keeps the original vertices and rounds a curved mesh's facets
    /// instead of leaving its folds at the coarse edges; a flat mesh splits at the midpoints.
    pub fn refine(&self, edge_length: f64) -> Refinement {
        let levels = self.refine_levels(edge_length);
        let mut mesh = self.clone();
        let mut parents = Vec::new();
        for _ in 0..levels {
            let offsets = mesh.butterfly();
            let mut midpoint: HashMap<(u32, u32), u32> = HashMap::new();
            let mut triangles = Vec::with_capacity(4 * mesh.triangles.len());
            for t in &mesh.triangles {
                let mut mid = |a: u32, b: u32| -> u32 {
                    let key = (a.min(b), a.max(b));
                    *midpoint.entry(key).or_insert_with(|| {
                        let v = mesh.positions.len() as u32;
                        let (pa, pb) = (mesh.positions[a as usize], mesh.positions[b as usize]);
                        mesh.positions
                            .push((pa + pb) * 0.5 + offsets.get(&key).copied().unwrap_or_default());
                        if let Some(uv) = &mut mesh.uvs {
                            let (ua, ub) = (uv[a as usize], uv[b as usize]);
                            uv.push([0.5 * (ua[0] + ub[0]), 0.5 * (ua[1] + ub[1])]);
                        }
                        parents.push([a, b]);
                        v
                    })
                };
                let [a, b, c] = *t;
                let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
                // Same winding as the parent: three corners and the middle one.
                triangles.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
            }
            mesh.triangles = triangles;
        }
        let mut refinement = Refinement {
            mesh,
            original_vertices: self.positions.len(),
            parents,
            levels,
        };
        let groups = std::mem::take(&mut refinement.mesh.groups);
        refinement.mesh.groups = groups
            .into_iter()
            .map(|(name, set)| {
                let extended = refinement.extend(&set);
                (name, extended)
            })
            .collect();
        refinement
    }
}

/// A square grid in the XZ plane at height `y`, `n` subdivisions a side, centred on the Y axis:
/// `(n+1)²` vertices in row-major order (x fastest), each quad split along the same diagonal.
/// UVs run 0..1 along x and z, so warp is +X and weft is +Z.
pub fn grid(size: f64, n: usize, y: f64) -> TriMesh {
    let half = size / 2.0;
    let mut m = sheet(n, n, |u, v| {
        Vec3::new(-half + u * size, y, -half + v * size)
    });
    let edge = m.groups["edge_u0"].clone();
    m.groups.insert("edge_x0".to_string(), edge);
    m
}

/// A sheet of `nu × nv` quads, each split along the same diagonal, with vertex (i, j) at
/// `place(i/nu, j/nv)` in row-major order (u fastest) and UV (u, v). Triangles wind
/// counter-clockwise in (u, v), so a sheet placed with u along +X and v along +Z faces +Y.
/// Groups: `corners`, `edge_u0` and `edge_u1` (the columns at u = 0 and u = 1).
pub fn sheet(nu: usize, nv: usize, place: impl Fn(f64, f64) -> Vec3) -> TriMesh {
    assert!(
        nu >= 1 && nv >= 1,
        "a sheet needs at least one subdivision each way"
    );
    let mut positions = Vec::with_capacity((nu + 1) * (nv + 1));
    let mut uvs = Vec::with_capacity((nu + 1) * (nv + 1));
    for j in 0..=nv {
        for i in 0..=nu {
            let (u, v) = (i as f64 / nu as f64, j as f64 / nv as f64);
            positions.push(place(u, v));
            uvs.push([u, v]);
        }
    }
    let id = |i: usize, j: usize| (j * (nu + 1) + i) as u32;
    let mut triangles = Vec::with_capacity(2 * nu * nv);
    for j in 0..nv {
        for i in 0..nu {
            // Counter-clockwise seen from +Y, so normals point up.
            triangles.push([id(i, j), id(i, j + 1), id(i + 1, j + 1)]);
            triangles.push([id(i, j), id(i + 1, j + 1), id(i + 1, j)]);
        }
    }
    let mut groups = BTreeMap::new();
    groups.insert(
        "corners".to_string(),
        vec![id(0, 0), id(nu, 0), id(0, nv), id(nu, nv)],
    );
    groups.insert("edge_u0".to_string(), (0..=nv).map(|j| id(0, j)).collect());
    groups.insert("edge_u1".to_string(), (0..=nv).map(|j| id(nu, j)).collect());
    TriMesh {
        positions,
        triangles,
        uvs: Some(uvs),
        groups,
    }
}

/// A specimen's waviness, as no real one lies perfectly flat (and which folds form depends on
/// it): the height offset, m, at angle `phi` about the specimen's centre, for angular modes
/// 3..=10 with seeded amplitudes (up to 0.05 mm each) and phases. Smooth in angle, so it is the
/// same specimen at any mesh resolution; callers scale it by how far out the point lies.
pub fn waviness(seed: u64, phi: f64) -> f64 {
    (3..=10u64)
        .map(|m| {
            let amplitude = 0.5e-4 * noise(seed, 2 * m);
            let phase = std::f64::consts::PI * noise(seed, 2 * m + 1);
            amplitude * (m as f64 * phi + phase).sin()
        })
        .sum()
}

/// Deterministic noise in [−1, 1] for number `i` of specimen `seed` (splitmix64).
fn noise(seed: u64, i: u64) -> f64 {
    let mut z = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ i.wrapping_add(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_counts_and_normals() {
        let m = grid(2.0, 4, 1.0);
        assert_eq!(m.positions.len(), 25);
        assert_eq!(m.triangles.len(), 32);
        assert!((m.area() - 4.0).abs() < 1e-12);
        let e = m.edges().unwrap();
        // n(n+1) edges each way plus n² diagonals.
        assert_eq!(e.len(), 2 * 4 * 5 + 16);
        for tri in &m.triangles {
            let [a, b, c] = tri.map(|i| m.positions[i as usize]);
            assert!((b - a).cross(&(c - a)).y > 0.0);
        }
        m.check().unwrap();
    }

    #[test]
    fn issues_are_named() {
        let mut m = grid(1.0, 1, 0.0);
        m.triangles.push([0, 1, 9]);
        assert!(matches!(
            m.check(),
            Err(MeshIssue::IndexOutOfRange {
                triangle: 2,
                index: 9,
                ..
            })
        ));
        let mut m = grid(1.0, 1, 0.0);
        m.triangles.push([0, 0, 1]);
        assert!(matches!(
            m.check(),
            Err(MeshIssue::Degenerate { triangle: 2, .. })
        ));
        let mut m = grid(1.0, 1, 0.0);
        m.positions.push(Vec3::new(0.0, 5.0, 0.0));
        m.triangles.push([0, 3, 4]);
        // Edge 0-3 is the diagonal shared by both grid triangles; a third makes it non-manifold.
        assert!(matches!(
            m.check(),
            Err(MeshIssue::NonManifoldEdge { a: 0, b: 3, .. })
        ));
        let mut m = grid(1.0, 1, 0.0);
        m.positions[1].x = f64::NAN;
        assert!(matches!(
            m.check(),
            Err(MeshIssue::NonFinite { vertex: 1, .. })
        ));
    }

    #[test]
    fn refining_a_grid_gives_the_finer_grid() {
        let coarse = grid(2.0, 4, 1.0);
        let r = coarse.refine(0.125);
        // Sides 0.5 m (the median edge) need two halvings to reach 0.125 m.
        assert_eq!(r.levels, 2);
        let fine = grid(2.0, 16, 1.0);
        assert_eq!(r.mesh.positions.len(), fine.positions.len());
        assert_eq!(r.mesh.triangles.len(), fine.triangles.len());
        assert!((r.mesh.area() - coarse.area()).abs() < 1e-12);
        assert_eq!(&r.mesh.positions[..25], &coarse.positions[..]);
        r.mesh.check().unwrap();
        // Every refined triangle is one of the fine grid's, with its winding.
        let key = |m: &TriMesh, t: &[u32; 3]| {
            let p = t.map(|i| m.positions[i as usize]);
            let q = |v: Vec3| ((v.x * 8.0).round() as i64, (v.z * 8.0).round() as i64);
            let mut k = [q(p[0]), q(p[1]), q(p[2])];
            // Rotate so the smallest corner is first: same cycle, same winding.
            let first = (0..3).min_by_key(|&i| k[i]).unwrap();
            k.rotate_left(first);
            k
        };
        let mut a: Vec<_> = r.mesh.triangles.iter().map(|t| key(&r.mesh, t)).collect();
        let mut b: Vec<_> = fine.triangles.iter().map(|t| key(&fine, t)).collect();
        a.sort();
        b.sort();
        assert_eq!(a, b);
        // UVs are interpolated; an edge group runs along its edge, corners stay four points.
        let uv = r.mesh.uvs.as_ref().unwrap();
        for (p, t) in r.mesh.positions.iter().zip(uv) {
            assert!((t[0] - (p.x + 1.0) / 2.0).abs() < 1e-12);
            assert!((t[1] - (p.z + 1.0) / 2.0).abs() < 1e-12);
        }
        assert_eq!(r.mesh.groups["edge_u0"].len(), 17);
        assert!(r.mesh.groups["edge_u0"]
            .iter()
            .all(|&v| (r.mesh.positions[v as usize].x + 1.0).abs() < 1e-12));
        assert_eq!(r.mesh.groups["corners"].len(), 4);
        // Already fine enough: nothing changes.
        let same = coarse.refine(0.5);
        assert_eq!((same.levels, &same.mesh), (0, &coarse));
    }

    #[test]
    fn refining_a_curved_sheet_rounds_it() {
        // A half cylinder, radius 0.5 m, six facets around and two along.
        let coarse = sheet(6, 2, |u, v| {
            let a = std::f64::consts::PI * u;
            Vec3::new(0.5 * a.cos(), 0.5 * a.sin(), v)
        });
        let r = coarse.refine(0.13);
        assert_eq!(r.levels, 2);
        let radial = |p: &Vec3| ((p.x * p.x + p.y * p.y).sqrt() - 0.5).abs();
        // Splitting on the chords would leave the new vertices 1.7 cm inside (0.5 (1 − cos 15°)).
        let chord = 0.5 * (1.0 - 15f64.to_radians().cos());
        let worst = |keep: &dyn Fn(&Vec3) -> bool| {
            r.mesh
                .positions
                .iter()
                .filter(|p| keep(p))
                .map(radial)
                .fold(0.0, f64::max)
        };
        // Away from the open sides: 0.86 mm; on the facets next to them, where the missing
        // neighbours are extrapolated flat, about half the chords' error.
        let (inner, all) = (worst(&|p| p.x.abs() < 0.3), worst(&|_| true));
        assert!(
            inner < 0.1 * chord,
            "{inner} m off the cylinder, chords {chord} m"
        );
        assert!(
            all < 0.6 * chord,
            "{all} m off the cylinder, chords {chord} m"
        );
        // The straight direction stays straight, and the original vertices stay put.
        assert!(r
            .mesh
            .positions
            .iter()
            .all(|p| (-1e-12..=1.0 + 1e-12).contains(&p.z)));
        assert_eq!(&r.mesh.positions[..21], &coarse.positions[..]);
        r.mesh.check().unwrap();
        // A flat mesh, however irregular, splits at its midpoints.
        let mut flat = grid(1.0, 3, 0.2);
        for (i, p) in flat.positions.iter_mut().enumerate() {
            p.x += 0.05 * (i as f64 * 1.7).sin();
            p.z += 0.05 * (i as f64 * 2.3).cos();
        }
        let r = flat.refine(0.1);
        for (k, [a, b]) in r.parents.iter().enumerate() {
            let p = &r.mesh.positions;
            let mid = (p[*a as usize] + p[*b as usize]) * 0.5;
            assert!((p[r.original_vertices + k] - mid).norm() < 1e-12);
        }
    }
}
