//! `filter.threshold`: a binary mask of the voxels whose value lies in `[lower, upper]`, the
//! first step of a segmentation (Amira's *Thresholding*, ITK's `BinaryThresholdImageFilter`).
//!
//! # Algorithm
//! Per voxel, `inside` where `lower ≤ x ≤ upper` (both bounds inclusive, each optional: a
//! missing bound does not limit that side), else `outside`; NaN is outside, +Inf is above any
//! finite bound. The comparison is on the voxel's value as stored (after the reader's
//! rescale): for an integer type in f64, exact; for f32 against the bounds rounded to f32, as
//! ITK's `BinaryThresholdImageFilter` takes its thresholds in the pixel type. So a bound of
//! 0.3 keeps the voxels that hold f32(0.3) = 0.300000012, whose f64 reading exceeds 0.3, and a
//! bound of 16777553 on int32 data read as f32 (integers beyond 2²⁴ round) keeps the voxels
//! the reader rounded to the same f32. The output is u8 by default (1 inside, 0 outside: a label field for
//! `surface.isosurface` at 0.5, `filter.combine` as a mask, or `filter.smooth` for a soft
//! one); `inside` and `outside` are converted to the output type, rounded and saturated.
//!
//! The kernel also counts the voxels inside and their volume, `count · |det(D)| · sx·sy·sz`
//! (`D` the direction cosines, so a sheared grid's voxel volume is right too), in the cube of
//! the field's length unit. One parallel pass over chunks; deterministic (the count is an
//! integer sum).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use voxflow::data::{ScalarField, Voxel, VoxelType, Voxels};
use voxflow::with_voxels;

use super::{invalid, make_field, try_alloc, FilterError, OutputType};

/// Params of `filter.threshold`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ThresholdParams {
    /// Inclusive lower bound; `None`: no lower bound.
    pub lower: Option<f64>,
    /// Inclusive upper bound; `None`: no upper bound.
    pub upper: Option<f64>,
    /// Output value inside `[lower, upper]` (default 1).
    pub inside: f64,
    /// Output value outside it and at NaN (default 0).
    pub outside: f64,
    /// Output voxel type (default u8).
    pub output_type: OutputType,
}

impl Default for ThresholdParams {
    fn default() -> Self {
        ThresholdParams {
            lower: None,
            upper: None,
            inside: 1.0,
            outside: 0.0,
            output_type: OutputType::U8,
        }
    }
}

impl ThresholdParams {
    /// The checks the kernel runs: bounds not NaN, `lower ≤ upper`, finite output values.
    pub fn check(&self) -> Result<(), FilterError> {
        for (name, b) in [("lower", self.lower), ("upper", self.upper)] {
            if b.is_some_and(f64::is_nan) {
                return Err(invalid(name, "must be a number, not NaN"));
            }
        }
        if let (Some(lo), Some(hi)) = (self.lower, self.upper) {
            if lo > hi {
                return Err(invalid(
                    "lower",
                    format!(
                        "lower {lo} must be ≤ upper {hi} (the voxels kept are lower ≤ x ≤ upper)"
                    ),
                ));
            }
        }
        for (name, v) in [("inside", self.inside), ("outside", self.outside)] {
            if !v.is_finite() {
                return Err(invalid(name, format!("must be a finite number, got {v}")));
            }
        }
        Ok(())
    }
}

/// The mask and what was measured of it.
#[derive(Debug)]
pub struct Thresholded {
    pub field: ScalarField,
    /// Voxels inside `[lower, upper]`.
    pub inside_voxels: usize,
    /// Their volume, in the cube of the field's length unit.
    pub inside_volume: f64,
    /// `inside` and `outside` as the output type stores them (rounded, saturated; ±Inf where
    /// f32 cannot hold them).
    pub stored: (f64, f64),
}

/// Volume of one voxel in world units³.
pub fn voxel_volume(field: &ScalarField) -> f64 {
    let s = field.spacing();
    voxflow::data::det3(&field.direction()).abs() * s[0] * s[1] * s[2]
}

/// `[lo, hi]` in `T`'s own values, so that voxels are compared as stored, with no
/// conversion per voxel. Integer data: `x ≥ lo ⟺ x ≥ ⌈lo⌉` and
/// `x ≤ hi ⟺ x ≤ ⌊hi⌋`, clamped to the type's range; `None` when no value of `T` is inside.
/// f32 data: the bounds as given (already rounded to f32; ±∞ kept).
fn native_bounds<T: Voxel>((lo, hi): (f64, f64)) -> Option<(T, T)> {
    if T::TYPE == VoxelType::F32 {
        return Some((T::from_f64(lo), T::from_f64(hi)));
    }
    let (min, max) = (
        T::from_f64(f64::NEG_INFINITY).to_f64(),
        T::from_f64(f64::INFINITY).to_f64(),
    );
    let (lo, hi) = (lo.ceil().max(min), hi.floor().min(max));
    (lo <= hi).then(|| (T::from_f64(lo), T::from_f64(hi)))
}

/// The mask of `v` in `bounds` as `ins`/`outs` (written in one pass), and the count inside.
fn kernel<T: Voxel, U: Voxel>(
    v: &[T],
    bounds: (f64, f64),
    ins: U,
    outs: U,
) -> Result<(Vec<U>, usize), FilterError> {
    let Some((lo, hi)) = native_bounds::<T>(bounds) else {
        return Ok((try_alloc(v.len(), outs)?, 0));
    };
    // NaN fails both comparisons.
    let inside = move |x: &T| *x >= lo && *x <= hi;
    let mut out = Vec::new();
    out.try_reserve_exact(v.len())
        .map_err(|_| FilterError::OutOfMemory {
            bytes: v.len().saturating_mul(std::mem::size_of::<U>()),
        })?;
    out.par_extend(
        v.par_iter()
            .with_min_len(CHUNK)
            .map(|x| if inside(x) { ins } else { outs }),
    );
    let count = v
        .par_chunks(CHUNK)
        .map(|c| c.iter().filter(|x| inside(x)).count())
        .sum();
    Ok((out, count))
}

const CHUNK: usize = 1 << 14;

/// Thresholds `field`. Errors: invalid params, an output that cannot be allocated.
pub fn threshold(
    field: &ScalarField,
    params: &ThresholdParams,
) -> Result<Thresholded, FilterError> {
    params.check()?;
    let mut bounds = (
        params.lower.unwrap_or(f64::NEG_INFINITY),
        params.upper.unwrap_or(f64::INFINITY),
    );
    if field.voxel_type() == VoxelType::F32 {
        // Rounding to nearest is monotonic: lower ≤ upper still holds.
        bounds = (bounds.0 as f32 as f64, bounds.1 as f32 as f64);
    }
    let out_ty = params.output_type.resolve(field.voxel_type());
    fn typed<T: Voxel, U: Voxel>(
        v: &[T],
        bounds: (f64, f64),
        p: &ThresholdParams,
        wrap: fn(Vec<U>) -> Voxels,
    ) -> Result<(Voxels, usize, (f64, f64)), FilterError> {
        // `inside` and `outside` are converted once, rounded and saturated.
        let (ins, outs) = (U::from_f64(p.inside), U::from_f64(p.outside));
        let (out, n) = kernel(v, bounds, ins, outs)?;
        Ok((wrap(out), n, (ins.to_f64(), outs.to_f64())))
    }
    let (voxels, inside_voxels, stored) = with_voxels!(field.voxels(), v => match out_ty {
        VoxelType::U8 => typed(v, bounds, params, Voxels::U8)?,
        VoxelType::U16 => typed(v, bounds, params, Voxels::U16)?,
        VoxelType::I16 => typed(v, bounds, params, Voxels::I16)?,
        VoxelType::F32 => typed(v, bounds, params, Voxels::F32)?,
    });
    let inside_volume = inside_voxels as f64 * voxel_volume(field);
    let field = make_field(field, field.dims(), field.spacing(), field.origin(), voxels)?;
    Ok(Thresholded {
        field,
        inside_voxels,
        inside_volume,
        stored,
    })
}

#[cfg(test)]
mod tests {
    use super::super::testutil::{assert_thread_invariant, random_f32, random_u16, values};
    use super::*;

    fn p(lower: Option<f64>, upper: Option<f64>) -> ThresholdParams {
        ThresholdParams {
            lower,
            upper,
            ..Default::default()
        }
    }

    #[test]
    fn bounds_are_inclusive_and_optional() {
        let f = ScalarField::new(
            [6, 1, 1],
            [1.0; 3],
            [0.0; 3],
            Voxels::F32(vec![-1.0, 0.0, 0.5, 1.0, f32::NAN, 2.0]),
        )
        .unwrap();
        let cases = [
            (
                p(Some(0.0), Some(1.0)),
                vec![0.0, 1.0, 1.0, 1.0, 0.0, 0.0],
                3,
            ),
            (p(Some(0.5), None), vec![0.0, 0.0, 1.0, 1.0, 0.0, 1.0], 3),
            (p(None, Some(0.0)), vec![1.0, 1.0, 0.0, 0.0, 0.0, 0.0], 2),
            (p(None, None), vec![1.0, 1.0, 1.0, 1.0, 0.0, 1.0], 5),
            (
                p(Some(0.5), Some(0.5)),
                vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
                1,
            ),
        ];
        for (pp, want, n) in cases {
            let t = threshold(&f, &pp).unwrap();
            assert_eq!(t.field.voxel_type(), VoxelType::U8);
            assert_eq!(values(&t.field), want, "{pp:?}");
            assert_eq!(t.inside_voxels, n);
        }
    }

    #[test]
    fn matches_the_definition_on_random_data_with_any_values_and_type() {
        let f = random_u16([13, 7, 5], 4);
        let pp = ThresholdParams {
            lower: Some(1000.0),
            upper: Some(3000.0),
            inside: 255.0,
            outside: 7.0,
            output_type: OutputType::F32,
        };
        let t = threshold(&f, &pp).unwrap();
        let want: Vec<f64> = values(&f)
            .iter()
            .map(|&x| {
                if (1000.0..=3000.0).contains(&x) {
                    255.0
                } else {
                    7.0
                }
            })
            .collect();
        assert_eq!(values(&t.field), want);
        let n = want.iter().filter(|&&x| x == 255.0).count();
        assert_eq!(t.inside_voxels, n);
        // random_u16 has spacing 1 × 0.8 × 1.5.
        assert!((t.inside_volume - n as f64 * 1.2).abs() < 1e-9 * n as f64);
        // Saturation into u8: 300 → 255, −5 → 0.
        let t = threshold(
            &f,
            &ThresholdParams {
                inside: 300.0,
                outside: -5.0,
                ..pp.clone()
            }
            .with_type(OutputType::U8),
        )
        .unwrap();
        assert!(values(&t.field).iter().all(|&x| x == 255.0 || x == 0.0));
        let g = random_f32([9, 8, 7], [1.0; 3], [0.0; 3], 9);
        assert_thread_invariant(|| {
            let t = threshold(&g, &p(Some(-20.0), Some(35.5))).unwrap();
            (values(&t.field), t.inside_voxels)
        });
    }

    impl ThresholdParams {
        fn with_type(mut self, t: OutputType) -> Self {
            self.output_type = t;
            self
        }
    }

    #[test]
    fn f32_data_is_compared_with_the_bounds_in_f32() {
        // f32(0.3) = 0.300000012 > 0.3 in f64: the voxel holding "0.3" is still at the bound.
        let v: Vec<f32> = (0..=10).map(|i| i as f32 / 10.0).collect();
        let f = ScalarField::new([11, 1, 1], [1.0; 3], [0.0; 3], Voxels::F32(v)).unwrap();
        for (pp, n) in [
            (p(None, Some(0.3)), 4),
            (p(None, Some(0.8)), 9),
            (p(Some(0.7), None), 4),
            (p(Some(0.3), Some(0.3)), 1),
        ] {
            assert_eq!(threshold(&f, &pp).unwrap().inside_voxels, n, "{pp:?}");
        }
        // An integer beyond 2²⁴ read as f32 meets its bound rounded the same way.
        let big = 16_777_553.0;
        let g = ScalarField::new(
            [2, 1, 1],
            [1.0; 3],
            [0.0; 3],
            Voxels::F32(vec![big as f32, 0.0]),
        )
        .unwrap();
        assert_eq!(
            threshold(&g, &p(Some(big), Some(big)))
                .unwrap()
                .inside_voxels,
            1
        );
    }

    #[test]
    fn integer_bounds_round_inward_and_outside_the_type_keep_nothing() {
        let v: Vec<u8> = (0..=255).collect();
        let f = ScalarField::new([256, 1, 1], [1.0; 3], [0.0; 3], Voxels::U8(v)).unwrap();
        let count = |lo, hi| threshold(&f, &p(lo, hi)).unwrap().inside_voxels;
        assert_eq!(count(Some(9.5), Some(20.5)), 11); // 10 ..= 20
        assert_eq!(count(Some(10.0), Some(20.0)), 11);
        assert_eq!(count(Some(-1e9), Some(0.0)), 1);
        assert_eq!(count(Some(255.0), Some(1e9)), 1);
        assert_eq!(count(Some(255.5), None), 0);
        assert_eq!(count(None, Some(-0.5)), 0);
        assert_eq!(count(Some(3.2), Some(3.8)), 0);
        assert_eq!(
            native_bounds::<i16>((-40000.0, 40000.0)),
            Some((i16::MIN, i16::MAX))
        );
    }

    #[test]
    fn the_stored_inside_and_outside_values_are_reported() {
        let f = random_u16([4, 3, 2], 8);
        let t = threshold(
            &f,
            &ThresholdParams {
                inside: 0.4,
                outside: 300.0,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(t.stored, (0.0, 255.0));
        let t = threshold(
            &f,
            &ThresholdParams {
                inside: 1e40,
                output_type: OutputType::F32,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(t.stored, (f64::INFINITY, 0.0));
    }

    #[test]
    fn voxel_volume_follows_spacing_and_shear() {
        let f = ScalarField::from_fn::<u8>([2, 2, 2], [0.5, 2.0, 3.0], [0.0; 3], |_| 1.0).unwrap();
        assert!((voxel_volume(&f) - 3.0).abs() < 1e-12);
        // Columns at 60° in the xy plane: the voxel is a rhombic prism of area sin 60°.
        let s = 3f64.sqrt() / 2.0;
        let g = f.with_direction([[1.0, 0.5, 0.0], [0.0, s, 0.0], [0.0, 0.0, 1.0]]);
        assert!((voxel_volume(&g) - 3.0 * s).abs() < 1e-12);
    }

    #[test]
    fn bad_params_are_errors() {
        let f = random_u16([3, 3, 3], 1);
        for (pp, param) in [
            (p(Some(f64::NAN), None), "lower"),
            (p(None, Some(f64::NAN)), "upper"),
            (p(Some(2.0), Some(1.0)), "lower"),
            (
                ThresholdParams {
                    inside: f64::INFINITY,
                    ..Default::default()
                },
                "inside",
            ),
        ] {
            match threshold(&f, &pp) {
                Err(FilterError::InvalidParam { param: got, .. }) => assert_eq!(got, param),
                other => panic!("{pp:?}: {other:?}"),
            }
        }
    }
}
