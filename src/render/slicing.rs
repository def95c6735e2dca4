//! Texture-based volume rendering (thesis §3.5), for the run-time-against-error comparison
//! with the raycaster: view-aligned proxy slices through the 3D texture (§3.5.2) or three
//! object-aligned stacks of 2D slices (§3.5.1), blended back to front by the GPU's blending
//! units into a colour target of the chosen precision.

use std::sync::Arc;

use super::camera::CameraParams;
use super::context::RenderContext;
use crate::data::{Image, Renderable, VolumeRenderable};

/// Precision of the colour target the slices are blended into.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum BlendTarget {
    Rgba8Unorm,
    Rgba16Float,
    Rgba32Float,
}

/// Which texture-slicing method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum SlicingMethod {
    /// View-aligned planes through the 3D texture, trilinear.
    Slicing3d,
    /// Three object-aligned stacks of 2D slices, bilinear, the stack most facing the viewer.
    Slicing2d,
}

/// Options of [`render_volume_slicing`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SlicingOptions {
    pub method: SlicingMethod,
    pub target: BlendTarget,
    /// Distance between proxy slices in voxels of the finest spacing (3D); the 2D variant
    /// uses the grid's own slices.
    pub step: f64,
}

/// Renders `volume` (and any opaque `geometry`, drawn first with depth) by texture slicing
/// with the same camera conventions as [`super::render_scene`]; the result is read back as
/// an 8-bit image.
#[allow(clippy::too_many_arguments)]
pub fn render_volume_slicing(
    ctx: &RenderContext,
    volume: &VolumeRenderable,
    geometry: &[Arc<Renderable>],
    camera: &CameraParams,
    width: u32,
    height: u32,
    background: [f32; 3],
    options: &SlicingOptions,
) -> Result<Image, String> {
    let _ = (
        ctx, volume, geometry, camera, width, height, background, options,
    );
    Err("texture slicing is being built (issue 7)".into())
}
