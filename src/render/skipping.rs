//! Empty-space skipping: a min–max grid of blocks of the field, classified against the
//! transfer function (as in Kruger & Westermann, "Acceleration Techniques for GPU-based
//! Volume Rendering", IEEE Visualization 2003, with the classified min–max octree idea of
//! Knoll et al.). A block covers the cells `[b·B, (b+1)·B]` of voxel index space and its
//! min–max includes every voxel a trilinear sample inside it reads (the one-voxel
//! footprint), so a block is fully transparent iff the transfer function's largest opacity
//! over `[min, max]` (NaN voxels counting as the bottom of the range) is 0 — skipping it
//! changes no sample's contribution. Pure kernels; the renderer caches the min–max grid by
//! field identity and the classified grid by (field, transfer function).

use rayon::prelude::*;

use crate::data::{ScalarField, TransferFunction};

/// Block edge in voxels.
pub const BLOCK: usize = 8;

/// Per-block value range of a field.
#[derive(Clone, Debug, PartialEq)]
pub struct MinMaxGrid {
    /// Blocks per axis.
    pub blocks: [usize; 3],
    /// `(min, max, has_nan)` per block, x fastest. `min > max` when every voxel is NaN.
    pub ranges: Vec<(f64, f64, bool)>,
}

/// Blocks per axis for `dims` voxels.
pub fn block_counts(dims: [usize; 3]) -> [usize; 3] {
    dims.map(|d| (d.saturating_sub(1)).div_ceil(BLOCK).max(1))
}

/// The min–max grid of a field (voxels `b·B ..= min((b+1)·B, d−1)` per axis).
pub fn min_max_grid(field: &ScalarField) -> MinMaxGrid {
    let dims = field.dims();
    let blocks = block_counts(dims);
    let span = |b: usize, a: usize| (b * BLOCK, ((b + 1) * BLOCK).min(dims[a] - 1));
    let plane = blocks[0] * blocks[1];
    let mut ranges = vec![(f64::INFINITY, f64::NEG_INFINITY, false); plane * blocks[2]];
    ranges
        .par_chunks_mut(plane)
        .enumerate()
        .for_each(|(bz, out)| {
            let (z0, z1) = span(bz, 2);
            for by in 0..blocks[1] {
                let (y0, y1) = span(by, 1);
                for bx in 0..blocks[0] {
                    let (x0, x1) = span(bx, 0);
                    let (mut lo, mut hi, mut nan) = (f64::INFINITY, f64::NEG_INFINITY, false);
                    for k in z0..=z1 {
                        for j in y0..=y1 {
                            for i in x0..=x1 {
                                let v = field.value(i, j, k);
                                if v.is_nan() {
                                    nan = true;
                                } else {
                                    lo = lo.min(v);
                                    hi = hi.max(v);
                                }
                            }
                        }
                    }
                    out[by * blocks[0] + bx] = (lo, hi, nan);
                }
            }
        });
    MinMaxGrid { blocks, ranges }
}

/// 1 for each block the transfer function makes fully transparent, 0 otherwise.
pub fn classify(grid: &MinMaxGrid, tf: &TransferFunction) -> Vec<u8> {
    grid.ranges
        .iter()
        .map(|&(lo, hi, nan)| {
            let mut max = 0f32;
            if lo <= hi {
                max = max.max(tf.max_opacity_in(tf.normalize(lo), tf.normalize(hi)));
            }
            if nan {
                max = max.max(tf.eval_normalized(0.0)[3]);
            }
            u8::from(max <= 0.0)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::{ControlPoint, Voxels};

    #[test]
    fn footprint_and_classification() {
        // 17 voxels along x: blocks [0, 8] and [8, 16]; a spike at voxel 8 is in both.
        let mut v = vec![0f32; 17 * 2 * 2];
        for j in 0..2 {
            for k in 0..2 {
                v[8 + 17 * (j + 2 * k)] = 1.0;
            }
        }
        v[16] = f32::NAN;
        let f = ScalarField::new([17, 2, 2], [1.0; 3], [0.0; 3], Voxels::F32(v)).unwrap();
        let g = min_max_grid(&f);
        assert_eq!(g.blocks, [2, 1, 1]);
        assert_eq!(g.ranges[0], (0.0, 1.0, false));
        assert_eq!(g.ranges[1], (0.0, 1.0, true));
        let p = |x, o| ControlPoint {
            x,
            rgb: [1.0; 3],
            opacity: o,
        };
        // Opaque only above 0.9: both blocks reach 1.0, so neither is empty.
        let tf = TransferFunction::new((0.0, 1.0), vec![p(0.9, 0.0), p(1.0, 1.0)], 1.0).unwrap();
        assert_eq!(classify(&g, &tf), vec![0, 0]);
        // Opaque only in 0.3 – 0.4, which no value of a block spans: both empty.
        let tf = TransferFunction::new(
            (0.0, 10.0),
            vec![p(0.3, 0.0), p(0.35, 1.0), p(0.4, 0.0)],
            1.0,
        )
        .unwrap();
        assert_eq!(classify(&g, &tf), vec![1, 1]);
        // Opaque at the bottom: the NaN block is not empty even though its range is.
        let tf =
            TransferFunction::new((-10.0, -5.0), vec![p(0.0, 1.0), p(0.01, 0.0)], 1.0).unwrap();
        assert_eq!(classify(&g, &tf), vec![1, 0]);
    }

    #[test]
    fn single_voxel_axes_have_one_block() {
        assert_eq!(block_counts([1, 9, 10]), [1, 1, 2]);
    }
}
