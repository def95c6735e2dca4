//! Direct volume rendering: the `volume.render` module (GPU raycaster) and its benchmark.
pub mod bench;
pub mod render;
