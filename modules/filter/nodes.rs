//! Node wrappers of the filters: validate params at load time, run the kernel, wrap the
//! result. One input `field` (two, `f` and `g`, for combine), one output `field`.

use std::sync::Arc;

use voxflow::data::ScalarField;
use voxflow::graph::{
    Inputs, ModuleInfo, NodeError, NodeModule, Outputs, ParamDoc, ParamError, ParamMeta,
    ParamRules, PortSpec, PortType, RunContext, Value,
};

use super::*;

const OUTPUT_TYPES: &[&str] = &["F32", "SameAsInput", "U8", "U16", "I16"];

fn output_type_meta() -> ParamMeta {
    ParamMeta::new(
        "output_type",
        "Output type",
        voxflow::graph::meta::choice(OUTPUT_TYPES),
    )
    .doc("voxel type of the result; integer types round and saturate, NaN reads 0 (a note says how many NaN/Inf voxels the input had)")
}

fn units_meta(doc: &'static str) -> ParamMeta {
    ParamMeta::new(
        "units",
        "Units",
        voxflow::graph::meta::choice(&["World", "Index"]),
    )
    .doc(doc)
}

fn finite3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl ParamRules for ResampleParams {
    fn validate(&self) -> Result<(), ParamError> {
        match self.target {
            ResampleTarget::Dims(d) => {
                if d.contains(&0) {
                    return Err(ParamError::new(
                        "target",
                        format!("dims must be ≥ 1, got {d:?}"),
                    ));
                }
                match voxflow::data::checked_voxel_count(d) {
                    Some(n) if n <= MAX_OUTPUT_VOXELS => {}
                    _ => {
                        return Err(ParamError::new(
                            "target",
                            format!("{d:?} exceeds {MAX_OUTPUT_VOXELS} voxels"),
                        ))
                    }
                }
            }
            ResampleTarget::Spacing(s) => {
                if !(finite3(&s) && s.iter().all(|v| *v > 0.0)) {
                    return Err(ParamError::new(
                        "target",
                        format!("spacing must be finite and > 0, got {s:?}"),
                    ));
                }
            }
        }
        Ok(())
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc { name: "target", doc: "Dims((nx, ny, nz)) each ≥ 1 | Spacing((sx, sy, sz)) each > 0, per grid axis i, j, k (as the file's voxel size); the box of voxel centres is kept" },
            ParamDoc { name: "interpolation", doc: "Nearest | Linear | Cubic (Catmull–Rom)" },
            ParamDoc { name: "output_type", doc: "F32 | SameAsInput | U8 | U16 | I16" },
        ]
    }

    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::{units::*, *};
        let inf = f64::INFINITY;
        vec![
            ParamMeta::new(
                "target",
                "Target grid",
                variant(
                    &["Dims", "Spacing"],
                    &[
                        r#"{"Dims": [64, 64, 64]}"#,
                        r#"{"Spacing": [1.0, 1.0, 1.0]}"#,
                    ],
                ),
            )
            .doc("output dims or output spacing; the box of voxel centres is kept"),
            ParamMeta::new(
                "target.Dims",
                "Dims",
                int_vector_unit(3, 1.0, 1024.0, VOXELS),
            )
            .doc("output samples per axis, each ≥ 1"),
            ParamMeta::new(
                "target.Spacing",
                "Spacing",
                vector(3, 1e-6, inf, 0.01, WORLD),
            )
            .doc("output voxel size per axis, each > 0"),
            ParamMeta::new(
                "interpolation",
                "Interpolation",
                choice(&["Nearest", "Linear", "Cubic"]),
            )
            .doc("Nearest for label maps; Cubic is Catmull–Rom"),
            output_type_meta(),
        ]
    }
}

impl ParamRules for SmoothParams {
    fn validate(&self) -> Result<(), ParamError> {
        if !(finite3(&self.sigma) && self.sigma.iter().all(|s| *s >= 0.0)) {
            return Err(ParamError::new(
                "sigma",
                format!("each σ must be finite and ≥ 0, got {:?}", self.sigma),
            ));
        }
        if !(self.radius.is_finite() && (0.5..=20.0).contains(&self.radius)) {
            return Err(ParamError::new(
                "radius",
                format!("must be 0.5 – 20 (multiples of σ), got {}", self.radius),
            ));
        }
        Ok(())
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc {
                name: "sigma",
                doc: "(σx, σy, σz) ≥ 0 in `units`; 0 leaves an axis alone",
            },
            ParamDoc {
                name: "units",
                doc: "World | Index",
            },
            ParamDoc {
                name: "radius",
                doc: "kernel half-width in σ, 0.5 – 20",
            },
            ParamDoc {
                name: "border",
                doc: "Clamp | Mirror | Renormalize",
            },
            ParamDoc {
                name: "output_type",
                doc: "F32 | SameAsInput | U8 | U16 | I16",
            },
        ]
    }

    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::*;
        vec![
            ParamMeta::new(
                "sigma",
                "σ",
                vector(3, 0.0, 100.0, 0.1, "world units | voxels"),
            )
            .doc("standard deviation per axis in `units`; 0 leaves an axis alone"),
            units_meta("units of σ: world (the field's spacing units) or voxels"),
            ParamMeta::new("radius", "Radius", number(0.5, 20.0, 0.5, units::SIGMA))
                .doc("kernel half-width in multiples of σ"),
            ParamMeta::new(
                "border",
                "Border",
                choice(&["Clamp", "Mirror", "Renormalize"]),
            )
            .doc("replicate, reflect, or drop and renormalise the taps outside"),
            output_type_meta(),
        ]
    }
}

impl ParamRules for GradientParams {
    fn docs() -> Vec<ParamDoc> {
        vec![ParamDoc {
            name: "output_type",
            doc: "F32 | SameAsInput | U8 | U16 | I16",
        }]
    }

    fn meta() -> Vec<ParamMeta> {
        vec![output_type_meta()]
    }
}

impl ParamRules for CropParams {
    fn validate(&self) -> Result<(), ParamError> {
        if self.min.iter().chain(&self.max).any(|v| v.is_nan()) {
            return Err(ParamError::new("min", "min and max must not be NaN"));
        }
        if (0..3).any(|a| self.min[a] > self.max[a]) {
            return Err(ParamError::new(
                "min",
                format!(
                    "min {:?} must be ≤ max {:?} on every axis",
                    self.min, self.max
                ),
            ));
        }
        Ok(())
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc {
                name: "units",
                doc: "World | Index",
            },
            ParamDoc {
                name: "min",
                doc: "(x, y, z) lower corner, ≤ max",
            },
            ParamDoc {
                name: "max",
                doc: "(x, y, z) upper corner",
            },
        ]
    }

    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::*;
        let inf = f64::INFINITY;
        vec![
            units_meta("units of min and max: world coordinates or voxel indices"),
            ParamMeta::new(
                "min",
                "Min corner",
                vector(3, -inf, inf, 1.0, "world units | voxels"),
            )
            .doc("lower corner (inclusive), ≤ max"),
            ParamMeta::new(
                "max",
                "Max corner",
                vector(3, -inf, inf, 1.0, "world units | voxels"),
            )
            .doc("upper corner (inclusive)"),
        ]
    }
}

impl ParamRules for WindowParams {
    fn validate(&self) -> Result<(), ParamError> {
        let ok = match self.mode {
            WindowMode::Cast => true,
            // ±∞ is a one-sided clamp (the kernel's contract); NaN is no bound.
            WindowMode::Clamp { min, max } => !min.is_nan() && !max.is_nan() && min <= max,
            WindowMode::WindowLevel { window, level, .. } => {
                window.is_finite() && window > 0.0 && level.is_finite()
            }
            WindowMode::Rescale { from, .. } => match from {
                InputRange::Data => true,
                // The kernel maps low..high: a reversed input range is refused here, where
                // `voxflow check` sees it (an inverted map is asked for by a reversed `to`).
                InputRange::Range(a, b) => a.is_finite() && b.is_finite() && a < b,
            },
        };
        let to_ok = match self.mode {
            WindowMode::WindowLevel { to, .. } | WindowMode::Rescale { to, .. } => match to {
                OutputRange::TypeRange => true,
                OutputRange::Range(a, b) => a.is_finite() && b.is_finite(),
            },
            _ => true,
        };
        if !(ok && to_ok) {
            return Err(ParamError::new(
                "mode",
                format!(
                    "{:?}: bounds must be numbers, min ≤ max (Clamp: ±inf for one side), window > 0, a Rescale input range low < high (a reversed output range inverts), other bounds finite",
                    self.mode
                ),
            ));
        }
        Ok(())
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc { name: "mode", doc: "Cast | Clamp(min, max) | WindowLevel(window > 0, level, to: TypeRange | Range(a, b)) | Rescale(from: Data | Range(a, b), to)" },
            ParamDoc { name: "output_type", doc: "SameAsInput | F32 | U8 | U16 | I16" },
        ]
    }

    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::*;
        let inf = f64::INFINITY;
        let to = || {
            variant(
                &["TypeRange", "Range"],
                &[r#""TypeRange""#, r#"{"Range": [0.0, 1.0]}"#],
            )
        };
        vec![
            ParamMeta::new(
                "mode",
                "Mode",
                variant(
                    &["Cast", "Clamp", "WindowLevel", "Rescale"],
                    &[
                        r#""Cast""#,
                        r#"{"Clamp": {"min": 0.0, "max": 1.0}}"#,
                        r#"{"WindowLevel": {"window": 400.0, "level": 40.0, "to": "TypeRange"}}"#,
                        r#"{"Rescale": {"from": "Data", "to": "TypeRange"}}"#,
                    ],
                ),
            )
            .doc("cast only, clamp, window/level, or rescale one interval onto another"),
            ParamMeta::new("mode.Clamp.min", "Min", number(-inf, inf, 0.01, "")),
            ParamMeta::new("mode.Clamp.max", "Max", number(-inf, inf, 0.01, "")).doc("≥ min"),
            ParamMeta::new(
                "mode.WindowLevel.window",
                "Window",
                number(1e-9, inf, 1.0, ""),
            )
            .doc("width of the mapped interval, > 0 (data units)"),
            ParamMeta::new(
                "mode.WindowLevel.level",
                "Level",
                number(-inf, inf, 1.0, ""),
            )
            .doc("centre of the mapped interval (data units)"),
            ParamMeta::new("mode.WindowLevel.to", "Output range", to())
                .doc("the output type's range, or (at low, at high); reversed inverts"),
            ParamMeta::new(
                "mode.WindowLevel.to.Range",
                "Output",
                vector(2, -inf, inf, 0.01, ""),
            ),
            ParamMeta::new(
                "mode.Rescale.from",
                "Input range",
                variant(
                    &["Data", "Range"],
                    &[r#""Data""#, r#"{"Range": [0.0, 1.0]}"#],
                ),
            )
            .doc("the field's finite min – max, or (low, high) with low ≠ high"),
            ParamMeta::new(
                "mode.Rescale.from.Range",
                "Input",
                vector(2, -inf, inf, 0.01, ""),
            ),
            ParamMeta::new("mode.Rescale.to", "Output range", to()),
            ParamMeta::new(
                "mode.Rescale.to.Range",
                "Output",
                vector(2, -inf, inf, 0.01, ""),
            ),
            ParamMeta::new(
                "output_type",
                "Output type",
                choice(&["SameAsInput", "F32", "U8", "U16", "I16"]),
            )
            .doc("voxel type of the result; integer types round and saturate, NaN reads 0 (a note says how many NaN/Inf voxels the input had)"),
        ]
    }
}

impl ParamRules for CombineParams {
    fn validate(&self) -> Result<(), ParamError> {
        if !(self.a.is_finite() && self.b.is_finite()) {
            return Err(ParamError::new("a", "a and b must be finite"));
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return Err(ParamError::new("tolerance", "must be finite and ≥ 0"));
        }
        Ok(())
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc {
                name: "a",
                doc: "weight of f (finite)",
            },
            ParamDoc {
                name: "b",
                doc: "weight of g (finite)",
            },
            ParamDoc {
                name: "tolerance",
                doc: "relative tolerance of the same-grid check, ≥ 0",
            },
            ParamDoc {
                name: "output_type",
                doc: "F32 | SameAsInput | U8 | U16 | I16",
            },
        ]
    }

    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::*;
        let inf = f64::INFINITY;
        vec![
            ParamMeta::new("a", "Weight of f", number(-inf, inf, 0.1, "")).doc("a in a·f + b·g"),
            ParamMeta::new("b", "Weight of g", number(-inf, inf, 0.1, "")),
            ParamMeta::new("tolerance", "Grid tolerance", number(0.0, 1.0, 1e-6, ""))
                .doc("relative tolerance of the same-grid check, ≥ 0"),
            output_type_meta(),
        ]
    }
}

/// A kernel's own param check, as the loader's [`ParamError`].
fn param_error(e: FilterError) -> ParamError {
    match e {
        FilterError::InvalidParam { param, reason } => ParamError::new(param, reason),
        other => ParamError::new("", other.to_string()),
    }
}

impl ParamRules for MedianParams {
    fn validate(&self) -> Result<(), ParamError> {
        self.check().map_err(param_error)
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc {
                name: "radius",
                doc: "(x, y, z) half-width in voxels, 0 – 20 each; (1, 1, 1) = 3×3×3, (r, r, 0) = within each slice",
            },
            ParamDoc {
                name: "border",
                doc: "Clamp | Mirror | Renormalize (the window is cut at the faces)",
            },
            ParamDoc {
                name: "output_type",
                doc: "SameAsInput (exact, default) | F32 | U8 | U16 | I16",
            },
        ]
    }
    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::*;
        vec![
            ParamMeta::new(
                "radius",
                "Radius",
                int_vector_unit(3, 0.0, MAX_MEDIAN_RADIUS as f64, units::VOXELS),
            )
            .doc("half-width of the box window per axis; (1, 1, 1) is 3×3×3, a 0 leaves that axis out (r, r, 0: a median within each slice)"),
            ParamMeta::new(
                "border",
                "Border",
                choice(&["Clamp", "Mirror", "Renormalize"]),
            )
            .doc("beyond the faces: replicate the face voxel, reflect, or cut the window at the face"),
            ParamMeta::new("output_type", "Output type", choice(OUTPUT_TYPES))
                .doc("voxel type of the result; SameAsInput (the default) is exact; an integer type rounds and saturates, and a window of NaN alone reads 0 (a note counts them)"),
        ]
    }
}

impl ParamRules for ThresholdParams {
    fn validate(&self) -> Result<(), ParamError> {
        self.check().map_err(param_error)
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc {
                name: "lower",
                doc: "None | Some(x): inclusive lower bound, ≤ upper",
            },
            ParamDoc {
                name: "upper",
                doc: "None | Some(x): inclusive upper bound",
            },
            ParamDoc {
                name: "inside",
                doc: "finite; the output where lower ≤ value ≤ upper (default 1)",
            },
            ParamDoc {
                name: "outside",
                doc: "finite; the output elsewhere and at NaN (default 0)",
            },
            ParamDoc {
                name: "output_type",
                doc: "U8 (default) | F32 | SameAsInput | U16 | I16",
            },
        ]
    }
    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::*;
        let inf = f64::INFINITY;
        vec![
            ParamMeta::new("lower", "Lower", optional(number(-inf, inf, 1.0, "")))
                .range_from_info("value_range")
                .doc("inclusive lower bound in data units (after the reader's rescale); none: no lower bound"),
            ParamMeta::new("upper", "Upper", optional(number(-inf, inf, 1.0, "")))
                .range_from_info("value_range")
                .doc("inclusive upper bound; none: no upper bound"),
            ParamMeta::new("inside", "Inside value", number(-inf, inf, 1.0, ""))
                .doc("output value of the voxels kept"),
            ParamMeta::new("outside", "Outside value", number(-inf, inf, 1.0, ""))
                .doc("output value of the others (NaN included)"),
            ParamMeta::new("output_type", "Output type", choice(OUTPUT_TYPES))
                .doc("voxel type of the mask (u8 by default); inside and outside are rounded and saturated to it, with a note when that changes them"),
        ]
    }
}

fn field_out(f: ScalarField) -> Outputs {
    Outputs::new().with("field", Value::Field(Arc::new(f)))
}

/// The result with a note where NaN/Inf input voxels met an integer output type: an integer
/// has no NaN, so the results they reach read 0 (±Inf saturates), the same as real zeros.
/// Without the note they vanished without a word (review20 #2).
fn out_with_nan_note(inputs: &[&ScalarField], out: ScalarField) -> Outputs {
    use voxflow::data::VoxelType;
    let ty = out.voxel_type();
    // A field given to two inputs (combine f + f) counts once.
    let mut distinct: Vec<&ScalarField> = Vec::new();
    for f in inputs {
        if !distinct.iter().any(|g| std::ptr::eq(*g, *f)) {
            distinct.push(f);
        }
    }
    // NaN/Inf among the inputs (only f32 ones can hold them; stats are cached).
    let input_bad: usize = distinct
        .iter()
        .filter(|f| f.voxel_type() == VoxelType::F32)
        .map(|f| f.stats().non_finite)
        .sum();
    // Only an integer output can lose NaN.
    let bad = if ty == VoxelType::F32 { 0 } else { input_bad };
    let mut note = (bad > 0).then(|| {
        format!(
            "{bad} NaN/Inf input voxel(s): {} has no NaN, so the results they reach read 0 (±Inf saturates to the type's ends); output_type F32 keeps them",
            ty.name()
        )
    });
    // An f32 result keeps them, and a kernel wider than a voxel spreads them: say how far
    // (review 34: 4 such voxels had become 588 after a σ = 1 smoothing, said nowhere); or
    // its f32 arithmetic overflowed from finite input.
    if ty == VoxelType::F32 {
        // (A pass over the result; its stats are cached for what reads them next, such as a
        // colour map's range.)
        let out_bad = out.stats().non_finite;
        if out_bad > input_bad && input_bad > 0 {
            note = Some(format!(
                "{input_bad} NaN/Inf input voxel(s) reach {out_bad} result voxels: a result whose \
                 window holds one is NaN or ±Inf (as SciPy computes it); filter.median, which \
                 leaves NaN out, can fill isolated ones first"
            ));
        } else if out_bad > 0 && input_bad == 0 {
            // Finite input, non-finite results: the kernel's f32 arithmetic overflowed (review
            // 35: a gradient or cubic resample of values near ±3e38).
            note = Some(format!(
                "{out_bad} result voxel(s) are NaN or ±Inf from finite input: the filter's f32 \
                 arithmetic overflowed (values near f32's limit, 3.4e38); scale the input down \
                 first (filter.window Rescale)"
            ));
        }
    }
    let o = field_out(out);
    match note {
        Some(n) => o.with_note(n),
        None => o,
    }
}

/// Adds `clipped_voxels` to the info and, when any, a note: results beyond the output type's
/// range read as its ends (an integer type's, or ±Inf for f32).
fn with_clip_note(o: Outputs, clipped: usize) -> Outputs {
    let o = o.with_info("clipped_voxels", clipped);
    if clipped == 0 {
        return o;
    }
    let (ty, n) = match o.get("field") {
        Some(Value::Field(f)) => (f.voxel_type(), f.len()),
        _ => return o,
    };
    let what = if ty == voxflow::data::VoxelType::F32 {
        "beyond f32's range, read ±Inf".to_string()
    } else {
        format!("outside {}'s range, saturated to its ends", ty.name())
    };
    let fix = if ty == voxflow::data::VoxelType::F32 {
        "scale the inputs down first (filter.window Rescale)"
    } else {
        "output_type F32 (or a window or rescale first) keeps them"
    };
    o.with_note(format!("{clipped} of {n} result voxel(s) {what}; {fix}"))
}

fn one_in_one_out(type_id: &'static str, name: &'static str, doc: &'static str) -> ModuleInfo {
    ModuleInfo {
        type_id,
        name,
        type_version: 1,
        doc,
        inputs: vec![PortSpec::input("field", PortType::Field, "input field")],
        outputs: vec![PortSpec::output("field", PortType::Field, "filtered field")],
        sink: false,
    }
}

macro_rules! unary_filter {
    ($module:ident, $params:ty, $kernel:path, $type_id:literal, $name:literal, $doc:literal) => {
        #[doc = concat!("The `", $type_id, "` module: ", $doc)]
        pub struct $module;
        impl NodeModule for $module {
            type Params = $params;
            fn info() -> ModuleInfo {
                one_in_one_out($type_id, $name, $doc)
            }
            fn run(p: &$params, inputs: &Inputs, ctx: &RunContext) -> Result<Outputs, NodeError> {
                let f = inputs.field("field")?;
                if ctx.cancelled() {
                    return Err(NodeError::Cancelled);
                }
                let (out, clipped) = super::count_clipped(|| $kernel(f, p));
                let out = out.map_err(|e| e.to_string())?;
                Ok(with_clip_note(
                    out_with_nan_note(&[f.as_ref()], out),
                    clipped,
                ))
            }
        }
    };
}

unary_filter!(
    Resample,
    ResampleParams,
    resample,
    "filter.resample",
    "Resample",
    "to new dims or spacing, world-aligned (nearest, trilinear or Catmull–Rom cubic)"
);
unary_filter!(
    Smooth,
    SmoothParams,
    smooth,
    "filter.smooth",
    "Gaussian smooth",
    "separable Gaussian, σ in world or index units, exact at borders"
);
unary_filter!(
    GradientMagnitude,
    GradientParams,
    gradient_magnitude,
    "filter.gradient_magnitude",
    "Gradient magnitude",
    "|∇f| by central differences in world units"
);
unary_filter!(
    Crop,
    CropParams,
    crop,
    "filter.crop",
    "Crop",
    "keeps the voxels inside a box in world or index units"
);
unary_filter!(
    Window,
    WindowParams,
    window,
    "filter.window",
    "Window",
    "clamp, window/level or rescale to a range and/or voxel type"
);

/// The `filter.median` module: the median of a box window.
pub struct Median;

impl NodeModule for Median {
    type Params = MedianParams;
    fn info() -> ModuleInfo {
        one_in_one_out(
            "filter.median",
            "Median",
            "median of a box window (3×3×3 by default): removes impulse noise, keeps edges",
        )
    }
    fn run(p: &MedianParams, inputs: &Inputs, ctx: &RunContext) -> Result<Outputs, NodeError> {
        let f = inputs.field("field")?;
        if ctx.cancelled() {
            return Err(NodeError::Cancelled);
        }
        let m = median_counted(f, p).map_err(|e| e.to_string())?;
        let ty = m.field.voxel_type();
        let integer = ty != voxflow::data::VoxelType::F32;
        let mut out = field_out(m.field);
        // NaN voxels are left out of the windows: only a window of NaN alone gives NaN, so the
        // count of input NaN (the other filters' note) would overstate what is lost.
        if m.empty_windows > 0 {
            out = out.with_note(if integer {
                format!(
                    "{} voxel(s) had only NaN in their window: they read 0 in {} (an integer has no NaN); output_type SameAsInput keeps them NaN",
                    m.empty_windows,
                    ty.name()
                )
            } else {
                format!("{} voxel(s) had only NaN in their window: they are NaN", m.empty_windows)
            });
        }
        if integer && m.infinite > 0 {
            out = out.with_note(format!(
                "{} median(s) are ±Inf: they saturate to the ends of {}",
                m.infinite,
                ty.name()
            ));
        }
        Ok(out)
    }
}

/// A number in a note: `∞` / `−∞` for the infinities, else as Rust prints it.
fn number_text(x: f64) -> String {
    if x == f64::INFINITY {
        "∞".into()
    } else if x == f64::NEG_INFINITY {
        "−∞".into()
    } else {
        x.to_string()
    }
}

/// The `filter.threshold` module: a mask of the voxels in `[lower, upper]`, with the count and
/// volume inside in its info.
pub struct Threshold;

impl NodeModule for Threshold {
    type Params = ThresholdParams;
    fn info() -> ModuleInfo {
        let mut info = one_in_one_out(
            "filter.threshold",
            "Threshold",
            "a mask (1 inside, 0 outside by default, u8) of the voxels with lower ≤ value ≤ upper; info: voxels and volume inside",
        );
        info.outputs = vec![PortSpec::output(
            "field",
            PortType::Field,
            "the mask: inside where lower ≤ value ≤ upper, outside elsewhere",
        )];
        info
    }
    fn run(p: &ThresholdParams, inputs: &Inputs, ctx: &RunContext) -> Result<Outputs, NodeError> {
        let f = inputs.field("field")?;
        if ctx.cancelled() {
            return Err(NodeError::Cancelled);
        }
        let t = threshold(f, p).map_err(|e| e.to_string())?;
        let (lo, hi) = f.value_range();
        let non_finite = f.stats().non_finite;
        let unit = f.world_meta().unit.map(|u| u.symbol());
        let ty = t.field.voxel_type().name();
        let stored = t.stored;
        let mut out = field_out(t.field)
            .with_info(
                "value_range",
                f.finite_range().map(|(lo, hi)| serde_json::json!([lo, hi])),
            )
            .with_info("inside_voxels", t.inside_voxels)
            .with_info("inside_fraction", t.inside_voxels as f64 / f.len() as f64)
            .with_info("inside_volume", t.inside_volume)
            .with_info(
                "volume_unit",
                unit.map_or("world units³".to_string(), |u| format!("{u}³")),
            );
        let bound = |b: Option<f64>, none: f64| number_text(b.unwrap_or(none));
        if p.lower.is_none() && p.upper.is_none() {
            out = out.with_note(
                "no bound set (lower and upper are None): every voxel but NaN is inside",
            );
        } else if t.inside_voxels == 0 {
            let values = if non_finite == f.len() {
                "the field has no finite value".to_string()
            } else if non_finite > 0 {
                format!(
                    "the field's finite values span {lo} – {hi} ({non_finite} voxel(s) NaN or ±Inf)"
                )
            } else {
                format!("the field's values span {lo} – {hi}")
            };
            out = out.with_note(format!(
                "no voxel is inside [{}, {}]; {values}",
                bound(p.lower, f64::NEG_INFINITY),
                bound(p.upper, f64::INFINITY)
            ));
        }
        for (name, asked, got) in [
            ("inside", p.inside, stored.0),
            ("outside", p.outside, stored.1),
        ] {
            if got != asked {
                out = out.with_note(format!(
                    "{name} {} is stored as {} in {ty} (rounded and saturated to the type)",
                    number_text(asked),
                    number_text(got)
                ));
            }
        }
        if stored.0 == stored.1 {
            out = out.with_note(format!(
                "inside and outside both read {} in {ty}: the mask is one value; choose values {ty} tells apart, or output_type F32",
                number_text(stored.0)
            ));
        }
        Ok(out)
    }
}

/// The `filter.combine` module: `a·f + b·g` of two fields on the same grid.
pub struct Combine;

impl NodeModule for Combine {
    type Params = CombineParams;
    fn info() -> ModuleInfo {
        ModuleInfo {
            type_id: "filter.combine",
            name: "Combine",
            type_version: 1,
            doc: "a·f + b·g of two fields on the same grid (a clear error otherwise)",
            inputs: vec![
                PortSpec::input("f", PortType::Field, "first field"),
                PortSpec::input("g", PortType::Field, "second field, same grid as f"),
            ],
            outputs: vec![PortSpec::output("field", PortType::Field, "a·f + b·g")],
            sink: false,
        }
    }
    fn run(p: &CombineParams, inputs: &Inputs, _: &RunContext) -> Result<Outputs, NodeError> {
        let (f, g) = (inputs.field("f")?, inputs.field("g")?);
        let (out, clipped) = super::count_clipped(|| combine(f, g, p));
        let out = out.map_err(|e| e.to_string())?;
        Ok(with_clip_note(
            out_with_nan_note(&[f.as_ref(), g.as_ref()], out),
            clipped,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Results beyond the output type's range are counted and said: a gradient magnitude of
    /// 1000 per voxel into u8 (every voxel 255), a sum near f32's top into f32 (±Inf); results
    /// within range, rounded, are not.
    #[test]
    fn saturated_results_are_counted_and_said() {
        use super::super::{count_clipped, CombineParams, GradientParams};
        let f =
            ScalarField::from_fn::<f32>([6, 5, 4], [1.0; 3], [0.0; 3], |q| 1000.0 * q[0]).unwrap();
        let gp = GradientParams {
            output_type: OutputType::U8,
        };
        let (g, n) = count_clipped(|| super::super::gradient_magnitude(&f, &gp));
        assert_eq!(n, 120, "every voxel");
        let o = with_clip_note(field_out(g.unwrap()), n);
        assert_eq!(o.info()["clipped_voxels"], 120);
        assert!(
            o.notes[0].contains("120 of 120 result voxel(s) outside u8's range"),
            "{:?}",
            o.notes
        );
        let big = ScalarField::from_fn::<f32>([4, 2, 2], [1.0; 3], [0.0; 3], |q| {
            if q[0] < 1.0 {
                3e38
            } else {
                1.5
            }
        })
        .unwrap();
        let (c, n) = count_clipped(|| super::super::combine(&big, &big, &CombineParams::default()));
        assert_eq!(n, 4, "the four 3e38 + 3e38");
        let o = with_clip_note(field_out(c.unwrap()), n);
        assert!(
            o.notes[0].contains("beyond f32's range, read ±Inf"),
            "{:?}",
            o.notes
        );
        assert!(
            o.notes[0].contains("scale the inputs down"),
            "{:?}",
            o.notes
        );
        // Overflow inside an f32 kernel (the gradient of ±3e38 steps) is said too.
        let wild = ScalarField::from_fn::<f32>([6, 2, 2], [1.0; 3], [0.0; 3], |q| {
            if (q[0] as usize).is_multiple_of(2) {
                3e38
            } else {
                -3e38
            }
        })
        .unwrap();
        let g = super::super::gradient_magnitude(&wild, &GradientParams::default()).unwrap();
        let o = out_with_nan_note(&[&wild], g);
        assert!(o.notes[0].contains("from finite input"), "{:?}", o.notes);
        // Rounded into range: nothing clipped (1.5 + 1.5 = 3 into u8; a gradient of 0.4 → 0).
        let cp = CombineParams {
            output_type: OutputType::U8,
            ..CombineParams::default()
        };
        let small =
            ScalarField::from_fn::<f32>([4, 2, 2], [1.0; 3], [0.0; 3], |q| 0.4 * q[0]).unwrap();
        let (_, n) = count_clipped(|| super::super::combine(&small, &small, &cp));
        assert_eq!(n, 0);
        assert!(with_clip_note(field_out(small), 0).notes.is_empty());
    }

    /// NaN/Inf input voxels meeting an integer output type are said, with their count; an f32
    /// output (NaN kept) and an integer input (no NaN) say nothing.
    #[test]
    fn nan_into_an_integer_type_is_said() {
        let f = ScalarField::from_fn::<f32>([5, 4, 3], [1.0; 3], [0.0; 3], |q| {
            if q == [2.0, 1.0, 1.0] || q == [0.0; 3] {
                f64::NAN
            } else {
                q[0]
            }
        })
        .unwrap();
        let p = |output_type| SmoothParams {
            sigma: [1.0; 3],
            output_type,
            ..Default::default()
        };
        let o = out_with_nan_note(&[&f], smooth(&f, &p(OutputType::U8)).unwrap());
        assert_eq!(o.notes.len(), 1, "{:?}", o.notes);
        assert!(
            o.notes[0].starts_with("2 NaN/Inf input voxel(s): u8 has no NaN"),
            "{:?}",
            o.notes
        );
        // An f32 result keeps them; smoothing spreads the two over their kernels: said.
        let o = out_with_nan_note(&[&f], smooth(&f, &p(OutputType::F32)).unwrap());
        assert_eq!(o.notes.len(), 1, "{:?}", o.notes);
        assert!(
            o.notes[0].starts_with("2 NaN/Inf input voxel(s) reach "),
            "{:?}",
            o.notes
        );
        // A crop keeps them where they were: nothing to say.
        let c = super::super::crop(
            &f,
            &super::super::CropParams {
                units: super::super::Units::Index,
                min: [0.0; 3],
                max: [4.0, 3.0, 2.0],
            },
        )
        .unwrap();
        assert!(out_with_nan_note(&[&f], c).notes.is_empty());
        // The same field on two inputs (combine f + f) counts once.
        let o = out_with_nan_note(&[&f, &f], smooth(&f, &p(OutputType::U8)).unwrap());
        assert!(o.notes[0].starts_with("2 NaN/Inf"), "{:?}", o.notes);
        let u = smooth(&f, &p(OutputType::U8)).unwrap();
        let o = out_with_nan_note(&[&u], smooth(&u, &p(OutputType::SameAsInput)).unwrap());
        assert!(o.notes.is_empty(), "{:?}", o.notes);
    }

    /// What `voxflow check` accepts is what the window kernel runs: a one-sided clamp (±∞),
    /// not a reversed Rescale input range (the kernel refuses it; a reversed output inverts).
    fn run_node<M: NodeModule>(field: ScalarField, p: &M::Params) -> Outputs {
        let inputs = Inputs::from_values(vec![("field", vec![Value::Field(Arc::new(field))])]);
        voxflow::graph::run_alone::<M>(p, &inputs).unwrap()
    }

    /// The median's note counts the windows of NaN alone (what an integer type loses), not the
    /// NaN voxels, which the windows leave out (review24 #4).
    #[test]
    fn the_median_notes_windows_of_nan_alone() {
        let mut v = vec![1.0f32; 5 * 4 * 3];
        v[7] = f32::NAN;
        v[20] = f32::INFINITY;
        let f = || {
            ScalarField::new(
                [5, 4, 3],
                [1.0; 3],
                [0.0; 3],
                voxflow::data::Voxels::F32(v.clone()),
            )
            .unwrap()
        };
        let to_u8 = MedianParams {
            output_type: OutputType::U8,
            ..Default::default()
        };
        assert!(run_node::<Median>(f(), &to_u8).notes.is_empty());
        let o = run_node::<Median>(
            f(),
            &MedianParams {
                radius: [0; 3],
                ..to_u8.clone()
            },
        );
        assert_eq!(o.notes.len(), 2, "{:?}", o.notes);
        assert!(
            o.notes[0].starts_with("1 voxel(s) had only NaN in their window: they read 0 in u8")
        );
        assert!(o.notes[1].starts_with("1 median(s) are ±Inf"));
        let o = run_node::<Median>(
            f(),
            &MedianParams {
                radius: [0; 3],
                ..Default::default()
            },
        );
        assert_eq!(
            o.notes,
            vec!["1 voxel(s) had only NaN in their window: they are NaN".to_string()]
        );
    }

    /// Values the output type changes or cannot tell apart are said; an empty mask says what
    /// the field holds, finite or not (review24 #2, #3).
    #[test]
    fn the_threshold_says_what_its_values_and_bounds_became() {
        let f = || {
            ScalarField::new(
                [4, 1, 1],
                [1.0; 3],
                [0.0; 3],
                voxflow::data::Voxels::F32(vec![f32::NAN, -5.0, 5.0, f32::NEG_INFINITY]),
            )
            .unwrap()
        };
        let p = |lower: f64, inside: f64| ThresholdParams {
            lower: Some(lower),
            inside,
            ..Default::default()
        };
        let o = run_node::<Threshold>(f(), &p(0.0, 1.0));
        assert!(o.notes.is_empty(), "{:?}", o.notes);
        assert_eq!(o.info["inside_voxels"], 1);
        let o = run_node::<Threshold>(f(), &p(0.0, 0.4));
        assert_eq!(
            o.notes,
            vec![
                "inside 0.4 is stored as 0 in u8 (rounded and saturated to the type)".to_string(),
                "inside and outside both read 0 in u8: the mask is one value; choose values u8 tells apart, or output_type F32".to_string(),
            ]
        );
        let o = run_node::<Threshold>(f(), &p(100.0, 1.0));
        assert_eq!(
            o.notes,
            vec!["no voxel is inside [100, ∞]; the field's finite values span -5 – 5 (2 voxel(s) NaN or ±Inf)".to_string()]
        );
        let nan = ScalarField::new(
            [2, 1, 1],
            [1.0; 3],
            [0.0; 3],
            voxflow::data::Voxels::F32(vec![f32::NAN; 2]),
        )
        .unwrap();
        let o = run_node::<Threshold>(nan, &p(0.0, 1.0));
        assert_eq!(
            o.notes,
            vec!["no voxel is inside [0, ∞]; the field has no finite value".to_string()]
        );
    }

    #[test]
    fn window_params_are_checked_as_the_kernel_runs_them() {
        let p = |mode| WindowParams {
            mode,
            ..Default::default()
        };
        let ok = |mode| p(mode).validate().is_ok();
        assert!(ok(WindowMode::Clamp {
            min: f64::NEG_INFINITY,
            max: 100.0
        }));
        assert!(!ok(WindowMode::Clamp {
            min: f64::NAN,
            max: 100.0
        }));
        let rescale = |a, b, to| WindowMode::Rescale {
            from: InputRange::Range(a, b),
            to,
        };
        assert!(!ok(rescale(300.0, -100.0, OutputRange::TypeRange)));
        assert!(ok(rescale(-100.0, 300.0, OutputRange::Range(1.0, 0.0))));
        for mode in [
            WindowMode::Clamp {
                min: f64::NEG_INFINITY,
                max: 100.0,
            },
            rescale(-100.0, 300.0, OutputRange::Range(1.0, 0.0)),
        ] {
            let f = ScalarField::from_fn::<f32>([4, 1, 1], [1.0; 3], [0.0; 3], |q| q[0] * 100.0)
                .unwrap();
            assert!(window(&f, &p(mode)).is_ok());
        }
    }
}
