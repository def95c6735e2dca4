//! `filter.smooth`: separable Gaussian smoothing with σ in world units per axis.
//!
//! # Algorithm
//! Direct (FIR) convolution with the sampled Gaussian `g(t) = exp(−t²/2σ²)`, `σ` in voxels
//! (`σ_world / spacing` per axis, so anisotropic grids are smoothed isotropically in world
//! space; with `units: World` the σ are along the world axes x, y, z, and a grid whose axes run
//! along them in another order or sign (a NIfTI with x toward −x, a permuted NRRD) takes each
//! grid axis's σ from its world axis: `σ_a² = Σ_w D[w][a]² σ_w²`, exact there and for an
//! isotropic σ on any grid; on a tilted or sheared grid an anisotropic world σ is only
//! approximated, the kernel being separable along the grid axes), truncated at `r = ⌈radius·σ⌉` voxels (default `radius = 3`) and normalised to sum 1.
//! The 3-D kernel is the product of the three 1-D kernels, applied as three 1-D passes by the
//! separable engine of `filter.resample` (f32 accumulation, parallel, thread-count independent).
//! Cost is `O(Σ_axes (2r+1))` per voxel; for very large σ a recursive filter (Young & van Vliet
//! 1995, "Recursive implementation of the Gaussian filter", Signal Processing 44; the IIR that
//! ITK's `SmoothingRecursiveGaussianImageFilter` uses) would be O(1), at the price of an
//! approximate kernel. We keep the exact sampled kernel: this filter is also a reference.
//!
//! `σ = 0` on an axis, or a σ so small against the spacing that every off-centre weight
//! underflows to 0, is the identity (the pass is skipped; output is bit-exact input converted).
//!
//! # Borders ([`Border`], default `Clamp`)
//! - `Clamp`: samples outside are the nearest border voxel (replicate / zero-flux Neumann, as
//!   ITK's `DiscreteGaussianImageFilter`). Constants stay constant (to f32 rounding of the
//!   weights' sum in an f32 output: a constant 65535 comes out within 0.01; integer outputs
//!   round back to it exactly).
//! - `Mirror`: half-sample symmetric reflection `… b a | a b …` (scipy's `reflect`). Constants
//!   stay constant and the operator is symmetric, so the sum (integral) of the field is
//!   preserved exactly, whatever the data.
//! - `Renormalize`: taps outside the field are dropped and the remaining weights renormalised to
//!   1 (normalised convolution: nothing is assumed outside the field). Constants stay constant.
//!
//! All three are identical in the interior (≥ r voxels from every face), where a linear ramp is
//! reproduced exactly (the kernel is symmetric). Clamp and Mirror preserve the sum of a field
//! that is zero within r of the faces; Renormalize only of one zero within 2r (its border
//! outputs are divided by the weight kept, so mass spread there from inside is scaled up:
//! +0.3 % for an impulse r + 2 voxels from a face, review20 #4). NaN/Inf voxels spread over
//! their kernel support, as in any linear filter.

use serde::{Deserialize, Serialize};
use voxflow::data::ScalarField;
use voxflow::with_voxels;

use super::resample::{apply_separable, AxisOp};
use super::{f32_into_voxels, invalid, make_field, FilterError, OutputType, Units};

/// The largest kernel half-width, in voxels, a smoothing will use (beyond it σ is rejected).
pub const MAX_KERNEL_RADIUS: usize = 4096;

/// How the kernel treats samples beyond the faces of the field.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum Border {
    /// Replicate the border voxel.
    #[default]
    Clamp,
    /// Half-sample symmetric reflection (sum-preserving).
    Mirror,
    /// Drop the taps outside and renormalise the rest.
    Renormalize,
}

/// Params of `filter.smooth`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SmoothParams {
    /// Standard deviation per axis (x, y, z), in `units`; 0 leaves an axis unsmoothed.
    pub sigma: [f64; 3],
    /// Units of `sigma` (default world).
    pub units: Units,
    /// Kernel half-width in multiples of σ (default 3).
    pub radius: f64,
    pub border: Border,
    /// Output voxel type (default f32).
    pub output_type: OutputType,
}

impl Default for SmoothParams {
    fn default() -> Self {
        SmoothParams {
            sigma: [1.0; 3],
            units: Units::World,
            radius: 3.0,
            border: Border::Clamp,
            output_type: OutputType::F32,
        }
    }
}

/// The normalised sampled Gaussian of standard deviation `sigma` voxels, half-width
/// `⌈radius·sigma⌉`: `2r + 1` weights, centre at index `r`. `sigma = 0` gives `[1]`; weights
/// below 1e-10 of the centre are set to 0.
pub fn gaussian_kernel(sigma: f64, radius: f64) -> Vec<f64> {
    let r = (radius * sigma).ceil().max(0.0) as usize;
    if sigma <= 0.0 || r == 0 {
        return vec![1.0];
    }
    let mut k: Vec<f64> = (0..=2 * r)
        .map(|q| {
            let t = q as f64 - r as f64;
            let w = (-t * t / (2.0 * sigma * sigma)).exp();
            // Weights below 1e-10 of the centre cannot move an f32 result; dropping them makes a
            // tiny σ exactly the identity.
            if w < 1e-10 {
                0.0
            } else {
                w
            }
        })
        .collect();
    let sum: f64 = k.iter().sum();
    k.iter_mut().for_each(|w| *w /= sum);
    k
}

/// Index of `s` under half-sample symmetric reflection into `[0, n)`.
fn mirror(s: isize, n: usize) -> usize {
    let p = 2 * n as isize;
    let m = s.rem_euclid(p);
    if m >= n as isize {
        (p - 1 - m) as usize
    } else {
        m as usize
    }
}

/// The 1-D smoothing operator on `n` samples for a kernel of odd length.
fn gaussian_op(n: usize, kernel: &[f64], border: Border) -> AxisOp {
    let r = kernel.len() / 2;
    let mut op = AxisOp::new(n);
    let mut dense = vec![0f64; n];
    for i in 0..n {
        if i >= r && i + r < n {
            op.push_dense(i - r, kernel);
            continue;
        }
        dense.iter_mut().for_each(|w| *w = 0.0);
        let mut kept = 0.0;
        for (q, &w) in kernel.iter().enumerate() {
            let s = i as isize + q as isize - r as isize;
            let inside = s >= 0 && (s as usize) < n;
            match border {
                Border::Clamp => dense[s.clamp(0, n as isize - 1) as usize] += w,
                Border::Mirror => dense[mirror(s, n)] += w,
                Border::Renormalize => {
                    if inside {
                        dense[s as usize] += w;
                        kept += w;
                    }
                }
            }
        }
        if border == Border::Renormalize {
            dense.iter_mut().for_each(|w| *w /= kept);
        }
        op.push_dense(0, &dense);
    }
    op
}

/// Smooths `field` with a Gaussian of standard deviation `params.sigma`.
/// σ per grid axis: in index units as given; in world units taken from the world axes through
/// the direction (see the module header).
fn grid_sigma(field: &ScalarField, params: &SmoothParams) -> [f64; 3] {
    match params.units {
        Units::Index => params.sigma,
        Units::World => {
            let d = field.direction();
            [0, 1, 2].map(|a| {
                let n2: f64 = (0..3).map(|w| d[w][a] * d[w][a]).sum();
                let v: f64 = (0..3)
                    .map(|w| d[w][a] * d[w][a] * params.sigma[w] * params.sigma[w])
                    .sum();
                (v / n2).sqrt()
            })
        }
    }
}

pub fn smooth(field: &ScalarField, params: &SmoothParams) -> Result<ScalarField, FilterError> {
    if params.sigma.iter().any(|s| !s.is_finite() || *s < 0.0) {
        return Err(invalid(
            "sigma",
            format!(
                "must be finite and ≥ 0 on every axis, got {:?}",
                params.sigma
            ),
        ));
    }
    if !(params.radius.is_finite() && params.radius >= 0.5 && params.radius <= 20.0) {
        return Err(invalid(
            "radius",
            format!(
                "must be in [0.5, 20] (multiples of σ), got {}",
                params.radius
            ),
        ));
    }
    let (dims, spacing) = (field.dims(), field.spacing());
    let sigma = grid_sigma(field, params);
    let mut ops: [Option<AxisOp>; 3] = [None, None, None];
    for a in 0..3 {
        let sigma_vox = match params.units {
            Units::World => sigma[a] / spacing[a],
            Units::Index => sigma[a],
        };
        let r = (params.radius * sigma_vox).ceil();
        if r.is_nan() || r > MAX_KERNEL_RADIUS as f64 {
            return Err(invalid(
                "sigma",
                format!(
                    "σ = {} along {} is {sigma_vox:.1} voxels: a kernel of {r} voxels half-width \
                     exceeds the limit of {MAX_KERNEL_RADIUS}",
                    sigma[a],
                    match params.units {
                        Units::World => ["grid axis i", "grid axis j", "grid axis k"][a],
                        Units::Index => ["x", "y", "z"][a],
                    }
                ),
            ));
        }
        let op = gaussian_op(
            dims[a],
            &gaussian_kernel(sigma_vox, params.radius),
            params.border,
        );
        if !op.is_identity() {
            ops[a] = Some(op);
        }
    }
    let data = with_voxels!(field.voxels(), v => apply_separable(v, dims, &ops))?;
    let voxels = f32_into_voxels(data, params.output_type.resolve(field.voxel_type()))?;
    make_field(field, dims, spacing, field.origin(), voxels)
}

#[cfg(test)]
mod tests {
    use super::super::testutil::*;
    use super::*;
    use voxflow::data::{VoxelType, Voxels};

    fn p(sigma: [f64; 3], border: Border) -> SmoothParams {
        SmoothParams {
            sigma,
            border,
            ..Default::default()
        }
    }

    const BORDERS: [Border; 3] = [Border::Clamp, Border::Mirror, Border::Renormalize];

    /// f64 reference: direct 3-D convolution with the product kernel, border rule applied per
    /// tap, no separability, no tables (shared with the benchmark).
    fn reference(f: &ScalarField, params: &SmoothParams) -> Vec<f64> {
        super::super::reference::smooth_direct(f, params)
    }

    fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
    }

    #[test]
    fn kernel_is_normalised_symmetric_with_the_right_variance() {
        let k = gaussian_kernel(2.5, 5.0);
        assert_eq!(k.len(), 2 * 13 + 1);
        assert!((k.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        for q in 0..k.len() {
            assert_eq!(k[q], k[k.len() - 1 - q]);
        }
        let var: f64 = k
            .iter()
            .enumerate()
            .map(|(q, w)| w * (q as f64 - 13.0).powi(2))
            .sum();
        assert!((var / 6.25 - 1.0).abs() < 1e-4, "{var}");
        assert_eq!(gaussian_kernel(0.0, 3.0), vec![1.0]);
    }

    #[test]
    fn matches_direct_3d_reference_for_every_border() {
        // Tolerance: f32 accumulation of values in ±100 → 1e-3 absolute.
        let f = random_f32([9, 7, 6], [1.0, 0.5, 2.0], [0.0, 1.0, -3.0], 21);
        for border in BORDERS {
            let params = p([1.3, 0.9, 2.5], border);
            let out = smooth(&f, &params).unwrap();
            let e = max_abs_diff(&values(&out), &reference(&f, &params));
            assert!(e < 1e-3, "{border:?}: {e}");
        }
        // Rows long enough for the vectorised interior run of the x pass.
        let h = random_f32([40, 12, 3], [0.7, 1.0, 1.0], [0.0; 3], 29);
        for border in BORDERS {
            let params = p([1.5, 1.2, 0.0], border);
            let e = max_abs_diff(
                &values(&smooth(&h, &params).unwrap()),
                &reference(&h, &params),
            );
            assert!(e < 1e-3, "{border:?}: {e}");
        }
        // A kernel wider than the field (r = 9 voxels on 4 voxels): folding several times.
        let g = random_f32([4, 3, 5], [1.0; 3], [0.0; 3], 22);
        for border in BORDERS {
            let params = p([3.0, 0.0, 1.0], border);
            let e = max_abs_diff(
                &values(&smooth(&g, &params).unwrap()),
                &reference(&g, &params),
            );
            assert!(e < 1e-3, "{border:?}: {e}");
        }
    }

    #[test]
    fn constant_stays_constant_up_to_the_faces() {
        let f = ScalarField::new(
            [10, 6, 5],
            [0.5, 1.0, 2.0],
            [0.0; 3],
            Voxels::U16(vec![1000; 300]),
        )
        .unwrap();
        for border in BORDERS {
            let out = smooth(&f, &p([1.5, 2.0, 3.0], border)).unwrap();
            let e = values(&out)
                .iter()
                .fold(0f64, |m, v| m.max((v - 1000.0).abs()));
            assert!(e < 1e-3, "{border:?}: {e}");
            let mut q = p([1.5, 2.0, 3.0], border);
            q.output_type = OutputType::SameAsInput;
            assert_eq!(values(&smooth(&f, &q).unwrap()), vec![1000.0; 300]);
        }
    }

    #[test]
    fn linear_ramp_is_reproduced_in_the_interior() {
        let ramp = |x: [f64; 3]| 3.0 * x[0] - 2.0 * x[1] + 0.5 * x[2] + 7.0;
        let f = ScalarField::from_fn::<f32>([20, 16, 14], [0.5, 1.0, 0.8], [1.0, 2.0, 3.0], ramp)
            .unwrap();
        let sigma = [0.8, 1.2, 0.7]; // r = 5, 4, 3 voxels
        let r = [5, 4, 3];
        for border in BORDERS {
            let out = smooth(&f, &p(sigma, border)).unwrap();
            let d = out.dims();
            let mut worst = 0f64;
            for k in r[2]..d[2] - r[2] {
                for j in r[1]..d[1] - r[1] {
                    for i in r[0]..d[0] - r[0] {
                        let x = out.world_of_index([i as f64, j as f64, k as f64]);
                        worst = worst.max((out.value(i, j, k) - ramp(x)).abs());
                    }
                }
            }
            assert!(worst < 1e-4, "{border:?}: {worst}");
        }
    }

    #[test]
    fn sum_is_preserved() {
        // Mirror: for any data. Tolerance: f32, relative 1e-5.
        let f = random_u16([11, 9, 8], 23);
        let sum_in: f64 = values(&f).iter().sum();
        let out = smooth(&f, &p([2.0, 1.5, 3.0], Border::Mirror)).unwrap();
        let sum_out: f64 = values(&out).iter().sum();
        assert!((sum_out / sum_in - 1.0).abs() < 1e-5, "{sum_in} {sum_out}");
        // Every border: for a blob that vanishes within r of the faces.
        let blob = ScalarField::from_fn::<f32>([24, 24, 24], [1.0; 3], [-11.5; 3], |x| {
            let r2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
            if r2 < 16.0 {
                16.0 - r2
            } else {
                0.0
            }
        })
        .unwrap();
        let sum_in: f64 = values(&blob).iter().sum();
        for border in BORDERS {
            let out = smooth(&blob, &p([1.0; 3], border)).unwrap();
            let sum_out: f64 = values(&out).iter().sum();
            assert!((sum_out / sum_in - 1.0).abs() < 1e-5, "{border:?}");
        }
    }

    #[test]
    fn tiny_sigma_is_the_identity() {
        let f = random_u16([7, 5, 4], 24);
        for sigma in [[0.0; 3], [1e-3, 0.0, 0.05], [0.1, 0.08, 0.15]] {
            let mut q = p(sigma, Border::Clamp);
            q.output_type = OutputType::SameAsInput;
            let out = smooth(&f, &q).unwrap();
            assert_eq!(out.voxel_type(), VoxelType::U16);
            assert_eq!(values(&out), values(&f), "{sigma:?}");
        }
        let g = random_f32([7, 5, 4], [1.0; 3], [0.0; 3], 28);
        let out = smooth(&g, &p([0.12, 0.0, 0.1], Border::Mirror)).unwrap();
        assert_eq!(out.voxels(), g.voxels());
    }

    /// `f` smoothed with σ in index units, mirror borders.
    fn index_mirror(f: &ScalarField, sigma: [f64; 3]) -> ScalarField {
        let q = SmoothParams {
            sigma,
            units: Units::Index,
            border: Border::Mirror,
            ..Default::default()
        };
        smooth(f, &q).unwrap()
    }

    #[test]
    fn index_units_equal_world_units_times_spacing() {
        let f = random_f32([8, 7, 6], [0.5, 2.0, 1.25], [0.0; 3], 25);
        let world = smooth(&f, &p([0.75, 3.0, 2.5], Border::Mirror)).unwrap();
        let index = index_mirror(&f, [1.5, 1.5, 2.0]);
        assert_eq!(values(&world), values(&index));
    }

    /// World σ are along world x, y, z: on a grid whose axes are permuted and flipped
    /// (i → −z, j → x, k → −y) each grid axis takes the σ of its world axis, so the result
    /// equals the index-unit smoothing with the σ rearranged.
    #[test]
    fn world_sigma_follows_the_world_axes_on_a_permuted_grid() {
        let perm = [[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]];
        let f = random_f32([9, 8, 7], [0.5, 2.0, 1.25], [0.0; 3], 27).with_direction(perm);
        // σ world (x, y, z) = (4, 2.5, 1): grid i (world z) 1/0.5, j (x) 4/2, k (y) 2.5/1.25.
        let world = smooth(&f, &p([4.0, 2.5, 1.0], Border::Mirror)).unwrap();
        let index = index_mirror(&f, [2.0, 2.0, 2.0]);
        assert_eq!(values(&world), values(&index));
        let skew = index_mirror(&f, [1.0, 2.0, 2.0]);
        assert_ne!(values(&world), values(&skew));
    }

    #[test]
    fn bad_params_are_errors() {
        let f = random_u16([4, 4, 4], 26);
        for sigma in [
            [-1.0, 1.0, 1.0],
            [f64::NAN, 1.0, 1.0],
            [f64::INFINITY, 0.0, 0.0],
            [1e9, 1.0, 1.0],
        ] {
            let e = smooth(&f, &p(sigma, Border::Clamp)).unwrap_err();
            assert!(e.to_string().contains("sigma"), "{e}");
        }
        for radius in [0.0, -1.0, f64::NAN, 100.0] {
            let q = SmoothParams {
                radius,
                ..Default::default()
            };
            assert!(smooth(&f, &q).is_err());
        }
    }

    #[test]
    fn thread_count_does_not_change_output() {
        let f = random_u16([40, 23, 17], 27);
        for border in BORDERS {
            assert_thread_invariant(|| smooth(&f, &p([2.0, 1.0, 3.0], border)).unwrap());
        }
    }

    #[test]
    fn params_round_trip_through_ron() {
        let q = SmoothParams {
            sigma: [0.5, 0.5, 2.0],
            units: Units::Index,
            radius: 4.0,
            border: Border::Renormalize,
            output_type: OutputType::SameAsInput,
        };
        let s = ron::to_string(&q).unwrap();
        assert_eq!(ron::from_str::<SmoothParams>(&s).unwrap(), q);
        assert_eq!(
            ron::from_str::<SmoothParams>("()").unwrap(),
            SmoothParams::default()
        );
        assert!(ron::from_str::<SmoothParams>("(sigmas: (1, 1, 1))").is_err());
    }
}
