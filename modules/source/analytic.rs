//! `source.analytic`: fields sampled from closed-form functions — the test subjects whose
//! true surfaces and values are known (sphere distance field, Marschner–Lobb, torus, sum of
//! Gaussians, seeded value noise).
//!
//! Marschner–Lobb: S. R. Marschner, R. J. Lobb, "An evaluation of reconstruction filters for
//! volume rendering", IEEE Visualization 1994 — defined on [−1, 1]³ with f_M = 6, α = 0.25.

use serde::{Deserialize, Serialize};
use voxflow::data::{ScalarField, VoxelType};
use voxflow::graph::{
    Inputs, ModuleInfo, NodeError, NodeModule, Outputs, ParamDoc, ParamError, ParamMeta,
    ParamRules, PortSpec, PortType, RunContext, Value,
};

/// A Gaussian blob `amplitude · exp(−|p − centre|² / (2σ²))`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Gaussian {
    pub centre: [f64; 3],
    pub sigma: f64,
    pub amplitude: f64,
}

/// The analytic function to sample.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Shape {
    /// Signed distance to a sphere: `|p − centre| − radius` (negative inside).
    Sphere { centre: [f64; 3], radius: f64 },
    /// The Marschner–Lobb test signal, values in [0, 1].
    MarschnerLobb { fm: f64, alpha: f64 },
    /// Signed distance to a torus around the Z axis: `√((ρ − major)² + z²) − minor`.
    Torus { major: f64, minor: f64 },
    /// Sum of Gaussian blobs.
    Gaussians(Vec<Gaussian>),
    /// Smooth value noise in [−1, 1]: `octaves` octaves from `frequency` lattice cells per
    /// unit length, deterministic for a seed.
    Noise {
        seed: u64,
        frequency: f64,
        octaves: u32,
    },
}

impl Default for Shape {
    fn default() -> Self {
        Shape::MarschnerLobb {
            fm: 6.0,
            alpha: 0.25,
        }
    }
}

/// Params of `source.analytic`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AnalyticParams {
    pub shape: Shape,
    /// Samples per axis (≥ 2 each).
    pub dims: [usize; 3],
    /// World box `(min, max)` covered by the voxel centres.
    pub bounds: ([f64; 3], [f64; 3]),
    /// Stored type of the output; values are `offset + scale · f` rounded and saturated for
    /// integer types; in f32, values beyond ±3.4e38 become ±Inf (a note counts them).
    pub voxel_type: VoxelType,
    pub scale: f64,
    pub offset: f64,
}

impl Default for AnalyticParams {
    fn default() -> Self {
        AnalyticParams {
            shape: Shape::default(),
            dims: [64, 64, 64],
            bounds: ([-1.0; 3], [1.0; 3]),
            voxel_type: VoxelType::F32,
            scale: 1.0,
            offset: 0.0,
        }
    }
}

/// Largest voxel count a source may allocate (2³¹, 8 GiB of f32).
pub const MAX_VOXELS: usize = 1 << 31;

impl ParamRules for AnalyticParams {
    fn validate(&self) -> Result<(), ParamError> {
        if self.dims.iter().any(|&d| d < 2) {
            return Err(ParamError::new(
                "dims",
                format!("each axis needs ≥ 2 samples, got {:?}", self.dims),
            ));
        }
        match voxflow::data::checked_voxel_count(self.dims) {
            Some(n) if n <= MAX_VOXELS => {}
            _ => {
                return Err(ParamError::new(
                    "dims",
                    format!("{:?} exceeds the limit of {MAX_VOXELS} voxels", self.dims),
                ))
            }
        }
        let (lo, hi) = self.bounds;
        if (0..3).any(|a| !(lo[a].is_finite() && hi[a].is_finite() && lo[a] < hi[a])) {
            return Err(ParamError::new(
                "bounds",
                format!("need finite min < max per axis, got {:?}", self.bounds),
            ));
        }
        if !self.scale.is_finite() || !self.offset.is_finite() {
            return Err(ParamError::new("scale", "scale and offset must be finite"));
        }
        match &self.shape {
            Shape::Sphere { radius, centre } => {
                if !(radius.is_finite() && *radius > 0.0) || centre.iter().any(|c| !c.is_finite()) {
                    return Err(ParamError::new(
                        "shape",
                        "sphere radius must be > 0 and centre finite",
                    ));
                }
            }
            Shape::MarschnerLobb { fm, alpha } => {
                if !(fm.is_finite() && alpha.is_finite() && *alpha >= 0.0) {
                    return Err(ParamError::new(
                        "shape",
                        "Marschner–Lobb needs finite fm and alpha ≥ 0",
                    ));
                }
            }
            Shape::Torus { major, minor } => {
                if !(major.is_finite() && minor.is_finite() && *minor > 0.0 && *major > *minor) {
                    return Err(ParamError::new("shape", "torus needs major > minor > 0"));
                }
            }
            Shape::Gaussians(g) => {
                if g.iter()
                    .any(|g| !(g.sigma.is_finite() && g.sigma > 0.0 && g.amplitude.is_finite()))
                {
                    return Err(ParamError::new(
                        "shape",
                        "every Gaussian needs sigma > 0 and a finite amplitude",
                    ));
                }
            }
            Shape::Noise {
                frequency, octaves, ..
            } => {
                if !(frequency.is_finite() && *frequency > 0.0) || *octaves == 0 || *octaves > 12 {
                    return Err(ParamError::new(
                        "shape",
                        "noise needs frequency > 0 and 1 – 12 octaves",
                    ));
                }
            }
        }
        Ok(())
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc { name: "shape", doc: "Sphere(centre, radius) | MarschnerLobb(fm, alpha) | Torus(major, minor) | Gaussians([..]) | Noise(seed, frequency, octaves)" },
            ParamDoc { name: "dims", doc: "samples per axis, each ≥ 2, product ≤ 2^31" },
            ParamDoc { name: "bounds", doc: "world (min, max) of the voxel centres, min < max" },
            ParamDoc { name: "voxel_type", doc: "U8 | U16 | I16 | F32" },
            ParamDoc { name: "scale", doc: "stored value = offset + scale · f (finite)" },
            ParamDoc { name: "offset", doc: "see scale" },
        ]
    }
    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::{units::*, *};
        let inf = f64::INFINITY;
        vec![
            ParamMeta::new(
                "shape",
                "Shape",
                variant(
                    &["Sphere", "MarschnerLobb", "Torus", "Gaussians", "Noise"],
                    &[
                        r#"{"Sphere": {"centre": [0.0, 0.0, 0.0], "radius": 0.5}}"#,
                        r#"{"MarschnerLobb": {"fm": 6.0, "alpha": 0.25}}"#,
                        r#"{"Torus": {"major": 0.6, "minor": 0.25}}"#,
                        r#"{"Gaussians": [{"centre": [0.0, 0.0, 0.0], "sigma": 0.3, "amplitude": 1.0}]}"#,
                        r#"{"Noise": {"seed": 1, "frequency": 4.0, "octaves": 3}}"#,
                    ],
                ),
            )
            .doc("the analytic function sampled on the grid"),
            ParamMeta::new("shape.Sphere.centre", "Centre", vector(3, -inf, inf, 0.01, WORLD)),
            ParamMeta::new("shape.Sphere.radius", "Radius", number(1e-3, 1e3, 0.01, WORLD))
                .doc("f = |p − centre| − radius, negative inside"),
            ParamMeta::new("shape.MarschnerLobb.fm", "f_M", number(0.0, 20.0, 0.1, ""))
                .doc("frequency of the radial ripples (6 in the paper)"),
            ParamMeta::new("shape.MarschnerLobb.alpha", "α", number(0.0, 10.0, 0.01, ""))
                .doc("ripple amplitude (0.25 in the paper), ≥ 0"),
            ParamMeta::new("shape.Torus.major", "Major radius", number(1e-3, 1e3, 0.01, WORLD))
                .doc("ring radius, > minor"),
            ParamMeta::new("shape.Torus.minor", "Minor radius", number(1e-3, 1e3, 0.01, WORLD))
                .doc("tube radius, 0 < minor < major"),
            ParamMeta::new("shape.Gaussians", "Blobs", custom("gaussian_list"))
                .doc("[(centre, sigma > 0, amplitude), ..]"),
            ParamMeta::new("shape.Noise.seed", "Seed", integer(0.0, 9_007_199_254_740_991.0)),
            ParamMeta::new(
                "shape.Noise.frequency",
                "Frequency",
                log_number(1e-2, 1e3, "cells / world unit"),
            ),
            ParamMeta::new("shape.Noise.octaves", "Octaves", integer(1.0, 12.0)),
            ParamMeta::new("dims", "Samples", int_vector_unit(3, 2.0, 1024.0, VOXELS))
                .doc("samples per axis, each ≥ 2, product ≤ 2^31"),
            ParamMeta::new("bounds.0", "Box min", vector(3, -inf, inf, 0.01, WORLD))
                .doc("world position of the first voxel centre, < box max"),
            ParamMeta::new("bounds.1", "Box max", vector(3, -inf, inf, 0.01, WORLD))
                .doc("world position of the last voxel centre, > box min"),
            ParamMeta::new("voxel_type", "Voxel type", choice(&["U8", "U16", "I16", "F32"]))
                .doc("stored type; integer types round and saturate offset + scale · f"),
            ParamMeta::new("scale", "Scale", number(-inf, inf, 0.01, ""))
                .doc("stored value = offset + scale · f"),
            ParamMeta::new("offset", "Offset", number(-inf, inf, 0.01, "")),
        ]
    }
}

/// Marschner–Lobb signal at `p`.
pub fn marschner_lobb(p: [f64; 3], fm: f64, alpha: f64) -> f64 {
    use std::f64::consts::PI;
    let r = (p[0] * p[0] + p[1] * p[1]).sqrt();
    let rho_r = (2.0 * PI * fm * (PI * r / 2.0).cos()).cos();
    (1.0 - (PI * p[2] / 2.0).sin() + alpha * (1.0 + rho_r)) / (2.0 * (1.0 + alpha))
}

fn hash3(seed: u64, x: i64, y: i64, z: i64) -> f64 {
    // SplitMix64 over the lattice coordinates: deterministic and well mixed.
    let mut h = seed
        ^ (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (z as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^= h >> 31;
    (h >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}

fn value_noise(seed: u64, p: [f64; 3]) -> f64 {
    let c = p.map(f64::floor);
    let f = [0, 1, 2].map(|a| {
        let t = p[a] - c[a];
        t * t * (3.0 - 2.0 * t)
    });
    let (x, y, z) = (c[0] as i64, c[1] as i64, c[2] as i64);
    let mut acc = 0.0;
    for dz in 0..2 {
        for dy in 0..2 {
            for dx in 0..2 {
                let w = (if dx == 1 { f[0] } else { 1.0 - f[0] })
                    * (if dy == 1 { f[1] } else { 1.0 - f[1] })
                    * (if dz == 1 { f[2] } else { 1.0 - f[2] });
                // Wrapping: `p` far from the origin (a huge frequency) saturates the lattice
                // coordinate at i64::MAX; the hash only needs distinct neighbours.
                acc += w * hash3(
                    seed,
                    x.wrapping_add(dx),
                    y.wrapping_add(dy),
                    z.wrapping_add(dz),
                );
            }
        }
    }
    acc
}

/// The analytic function of a shape at world position `p`.
pub fn eval(shape: &Shape, p: [f64; 3]) -> f64 {
    match shape {
        Shape::Sphere { centre, radius } => {
            let d = [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]];
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() - radius
        }
        Shape::MarschnerLobb { fm, alpha } => marschner_lobb(p, *fm, *alpha),
        Shape::Torus { major, minor } => {
            let rho = (p[0] * p[0] + p[1] * p[1]).sqrt();
            ((rho - major).powi(2) + p[2] * p[2]).sqrt() - minor
        }
        Shape::Gaussians(gs) => gs
            .iter()
            .map(|g| {
                let d2: f64 = (0..3).map(|a| (p[a] - g.centre[a]).powi(2)).sum();
                g.amplitude * (-d2 / (2.0 * g.sigma * g.sigma)).exp()
            })
            .sum(),
        Shape::Noise {
            seed,
            frequency,
            octaves,
        } => {
            let (mut sum, mut amp, mut norm, mut freq) = (0.0, 1.0, 0.0, *frequency);
            for o in 0..*octaves {
                sum += amp * value_noise(seed.wrapping_add(o as u64), p.map(|v| v * freq));
                norm += amp;
                amp *= 0.5;
                freq *= 2.0;
            }
            sum / norm
        }
    }
}

/// Samples the shape on the grid described by the params (the kernel).
pub fn generate(p: &AnalyticParams) -> Result<ScalarField, String> {
    let (lo, hi) = p.bounds;
    let spacing = [0, 1, 2].map(|a| (hi[a] - lo[a]) / (p.dims[a] - 1) as f64);
    let f = |x: [f64; 3]| p.offset + p.scale * eval(&p.shape, x);
    let r = match p.voxel_type {
        VoxelType::U8 => ScalarField::from_fn::<u8>(p.dims, spacing, lo, f),
        VoxelType::U16 => ScalarField::from_fn::<u16>(p.dims, spacing, lo, f),
        VoxelType::I16 => ScalarField::from_fn::<i16>(p.dims, spacing, lo, f),
        VoxelType::F32 => ScalarField::from_fn::<f32>(p.dims, spacing, lo, f),
    };
    r.map_err(|e| e.to_string())
}

/// The `source.analytic` module.
pub struct Analytic;

impl NodeModule for Analytic {
    type Params = AnalyticParams;
    fn info() -> ModuleInfo {
        ModuleInfo {
            type_id: "source.analytic",
            name: "Analytic field",
            type_version: 1,
            doc: "A scalar field sampled from a closed-form function (sphere SDF, Marschner–Lobb, torus, Gaussians, noise).",
            inputs: vec![],
            outputs: vec![PortSpec::output("field", PortType::Field, "the sampled field")],
            sink: false,
        }
    }
    fn run(p: &AnalyticParams, _: &Inputs, _: &RunContext) -> Result<Outputs, NodeError> {
        let field = generate(p)?;
        // f32 output: offset + scale·f beyond f32's range (scale 1e39 is finite and valid)
        // is stored as ±Inf; integer outputs saturate instead.
        let non_finite = field.stats().non_finite;
        let mut out = Outputs::new();
        if non_finite > 0 {
            out = out.with_note(format!(
                "{non_finite} of {} voxels are ±Inf or NaN: offset + scale·f is beyond f32's range (±3.4e38) there",
                field.len()
            ));
        }
        Ok(out.with("field", Value::Field(std::sync::Arc::new(field))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A huge (but finite) noise frequency saturates the lattice coordinates; no overflow.
    #[test]
    fn noise_with_huge_frequency_does_not_overflow() {
        let shape = Shape::Noise {
            seed: 1,
            frequency: 1e300,
            octaves: 12,
        };
        for p in [
            [1.0, 1.0, 1.0],
            [-1.0, 0.5, 1.0],
            [f64::MAX, 0.0, -f64::MAX],
        ] {
            let _ = eval(&shape, p);
        }
    }

    #[test]
    fn marschner_lobb_known_values() {
        // At the origin: ρr(0) = cos(2π·6) = 1 → (1 − 0 + 0.25·2) / 2.5 = 0.6.
        assert!((marschner_lobb([0.0; 3], 6.0, 0.25) - 0.6).abs() < 1e-12);
        // At z = 1, r = 1: sin(π/2) = 1, ρr = cos(0) = 1 → 0.5 / 2.5 = 0.2.
        assert!((marschner_lobb([1.0, 0.0, 1.0], 6.0, 0.25) - 0.2).abs() < 1e-12);
    }

    #[test]
    fn generate_places_samples_on_the_bounds() {
        let p = AnalyticParams {
            shape: Shape::Sphere {
                centre: [0.0; 3],
                radius: 0.5,
            },
            dims: [5, 5, 5],
            ..Default::default()
        };
        let f = generate(&p).unwrap();
        assert_eq!(f.spacing(), [0.5; 3]);
        assert!((f.value(2, 2, 2) + 0.5).abs() < 1e-7);
        assert!((f.value(4, 2, 2) - 0.5).abs() < 1e-7);
        assert_eq!(f.bounds(), ([-1.0; 3], [1.0; 3]));
    }

    #[test]
    fn integer_output_saturates() {
        let p = AnalyticParams {
            voxel_type: VoxelType::U8,
            scale: 1000.0,
            dims: [4, 4, 4],
            ..Default::default()
        };
        let f = generate(&p).unwrap();
        assert_eq!(f.value_range().1, 255.0);
    }

    #[test]
    fn noise_is_deterministic_and_bounded() {
        let s = Shape::Noise {
            seed: 7,
            frequency: 3.0,
            octaves: 4,
        };
        let a = eval(&s, [0.3, 0.2, 0.1]);
        assert_eq!(a, eval(&s, [0.3, 0.2, 0.1]));
        for i in 0..200 {
            let v = eval(&s, [i as f64 * 0.137, i as f64 * 0.071, 0.5]);
            assert!((-1.0..=1.0).contains(&v));
        }
    }

    #[test]
    fn validation_rejects_bad_params() {
        let bad = |p: AnalyticParams| p.validate().unwrap_err().field;
        assert_eq!(
            bad(AnalyticParams {
                dims: [1, 4, 4],
                ..Default::default()
            }),
            "dims"
        );
        assert_eq!(
            bad(AnalyticParams {
                dims: [100_000; 3],
                ..Default::default()
            }),
            "dims"
        );
        assert_eq!(
            bad(AnalyticParams {
                bounds: ([0.0; 3], [0.0; 3]),
                ..Default::default()
            }),
            "bounds"
        );
        assert_eq!(
            bad(AnalyticParams {
                shape: Shape::Torus {
                    major: 0.1,
                    minor: 0.5
                },
                ..Default::default()
            }),
            "shape"
        );
    }

    /// A finite but huge scale overflows f32: the voxels become ±Inf, with a note.
    #[test]
    fn overflowing_f32_voxels_are_noted() {
        let p = AnalyticParams {
            scale: 1e39,
            ..Default::default()
        };
        let inputs = Inputs::from_values(vec![]);
        let out = voxflow::graph::run_alone::<Analytic>(&p, &inputs).unwrap();
        assert!(
            out.notes.iter().any(|n| n.contains("beyond f32's range")),
            "{:?}",
            out.notes
        );
        let out =
            voxflow::graph::run_alone::<Analytic>(&AnalyticParams::default(), &inputs).unwrap();
        assert!(out.notes.is_empty());
    }
}
