//! Colour: modules that make transfer functions.
pub mod colormap;
