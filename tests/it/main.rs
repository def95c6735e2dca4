//! The one integration-test binary: every project headless against the CPU reference,
//! evaluator counters, CLI behaviour, shader validation.

mod cli;
mod common;
mod editing;
mod evaluator;
mod filters;
#[cfg(feature = "gui")]
mod gui;
mod mesh_tools;
mod projects;
mod shaders;
mod slicing;
mod stress;
mod volume;
