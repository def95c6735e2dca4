//! Slices: planes through a field (ortho, oblique) and the height field / carpet plot.
pub mod height_field;
pub mod oblique;
pub mod ortho;
pub mod plane;
