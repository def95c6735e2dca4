//! Viewers: sinks that render a scene to an image.
pub mod viewer;
