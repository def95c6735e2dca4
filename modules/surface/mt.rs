//! Marching tetrahedra: each cube is split into the 6 Kuhn (Freudenthal) tetrahedra around its
//! main diagonal 0–7, which splits every face along the diagonal from its lowest to its highest
//! corner, so neighbouring cubes agree on shared faces and the surface is crack-free without
//! any decider. Vertices lie on the 7 edge directions (3 axes, 3 face diagonals, the body
//! diagonal) and are welded per grid edge, exactly as in marching cubes.
//!
//! References: Doi & Koide, "An efficient method of triangulating equi-valued surfaces by using
//! tetrahedral cells", IEICE 1991; Kuhn, "Some combinatorial lemmas in topology", 1960 (the
//! decomposition); the sweep itself is the one of [`super::mc`] (Lorensen & Cline 1987,
//! Schroeder et al. 2015 Flying Edges organisation).
//!
//! The implementation shares the sweep of [`super::mc::extract`] (select it with
//! [`Method::MarchingTetrahedra`]); this file holds the convenience entry point and the tests.

use voxflow::data::ScalarField;

use super::mc::{extract, IsoError, IsoOptions, IsoOutput, Method};
use super::span::SpanIndex;

/// [`extract`] with `method` forced to marching tetrahedra.
pub fn extract_mt(
    field: &ScalarField,
    iso: f64,
    opts: &IsoOptions,
    index: Option<&SpanIndex>,
    cancel: &(dyn Fn() -> bool + Sync),
) -> Result<IsoOutput, IsoError> {
    let o = IsoOptions { method: Method::MarchingTetrahedra, ..*opts };
    extract(field, iso, &o, index, cancel)
}
