//! Rendering: the shared `RenderContext`, the orbit camera, pipelines (one `.wgsl` each),
//! the offscreen viewer compositor with readback, and the CPU reference renderer.

mod camera;
mod context;
mod pipelines;
pub mod preintegrate;
mod reference;
pub mod skipping;
pub mod slicing;
mod viewer;
mod volume;
mod volume_reference;

pub use camera::*;
pub use context::*;
pub use pipelines::{all_sources, COLOR_FORMAT, DEPTH_FORMAT};
pub use reference::*;
pub use viewer::*;
pub use volume::{index_box, world_step, MAX_RAY_SAMPLES};
pub use volume_reference::{reference_gradient, reference_ray_segment};
