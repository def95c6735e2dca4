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

use voxflow::data::{ScalarField, Voxel, VoxelType};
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

/// One layer of blocks. Min and max are first taken voxel by voxel over the `(B+1)²` rows of
/// a block row (contiguous, vectorised loops over whole rows), then over the `B+1` columns of
/// each block: the same values as a per-block scan, in one streaming pass.
fn block_layer<T: Voxel>(
    v: &[T],
    dims: [usize; 3],
    nb: [usize; 3],
    kb: usize,
) -> (Vec<f32>, Vec<f32>, Vec<bool>) {
    let b = SpanIndex::BLOCK;
    let nx = dims[0];
    let n = nb[0] * nb[1];
    let mut mn = vec![f32::INFINITY; n];
    let mut mx = vec![f32::NEG_INFINITY; n];
    let mut bad = vec![false; n];
    let k_lo = kb * b;
    let k_hi = (kb * b + b).min(dims[2] - 1);
    let mut rmin = vec![f32::INFINITY; nx];
    let mut rmax = vec![f32::NEG_INFINITY; nx];
    let mut rbad = vec![false; nx];
    let is_f32 = T::TYPE == VoxelType::F32;
    for jb in 0..nb[1] {
        rmin.fill(f32::INFINITY);
        rmax.fill(f32::NEG_INFINITY);
        if is_f32 {
            rbad.fill(false);
        }
        let (j_lo, j_hi) = (jb * b, (jb * b + b).min(dims[1] - 1));
        for k in k_lo..=k_hi {
            for j in j_lo..=j_hi {
                let row = &v[(k * dims[1] + j) * nx..][..nx];
                if is_f32 {
                    for (((x, a), c), d) in row.iter().zip(&mut rmin).zip(&mut rmax).zip(&mut rbad)
                    {
                        let x = x.to_f32();
                        let ok = x.is_finite();
                        *d |= !ok;
                        // Non-finite voxels are left out of min and max (flagged instead).
                        let (lo, hi) = if ok {
                            (x, x)
                        } else {
                            (f32::INFINITY, f32::NEG_INFINITY)
                        };
                        *a = if lo < *a { lo } else { *a };
                        *c = if hi > *c { hi } else { *c };
                    }
                } else {
                    for ((x, a), c) in row.iter().zip(&mut rmin).zip(&mut rmax) {
                        let x = x.to_f32();
                        *a = if x < *a { x } else { *a };
                        *c = if x > *c { x } else { *c };
                    }
                }
            }
        }
        for ib in 0..nb[0] {
            let (lo, hi) = (ib * b, (ib * b + b).min(nx - 1));
            let q = ib + nb[0] * jb;
            mn[q] = rmin[lo..=hi].iter().fold(f32::INFINITY, |a, &x| a.min(x));
            mx[q] = rmax[lo..=hi]
                .iter()
                .fold(f32::NEG_INFINITY, |a, &x| a.max(x));
            bad[q] = is_f32 && rbad[lo..=hi].iter().any(|&d| d);
        }
    }
    (mn, mx, bad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use voxflow::data::Voxels;

    /// The block scan of the definition: min/max of the finite voxels of each block's
    /// `(B+1)³` corner voxels, and whether any is non-finite.
    fn reference(f: &ScalarField) -> (Vec<f32>, Vec<f32>, Vec<bool>) {
        let d = f.dims();
        let b = SpanIndex::BLOCK;
        let nb = [0, 1, 2].map(|a| (d[a] - 1).div_ceil(b));
        let vals: Vec<f32> = with_voxels!(f.voxels(), v => v.iter().map(|x| x.to_f32()).collect());
        let (mut mn, mut mx, mut bad) = (Vec::new(), Vec::new(), Vec::new());
        for kb in 0..nb[2] {
            for jb in 0..nb[1] {
                for ib in 0..nb[0] {
                    let (mut a, mut c, mut e) = (f32::INFINITY, f32::NEG_INFINITY, false);
                    for k in kb * b..=(kb * b + b).min(d[2] - 1) {
                        for j in jb * b..=(jb * b + b).min(d[1] - 1) {
                            for i in ib * b..=(ib * b + b).min(d[0] - 1) {
                                let x = vals[i + d[0] * (j + d[1] * k)];
                                if x.is_finite() {
                                    a = a.min(x);
                                    c = c.max(x);
                                } else {
                                    e = true;
                                }
                            }
                        }
                    }
                    mn.push(a);
                    mx.push(c);
                    bad.push(e);
                }
            }
        }
        (mn, mx, bad)
    }

    #[test]
    fn block_min_max_equal_the_per_block_scan() {
        let dims = [37, 18, 26];
        let n = dims[0] * dims[1] * dims[2];
        let mut seed = 7u64;
        let mut next = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as u32
        };
        let raw: Vec<u32> = (0..n).map(|_| next()).collect();
        let mut f32s: Vec<f32> = raw
            .iter()
            .map(|&r| (r % 1000) as f32 * 0.01 - 3.0)
            .collect();
        f32s[5 + dims[0] * (9 + dims[1] * 17)] = f32::NAN;
        f32s[36 + dims[0] * (17 + dims[1] * 25)] = f32::NEG_INFINITY;
        f32s[8 + dims[0] * (8 + dims[1] * 8)] = f32::INFINITY;
        let fields = [
            Voxels::U8(raw.iter().map(|&r| r as u8).collect()),
            Voxels::U16(raw.iter().map(|&r| r as u16).collect()),
            Voxels::I16(raw.iter().map(|&r| r as i16).collect()),
            Voxels::F32(f32s),
        ];
        for vox in fields {
            let f =
                ScalarField::new(dims, [1.0; 3], [0.0; 3], vox).unwrap_or_else(|e| panic!("{e}"));
            let ix = SpanIndex::build(&f);
            let (mn, mx, bad) = reference(&f);
            assert_eq!(ix.min, mn, "{:?}", f.voxel_type());
            assert_eq!(ix.max, mx, "{:?}", f.voxel_type());
            assert_eq!(ix.nonfinite, bad, "{:?}", f.voxel_type());
        }
    }
}
