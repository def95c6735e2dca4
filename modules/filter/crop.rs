//! `filter.crop`: keep the voxels whose centres lie in a box given in world or index units.
//!
//! # Convention
//! The box `[min, max]` is closed and selects voxel centres:
//! - `Units::Index`: voxel `i` is kept iff `min ≤ i ≤ max` (so `min: (10, 0, 0), max: (19, …)`
//!   keeps 10 voxels along x). Non-integer bounds are allowed and act the same way.
//! - `Units::World`: the box is in world coordinates (`origin + D·(i ⊙ spacing)`, the direction
//!   `D` included: a NIfTI or NRRD grid whose x runs toward −x, or whose axes are permuted, is
//!   cropped where its voxels are). Its eight corners are taken to index space and the index box
//!   around them is kept. For a grid whose axes are the world axes up to order and sign (every
//!   scanner grid stored without tilt) that is exactly the voxels whose centres lie in the box;
//!   for a tilted grid it is the smallest index box holding the world box, so some kept voxels
//!   lie outside it. Unbounded sides (±∞) are first clipped to the field's world bounds. A
//!   1e-6-voxel tolerance absorbs round-off, so a box drawn through voxel centres keeps them.
//!
//! So a world box equal to `world_of_index` of an index box keeps the same voxels. The box is
//! intersected with the field; a box that contains no voxel centre is an error that names both
//! boxes. The output keeps the voxel type, spacing and direction; its origin is the centre of
//! the first kept voxel. The copy is parallel over z-slabs, row by row.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use voxflow::data::{ScalarField, Voxel, Voxels};

use super::{check_output_dims, invalid, make_field, shift_origin, try_alloc, FilterError, Units};

/// Params of `filter.crop`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CropParams {
    /// Units of `min` and `max` (default world).
    pub units: Units,
    /// Lower corner (x, y, z), inclusive.
    pub min: [f64; 3],
    /// Upper corner (x, y, z), inclusive.
    pub max: [f64; 3],
}

impl Default for CropParams {
    /// A box that keeps everything.
    fn default() -> Self {
        CropParams {
            units: Units::World,
            min: [f64::MIN; 3],
            max: [f64::MAX; 3],
        }
    }
}

/// The index range `[lo, hi]` per axis that `params` keeps in `field`.
pub fn crop_range(
    field: &ScalarField,
    params: &CropParams,
) -> Result<([usize; 3], [usize; 3]), FilterError> {
    // Infinite bounds are fine (±∞ = unbounded); NaN is not.
    if params.min.iter().chain(&params.max).any(|v| v.is_nan()) {
        return Err(invalid(
            "min/max",
            format!(
                "box corners must be numbers, got {:?}..{:?}",
                params.min, params.max
            ),
        ));
    }
    if (0..3).any(|a| params.min[a] > params.max[a]) {
        return Err(invalid(
            "min/max",
            format!(
                "min must be ≤ max on every axis, got {:?}..{:?}",
                params.min, params.max
            ),
        ));
    }
    let d = field.dims();
    let (imin, imax) = match params.units {
        Units::Index => (params.min, params.max),
        Units::World => index_box_of_world(field, params.min, params.max),
    };
    let (mut lo, mut hi) = ([0usize; 3], [0usize; 3]);
    let mut empty = false;
    for a in 0..3 {
        let (umin, umax) = match params.units {
            Units::Index => (imin[a], imax[a]),
            Units::World => (imin[a] - 1e-6, imax[a] + 1e-6),
        };
        let first = umin.ceil().max(0.0);
        let last = umax.floor().min((d[a] - 1) as f64);
        if first.is_nan() || last.is_nan() || first > last {
            empty = true;
            continue;
        }
        lo[a] = first as usize;
        hi[a] = last as usize;
    }
    if empty {
        let (fmin, fmax) = match params.units {
            Units::Index => ([0.0; 3], d.map(|n| (n - 1) as f64)),
            Units::World => field.bounds(),
        };
        return Err(FilterError::EmptyCrop {
            units: match params.units {
                Units::Index => "index units",
                Units::World => "world units",
            },
            min: params.min,
            max: params.max,
            field_min: fmin,
            field_max: fmax,
        });
    }
    Ok((lo, hi))
}

/// The index-space box around the world box `[min, max]` (its eight corners through
/// `index_of_world`), after clipping unbounded sides to the field's world bounds (an infinite
/// corner would give ∞ − ∞ on a tilted grid). A box that misses the field comes out inverted
/// or off the grid on some axis, which the caller reports as empty.
fn index_box_of_world(field: &ScalarField, min: [f64; 3], max: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    let (fmin, fmax) = field.bounds();
    // A box wholly beside the field on some axis would be clipped to a sliver outside it:
    // inverted, so that it keeps nothing (never the border voxels).
    if (0..3).any(|a| max[a] < fmin[a] || min[a] > fmax[a]) {
        return ([1.0; 3], [0.0; 3]);
    }
    // One voxel of slack beyond the field keeps a clipped side off every voxel centre's
    // tolerance band.
    let pad = field.spacing().iter().fold(0.0f64, |m, &v| m.max(v.abs()));
    let clip = |v: f64, a: usize| v.clamp(fmin[a] - pad, fmax[a] + pad);
    let (cmin, cmax) = (
        [0, 1, 2].map(|a| clip(min[a], a)),
        [0, 1, 2].map(|a| clip(max[a], a)),
    );
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for c in 0..8 {
        let w = [0, 1, 2].map(|a| if c & (1 << a) != 0 { cmax[a] } else { cmin[a] });
        let ijk = field.index_of_world(w);
        for a in 0..3 {
            lo[a] = lo[a].min(ijk[a]);
            hi[a] = hi[a].max(ijk[a]);
        }
    }
    (lo, hi)
}

fn copy_box<T: Voxel>(
    v: &[T],
    dims: [usize; 3],
    lo: [usize; 3],
    od: [usize; 3],
) -> Result<Vec<T>, FilterError> {
    let n = check_output_dims(od)?;
    let mut out = try_alloc(n, v[0])?;
    let (nx, ny) = (dims[0], dims[1]);
    out.par_chunks_mut(od[0] * od[1])
        .enumerate()
        .for_each(|(k, slab)| {
            for (j, row) in slab.chunks_mut(od[0]).enumerate() {
                let src = lo[0] + nx * (lo[1] + j + ny * (lo[2] + k));
                row.copy_from_slice(&v[src..src + od[0]]);
            }
        });
    Ok(out)
}

/// Crops `field` to the voxels whose centres lie in the box of `params`.
pub fn crop(field: &ScalarField, params: &CropParams) -> Result<ScalarField, FilterError> {
    let (lo, hi) = crop_range(field, params)?;
    let od = [hi[0] - lo[0] + 1, hi[1] - lo[1] + 1, hi[2] - lo[2] + 1];
    let d = field.dims();
    let voxels = match field.voxels() {
        Voxels::U8(v) => Voxels::U8(copy_box(v, d, lo, od)?),
        Voxels::U16(v) => Voxels::U16(copy_box(v, d, lo, od)?),
        Voxels::I16(v) => Voxels::I16(copy_box(v, d, lo, od)?),
        Voxels::F32(v) => Voxels::F32(copy_box(v, d, lo, od)?),
    };
    let s = field.spacing();
    let shift = [
        lo[0] as f64 * s[0],
        lo[1] as f64 * s[1],
        lo[2] as f64 * s[2],
    ];
    make_field(field, od, s, shift_origin(field, shift), voxels)
}

#[cfg(test)]
mod tests {
    use super::super::testutil::*;
    use super::*;

    fn idx(min: [f64; 3], max: [f64; 3]) -> CropParams {
        CropParams {
            units: Units::Index,
            min,
            max,
        }
    }
    fn world(min: [f64; 3], max: [f64; 3]) -> CropParams {
        CropParams {
            units: Units::World,
            min,
            max,
        }
    }

    /// Reference: test every voxel centre against the box, collect in order (shared with the
    /// benchmark).
    fn reference(f: &ScalarField, p: &CropParams) -> Vec<f64> {
        super::super::reference::crop_values(f, p)
    }

    #[test]
    fn index_crop_matches_reference_and_moves_the_origin() {
        let f = random_u16([9, 7, 5], 41);
        let p = idx([2.0, 1.0, 0.0], [6.0, 5.0, 3.0]);
        let out = crop(&f, &p).unwrap();
        assert_eq!(out.dims(), [5, 5, 4]);
        assert_eq!(out.voxel_type(), f.voxel_type());
        assert_eq!(values(&out), reference(&f, &p));
        assert_eq!(out.origin(), f.world_of_index([2.0, 1.0, 0.0]));
        assert_eq!(out.spacing(), f.spacing());
        // Non-integer bounds and boxes sticking out of the field.
        let p = idx([-3.5, 0.5, 2.2], [100.0, 3.9, 4.0]);
        let out = crop(&f, &p).unwrap();
        assert_eq!(out.dims(), [9, 3, 2]);
        assert_eq!(values(&out), reference(&f, &p));
    }

    #[test]
    fn world_and_index_boxes_agree() {
        let f = random_f32([10, 8, 6], [0.3, 0.7, 1.1], [-1.0, 2.0, 0.1], 42);
        for (lo, hi) in [
            ([1.0, 2.0, 0.0], [7.0, 7.0, 4.0]),
            ([0.0, 0.0, 5.0], [9.0, 7.0, 5.0]),
            ([4.0; 3], [4.0; 3]),
        ] {
            let a = crop(&f, &idx(lo, hi)).unwrap();
            let b = crop(&f, &world(f.world_of_index(lo), f.world_of_index(hi))).unwrap();
            assert_eq!(a, b);
            // A world box between voxel centres keeps the centres inside it.
            let wlo = f.world_of_index(lo.map(|x| x - 0.4));
            let whi = f.world_of_index(hi.map(|x| x + 0.4));
            let c = crop(&f, &world(wlo, whi)).unwrap();
            assert_eq!(a, c);
            assert_eq!(values(&c), reference(&f, &world(wlo, whi)));
        }
        // The default keeps everything.
        assert_eq!(crop(&f, &CropParams::default()).unwrap(), f);
    }

    /// Grids whose axes run along the world axes in another order or sign (NIfTI's x toward
    /// −x, a permuted NRRD): a world box keeps exactly the voxels whose world centres lie in it
    /// (the reference tests every centre), unbounded sides included; a tilted grid keeps the
    /// smallest index box holding those voxels and more.
    #[test]
    fn world_boxes_on_flipped_permuted_and_tilted_grids() {
        let flip = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
        // i → −z, j → +x, k → −y.
        let perm = [[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]];
        let mut rng = Rng(7);
        for dir in [flip, perm] {
            let f =
                random_f32([9, 7, 6], [0.5, 1.0, 1.5], [3.0, -2.0, 1.0], 43).with_direction(dir);
            let (fmin, fmax) = f.bounds();
            for n in 0..40 {
                let mut p = world([0.0; 3], [0.0; 3]);
                for a in 0..3 {
                    let r = |rng: &mut Rng| {
                        let t = (rng.next_u64() % 1000) as f64 / 1000.0;
                        fmin[a] - 1.0 + t * (fmax[a] - fmin[a] + 2.0)
                    };
                    let (x, y) = (r(&mut rng), r(&mut rng));
                    p.min[a] = x.min(y);
                    p.max[a] = x.max(y);
                }
                if n % 4 == 0 {
                    p.min[n % 3] = f64::NEG_INFINITY;
                    p.max[(n + 1) % 3] = f64::INFINITY;
                }
                let want = reference(&f, &p);
                match crop(&f, &p) {
                    Ok(out) => assert_eq!(values(&out), want, "{dir:?} {p:?}"),
                    Err(e) => assert!(want.is_empty(), "{p:?}: {e}"),
                }
            }
        }
        // The example of the bug report: x flipped, a box on the negative side of x.
        let f = random_f32([40, 4, 4], [1.0; 3], [0.0; 3], 44).with_direction(flip);
        let out = crop(
            &f,
            &world([-30.0, f64::MIN, f64::MIN], [-10.0, f64::MAX, f64::MAX]),
        );
        assert_eq!(out.unwrap().dims(), [21, 4, 4]);
        // Tilted 30° about z: every voxel whose centre lies in the box is kept.
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let tilt = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
        let f = random_f32([12, 10, 3], [1.0; 3], [0.0; 3], 45).with_direction(tilt);
        let p = world([2.0, 3.0, f64::MIN], [6.0, 8.0, f64::MAX]);
        let out = crop(&f, &p).unwrap();
        let (lo, hi) = crop_range(&f, &p).unwrap();
        let d = f.dims();
        for k in 0..d[2] {
            for j in 0..d[1] {
                for i in 0..d[0] {
                    let w = f.world_of_index([i as f64, j as f64, k as f64]);
                    let inside = (0..2).all(|a| w[a] >= p.min[a] && w[a] <= p.max[a]);
                    let kept = (0..3).all(|a| (lo[a]..=hi[a]).contains(&[i, j, k][a]));
                    assert!(!inside || kept, "voxel {i} {j} {k} at {w:?}");
                }
            }
        }
        assert!(out.len() < f.len());
    }

    #[test]
    fn empty_and_bad_boxes_are_clear_errors() {
        let f = random_u16([4, 4, 4], 43);
        let e = crop(&f, &idx([5.0, 0.0, 0.0], [9.0, 3.0, 3.0])).unwrap_err();
        assert!(matches!(e, FilterError::EmptyCrop { .. }));
        assert!(
            e.to_string().contains("does not contain any voxel centre"),
            "{e}"
        );
        let e = crop(&f, &idx([1.2, 0.0, 0.0], [1.8, 3.0, 3.0])).unwrap_err();
        assert!(matches!(e, FilterError::EmptyCrop { .. }));
        let e = crop(&f, &world([-100.0; 3], [-50.0; 3])).unwrap_err();
        assert!(e.to_string().contains("world units"), "{e}");
        assert!(crop(&f, &idx([2.0, 0.0, 0.0], [1.0, 3.0, 3.0])).is_err());
        assert!(crop(&f, &idx([f64::NAN, 0.0, 0.0], [1.0, 3.0, 3.0])).is_err());
        assert!(crop(&f, &world([f64::NEG_INFINITY; 3], [f64::INFINITY; 3])).is_ok());
    }

    #[test]
    fn direction_is_kept_and_applied_to_the_origin() {
        // Grid axes rotated 90° about z: i → +y, j → −x.
        let rot = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
        let f = random_u16([6, 5, 4], 44).with_direction(rot);
        let out = crop(&f, &idx([2.0, 1.0, 0.0], [5.0, 4.0, 3.0])).unwrap();
        let (o, s) = (f.origin(), f.spacing());
        assert_eq!(out.direction(), rot);
        assert_eq!(out.origin(), [o[0] - 1.0 * s[1], o[1] + 2.0 * s[0], o[2]]);
    }

    #[test]
    fn thread_count_does_not_change_output() {
        let f = random_u16([31, 17, 12], 45);
        assert_thread_invariant(|| crop(&f, &idx([3.0, 2.0, 1.0], [29.0, 11.0, 10.0])).unwrap());
    }

    #[test]
    fn params_round_trip_through_ron() {
        let p = idx([1.0, 2.0, 3.0], [4.0, 5.0, 6.0]);
        assert_eq!(
            ron::from_str::<CropParams>(&ron::to_string(&p).unwrap()).unwrap(),
            p
        );
        let q: CropParams =
            ron::from_str("(units: Index, min: (0, 0, 0), max: (9, 9, 9))").unwrap();
        assert_eq!(q.max, [9.0; 3]);
        assert!(ron::from_str::<CropParams>("(lo: (0, 0, 0))").is_err());
    }
}
