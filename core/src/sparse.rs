//! Block-sparse (3×3 blocks) symmetric matrices with a pattern fixed by the model's elements,
//! and the deterministic parallel kernels the implicit solver needs.

use nalgebra::Matrix3;
use rayon::prelude::*;

use crate::Vec3;

pub type Block = Matrix3<f64>;

/// A block of a Gauss–Seidel triangle in single precision, column-major as `Block`: the sweeps,
/// which stream the triangles and are most of a solve, read half the bytes (at N = 160 A's
/// off-diagonal blocks no longer fit the 32 MiB L3 in double precision; they do in single).
/// L and U are rounded from the same blocks, so L = Uᵀ still: CG solves the system with A's
/// off-diagonal blocks rounded to 24 bits (relative 6e-8), its right-hand side in double.
type Block32 = [f32; 9];

fn single(b: &Block) -> Block32 {
    let mut out = [0.0f32; 9];
    for (o, v) in out.iter_mut().zip(b.as_slice()) {
        *o = *v as f32;
    }
    out
}

fn double(b: &Block32) -> Block {
    Block::from_iterator(b.iter().map(|&v| v as f64))
}

/// Rows handed to one rayon task: large enough to amortise the task, small enough to balance.
const ROWS_PER_TASK: usize = 1024;
/// Shortest run of particles (or elements) worth splitting across threads (below it, one thread
/// does it). 512 splits the demo's 1 681 particles: 0.83× its wall time at two threads against
/// 2 048, the same at N = 80 and at one thread (`docs/measurements.md`).
pub const MIN_PAR_LEN: usize = 512;

/// Compressed block rows: row `r` holds blocks `row_start[r]..row_start[r+1]` at columns `cols`.
/// Rows are particles, or after `renumbered` positions in another order (`position`);
/// `diagonal` and `slot` always take particles.
#[derive(Clone, Debug, Default)]
pub struct BlockPattern {
    pub row_start: Vec<u32>,
    pub cols: Vec<u32>,
    /// Each particle's diagonal slot.
    pub diagonal: Vec<u32>,
    /// Each particle's row (empty: row i is particle i).
    pub position: Vec<u32>,
}

impl BlockPattern {
    /// The pattern coupling every pair of vertices within each element (vertex lists).
    pub fn from_elements<'a>(n: usize, elements: impl Iterator<Item = &'a [u32]>) -> Self {
        let mut rows: Vec<Vec<u32>> = (0..n as u32).map(|i| vec![i]).collect();
        for e in elements {
            for &a in e {
                for &b in e {
                    if a != b {
                        rows[a as usize].push(b);
                    }
                }
            }
        }
        let mut p = BlockPattern {
            row_start: Vec::with_capacity(n + 1),
            ..Default::default()
        };
        p.row_start.push(0);
        for (i, row) in rows.iter_mut().enumerate() {
            row.sort_unstable();
            row.dedup();
            let start = p.cols.len();
            p.diagonal
                .push((start + row.binary_search(&(i as u32)).unwrap()) as u32);
            p.cols.extend_from_slice(row);
            p.row_start.push(p.cols.len() as u32);
        }
        p
    }

    /// The same pattern with particle `order[r]` as row r (and as column r).
    pub fn renumbered(&self, order: &[u32]) -> BlockPattern {
        let n = self.rows();
        let mut position = vec![0u32; n];
        for (r, &i) in order.iter().enumerate() {
            position[i as usize] = r as u32;
        }
        let mut p = BlockPattern {
            row_start: Vec::with_capacity(n + 1),
            cols: Vec::with_capacity(self.cols.len()),
            diagonal: vec![0; n],
            position: Vec::new(),
        };
        p.row_start.push(0);
        let mut row = Vec::new();
        for (r, &i) in order.iter().enumerate() {
            let i = i as usize;
            row.clear();
            row.extend(
                self.cols[self.row_start[i] as usize..self.row_start[i + 1] as usize]
                    .iter()
                    .map(|&j| position[j as usize]),
            );
            row.sort_unstable();
            let start = p.cols.len();
            p.diagonal[i] = (start + row.binary_search(&(r as u32)).unwrap()) as u32;
            p.cols.extend_from_slice(&row);
            p.row_start.push(p.cols.len() as u32);
        }
        p.position = position;
        p
    }

    /// Particle i's row.
    #[inline]
    pub fn row_of(&self, i: u32) -> u32 {
        if self.position.is_empty() {
            i
        } else {
            self.position[i as usize]
        }
    }

    /// The slot of block (row, col) of particles; the pair must be in the pattern.
    pub fn slot(&self, row: u32, col: u32) -> u32 {
        let (row, col) = (self.row_of(row), self.row_of(col));
        let (s, e) = (
            self.row_start[row as usize] as usize,
            self.row_start[row as usize + 1] as usize,
        );
        s as u32
            + self.cols[s..e]
                .binary_search(&col)
                .expect("pair outside the block pattern") as u32
    }

    /// Slots of all `(a, b)` pairs of an element, row-major.
    pub fn element_slots<const N: usize, const M: usize>(&self, v: &[u32; N]) -> [u32; M] {
        debug_assert_eq!(N * N, M);
        let mut out = [0u32; M];
        for (i, &a) in v.iter().enumerate() {
            for (j, &b) in v.iter().enumerate() {
                out[i * N + j] = self.slot(a, b);
            }
        }
        out
    }

    pub fn rows(&self) -> usize {
        self.diagonal.len()
    }
}

/// A compressed list per row (a particle, a block slot): row r's items are
/// `items[start[r]..start[r + 1]]`, in the order they were given.
#[derive(Clone, Debug, Default)]
pub struct Lists<T> {
    start: Vec<u32>,
    items: Vec<T>,
}

impl<T: Copy + Default> Lists<T> {
    /// From (row, item) pairs (iterated twice: once to count, once to fill).
    pub fn build(rows: usize, entries: impl Iterator<Item = (usize, T)> + Clone) -> Self {
        let mut start = vec![0u32; rows + 1];
        for (r, _) in entries.clone() {
            start[r + 1] += 1;
        }
        for r in 0..rows {
            start[r + 1] += start[r];
        }
        let mut fill = start.clone();
        let mut items = vec![T::default(); start[rows] as usize];
        for (r, item) in entries {
            items[fill[r] as usize] = item;
            fill[r] += 1;
        }
        Lists { start, items }
    }

    pub fn of(&self, r: usize) -> &[T] {
        &self.items[self.start[r] as usize..self.start[r + 1] as usize]
    }
}

#[cfg(target_arch = "x86_64")]
mod fma {
    use super::{Block, Block32, GaussSeidel, Triangle};
    use crate::Vec3;
    use std::arch::x86_64::*;

    /// acc + b x for one block: its columns (9 contiguous f64, column-major, 3 apart) as
    /// four-lane loads, the fourth lane unused (the third column masked, so no load reads past
    /// the block).
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn block_times(b: &Block, x: &Vec3, acc: __m256d) -> __m256d {
        let b = b.as_slice();
        // SAFETY: the loads read b[0..4] and b[3..7], inside the block's 9 entries; the masked
        // one reads b[6..9] only.
        unsafe {
            let third = _mm256_set_epi64x(0, -1, -1, -1);
            let acc = _mm256_fmadd_pd(_mm256_loadu_pd(b.as_ptr()), _mm256_set1_pd(x.x), acc);
            let acc = _mm256_fmadd_pd(_mm256_loadu_pd(b[3..].as_ptr()), _mm256_set1_pd(x.y), acc);
            let third = _mm256_maskload_pd(b[6..].as_ptr(), third);
            _mm256_fmadd_pd(third, _mm256_set1_pd(x.z), acc)
        }
    }

    /// `block_times` for a single-precision block, widened to double as it loads (the third
    /// column masked as there).
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn block32_times(b: &Block32, x: &Vec3, acc: __m256d) -> __m256d {
        // SAFETY: the loads read b[0..4] and b[3..7], inside the block's 9 entries; the masked
        // one reads b[6..9] only.
        unsafe {
            let p = b.as_ptr();
            let third = _mm_set_epi32(0, -1, -1, -1);
            let first = _mm256_cvtps_pd(_mm_loadu_ps(p));
            let second = _mm256_cvtps_pd(_mm_loadu_ps(p.add(3)));
            let third = _mm256_cvtps_pd(_mm_maskload_ps(p.add(6), third));
            let acc = _mm256_fmadd_pd(first, _mm256_set1_pd(x.x), acc);
            let acc = _mm256_fmadd_pd(second, _mm256_set1_pd(x.y), acc);
            _mm256_fmadd_pd(third, _mm256_set1_pd(x.z), acc)
        }
    }

    /// Σ blocks x[col − offset] over row `a` of a triangle, in two chains (the even blocks and
    /// the odd: one chain would wait on its fused adds' latency).
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn row_sum(tri: &Triangle, a: usize, x: &[Vec3], offset: usize) -> __m256d {
        let (blocks, cols) = tri.row(a);
        let (mut even, mut odd) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        let mut j = 0;
        while j + 1 < blocks.len() {
            even = block32_times(&blocks[j], &x[cols[j] as usize - offset], even);
            odd = block32_times(&blocks[j + 1], &x[cols[j + 1] as usize - offset], odd);
            j += 2;
        }
        if j < blocks.len() {
            even = block32_times(&blocks[j], &x[cols[j] as usize - offset], even);
        }
        _mm256_add_pd(even, odd)
    }

    /// `super::times_rows` with fused multiply-adds.
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn times_rows(gs: &GaussSeidel, x: &[Vec3], first: usize, out: &mut [Vec3]) {
        let mut lanes = [0.0f64; 4];
        for (k, o) in out.iter_mut().enumerate() {
            let a = first + k;
            let d = block_times(&gs.diagonal[a], &x[a], row_sum(&gs.lower, a, x, 0));
            let sum = _mm256_add_pd(d, row_sum(&gs.upper, a, x, 0));
            // SAFETY: four f64 into four.
            unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), sum) };
            *o = Vec3::new(lanes[0], lanes[1], lanes[2]);
        }
    }

    /// `super::sweep` with fused multiply-adds.
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn sweep(
        s: &super::Sweep,
        first: usize,
        v: &[Vec3],
        out: &mut [Vec3],
        mut sums: Option<&mut [Vec3]>,
    ) {
        let (tri, inverse, x, offset) = (s.triangle, s.inverse, s.solved, s.offset);
        let mut lanes = [0.0f64; 4];
        for (k, o) in out.iter_mut().enumerate() {
            let a = first + k;
            // SAFETY: four f64 into four.
            unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), row_sum(tri, a, x, offset)) };
            let sum = Vec3::new(lanes[0], lanes[1], lanes[2]);
            let rest = v[k] - sum;
            // SAFETY: as above.
            unsafe {
                _mm256_storeu_pd(
                    lanes.as_mut_ptr(),
                    block_times(&inverse[a], &rest, _mm256_setzero_pd()),
                )
            };
            *o = Vec3::new(lanes[0], lanes[1], lanes[2]);
            if let Some(s) = sums.as_deref_mut() {
                s[k] = sum;
            }
        }
    }
}

/// The number of fixed chunks `n` rows are summed in (one partial sum each).
fn chunks(n: usize) -> usize {
    n.div_ceil(ROWS_PER_TASK)
}

/// Σ a_i · b_i, summed in fixed chunks and then in order, so the result does not depend on the
/// thread count or on scheduling (bit-identical bakes).
#[cfg(test)]
pub(crate) fn dot(a: &[Vec3], b: &[Vec3]) -> f64 {
    let partial: Vec<f64> = a
        .par_chunks(ROWS_PER_TASK)
        .zip(b.par_chunks(ROWS_PER_TASK))
        .map(|(a, b)| a.iter().zip(b).map(|(x, y)| x.dot(y)).sum::<f64>())
        .collect();
    partial.iter().sum()
}

/// A colouring of the pattern's rows (no two coupled rows share a colour), and the pattern
/// renumbered so that each colour's rows are consecutive: the order of symmetric Gauss–Seidel's
/// sweeps (`GaussSeidel`). Greedy in row order; a regular triangle grid with its hinges' wings
/// takes four colours.
#[derive(Clone, Debug, Default)]
pub struct Colouring {
    /// Original row of each position, colour by colour (rows in increasing order within one).
    pub order: Vec<u32>,
    /// Positions `colour_start[c]..colour_start[c + 1]` hold colour c.
    pub colour_start: Vec<usize>,
}

impl Colouring {
    pub fn new(p: &BlockPattern) -> Self {
        let n = p.rows();
        let mut colour = vec![u32::MAX; n];
        let mut taken: Vec<bool> = Vec::new();
        for i in 0..n {
            taken.iter_mut().for_each(|t| *t = false);
            for &j in &p.cols[p.row_start[i] as usize..p.row_start[i + 1] as usize] {
                let c = colour[j as usize];
                if c != u32::MAX {
                    if c as usize >= taken.len() {
                        taken.resize(c as usize + 1, false);
                    }
                    taken[c as usize] = true;
                }
            }
            colour[i] = taken.iter().position(|t| !t).unwrap_or(taken.len()) as u32;
        }
        let colours = colour.iter().map(|&c| c as usize + 1).max().unwrap_or(0);
        let mut colour_start = vec![0usize; colours + 1];
        for &c in &colour {
            colour_start[c as usize + 1] += 1;
        }
        for c in 0..colours {
            colour_start[c + 1] += colour_start[c];
        }
        let mut fill = colour_start.clone();
        let mut order = vec![0u32; n];
        for (i, &c) in colour.iter().enumerate() {
            order[fill[c as usize]] = i as u32;
            fill[c as usize] += 1;
        }
        Colouring {
            order,
            colour_start,
        }
    }

    pub fn colours(&self) -> usize {
        self.colour_start.len() - 1
    }

    /// `out[a] = v[order[a]]`.
    pub fn gather(&self, v: &[Vec3], out: &mut [Vec3]) {
        out.par_iter_mut()
            .zip(&self.order)
            .with_min_len(MIN_PAR_LEN)
            .for_each(|(o, &i)| *o = v[i as usize]);
    }

    /// `out[order[a]] = v[a]`.
    pub fn scatter(&self, v: &[Vec3], out: &mut [Vec3]) {
        // One sequential pass (once a solve): every original row is written by one position.
        for (a, &i) in self.order.iter().enumerate() {
            out[i as usize] = v[a];
        }
    }
}

/// Rows a triangular sweep hands one task.
const SWEEP_ROWS: usize = 256;

/// What one colour's triangular sweep reads: its triangle of A, D⁻¹, and the rows already
/// solved (positions `offset..`), which its rows' blocks couple them to.
struct Sweep<'a> {
    triangle: &'a Triangle,
    inverse: &'a [Block],
    solved: &'a [Vec3],
    offset: usize,
}

/// Rows `first..first + out.len()` of a triangular sweep: Σ = Σ blocks x[col − offset] over each
/// row's blocks of the triangle (in two chains, `row_sum`; x the solved rows),
/// out = D⁻¹ (v − Σ) with `v` the same rows, and Σ into `sums`.
fn sweep(s: &Sweep, first: usize, v: &[Vec3], out: &mut [Vec3], sums: Option<&mut [Vec3]>) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has AVX2 and FMA (checked above).
        unsafe { fma::sweep(s, first, v, out, sums) };
        return;
    }
    let (tri, inverse, x, offset) = (s.triangle, s.inverse, s.solved, s.offset);
    let mut sums = sums;
    for (k, o) in out.iter_mut().enumerate() {
        let a = first + k;
        let sum = row_sum(tri, a, x, offset);
        *o = inverse[a] * (v[k] - sum);
        if let Some(s) = sums.as_deref_mut() {
            s[k] = sum;
        }
    }
}

/// `fma::row_sum` without FMA, in the same two chains.
fn row_sum(tri: &Triangle, a: usize, x: &[Vec3], offset: usize) -> Vec3 {
    let (blocks, cols) = tri.row(a);
    let (mut even, mut odd) = (Vec3::zeros(), Vec3::zeros());
    let mut j = 0;
    while j + 1 < blocks.len() {
        even += double(&blocks[j]) * x[cols[j] as usize - offset];
        odd += double(&blocks[j + 1]) * x[cols[j + 1] as usize - offset];
        j += 2;
    }
    if j < blocks.len() {
        even += double(&blocks[j]) * x[cols[j] as usize - offset];
    }
    even + odd
}

/// Rows `first..first + out.len()` of (L + D + U) x, from `gs`'s triangles and D.
fn times_rows(gs: &GaussSeidel, x: &[Vec3], first: usize, out: &mut [Vec3]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has AVX2 and FMA (checked above).
        unsafe { fma::times_rows(gs, x, first, out) };
        return;
    }
    times_rows_portable(gs, x, first, out);
}

/// `times_rows` without FMA.
fn times_rows_portable(gs: &GaussSeidel, x: &[Vec3], first: usize, out: &mut [Vec3]) {
    for (k, o) in out.iter_mut().enumerate() {
        let a = first + k;
        *o = row_sum(&gs.lower, a, x, 0) + gs.diagonal[a] * x[a] + row_sum(&gs.upper, a, x, 0);
    }
}

/// Rows of CG's update: x += α t, r ← r − α (t + w), s = D r; returns Σ r · s. Every vector
/// is the chunk's rows, so the loop sees seven slices of one length: 2.7× faster at N = 80
/// than the same loop indexing the whole vectors at `first + k` (one core, same bits).
fn update_rows(
    alpha: f64,
    t: &[Vec3],
    w: &[Vec3],
    diagonal: &[Block],
    x: &mut [Vec3],
    r: &mut [Vec3],
    s: &mut [Vec3],
) -> f64 {
    let mut sum = 0.0;
    for k in 0..x.len() {
        x[k] += t[k] * alpha;
        r[k] -= (t[k] + w[k]) * alpha;
        s[k] = diagonal[k] * r[k];
        sum += r[k].dot(&s[k]);
    }
    sum
}

/// Symmetric Gauss–Seidel in colour order, A = L + D + U (L: the blocks coupling a row to rows
/// of earlier colours; U = Lᵀ), as a CG preconditioner M = (D + L) D⁻¹ (D + U) applied by
/// Eisenstat's (1981) trick: CG runs on Â = (D + L)⁻¹ A (D + U)⁻¹ with D as its preconditioner,
/// and with t = (D + U)⁻¹ v, Â v = t + (D + L)⁻¹ (v − D t): two sweeps, each over half the
/// off-diagonal blocks, cost one product with A. Every vector here is in colour order; each
/// colour's rows are independent, so a sweep runs a colour at a time in parallel, and every
/// sum is taken in fixed chunks: the bits do not depend on the thread count.
#[derive(Clone, Debug, Default)]
pub struct GaussSeidel {
    /// D and D⁻¹ per position (pinned rows: zero, so that they stay zero).
    diagonal: Vec<Block>,
    inverse: Vec<Block>,
    /// L and U apart, each row's blocks together: a sweep streams only its own half of A
    /// (within a row of A its blocks below and above the diagonal share cache lines).
    lower: Triangle,
    upper: Triangle,
    /// Colour c's sweep chunks sum into `sweep_partials[colour_chunks[c]..colour_chunks[c + 1]]`.
    colour_chunks: Vec<usize>,
    sweep_partials: Vec<f64>,
    /// One partial sum per `ROWS_PER_TASK` rows.
    row_partials: Vec<f64>,
}

/// For every slot of `p`, the block of A's upper triangle (column ≥ row; numbered in slot
/// order) that holds it, and whether it holds it transposed (a slot below the diagonal: A is
/// symmetric, so its upper triangle is all of it).
pub fn upper_sources(p: &BlockPattern) -> Vec<(u32, bool)> {
    let n = p.rows();
    let mut index = vec![u32::MAX; p.cols.len()];
    let mut upper = 0u32;
    for r in 0..n {
        for slot in p.row_start[r] as usize..p.row_start[r + 1] as usize {
            if p.cols[slot] as usize >= r {
                index[slot] = upper;
                upper += 1;
            }
        }
    }
    let mut source = vec![(0u32, false); p.cols.len()];
    for r in 0..n {
        for slot in p.row_start[r] as usize..p.row_start[r + 1] as usize {
            let c = p.cols[slot] as usize;
            source[slot] = if c >= r {
                (index[slot], false)
            } else {
                // Block (c, r) of row c: the pattern is symmetric.
                let row = p.row_start[c] as usize..p.row_start[c + 1] as usize;
                let at = p.cols[row.clone()].binary_search(&(r as u32));
                (
                    index[row.start + at.expect("the pattern is symmetric")],
                    true,
                )
            };
        }
    }
    source
}

/// One triangle of A: position a's blocks `blocks[start[a]..start[a + 1]]` at positions
/// `cols[…]`, copied from A's upper blocks `sources[…]` (transposed for L).
#[derive(Clone, Debug, Default)]
struct Triangle {
    start: Vec<u32>,
    cols: Vec<u32>,
    sources: Vec<u32>,
    lower: bool,
    blocks: Vec<Block32>,
}

impl Triangle {
    fn new(p: &BlockPattern, k: &Colouring, upper_of: &[(u32, bool)], lower: bool) -> Self {
        let mut t = Triangle {
            start: vec![0],
            lower,
            ..Default::default()
        };
        for (a, &i) in k.order.iter().enumerate() {
            let d = p.diagonal[i as usize] as usize;
            let range = if lower {
                p.row_start[a] as usize..d
            } else {
                d + 1..p.row_start[a + 1] as usize
            };
            for slot in range {
                t.sources.push(upper_of[slot].0);
                t.cols.push(p.cols[slot]);
            }
            t.start.push(t.sources.len() as u32);
        }
        t.blocks = vec![[0.0; 9]; t.sources.len()];
        t
    }

    fn copy(&mut self, upper: &[Block]) {
        let lower = self.lower;
        self.blocks
            .par_iter_mut()
            .zip(&self.sources)
            .with_min_len(4 * MIN_PAR_LEN)
            .for_each(|(b, &s)| {
                let u = &upper[s as usize];
                *b = single(&if lower { u.transpose() } else { *u });
            });
    }

    /// Whether the blocks are bit for bit those `copy` would make from `upper` (a debug check).
    fn holds(&self, upper: &[Block]) -> bool {
        self.blocks.iter().zip(&self.sources).all(|(b, &s)| {
            let u = &upper[s as usize];
            let c = single(&if self.lower { u.transpose() } else { *u });
            b.iter().zip(&c).all(|(x, y)| x.to_bits() == y.to_bits())
        })
    }

    #[inline]
    fn row(&self, a: usize) -> (&[Block32], &[u32]) {
        let (s, e) = (self.start[a] as usize, self.start[a + 1] as usize);
        (&self.blocks[s..e], &self.cols[s..e])
    }
}

impl GaussSeidel {
    /// L, D, U and D⁻¹ from A's blocks on and above the diagonal, `upper` (numbered as
    /// `upper_sources(p)`, given as `upper_of`), of the renumbered pattern `p`; a pinned row's
    /// D and D⁻¹ are zero (its unknown is held at zero, its couplings ignored). With
    /// `keep_triangles`, D and D⁻¹ alone, for a system whose blocks off the diagonal are those
    /// of the last update (a solve redone for a changed contact set: contacts touch only the
    /// diagonal).
    pub fn update(
        &mut self,
        p: &BlockPattern,
        upper: &[Block],
        upper_of: &[(u32, bool)],
        k: &Colouring,
        pinned: &[bool],
        keep_triangles: bool,
    ) {
        let n = k.order.len();
        if self.lower.start.len() != n + 1 {
            assert!(!keep_triangles, "triangles kept before they were made");
            self.lower = Triangle::new(p, k, upper_of, true);
            self.upper = Triangle::new(p, k, upper_of, false);
            self.colour_chunks = vec![0];
            for c in 0..k.colours() {
                let rows = k.colour_start[c + 1] - k.colour_start[c];
                let last = self.colour_chunks[c];
                self.colour_chunks.push(last + rows.div_ceil(SWEEP_ROWS));
            }
            self.sweep_partials = vec![0.0; self.colour_chunks[k.colours()]];
            self.row_partials = vec![0.0; chunks(n)];
        }
        if keep_triangles {
            debug_assert!(
                self.lower.holds(upper) && self.upper.holds(upper),
                "triangles kept for a system whose blocks off the diagonal changed"
            );
        } else {
            self.lower.copy(upper);
            self.upper.copy(upper);
        }
        self.diagonal.resize(n, Block::zeros());
        self.inverse.resize(n, Block::zeros());
        self.diagonal
            .par_iter_mut()
            .zip(self.inverse.par_iter_mut())
            .zip(&k.order)
            .with_min_len(MIN_PAR_LEN)
            .for_each(|((d, inv), &i)| {
                if pinned[i as usize] {
                    *d = Block::zeros();
                    *inv = Block::zeros();
                } else {
                    *d = upper[upper_of[p.diagonal[i as usize] as usize].0 as usize];
                    *inv = d.try_inverse().unwrap_or_else(Block::identity);
                }
            });
    }

    /// out = (L + D + U) x in colour order: A x but in pinned rows, whose D is zero.
    pub fn times(&self, x: &[Vec3], out: &mut [Vec3]) {
        out.par_chunks_mut(ROWS_PER_TASK)
            .enumerate()
            .for_each(|(chunk, out)| times_rows(self, x, chunk * ROWS_PER_TASK, out));
    }

    /// out = (D + L)⁻¹ v, colour by colour.
    pub fn forward(&self, k: &Colouring, v: &[Vec3], out: &mut [Vec3]) {
        for c in 0..k.colours() {
            let (start, end) = (k.colour_start[c], k.colour_start[c + 1]);
            let (done, current) = out.split_at_mut(start);
            let done = &*done;
            current[..end - start]
                .par_chunks_mut(SWEEP_ROWS)
                .zip(v[start..end].par_chunks(SWEEP_ROWS))
                .enumerate()
                .for_each(|(chunk, (o, v))| {
                    let first = start + chunk * SWEEP_ROWS;
                    let s = Sweep {
                        triangle: &self.lower,
                        inverse: &self.inverse,
                        solved: done,
                        offset: 0,
                    };
                    sweep(&s, first, v, o, None);
                });
        }
    }

    /// CG's next direction c ← s + β c, then t = (D + U)⁻¹ c and u = U t, colour by colour from
    /// the last (D t = c − u, so Eisenstat's (D + L)⁻¹ (c − D t) is `forward_dot` of u). Each
    /// row's direction is formed just before its sweep reads it: one pass, not two.
    pub fn backward_direction(
        &self,
        k: &Colouring,
        s: &[Vec3],
        beta: f64,
        c: &mut [Vec3],
        t: &mut [Vec3],
        u: &mut [Vec3],
    ) {
        for colour in (0..k.colours()).rev() {
            let (start, end) = (k.colour_start[colour], k.colour_start[colour + 1]);
            let (head, later) = t.split_at_mut(end);
            let later = &*later;
            head[start..]
                .par_chunks_mut(SWEEP_ROWS)
                .zip(u[start..end].par_chunks_mut(SWEEP_ROWS))
                .zip(c[start..end].par_chunks_mut(SWEEP_ROWS))
                .zip(s[start..end].par_chunks(SWEEP_ROWS))
                .enumerate()
                .for_each(|(chunk, (((t, u), c), s))| {
                    for (c, s) in c.iter_mut().zip(s) {
                        *c = s + *c * beta;
                    }
                    let first = start + chunk * SWEEP_ROWS;
                    let s = Sweep {
                        triangle: &self.upper,
                        inverse: &self.inverse,
                        solved: later,
                        offset: end,
                    };
                    sweep(&s, first, c, t, Some(u));
                });
        }
    }

    /// w = (D + L)⁻¹ u after `backward_direction`, and cᵀ Â c = Σ c · (t + w).
    pub fn forward_dot(
        &mut self,
        k: &Colouring,
        u: &[Vec3],
        t: &[Vec3],
        c: &[Vec3],
        w: &mut [Vec3],
    ) -> f64 {
        for colour in 0..k.colours() {
            let (start, end) = (k.colour_start[colour], k.colour_start[colour + 1]);
            let (done, current) = w.split_at_mut(start);
            let done = &*done;
            let partials = &mut self.sweep_partials
                [self.colour_chunks[colour]..self.colour_chunks[colour + 1]];
            let (lower, inverse) = (&self.lower, &self.inverse);
            current[..end - start]
                .par_chunks_mut(SWEEP_ROWS)
                .zip(partials.par_iter_mut())
                .enumerate()
                .for_each(|(chunk, (w, partial))| {
                    let first = start + chunk * SWEEP_ROWS;
                    let rows = first..first + w.len();
                    let s = Sweep {
                        triangle: lower,
                        inverse,
                        solved: done,
                        offset: 0,
                    };
                    sweep(&s, first, &u[rows.clone()], w, None);
                    let (t, c) = (&t[rows.clone()], &c[rows]);
                    *partial = c
                        .iter()
                        .zip(t)
                        .zip(&*w)
                        .map(|((c, t), w)| c.dot(&(t + w)))
                        .sum();
                });
        }
        self.sweep_partials.iter().sum()
    }

    /// CG's update after `forward_dot`: x += α t (x = (D + U)⁻¹ x̂ advances along t),
    /// r ← r − α (t + w), s = D r; returns rᵀ D r.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        alpha: f64,
        t: &[Vec3],
        w: &[Vec3],
        x: &mut [Vec3],
        r: &mut [Vec3],
        s: &mut [Vec3],
    ) -> f64 {
        let diagonal = &self.diagonal;
        self.row_partials
            .par_iter_mut()
            .zip(x.par_chunks_mut(ROWS_PER_TASK))
            .zip(r.par_chunks_mut(ROWS_PER_TASK))
            .zip(s.par_chunks_mut(ROWS_PER_TASK))
            .enumerate()
            .for_each(|(chunk, (((partial, x), r), s))| {
                let first = chunk * ROWS_PER_TASK;
                let rows = first..first + x.len();
                *partial = update_rows(
                    alpha,
                    &t[rows.clone()],
                    &w[rows.clone()],
                    &diagonal[rows],
                    x,
                    r,
                    s,
                );
            });
        self.row_partials.iter().sum()
    }

    /// s = D r; returns rᵀ D r.
    pub fn precondition_dot(&mut self, r: &[Vec3], s: &mut [Vec3]) -> f64 {
        let diagonal = &self.diagonal;
        self.row_partials
            .par_iter_mut()
            .zip(s.par_chunks_mut(ROWS_PER_TASK))
            .enumerate()
            .for_each(|(chunk, (partial, s))| {
                let rows = chunk * ROWS_PER_TASK..chunk * ROWS_PER_TASK + s.len();
                let mut sum = 0.0;
                for ((s, d), r) in s.iter_mut().zip(&diagonal[rows.clone()]).zip(&r[rows]) {
                    *s = d * r;
                    sum += r.dot(s);
                }
                *partial = sum;
            });
        self.row_partials.iter().sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y = A x, A as all of its blocks: the reference (the solver multiplies by the triangles
    /// `GaussSeidel` keeps, `GaussSeidel::times`).
    fn multiply(p: &BlockPattern, values: &[Block], x: &[Vec3], y: &mut [Vec3]) {
        for (i, yi) in y.iter_mut().enumerate() {
            let row = p.row_start[i] as usize..p.row_start[i + 1] as usize;
            *yi = row.map(|s| values[s] * x[p.cols[s] as usize]).sum();
        }
    }

    #[test]
    fn pattern_and_multiply() {
        let p = BlockPattern::from_elements(4, [&[0u32, 1][..], &[1, 2, 3][..]].into_iter());
        assert_eq!(p.cols, vec![0, 1, 0, 1, 2, 3, 1, 2, 3, 1, 2, 3]);
        let mut values = vec![Block::zeros(); p.cols.len()];
        for i in 0..4 {
            values[p.diagonal[i] as usize] = Block::identity() * (i + 1) as f64;
        }
        values[p.slot(0, 1) as usize] = Block::identity();
        let x = vec![
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::zeros(),
            Vec3::zeros(),
        ];
        let mut y = vec![Vec3::zeros(); 4];
        multiply(&p, &values, &x, &mut y);
        assert_eq!(y[0], Vec3::new(1.0, 1.0, 0.0));
        assert_eq!(y[1], Vec3::new(0.0, 2.0, 0.0));
        assert_eq!(dot(&x, &y), 3.0);
    }

    /// The pattern of an n × n vertex grid of triangles (each quad split once) and its hinges'
    /// wings, as the cloth's.
    fn grid(n: u32) -> BlockPattern {
        let at = |i: u32, j: u32| i * n + j;
        let mut elements: Vec<Vec<u32>> = Vec::new();
        for i in 0..n - 1 {
            for j in 0..n - 1 {
                elements.push(vec![at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
                elements.push(vec![at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
                // The hinge across the diagonal, and across the edge to the next quad.
                elements.push(vec![at(i, j), at(i + 1, j + 1), at(i + 1, j), at(i, j + 1)]);
                if j + 2 < n {
                    elements.push(vec![
                        at(i, j + 1),
                        at(i + 1, j + 1),
                        at(i, j),
                        at(i + 1, j + 2),
                    ]);
                }
            }
        }
        BlockPattern::from_elements((n * n) as usize, elements.iter().map(|e| &e[..]))
    }

    /// A symmetric positive definite matrix on `p`: blocks from a fixed sequence, each
    /// diagonal block dominant over its row.
    fn spd_values(p: &BlockPattern) -> Vec<Block> {
        let entry = |k: usize| ((k * 7919) % 1013) as f64 / 1013.0 - 0.5;
        let mut values = vec![Block::zeros(); p.cols.len()];
        for i in 0..p.rows() {
            for slot in p.row_start[i] as usize..p.row_start[i + 1] as usize {
                let j = p.cols[slot] as usize;
                if j < i {
                    // Exact in f32, as the Gauss–Seidel triangles keep their blocks.
                    let b =
                        Block::from_fn(|r, c| entry(9 * (i * 131 + j) + 3 * r + c) as f32 as f64);
                    values[slot] = b;
                    // Row j's block at column i (rows, not particles: `p` may be renumbered).
                    let row = p.row_start[j] as usize..p.row_start[j + 1] as usize;
                    let at = p.cols[row.clone()].binary_search(&(i as u32)).unwrap();
                    values[row.start + at] = b.transpose();
                }
            }
        }
        for i in 0..p.rows() {
            let row = p.row_start[i] as usize..p.row_start[i + 1] as usize;
            let sum: f64 = row.map(|s| values[s].abs().sum()).sum();
            let d = Block::from_fn(|r, c| 0.1 * entry(i + 3 * r + 5 * c));
            values[p.diagonal[i] as usize] = Block::identity() * (sum + 1.0) + d + d.transpose();
        }
        values
    }

    /// No two coupled rows share a colour, the grid takes four, and the renumbered pattern
    /// holds the same matrix: A's product in colour order is the original's, gathered.
    #[test]
    fn the_colouring_is_proper_and_the_renumbered_pattern_is_the_same_matrix() {
        let p = grid(9);
        let k = Colouring::new(&p);
        assert_eq!(k.colours(), 4);
        let mut colour = vec![0; p.rows()];
        for c in 0..k.colours() {
            for &i in &k.order[k.colour_start[c]..k.colour_start[c + 1]] {
                colour[i as usize] = c;
            }
        }
        let mut sorted = k.order.clone();
        sorted.sort_unstable();
        assert!(sorted.iter().enumerate().all(|(a, &i)| a == i as usize));
        for i in 0..p.rows() {
            for &j in &p.cols[p.row_start[i] as usize..p.row_start[i + 1] as usize] {
                assert!(
                    j as usize == i || colour[j as usize] != colour[i],
                    "{i} and {j}"
                );
            }
        }
        let q = p.renumbered(&k.order);
        let values = spd_values(&p);
        let mut moved = vec![Block::zeros(); q.cols.len()];
        for i in 0..p.rows() {
            for slot in p.row_start[i] as usize..p.row_start[i + 1] as usize {
                moved[q.slot(i as u32, p.cols[slot]) as usize] = values[slot];
            }
        }
        for i in 0..p.rows() as u32 {
            assert_eq!(q.slot(i, i), q.diagonal[i as usize]);
        }
        let x: Vec<Vec3> = (0..p.rows())
            .map(|i| Vec3::new(i as f64, 1.0 - i as f64 * 0.3, (i as f64).sin()))
            .collect();
        let (mut y, mut xk, mut yk, mut back) = (
            vec![Vec3::zeros(); p.rows()],
            vec![Vec3::zeros(); p.rows()],
            vec![Vec3::zeros(); p.rows()],
            vec![Vec3::zeros(); p.rows()],
        );
        multiply(&p, &values, &x, &mut y);
        k.gather(&x, &mut xk);
        multiply(&q, &moved, &xk, &mut yk);
        k.scatter(&yk, &mut back);
        for i in 0..p.rows() {
            assert!(
                (back[i] - y[i]).norm() <= 1e-12 * y[i].norm().max(1.0),
                "row {i}"
            );
        }
    }

    /// The sweeps against the triangles they invert, and Eisenstat's product against
    /// (D + L)⁻¹ A (D + U)⁻¹ c, with a pinned row held at zero; `step` and the direction's
    /// update as written out.
    #[test]
    fn the_gauss_seidel_sweeps_are_eisenstats_product() {
        let p = grid(40);
        let n = p.rows();
        assert!(n > 2 * SWEEP_ROWS, "several chunks a colour");
        let k = Colouring::new(&p);
        let q = p.renumbered(&k.order);
        let values = spd_values(&q);
        // A kept as its blocks on and above the diagonal, the rest their transposes.
        let sources = upper_sources(&q);
        let mut upper = vec![Block::zeros(); sources.iter().filter(|s| !s.1).count()];
        for (slot, &(u, transposed)) in sources.iter().enumerate() {
            if !transposed {
                upper[u as usize] = values[slot];
            }
        }
        for row in 0..n {
            for slot in q.row_start[row] as usize..q.row_start[row + 1] as usize {
                let (u, transposed) = sources[slot];
                assert_eq!(transposed, (q.cols[slot] as usize) < row);
                if transposed {
                    assert_eq!(values[slot], upper[u as usize].transpose(), "slot {slot}");
                }
            }
        }
        let mut pinned = vec![false; n];
        pinned[5] = true;
        let mut gs = GaussSeidel::default();
        gs.update(&q, &upper, &sources, &k, &pinned, false);
        let pinned_at = q.position[5] as usize;
        let diagonal = gs.diagonal.clone();
        // (D + L) v and (D + U) v over the colour-ordered rows, from A's own slots.
        let triangle_times = |v: &[Vec3], lower: bool| -> Vec<Vec3> {
            (0..n)
                .map(|a| {
                    let row = q.row_start[a] as usize..q.row_start[a + 1] as usize;
                    let mut sum = diagonal[a] * v[a];
                    for slot in row {
                        let b = q.cols[slot] as usize;
                        let held = a == pinned_at || b == pinned_at;
                        if !held && ((lower && b < a) || (!lower && b > a)) {
                            sum += values[slot] * v[b];
                        }
                    }
                    sum
                })
                .collect()
        };
        let close = |a: &[Vec3], b: &[Vec3], what: &str| {
            for r in 0..n {
                if r != pinned_at {
                    let err = (a[r] - b[r]).norm();
                    assert!(
                        err <= 1e-11 * b[r].norm().max(1.0),
                        "{what}, row {r}: {err:e}"
                    );
                }
            }
        };
        let v: Vec<Vec3> = (0..n)
            .map(|a| Vec3::new((a as f64).cos(), 0.5, (0.3 * a as f64).sin()))
            .collect();
        let mut out = vec![Vec3::zeros(); n];
        gs.forward(&k, &v, &mut out);
        assert_eq!(out[pinned_at], Vec3::zeros());
        close(&triangle_times(&out, true), &v, "forward");
        // The direction: c ← s + β c, then t = (D + U)⁻¹ c, u = U t, w = (D + L)⁻¹ u.
        let (beta, old) = (0.7, v.clone());
        let s: Vec<Vec3> = (0..n)
            .map(|a| {
                if a == pinned_at {
                    Vec3::zeros()
                } else {
                    Vec3::new(1.0, -(a as f64) / n as f64, 0.25)
                }
            })
            .collect();
        let mut c = old.clone();
        c[pinned_at] = Vec3::zeros();
        let (mut t, mut u, mut w) = (
            vec![Vec3::zeros(); n],
            vec![Vec3::zeros(); n],
            vec![Vec3::zeros(); n],
        );
        gs.backward_direction(&k, &s, beta, &mut c, &mut t, &mut u);
        for a in 0..n {
            if a != pinned_at {
                assert_eq!(c[a], s[a] + old[a] * beta);
            }
        }
        close(&triangle_times(&t, false), &c, "backward");
        let cq = gs.forward_dot(&k, &u, &t, &c, &mut w);
        // Â c = t + w solves (D + L) Â c = A t (pinned row and its couplings left out).
        let hat: Vec<Vec3> = (0..n).map(|a| t[a] + w[a]).collect();
        let mut at = vec![Vec3::zeros(); n];
        let mut held = t.clone();
        held[pinned_at] = Vec3::zeros();
        multiply(&q, &values, &held, &mut at);
        close(&triangle_times(&hat, true), &at, "Eisenstat's product");
        // The product with A from the triangles (all rows but the pinned one), by both
        // kernels, from the middle of a chunk on.
        let mut times = vec![Vec3::zeros(); n];
        gs.times(&held, &mut times);
        close(&times, &at, "A t");
        let mut tail = vec![Vec3::zeros(); n - 7];
        times_rows_portable(&gs, &held, 7, &mut tail);
        close(
            &[&times[..7], &tail[..]].concat(),
            &at,
            "A t, portable kernel",
        );
        let expected: f64 = (0..n).map(|a| c[a].dot(&hat[a])).sum();
        assert!(
            (cq - expected).abs() <= 1e-12 * expected.abs(),
            "{cq} against {expected}"
        );
        assert!(cq > 0.0);
        // The update.
        let (mut x, mut r, mut z) = (v.clone(), s.clone(), vec![Vec3::zeros(); n]);
        let rz = gs.step(0.5, &t, &w, &mut x, &mut r, &mut z);
        let mut sum = 0.0;
        for a in 0..n {
            assert_eq!(x[a], v[a] + t[a] * 0.5);
            assert_eq!(r[a], s[a] - (t[a] + w[a]) * 0.5);
            assert_eq!(z[a], diagonal[a] * r[a]);
            sum += r[a].dot(&z[a]);
        }
        assert!((rz - sum).abs() <= 1e-12 * sum.abs());
        assert_eq!(z[pinned_at], Vec3::zeros());
        // A diagonal changed (a contact's spring) and the triangles kept: the product is the
        // new A's, bit for bit as a full update gives it.
        let row = 17;
        let d = q.diagonal[row] as usize;
        upper[sources[d].0 as usize] += Block::identity() * 3.0;
        gs.update(&q, &upper, &sources, &k, &pinned, true);
        let mut fresh = GaussSeidel::default();
        fresh.update(&q, &upper, &sources, &k, &pinned, false);
        let (mut kept, mut full) = (vec![Vec3::zeros(); n], vec![Vec3::zeros(); n]);
        gs.times(&held, &mut kept);
        fresh.times(&held, &mut full);
        assert_eq!(kept, full);
        assert_ne!(kept, times, "the diagonal's change reached the product");
    }
}
