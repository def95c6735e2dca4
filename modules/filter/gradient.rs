//! `filter.gradient_magnitude`: `|∇f|` by finite differences in world units.
//!
//! # Algorithm
//! Per axis, the central difference `(f[i+1] − f[i−1]) / (2·s)` in the interior (second order)
//! and the one-sided difference `(f[1] − f[0]) / s`, `(f[n−1] − f[n−2]) / s` on the faces (first
//! order), with `s` that axis's spacing, so anisotropic grids give world-space gradients. An
//! axis with a single voxel contributes 0. The magnitude is `sqrt(gx² + gy² + gz²)`: on a grid
//! whose axes are perpendicular (any rotation or flip of the world axes) that is the world
//! gradient's. On a sheared grid (an affine with non-perpendicular columns) the world gradient
//! is `D⁻ᵀ·(gx, gy, gz)` with `D` the direction cosines, and the magnitude is taken of that
//! (per voxel a 3×3 product; perpendicular grids skip it). This is
//! the scheme of ITK's `GradientMagnitudeImageFilter` with `UseImageSpacing` on (ITK uses
//! zero-flux borders, hence 0 derivative on faces; we use one-sided differences so a linear
//! field has its exact gradient everywhere, faces included).
//!
//! Reads the stored type, computes in f32, parallel over rows; the output is f32 unless asked
//! (an integer output type rounds and saturates). NaN/Inf voxels make their neighbours' gradients
//! NaN/Inf.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use voxflow::data::{ScalarField, Voxel};
use voxflow::with_voxels;

use super::{f32_into_voxels, make_field, try_alloc, FilterError, OutputType};

/// Params of `filter.gradient_magnitude`.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GradientParams {
    /// Output voxel type (default f32).
    pub output_type: OutputType,
}

/// Derivative along one axis at position `i` of `n` (voxel `idx`, neighbours `stride` apart).
#[inline(always)]
fn diff<T: Voxel>(
    v: &[T],
    idx: usize,
    i: usize,
    n: usize,
    stride: usize,
    inv: f32,
    half_inv: f32,
) -> f32 {
    if n == 1 {
        0.0
    } else if i == 0 {
        (v[idx + stride].to_f32() - v[idx].to_f32()) * inv
    } else if i == n - 1 {
        (v[idx].to_f32() - v[idx - stride].to_f32()) * inv
    } else {
        (v[idx + stride].to_f32() - v[idx - stride].to_f32()) * half_inv
    }
}

fn kernel<T: Voxel>(
    v: &[T],
    dims: [usize; 3],
    spacing: [f64; 3],
    shear: Option<[[f32; 3]; 3]>,
) -> Result<Vec<f32>, FilterError> {
    let [nx, ny, nz] = dims;
    let inv = spacing.map(|s| (1.0 / s) as f32);
    let half_inv = spacing.map(|s| (0.5 / s) as f32);
    let mut out = try_alloc(v.len(), 0f32)?;
    out.par_chunks_mut(nx)
        .with_min_len((4096 / nx).max(1))
        .enumerate()
        .for_each(|(row, dst)| {
            let (j, k) = (row % ny, row / ny);
            let base = row * nx;
            for (i, o) in dst.iter_mut().enumerate() {
                let idx = base + i;
                let gx = diff(v, idx, i, nx, 1, inv[0], half_inv[0]);
                let gy = diff(v, idx, j, ny, nx, inv[1], half_inv[1]);
                let gz = diff(v, idx, k, nz, nx * ny, inv[2], half_inv[2]);
                let [gx, gy, gz] = match &shear {
                    None => [gx, gy, gz],
                    Some(m) => [0, 1, 2].map(|r| m[r][0] * gx + m[r][1] * gy + m[r][2] * gz),
                };
                // Squared in f64: in f32 a gradient above ~1.8e19 squared to +Inf and one
                // below ~1e-23 to 0 (review31), both with no word.
                let [x, y, z] = [gx, gy, gz].map(f64::from);
                *o = (x * x + y * y + z * z).sqrt() as f32;
            }
        });
    Ok(out)
}

/// `D⁻ᵀ` of a grid whose axes are not perpendicular (`DᵀD ≠ I` beyond rounding); `None` for a
/// rotation or flip, whose gradient magnitude needs no transform.
fn shear(field: &ScalarField) -> Option<[[f32; 3]; 3]> {
    let d = field.direction();
    let perpendicular = (0..3).all(|a| {
        (0..3).all(|b| {
            let dot: f64 = (0..3).map(|w| d[w][a] * d[w][b]).sum();
            (dot - if a == b { 1.0 } else { 0.0 }).abs() < 1e-9
        })
    });
    if perpendicular {
        return None;
    }
    let inv = field.inv_direction();
    Some([0, 1, 2].map(|r| [0, 1, 2].map(|c| inv[c][r] as f32)))
}

/// The gradient magnitude of `field`, in value units per world unit, on the same grid.
pub fn gradient_magnitude(
    field: &ScalarField,
    params: &GradientParams,
) -> Result<ScalarField, FilterError> {
    let (dims, spacing) = (field.dims(), field.spacing());
    let data = with_voxels!(field.voxels(), v => kernel(v, dims, spacing, shear(field)))?;
    let voxels = f32_into_voxels(data, params.output_type.resolve(field.voxel_type()))?;
    make_field(field, dims, spacing, field.origin(), voxels)
}

#[cfg(test)]
mod tests {
    use super::super::testutil::*;
    use super::*;
    use voxflow::data::{VoxelType, Voxels};

    /// f64 reference, straight from the definition (shared with the benchmark).
    fn reference(f: &ScalarField) -> Vec<f64> {
        super::super::reference::per_voxel(f.dims(), 1, |ijk| {
            super::super::reference::gradient_at(f, ijk)
        })
    }

    #[test]
    fn matches_reference_on_random_data() {
        // Tolerance: f32 differences of values in ±100 over spacings ≥ 0.5 → 1e-3 absolute.
        let f = random_f32([9, 8, 7], [0.5, 1.0, 2.0], [1.0, 2.0, 3.0], 31);
        let out = gradient_magnitude(&f, &GradientParams::default()).unwrap();
        let e = values(&out)
            .iter()
            .zip(reference(&f))
            .fold(0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(e < 1e-3, "{e}");
        let g = random_u16([5, 1, 4], 32);
        let out = gradient_magnitude(&g, &GradientParams::default()).unwrap();
        let e = values(&out)
            .iter()
            .zip(reference(&g))
            .fold(0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(e < 1e-3, "{e}");
    }

    /// f = x + 2y + 3z sampled through a sheared affine (columns (1,0,0), (0.3,1,0), (0,0,1))
    /// and a rotated one: |∇f| = √14 in world units everywhere, faces included (the sheared grid
    /// had given 3.854, the magnitude of the index-axis differences).
    #[test]
    fn a_linear_field_on_sheared_and_rotated_grids_has_its_world_gradient() {
        let n = 0.3f64.hypot(1.0);
        let sheared = [[1.0, 0.3 / n, 0.0], [0.0, 1.0 / n, 0.0], [0.0, 0.0, 1.0]];
        let (c, s) = (0.5f64.cos(), 0.5f64.sin());
        let rotated = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
        for dir in [sheared, rotated] {
            let grid =
                random_f32([7, 6, 5], [0.5, 1.0, 2.0], [1.0, -2.0, 3.0], 33).with_direction(dir);
            let d = grid.dims();
            let mut v = Vec::with_capacity(grid.len());
            for k in 0..d[2] {
                for j in 0..d[1] {
                    for i in 0..d[0] {
                        let w = grid.world_of_index([i as f64, j as f64, k as f64]);
                        v.push((w[0] + 2.0 * w[1] + 3.0 * w[2]) as f32);
                    }
                }
            }
            let f = ScalarField::new(d, grid.spacing(), grid.origin(), Voxels::F32(v))
                .unwrap()
                .with_direction(dir);
            let out = gradient_magnitude(&f, &GradientParams::default()).unwrap();
            let want = 14f64.sqrt();
            let e = values(&out)
                .iter()
                .fold(0f64, |m, g| m.max((g - want).abs()));
            assert!(e < 1e-4, "{dir:?}: {e}");
        }
    }

    #[test]
    fn linear_field_has_constant_magnitude_with_anisotropic_spacing() {
        // |∇(2x − 3y + 0.5z)| = √13.25 everywhere, faces included. Ignoring the spacing would
        // give |(1, −3, 1)| instead. Tolerance: f32 relative 1e-5.
        let lin = |p: [f64; 3]| 2.0 * p[0] - 3.0 * p[1] + 0.5 * p[2] + 10.0;
        let f =
            ScalarField::from_fn::<f32>([8, 7, 6], [0.5, 1.0, 2.0], [-1.0, 0.0, 2.0], lin).unwrap();
        let out = gradient_magnitude(&f, &GradientParams::default()).unwrap();
        let want = 13.25f64.sqrt();
        for v in values(&out) {
            assert!((v / want - 1.0).abs() < 1e-5, "{v} vs {want}");
        }
    }

    /// The same linear field scaled to 1e20 and 1e-24: the magnitude scales with it (its
    /// square had overflowed to +Inf and underflowed to 0 in f32; review31).
    #[test]
    fn huge_and_tiny_gradients_keep_their_magnitude() {
        let want = 13.25f64.sqrt();
        for scale in [1e20, 1e-24, 1e-30] {
            let lin = |p: [f64; 3]| scale * (2.0 * p[0] - 3.0 * p[1] + 0.5 * p[2] + 10.0);
            let f = ScalarField::from_fn::<f32>([6, 5, 4], [0.5, 1.0, 2.0], [-1.0, 0.0, 2.0], lin)
                .unwrap();
            let out = gradient_magnitude(&f, &GradientParams::default()).unwrap();
            for v in values(&out) {
                assert!((v / (want * scale) - 1.0).abs() < 1e-4, "{scale}: {v}");
            }
        }
    }

    #[test]
    fn sphere_sdf_has_unit_gradient_away_from_the_centre() {
        // f = |x| − 5 on an anisotropic grid; away from the kink at the centre (≥ 6 voxels) and
        // off the faces (one-sided, first order), central differences give |∇f| = 1 to 1 %.
        let s = [0.25, 0.375, 0.5];
        let f = ScalarField::from_fn::<f32>([48, 32, 24], s, [-6.0, -6.0, -6.0], |p| {
            (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 5.0
        })
        .unwrap();
        let out = gradient_magnitude(&f, &GradientParams::default()).unwrap();
        let d = out.dims();
        let (mut worst, mut checked) = (0f64, 0);
        for k in 1..d[2] - 1 {
            for j in 1..d[1] - 1 {
                for i in 1..d[0] - 1 {
                    let p = out.world_of_index([i as f64, j as f64, k as f64]);
                    if (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() < 6.0 * 0.5 {
                        continue;
                    }
                    worst = worst.max((out.value(i, j, k) - 1.0).abs());
                    checked += 1;
                }
            }
        }
        assert!(checked > 10_000);
        assert!(worst < 0.01, "{worst}");
    }

    #[test]
    fn single_voxel_axes_and_output_types() {
        let f = ScalarField::new(
            [3, 1, 1],
            [0.5, 1.0, 1.0],
            [0.0; 3],
            Voxels::U8(vec![0, 100, 250]),
        )
        .unwrap();
        let out = gradient_magnitude(&f, &GradientParams::default()).unwrap();
        assert_eq!(values(&out), vec![200.0, 250.0, 300.0]);
        let out = gradient_magnitude(
            &f,
            &GradientParams {
                output_type: OutputType::SameAsInput,
            },
        )
        .unwrap();
        assert_eq!(out.voxel_type(), VoxelType::U8);
        assert_eq!(values(&out), vec![200.0, 250.0, 255.0]);
        let one = ScalarField::new([1, 1, 1], [1.0; 3], [0.0; 3], Voxels::I16(vec![-7])).unwrap();
        assert_eq!(
            values(&gradient_magnitude(&one, &GradientParams::default()).unwrap()),
            vec![0.0]
        );
    }

    #[test]
    fn thread_count_does_not_change_output() {
        let f = random_u16([37, 21, 13], 33);
        assert_thread_invariant(|| gradient_magnitude(&f, &GradientParams::default()).unwrap());
    }

    #[test]
    fn params_round_trip_through_ron() {
        let q = GradientParams {
            output_type: OutputType::U16,
        };
        assert_eq!(
            ron::from_str::<GradientParams>(&ron::to_string(&q).unwrap()).unwrap(),
            q
        );
        assert!(ron::from_str::<GradientParams>("(type: U8)").is_err());
    }
}
