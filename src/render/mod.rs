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

pub use camera::*;
pub use context::*;
pub use pipelines::{all_sources, COLOR_FORMAT, DEPTH_FORMAT};
pub use reference::*;
pub use viewer::*;
pub use volume::{index_box, world_step};
