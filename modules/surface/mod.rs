//! Isosurface kernels (issue 3): consistent marching cubes, marching tetrahedra, a min–max
//! block index for fast isovalue changes, mesh topology checks, accuracy against analytic
//! surfaces and the run-time-vs-error benchmark. Mesh tools after extraction (issue 9):
//! smoothing, simplification, connected components, measures, mesh-to-mesh distance, a
//! surface view and their benchmark (`bench_mesh`). Everything here is pure: plain data in,
//! [`voxflow::data::Mesh`] out; no GPU or GUI code.
//!
//! Entry point: [`mc::extract`] (both methods go through it; see [`mc::Method`]).

pub mod accuracy;
pub mod bench;
pub mod bench_mesh;
pub mod connectivity;
pub mod distance;
pub mod isosurface;
pub mod mc;
pub mod mc_table;
pub mod measure;
pub mod mesh_view;
pub mod mt;
pub mod simplify;
pub mod smooth;
pub mod span;
#[cfg(test)]
mod ties;
pub mod topology;

pub use mc::{extract, IsoError, IsoOptions, IsoOutput, IsoStats, Method, Normals};
pub use span::SpanIndex;
