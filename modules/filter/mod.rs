//! Filters on scalar fields (`filter.*`): the pure kernels, their params and their tests.
//!
//! Every kernel is a pure function `fn(&ScalarField, &Params) -> Result<ScalarField, FilterError>`
//! (two fields for `combine`; `threshold` also returns what it counted). Kernels validate their params (they come from a project file),
//! run in parallel with rayon and are deterministic: each output voxel is computed by the same
//! sequence of floating-point operations whatever the thread count. The node wrappers live
//! elsewhere; this module holds no graph or GPU code.
//!
//! Geometry follows `ScalarField`: voxel centres at `origin + ijk·spacing`, the domain is the box
//! of voxel centres. Where a filter moves the first voxel (crop, single-voxel resample), the new
//! origin is shifted along the grid axes through the field's `direction`, so oblique volumes keep
//! their true world placement; for the usual identity direction this is plain `origin + Δ·spacing`.
//! Every output keeps the input's `direction`.
//!
//! Shared here (used by all eight filters): the error type, [`OutputType`], the output-size cap,
//! and small parallel helpers to allocate and convert voxel buffers without panicking.

pub mod bench;
pub mod combine;
pub mod crop;
pub mod gradient;
pub mod median;
pub mod nodes;
pub mod reference;
pub mod resample;
pub mod smooth;
pub mod threshold;
pub mod window;

pub use combine::{combine, CombineParams};
pub use crop::{crop, CropParams};
pub use gradient::{gradient_magnitude, GradientParams};
pub use median::{median, median_counted, MedianParams, MAX_MEDIAN_RADIUS};
pub use resample::{resample, Interpolation, ResampleParams, ResampleTarget};
pub use smooth::{gaussian_kernel, smooth, Border, SmoothParams};
pub use threshold::{threshold, ThresholdParams};
pub use window::{window, InputRange, OutputRange, WindowMode, WindowParams};

use rayon::prelude::*;
use voxflow::data::{FieldError, ScalarField, Voxel, VoxelType, Voxels};

/// The largest output a filter will allocate, in voxels (2³¹ ≈ 2.1 G voxels, 8 GiB as f32).
/// A param that asks for more (a typo in a project file, a spacing of 1e-9) is an error, not an
/// out-of-memory abort.
pub const MAX_OUTPUT_VOXELS: usize = 1 << 31;

/// Errors of the filter kernels. Messages name the param and say what was expected.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FilterError {
    /// A param value is out of its domain (NaN, negative σ, zero dims, min > max, …).
    #[error("invalid parameter `{param}`: {reason}")]
    InvalidParam { param: &'static str, reason: String },
    /// The requested output would exceed [`MAX_OUTPUT_VOXELS`] or overflow `usize`.
    #[error("output of {dims:?} voxels is too large (limit {limit} voxels)")]
    TooLarge { dims: [f64; 3], limit: usize },
    /// A crop box that shares no voxel centre with the field.
    #[error(
        "crop box {min:?}..{max:?} ({units}) does not contain any voxel centre of the field, \
         whose voxel centres span {field_min:?}..{field_max:?} ({units})"
    )]
    EmptyCrop {
        units: &'static str,
        min: [f64; 3],
        max: [f64; 3],
        field_min: [f64; 3],
        field_max: [f64; 3],
    },
    /// Two fields that must share a grid do not.
    #[error("the two fields are not on the same grid: {0}")]
    GridMismatch(String),
    /// The allocator refused the output buffer.
    #[error("cannot allocate {bytes} bytes for the filter output")]
    OutOfMemory { bytes: usize },
    /// Building the output field failed (should not happen for valid inputs).
    #[error(transparent)]
    Field(#[from] FieldError),
}

pub(crate) fn invalid(param: &'static str, reason: impl Into<String>) -> FilterError {
    FilterError::InvalidParam {
        param,
        reason: reason.into(),
    }
}

/// Units of a length or box param.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
pub enum Units {
    /// World units (the field's spacing/origin units, e.g. mm).
    #[default]
    World,
    /// Voxel units (indices along the grid axes).
    Index,
}

/// Voxel type of a filter's output.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
pub enum OutputType {
    /// 32-bit float (the default of smooth, resample, gradient and combine: no rounding).
    #[default]
    F32,
    /// Keep the input's stored type (rounded and saturated to its range).
    SameAsInput,
    U8,
    U16,
    I16,
}

impl OutputType {
    /// The concrete type for an input of type `input`.
    pub fn resolve(self, input: VoxelType) -> VoxelType {
        match self {
            OutputType::F32 => VoxelType::F32,
            OutputType::SameAsInput => input,
            OutputType::U8 => VoxelType::U8,
            OutputType::U16 => VoxelType::U16,
            OutputType::I16 => VoxelType::I16,
        }
    }
}

/// Checks output dims against overflow and [`MAX_OUTPUT_VOXELS`]; returns the voxel count.
pub(crate) fn check_output_dims(dims: [usize; 3]) -> Result<usize, FilterError> {
    let too_large = || FilterError::TooLarge {
        dims: dims.map(|d| d as f64),
        limit: MAX_OUTPUT_VOXELS,
    };
    if dims.contains(&0) {
        return Err(FieldError::EmptyDims(dims).into());
    }
    match voxflow::data::checked_voxel_count(dims) {
        Some(n) if n <= MAX_OUTPUT_VOXELS => Ok(n),
        _ => Err(too_large()),
    }
}

/// `vec![value; n]` that reports allocation failure instead of aborting. Filled in parallel:
/// first-touch page faults of a large buffer otherwise cost as much as a light kernel.
pub(crate) fn try_alloc<T: Copy + Send + Sync>(n: usize, value: T) -> Result<Vec<T>, FilterError> {
    let mut v = Vec::new();
    v.try_reserve_exact(n)
        .map_err(|_| FilterError::OutOfMemory {
            bytes: n.saturating_mul(std::mem::size_of::<T>()),
        })?;
    v.par_extend(rayon::iter::repeat_n(value, n));
    Ok(v)
}

const CHUNK: usize = 1 << 14;

thread_local! {
    /// Finite values that [`fill`] saturated, on this thread, since [`count_clipped`] began.
    static CLIPPED: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// Runs `f` (a kernel) and counts the finite values its output conversions saturated
/// ([`build_voxels`], [`f32_into_voxels`] to an integer type: beyond its range; to f32: beyond
/// f32's, to ±Inf). Conversions run on the calling thread, as every kernel's final one does,
/// so that a node can say how many voxels were clipped (review 34: a gradient magnitude into
/// u8 was 255 in every voxel, and an f32 sum near 3e38 −Inf, with nothing said).
pub(crate) fn count_clipped<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = CLIPPED.with(|c| c.replace(0));
    let r = f();
    (r, CLIPPED.with(|c| c.replace(before)))
}

fn fill<U: Voxel>(n: usize, f: &(impl Fn(usize) -> f64 + Sync)) -> Result<Vec<U>, FilterError> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let mut out = try_alloc(n, U::from_f64(0.0))?;
    let clipped = AtomicUsize::new(0);
    let int = U::TYPE != VoxelType::F32;
    out.par_chunks_mut(CHUNK).enumerate().for_each(|(c, ch)| {
        let base = c * CHUNK;
        let mut k_clipped = 0;
        for (k, o) in ch.iter_mut().enumerate() {
            let v = f(base + k);
            *o = U::from_f64(v);
            // Saturated: an integer more than its rounding away, or an f32 overflowed.
            let r = o.to_f64();
            k_clipped +=
                (v.is_finite() && (r.is_infinite() || (int && (r - v).abs() > 0.5))) as usize;
        }
        if k_clipped > 0 {
            clipped.fetch_add(k_clipped, Ordering::Relaxed);
        }
    });
    let n = clipped.into_inner();
    CLIPPED.with(|c| c.set(c.get() + n));
    Ok(out)
}

/// Builds `n` voxels of type `ty` from `f(index)` in parallel, rounding and saturating
/// (NaN → 0 for integer types) as [`Voxel::from_f64`] does.
pub(crate) fn build_voxels(
    n: usize,
    ty: VoxelType,
    f: impl Fn(usize) -> f64 + Sync,
) -> Result<Voxels, FilterError> {
    Ok(match ty {
        VoxelType::U8 => Voxels::U8(fill(n, &f)?),
        VoxelType::U16 => Voxels::U16(fill(n, &f)?),
        VoxelType::I16 => Voxels::I16(fill(n, &f)?),
        VoxelType::F32 => Voxels::F32(fill(n, &f)?),
    })
}

/// Wraps an f32 result as `ty` (moved when `ty` is f32, else converted with saturation).
pub(crate) fn f32_into_voxels(data: Vec<f32>, ty: VoxelType) -> Result<Voxels, FilterError> {
    if ty == VoxelType::F32 {
        return Ok(Voxels::F32(data));
    }
    build_voxels(data.len(), ty, |i| data[i] as f64)
}

/// `origin + direction · delta`, with `delta` a shift along the grid axes in world units
/// (`direction` columns are the world directions of the i, j, k axes).
pub(crate) fn shift_origin(field: &ScalarField, delta: [f64; 3]) -> [f64; 3] {
    let d = field.direction();
    let o = field.origin();
    let mut out = o;
    for (r, out_r) in out.iter_mut().enumerate() {
        *out_r = o[r] + d[r][0] * delta[0] + d[r][1] * delta[1] + d[r][2] * delta[2];
    }
    out
}

/// A new field with `like`'s direction, length unit and frame (every filter builds its output
/// here, so a µm field stays µm through a chain of filters and is saved as µm).
pub(crate) fn make_field(
    like: &ScalarField,
    dims: [usize; 3],
    spacing: [f64; 3],
    origin: [f64; 3],
    voxels: Voxels,
) -> Result<ScalarField, FilterError> {
    Ok(ScalarField::new(dims, spacing, origin, voxels)?
        .with_direction(like.direction())
        .with_world_meta(like.world_meta()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use voxflow::data::{LengthUnit, WorldMeta, WorldSpace};

    #[test]
    fn every_filter_keeps_the_inputs_unit_and_frame() {
        let w = WorldMeta {
            unit: Some(LengthUnit::Micrometer),
            space: Some(WorldSpace::Scanner),
        };
        let f = testutil::random_u16([6, 5, 4], 7).with_world_meta(w);
        let outs = [
            crop(&f, &CropParams::default()).unwrap(),
            smooth(&f, &SmoothParams::default()).unwrap(),
            window(&f, &WindowParams::default()).unwrap(),
            resample(&f, &ResampleParams::default()).unwrap(),
            combine(&f, &f, &CombineParams::default()).unwrap(),
            gradient_magnitude(&f, &GradientParams::default()).unwrap(),
            median(&f, &MedianParams::default()).unwrap(),
            threshold(&f, &ThresholdParams::default()).unwrap().field,
        ];
        for o in &outs {
            assert_eq!(o.world_meta(), w);
        }
    }
}

/// Small shared test utilities: a deterministic RNG and field builders.
#[cfg(test)]
pub(crate) mod testutil {
    use voxflow::data::{ScalarField, Voxels};

    /// SplitMix64: deterministic, dependency-free.
    pub struct Rng(pub u64);
    impl Rng {
        pub fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        /// Uniform in [0, 1).
        pub fn f64(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    pub fn random_f32(
        dims: [usize; 3],
        spacing: [f64; 3],
        origin: [f64; 3],
        seed: u64,
    ) -> ScalarField {
        let mut r = Rng(seed);
        let n = dims[0] * dims[1] * dims[2];
        let v = (0..n).map(|_| (r.f64() * 200.0 - 100.0) as f32).collect();
        ScalarField::new(dims, spacing, origin, Voxels::F32(v)).unwrap()
    }

    pub fn random_u16(dims: [usize; 3], seed: u64) -> ScalarField {
        let mut r = Rng(seed);
        let n = dims[0] * dims[1] * dims[2];
        let v = (0..n).map(|_| (r.next_u64() % 4096) as u16).collect();
        ScalarField::new(dims, [1.0, 0.8, 1.5], [2.0, -1.0, 0.5], Voxels::U16(v)).unwrap()
    }

    /// All voxels as f64.
    pub fn values(f: &ScalarField) -> Vec<f64> {
        (0..f.len()).map(|i| f.voxels().get_f64(i)).collect()
    }

    /// Runs `op` on a 1-thread and on a 3-thread pool; the outputs must be bit-identical.
    pub fn assert_thread_invariant<R: PartialEq + std::fmt::Debug + Send>(
        op: impl Fn() -> R + Sync,
    ) {
        let p1 = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let p3 = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        let a = p1.install(&op);
        let b = p3.install(&op);
        assert!(a == b, "output differs between 1 and 3 threads");
    }
}
