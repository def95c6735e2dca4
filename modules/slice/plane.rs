//! Plane geometry shared by the slice modules: a plane is the parallelogram
//! `x(λ, μ) = a + λ·v1 + μ·v2`, λ, μ ∈ [0, 1], in world coordinates.

use serde::{Deserialize, Serialize};
use voxflow::data::ScalarField;

/// A world axis (X, Y, Z of world coordinates, whatever the grid's direction).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Axis {
    X,
    Y,
    #[default]
    Z,
}

impl Axis {
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
}

/// An axis of the field's own grid (i, j, k: the index order of its voxels), whatever its
/// direction in the world.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum GridAxis {
    I,
    J,
    #[default]
    K,
}

/// How a slice plane is given.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum PlaneSpec {
    /// Perpendicular to a world axis at a world coordinate along it, covering the field's
    /// world bounding box (`v1 × v2` points along +axis). A position within 1e-6 voxel
    /// outside the bounds is taken as the bound (an origin stored in f32, 0.30000001, still
    /// accepts 0.3).
    Ortho { axis: Axis, position: f64 },
    /// `a + λ·v1 + μ·v2` directly (world units; λ, μ ∈ [0, 1]). A parallelogram that misses
    /// the field's domain, or is narrower than 1e-3 voxel, is an error.
    Vectors {
        a: [f64; 3],
        v1: [f64; 3],
        v2: [f64; 3],
    },
    /// Through `origin` with `normal`; the drawn square covers the field's cross-section.
    OriginNormal { origin: [f64; 3], normal: [f64; 3] },
    /// A plane of the field's grid: continuous voxel index `index` along grid axis `axis`,
    /// covering the grid's cross-section (`v1`, `v2` along the next two grid axes, cyclic).
    /// For a tilted or oblique acquisition this is its own slice, which no world-axis plane
    /// gives (Amira's OrthoSlice works so). An index within 1e-6 outside `[0, n − 1]` is
    /// taken as the bound.
    Grid { axis: GridAxis, index: f64 },
}

impl Default for PlaneSpec {
    fn default() -> Self {
        PlaneSpec::Ortho {
            axis: Axis::Z,
            position: 0.0,
        }
    }
}

/// Metadata of a `plane: PlaneSpec` param (the slice modules share it).
pub fn plane_meta() -> Vec<voxflow::graph::ParamMeta> {
    use voxflow::graph::meta::{units::*, *};
    let inf = f64::INFINITY;
    vec![
        ParamMeta::new(
            "plane",
            "Plane",
            variant(
                &["Ortho", "Vectors", "OriginNormal", "Grid"],
                &[
                    r#"{"Ortho": {"axis": "Z", "position": 0.0}}"#,
                    r#"{"Vectors": {"a": [-1.0, -1.0, 0.0], "v1": [2.0, 0.0, 0.0], "v2": [0.0, 2.0, 0.0]}}"#,
                    r#"{"OriginNormal": {"origin": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]}}"#,
                    r#"{"Grid": {"axis": "K", "index": 0.0}}"#,
                ],
            ),
        )
        .doc("axis-aligned, a + λ·v1 + μ·v2 (λ, μ ∈ [0, 1]), origin + normal, or a plane of the field's grid (its own slices, tilted or not)"),
        ParamMeta::new("plane.Ortho.axis", "Axis", choice(&["X", "Y", "Z"])),
        ParamMeta::new("plane.Ortho.position", "Position", number(-inf, inf, 0.01, WORLD))
            .doc("world coordinate along the axis"),
        ParamMeta::new("plane.Vectors.a", "Corner a", vector(3, -inf, inf, 0.01, WORLD)),
        ParamMeta::new("plane.Vectors.v1", "Edge v1", vector(3, -inf, inf, 0.01, WORLD))
            .doc("v1 and v2 must span a plane (non-zero, not parallel)"),
        ParamMeta::new("plane.Vectors.v2", "Edge v2", vector(3, -inf, inf, 0.01, WORLD)),
        ParamMeta::new("plane.OriginNormal.origin", "Origin", vector(3, -inf, inf, 0.01, WORLD)),
        ParamMeta::new("plane.OriginNormal.normal", "Normal", vector(3, -1.0, 1.0, 0.01, ""))
            .doc("any non-zero direction (normalised when used)"),
        ParamMeta::new("plane.Grid.axis", "Grid axis", choice(&["I", "J", "K"]))
            .doc("the field's own index axis (i fastest in the file), whatever its world direction"),
        ParamMeta::new("plane.Grid.index", "Index", number(-inf, inf, 1.0, VOXELS))
            .doc("voxel index along the grid axis, 0 … n − 1 (fractions sample between slices)"),
    ]
}

/// A resolved plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    pub a: [f64; 3],
    pub v1: [f64; 3],
    pub v2: [f64; 3],
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    a.map(|v| v * s)
}
fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

impl Plane {
    /// Unit normal `v1 × v2 / |v1 × v2|`.
    pub fn normal(&self) -> [f64; 3] {
        let n = cross(self.v1, self.v2);
        scale(n, 1.0 / norm(n))
    }
    pub fn point(&self, lam: f64, mu: f64) -> [f64; 3] {
        [0, 1, 2].map(|c| self.a[c] + lam * self.v1[c] + mu * self.v2[c])
    }
}

impl PlaneSpec {
    pub fn validate(&self) -> Result<(), String> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        match self {
            PlaneSpec::Ortho { position, .. } => {
                if !position.is_finite() {
                    return Err("position must be finite".into());
                }
            }
            PlaneSpec::Vectors { a, v1, v2 } => {
                if !(finite(a) && finite(v1) && finite(v2)) {
                    return Err("a, v1, v2 must be finite".into());
                }
                let n = norm(cross(*v1, *v2));
                if n <= 1e-12 * norm(*v1).max(norm(*v2)).powi(2) || n.is_nan() {
                    return Err("v1 and v2 must span a plane (non-zero, not parallel)".into());
                }
            }
            PlaneSpec::OriginNormal { origin, normal } => {
                if !(finite(origin) && finite(normal)) || norm(*normal) == 0.0 {
                    return Err("origin must be finite and normal non-zero".into());
                }
            }
            PlaneSpec::Grid { index, .. } => {
                if !index.is_finite() {
                    return Err("index must be finite".into());
                }
            }
        }
        Ok(())
    }

    /// Resolves the plane against a field; errors when it misses the field's domain.
    pub fn resolve(&self, field: &ScalarField) -> Result<Plane, String> {
        self.validate()?;
        let (lo, hi) = field.bounds();
        match *self {
            PlaneSpec::Ortho { axis, position } => {
                let k = axis.index();
                // 1e-6 of a voxel's extent along world axis k (as filter.crop): the bounds
                // come from an f32 header (0.3 is stored as 0.30000001192…).
                let (dir, sp) = (field.direction(), field.spacing());
                let tol = 1e-6
                    * (0..3)
                        .map(|a| (dir[k][a] * sp[a]).abs())
                        .fold(0.0, f64::max);
                if !(position >= lo[k] - tol && position <= hi[k] + tol) {
                    return Err(format!(
                        "position {position} is outside the field's {:?} range [{}, {}]",
                        axis, lo[k], hi[k]
                    ));
                }
                let position = position.clamp(lo[k], hi[k]);
                // (i, j) cyclic after k, so that v1 × v2 points along +axis for every axis
                // (a height field lifts positive f toward +axis); slices are drawn without
                // culling, so their image does not depend on the order.
                let (i, j) = match axis {
                    Axis::X => (1, 2),
                    Axis::Y => (2, 0),
                    Axis::Z => (0, 1),
                };
                let mut a = lo;
                a[k] = position;
                let mut v1 = [0.0; 3];
                v1[i] = hi[i] - lo[i];
                let mut v2 = [0.0; 3];
                v2[j] = hi[j] - lo[j];
                // A single-sample axis gives a zero-width slice: nothing to draw.
                if v1[i] == 0.0 || v2[j] == 0.0 {
                    return Err("the field is flat along the slice plane".into());
                }
                Ok(Plane { a, v1, v2 })
            }
            PlaneSpec::Grid { axis, index } => {
                let dims = field.dims();
                let k = axis as usize;
                let top = (dims[k] - 1) as f64;
                if !(index >= -1e-6 && index <= top + 1e-6) {
                    return Err(format!(
                        "index {index} is outside the grid's {axis:?} range [0, {top}]"
                    ));
                }
                let (i, j) = ((k + 1) % 3, (k + 2) % 3);
                if dims[i] == 1 || dims[j] == 1 {
                    return Err("the field is flat along the slice plane".into());
                }
                let mut c = [0.0; 3];
                c[k] = index.clamp(0.0, top);
                let a = field.world_of_index(c);
                let edge = |e: usize| {
                    let mut q = c;
                    q[e] = (dims[e] - 1) as f64;
                    sub(field.world_of_index(q), a)
                };
                Ok(Plane {
                    a,
                    v1: edge(i),
                    v2: edge(j),
                })
            }
            PlaneSpec::Vectors { a, v1, v2 } => {
                let plane = Plane { a, v1, v2 };
                check_covers(field, &plane).map_err(|why| {
                    format!("the plane a + λ·v1 + μ·v2 (a = {a:?}, v1 = {v1:?}, v2 = {v2:?}) {why}")
                })?;
                Ok(plane)
            }
            PlaneSpec::OriginNormal { origin, normal } => {
                let n = scale(normal, 1.0 / norm(normal));
                let centre = scale([lo[0] + hi[0], lo[1] + hi[1], lo[2] + hi[2]], 0.5);
                let half_diag = norm(sub(hi, lo)) * 0.5;
                let dist = dot(sub(centre, origin), n);
                if dist.abs() > half_diag {
                    return Err(format!(
                        "the plane through {origin:?} with normal {normal:?} misses the field"
                    ));
                }
                // Orthonormal in-plane basis: u ⟂ n built from the axis least aligned with n.
                let helper = if n[0].abs() <= n[1].abs() && n[0].abs() <= n[2].abs() {
                    [1.0, 0.0, 0.0]
                } else if n[1].abs() <= n[2].abs() {
                    [0.0, 1.0, 0.0]
                } else {
                    [0.0, 0.0, 1.0]
                };
                let u = cross(helper, n);
                let u = scale(u, 1.0 / norm(u));
                let w = cross(n, u);
                let c = sub(centre, scale(n, dist));
                let size = 2.0 * half_diag;
                let a = sub(c, scale([u[0] + w[0], u[1] + w[1], u[2] + w[2]], half_diag));
                let plane = Plane {
                    a,
                    v1: scale(u, size),
                    v2: scale(w, size),
                };
                // The sphere test above passes planes that cut only the box's bounding
                // sphere, near a corner.
                check_covers(field, &plane).map_err(|why| {
                    let why = if why.starts_with("misses") {
                        "misses the field".to_string()
                    } else {
                        why
                    };
                    format!("the plane through {origin:?} with normal {normal:?} {why}")
                })?;
                Ok(plane)
            }
        }
    }
}

/// Whether the parallelogram cuts the field's domain (the box of voxel centres, in index
/// space where it is axis-aligned) with some width: `Err(why)` when it misses it or is
/// narrower than 1e-3 voxel (the slice shader's domain tolerance), so nothing would be drawn.
/// Separating-axis test of the parallelogram against the box, with a 1e-6-voxel tolerance.
fn check_covers(field: &ScalarField, plane: &Plane) -> Result<(), String> {
    let to_index = |p: [f64; 3]| field.index_of_world(p);
    let a = to_index(plane.a);
    let e1 = sub(to_index(plane.point(1.0, 0.0)), a);
    let e2 = sub(to_index(plane.point(0.0, 1.0)), a);
    // Unit edges first: a huge (finite) plane must not overflow the cross products.
    let (l1, l2) = (norm(e1), norm(e2));
    let (u1, u2) = (scale(e1, 1.0 / l1), scale(e2, 1.0 / l2));
    let sin = norm(cross(u1, u2));
    let width = sin * l1.min(l2);
    if width.is_nan() || width < 1e-3 {
        return Err(format!(
            "is narrower than 1e-3 voxel ({width:.3e} voxel): nothing would be drawn"
        ));
    }
    let hi = field.dims().map(|d| (d - 1) as f64);
    let corners = [a, add(a, e1), add(add(a, e1), e2), add(a, e2)];
    let centre = scale(hi, 0.5);
    let half = scale(hi, 0.5);
    let mut axes = vec![cross(u1, u2)];
    for k in 0..3 {
        let mut ek = [0.0; 3];
        ek[k] = 1.0;
        axes.push(ek);
        axes.push(cross(ek, u1));
        axes.push(cross(ek, u2));
    }
    const TOL: f64 = 1e-6;
    for ax in axes {
        let l = norm(ax);
        if l.is_nan() || l <= 1e-9 {
            continue;
        }
        let ax = scale(ax, 1.0 / l);
        let (mut pmin, mut pmax) = (f64::INFINITY, f64::NEG_INFINITY);
        for c in &corners {
            let d = dot(sub(*c, centre), ax);
            pmin = pmin.min(d);
            pmax = pmax.max(d);
        }
        let r = (0..3).map(|k| half[k] * ax[k].abs()).sum::<f64>() + TOL;
        if pmin > r || pmax < -r {
            let (lo, hi) = field.bounds();
            return Err(format!(
                "misses the field (its world box is {lo:?} – {hi:?})"
            ));
        }
    }
    // It meets the box: with an area, or only at a point or along a line (a plane through
    // one corner or edge, a tilted plane through a field one voxel thick), where nothing
    // would be drawn (review 34: such planes gave a blank image, said nowhere).
    // (Clipped 1e-9 voxel outside the box: enough for a plane in a face to keep it, too little
    // for a tilted plane through a field one voxel thick to make a strip of it.)
    let area = cut_area(&corners, hi, 1e-9);
    if area.is_nan() || area <= 1e-6 {
        return Err(format!(
            "meets the field only at a point or along a line (cross-section {area:.1e} voxel²): \
             nothing would be drawn"
        ));
    }
    Ok(())
}

/// Area (voxel²) of the convex polygon `corners` (index space) clipped to the box
/// `[−tol, hi + tol]` (Sutherland–Hodgman against its six faces).
fn cut_area(corners: &[[f64; 3]], hi: [f64; 3], tol: f64) -> f64 {
    let mut poly: Vec<[f64; 3]> = corners.to_vec();
    for k in 0..3 {
        for (bound, keep_below) in [(-tol, false), (hi[k] + tol, true)] {
            // Signed distance inside the half-space (≥ 0 kept).
            let d = |p: &[f64; 3]| {
                if keep_below {
                    bound - p[k]
                } else {
                    p[k] - bound
                }
            };
            let mut next = Vec::with_capacity(poly.len() + 1);
            for i in 0..poly.len() {
                let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
                let (dp, dq) = (d(&p), d(&q));
                if dp >= 0.0 {
                    next.push(p);
                }
                if (dp >= 0.0) != (dq >= 0.0) {
                    let t = dp / (dp - dq);
                    next.push(std::array::from_fn(|a| p[a] + t * (q[a] - p[a])));
                }
            }
            poly = next;
            if poly.len() < 3 {
                return 0.0;
            }
        }
    }
    // Half the length of the sum of the fan's cross products.
    let mut n = [0.0; 3];
    for i in 1..poly.len() - 1 {
        let c = cross(sub(poly[i], poly[0]), sub(poly[i + 1], poly[0]));
        n = add(n, c);
    }
    0.5 * norm(n)
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use voxflow::data::Voxels;

    fn field() -> ScalarField {
        ScalarField::new(
            [3, 4, 5],
            [1.0, 2.0, 0.5],
            [0.0, -1.0, 2.0],
            Voxels::U8(vec![0; 60]),
        )
        .unwrap()
    }

    /// A grid plane of a tilted, sheared field is the field's own slice: every point of it
    /// reads index `k` = the index asked, its corners are the grid's, and an index outside
    /// `[0, n − 1]` is refused.
    #[test]
    fn grid_plane_is_the_fields_own_slice() {
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        let dir = [[1.0, 0.0, 0.0], [0.0, c, -s], [0.1, s, c]];
        let f = ScalarField::new(
            [3, 4, 5],
            [1.0, 2.0, 0.5],
            [5.0, -1.0, 2.0],
            Voxels::U8(vec![0; 60]),
        )
        .unwrap()
        .with_direction(dir);
        for (axis, k, top) in [
            (GridAxis::I, 0, 2.0),
            (GridAxis::J, 1, 3.0),
            (GridAxis::K, 2, 4.0),
        ] {
            for index in [0.0, 1.25, top] {
                let p = PlaneSpec::Grid { axis, index }.resolve(&f).unwrap();
                for (lam, mu) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0), (0.3, 0.6)] {
                    let u = f.index_of_world(p.point(lam, mu));
                    assert!((u[k] - index).abs() < 1e-9, "{axis:?} {index}: {u:?}");
                    let (i, j) = ((k + 1) % 3, (k + 2) % 3);
                    let di = f.dims()[i] as f64 - 1.0;
                    let dj = f.dims()[j] as f64 - 1.0;
                    assert!((u[i] - lam * di).abs() < 1e-9 && (u[j] - mu * dj).abs() < 1e-9);
                }
            }
            let e = PlaneSpec::Grid {
                axis,
                index: top + 0.5,
            }
            .resolve(&f)
            .unwrap_err();
            assert!(e.contains("outside the grid's"), "{e}");
        }
        assert!(PlaneSpec::Grid {
            axis: GridAxis::K,
            index: f64::NAN
        }
        .validate()
        .is_err());
    }

    /// A plane that meets the field only at a corner, or a tilted one through a field one
    /// voxel thick (a line), is refused: nothing would be drawn. One through a face, or an
    /// in-plane one through the thin field, is not.
    #[test]
    fn a_plane_meeting_the_field_at_a_point_or_line_is_refused() {
        let f = field(); // dims 3×4×5, spacing (1, 2, 0.5), origin (0, −1, 2)
        let (lo, hi) = f.bounds();
        let corner = PlaneSpec::OriginNormal {
            origin: lo,
            normal: [1.0, 1.0, 1.0],
        };
        let e = corner.resolve(&f).unwrap_err();
        assert!(e.contains("only at a point or along a line"), "{e}");
        let face = PlaneSpec::OriginNormal {
            origin: hi,
            normal: [1.0, 0.0, 0.0],
        };
        assert!(face.resolve(&f).is_ok());
        let thin =
            ScalarField::new([4, 4, 1], [1.0; 3], [0.0; 3], Voxels::U8(vec![0; 16])).unwrap();
        let tilted = PlaneSpec::OriginNormal {
            origin: [1.5, 1.5, 0.0],
            normal: [1.0, 0.0, 1.0],
        };
        let e = tilted.resolve(&thin).unwrap_err();
        assert!(e.contains("only at a point or along a line"), "{e}");
        let flat = PlaneSpec::OriginNormal {
            origin: [1.5, 1.5, 0.0],
            normal: [0.0, 0.0, 1.0],
        };
        assert!(flat.resolve(&thin).is_ok());
    }

    #[test]
    fn ortho_covers_the_cross_section() {
        let p = PlaneSpec::Ortho {
            axis: Axis::Y,
            position: 3.0,
        }
        .resolve(&field())
        .unwrap();
        assert_eq!(p.a, [0.0, 3.0, 2.0]);
        assert_eq!(p.v1, [0.0, 0.0, 2.0]);
        assert_eq!(p.v2, [2.0, 0.0, 0.0]);
        assert!(PlaneSpec::Ortho {
            axis: Axis::Z,
            position: 9.0
        }
        .resolve(&field())
        .is_err());
    }

    #[test]
    fn origin_normal_contains_origin_and_is_perpendicular() {
        let spec = PlaneSpec::OriginNormal {
            origin: [1.0, 2.0, 3.0],
            normal: [1.0, 1.0, 0.5],
        };
        let p = spec.resolve(&field()).unwrap();
        let n = [1.0, 1.0, 0.5];
        assert!(dot(p.v1, n).abs() < 1e-9 && dot(p.v2, n).abs() < 1e-9);
        assert!(dot(sub(p.a, [1.0, 2.0, 3.0]), n).abs() < 1e-9);
        let far = PlaneSpec::OriginNormal {
            origin: [100.0, 0.0, 0.0],
            normal: [1.0, 0.0, 0.0],
        };
        assert!(far.resolve(&field()).is_err());
    }

    #[test]
    fn degenerate_vectors_rejected() {
        let s = PlaneSpec::Vectors {
            a: [0.0; 3],
            v1: [1.0, 0.0, 0.0],
            v2: [2.0, 0.0, 0.0],
        };
        assert!(s.validate().is_err());
    }

    /// v1 × v2 is +axis for X, Y and Z (Y had −ŷ, so a height field on Y sank for f > 0).
    #[test]
    fn ortho_normal_is_plus_axis_for_every_axis() {
        let f = field();
        for (axis, k, pos) in [(Axis::X, 0, 1.0), (Axis::Y, 1, 3.0), (Axis::Z, 2, 3.0)] {
            let p = PlaneSpec::Ortho {
                axis,
                position: pos,
            }
            .resolve(&f)
            .unwrap();
            let mut want = [0.0; 3];
            want[k] = 1.0;
            assert_eq!(p.normal(), want, "{axis:?}");
        }
    }

    /// A position typed as the f32 header prints it (0.3 for 0.30000001192…) is at the bound.
    #[test]
    fn ortho_position_at_the_bound_within_a_tolerance() {
        let z0 = 0.3f32 as f64;
        assert!(z0 > 0.3);
        let f = ScalarField::new(
            [2, 2, 3],
            [1.0, 1.0, 1.0],
            [0.0, 0.0, z0],
            Voxels::U8(vec![0; 12]),
        )
        .unwrap();
        let p = PlaneSpec::Ortho {
            axis: Axis::Z,
            position: 0.3,
        }
        .resolve(&f)
        .unwrap();
        assert_eq!(p.a[2], z0);
        let top = PlaneSpec::Ortho {
            axis: Axis::Z,
            position: z0 + 2.0 + 1e-7,
        };
        assert_eq!(top.resolve(&f).unwrap().a[2], z0 + 2.0);
        for position in [0.3 - 1e-4, z0 + 2.0 + 1e-4] {
            let e = PlaneSpec::Ortho {
                axis: Axis::Z,
                position,
            }
            .resolve(&f)
            .unwrap_err();
            assert!(e.contains("outside the field's Z range"), "{e}");
        }
    }

    /// A Vectors plane that misses the field, or is too thin to draw, is an error like
    /// OriginNormal's and Ortho's (it gave an empty image and mesh with status ok).
    #[test]
    fn vectors_plane_that_misses_the_field_is_an_error() {
        let f = field(); // world box [0, 2] × [−1, 5] × [2, 4]
        let vectors =
            |a: [f64; 3], v1: [f64; 3], v2: [f64; 3]| PlaneSpec::Vectors { a, v1, v2 }.resolve(&f);
        let e = vectors([100.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]).unwrap_err();
        assert!(e.contains("misses the field"), "{e}");
        // Beside the box in x, though its plane cuts it.
        let e = vectors([2.5, -1.0, 2.0], [1.0, 0.0, 0.0], [0.0, 1.0, 1.0]).unwrap_err();
        assert!(e.contains("misses the field"), "{e}");
        // Valid (not parallel) but 1e-9 wide: nothing to draw.
        let e = vectors([1.0, 2.0, 3.0], [1e-9, 0.0, 0.0], [0.0, 1e-9, 0.0]).unwrap_err();
        assert!(e.contains("narrower than 1e-3 voxel"), "{e}");
        // Cutting it partly, lying on a face: fine.
        assert!(vectors([-5.0, -5.0, 3.0], [6.0, 0.0, 0.0], [0.0, 6.0, 0.0]).is_ok());
        assert!(vectors([0.0, -1.0, 2.0], [2.0, 0.0, 0.0], [0.0, 6.0, 0.0]).is_ok());
        // Touching only a corner: nothing to draw (review 34; it had been taken).
        let e = vectors([2.0, 5.0, 4.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]).unwrap_err();
        assert!(e.contains("only at a point or along a line"), "{e}");
    }

    /// The plane of an OriginNormal spec can cut the box's bounding sphere near a corner and
    /// still miss the box.
    #[test]
    fn origin_normal_that_cuts_only_the_bounding_sphere_is_an_error() {
        let f = field(); // centre (1, 2, 3); box support along (1,1,1)/√3: 5/√3 ≈ 2.89
        let s = 1.0 / 3f64.sqrt();
        let at = |d: f64| PlaneSpec::OriginNormal {
            origin: [1.0 + d * s, 2.0 + d * s, 3.0 + d * s],
            normal: [1.0, 1.0, 1.0],
        };
        assert!(at(2.8).resolve(&f).is_ok());
        let e = at(3.1).resolve(&f).unwrap_err();
        assert!(e.contains("misses the field"), "{e}");
    }
}
