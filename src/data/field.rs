//! `ScalarField`: a scalar function sampled on a uniform (possibly anisotropic) grid.
//!
//! Voxels are kept in the type they were stored in (u8/u16/i16/f32): a 2 GiB u16 CT is not
//! silently widened to 4 GiB of f32. Kernels that want speed dispatch on [`Voxels`] and run
//! generically over [`Voxel`]; everything else uses [`ScalarField::value`] (f64).
//!
//! Geometry: voxel `(i, j, k)` (x fastest in memory) sits at world position
//! `origin + (i·sx, j·sy, k·sz)`. The field's domain is the box spanned by the voxel centres,
//! `[origin, origin + (dims − 1)·spacing]`; trilinear reconstruction is defined inside it.
//! `direction` holds the grid's orientation (`direction[row][col]`, column c = world direction
//! of grid axis c) as read from a file, and it is honoured everywhere: voxel `(i, j, k)` sits at
//! `origin + D·(i·sx, j·sy, k·sz)`, so flipped or oblique scans are placed in world space as
//! their files say (slices, height fields and isosurfaces all go through these mappings).

use std::sync::OnceLock;

/// The type a field's voxels are stored in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum VoxelType {
    U8,
    U16,
    I16,
    F32,
}

impl VoxelType {
    /// Bytes per voxel.
    pub fn size(self) -> usize {
        match self {
            VoxelType::U8 => 1,
            VoxelType::U16 | VoxelType::I16 => 2,
            VoxelType::F32 => 4,
        }
    }
    /// Lower-case name as used in params and `voxflow info` (`u8`, `u16`, `i16`, `f32`).
    pub fn name(self) -> &'static str {
        match self {
            VoxelType::U8 => "u8",
            VoxelType::U16 => "u16",
            VoxelType::I16 => "i16",
            VoxelType::F32 => "f32",
        }
    }
}

/// A voxel value type kernels can be generic over.
pub trait Voxel: Copy + Send + Sync + PartialOrd + 'static {
    const TYPE: VoxelType;
    fn to_f32(self) -> f32;
    fn to_f64(self) -> f64;
    /// Converts with rounding and saturation (NaN becomes 0 for integer types).
    fn from_f64(v: f64) -> Self;
    /// `self.to_f32() − other.to_f32()`, the same value (integer types subtract exactly in
    /// `i32` and convert once).
    #[inline(always)]
    fn diff_f32(self, other: Self) -> f32 {
        self.to_f32() - other.to_f32()
    }
}

macro_rules! impl_voxel_int {
    ($t:ty, $vt:expr) => {
        impl Voxel for $t {
            const TYPE: VoxelType = $vt;
            #[inline(always)]
            fn to_f32(self) -> f32 {
                self as f32
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn from_f64(v: f64) -> Self {
                // `as` saturates and maps NaN to 0.
                v.round() as $t
            }
            #[inline(always)]
            fn diff_f32(self, other: Self) -> f32 {
                // |difference| < 2¹⁷: exact in i32 and in f32, like both conversions.
                (self as i32 - other as i32) as f32
            }
        }
    };
}
impl_voxel_int!(u8, VoxelType::U8);
impl_voxel_int!(u16, VoxelType::U16);
impl_voxel_int!(i16, VoxelType::I16);

impl Voxel for f32 {
    const TYPE: VoxelType = VoxelType::F32;
    #[inline(always)]
    fn to_f32(self) -> f32 {
        self
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self as f64
    }
    #[inline(always)]
    fn from_f64(v: f64) -> Self {
        v as f32
    }
}

/// Voxel storage in the stored type, x fastest, then y, then z.
#[derive(Clone, Debug, PartialEq)]
pub enum Voxels {
    U8(Vec<u8>),
    U16(Vec<u16>),
    I16(Vec<i16>),
    F32(Vec<f32>),
}

/// Runs `$body` with `$v` bound to the typed slice of a [`Voxels`] value, so a generic kernel
/// is monomorphised for each stored type: `with_voxels!(field.voxels(), v => kernel(v, dims))`.
#[macro_export]
macro_rules! with_voxels {
    ($voxels:expr, $v:ident => $body:expr) => {
        match $voxels {
            $crate::data::Voxels::U8($v) => $body,
            $crate::data::Voxels::U16($v) => $body,
            $crate::data::Voxels::I16($v) => $body,
            $crate::data::Voxels::F32($v) => $body,
        }
    };
}

impl Voxels {
    pub fn len(&self) -> usize {
        with_voxels!(self, v => v.len())
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn voxel_type(&self) -> VoxelType {
        match self {
            Voxels::U8(_) => VoxelType::U8,
            Voxels::U16(_) => VoxelType::U16,
            Voxels::I16(_) => VoxelType::I16,
            Voxels::F32(_) => VoxelType::F32,
        }
    }
    #[inline]
    pub fn get_f64(&self, idx: usize) -> f64 {
        with_voxels!(self, v => v[idx].to_f64())
    }
    /// Raw little-endian bytes (for GPU upload and writers).
    pub fn as_bytes(&self) -> &[u8] {
        with_voxels!(self, v => bytemuck::cast_slice(v.as_slice()))
    }
}

/// Errors building a field from parts.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FieldError {
    #[error("dims must be at least 1×1×1, got {0:?}")]
    EmptyDims([usize; 3]),
    #[error("dims {dims:?} hold {expected} voxels but {got} were given")]
    LengthMismatch {
        dims: [usize; 3],
        expected: usize,
        got: usize,
    },
    #[error("dims {0:?} overflow the address space")]
    Overflow([usize; 3]),
    #[error("cannot allocate {bytes} bytes for {dims:?} voxels (out of memory)")]
    OutOfMemory { dims: [usize; 3], bytes: usize },
    #[error("spacing must be finite and > 0, got {0:?}")]
    BadSpacing([f64; 3]),
    #[error("origin must be finite, got {0:?}")]
    BadOrigin([f64; 3]),
    #[error("orientation matrix {0:?} is not finite and invertible")]
    BadDirection([[f64; 3]; 3]),
}

/// Summary statistics over the finite voxels of a field.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FieldStats {
    pub min: f64,
    pub max: f64,
    pub mean: f64,
    /// Number of NaN or ±Inf voxels (always 0 for integer types).
    pub non_finite: usize,
}

/// A uniform-grid scalar field. Immutable once built; share it with `Arc`.
#[derive(Debug)]
pub struct ScalarField {
    dims: [usize; 3],
    spacing: [f64; 3],
    origin: [f64; 3],
    direction: [[f64; 3]; 3],
    /// Inverse of `direction` (world → grid axes).
    inv_direction: [[f64; 3]; 3],
    voxels: Voxels,
    stats: OnceLock<FieldStats>,
    /// Unit and frame of the world coordinates, as the file said (see `data::units`).
    world: super::WorldMeta,
}

/// Determinant of a 3×3 matrix (rows of `m`), by cofactors along the first row.
pub fn det3(m: &[[f64; 3]; 3]) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

/// Inverse of a 3×3 matrix, `None` when singular or not finite.
pub fn invert3(m: [[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let det = det3(&m);
    if !det.is_finite() || det.abs() < 1e-12 {
        return None;
    }
    let c =
        |r0: usize, c0: usize, r1: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
    let inv = [
        [
            c(1, 1, 2, 2) / det,
            -c(0, 1, 2, 2) / det,
            c(0, 1, 1, 2) / det,
        ],
        [
            -c(1, 0, 2, 2) / det,
            c(0, 0, 2, 2) / det,
            -c(0, 0, 1, 2) / det,
        ],
        [
            c(1, 0, 2, 1) / det,
            -c(0, 0, 2, 1) / det,
            c(0, 0, 1, 1) / det,
        ],
    ];
    inv.iter().flatten().all(|v| v.is_finite()).then_some(inv)
}

fn mat_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

impl Clone for ScalarField {
    fn clone(&self) -> Self {
        ScalarField {
            dims: self.dims,
            spacing: self.spacing,
            origin: self.origin,
            direction: self.direction,
            inv_direction: self.inv_direction,
            voxels: self.voxels.clone(),
            stats: self.stats.clone(),
            world: self.world,
        }
    }
}

impl PartialEq for ScalarField {
    fn eq(&self, o: &Self) -> bool {
        self.dims == o.dims
            && self.spacing == o.spacing
            && self.origin == o.origin
            && self.direction == o.direction
            && self.voxels == o.voxels
    }
}

/// Identity orientation.
pub const IDENTITY3: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// `dims[0]·dims[1]·dims[2]`, or `None` on overflow.
pub fn checked_voxel_count(dims: [usize; 3]) -> Option<usize> {
    dims[0].checked_mul(dims[1])?.checked_mul(dims[2])
}

impl ScalarField {
    /// Builds a field, checking that the voxel count matches `dims` and the geometry is sane.
    pub fn new(
        dims: [usize; 3],
        spacing: [f64; 3],
        origin: [f64; 3],
        voxels: Voxels,
    ) -> Result<Self, FieldError> {
        if dims.contains(&0) {
            return Err(FieldError::EmptyDims(dims));
        }
        let expected = checked_voxel_count(dims).ok_or(FieldError::Overflow(dims))?;
        if voxels.len() != expected {
            return Err(FieldError::LengthMismatch {
                dims,
                expected,
                got: voxels.len(),
            });
        }
        if spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
            return Err(FieldError::BadSpacing(spacing));
        }
        if origin.iter().any(|o| !o.is_finite()) {
            return Err(FieldError::BadOrigin(origin));
        }
        Ok(ScalarField {
            dims,
            spacing,
            origin,
            direction: IDENTITY3,
            inv_direction: IDENTITY3,
            voxels,
            stats: OnceLock::new(),
            world: super::WorldMeta::default(),
        })
    }

    /// Samples `f(x, y, z)` (world coordinates) at every voxel centre into the given type.
    pub fn from_fn<T: Voxel>(
        dims: [usize; 3],
        spacing: [f64; 3],
        origin: [f64; 3],
        f: impl Fn([f64; 3]) -> f64 + Sync,
    ) -> Result<Self, FieldError> {
        use rayon::prelude::*;
        if dims.contains(&0) {
            return Err(FieldError::EmptyDims(dims));
        }
        let n = checked_voxel_count(dims).ok_or(FieldError::Overflow(dims))?;
        let plane = dims[0] * dims[1];
        // (Fallible: dims from a project may ask for more than the machine has, and an
        // infallible allocation would abort the process.)
        let mut data: Vec<T> = Vec::new();
        data.try_reserve_exact(n)
            .map_err(|_| FieldError::OutOfMemory {
                dims,
                bytes: n.saturating_mul(std::mem::size_of::<T>()),
            })?;
        data.resize(n, T::from_f64(0.0));
        data.par_chunks_mut(plane).enumerate().for_each(|(k, sl)| {
            let z = origin[2] + k as f64 * spacing[2];
            for j in 0..dims[1] {
                let y = origin[1] + j as f64 * spacing[1];
                for i in 0..dims[0] {
                    let x = origin[0] + i as f64 * spacing[0];
                    sl[j * dims[0] + i] = T::from_f64(f([x, y, z]));
                }
            }
        });
        let voxels = match T::TYPE {
            // The match is on a constant; each arm converts the generic Vec into the enum.
            VoxelType::U8 => Voxels::U8(cast_vec(data)),
            VoxelType::U16 => Voxels::U16(cast_vec(data)),
            VoxelType::I16 => Voxels::I16(cast_vec(data)),
            VoxelType::F32 => Voxels::F32(cast_vec(data)),
        };
        Self::new(dims, spacing, origin, voxels)
    }

    /// Sets the orientation matrix (column c: world direction of grid axis c), checking that
    /// it is finite and invertible.
    pub fn try_with_direction(mut self, direction: [[f64; 3]; 3]) -> Result<Self, FieldError> {
        let inv = invert3(direction).ok_or(FieldError::BadDirection(direction))?;
        self.direction = direction;
        self.inv_direction = inv;
        Ok(self)
    }

    /// Sets an orientation already known to be valid (copied from another field). A singular
    /// matrix leaves the identity in place; use [`Self::try_with_direction`] for file input.
    pub fn with_direction(self, direction: [[f64; 3]; 3]) -> Self {
        match invert3(direction) {
            Some(inv) => ScalarField {
                direction,
                inv_direction: inv,
                ..self
            },
            None => self,
        }
    }

    /// Sets the unit and frame of the world coordinates (readers; filters copy their input's).
    pub fn with_world_meta(self, world: super::WorldMeta) -> Self {
        ScalarField { world, ..self }
    }
    /// The unit and frame of the world coordinates (not part of `==`).
    pub fn world_meta(&self) -> super::WorldMeta {
        self.world
    }

    /// True when the grid axes are the world axes (identity orientation).
    pub fn is_axis_aligned(&self) -> bool {
        self.direction == IDENTITY3
    }
    /// Inverse of the orientation matrix.
    pub fn inv_direction(&self) -> [[f64; 3]; 3] {
        self.inv_direction
    }

    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }
    pub fn spacing(&self) -> [f64; 3] {
        self.spacing
    }
    pub fn origin(&self) -> [f64; 3] {
        self.origin
    }
    pub fn direction(&self) -> [[f64; 3]; 3] {
        self.direction
    }
    pub fn voxels(&self) -> &Voxels {
        &self.voxels
    }
    pub fn voxel_type(&self) -> VoxelType {
        self.voxels.voxel_type()
    }
    pub fn len(&self) -> usize {
        self.voxels.len()
    }
    pub fn is_empty(&self) -> bool {
        self.voxels.is_empty()
    }
    /// Linear index of voxel `(i, j, k)`.
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }
    /// Value of voxel `(i, j, k)` as f64. Panics when out of range (a programming error).
    #[inline]
    pub fn value(&self, i: usize, j: usize, k: usize) -> f64 {
        self.voxels.get_f64(self.index(i, j, k))
    }
    /// World position of continuous index `(i, j, k)`: `origin + D·(ijk ⊙ spacing)`.
    pub fn world_of_index(&self, ijk: [f64; 3]) -> [f64; 3] {
        let local = [0, 1, 2].map(|a| ijk[a] * self.spacing[a]);
        let d = mat_vec(&self.direction, local);
        [0, 1, 2].map(|a| self.origin[a] + d[a])
    }
    /// Continuous index coordinates of a world position (inverse of `world_of_index`).
    pub fn index_of_world(&self, p: [f64; 3]) -> [f64; 3] {
        let local = mat_vec(
            &self.inv_direction,
            [0, 1, 2].map(|a| p[a] - self.origin[a]),
        );
        [0, 1, 2].map(|a| local[a] / self.spacing[a])
    }
    /// World-space axis-aligned box `(min, max)` around the voxel centres (for an oriented
    /// grid, the box around its eight corner voxels).
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let hi = self.dims.map(|d| (d - 1) as f64);
        let mut lo_w = [f64::INFINITY; 3];
        let mut hi_w = [f64::NEG_INFINITY; 3];
        for c in 0..8 {
            let ijk = [0, 1, 2].map(|a| if c & (1 << a) != 0 { hi[a] } else { 0.0 });
            let w = self.world_of_index(ijk);
            for a in 0..3 {
                lo_w[a] = lo_w[a].min(w[a]);
                hi_w[a] = hi_w[a].max(w[a]);
            }
        }
        (lo_w, hi_w)
    }

    /// Trilinear reconstruction at a world position, or `None` outside the domain.
    /// The reference every GPU sampler is compared with (f64 throughout).
    pub fn sample_trilinear(&self, p: [f64; 3]) -> Option<f64> {
        let u = self.index_of_world(p);
        self.sample_index(u)
    }

    /// Trilinear reconstruction at continuous index coordinates, or `None` outside
    /// `[0, dims − 1]` (a tolerance of 1e-9 voxel absorbs round-off at the faces).
    ///
    /// Non-finite voxels: a neighbour whose weight is exactly 0 contributes nothing (so a
    /// sample on a voxel centre, face or edge reads only the voxels it touches). Among the
    /// neighbours with a non-zero weight, any NaN gives NaN; otherwise +Inf gives +Inf and
    /// −Inf gives −Inf, and both together give NaN (IEEE addition of the weighted terms).
    /// The GPU's `trilinear` (`shaders/trilinear.wgsl`) follows the same rule.
    pub fn sample_index(&self, u: [f64; 3]) -> Option<f64> {
        const EPS: f64 = 1e-9;
        let mut base = [0usize; 3];
        let mut frac = [0f64; 3];
        for a in 0..3 {
            let hi = (self.dims[a] - 1) as f64;
            if !(u[a] >= -EPS && u[a] <= hi + EPS) {
                return None;
            }
            let x = u[a].clamp(0.0, hi);
            let b = (x.floor() as usize).min(self.dims[a].saturating_sub(2));
            base[a] = b;
            frac[a] = if self.dims[a] == 1 { 0.0 } else { x - b as f64 };
        }
        let step = |a: usize| usize::from(self.dims[a] > 1);
        let (sx, sy, sz) = (step(0), step(1), step(2));
        let v = |di: usize, dj: usize, dk: usize| {
            self.value(base[0] + di * sx, base[1] + dj * sy, base[2] + dk * sz)
        };
        let (fx, fy, fz) = (frac[0], frac[1], frac[2]);
        let c00 = lerp0(v(0, 0, 0), v(1, 0, 0), fx);
        let c10 = lerp0(v(0, 1, 0), v(1, 1, 0), fx);
        let c01 = lerp0(v(0, 0, 1), v(1, 0, 1), fx);
        let c11 = lerp0(v(0, 1, 1), v(1, 1, 1), fx);
        let c0 = lerp0(c00, c10, fy);
        let c1 = lerp0(c01, c11, fy);
        Some(lerp0(c0, c1, fz))
    }

    /// Min, max and mean over finite voxels (computed once, in parallel, then cached).
    pub fn stats(&self) -> FieldStats {
        *self.stats.get_or_init(|| compute_stats(&self.voxels))
    }
    /// `(min, max)` over finite voxels; `(0, 0)` when none is finite.
    pub fn value_range(&self) -> (f64, f64) {
        let s = self.stats();
        (s.min, s.max)
    }
    /// `(min, max)` over finite voxels; `None` when none is finite (all NaN or ±Inf), where
    /// [`Self::value_range`] gives `(0, 0)`: for what a user reads (`info`, a node's
    /// `value_range`), which must not show a range no voxel has (review 34).
    pub fn finite_range(&self) -> Option<(f64, f64)> {
        let s = self.stats();
        (s.non_finite < self.len()).then_some((s.min, s.max))
    }
}

fn cast_vec<T: Voxel, U: Voxel>(v: Vec<T>) -> Vec<U> {
    assert_eq!(T::TYPE, U::TYPE, "cast_vec between different voxel types");
    let mut v = std::mem::ManuallyDrop::new(v);
    // SAFETY: T and U are the same concrete type (checked by their TYPE tags, and each
    // VoxelType has exactly one implementing type), so layout, length and capacity agree.
    unsafe { Vec::from_raw_parts(v.as_mut_ptr() as *mut U, v.len(), v.capacity()) }
}

fn compute_stats(voxels: &Voxels) -> FieldStats {
    use rayon::prelude::*;
    #[derive(Clone, Copy)]
    struct Acc {
        min: f64,
        max: f64,
        sum: f64,
        n: usize,
        bad: usize,
    }
    let empty = Acc {
        min: f64::INFINITY,
        max: f64::NEG_INFINITY,
        sum: 0.0,
        n: 0,
        bad: 0,
    };
    let merge = |a: Acc, b: Acc| Acc {
        min: a.min.min(b.min),
        max: a.max.max(b.max),
        sum: a.sum + b.sum,
        n: a.n + b.n,
        bad: a.bad + b.bad,
    };
    fn chunk<T: Voxel>(c: &[T]) -> (f64, f64, f64, usize, usize) {
        let (mut mn, mut mx, mut s, mut n, mut bad) = (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0, 0);
        for &x in c {
            let v = x.to_f64();
            if v.is_finite() {
                mn = mn.min(v);
                mx = mx.max(v);
                s += v;
                n += 1;
            } else {
                bad += 1;
            }
        }
        (mn, mx, s, n, bad)
    }
    let acc = with_voxels!(voxels, v => v
        .par_chunks(1 << 16)
        .map(|c| {
            let (min, max, sum, n, bad) = chunk(c);
            Acc { min, max, sum, n, bad }
        })
        .reduce(|| empty, merge));
    if acc.n == 0 {
        FieldStats {
            min: 0.0,
            max: 0.0,
            mean: 0.0,
            non_finite: acc.bad,
        }
    } else {
        FieldStats {
            min: acc.min,
            max: acc.max,
            mean: acc.sum / acc.n as f64,
            non_finite: acc.bad,
        }
    }
}

/// `a·(1 − t) + b·t`, where a weight of exactly 0 drops its term: `∞·0` would be NaN and
/// turn an infinite voxel's neighbours into NaN. Identical to the plain formula on finite
/// values (t = 0 gives a, t = 1 gives b, exactly).
#[inline]
fn lerp0(a: f64, b: f64, t: f64) -> f64 {
    if t <= 0.0 {
        a
    } else if t >= 1.0 {
        b
    } else {
        a * (1.0 - t) + b * t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn new_checks_length_and_geometry() {
        let e = ScalarField::new([2, 2, 2], [1.0; 3], [0.0; 3], Voxels::U8(vec![0; 7]));
        assert!(matches!(e, Err(FieldError::LengthMismatch { .. })));
        let e = ScalarField::new([2, 2, 2], [0.0, 1.0, 1.0], [0.0; 3], Voxels::U8(vec![0; 8]));
        assert!(matches!(e, Err(FieldError::BadSpacing(_))));
        let e = ScalarField::new([0, 2, 2], [1.0; 3], [0.0; 3], Voxels::U8(vec![]));
        assert!(matches!(e, Err(FieldError::EmptyDims(_))));
        let e = ScalarField::new([usize::MAX, 2, 2], [1.0; 3], [0.0; 3], Voxels::U8(vec![]));
        assert!(matches!(e, Err(FieldError::Overflow(_))));
    }

    /// More voxels than the machine can hold is an error, not an abort (review37: a
    /// `source.analytic` of 1290³ f32 under `ulimit -v` killed the process).
    #[test]
    fn from_fn_reports_an_allocation_it_cannot_make() {
        let dims = [1 << 16, 1 << 16, 1 << 16]; // 2^48 voxels, 2^50 bytes: beyond any address space
        let e = ScalarField::from_fn::<f32>(dims, [1.0; 3], [0.0; 3], |_| 0.0);
        let Err(e @ FieldError::OutOfMemory { .. }) = e else {
            panic!("{e:?}");
        };
        assert!(
            e.to_string()
                .contains("cannot allocate 1125899906842624 bytes"),
            "{e}"
        );
    }

    #[test]
    fn trilinear_reproduces_linear_functions_exactly() {
        // A trilinear interpolant reproduces any function linear in each coordinate.
        let f = |p: [f64; 3]| 1.0 + 2.0 * p[0] - 3.0 * p[1] + 0.5 * p[2] + p[0] * p[1] * p[2];
        let field =
            ScalarField::from_fn::<f32>([5, 6, 7], [0.5, 1.0, 2.0], [-1.0, 0.0, 3.0], f).unwrap();
        for &p in &[
            [-1.0, 0.0, 3.0],
            [0.3, 2.7, 8.9],
            [1.0, 5.0, 15.0],
            [0.0, 4.99, 3.01],
        ] {
            let s = field.sample_trilinear(p).unwrap();
            assert!((s - f(p)).abs() < 1e-4, "{p:?}: {s} vs {}", f(p));
        }
        assert!(field.sample_trilinear([-1.1, 0.0, 3.0]).is_none());
        assert!(field.sample_trilinear([0.0, 0.0, 15.01]).is_none());
    }

    #[test]
    fn stats_skip_non_finite() {
        let f = ScalarField::new(
            [4, 1, 1],
            [1.0; 3],
            [0.0; 3],
            Voxels::F32(vec![1.0, f32::NAN, 3.0, f32::INFINITY]),
        )
        .unwrap();
        let s = f.stats();
        assert_eq!((s.min, s.max, s.mean, s.non_finite), (1.0, 3.0, 2.0, 2));
    }

    #[test]
    fn direction_is_honoured_both_ways() {
        let c = 0.6f64;
        let s = 0.8f64;
        let rot = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, -1.0]];
        let f = ScalarField::from_fn::<f32>([4, 5, 6], [0.5, 1.0, 2.0], [1.0, 2.0, 3.0], |p| p[0])
            .unwrap()
            .try_with_direction(rot)
            .unwrap();
        let ijk = [1.5, 2.0, 3.25];
        let w = f.world_of_index(ijk);
        assert!((w[0] - (1.0 + c * 0.75 - s * 2.0)).abs() < 1e-12);
        assert!((w[2] - (3.0 - 6.5)).abs() < 1e-12);
        let back = f.index_of_world(w);
        for a in 0..3 {
            assert!((back[a] - ijk[a]).abs() < 1e-12);
        }
        let (lo, hi) = f.bounds();
        assert!(lo[2] < hi[2] && hi[2] == 3.0);
        assert!(
            ScalarField::new([2, 2, 2], [1.0; 3], [0.0; 3], Voxels::U8(vec![0; 8]))
                .unwrap()
                .try_with_direction([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
                .is_err()
        );
    }

    #[test]
    fn single_voxel_axis_samples() {
        let f =
            ScalarField::new([3, 3, 1], [1.0; 3], [0.0; 3], Voxels::U8((0..9).collect())).unwrap();
        assert_eq!(f.sample_trilinear([1.5, 1.0, 0.0]), Some(4.5));
    }

    /// ±Inf voxels read ±Inf wherever they have a non-zero weight, and nothing where the
    /// weight is exactly 0 (the plain formula gave NaN there: `∞·0`, and `∞ − ∞` on both
    /// sides of the voxel).
    #[test]
    fn infinite_voxels_read_infinite_and_zero_weights_drop_them() {
        let inf = f32::INFINITY;
        // x: 0 1 2 3 4 5 6 → 1, 2, +Inf, 4, −Inf, 6, NaN
        let v = vec![1.0, 2.0, inf, 4.0, -inf, 6.0, f32::NAN];
        let f = ScalarField::new([7, 1, 1], [1.0; 3], [0.0; 3], Voxels::F32(v)).unwrap();
        let s = |x: f64| f.sample_index([x, 0.0, 0.0]).unwrap();
        assert_eq!(s(1.0), 2.0);
        assert_eq!(s(3.0), 4.0);
        assert_eq!(s(5.0), 6.0);
        assert_eq!(s(1.5), f64::INFINITY);
        assert_eq!(s(2.0), f64::INFINITY);
        assert_eq!(s(2.5), f64::INFINITY);
        assert_eq!(s(3.5), f64::NEG_INFINITY);
        assert_eq!(s(4.0), f64::NEG_INFINITY);
        assert!(s(5.5).is_nan());
        assert!(s(6.0).is_nan());
        // +Inf and −Inf both with a non-zero weight: NaN.
        let g = ScalarField::new(
            [2, 2, 1],
            [1.0; 3],
            [0.0; 3],
            Voxels::F32(vec![inf, 0.0, 0.0, -inf]),
        )
        .unwrap();
        assert!(g.sample_index([0.5, 0.5, 0.0]).unwrap().is_nan());
        assert_eq!(g.sample_index([0.5, 0.0, 0.0]), Some(f64::INFINITY));
        assert_eq!(g.sample_index([1.0, 0.5, 0.0]), Some(f64::NEG_INFINITY));
        assert_eq!(g.sample_index([1.0, 0.0, 0.0]), Some(0.0));
    }
}
