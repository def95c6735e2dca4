//! Every built-in module family. `register_builtin` is the one explicit list of modules.

pub mod color;
pub mod export;
pub mod filter;
pub mod io;
pub mod slice;
pub mod source;
pub mod surface;
pub mod view;
pub mod volume;

use voxflow::graph::Registry;

/// Registers every built-in module type.
pub fn register_builtin(r: &mut Registry) {
    r.register::<source::analytic::Analytic>();
    r.register::<color::colormap::Colormap>();
    r.register::<slice::ortho::OrthoSlice>();
    r.register::<slice::oblique::ObliqueSlice>();
    r.register::<slice::height_field::HeightField>();
    r.register::<view::viewer::Viewer>();
    r.register::<export::mesh::ExportMesh>();
    r.register::<filter::nodes::Resample>();
    r.register::<filter::nodes::Smooth>();
    r.register::<filter::nodes::GradientMagnitude>();
    r.register::<filter::nodes::Crop>();
    r.register::<filter::nodes::Window>();
    r.register::<filter::nodes::Combine>();
    r.register::<filter::nodes::Median>();
    r.register::<filter::nodes::Threshold>();
    r.register::<io::node::Load>();
    r.register::<io::node::SaveField>();
    r.register::<surface::isosurface::Isosurface>();
    r.register::<surface::connectivity::Connectivity>();
    r.register::<surface::smooth::Smooth>();
    r.register::<surface::simplify::Simplify>();
    r.register::<surface::measure::Measure>();
    r.register::<surface::mesh_view::SurfaceView>();
    r.register::<volume::render::VolumeRender>();
}

#[cfg(test)]
mod meta_tests;
