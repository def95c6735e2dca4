//! `filter.resample`: resample a field onto a new uniform grid (new dims or new spacing),
//! with nearest, trilinear or Catmull-Rom cubic interpolation.
//!
//! # Convention (world-aligned, voxel centres)
//! A field's domain is the box spanned by its voxel centres, `[origin, origin + (n−1)·s]` per
//! axis, as in Amira ("bounding box" = voxel-centre box). Resampling keeps that box:
//! - `Dims(n')`: the first and last output voxel centres coincide with the first and last input
//!   voxel centres, `s' = (n−1)·s / (n'−1)`, origin unchanged (Amira's Resample module). An axis
//!   resampled to `n' = 1` gets one voxel at the box centre with `s' = n·s`. An axis with a
//!   single input voxel can only be resampled to one voxel (its box is a point): an error.
//! - `Spacing(s')`: origin unchanged (the first voxel centre stays where it is, as in the usual
//!   ITK/SimpleITK recipe) and `n' = ⌊(n−1)·s/s'⌋ + 1`, the most samples that fit inside the
//!   voxel-centre box, so no output sample is extrapolated. (SimpleITK's recipe takes
//!   `round(n·s/s')`, which may add one sample up to half a voxel past the last centre; we do
//!   not invent data there.) A spacing that divides the extent up to 1e-6 relative round-off
//!   counts as dividing it.
//!
//! # Algorithm
//! The output grid is a tensor product of per-axis sample positions, so every interpolation
//! here is separable: per axis, a table of `(first source index, weights)` per output sample
//! ([`AxisOp`]) is built in f64 and applied in three 1-D passes (x, then y, then z), each
//! parallel over rows / slabs and accumulated in f32. Linear needs 2 taps per axis, cubic 4, so
//! a cubic resample costs ≈ 4·(three passes) instead of 64 reads per output voxel.
//! Passes along axes whose table is the identity are skipped.
//!
//! Cubic is cubic convolution with `a = −1/2` (Catmull-Rom; Keys 1981, "Cubic convolution
//! interpolation for digital image processing", IEEE TASSP 29(6)): interpolating, C¹, exact for
//! quadratics. At the borders the missing samples are Keys's extrapolation
//! `f(−1) = 3f(0) − 3f(1) + f(2)` (and mirrored at the far end), which keeps quadratic
//! reproduction up to the faces; axes with 2 voxels use linear extrapolation. Cubic may
//! overshoot the input range near steps; integer outputs saturate.
//!
//! The separable engine ([`AxisOp`], [`apply_separable`]) is shared with `filter.smooth`.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use voxflow::data::{ScalarField, Voxel};
use voxflow::with_voxels;

use super::{check_output_dims, f32_into_voxels, invalid, make_field, shift_origin, try_alloc};
use super::{FilterError, OutputType, MAX_OUTPUT_VOXELS};

/// What the output grid is.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ResampleTarget {
    /// Output dims per grid axis (i, j, k: x, y, z of an unrotated grid); the voxel-centre box
    /// is kept.
    Dims([usize; 3]),
    /// Output spacing in world units per grid axis (i, j, k, as a file's voxel size: NIfTI
    /// pixdim, NRRD's per-axis spacing), whatever world axis each runs along; the origin is
    /// kept.
    Spacing([f64; 3]),
}

impl Default for ResampleTarget {
    fn default() -> Self {
        ResampleTarget::Dims([64, 64, 64])
    }
}

/// Reconstruction kernel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum Interpolation {
    /// Nearest voxel (ties go to the higher index): for label maps.
    Nearest,
    /// Trilinear.
    #[default]
    Linear,
    /// Catmull-Rom cubic convolution (Keys, a = −1/2), separable, 4×4×4 taps.
    Cubic,
}

/// Params of `filter.resample`.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ResampleParams {
    pub target: ResampleTarget,
    pub interpolation: Interpolation,
    /// Output voxel type (default f32).
    pub output_type: OutputType,
}

/// An output grid: `(dims, spacing, shift of the origin along the grid axes in world units)`.
pub type OutputGrid = ([usize; 3], [f64; 3], [f64; 3]);

/// The output grid for a field and target (see the module docs for the convention).
pub fn output_grid(
    field: &ScalarField,
    target: &ResampleTarget,
) -> Result<OutputGrid, FilterError> {
    let (n, s) = (field.dims(), field.spacing());
    let mut dims = [1usize; 3];
    let mut spacing = [0f64; 3];
    let mut shift = [0f64; 3];
    match *target {
        ResampleTarget::Dims(d) => {
            if d.contains(&0) {
                return Err(invalid(
                    "target",
                    format!("dims must be ≥ 1 on every axis, got {d:?}"),
                ));
            }
            check_output_dims(d)?;
            for a in 0..3 {
                let extent = (n[a] - 1) as f64 * s[a];
                dims[a] = d[a];
                if d[a] == 1 {
                    spacing[a] = n[a] as f64 * s[a];
                    shift[a] = 0.5 * extent;
                } else if n[a] == 1 {
                    return Err(invalid(
                        "target",
                        format!(
                            "axis {} has a single voxel, so its voxel-centre box is a point and it \
                             can only be resampled to 1 voxel, not {} (use Spacing to set a grid)",
                            ["x", "y", "z"][a],
                            d[a]
                        ),
                    ));
                } else {
                    spacing[a] = extent / (d[a] - 1) as f64;
                }
            }
        }
        ResampleTarget::Spacing(sp) => {
            if sp.iter().any(|v| !v.is_finite() || *v <= 0.0) {
                return Err(invalid(
                    "target",
                    format!("spacing must be finite and > 0, got {sp:?}"),
                ));
            }
            let mut want = [0f64; 3];
            for a in 0..3 {
                let extent = (n[a] - 1) as f64 * s[a];
                want[a] = (extent / sp[a] * (1.0 + 1e-6)).floor() + 1.0;
            }
            let total = want[0] * want[1] * want[2];
            if total.is_nan() || total > MAX_OUTPUT_VOXELS as f64 {
                return Err(FilterError::TooLarge {
                    dims: want,
                    limit: MAX_OUTPUT_VOXELS,
                });
            }
            dims = want.map(|w| w as usize);
            spacing = sp;
        }
    }
    Ok((dims, spacing, shift))
}

/// Resamples `field` onto the grid given by `params.target`.
pub fn resample(field: &ScalarField, params: &ResampleParams) -> Result<ScalarField, FilterError> {
    let (dims, spacing, shift) = output_grid(field, &params.target)?;
    check_output_dims(dims)?;
    let (n, s) = (field.dims(), field.spacing());
    let mut ops: [Option<AxisOp>; 3] = [None, None, None];
    for a in 0..3 {
        // Output sample m sits at continuous input index u = (shift + m·s') / s.
        let pos = |m: usize| (shift[a] + m as f64 * spacing[a]) / s[a];
        let op = AxisOp::interpolation(n[a], dims[a], pos, params.interpolation);
        if !op.is_identity() {
            ops[a] = Some(op);
        }
    }
    let data = with_voxels!(field.voxels(), v => apply_separable(v, n, &ops))?;
    let voxels = f32_into_voxels(data, params.output_type.resolve(field.voxel_type()))?;
    make_field(field, dims, spacing, shift_origin(field, shift), voxels)
}

// ---------------------------------------------------------------------------------------------
// The separable engine.

/// A 1-D linear operator along one axis: output sample `m` is
/// `Σ_q w[ptr[m] + q] · in[start[m] + q]`. Built in f64, stored as f32.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct AxisOp {
    pub n_in: usize,
    pub n_out: usize,
    start: Vec<usize>,
    ptr: Vec<usize>,
    w: Vec<f32>,
}

impl AxisOp {
    pub(crate) fn new(n_in: usize) -> Self {
        AxisOp {
            n_in,
            n_out: 0,
            start: Vec::new(),
            ptr: vec![0],
            w: Vec::new(),
        }
    }

    /// Appends an output sample given as `(source index, weight)` taps; indices must be
    /// `< n_in`; repeated indices accumulate; exact-zero weights at the ends are trimmed.
    pub(crate) fn push(&mut self, taps: &[(usize, f64)]) {
        let lo = taps.iter().map(|t| t.0).min().unwrap_or(0);
        let hi = taps.iter().map(|t| t.0).max().unwrap_or(0);
        let mut dense = vec![0f64; hi - lo + 1];
        for &(i, w) in taps {
            dense[i - lo] += w;
        }
        self.push_dense(lo, &dense);
    }

    /// Appends an output sample with weights `dense[q]` on source `lo + q`.
    pub(crate) fn push_dense(&mut self, lo: usize, dense: &[f64]) {
        let first = dense.iter().position(|w| *w != 0.0);
        let last = dense.iter().rposition(|w| *w != 0.0);
        match (first, last) {
            (Some(f), Some(l)) => {
                self.start.push(lo + f);
                self.w.extend(dense[f..=l].iter().map(|w| *w as f32));
            }
            _ => {
                // All-zero row: one zero tap keeps the row well-formed.
                self.start.push(lo.min(self.n_in.saturating_sub(1)));
                self.w.push(0.0);
            }
        }
        self.ptr.push(self.w.len());
        self.n_out += 1;
    }

    #[inline]
    fn taps(&self, m: usize) -> (usize, &[f32]) {
        (self.start[m], &self.w[self.ptr[m]..self.ptr[m + 1]])
    }

    /// The longest range `m0..m1` of output samples whose taps are those of `m0` shifted by
    /// `m − m0` (the interior of a convolution); `(0, 0)` when shorter than 8.
    fn uniform_run(&self) -> (usize, usize) {
        let (mut best, mut cur0) = ((0, 0), 0);
        for m in 0..=self.n_out {
            let continues = m > cur0 && m < self.n_out && {
                let (s0, w0) = self.taps(cur0);
                let (s, w) = self.taps(m);
                s == s0 + (m - cur0) && w == w0
            };
            if !continues && m > 0 {
                if m - cur0 > best.1 - best.0 {
                    best = (cur0, m);
                }
                cur0 = m;
            }
        }
        if best.1 - best.0 >= 8 {
            best
        } else {
            (0, 0)
        }
    }

    /// Maps each input sample to itself with weight 1.
    pub(crate) fn is_identity(&self) -> bool {
        self.n_in == self.n_out
            && (0..self.n_out).all(|m| {
                let (s, w) = self.taps(m);
                s == m && w == [1.0]
            })
    }

    /// The interpolation operator sampling `n_in` voxels at continuous indices `pos(m)`,
    /// `m < n_out` (clamped to `[0, n_in − 1]`, which only absorbs round-off here).
    pub(crate) fn interpolation(
        n_in: usize,
        n_out: usize,
        pos: impl Fn(usize) -> f64,
        kind: Interpolation,
    ) -> Self {
        let mut op = AxisOp::new(n_in);
        let hi = (n_in - 1) as f64;
        for m in 0..n_out {
            let u = pos(m).clamp(0.0, hi);
            if n_in == 1 {
                op.push(&[(0, 1.0)]);
                continue;
            }
            match kind {
                Interpolation::Nearest => {
                    let i = ((u + 0.5).floor() as usize).min(n_in - 1);
                    op.push(&[(i, 1.0)]);
                }
                Interpolation::Linear => {
                    let b = (u.floor() as usize).min(n_in - 2);
                    let t = u - b as f64;
                    op.push(&[(b, 1.0 - t), (b + 1, t)]);
                }
                Interpolation::Cubic => {
                    let b = (u.floor() as usize).min(n_in - 2);
                    let t = u - b as f64;
                    let w = catmull_rom(t);
                    let mut taps: Vec<(usize, f64)> = Vec::with_capacity(8);
                    for (q, wq) in w.iter().enumerate() {
                        let i = b as isize - 1 + q as isize;
                        keys_extend(n_in, i, *wq, &mut taps);
                    }
                    op.push(&taps);
                }
            }
        }
        op
    }
}

/// Catmull-Rom weights for the taps at `b−1, b, b+1, b+2`, `t ∈ [0, 1]` the offset from `b`.
pub(crate) fn catmull_rom(t: f64) -> [f64; 4] {
    let (t2, t3) = (t * t, t * t * t);
    [
        0.5 * (-t3 + 2.0 * t2 - t),
        0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
        0.5 * (-3.0 * t3 + 4.0 * t2 + t),
        0.5 * (t3 - t2),
    ]
}

/// Adds tap `(i, w)` with `i ∈ [−1, n]`, replacing the out-of-range samples `−1` and `n` by
/// Keys's quadratic extrapolation (linear for n = 2).
fn keys_extend(n: usize, i: isize, w: f64, taps: &mut Vec<(usize, f64)>) {
    if i >= 0 && (i as usize) < n {
        taps.push((i as usize, w));
        return;
    }
    // Indices of the three nearest samples, from the border inwards.
    let (i0, i1, i2) = if i < 0 {
        (0, 1, 2)
    } else {
        (n - 1, n - 2, n.wrapping_sub(3))
    };
    if n >= 3 {
        taps.extend([(i0, 3.0 * w), (i1, -3.0 * w), (i2, w)]);
    } else {
        taps.extend([(i0, 2.0 * w), (i1, -w)]);
    }
}

/// Applies `ops[a]` along axis `a` (x, then y, then z; `None` = identity) to the voxels `src`
/// of a `dims` grid; returns the f32 result on the grid of the ops' output sizes.
pub(crate) fn apply_separable<T: Voxel>(
    src: &[T],
    dims: [usize; 3],
    ops: &[Option<AxisOp>; 3],
) -> Result<Vec<f32>, FilterError> {
    let mut cur: Option<Vec<f32>> = None;
    // The buffer before `cur`, reused when the next pass has the same size (smoothing).
    let mut spare: Option<Vec<f32>> = None;
    let mut d = dims;
    for (axis, op) in ops.iter().enumerate() {
        let Some(op) = op else { continue };
        let mut od = d;
        od[axis] = op.n_out;
        let total = check_output_dims(od)?;
        // Every pass overwrites all of its output, so a reused buffer needs no clearing.
        let mut out = match spare.take() {
            Some(buf) if buf.len() == total => buf,
            _ => try_alloc(total, 0f32)?,
        };
        match &cur {
            None => pass(src, d, axis, op, &mut out),
            Some(buf) => pass(buf.as_slice(), d, axis, op, &mut out),
        }
        d = od;
        spare = cur.replace(out);
    }
    match cur {
        Some(buf) => Ok(buf),
        None => {
            let mut out = try_alloc(src.len(), 0f32)?;
            out.par_chunks_mut(1 << 14)
                .zip(src.par_chunks(1 << 14))
                .for_each(|(o, s)| o.iter_mut().zip(s).for_each(|(o, s)| *o = s.to_f32()));
            Ok(out)
        }
    }
}

/// One 1-D pass along `axis`. The grid is viewed as `(outer, n, inner)` with `inner` the
/// stride of the axis; the output is `(outer, n_out, inner)`.
fn pass<S: Voxel>(src: &[S], dims: [usize; 3], axis: usize, op: &AxisOp, out: &mut [f32]) {
    let (n, inner) = match axis {
        0 => (dims[0], 1),
        1 => (dims[1], dims[0]),
        _ => (dims[2], dims[0] * dims[1]),
    };
    debug_assert_eq!(n, op.n_in);
    if inner == 1 {
        // Along x: one task per row. Outside the uniform run (borders, resampling) each output
        // sample is a dot product; inside it (the interior of a convolution) the row is
        // accumulated tap by tap over contiguous samples, which vectorises. Both evaluate
        // `((w0·x0) + w1·x1) + …` in the same order, so results do not depend on the path.
        let (r0, r1) = op.uniform_run();
        out.par_chunks_mut(op.n_out)
            .with_min_len((4096 / op.n_out).max(1))
            .enumerate()
            .for_each_init(Vec::new, |row_f32: &mut Vec<f32>, (o, row)| {
                let s = &src[o * n..(o + 1) * n];
                row_f32.clear();
                row_f32.extend(s.iter().map(|x| x.to_f32()));
                let s = row_f32.as_slice();
                for (m, dst) in row.iter_mut().enumerate() {
                    if (r0..r1).contains(&m) {
                        continue;
                    }
                    let (st, w) = op.taps(m);
                    let mut acc = 0f32;
                    for (q, wq) in w.iter().enumerate() {
                        acc += wq * s[st + q];
                    }
                    *dst = acc;
                }
                if r1 > r0 {
                    let (st, w) = op.taps(r0);
                    let dst = &mut row[r0..r1];
                    for (q, &wq) in w.iter().enumerate() {
                        let line = &s[st + q..st + q + (r1 - r0)];
                        if q == 0 {
                            dst.iter_mut()
                                .zip(line)
                                .for_each(|(d, x)| *d = 0.0 + wq * x);
                        } else {
                            dst.iter_mut().zip(line).for_each(|(d, x)| *d += wq * x);
                        }
                    }
                }
            });
    } else {
        // Along y or z: each output line of `inner` contiguous voxels is a weighted sum of
        // input lines (vectorises over the line).
        out.par_chunks_mut(inner)
            .with_min_len((8192 / inner).max(1))
            .enumerate()
            .for_each(|(idx, dst)| {
                let (o, m) = (idx / op.n_out, idx % op.n_out);
                let (st, w) = op.taps(m);
                let base = o * n * inner;
                for (q, wq) in w.iter().enumerate() {
                    let line = &src[base + (st + q) * inner..][..inner];
                    if q == 0 {
                        dst.iter_mut()
                            .zip(line)
                            .for_each(|(d, x)| *d = wq * x.to_f32());
                    } else {
                        dst.iter_mut()
                            .zip(line)
                            .for_each(|(d, x)| *d += wq * x.to_f32());
                    }
                }
            });
    }
}

#[cfg(test)]
mod tests {
    use super::super::testutil::*;
    use super::*;
    use voxflow::data::{VoxelType, Voxels};

    fn params(target: ResampleTarget, interpolation: Interpolation) -> ResampleParams {
        ResampleParams {
            target,
            interpolation,
            output_type: OutputType::F32,
        }
    }

    fn cubic_ref(f: &ScalarField, u: [f64; 3]) -> f64 {
        super::super::reference::cubic_at(f, u)
    }

    fn check_against(
        f: &ScalarField,
        out: &ScalarField,
        reference: impl Fn([f64; 3]) -> f64,
        tol: f64,
    ) {
        let [nx, ny, nz] = out.dims();
        let mut worst = 0f64;
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let p = out.world_of_index([i as f64, j as f64, k as f64]);
                    let e = (out.value(i, j, k) - reference(p)).abs();
                    worst = worst.max(e);
                }
            }
        }
        assert!(
            worst <= tol,
            "max error {worst} > {tol} ({:?} -> {:?})",
            f.dims(),
            out.dims()
        );
    }

    #[test]
    fn dims_keep_the_voxel_centre_box() {
        let f = random_f32([5, 6, 7], [0.5, 1.0, 2.0], [-1.0, 0.0, 3.0], 1);
        let out = resample(
            &f,
            &params(ResampleTarget::Dims([9, 3, 13]), Interpolation::Linear),
        )
        .unwrap();
        assert_eq!(out.dims(), [9, 3, 13]);
        let (a, b) = f.bounds();
        let (c, d) = out.bounds();
        for ax in 0..3 {
            assert!((a[ax] - c[ax]).abs() < 1e-12 && (b[ax] - d[ax]).abs() < 1e-12);
        }
        // Corners are input voxels, so exact.
        assert_eq!(out.value(0, 0, 0), f.value(0, 0, 0));
        assert_eq!(out.value(8, 2, 12), f.value(4, 5, 6));
    }

    #[test]
    fn spacing_keeps_origin_and_stays_inside() {
        let f = random_f32([11, 5, 4], [1.0, 0.7, 3.0], [1.0, 2.0, 3.0], 2);
        let out = resample(
            &f,
            &params(
                ResampleTarget::Spacing([0.25, 0.5, 1.0]),
                Interpolation::Linear,
            ),
        )
        .unwrap();
        // x: extent 10 / 0.25 = 40 → 41; y: 2.8 / 0.5 = 5.6 → 6; z: 9 / 1 → 10.
        assert_eq!(out.dims(), [41, 6, 10]);
        assert_eq!(out.origin(), f.origin());
        assert_eq!(out.spacing(), [0.25, 0.5, 1.0]);
        // Round-off in a spacing that divides the extent does not lose the last sample.
        let g = random_f32([100, 2, 2], [0.3, 1.0, 1.0], [0.0; 3], 3);
        let out = resample(
            &g,
            &params(
                ResampleTarget::Spacing([0.1, 1.0, 1.0]),
                Interpolation::Linear,
            ),
        )
        .unwrap();
        assert_eq!(out.dims()[0], 298);
    }

    #[test]
    fn linear_is_exact_on_trilinear_functions() {
        // Tolerance: f32 storage and accumulation, relative 1e-5 of the values (≤ ~60).
        let g = |p: [f64; 3]| 1.0 + 2.0 * p[0] - 3.0 * p[1] + 0.5 * p[2] + 0.7 * p[0] * p[1] * p[2];
        let f =
            ScalarField::from_fn::<f32>([6, 5, 7], [0.5, 1.0, 0.75], [-1.0, 0.0, 0.5], g).unwrap();
        for target in [
            ResampleTarget::Dims([17, 4, 9]),
            ResampleTarget::Dims([3, 11, 2]),
            ResampleTarget::Spacing([0.3, 0.37, 0.2]),
        ] {
            let out = resample(&f, &params(target, Interpolation::Linear)).unwrap();
            check_against(&f, &out, g, 5e-4);
        }
    }

    #[test]
    fn linear_matches_sample_trilinear_on_random_data() {
        let f = random_f32([7, 6, 5], [1.0, 0.5, 2.0], [0.0, 1.0, -2.0], 4);
        let out = resample(
            &f,
            &params(ResampleTarget::Dims([13, 4, 9]), Interpolation::Linear),
        )
        .unwrap();
        check_against(&f, &out, |p| f.sample_trilinear(p).unwrap(), 1e-4);
    }

    #[test]
    fn cubic_matches_reference_on_random_data() {
        let f = random_f32([7, 6, 5], [1.0, 0.5, 2.0], [0.0, 1.0, -2.0], 5);
        for target in [
            ResampleTarget::Dims([13, 4, 9]),
            ResampleTarget::Dims([20, 11, 2]),
        ] {
            let out = resample(&f, &params(target, Interpolation::Cubic)).unwrap();
            check_against(&f, &out, |p| cubic_ref(&f, f.index_of_world(p)), 1e-3);
        }
        // Axes of 2 voxels (linear extrapolation at the borders) and of 1 voxel.
        let g = random_f32([2, 3, 1], [1.0; 3], [0.0; 3], 6);
        let out = resample(
            &g,
            &params(ResampleTarget::Dims([5, 7, 1]), Interpolation::Cubic),
        )
        .unwrap();
        check_against(&g, &out, |p| cubic_ref(&g, g.index_of_world(p)), 1e-3);
    }

    #[test]
    fn cubic_reproduces_quadratics_everywhere() {
        // Keys's border rule keeps quadratics exact up to the faces. Tolerance: f32 (values ≤ 40).
        let q = |p: [f64; 3]| 2.0 + p[0] * p[0] - 0.5 * p[1] * p[2] + 0.3 * p[2] * p[2] - p[0];
        let f =
            ScalarField::from_fn::<f32>([7, 8, 6], [0.5, 0.6, 0.8], [-1.0, -2.0, 0.0], q).unwrap();
        let out = resample(
            &f,
            &params(ResampleTarget::Dims([19, 5, 13]), Interpolation::Cubic),
        )
        .unwrap();
        check_against(&f, &out, q, 2e-4);
        // Linear does not (control: the test can fail).
        let lin = resample(
            &f,
            &params(ResampleTarget::Dims([19, 5, 13]), Interpolation::Linear),
        )
        .unwrap();
        let err = (0..lin.len()).fold(0f64, |e, idx| {
            let [nx, ny, _] = lin.dims();
            let (i, j, k) = (idx % nx, (idx / nx) % ny, idx / (nx * ny));
            e.max(
                (lin.value(i, j, k) - q(lin.world_of_index([i as f64, j as f64, k as f64]))).abs(),
            )
        });
        assert!(err > 1e-2);
    }

    #[test]
    fn nearest_picks_voxels() {
        let f = random_u16([5, 4, 3], 7);
        let p = ResampleParams {
            // No sample falls on a tie (x: m·4/6, y: m·3/5, z: m·2/3).
            target: ResampleTarget::Dims([7, 6, 4]),
            interpolation: Interpolation::Nearest,
            output_type: OutputType::SameAsInput,
        };
        let out = resample(&f, &p).unwrap();
        assert_eq!(out.voxel_type(), VoxelType::U16);
        for k in 0..4 {
            for j in 0..6 {
                for i in 0..7 {
                    let u = f.index_of_world(out.world_of_index([i as f64, j as f64, k as f64]));
                    let r = u.map(|x| (x + 0.5).floor() as usize);
                    assert_eq!(out.value(i, j, k), f.value(r[0], r[1], r[2].min(2)));
                }
            }
        }
    }

    #[test]
    fn identity_and_single_voxel_axes() {
        let f = random_u16([4, 3, 2], 8);
        let out = resample(
            &f,
            &params(ResampleTarget::Dims([4, 3, 2]), Interpolation::Cubic),
        )
        .unwrap();
        assert_eq!(values(&out), values(&f));
        assert_eq!(out.spacing(), f.spacing());
        // n' = 1: one voxel at the box centre.
        let out = resample(
            &f,
            &params(ResampleTarget::Dims([4, 3, 1]), Interpolation::Linear),
        )
        .unwrap();
        assert_eq!(out.origin()[2], f.origin()[2] + 0.5 * f.spacing()[2]);
        assert_eq!(
            out.value(1, 1, 0),
            0.5 * (f.value(1, 1, 0) + f.value(1, 1, 1))
        );
        // A single-voxel axis cannot grow.
        let flat = random_u16([4, 3, 1], 9);
        let e = resample(
            &flat,
            &params(ResampleTarget::Dims([4, 3, 5]), Interpolation::Linear),
        )
        .unwrap_err();
        assert!(e.to_string().contains("axis z has a single voxel"), "{e}");
        // ...but a spacing target works on it (one voxel).
        let out = resample(
            &flat,
            &params(
                ResampleTarget::Spacing([0.5, 0.5, 0.5]),
                Interpolation::Linear,
            ),
        )
        .unwrap();
        assert_eq!(out.dims()[2], 1);
    }

    #[test]
    fn bad_params_are_errors() {
        let f = random_u16([4, 3, 2], 10);
        for t in [
            ResampleTarget::Dims([0, 3, 3]),
            ResampleTarget::Dims([usize::MAX, 2, 2]),
            ResampleTarget::Dims([1 << 20, 1 << 20, 1]),
            ResampleTarget::Spacing([0.0, 1.0, 1.0]),
            ResampleTarget::Spacing([f64::NAN, 1.0, 1.0]),
            ResampleTarget::Spacing([-1.0, 1.0, 1.0]),
            ResampleTarget::Spacing([1e-12, 1e-12, 1e-12]),
        ] {
            let r = resample(&f, &params(t, Interpolation::Linear));
            assert!(r.is_err(), "{t:?}");
        }
    }

    #[test]
    fn output_type_saturates() {
        let f = ScalarField::new(
            [4, 1, 1],
            [1.0; 3],
            [0.0; 3],
            Voxels::U8(vec![0, 255, 255, 0]),
        )
        .unwrap();
        let p = ResampleParams {
            target: ResampleTarget::Dims([7, 1, 1]),
            interpolation: Interpolation::Cubic,
            output_type: OutputType::SameAsInput,
        };
        let out = resample(&f, &p).unwrap();
        // Catmull-Rom overshoots between the two 255s; u8 saturates.
        assert_eq!(out.voxel_type(), VoxelType::U8);
        assert_eq!(out.value(3, 0, 0), 255.0);
    }

    #[test]
    fn thread_count_does_not_change_output() {
        let f = random_u16([33, 17, 9], 11);
        for interp in [Interpolation::Linear, Interpolation::Cubic] {
            assert_thread_invariant(|| {
                resample(&f, &params(ResampleTarget::Dims([50, 9, 20]), interp)).unwrap()
            });
        }
    }

    #[test]
    fn params_round_trip_through_ron() {
        let p = ResampleParams {
            target: ResampleTarget::Spacing([0.5, 0.5, 1.0]),
            interpolation: Interpolation::Cubic,
            output_type: OutputType::SameAsInput,
        };
        let s = ron::to_string(&p).unwrap();
        assert_eq!(ron::from_str::<ResampleParams>(&s).unwrap(), p);
        let d: ResampleParams = ron::from_str("(interpolation: Nearest)").unwrap();
        assert_eq!(d.target, ResampleTarget::Dims([64, 64, 64]));
        assert!(ron::from_str::<ResampleParams>("(interp: Nearest)").is_err());
    }
}
