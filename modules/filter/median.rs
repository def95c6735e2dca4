//! `filter.median`: the median of each voxel's box neighbourhood, the edge-preserving denoiser
//! (salt-and-pepper, speckle, single hot voxels) that Amira's *Median Filter* and ITK's
//! `MedianImageFilter` give.
//!
//! # Algorithm
//! The window of voxel `(i, j, k)` is the box `[i − rx, i + rx] × [j − ry, j + ry] ×
//! [k − rz, k + rz]` of grid indices (`radius` in voxels per axis; `(1, 1, 1)` is the 3×3×3
//! window, `(2, 2, 0)` a 5×5 median within each slice). Positions outside the field follow
//! `border`: `Clamp` replicates the face voxel (ITK's default, zero-flux Neumann), `Mirror`
//! reflects half-sample symmetrically (`… b a | a b …`), `Renormalize` drops them so the window
//! is cut at the faces. NaN voxels are left out of the window. Of the `m` values that remain,
//! sorted, the output is the one at rank `⌊m / 2⌋` (zero-based): the middle one for odd `m`,
//! the upper of the two middle ones for even `m` (the rank ITK's `nth_element` and SciPy's
//! `median_filter` take). A window with no value left (all NaN) gives NaN.
//!
//! The median is one of the input values, so the default output type (`SameAsInput`) is exact;
//! another output type converts it (rounded and saturated). Voxels are compared in their stored
//! type; each window is gathered in one fixed order and selected with `select_nth_unstable`,
//! a deterministic selection, so the output does not depend on the thread count. Parallel
//! over rows. Cost: `(2rx + 1)(2ry + 1)(2rz + 1)` reads and an O(m) selection per voxel.

use std::cmp::Ordering;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use voxflow::data::{ScalarField, Voxel, VoxelType, Voxels};

use super::smooth::Border;
use super::{build_voxels, invalid, make_field, try_alloc, FilterError, OutputType};

/// The largest radius along one axis (a 41-voxel window): beyond it a median costs minutes per
/// volume, and such a smoothing is better had from `filter.smooth` or a resample first.
pub const MAX_MEDIAN_RADIUS: usize = 20;

/// Params of `filter.median`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MedianParams {
    /// Half-width of the window per axis (x, y, z), in voxels; 0 leaves an axis out.
    pub radius: [usize; 3],
    /// Positions beyond the faces: replicated, mirrored, or left out of the window.
    pub border: Border,
    /// Output voxel type (default: the input's, exact).
    pub output_type: OutputType,
}

impl Default for MedianParams {
    fn default() -> Self {
        MedianParams {
            radius: [1; 3],
            border: Border::Clamp,
            output_type: OutputType::SameAsInput,
        }
    }
}

impl MedianParams {
    /// The checks the kernel runs: every radius ≤ [`MAX_MEDIAN_RADIUS`].
    pub fn check(&self) -> Result<(), FilterError> {
        if self.radius.iter().any(|&r| r > MAX_MEDIAN_RADIUS) {
            return Err(invalid(
                "radius",
                format!(
                    "each radius must be 0 – {MAX_MEDIAN_RADIUS} voxels, got ({}, {}, {})",
                    self.radius[0], self.radius[1], self.radius[2]
                ),
            ));
        }
        Ok(())
    }
}

/// Grid index of position `x` (possibly outside `[0, n)`) under `border`; `None`: left out.
#[inline]
fn border_pos(x: isize, n: usize, border: Border) -> Option<usize> {
    let n_i = n as isize;
    if (0..n_i).contains(&x) {
        return Some(x as usize);
    }
    match border {
        Border::Clamp => Some(x.clamp(0, n_i - 1) as usize),
        Border::Mirror => {
            let p = 2 * n_i;
            let m = x.rem_euclid(p);
            Some(if m >= n_i { p - 1 - m } else { m } as usize)
        }
        Border::Renormalize => None,
    }
}

/// The value at rank `⌊m/2⌋` of `window` (reordered in place); `None` when it is empty.
#[inline]
fn select_median<T: Voxel>(window: &mut [T]) -> Option<T> {
    if window.is_empty() {
        return None;
    }
    let mid = window.len() / 2;
    // NaN never reaches here, so `partial_cmp` is a total order on the window.
    let (_, m, _) =
        window.select_nth_unstable_by(mid, |a, b| a.partial_cmp(b).unwrap_or(Ordering::Equal));
    Some(*m)
}

#[inline(always)]
fn push<T: Voxel>(window: &mut Vec<T>, x: T) {
    // Integer types never hold NaN: the test folds away for them.
    if !x.to_f32().is_nan() {
        window.push(x);
    }
}

/// Median of every voxel; NaN where the window held no value (all NaN, so f32 input only).
fn kernel<T: Voxel>(
    v: &[T],
    dims: [usize; 3],
    radius: [usize; 3],
    border: Border,
) -> Result<Vec<T>, FilterError> {
    let [nx, ny, nz] = dims;
    let r = radius.map(|r| r as isize);
    // Linear offsets of the window, in the gather order (x fastest), for interior voxels.
    let mut offsets = Vec::new();
    for dk in -r[2]..=r[2] {
        for dj in -r[1]..=r[1] {
            for di in -r[0]..=r[0] {
                offsets.push(di + dj * nx as isize + dk * (nx * ny) as isize);
            }
        }
    }
    let taps = offsets.len();
    let interior = |i: usize, n: usize, r: usize| i >= r && i + r < n;
    let nan = T::from_f64(f64::NAN);
    let mut out = try_alloc(v.len(), nan)?;
    out.par_chunks_mut(nx)
        .with_min_len((1024 / (nx * taps)).max(1))
        .enumerate()
        .for_each_init(
            || Vec::with_capacity(taps),
            |window, (row, dst)| {
                let (j, k) = (row % ny, row / ny);
                let row_inside = interior(j, ny, radius[1]) && interior(k, nz, radius[2]);
                // Grid indices of the window's rows and slices under the border rule (the
                // same for every voxel of this row).
                let js: Vec<usize> = (-r[1]..=r[1])
                    .filter_map(|d| border_pos(j as isize + d, ny, border))
                    .collect();
                let ks: Vec<usize> = (-r[2]..=r[2])
                    .filter_map(|d| border_pos(k as isize + d, nz, border))
                    .collect();
                for (i, o) in dst.iter_mut().enumerate() {
                    window.clear();
                    if row_inside && interior(i, nx, radius[0]) {
                        let c = (row * nx + i) as isize;
                        let taps = offsets.iter().map(|&off| v[(c + off) as usize]);
                        if T::TYPE == VoxelType::F32 {
                            window.extend(taps.filter(|x| !x.to_f32().is_nan()));
                        } else {
                            // Integer types hold no NaN.
                            window.extend(taps);
                        }
                    } else {
                        for &kk in &ks {
                            for &jj in &js {
                                let base = (kk * ny + jj) * nx;
                                for di in -r[0]..=r[0] {
                                    if let Some(ii) = border_pos(i as isize + di, nx, border) {
                                        push(window, v[base + ii]);
                                    }
                                }
                            }
                        }
                    }
                    *o = select_median(window).unwrap_or(nan);
                }
            },
        );
    Ok(out)
}

/// The median and what its f32 results hold that an integer output type cannot.
#[derive(Debug)]
pub struct Medianed {
    pub field: ScalarField,
    /// Voxels whose window held no number (all NaN): NaN, or 0 in an integer output.
    pub empty_windows: usize,
    /// Voxels whose median is ±Inf (saturated to the ends of an integer output).
    pub infinite: usize,
}

/// Applies the median filter. Errors: a radius above [`MAX_MEDIAN_RADIUS`], an output that
/// cannot be allocated.
pub fn median(field: &ScalarField, params: &MedianParams) -> Result<ScalarField, FilterError> {
    median_counted(field, params).map(|m| m.field)
}

/// [`median`], with the NaN and ±Inf results counted (f32 input only; zero otherwise).
pub fn median_counted(field: &ScalarField, params: &MedianParams) -> Result<Medianed, FilterError> {
    params.check()?;
    let (dims, radius, border) = (field.dims(), params.radius, params.border);
    let out_ty = params.output_type.resolve(field.voxel_type());
    // The input's type is exact (each output is one of the input values); another type
    // converts, rounded and saturated.
    fn finish<T: Voxel>(
        m: Vec<T>,
        out_ty: VoxelType,
        wrap: fn(Vec<T>) -> Voxels,
    ) -> Result<(Voxels, usize, usize), FilterError> {
        let (nan, inf) = if T::TYPE == VoxelType::F32 {
            let count = |f: fn(f32) -> bool| m.par_iter().filter(|x| f(x.to_f32())).count();
            (count(f32::is_nan), count(f32::is_infinite))
        } else {
            (0, 0)
        };
        let voxels = if out_ty == T::TYPE {
            wrap(m)
        } else {
            build_voxels(m.len(), out_ty, |i| m[i].to_f64())?
        };
        Ok((voxels, nan, inf))
    }
    let (voxels, empty_windows, infinite) = match field.voxels() {
        Voxels::U8(v) => finish(kernel(v, dims, radius, border)?, out_ty, Voxels::U8)?,
        Voxels::U16(v) => finish(kernel(v, dims, radius, border)?, out_ty, Voxels::U16)?,
        Voxels::I16(v) => finish(kernel(v, dims, radius, border)?, out_ty, Voxels::I16)?,
        Voxels::F32(v) => finish(kernel(v, dims, radius, border)?, out_ty, Voxels::F32)?,
    };
    Ok(Medianed {
        field: make_field(field, dims, field.spacing(), field.origin(), voxels)?,
        empty_windows,
        infinite,
    })
}

#[cfg(test)]
mod tests {
    use super::super::testutil::{assert_thread_invariant, random_f32, random_u16, values};
    use super::*;

    /// The sorting reference of [`super::super::reference::median_at`] on every voxel.
    fn reference(f: &ScalarField, p: &MedianParams) -> Vec<f64> {
        super::super::reference::per_voxel(f.dims(), 1, |ijk| {
            super::super::reference::median_at(f, p, ijk)
        })
    }

    fn p(radius: [usize; 3], border: Border) -> MedianParams {
        MedianParams {
            radius,
            border,
            ..Default::default()
        }
    }

    #[test]
    fn matches_the_sorting_reference_for_every_border_and_type() {
        let u = random_u16([9, 7, 6], 3);
        let f = random_f32([8, 6, 7], [1.0, 2.0, 0.5], [0.0; 3], 5);
        for field in [&u, &f] {
            for border in [Border::Clamp, Border::Mirror, Border::Renormalize] {
                for radius in [[1, 1, 1], [2, 1, 0], [0, 0, 3], [3, 3, 3], [0, 0, 0]] {
                    let pp = p(radius, border);
                    let out = median(field, &pp).unwrap();
                    assert_eq!(out.voxel_type(), field.voxel_type());
                    assert_eq!(
                        values(&out),
                        reference(field, &pp),
                        "{:?} {radius:?} {border:?}",
                        field.voxel_type()
                    );
                }
            }
        }
    }

    #[test]
    fn removes_impulses_and_keeps_edges_and_constants() {
        // A step edge at x = 5 with two hot voxels and one cold one: a 3×3×3 median keeps the
        // edge where it is, exactly, and removes the impulses.
        let d = [10, 8, 6];
        let step = |i: usize| if i < 5 { 100u16 } else { 900 };
        let mut v = Vec::new();
        for _k in 0..d[2] {
            for _j in 0..d[1] {
                for i in 0..d[0] {
                    v.push(step(i));
                }
            }
        }
        let at = |i: usize, j: usize, k: usize| i + d[0] * (j + d[1] * k);
        v[at(2, 3, 3)] = 65535;
        v[at(7, 4, 2)] = 0;
        v[at(0, 0, 0)] = 4000;
        let f = ScalarField::new(d, [1.0; 3], [0.0; 3], Voxels::U16(v)).unwrap();
        for border in [Border::Clamp, Border::Mirror] {
            let out = median(&f, &p([1, 1, 1], border)).unwrap();
            for k in 0..d[2] {
                for j in 0..d[1] {
                    for i in 0..d[0] {
                        assert_eq!(out.value(i, j, k), step(i) as f64, "{i} {j} {k} {border:?}");
                    }
                }
            }
        }
        // A constant field is a fixed point, whatever the border.
        let c = ScalarField::from_fn::<f32>([5, 4, 3], [1.0; 3], [0.0; 3], |_| 7.25).unwrap();
        for border in [Border::Clamp, Border::Mirror, Border::Renormalize] {
            let out = median(&c, &p([2, 2, 2], border)).unwrap();
            assert!(values(&out).iter().all(|&x| x == 7.25));
        }
    }

    #[test]
    fn nan_is_left_out_and_an_all_nan_window_stays_nan() {
        let mut v = vec![f32::NAN; 27];
        v[13] = 5.0; // the centre of a 3×3×3 block
        let f = ScalarField::new([3, 3, 3], [1.0; 3], [0.0; 3], Voxels::F32(v)).unwrap();
        // Every window of radius 1 contains the centre, its only number.
        let out = median(&f, &p([1, 1, 1], Border::Renormalize)).unwrap();
        assert!(values(&out).iter().all(|&x| x == 5.0));
        // Radius 0 is the identity, NaN included.
        let out = median(&f, &p([0, 0, 0], Border::Clamp)).unwrap();
        let vals = values(&out);
        assert_eq!(vals[13], 5.0);
        assert!(vals.iter().enumerate().all(|(i, x)| i == 13 || x.is_nan()));
        // Into an integer type, an all-NaN window reads 0 (said by the node).
        let out = median(
            &f,
            &MedianParams {
                radius: [0; 3],
                output_type: OutputType::U8,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(out.voxel_type(), VoxelType::U8);
        assert_eq!(values(&out)[13], 5.0);
        assert_eq!(values(&out)[0], 0.0);
        // Counted: 26 windows of NaN only at radius 0; none at radius 1 (each holds the 5).
        let m = median_counted(&f, &p([0, 0, 0], Border::Clamp)).unwrap();
        assert_eq!((m.empty_windows, m.infinite), (26, 0));
        let m = median_counted(&f, &p([1, 1, 1], Border::Clamp)).unwrap();
        assert_eq!((m.empty_windows, m.infinite), (0, 0));
    }

    #[test]
    fn even_windows_take_the_upper_middle_value() {
        // 4 voxels along x, radius 1, cut at the faces: the first window is {10, 20}, the
        // second {10, 20, 30}, the last {30, 40}.
        let f = ScalarField::new(
            [4, 1, 1],
            [1.0; 3],
            [0.0; 3],
            Voxels::F32(vec![20.0, 10.0, 40.0, 30.0]),
        )
        .unwrap();
        let out = median(&f, &p([1, 0, 0], Border::Renormalize)).unwrap();
        assert_eq!(values(&out), vec![20.0, 20.0, 30.0, 40.0]);
    }

    #[test]
    fn radius_is_checked_and_the_output_is_thread_invariant() {
        let f = random_u16([12, 9, 7], 11);
        assert!(matches!(
            median(&f, &p([21, 0, 0], Border::Clamp)),
            Err(FilterError::InvalidParam {
                param: "radius",
                ..
            })
        ));
        assert_thread_invariant(|| values(&median(&f, &p([2, 1, 1], Border::Mirror)).unwrap()));
        let g = random_f32([11, 6, 5], [1.0; 3], [0.0; 3], 2);
        assert_thread_invariant(|| values(&median(&g, &p([1, 2, 1], Border::Clamp)).unwrap()));
    }
}
