//! `filter.combine`: the voxel-wise linear combination `a·f + b·g` of two fields on one grid.
//!
//! The two fields must share dims exactly, and spacing, origin and direction within a
//! tolerance: spacing to `tolerance` relative, origin to `tolerance` of a voxel (the smaller
//! spacing), direction entries to `tolerance` absolute. Anything else is an error that says
//! which of them differs and by how much: this filter never resamples silently (put a
//! `filter.resample` in front to bring `g` onto `f`'s grid). The output lives on `f`'s grid.
//!
//! Evaluated in f64 per voxel from the stored types, then converted to the output type
//! (default f32; integer types round and saturate). Parallel over chunks; deterministic.

use serde::{Deserialize, Serialize};
use voxflow::data::{ScalarField, Voxel, VoxelType, Voxels};
use voxflow::with_voxels;

use super::{build_voxels, invalid, make_field, FilterError, OutputType};

/// Params of `filter.combine`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CombineParams {
    /// Weight of the first field `f` (default 1).
    pub a: f64,
    /// Weight of the second field `g` (default 1).
    pub b: f64,
    /// Relative tolerance of the grid check (default 1e-6).
    pub tolerance: f64,
    /// Output voxel type (default f32; `SameAsInput` means `f`'s type).
    pub output_type: OutputType,
}

impl Default for CombineParams {
    fn default() -> Self {
        CombineParams {
            a: 1.0,
            b: 1.0,
            tolerance: 1e-6,
            output_type: OutputType::F32,
        }
    }
}

/// Checks that `f` and `g` are on the same grid within `tol` (see the module docs).
pub fn check_same_grid(f: &ScalarField, g: &ScalarField, tol: f64) -> Result<(), FilterError> {
    if f.dims() != g.dims() {
        return Err(FilterError::GridMismatch(format!(
            "dims differ: {:?} vs {:?}",
            f.dims(),
            g.dims()
        )));
    }
    let (sf, sg) = (f.spacing(), g.spacing());
    if (0..3).any(|a| (sf[a] - sg[a]).abs() > tol * sf[a].max(sg[a])) {
        return Err(FilterError::GridMismatch(format!(
            "spacing differs: {sf:?} vs {sg:?} (relative tolerance {tol})"
        )));
    }
    let (of, og) = (f.origin(), g.origin());
    let voxel = sf.iter().cloned().fold(f64::INFINITY, f64::min);
    if (0..3).any(|a| (of[a] - og[a]).abs() > tol * voxel) {
        return Err(FilterError::GridMismatch(format!(
            "origin differs: {of:?} vs {og:?} (tolerance {} world units = {tol} voxel)",
            tol * voxel
        )));
    }
    let (df, dg) = (f.direction(), g.direction());
    if (0..3).any(|r| (0..3).any(|c| (df[r][c] - dg[r][c]).abs() > tol)) {
        return Err(FilterError::GridMismatch(format!(
            "direction differs: {df:?} vs {dg:?}"
        )));
    }
    Ok(())
}

/// `a·f + b·g` voxel by voxel, on `f`'s grid.
pub fn combine(
    f: &ScalarField,
    g: &ScalarField,
    params: &CombineParams,
) -> Result<ScalarField, FilterError> {
    if !(params.a.is_finite() && params.b.is_finite()) {
        return Err(invalid(
            "a/b",
            format!(
                "weights must be finite, got a = {}, b = {}",
                params.a, params.b
            ),
        ));
    }
    if !(params.tolerance.is_finite() && params.tolerance >= 0.0 && params.tolerance < 1.0) {
        return Err(invalid(
            "tolerance",
            format!("must be in [0, 1), got {}", params.tolerance),
        ));
    }
    check_same_grid(f, g, params.tolerance)?;
    let out = params.output_type.resolve(f.voxel_type());
    let (a, b) = (params.a, params.b);
    fn run<T: Voxel, U: Voxel>(
        x: &[T],
        y: &[U],
        a: f64,
        b: f64,
        out: VoxelType,
    ) -> Result<Voxels, FilterError> {
        build_voxels(x.len(), out, |i| a * x[i].to_f64() + b * y[i].to_f64())
    }
    let voxels =
        with_voxels!(f.voxels(), x => with_voxels!(g.voxels(), y => run(x, y, a, b, out)))?;
    make_field(f, f.dims(), f.spacing(), f.origin(), voxels)
}

#[cfg(test)]
mod tests {
    use super::super::testutil::*;
    use super::*;

    #[test]
    fn matches_reference_across_types() {
        let f = random_u16([7, 6, 5], 61);
        let g = ScalarField::new(
            f.dims(),
            f.spacing(),
            f.origin(),
            random_f32([7, 6, 5], [1.0; 3], [0.0; 3], 62)
                .voxels()
                .clone(),
        )
        .unwrap();
        let p = CombineParams {
            a: 0.5,
            b: -2.0,
            ..Default::default()
        };
        let out = combine(&f, &g, &p).unwrap();
        assert_eq!(out.dims(), f.dims());
        for ((v, x), y) in values(&out).iter().zip(values(&f)).zip(values(&g)) {
            let r = super::super::reference::combine_value(0.5, -2.0, x, y);
            assert!((v - r).abs() <= 1e-6 * r.abs().max(1.0), "{v} vs {r}");
        }
        // Integer output saturates: f − g clipped to u16.
        let p = CombineParams {
            a: 1.0,
            b: -1.0,
            output_type: OutputType::SameAsInput,
            ..Default::default()
        };
        let h = ScalarField::new(f.dims(), f.spacing(), f.origin(), f.voxels().clone()).unwrap();
        let twice = combine(
            &f,
            &h,
            &CombineParams {
                b: 1.0,
                output_type: OutputType::SameAsInput,
                ..Default::default()
            },
        )
        .unwrap();
        let diff = combine(&f, &twice, &p).unwrap();
        assert!(values(&diff).iter().all(|v| *v == 0.0)); // f − 2f < 0 saturates to 0
    }

    #[test]
    fn mismatched_grids_are_rejected() {
        let f = random_u16([4, 3, 2], 63);
        let vox = f.voxels().clone();
        let other = |dims, sp, org| ScalarField::new(dims, sp, org, vox.clone()).unwrap();
        let (s, o) = (f.spacing(), f.origin());
        let p = CombineParams::default();
        let e = combine(&f, &other([3, 4, 2], s, o), &p).unwrap_err();
        assert!(e.to_string().contains("dims differ"), "{e}");
        let e = combine(&f, &other([4, 3, 2], [s[0] * 1.01, s[1], s[2]], o), &p).unwrap_err();
        assert!(e.to_string().contains("spacing differs"), "{e}");
        let e = combine(&f, &other([4, 3, 2], s, [o[0], o[1] + 0.01, o[2]]), &p).unwrap_err();
        assert!(e.to_string().contains("origin differs"), "{e}");
        let rot = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
        let e = combine(&f, &other([4, 3, 2], s, o).with_direction(rot), &p).unwrap_err();
        assert!(e.to_string().contains("direction differs"), "{e}");
        // Within tolerance (round-off from a file header) is accepted.
        let near = other(
            [4, 3, 2],
            [s[0] * (1.0 + 1e-9), s[1], s[2]],
            [o[0] + 1e-9, o[1], o[2]],
        );
        assert!(combine(&f, &near, &p).is_ok());
        // Bad params.
        assert!(combine(
            &f,
            &f,
            &CombineParams {
                a: f64::NAN,
                ..Default::default()
            }
        )
        .is_err());
        assert!(combine(
            &f,
            &f,
            &CombineParams {
                tolerance: -1.0,
                ..Default::default()
            }
        )
        .is_err());
    }

    #[test]
    fn thread_count_does_not_change_output() {
        let f = random_u16([40, 30, 20], 64);
        let g = random_u16([40, 30, 20], 65);
        assert_thread_invariant(|| {
            combine(
                &f,
                &g,
                &CombineParams {
                    a: 0.3,
                    b: 0.7,
                    ..Default::default()
                },
            )
            .unwrap()
        });
    }

    #[test]
    fn params_round_trip_through_ron() {
        let p = CombineParams {
            a: 2.0,
            b: -1.0,
            tolerance: 1e-4,
            output_type: OutputType::I16,
        };
        assert_eq!(
            ron::from_str::<CombineParams>(&ron::to_string(&p).unwrap()).unwrap(),
            p
        );
        assert!(ron::from_str::<CombineParams>("(alpha: 1.0)").is_err());
    }
}
