//! Plain data that flows on links. Immutable once built and shared by `Arc`.

mod field;
mod image;
mod mesh;
mod presets;
mod renderable;
mod transfer;
mod units;

pub use field::*;
pub use image::*;
pub use mesh::*;
pub use presets::*;
pub use renderable::*;
pub use transfer::*;
pub use units::*;
