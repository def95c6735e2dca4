//! The one integration-test binary: every project headless against the CPU reference,
//! evaluator counters, CLI behaviour, shader validation.

mod common;
mod cli;
mod evaluator;
mod projects;
mod shaders;
