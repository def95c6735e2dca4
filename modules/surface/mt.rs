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
    let o = IsoOptions {
        method: Method::MarchingTetrahedra,
        ..*opts
    };
    extract(field, iso, &o, index, cancel)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::modules::surface::mc::test_util::*;
    use crate::modules::surface::topology;

    #[test]
    fn all_256_single_cube_configurations() {
        let mut rng = Lcg(17);
        for cfg in 0..256usize {
            for _ in 0..4 {
                let v: Vec<f32> = (0..8)
                    .map(|c| {
                        let m = 0.05 + rng.next() as f32;
                        if cfg >> c & 1 == 1 {
                            m
                        } else {
                            -m
                        }
                    })
                    .collect();
                let f = field_f32([2, 2, 2], v);
                let o = run(&f, 0.0, Method::MarchingTetrahedra);
                let r = topology::check(&o.mesh);
                assert!(
                    r.is_manifold_with_boundary() && r.is_clean(),
                    "cfg {cfg}: {r:?}"
                );
                assert_crack_free(&o.mesh, [2, 2, 2], &format!("mt cfg {cfg}"));
                assert_eq!(orientation_agrees(&o.mesh).0, 0, "cfg {cfg}");
            }
        }
    }

    #[test]
    fn random_blocks_are_crack_free() {
        let mut rng = Lcg(23);
        for rep in 0..200 {
            let v: Vec<f32> = (0..64)
                .map(|_| (rng.next() as f32 - 0.5) * 2.0 + 1e-3)
                .collect();
            let f = field_f32([4, 4, 4], v);
            let o = run(&f, 0.0, Method::MarchingTetrahedra);
            assert_crack_free(&o.mesh, [4, 4, 4], &format!("rep {rep}"));
        }
    }

    #[test]
    fn sphere_and_torus_are_closed_manifolds() {
        let (s, c) = sphere(36, 0.7);
        let o = extract_mt(&s, 0.0, &IsoOptions::default(), None, &never).unwrap_or_default();
        let r = topology::check(&o.mesh);
        assert!(r.is_closed_manifold(), "{r:?}");
        assert_eq!((r.euler, r.components), (2, 1));
        for (p, n) in o.mesh.positions.iter().zip(&o.mesh.normals) {
            let d: f64 = (0..3).map(|a| (p[a] as f64 - c[a]) * n[a] as f64).sum();
            assert!(d > 0.0);
        }
        assert!(topology::signed_volume(&o.mesh) > 0.0);
        let (t, _) = torus(40, 0.55, 0.25);
        let o = extract_mt(&t, 0.0, &IsoOptions::default(), None, &never).unwrap_or_default();
        let r = topology::check(&o.mesh);
        assert!(r.is_closed_manifold(), "{r:?}");
        assert_eq!((r.euler, r.components), (0, 1));
    }
}
