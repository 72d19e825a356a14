//! Block-sparse (3×3 blocks) symmetric matrices with a pattern fixed by the model's elements,
//! and the deterministic parallel kernels the implicit solver needs.

use nalgebra::Matrix3;
use rayon::prelude::*;

use crate::Vec3;

pub type Block = Matrix3<f64>;

/// Rows handed to one rayon task: large enough to amortise the task, small enough to balance.
const ROWS_PER_TASK: usize = 1024;
/// Shortest run of particles worth splitting across threads (below it, one thread does it).
pub const MIN_PAR_LEN: usize = 2048;

/// Compressed block rows: row `i` holds blocks `row_start[i]..row_start[i+1]` at columns `cols`.
#[derive(Clone, Debug, Default)]
pub struct BlockPattern {
    pub row_start: Vec<u32>,
    pub cols: Vec<u32>,
    pub diagonal: Vec<u32>,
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

    /// The slot of block (row, col); the pair must be in the pattern.
    pub fn slot(&self, row: u32, col: u32) -> u32 {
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

/// y = A x.
pub fn multiply(p: &BlockPattern, values: &[Block], x: &[Vec3], y: &mut [Vec3]) {
    y.par_chunks_mut(ROWS_PER_TASK)
        .enumerate()
        .for_each(|(chunk, ys)| {
            let first = chunk * ROWS_PER_TASK;
            for (k, yi) in ys.iter_mut().enumerate() {
                let i = first + k;
                let (s, e) = (p.row_start[i] as usize, p.row_start[i + 1] as usize);
                let mut acc = Vec3::zeros();
                for slot in s..e {
                    acc += values[slot] * x[p.cols[slot] as usize];
                }
                *yi = acc;
            }
        });
}

/// The number of fixed chunks `n` rows are summed in (one partial sum each).
pub fn chunks(n: usize) -> usize {
    n.div_ceil(ROWS_PER_TASK)
}

/// q = S A c and returns c·q (S zeroes the rows of `pinned` particles): one pass of the
/// conjugate-gradient iteration. Partial sums in fixed chunks, as in `dot`.
pub fn multiply_filtered_dot(
    p: &BlockPattern,
    values: &[Block],
    c: &[Vec3],
    q: &mut [Vec3],
    pinned: &[bool],
    partials: &mut [f64],
) -> f64 {
    partials
        .par_iter_mut()
        .zip(q.par_chunks_mut(ROWS_PER_TASK))
        .enumerate()
        .for_each(|(chunk, (partial, qs))| {
            let first = chunk * ROWS_PER_TASK;
            let mut sum = 0.0;
            for (k, qi) in qs.iter_mut().enumerate() {
                let i = first + k;
                if pinned[i] {
                    *qi = Vec3::zeros();
                    continue;
                }
                let (s, e) = (p.row_start[i] as usize, p.row_start[i + 1] as usize);
                let mut acc = Vec3::zeros();
                for slot in s..e {
                    acc += values[slot] * c[p.cols[slot] as usize];
                }
                *qi = acc;
                sum += acc.dot(&c[i]);
            }
            *partial = sum;
        });
    partials.iter().sum()
}

/// The rest of a conjugate-gradient iteration but the product, in one pass: x += α c,
/// r −= α q, s = S P r (P the block preconditioner), and returns r·s.
#[allow(clippy::too_many_arguments)]
pub fn step_and_precondition(
    alpha: f64,
    c: &[Vec3],
    q: &[Vec3],
    x: &mut [Vec3],
    r: &mut [Vec3],
    s: &mut [Vec3],
    preconditioner: &[Block],
    pinned: &[bool],
    partials: &mut [f64],
) -> f64 {
    partials
        .par_iter_mut()
        .zip(x.par_chunks_mut(ROWS_PER_TASK))
        .zip(r.par_chunks_mut(ROWS_PER_TASK))
        .zip(s.par_chunks_mut(ROWS_PER_TASK))
        .enumerate()
        .for_each(|(chunk, (((partial, xs), rs), ss))| {
            let first = chunk * ROWS_PER_TASK;
            let mut sum = 0.0;
            for k in 0..xs.len() {
                let i = first + k;
                xs[k] += c[i] * alpha;
                rs[k] -= q[i] * alpha;
                ss[k] = if pinned[i] {
                    Vec3::zeros()
                } else {
                    preconditioner[i] * rs[k]
                };
                sum += rs[k].dot(&ss[k]);
            }
            *partial = sum;
        });
    partials.iter().sum()
}

/// c = S (s + β c).
pub fn next_direction(c: &mut [Vec3], s: &[Vec3], beta: f64, pinned: &[bool]) {
    c.par_chunks_mut(ROWS_PER_TASK)
        .enumerate()
        .for_each(|(chunk, cs)| {
            let first = chunk * ROWS_PER_TASK;
            for (k, ci) in cs.iter_mut().enumerate() {
                let i = first + k;
                *ci = if pinned[i] {
                    Vec3::zeros()
                } else {
                    s[i] + *ci * beta
                };
            }
        });
}

/// Σ a_i · b_i, summed in fixed chunks and then in order, so the result does not depend on the
/// thread count or on scheduling (bit-identical bakes).
pub fn dot(a: &[Vec3], b: &[Vec3]) -> f64 {
    let partial: Vec<f64> = a
        .par_chunks(ROWS_PER_TASK)
        .zip(b.par_chunks(ROWS_PER_TASK))
        .map(|(a, b)| a.iter().zip(b).map(|(x, y)| x.dot(y)).sum::<f64>())
        .collect();
    partial.iter().sum()
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
