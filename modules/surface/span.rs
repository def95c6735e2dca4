//! Min–max block index ("span space" at block granularity) for fast isovalue changes.
//!
//! The cells are grouped in blocks of `B³` cells (`B` = [`SpanIndex::BLOCK`]); each block keeps
//! the min and max of the `(B+1)³` voxels its cells touch, and whether any of them is
//! non-finite. An edge of the grid can cross the isovalue only if it lies in a block with
//! `min < iso ≤ max` (classification is `v ≥ iso`, so a block whose minimum equals the
//! isovalue is entirely *above* and has no crossing), so `extract` with an index reads only
//! those blocks and produces exactly the mesh of the full scan.
//!
//! References: Livnat, Shen & Johnson, "A near optimal isosurface extraction algorithm using
//! the span space" (NOISE), IEEE TVCG 1996; Wilhelms & Van Gelder, "Octrees for faster
//! isosurface generation", TOG 1992. Here the blocks are listed flat: a query is a linear scan
//! over the block list (262 144 blocks for 512³, well under a millisecond), which is all the
//! extraction needs because it visits blocks in memory order anyway.

use voxflow::data::{ScalarField, Voxel};
use voxflow::with_voxels;

/// Per-block min/max of a field, built once per field revision.
#[derive(Clone, Debug, PartialEq)]
pub struct SpanIndex {
    dims: [usize; 3],
    /// Blocks per axis.
    nb: [usize; 3],
    min: Vec<f32>,
    max: Vec<f32>,
    nonfinite: Vec<bool>,
}

impl SpanIndex {
    /// Cells per block edge.
    pub const BLOCK: usize = 8;

    /// Builds the index (reads the whole field once, in parallel over block rows).
    pub fn build(field: &ScalarField) -> SpanIndex {
        use rayon::prelude::*;
        let dims = field.dims();
        let b = Self::BLOCK;
        let cells = [
            dims[0].saturating_sub(1),
            dims[1].saturating_sub(1),
            dims[2].saturating_sub(1),
        ];
        let nb = [
            cells[0].div_ceil(b),
            cells[1].div_ceil(b),
            cells[2].div_ceil(b),
        ];
        let per_layer = nb[0] * nb[1];
        let rows: Vec<(Vec<f32>, Vec<f32>, Vec<bool>)> = (0..nb[2])
            .into_par_iter()
            .map(|kb| with_voxels!(field.voxels(), v => block_layer(v, dims, nb, kb)))
            .collect();
        let mut min = Vec::with_capacity(per_layer * nb[2]);
        let mut max = Vec::with_capacity(per_layer * nb[2]);
        let mut nonfinite = Vec::with_capacity(per_layer * nb[2]);
        for (a, c, d) in rows {
            min.extend(a);
            max.extend(c);
            nonfinite.extend(d);
        }
        SpanIndex {
            dims,
            nb,
            min,
            max,
            nonfinite,
        }
    }

    /// Dims of the field the index was built for.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }
    /// Blocks per axis.
    pub fn blocks(&self) -> [usize; 3] {
        self.nb
    }
    /// Total number of blocks.
    pub fn block_count(&self) -> usize {
        self.min.len()
    }

    /// Whether block `(ib, jb, kb)` may hold a crossing of `iso` (already rounded to f32,
    /// the precision of the classification).
    #[inline]
    pub fn is_active(&self, ib: usize, jb: usize, kb: usize, iso: f32) -> bool {
        let k = ib + self.nb[0] * (jb + self.nb[1] * kb);
        self.nonfinite[k] || (self.min[k] < iso && self.max[k] >= iso)
    }

    /// Number of blocks that straddle `iso`.
    pub fn active_count(&self, iso: f64) -> usize {
        let iso = iso as f32;
        (0..self.min.len())
            .filter(|&k| self.nonfinite[k] || (self.min[k] < iso && self.max[k] >= iso))
            .count()
    }
}

fn block_layer<T: Voxel>(
    v: &[T],
    dims: [usize; 3],
    nb: [usize; 3],
    kb: usize,
) -> (Vec<f32>, Vec<f32>, Vec<bool>) {
    let b = SpanIndex::BLOCK;
    let n = nb[0] * nb[1];
    let mut mn = vec![f32::INFINITY; n];
    let mut mx = vec![f32::NEG_INFINITY; n];
    let mut bad = vec![false; n];
    let k_lo = kb * b;
    let k_hi = (kb * b + b).min(dims[2] - 1);
    for k in k_lo..=k_hi {
        for j in 0..dims[1] {
            // A voxel row j belongs to block rows j/B and (j−1)/B when on a boundary.
            let jbs = [
                j / b,
                if j % b == 0 && j > 0 {
                    j / b - 1
                } else {
                    usize::MAX
                },
            ];
            let row = &v[(k * dims[1] + j) * dims[0]..][..dims[0]];
            for ib in 0..nb[0] {
                let lo = ib * b;
                let hi = (ib * b + b).min(dims[0] - 1);
                let (mut a, mut c, mut d) = (f32::INFINITY, f32::NEG_INFINITY, false);
                for &x in &row[lo..=hi] {
                    let x = x.to_f32();
                    if x.is_finite() {
                        a = a.min(x);
                        c = c.max(x);
                    } else {
                        d = true;
                    }
                }
                for &jb in &jbs {
                    if jb < nb[1] {
                        let q = ib + nb[0] * jb;
                        mn[q] = mn[q].min(a);
                        mx[q] = mx[q].max(c);
                        bad[q] |= d;
                    }
                }
            }
        }
    }
    (mn, mx, bad)
}
