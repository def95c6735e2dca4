//! `slice.height_field`: a carpet plot — the slice displaced along its normal by `k·f`,
//! coloured by `f` after interpolation, lit, as a mesh.
//!
//! Kernel: sample the plane on an `nu × nv` grid (trilinear, f64), displace each sample
//! `x(λ, μ) + k·f(x)·n̂`, compute vertex normals from the displaced grid by central
//! differences, and emit two counter-clockwise triangles (seen from +n̂) per grid cell whose
//! four corners lie in the field's domain and have a finite value. A NaN or ±Inf sample
//! (trilinear next to a non-finite voxel, see `ScalarField::sample_index`) is dropped like
//! one outside the domain, and counted in the node's note and info (`non_finite_samples`).
//! A `scale` that would lift the surface more than 10⁶ times the plane's larger side (or
//! beyond f32's range) is refused: f32 positions and the viewer's framing cannot draw it.

use std::sync::Arc;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use voxflow::data::{Mesh, Renderable, ScalarField, SurfaceColoring, SurfaceRenderable};
use voxflow::graph::{
    Inputs, ModuleInfo, NodeError, NodeModule, Outputs, ParamDoc, ParamError, ParamMeta,
    ParamRules, PortSpec, PortType, RunContext, Value,
};

use super::plane::{Plane, PlaneSpec};

/// Largest grid side of a height field.
pub const MAX_RES: usize = 4096;

/// Params of `slice.height_field`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeightFieldParams {
    pub plane: PlaneSpec,
    /// Displacement per unit of field value (world units); `None` = auto: the largest |f|
    /// is lifted by a quarter of the plane's larger side.
    pub scale: Option<f64>,
    /// Grid samples along v1 and v2; 0 = auto: the plane side divided by the field's finest
    /// spacing, plus one (one sample per voxel along a direction of that spacing, more along
    /// coarser ones), 2 – 1024.
    pub resolution: [usize; 2],
    /// Light back faces too.
    pub two_sided: bool,
}

impl Default for HeightFieldParams {
    fn default() -> Self {
        HeightFieldParams {
            plane: PlaneSpec::default(),
            scale: None,
            resolution: [0, 0],
            two_sided: true,
        }
    }
}

impl ParamRules for HeightFieldParams {
    fn validate(&self) -> Result<(), ParamError> {
        self.plane
            .validate()
            .map_err(|e| ParamError::new("plane", e))?;
        if let Some(k) = self.scale {
            if !k.is_finite() {
                return Err(ParamError::new("scale", "must be finite"));
            }
        }
        if self.resolution.iter().any(|&r| r == 1 || r > MAX_RES) {
            return Err(ParamError::new(
                "resolution",
                format!(
                    "each side must be 0 (auto) or 2 – {MAX_RES}, got {:?}",
                    self.resolution
                ),
            ));
        }
        Ok(())
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc {
                name: "plane",
                doc: "Ortho(axis, position) | Vectors(a, v1, v2) | OriginNormal(origin, normal)",
            },
            ParamDoc {
                name: "scale",
                doc: "k in x + k·f·n (finite), or None for auto",
            },
            ParamDoc {
                name: "resolution",
                doc: "(nu, nv): 0 = auto (side / finest spacing + 1, at most 1024), else 2 – 4096",
            },
            ParamDoc {
                name: "two_sided",
                doc: "true | false",
            },
        ]
    }

    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::*;
        let inf = f64::INFINITY;
        let mut m = super::plane::plane_meta();
        m.extend([
            ParamMeta::new(
                "scale",
                "Height scale",
                optional(number(-inf, inf, 0.01, "world units per data unit")),
            )
            .doc("k in x + k·f·n; unset = auto (largest |f| lifted by a quarter of the plane)"),
            ParamMeta::new(
                "resolution",
                "Resolution",
                int_vector_unit(2, 0.0, MAX_RES as f64, "samples"),
            )
            .doc("grid samples along v1, v2: 0 = auto (side / finest spacing + 1), else 2 – 4096"),
            ParamMeta::new("two_sided", "Two-sided", ParamKind::Bool).doc("light back faces too"),
        ]);
        m
    }
}

/// Automatic grid resolution: each plane side divided by the field's finest spacing, plus
/// one, clamped to 2 – 1024. That is one sample per voxel along a direction of the finest
/// spacing and more along coarser ones (finer than the data, never coarser, on every plane
/// orientation: an oblique plane has no single "voxel size" along its edges).
pub fn auto_resolution(field: &ScalarField, plane: &Plane) -> [usize; 2] {
    let h = field
        .spacing()
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    let len = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [plane.v1, plane.v2].map(|v| {
        ((len(v) / h).ceil() as usize)
            .saturating_add(1)
            .clamp(2, 1024)
    })
}

/// Automatic displacement scale: max |f| maps to a quarter of the plane's larger side.
pub fn auto_scale(field: &ScalarField, plane: &Plane) -> f64 {
    let len = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let (lo, hi) = field.value_range();
    let m = lo.abs().max(hi.abs());
    if m > 0.0 {
        0.25 * len(plane.v1).max(len(plane.v2)) / m
    } else {
        0.0
    }
}

/// What the kernel measured besides the mesh.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HeightFieldStats {
    /// Samples inside the domain whose value is NaN or ±Inf (dropped).
    pub non_finite: usize,
    /// Samples outside the field's domain (dropped).
    pub outside: usize,
    /// Largest |k·f| over the kept samples (world units).
    pub max_lift: f64,
}

/// The height-field kernel (pure).
pub fn height_field(field: &ScalarField, plane: &Plane, res: [usize; 2], k: f64) -> Mesh {
    height_field_with_stats(field, plane, res, k).0
}

/// The height-field kernel, with its counts. Samples outside the domain or with a
/// non-finite value are dropped (no vertex, no triangle touching them).
pub fn height_field_with_stats(
    field: &ScalarField,
    plane: &Plane,
    res: [usize; 2],
    k: f64,
) -> (Mesh, HeightFieldStats) {
    let [nu, nv] = res;
    let n = plane.normal();
    // PASS 1: sample and displace (parallel over rows). Err(true): non-finite value,
    // Err(false): outside the domain.
    let raw: Vec<Result<([f64; 3], f64), bool>> = (0..nu * nv)
        .into_par_iter()
        .map(|idx| {
            let (i, j) = (idx % nu, idx / nu);
            let p = plane.point(i as f64 / (nu - 1) as f64, j as f64 / (nv - 1) as f64);
            match field.sample_trilinear(p) {
                None => Err(false),
                Some(f) if !f.is_finite() => Err(true),
                Some(f) => {
                    let d = k * f;
                    Ok(([p[0] + d * n[0], p[1] + d * n[1], p[2] + d * n[2]], f))
                }
            }
        })
        .collect();
    let mut stats = HeightFieldStats::default();
    for r in &raw {
        match r {
            Err(true) => stats.non_finite += 1,
            Err(false) => stats.outside += 1,
            Ok((_, f)) => stats.max_lift = stats.max_lift.max((k * f).abs()),
        }
    }
    let samples: Vec<Option<([f64; 3], f64)>> = raw.into_iter().map(Result::ok).collect();
    // PASS 2: number the valid vertices.
    let mut vid = vec![u32::MAX; nu * nv];
    let mut positions = Vec::new();
    let mut scalars = Vec::new();
    for (idx, s) in samples.iter().enumerate() {
        if let Some((p, f)) = s {
            vid[idx] = positions.len() as u32;
            positions.push(p.map(|v| v as f32));
            scalars.push(*f as f32);
        }
    }
    // PASS 3: normals by central differences on the displaced grid (one-sided at borders
    // and next to invalid samples).
    let pos = |i: usize, j: usize| samples[j * nu + i].map(|s| s.0);
    let mut normals = Vec::with_capacity(positions.len());
    for j in 0..nv {
        for i in 0..nu {
            let Some(c) = pos(i, j) else { continue };
            let du = match (
                i.checked_sub(1).and_then(|a| pos(a, j)),
                (i + 1 < nu).then(|| pos(i + 1, j)).flatten(),
            ) {
                (Some(a), Some(b)) => sub(b, a),
                (None, Some(b)) => sub(b, c),
                (Some(a), None) => sub(c, a),
                (None, None) => plane.v1,
            };
            let dv = match (
                j.checked_sub(1).and_then(|a| pos(i, a)),
                (j + 1 < nv).then(|| pos(i, j + 1)).flatten(),
            ) {
                (Some(a), Some(b)) => sub(b, a),
                (None, Some(b)) => sub(b, c),
                (Some(a), None) => sub(c, a),
                (None, None) => plane.v2,
            };
            let m = cross(du, dv);
            let l = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
            normals.push(if l > 0.0 {
                m.map(|v| (v / l) as f32)
            } else {
                n.map(|v| v as f32)
            });
        }
    }
    // PASS 4: two CCW triangles per complete cell.
    let mut indices = Vec::new();
    for j in 0..nv - 1 {
        for i in 0..nu - 1 {
            let q = [
                vid[j * nu + i],
                vid[j * nu + i + 1],
                vid[(j + 1) * nu + i + 1],
                vid[(j + 1) * nu + i],
            ];
            if q.contains(&u32::MAX) {
                continue;
            }
            indices.extend_from_slice(&[q[0], q[1], q[2], q[0], q[2], q[3]]);
        }
    }
    let mesh = Mesh {
        positions,
        normals,
        indices,
        scalars: Some(scalars),
    };
    (mesh, stats)
}

/// Largest lift, as a multiple of the plane's larger side, that `scale` may give.
pub const MAX_LIFT_RATIO: f64 = 1e6;

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The `slice.height_field` module.
pub struct HeightField;

impl NodeModule for HeightField {
    type Params = HeightFieldParams;
    fn info() -> ModuleInfo {
        ModuleInfo {
            type_id: "slice.height_field",
            name: "Height field",
            type_version: 1,
            doc: "A slice displaced along its normal by k·f, colour-coded and lit (carpet plot).",
            inputs: vec![
                PortSpec::input("field", PortType::Field, "the field to sample"),
                PortSpec::input(
                    "colormap",
                    PortType::Colormap,
                    "colours of f (optional: grey when absent)",
                )
                .optional(),
            ],
            outputs: vec![
                PortSpec::output("surface", PortType::Scene, "the lit surface, for a viewer"),
                PortSpec::output("mesh", PortType::Mesh, "the displaced mesh (scalars = f)"),
            ],
            sink: false,
        }
    }
    fn run(p: &HeightFieldParams, inputs: &Inputs, _: &RunContext) -> Result<Outputs, NodeError> {
        let field = inputs.field("field")?;
        let plane = p.plane.resolve(field)?;
        let auto = auto_resolution(field, &plane);
        let res = [0, 1].map(|a| {
            if p.resolution[a] == 0 {
                auto[a]
            } else {
                p.resolution[a]
            }
        });
        let k = p.scale.unwrap_or_else(|| auto_scale(field, &plane));
        let (mesh, stats) = height_field_with_stats(field, &plane, res, k);
        let len = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let side = len(plane.v1).max(len(plane.v2));
        let f32_ok = mesh.positions.iter().flatten().all(|c| c.is_finite());
        if stats.max_lift.is_nan() || stats.max_lift > MAX_LIFT_RATIO * side || !f32_ok {
            return Err(NodeError::Failed(format!(
                "scale {k:e} lifts the surface by up to {:.3e} (world units), more than {MAX_LIFT_RATIO:e} × the plane's side {side:.3e}{}: use a smaller scale, or None for auto ({:.3e})",
                stats.max_lift,
                if f32_ok { "" } else { ", beyond f32's range" },
                auto_scale(field, &plane)
            )));
        }
        let mesh = Arc::new(mesh);
        let coloring = match inputs.opt_colormap("colormap") {
            Some(tf) => SurfaceColoring::Mapped(tf.clone()),
            None => SurfaceColoring::Solid([0.8, 0.8, 0.8]),
        };
        let r = Renderable::Surface(SurfaceRenderable {
            mesh: mesh.clone(),
            coloring,
            two_sided: p.two_sided,
        });
        let mut out = Outputs::new()
            .with("surface", Value::Scene(Arc::new(r)))
            .with("mesh", Value::Mesh(mesh))
            .with_info("non_finite_samples", stats.non_finite)
            .with_info("outside_samples", stats.outside);
        if stats.non_finite > 0 {
            out = out.with_note(format!(
                "{} of {} samples are NaN or ±Inf (next to non-finite voxels): dropped, with the cells that touch them",
                stats.non_finite,
                res[0] * res[1]
            ));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::modules::slice::plane::Axis;

    fn ramp() -> ScalarField {
        // f = x + 2y on a 5×5×3 grid with spacing 0.5.
        ScalarField::from_fn::<f32>([5, 5, 3], [0.5; 3], [0.0; 3], |p| p[0] + 2.0 * p[1]).unwrap()
    }

    /// A huge (finite, valid) plane from a project file: the resolution saturates at 1024
    /// instead of overflowing.
    #[test]
    fn auto_resolution_of_a_huge_plane_saturates() {
        let f = ramp();
        let plane = Plane {
            a: [0.0; 3],
            v1: [1e300, 0.0, 0.0],
            v2: [0.0, 1e25, 0.0],
        };
        assert_eq!(auto_resolution(&f, &plane), [1024, 1024]);
    }

    #[test]
    fn vertices_are_displaced_by_k_f_along_the_normal() {
        let f = ramp();
        let plane = PlaneSpec::Ortho {
            axis: Axis::Z,
            position: 0.5,
        }
        .resolve(&f)
        .unwrap();
        let m = height_field(&f, &plane, [5, 5], 0.1);
        assert_eq!(m.vertex_count(), 25);
        assert_eq!(m.triangle_count(), 32);
        m.validate().unwrap();
        for (p, s) in m.positions.iter().zip(m.scalars.as_ref().unwrap()) {
            let want = p[0] as f64 + 2.0 * p[1] as f64;
            assert!((*s as f64 - want).abs() < 1e-5);
            assert!((p[2] as f64 - (0.5 + 0.1 * want)).abs() < 1e-5);
        }
        // A planar displaced surface z = 0.5 + 0.1(x + 2y): normal ∝ (−0.1, −0.2, 1).
        let l = (0.01f64 + 0.04 + 1.0).sqrt();
        for n in &m.normals {
            assert!((n[0] as f64 + 0.1 / l).abs() < 1e-5 && (n[2] as f64 - 1.0 / l).abs() < 1e-5);
        }
    }

    #[test]
    fn triangles_face_the_plane_normal() {
        let f = ramp();
        let plane = PlaneSpec::Ortho {
            axis: Axis::Z,
            position: 0.0,
        }
        .resolve(&f)
        .unwrap();
        let m = height_field(&f, &plane, [4, 3], 0.0);
        for t in m.triangles() {
            let [a, b, c] = t.map(|i| m.positions[i as usize].map(|v| v as f64));
            let n = cross(sub(b, a), sub(c, a));
            assert!(n[2] > 0.0);
        }
    }

    #[test]
    fn samples_outside_the_domain_are_dropped() {
        let f = ramp();
        let plane = Plane {
            a: [-1.0, 0.0, 0.0],
            v1: [3.0, 0.0, 0.0],
            v2: [0.0, 2.0, 0.0],
        };
        let m = height_field(&f, &plane, [4, 3], 1.0);
        // λ = 0 lies at x = −1 (outside); the other three columns are inside.
        assert_eq!(m.vertex_count(), 9);
        assert_eq!(m.triangle_count(), 8);
    }

    /// Positive f lifts the carpet toward +axis on every axis (on Y it went toward −Y).
    #[test]
    fn positive_values_lift_toward_plus_axis_on_every_axis() {
        let f = ScalarField::from_fn::<f32>([5, 5, 5], [0.5; 3], [0.0; 3], |p| {
            1.0 + 0.1 * p[0] + 0.05 * p[1]
        })
        .unwrap();
        for (axis, k) in [(Axis::X, 0), (Axis::Y, 1), (Axis::Z, 2)] {
            let plane = PlaneSpec::Ortho {
                axis,
                position: 1.0,
            }
            .resolve(&f)
            .unwrap();
            let m = height_field(&f, &plane, [5, 5], 1.0);
            assert_eq!(m.vertex_count(), 25);
            for (p, s) in m.positions.iter().zip(m.scalars.as_ref().unwrap()) {
                let lift = p[k] as f64 - 1.0;
                assert!(
                    (lift - *s as f64).abs() < 1e-5,
                    "{axis:?}: lift {lift}, f {s}"
                );
            }
        }
    }

    fn run_node(field: ScalarField, p: &HeightFieldParams) -> Result<Outputs, NodeError> {
        let inputs = Inputs::from_values(vec![("field", vec![Value::Field(Arc::new(field))])]);
        voxflow::graph::run_alone::<HeightField>(p, &inputs)
    }

    /// One +Inf and one NaN voxel: the samples next to them are dropped like samples outside
    /// the domain (they had given NaN/Inf vertices, which blanked the viewer), with a note.
    #[test]
    fn non_finite_samples_are_dropped_and_noted() {
        let mut v: Vec<f32> = (0..7 * 5 * 3).map(|i| (i % 7) as f32).collect();
        v[3 + 7 * (2 + 5)] = f32::INFINITY; // (3, 2, 1)
        v[5 + 7 * (1 + 5)] = f32::NAN; // (5, 1, 1)
        let f =
            ScalarField::new([7, 5, 3], [1.0; 3], [0.0; 3], voxflow::data::Voxels::F32(v)).unwrap();
        let plane = PlaneSpec::Ortho {
            axis: Axis::Z,
            position: 1.0,
        }
        .resolve(&f)
        .unwrap();
        // Samples every half voxel: (3, 2) has 3 × 3 samples touching it, (5, 1) as well.
        let m = height_field(&f, &plane, [13, 9], 0.1);
        m.validate().unwrap();
        assert!(m.positions.iter().flatten().all(|c| c.is_finite()));
        assert!(m.scalars.as_ref().unwrap().iter().all(|s| s.is_finite()));
        assert_eq!(m.vertex_count(), 13 * 9 - 18);
        // 96 cells; the cells touching a dropped sample: 4 × 4 around each.
        assert_eq!(m.triangle_count(), 2 * (96 - 32));
        let p = HeightFieldParams {
            plane: PlaneSpec::Ortho {
                axis: Axis::Z,
                position: 1.0,
            },
            scale: Some(0.1),
            resolution: [13, 9],
            two_sided: true,
        };
        let out = run_node(f, &p).unwrap();
        assert_eq!(out.info()["non_finite_samples"], 18);
        assert!(
            out.notes
                .iter()
                .any(|n| n.contains("18 of 117 samples are NaN or ±Inf")),
            "{:?}",
            out.notes
        );
    }

    /// A finite scale that lifts the surface far beyond the plane (1e38 sent the vertices to
    /// f32's limit and the viewer lost the whole scene) is refused with the auto scale named.
    #[test]
    fn a_huge_scale_is_refused() {
        for k in [1e38, 1e30, -1e39] {
            let p = HeightFieldParams {
                plane: PlaneSpec::Ortho {
                    axis: Axis::Z,
                    position: 0.5,
                },
                scale: Some(k),
                ..Default::default()
            };
            let e = run_node(ramp(), &p).unwrap_err().to_string();
            assert!(
                e.contains("lifts the surface") && e.contains("None for auto"),
                "{e}"
            );
        }
        let p = HeightFieldParams {
            plane: PlaneSpec::Ortho {
                axis: Axis::Z,
                position: 0.5,
            },
            scale: Some(1e4),
            ..Default::default()
        };
        assert!(run_node(ramp(), &p).is_ok());
    }
}
