//! Exports: sinks that write data to files (`io.export_mesh`).
pub mod mesh;
