//! Renderables: what scene-producing modules hand to a viewer. They reference immutable data
//! by `Arc`; the renderer caches GPU resources by the data's identity, so a new transfer
//! function re-uses the uploaded volume.

use std::sync::Arc;

use super::{Mesh, ScalarField, TransferFunction};

/// A planar slice through a field: the parallelogram `a + λ·v1 + μ·v2`, λ, μ ∈ [0, 1],
/// sampled trilinearly and coloured after interpolation. Points outside the field's domain
/// are not drawn.
#[derive(Clone, Debug)]
pub struct SliceRenderable {
    pub field: Arc<ScalarField>,
    pub colormap: Arc<TransferFunction>,
    pub a: [f64; 3],
    pub v1: [f64; 3],
    pub v2: [f64; 3],
    /// Values below this are not drawn (Amira's "binary transparency"), so a slice can show
    /// tissue only and let what lies behind the background show through. NaN is not drawn
    /// either where a threshold is set (a statistics map masked with NaN).
    pub transparent_below: Option<f64>,
    /// How the field is read between voxel centres.
    pub interpolation: Interpolation,
}

/// How a slice reads the field between voxel centres.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Interpolation {
    /// Trilinear: the field's reconstruction everywhere else in voxflow.
    #[default]
    Linear,
    /// The value of the nearest voxel centre (a point within 10⁻⁴ voxel of half-way goes to
    /// the higher index, so a slice placed exactly between two layers shows one):
    /// labels and segmentations show only the labels they hold.
    Nearest,
}

/// How a surface is coloured.
#[derive(Clone, Debug)]
pub enum SurfaceColoring {
    /// One colour (linear RGB).
    Solid([f32; 3]),
    /// Per-vertex scalar through a transfer function, looked up per fragment.
    Mapped(Arc<TransferFunction>),
}

/// A lit triangle mesh (height fields, isosurfaces).
#[derive(Clone, Debug)]
pub struct SurfaceRenderable {
    pub mesh: Arc<Mesh>,
    pub coloring: SurfaceColoring,
    /// Light back faces with the flipped normal instead of culling them.
    pub two_sided: bool,
}

/// Anything a viewer can draw.
#[derive(Clone, Debug)]
pub enum Renderable {
    Slice(SliceRenderable),
    Surface(SurfaceRenderable),
    Volume(VolumeRenderable),
}

impl Renderable {
    /// World-space bounds a viewer frames its camera on: a slice's whole field (so a slice
    /// moved through its field moves in a fixed view, as in Amira, instead of the camera
    /// following the plane; adding an isosurface of the same field does not re-frame either),
    /// else what is drawn ([`Renderable::bounds`]).
    pub fn frame_bounds(&self) -> Option<([f64; 3], [f64; 3])> {
        match self {
            Renderable::Slice(s) => Some(s.field.bounds()),
            _ => self.bounds(),
        }
    }

    /// World-space axis-aligned bounds of what is drawn.
    pub fn bounds(&self) -> Option<([f64; 3], [f64; 3])> {
        match self {
            Renderable::Slice(s) => {
                let mut lo = [f64::INFINITY; 3];
                let mut hi = [f64::NEG_INFINITY; 3];
                for (l, m) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
                    for c in 0..3 {
                        let p = s.a[c] + l * s.v1[c] + m * s.v2[c];
                        lo[c] = lo[c].min(p);
                        hi[c] = hi[c].max(p);
                    }
                }
                // An oblique plane's quad may be larger than the field it cuts.
                let (flo, fhi) = s.field.bounds();
                for c in 0..3 {
                    lo[c] = lo[c].max(flo[c]);
                    hi[c] = hi[c].min(fhi[c]);
                }
                Some((lo, hi))
            }
            Renderable::Surface(s) => s
                .mesh
                .bounds()
                .map(|(lo, hi)| (lo.map(|v| v as f64), hi.map(|v| v as f64))),
            Renderable::Volume(v) => {
                // The ray-casting box: voxel centres, an axis of one voxel ±½ voxel thick.
                let f = &v.field;
                let dims = f.dims();
                let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
                for c in 0..8 {
                    let ijk = [0, 1, 2].map(|a| {
                        let (l, h) = if dims[a] == 1 {
                            (-0.5, 0.5)
                        } else {
                            (0.0, (dims[a] - 1) as f64)
                        };
                        if c & (1 << a) != 0 {
                            h
                        } else {
                            l
                        }
                    });
                    let w = f.world_of_index(ijk);
                    for a in 0..3 {
                        lo[a] = lo[a].min(w[a]);
                        hi[a] = hi[a].max(w[a]);
                    }
                }
                Some((lo, hi))
            }
        }
    }
}

/// What a volume ray computes (the `mode` of `volume.render`).
///
/// Every mode looks at the same ray segment: from the near plane or the box entry, whichever
/// is later, to the box exit or the opaque depth, whichever is earlier. The box is the domain
/// of trilinear reconstruction (voxel centres `0 … dims − 1` mapped to world by the field's
/// origin, spacing and orientation; an axis of one voxel spans `−½ … ½` so a single layer is
/// visible). NaN samples classify as the bottom of the transfer function's range (as slices
/// do) and are ignored by `Mip`, `MinIp` and `Average` (a ray with no finite sample leaves the
/// pixel unchanged); no NaN or Inf reaches the image.
///
/// Shading (`shading` on, in the `Emission` and `Isosurface` modes) is the mesh shader's
/// Blinn–Phong `shade()` with a headlight (perspective: light from the eye; orthographic: along
/// the view direction), **two-sided** (the normal is flipped to face the light, since the
/// gradient's sign says nothing about which side is seen). The normal is the normalised world
/// gradient: central differences of the trilinear reconstruction at ±1 voxel along each index
/// axis (positions clamped to `[0, dims − 1]`, divided by their actual world distance; 0 for an
/// axis of one voxel), mapped to world by `D⁻ᵀ` (D = the field's direction matrix). Where
/// `|∇f| · min(spacing) < 1e-6 · (transfer-function range max − min)`, or `|∇f| = 0`, the sample
/// keeps its unshaded colour. In emission–absorption the shaded colour replaces `c` in the
/// integral (opacity is not shaded).
///
/// Several volumes in one viewer are drawn one pass each, far to near by the middle of each
/// box's depth range along the view: exact for volumes whose depth ranges do not overlap;
/// overlapping volumes
/// are composited one after the other, not sampled together (the correct model sums their
/// extinction and emission along the ray; not implemented yet).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum VolumeMode {
    /// Emission–absorption (thesis eq. 3.7): `I = ∫ T(s) κ(s) c(s) ds + T(L)·behind`, with
    /// `T(s) = exp(−∫₀ˢ κ)`, colour `c` and extinction `κ = −ln(1 − α) / unit_length` from the
    /// transfer function at the reconstructed value (α = opacity per unit length).
    /// The GPU integrates it with segments `[t₀ + k·step, t₀ + (k+1)·step]` (the last one cut
    /// at the segment end), each sampled once at its midpoint (or at the jittered fraction),
    /// and stops once `1 − T ≥ early_termination`.
    #[default]
    Emission,
    /// Maximum intensity projection: `v = max f` over the segment; the pixel is
    /// `α(v)·c(v) + (1 − α(v))·behind`, α read as a plain 0 – 1 weight. The GPU samples the
    /// ray wherever it crosses a plane of voxel centres (of any axis) and at least every
    /// `step`, so a feature one voxel thin is not stepped over (a ray straight through a
    /// voxel samples its centre), then refines the best sample by a pattern search (6
    /// halvings from half the largest gap between samples).
    Mip,
    /// Minimum intensity projection: as `Mip` with `v = min f`.
    MinIp,
    /// Average intensity (X-ray-like): `v = (1/L) ∫ f ds`, composited like `Mip`.
    Average,
    /// First hit of the isosurface `f = isovalue`: the first point where `f` crosses to the
    /// other side of the isovalue than at the segment start, with marching cubes' tie rule
    /// (above: `f ≥ iso`, or `f > iso` for a negative or `−0.0` isovalue, so a region at
    /// exactly the isovalue has no surface, as the mesh has none; NaN samples are on neither
    /// side, so a NaN region is not a surface), opaque, with the transfer function's colour
    /// at `isovalue`, shaded with `shading` (Blinn–Phong on the gradient, the mesh shader's
    /// formula; the CPU reference follows the same flag).
    Isosurface,
}

/// Where the transfer function is applied (the `classification` of `volume.render`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Classification {
    /// Reconstruct the value trilinearly, then classify (the correct order).
    #[default]
    Post,
    /// Classify the 8 voxels, then interpolate opacity-weighted colour and opacity
    /// (`α·c`, `α`; the colour is `Σ w·α·c / Σ w·α`, so a transparent voxel's colour never
    /// shows): shown for its aliasing.
    Pre,
    /// Pre-integrated (Engel et al. 2001): a table of the segment colour and opacity for a
    /// value varying linearly from front to back sample, for the current step (256 × 256
    /// normalised values, read bilinearly). Each entry's optical depth is exact for the
    /// 4096-entry bake of the transfer function (prefix sums of κ and κ·c), so an opacity
    /// spike narrower than a table cell still counts; self-attenuation is resolved to two
    /// sub-steps per table cell crossed. A segment whose values leave the range is cut where
    /// it crosses the range's ends: the part inside from the table, the parts beyond at the
    /// transfer function's end value. A segment shorter than the step (the last one, and the
    /// first with `jitter`) rescales the table's opacity to its length:
    /// `1 − (1 − α)^(len/step)`.
    PreIntegrated,
}

/// How a ray chooses its sample positions.
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub enum Sampling {
    /// A fixed step of `step` voxels (of the finest spacing).
    #[default]
    Fixed,
    /// Intervals chosen by a local error criterion: refine where the classified integrand
    /// changes fast, stride where it does not. `tolerance` is a budget for a local error
    /// *estimate*, not a bound on the pixel's error: a feature thinner than an interval that
    /// neither its ends nor its midpoint see is missed entirely (a 0.6-voxel opacity spike
    /// at step 1), and on sharp transfer functions the error can exceed the tolerance many
    /// times; `PreIntegrated` with a fixed step is the choice for those.
    /// Implemented for `Emission` (post-classified, whatever `classification` says; shaded
    /// with `shading`; an opaque sample makes its interval opaque) by step doubling: an interval is
    /// integrated whole and as two halves (trapezoid on κ and κ·c between its samples); if
    /// the difference, weighted by the transmittance so far, exceeds
    /// `tolerance · len / L` (L = the ray segment) it is halved (down to step/16), else
    /// accepted, and the next interval doubles (up to 2·step) when the estimate is under a
    /// quarter of its budget. `step` is the initial interval. Other modes use the fixed step.
    Adaptive { tolerance: f64 },
}

/// How the raycaster reconstructs the field between voxels and reads its tables (the
/// `filtering` of `volume.render`). Both evaluate the same trilinear reconstruction and the
/// same linear interpolation of the 4096-entry transfer-function table; they differ in who
/// does the arithmetic, and so in rounding.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Filtering {
    /// The texture unit's linear filtering: the field as an R32Float texture (an f32 copy for
    /// integer stored types, exact for their values) read through a linear, clamp-to-edge
    /// sampler, and the transfer-function and pre-integration tables likewise — one filtered
    /// fetch per sample instead of eight voxel loads and two table loads. Needs the adapter's
    /// `FLOAT32_FILTERABLE` (lavapipe has it); where it is missing the raycaster uses
    /// `Shader`, with the same result up to rounding. The weights' precision is the adapter's:
    /// f32 on llvmpipe; 8 fractional bits on many hardware GPUs (`voxflow bench volume`
    /// measures the error against the f64 reference either way). A field with NaN or ±Inf
    /// voxels is reconstructed by `Shader` too: the texture unit multiplies every neighbour by
    /// its weight, so one Inf makes NaN even at weight 0, where the shader's rules drop it
    /// (`shaders/trilinear.wgsl`); `volume.render` says so in a note.
    #[default]
    Hardware,
    /// Eight voxel fetches in the stored type and the interpolation in f32 in the shader:
    /// the same on every adapter.
    Shader,
}

/// Render settings of a volume (the params of `volume.render` that reach the renderer).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VolumeStyle {
    pub mode: VolumeMode,
    /// Sample distance in voxels of the finest spacing (world step = `step · min(spacing)`).
    pub step: f64,
    /// Early ray termination once the accumulated opacity reaches this (1 = never).
    pub early_termination: f64,
    pub classification: Classification,
    pub sampling: Sampling,
    /// Jump over blocks that the transfer function makes fully transparent (emission–
    /// absorption with a fixed step; other modes ignore it: a MIP's maximum may lie in a block
    /// the transfer function makes transparent).
    pub skipping: bool,
    /// Blinn–Phong on the normalised gradient (emission–absorption and isosurface modes).
    pub shading: bool,
    /// Deterministic per-pixel offset of the ray start in `[0, step)`.
    pub jitter: bool,
    /// Precision of the compositing accumulator: 32 (f32), 16 (half) or 8 (unorm8) bits.
    pub blend_bits: u32,
    /// The isovalue of `VolumeMode::Isosurface`, in field units.
    pub isovalue: f64,
    /// Who reconstructs the field and reads the tables (texture unit or shader).
    pub filtering: Filtering,
}

impl Default for VolumeStyle {
    fn default() -> Self {
        VolumeStyle {
            mode: VolumeMode::Emission,
            step: 1.0,
            early_termination: 0.99,
            classification: Classification::Post,
            sampling: Sampling::Fixed,
            skipping: true,
            shading: false,
            jitter: false,
            blend_bits: 32,
            isovalue: 0.5,
            filtering: Filtering::default(),
        }
    }
}

impl VolumeStyle {
    /// Checks every setting; the error names the offending field.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if !(self.step.is_finite() && self.step > 0.0 && self.step <= 1e3) {
            return Err((
                "step",
                format!("must be in (0, 1000] voxels, got {}", self.step),
            ));
        }
        if !(self.early_termination > 0.0 && self.early_termination <= 1.0) {
            return Err((
                "early_termination",
                format!(
                    "must be in (0, 1] (1 = off), got {}",
                    self.early_termination
                ),
            ));
        }
        if let Sampling::Adaptive { tolerance } = self.sampling {
            if !(tolerance.is_finite() && tolerance > 0.0 && tolerance <= 1.0) {
                return Err((
                    "sampling",
                    format!("Adaptive tolerance must be in (0, 1], got {tolerance}"),
                ));
            }
        }
        if ![8, 16, 32].contains(&self.blend_bits) {
            return Err((
                "blend_bits",
                format!("must be 8, 16 or 32, got {}", self.blend_bits),
            ));
        }
        if !self.isovalue.is_finite() {
            return Err(("isovalue", "must be finite".into()));
        }
        Ok(())
    }
}

/// A field rendered by ray casting through its transfer function.
#[derive(Clone, Debug)]
pub struct VolumeRenderable {
    pub field: Arc<ScalarField>,
    pub transfer: Arc<TransferFunction>,
    pub style: VolumeStyle,
}
