//! Plane geometry shared by the slice modules: a plane is the parallelogram
//! `x(λ, μ) = a + λ·v1 + μ·v2`, λ, μ ∈ [0, 1], in world coordinates.

use serde::{Deserialize, Serialize};
use voxflow::data::ScalarField;

/// A grid axis.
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

/// How a slice plane is given.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum PlaneSpec {
    /// Perpendicular to a grid axis at a world coordinate along it.
    Ortho { axis: Axis, position: f64 },
    /// `a + λ·v1 + μ·v2` directly (world units; λ, μ ∈ [0, 1]).
    Vectors {
        a: [f64; 3],
        v1: [f64; 3],
        v2: [f64; 3],
    },
    /// Through `origin` with `normal`; the drawn square covers the field's cross-section.
    OriginNormal { origin: [f64; 3], normal: [f64; 3] },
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
                &["Ortho", "Vectors", "OriginNormal"],
                &[
                    r#"{"Ortho": {"axis": "Z", "position": 0.0}}"#,
                    r#"{"Vectors": {"a": [-1.0, -1.0, 0.0], "v1": [2.0, 0.0, 0.0], "v2": [0.0, 2.0, 0.0]}}"#,
                    r#"{"OriginNormal": {"origin": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]}}"#,
                ],
            ),
        )
        .doc("axis-aligned, a + λ·v1 + μ·v2 (λ, μ ∈ [0, 1]), or origin + normal"),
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
                if position < lo[k] || position > hi[k] {
                    return Err(format!(
                        "position {position} is outside the field's {:?} range [{}, {}]",
                        axis, lo[k], hi[k]
                    ));
                }
                let (i, j) = match axis {
                    Axis::X => (1, 2),
                    Axis::Y => (0, 2),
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
            PlaneSpec::Vectors { a, v1, v2 } => Ok(Plane { a, v1, v2 }),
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
                Ok(Plane {
                    a,
                    v1: scale(u, size),
                    v2: scale(w, size),
                })
            }
        }
    }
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

    #[test]
    fn ortho_covers_the_cross_section() {
        let p = PlaneSpec::Ortho {
            axis: Axis::Y,
            position: 3.0,
        }
        .resolve(&field())
        .unwrap();
        assert_eq!(p.a, [0.0, 3.0, 2.0]);
        assert_eq!(p.v1, [2.0, 0.0, 0.0]);
        assert_eq!(p.v2, [0.0, 0.0, 2.0]);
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
}
