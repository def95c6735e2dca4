//! Straightforward f64 reference implementations of the filters, shared by the unit tests and
//! the benchmark ([`super::bench`]), which reports every kernel's error against them.
//!
//! Each reference is written from the definition in its filter's module docs, in f64, with no
//! tables, no [`AxisOp`](super::resample) and no f32 accumulation: clarity over speed. They
//! read the stored voxel values through [`ScalarField::value`] and assume valid params (the
//! kernels validate; a reference on invalid params may panic or return garbage).
//!
//! Per-voxel references take an output voxel `ijk` and return its exact value; [`per_voxel`]
//! evaluates one on every `step`-th output voxel (linear index `0, step, 2·step, …`, x fastest),
//! in parallel, so the benchmark can afford the slow ones (cubic resampling) on large grids.
//! Whole-field references ([`smooth_separable`], [`smooth_direct`], [`crop_values`]) return
//! every output voxel in order.
//!
//! Values are the *ideal* results, before conversion to the output type: an integer output
//! is expected to differ from them by the rounding (≤ 0.5) and by saturation to its range.

use rayon::prelude::*;
use voxflow::data::ScalarField;

use super::{
    Border, CropParams, InputRange, Interpolation, MedianParams, OutputRange, SmoothParams,
    ThresholdParams, Units, WindowMode,
};
use voxflow::data::VoxelType;

/// `f(ijk)` at the output voxels of linear index `0, step, 2·step, …` of a `dims` grid
/// (x fastest), evaluated in parallel; `step = 1` is every voxel.
pub fn per_voxel(dims: [usize; 3], step: usize, f: impl Fn([usize; 3]) -> f64 + Sync) -> Vec<f64> {
    let step = step.max(1);
    let n = dims[0] * dims[1] * dims[2];
    let m = n.div_ceil(step);
    (0..m)
        .into_par_iter()
        .with_min_len(1024)
        .map(|q| {
            let idx = q * step;
            let (i, j, k) = (
                idx % dims[0],
                (idx / dims[0]) % dims[1],
                idx / (dims[0] * dims[1]),
            );
            f([i, j, k])
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// filter.resample

/// Catmull-Rom (Keys, a = −1/2) along one axis of `n` samples `get(0..n)` at continuous index
/// `u` (clamped to `[0, n − 1]`), with Keys's border extrapolation `f(−1) = 3f(0) − 3f(1) +
/// f(2)` (mirrored at the far end; linear `2f(0) − f(1)` for n = 2), in the textbook Hermite
/// form.
pub fn cubic_1d(n: usize, get: &dyn Fn(usize) -> f64, u: f64) -> f64 {
    if n == 1 {
        return get(0);
    }
    let ext = |i: isize| -> f64 {
        if i < 0 {
            if n >= 3 {
                3.0 * get(0) - 3.0 * get(1) + get(2)
            } else {
                2.0 * get(0) - get(1)
            }
        } else if i as usize >= n {
            if n >= 3 {
                3.0 * get(n - 1) - 3.0 * get(n - 2) + get(n - 3)
            } else {
                2.0 * get(n - 1) - get(n - 2)
            }
        } else {
            get(i as usize)
        }
    };
    let u = u.clamp(0.0, (n - 1) as f64);
    let b = (u.floor() as isize).min(n as isize - 2);
    let t = u - b as f64;
    let (p0, p1, p2, p3) = (ext(b - 1), ext(b), ext(b + 1), ext(b + 2));
    0.5 * (2.0 * p1
        + (-p0 + p2) * t
        + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * t * t
        + (-p0 + 3.0 * p1 - 3.0 * p2 + p3) * t * t * t)
}

/// Tricubic Catmull-Rom of `f` at continuous index `u` (1-D [`cubic_1d`] along x, then y, z).
pub fn cubic_at(f: &ScalarField, u: [f64; 3]) -> f64 {
    let [nx, ny, nz] = f.dims();
    let along_y = |k: usize| move |j: usize| cubic_1d(nx, &|i| f.value(i, j, k), u[0]);
    let along_z = |k: usize| cubic_1d(ny, &along_y(k), u[1]);
    cubic_1d(nz, &along_z, u[2])
}

/// The value of `f` reconstructed at continuous index `u` with `interp`: nearest (ties up),
/// trilinear ([`ScalarField::sample_index`], `u` clamped into the grid first) or tricubic.
pub fn interpolate_at(f: &ScalarField, u: [f64; 3], interp: Interpolation) -> f64 {
    let hi = f.dims().map(|d| (d - 1) as f64);
    let u = [0, 1, 2].map(|a| u[a].clamp(0.0, hi[a]));
    match interp {
        Interpolation::Nearest => {
            let r = [0, 1, 2].map(|a| ((u[a] + 0.5).floor()).min(hi[a]) as usize);
            f.value(r[0], r[1], r[2])
        }
        Interpolation::Linear => f.sample_index(u).unwrap_or(f64::NAN),
        Interpolation::Cubic => cubic_at(f, u),
    }
}

/// Resampling reference: output voxel `ijk` of the grid `out` (the resampled field, of which
/// only the geometry is used) is `f` reconstructed at the world position of its centre. A
/// centre more than 1e-6 voxel outside `f`'s voxel-centre box gives NaN (resampling never
/// extrapolates), so a misplaced output grid shows as an error, not as clamped values.
pub fn resample_at(
    f: &ScalarField,
    out: &ScalarField,
    interp: Interpolation,
    ijk: [usize; 3],
) -> f64 {
    let p = out.world_of_index(ijk.map(|x| x as f64));
    let u = f.index_of_world(p);
    let d = f.dims();
    if (0..3).any(|a| !(u[a] >= -1e-6 && u[a] <= (d[a] - 1) as f64 + 1e-6)) {
        return f64::NAN;
    }
    interpolate_at(f, u, interp)
}

// ---------------------------------------------------------------------------------------------
// filter.smooth

/// σ per axis in voxels, as `filter.smooth` reads it.
pub fn sigma_voxels(f: &ScalarField, params: &SmoothParams) -> [f64; 3] {
    let s = f.spacing();
    [0, 1, 2].map(|a| match params.units {
        Units::World => params.sigma[a] / s[a],
        Units::Index => params.sigma[a],
    })
}

/// The sampled, truncated, normalised Gaussian of the smooth module docs, from its formula:
/// half-width `r = ⌈radius·σ⌉`, `w(t) = exp(−t²/2σ²)`, weights below 1e-10 (of the centre
/// weight 1) dropped, normalised to sum 1; `[1]` for σ = 0 or r = 0.
pub fn gaussian_weights(sigma: f64, radius: f64) -> Vec<f64> {
    let r = (radius * sigma).ceil();
    if !(sigma > 0.0 && r >= 1.0) {
        return vec![1.0];
    }
    let r = r as isize;
    let w: Vec<f64> = (-r..=r)
        .map(|t| {
            let t = t as f64;
            let w = (-t * t / (2.0 * sigma * sigma)).exp();
            if w < 1e-10 {
                0.0
            } else {
                w
            }
        })
        .collect();
    let sum: f64 = w.iter().sum();
    w.into_iter().map(|x| x / sum).collect()
}

/// Where sample `x` (possibly outside `[0, n)`) is read from under `border`; `None` = dropped
/// (Renormalize).
pub fn border_index(x: isize, n: usize, border: Border) -> Option<usize> {
    let n_i = n as isize;
    match border {
        Border::Clamp => Some(x.clamp(0, n_i - 1) as usize),
        Border::Mirror => {
            // Half-sample symmetric: … b a | a b … (reflect until inside).
            let mut m = x;
            while m < 0 || m >= n_i {
                m = if m < 0 { -1 - m } else { 2 * n_i - 1 - m };
            }
            Some(m as usize)
        }
        Border::Renormalize => (x >= 0 && x < n_i).then_some(x as usize),
    }
}

/// Smoothing reference by direct 3-D convolution with the product kernel, the border rule
/// applied per tap (no separability): `Π (2r_a + 1)` taps per voxel, for small test fields.
pub fn smooth_direct(f: &ScalarField, params: &SmoothParams) -> Vec<f64> {
    let d = f.dims();
    let sv = sigma_voxels(f, params);
    let k: Vec<Vec<f64>> = (0..3)
        .map(|a| gaussian_weights(sv[a], params.radius))
        .collect();
    let r: Vec<isize> = k.iter().map(|k| (k.len() / 2) as isize).collect();
    per_voxel(d, 1, |[i, j, kk]| {
        let (i, j, kk) = (i as isize, j as isize, kk as isize);
        let (mut acc, mut wsum) = (0.0, 0.0);
        for c in -r[2]..=r[2] {
            for b in -r[1]..=r[1] {
                for a in -r[0]..=r[0] {
                    let (Some(x), Some(y), Some(z)) = (
                        border_index(i + a, d[0], params.border),
                        border_index(j + b, d[1], params.border),
                        border_index(kk + c, d[2], params.border),
                    ) else {
                        continue;
                    };
                    let w = k[0][(a + r[0]) as usize]
                        * k[1][(b + r[1]) as usize]
                        * k[2][(c + r[2]) as usize];
                    acc += w * f.value(x, y, z);
                    wsum += w;
                }
            }
        }
        if params.border == Border::Renormalize {
            acc / wsum
        } else {
            acc
        }
    })
}

/// Smoothing reference by three direct 1-D convolutions in f64 (x, then y, then z), the
/// border rule applied per tap: `Σ (2r_a + 1)` taps per voxel, fast enough for 256³. Equal to
/// [`smooth_direct`] up to f64 round-off (the product kernel is separable, and so are the
/// three border rules, Renormalize included: its normaliser is a product of per-axis sums).
pub fn smooth_separable(f: &ScalarField, params: &SmoothParams) -> Vec<f64> {
    let d = f.dims();
    let sv = sigma_voxels(f, params);
    let mut cur: Vec<f64> = (0..f.len())
        .into_par_iter()
        .map(|i| f.voxels().get_f64(i))
        .collect();
    for axis in 0..3 {
        let k = gaussian_weights(sv[axis], params.radius);
        if k.len() == 1 {
            continue;
        }
        let r = (k.len() / 2) as isize;
        let n = d[axis];
        let stride = [1, d[0], d[0] * d[1]][axis];
        let src = &cur;
        let next = per_voxel(d, 1, |ijk| {
            let base = ijk[0] + d[0] * (ijk[1] + d[1] * ijk[2]) - ijk[axis] * stride;
            let i = ijk[axis] as isize;
            let (mut acc, mut wsum) = (0.0, 0.0);
            for (q, w) in k.iter().enumerate() {
                if let Some(s) = border_index(i + q as isize - r, n, params.border) {
                    acc += w * src[base + s * stride];
                    wsum += w;
                }
            }
            if params.border == Border::Renormalize {
                acc / wsum
            } else {
                acc
            }
        });
        cur = next;
    }
    cur
}

// ---------------------------------------------------------------------------------------------
// filter.gradient_magnitude

/// `|∇f|` at voxel `ijk` in value units per world unit: central differences inside, one-sided
/// on the faces, 0 along single-voxel axes.
pub fn gradient_at(f: &ScalarField, ijk: [usize; 3]) -> f64 {
    let d = f.dims();
    let s = f.spacing();
    let mut g2 = 0.0;
    for a in 0..3 {
        if d[a] == 1 {
            continue;
        }
        let at = |o: isize| {
            let mut q = ijk;
            q[a] = (q[a] as isize + o) as usize;
            f.value(q[0], q[1], q[2])
        };
        let g = if ijk[a] == 0 {
            (at(1) - at(0)) / s[a]
        } else if ijk[a] == d[a] - 1 {
            (at(0) - at(-1)) / s[a]
        } else {
            (at(1) - at(-1)) / (2.0 * s[a])
        };
        g2 += g * g;
    }
    g2.sqrt()
}

// ---------------------------------------------------------------------------------------------
// filter.crop

/// Crop reference: test every voxel centre against the closed box (world boxes with a 1e-6
/// voxel tolerance), collect the kept values in order.
pub fn crop_values(f: &ScalarField, p: &CropParams) -> Vec<f64> {
    let d = f.dims();
    let mut out = Vec::new();
    for k in 0..d[2] {
        for j in 0..d[1] {
            for i in 0..d[0] {
                let ijk = [i as f64, j as f64, k as f64];
                let c = match p.units {
                    Units::Index => ijk,
                    Units::World => f.world_of_index(ijk),
                };
                let tol = |a: usize| match p.units {
                    Units::Index => 0.0,
                    Units::World => 1e-6 * f.spacing()[a],
                };
                if (0..3).all(|a| c[a] >= p.min[a] - tol(a) && c[a] <= p.max[a] + tol(a)) {
                    out.push(f.value(i, j, k));
                }
            }
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// filter.window and filter.combine

/// The full range of an output type (0..1 for f32), as `OutputRange::TypeRange` means it.
pub fn type_range(t: VoxelType) -> (f64, f64) {
    match t {
        VoxelType::U8 => (0.0, 255.0),
        VoxelType::U16 => (0.0, 65535.0),
        VoxelType::I16 => (-32768.0, 32767.0),
        VoxelType::F32 => (0.0, 1.0),
    }
}

/// The ideal window map of one value, from the window module docs: `data_range` is the field's
/// finite value range (for `Rescale { from: Data }`), `out` the output type (for `TypeRange`).
pub fn window_value(mode: &WindowMode, data_range: (f64, f64), out: VoxelType, x: f64) -> f64 {
    let to = |r: &OutputRange| match *r {
        OutputRange::TypeRange => type_range(out),
        OutputRange::Range(c, d) => (c, d),
    };
    // Map [a, b] onto [c, d], saturating outside; a degenerate [a, a] maps to c.
    let map = |x: f64, (a, b): (f64, f64), (c, d): (f64, f64)| {
        if x.is_nan() {
            x
        } else if b > a {
            c + (d - c) * ((x.clamp(a, b) - a) / (b - a))
        } else {
            c
        }
    };
    match mode {
        WindowMode::Cast => x,
        WindowMode::Clamp { min, max } => {
            if x.is_nan() {
                x
            } else {
                x.max(*min).min(*max)
            }
        }
        WindowMode::WindowLevel {
            window,
            level,
            to: r,
        } => map(x, (level - 0.5 * window, level + 0.5 * window), to(r)),
        WindowMode::Rescale { from, to: r } => {
            let src = match *from {
                InputRange::Data => data_range,
                InputRange::Range(a, b) => (a, b),
            };
            map(x, src, to(r))
        }
    }
}

/// `a·x + b·y`.
pub fn combine_value(a: f64, b: f64, x: f64, y: f64) -> f64 {
    a * x + b * y
}

// ---------------------------------------------------------------------------------------------
// filter.median and filter.threshold

/// Median reference at voxel `ijk`: every window position through [`border_index`], the NaN
/// left out, the rest sorted in f64; the value at rank `⌊m/2⌋` (NaN for an empty window).
pub fn median_at(f: &ScalarField, p: &MedianParams, ijk: [usize; 3]) -> f64 {
    let d = f.dims();
    let r = p.radius.map(|r| r as isize);
    let mut w = Vec::new();
    for dk in -r[2]..=r[2] {
        for dj in -r[1]..=r[1] {
            for di in -r[0]..=r[0] {
                let q = [di, dj, dk];
                let idx: Option<Vec<usize>> = (0..3)
                    .map(|a| border_index(ijk[a] as isize + q[a], d[a], p.border))
                    .collect();
                if let Some(idx) = idx {
                    let x = f.value(idx[0], idx[1], idx[2]);
                    if !x.is_nan() {
                        w.push(x);
                    }
                }
            }
        }
    }
    w.sort_by(f64::total_cmp);
    w.get(w.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Threshold reference: `inside` where `lower ≤ x ≤ upper` (a missing bound does not limit),
/// else `outside` (NaN included). The bounds are taken as given: right for integer data; for
/// f32 data the kernel compares with the bounds rounded to f32 (pass them rounded).
pub fn threshold_value(p: &ThresholdParams, x: f64) -> f64 {
    let above = p.lower.is_none_or(|lo| x >= lo);
    let below = p.upper.is_none_or(|hi| x <= hi);
    if !x.is_nan() && above && below {
        p.inside
    } else {
        p.outside
    }
}

#[cfg(test)]
mod tests {
    use super::super::testutil::*;
    use super::*;

    #[test]
    fn separable_smoothing_equals_the_direct_3d_convolution() {
        let f = random_f32([9, 7, 6], [1.0, 0.5, 2.0], [0.0, 1.0, -3.0], 71);
        for border in [Border::Clamp, Border::Mirror, Border::Renormalize] {
            for sigma in [[1.3, 0.9, 2.5], [3.0, 0.0, 1.0]] {
                let p = SmoothParams {
                    sigma,
                    border,
                    ..Default::default()
                };
                let (a, b) = (smooth_direct(&f, &p), smooth_separable(&f, &p));
                let e = a
                    .iter()
                    .zip(&b)
                    .fold(0f64, |m, (x, y)| m.max((x - y).abs()));
                assert!(e < 1e-10, "{border:?} {sigma:?}: {e}");
            }
        }
    }

    #[test]
    fn per_voxel_visits_every_step_th_voxel() {
        let v = per_voxel([5, 4, 3], 7, |[i, j, k]| (i + 5 * (j + 4 * k)) as f64);
        assert_eq!(v, (0..60).step_by(7).map(|x| x as f64).collect::<Vec<_>>());
    }

    #[test]
    fn gaussian_weights_match_the_kernel() {
        for (s, r) in [(0.0, 3.0), (0.2, 3.0), (1.5, 3.0), (4.0, 5.0)] {
            let (a, b) = (gaussian_weights(s, r), super::super::gaussian_kernel(s, r));
            assert_eq!(a.len(), b.len());
            assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-15));
        }
    }
}
