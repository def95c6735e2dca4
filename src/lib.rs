//! voxflow: a modular dataflow application for 3D scalar fields.
//!
//! Data (`data`) flows on links between nodes of a `graph::Network`; the evaluator pulls from
//! sinks and caches by revision; `render` owns the one shared wgpu device; `project` reads and
//! writes networks as RON; `modules` holds every module family (mounted from `../modules`).

extern crate self as voxflow;

pub mod cli;
pub mod data;
pub mod graph;
#[cfg(feature = "gui")]
pub mod gui;
pub mod plot;
pub mod progress;
pub mod project;
pub mod render;
pub mod util;

#[path = "../modules/mod.rs"]
pub mod modules;
