//! The one integration-test binary: every project headless against the CPU reference,
//! evaluator counters, CLI behaviour, shader validation.

mod cli;
mod common;
mod evaluator;
mod projects;
mod shaders;
mod stress;
mod volume;
