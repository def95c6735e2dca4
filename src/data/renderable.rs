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
    /// tissue only and let what lies behind the background show through.
    pub transparent_below: Option<f64>,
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
}

impl Renderable {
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
        }
    }
}
