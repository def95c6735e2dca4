//! `color.colormap`: a transfer function from a named preset or explicit control points,
//! over a value range taken from the data or fixed.

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use voxflow::data::{preset_stops, ControlPoint, TransferFunction, PRESETS};
use voxflow::graph::{
    Inputs, ModuleInfo, NodeError, NodeModule, Outputs, ParamDoc, ParamError, ParamMeta,
    ParamRules, PortSpec, PortType, RunContext, Value,
};

/// Where the value range comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
pub enum RangeMode {
    /// The connected field's min – max (finite voxels).
    #[default]
    FromData,
    /// A fixed `(min, max)` in data units.
    Fixed(f64, f64),
}

/// Opacity (per unit length) over the range, for volume rendering.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Opacity {
    Constant(f32),
    /// Linear from the first value at range min to the second at range max.
    Ramp(f32, f32),
}

impl Default for Opacity {
    fn default() -> Self {
        Opacity::Ramp(0.0, 1.0)
    }
}

/// Params of `color.colormap`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ColormapParams {
    /// One of `gray`, `viridis`, `magma`, `cool_warm`, `hot`; ignored when `points` is set.
    pub preset: String,
    pub range: RangeMode,
    /// Explicit control points (normalised x, RGB, opacity); empty = use the preset.
    pub points: Vec<ControlPoint>,
    /// Opacity applied to preset colours (ignored with explicit points).
    pub opacity: Opacity,
    /// Flip the preset end to end.
    pub reverse: bool,
    /// World length the opacities refer to.
    pub unit_length: f64,
}

impl Default for ColormapParams {
    fn default() -> Self {
        ColormapParams {
            preset: "viridis".into(),
            range: RangeMode::FromData,
            points: vec![],
            opacity: Opacity::default(),
            reverse: false,
            unit_length: 1.0,
        }
    }
}

impl ParamRules for ColormapParams {
    fn validate(&self) -> Result<(), ParamError> {
        if self.points.is_empty() && preset_stops(&self.preset).is_none() {
            return Err(ParamError::new(
                "preset",
                format!(
                    "unknown preset \"{}\"; known: {}",
                    self.preset,
                    PRESETS.join(", ")
                ),
            ));
        }
        if let RangeMode::Fixed(lo, hi) = self.range {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(ParamError::new(
                    "range",
                    format!("need finite min ≤ max, got ({lo}, {hi})"),
                ));
            }
            if let Some(e) = gpu_range_error(lo, hi) {
                return Err(ParamError::new("range", e));
            }
        }
        for p in &self.points {
            if !(0.0..=1.0).contains(&p.x)
                || p.rgb
                    .iter()
                    .chain([&p.opacity])
                    .any(|c| !(0.0..=1.0).contains(c))
            {
                return Err(ParamError::new(
                    "points",
                    format!("control point {p:?}: x, rgb and opacity must lie in 0 – 1"),
                ));
            }
        }
        let op_ok = |a: f32| (0.0..=1.0).contains(&a);
        let ok = match self.opacity {
            Opacity::Constant(a) => op_ok(a),
            Opacity::Ramp(a, b) => op_ok(a) && op_ok(b),
        };
        if !ok {
            return Err(ParamError::new("opacity", "opacities must lie in 0 – 1"));
        }
        if !(self.unit_length.is_finite() && self.unit_length > 0.0) {
            return Err(ParamError::new("unit_length", "must be > 0"));
        }
        Ok(())
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc {
                name: "preset",
                doc: "gray | viridis | magma | cool_warm | hot",
            },
            ParamDoc {
                name: "range",
                doc: "FromData | Fixed(min, max) with min ≤ max",
            },
            ParamDoc {
                name: "points",
                doc: "[(x: 0–1, rgb: (r, g, b) 0–1, opacity: 0–1), ..]; empty = preset",
            },
            ParamDoc {
                name: "opacity",
                doc: "Constant(a) | Ramp(a0, a1), each 0–1 (per unit_length)",
            },
            ParamDoc {
                name: "reverse",
                doc: "true | false",
            },
            ParamDoc {
                name: "unit_length",
                doc: "world length the opacities refer to, > 0",
            },
        ]
    }

    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::{units::*, *};
        let inf = f64::INFINITY;
        vec![
            ParamMeta::new("preset", "Preset", choice(PRESETS))
                .doc("named colour map; ignored when control points are set")
                .ignored_while("points"),
            ParamMeta::new(
                "range",
                "Value range",
                variant(
                    &["FromData", "Fixed"],
                    &[r#""FromData""#, r#"{"Fixed": [0.0, 1.0]}"#],
                ),
            )
            .doc("the field's min – max, or a fixed (min, max) in data units"),
            ParamMeta::new("range.Fixed", "Range", vector(2, -inf, inf, 0.01, ""))
                .doc("(min, max) in data units, min ≤ max"),
            ParamMeta::new("points", "Control points", custom("transfer_function"))
                .doc("(x 0–1, rgb 0–1, opacity 0–1) points; empty = use the preset"),
            ParamMeta::new(
                "opacity",
                "Opacity",
                variant(
                    &["Constant", "Ramp"],
                    &[r#"{"Constant": 0.5}"#, r#"{"Ramp": [0.0, 1.0]}"#],
                ),
            )
            .doc("opacity per unit length over the range (preset colours only)")
            .ignored_while("points"),
            ParamMeta::new("opacity.Constant", "Opacity", number(0.0, 1.0, 0.01, ""))
                .ignored_while("points"),
            ParamMeta::new(
                "opacity.Ramp",
                "Opacity at min, max",
                vector(2, 0.0, 1.0, 0.01, ""),
            )
            .ignored_while("points"),
            ParamMeta::new("reverse", "Reverse", ParamKind::Bool)
                .doc("flip the preset end to end")
                .ignored_while("points"),
            ParamMeta::new("unit_length", "Unit length", log_number(1e-4, 1e4, WORLD))
                .doc("world length the opacities refer to (opacity correction)"),
        ]
    }
}

/// Builds the transfer function for a value range (the kernel).
pub fn build(p: &ColormapParams, range: (f64, f64)) -> Result<TransferFunction, String> {
    let points = if !p.points.is_empty() {
        p.points.clone()
    } else {
        let stops =
            preset_stops(&p.preset).ok_or_else(|| format!("unknown preset {}", p.preset))?;
        stops
            .into_iter()
            .map(|(x, rgb)| {
                let x = if p.reverse { 1.0 - x } else { x };
                let opacity = match p.opacity {
                    Opacity::Constant(a) => a,
                    Opacity::Ramp(a, b) => a + (b - a) * x as f32,
                };
                ControlPoint { x, rgb, opacity }
            })
            .collect()
    };
    TransferFunction::new(range, points, p.unit_length)
}

/// The `color.colormap` module.
pub struct Colormap;

impl NodeModule for Colormap {
    type Params = ColormapParams;
    fn info() -> ModuleInfo {
        ModuleInfo {
            type_id: "color.colormap",
            name: "Colormap",
            type_version: 1,
            doc: "A transfer function (colour + opacity per unit length) from a preset or control points.",
            inputs: vec![PortSpec::input("field", PortType::Field, "field whose range is used with FromData").optional()],
            outputs: vec![PortSpec::output("colormap", PortType::Colormap, "the transfer function")],
            sink: false,
        }
    }
    fn run(p: &ColormapParams, inputs: &Inputs, _: &RunContext) -> Result<Outputs, NodeError> {
        let mut note = None;
        let range = match p.range {
            RangeMode::Fixed(lo, hi) => (lo, hi),
            RangeMode::FromData => {
                let f = inputs
                    .opt_field("field")
                    .ok_or("range is FromData but no field is connected to `field` (connect one or use Fixed(min, max))")?;
                let st = f.stats();
                note = range_note(st.min, st.max, st.non_finite, f.len());
                if let Some(e) = gpu_range_error(st.min, st.max) {
                    return Err(NodeError::Failed(format!("the field's {e}")));
                }
                (st.min, st.max)
            }
        };
        if let (&RangeMode::Fixed(lo, hi), Some(f)) = (&p.range, inputs.opt_field("field")) {
            note = f
                .finite_range()
                .and_then(|(vmin, vmax)| outside_note(vmin, vmax, lo, hi));
        }
        let tf = build(p, range)?;
        let mut out = Outputs::new()
            .with("colormap", Value::Colormap(Arc::new(tf)))
            .with_info("range", vec![range.0, range.1]);
        if let Some(n) = note {
            out = out.with_note(n);
        }
        if let Some(n) = ignored_note(p) {
            out = out.with_note(n);
        }
        if let Some(n) = order_note(&p.points) {
            out = out.with_note(n);
        }
        Ok(out)
    }
}

/// Control points given out of order of `x` are used sorted (as the editor then shows and
/// saves them): says so, with the order they take.
fn order_note(points: &[ControlPoint]) -> Option<String> {
    let sorted = points.windows(2).all(|w| w[0].x <= w[1].x);
    (!sorted).then(|| {
        let mut xs: Vec<f64> = points.iter().map(|p| p.x).collect();
        xs.sort_by(f64::total_cmp);
        let xs: Vec<String> = xs.iter().map(|x| format!("{x}")).collect();
        format!(
            "control points are not in order of x: used sorted, x = {}",
            xs.join(", ")
        )
    })
}

/// With explicit `points`, `preset`, `reverse` and `opacity` do nothing: says so for those
/// set away from their defaults (a reversed or transparent map that rendered unchanged, with
/// no word, looked like a bug), and names an unknown preset (kept, not refused: a saved
/// project with points loads as before).
fn ignored_note(p: &ColormapParams) -> Option<String> {
    if p.points.is_empty() {
        return None;
    }
    let d = ColormapParams::default();
    let mut ignored = Vec::new();
    if p.preset != d.preset {
        if preset_stops(&p.preset).is_none() {
            ignored.push(format!("preset \"{}\" (not a known one either)", p.preset));
        } else {
            ignored.push(format!("preset \"{}\"", p.preset));
        }
    }
    if p.reverse != d.reverse {
        ignored.push("reverse".to_string());
    }
    if p.opacity != d.opacity {
        ignored.push(format!("opacity {:?}", p.opacity));
    }
    (!ignored.is_empty()).then(|| {
        format!(
            "{} ignored: explicit points set the colours and opacities (empty points to use them)",
            ignored.join(", ")
        )
    })
}

/// Why the GPU cannot map values over `lo..hi`, if it cannot: the shaders take `lo`, `hi` and
/// `1/(hi − lo)` as f32, and a width whose inverse is not a normal f32 (wider than about
/// 8.5e37, or narrower than 1.2e-38) flushes to 0 or overflows, which had turned the whole
/// picture into one end's colour without a word.
pub fn gpu_range_error(lo: f64, hi: f64) -> Option<String> {
    let ends_ok = (lo as f32).is_finite() && (hi as f32).is_finite();
    let inv_ok = hi <= lo || ((1.0 / (hi - lo)) as f32).is_normal();
    (!(ends_ok && inv_ok)).then(|| {
        format!(
            "range {lo:e} … {hi:e} (width {:e}) is beyond what the GPU maps in f32: ends within \
             ±3.4e38 and a width from 1.2e-38 to 8.5e37 (rescale the values with filter.window, \
             or use another Fixed range)",
            hi - lo
        )
    })
}

/// What a user should know of a range taken from the data: a field with no finite value or
/// a single one gives a range of no width (every finite voxel takes one end's colour); NaN/Inf
/// voxels are outside every range (slices show them with the lowest colour).
/// A Fixed range that the field's finite values `vmin … vmax` lie wholly below or above (a CT
/// window in HU on data in other units): every voxel takes one end of the map, so a slice is
/// one colour and a volume one opacity (review40: a blank render, status ok, no word).
fn outside_note(vmin: f64, vmax: f64, lo: f64, hi: f64) -> Option<String> {
    let (side, end) = if vmax < lo.min(hi) {
        ("below", "first")
    } else if vmin > lo.max(hi) {
        ("above", "last")
    } else {
        return None;
    };
    Some(format!(
        "the field's values {} … {} all lie {side} the range Fixed({}, {}): every voxel takes the \
         map's {end} colour and opacity (is the range in the field's units?)",
        voxflow::util::num(vmin),
        voxflow::util::num(vmax),
        voxflow::util::num(lo),
        voxflow::util::num(hi)
    ))
}

fn range_note(min: f64, max: f64, non_finite: usize, len: usize) -> Option<String> {
    if non_finite >= len {
        Some(format!(
            "every voxel is NaN or ±Inf: no finite range (taken as {min}..{max}; use Fixed)"
        ))
    } else if min == max {
        Some(format!(
            "the field's finite values are all {min}: a range of no width (use Fixed to spread the map)"
        ))
    } else if non_finite > 0 {
        Some(format!(
            "range {min}..{max} of the finite values; {non_finite} NaN/Inf voxel(s) take no part in it"
        ))
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fixed_range_the_data_lie_wholly_outside_is_noted() {
        let n = outside_note(-39.0, 98.0, 150.0, 200.0).unwrap();
        assert!(
            n.contains("-39 … 98 all lie below the range Fixed(150, 200)"),
            "{n}"
        );
        assert!(n.contains("first colour"), "{n}");
        let n = outside_note(250.0, 300.0, 150.0, 200.0).unwrap();
        assert!(n.contains("above") && n.contains("last colour"), "{n}");
        // Touching or overlapping the range is not outside it.
        assert_eq!(outside_note(-39.0, 150.0, 150.0, 200.0), None);
        assert_eq!(outside_note(160.0, 170.0, 150.0, 200.0), None);
        assert_eq!(outside_note(0.0, 1000.0, 150.0, 200.0), None);
    }

    #[test]
    fn ranges_the_gpu_cannot_map_are_refused() {
        let fixed = |lo, hi| ColormapParams {
            range: RangeMode::Fixed(lo, hi),
            ..ColormapParams::default()
        };
        // 8e37 wide maps; 9e37 (1/width subnormal in f32) and 1e-39 (overflow) do not.
        assert!(fixed(0.0, 8e37).validate().is_ok());
        assert!(fixed(1.0, 1.0).validate().is_ok());
        assert!(fixed(-1e30, 1e30).validate().is_ok());
        for (lo, hi) in [(0.0, 9e37), (0.0, 1e-39), (-3e38, 3e38), (1e39, 2e39)] {
            let e = fixed(lo, hi).validate().unwrap_err();
            assert_eq!(e.field, "range");
            assert!(e.to_string().contains("beyond what the GPU maps"), "{e}");
        }
        assert!(gpu_range_error(0.0, 1.0).is_none());
    }

    #[test]
    fn degenerate_data_ranges_are_said() {
        assert!(range_note(0.0, 0.0, 8, 8).unwrap().contains("every voxel"));
        assert!(range_note(3.0, 3.0, 0, 8).unwrap().contains("all 3"));
        assert!(range_note(0.0, 1.0, 2, 8).unwrap().contains("2 NaN/Inf"));
        assert_eq!(range_note(0.0, 1.0, 0, 8), None);
    }

    #[test]
    fn points_out_of_order_are_noted_with_the_order_used() {
        let at = |x: f64| ControlPoint {
            x,
            rgb: [x as f32; 3],
            opacity: 0.5,
        };
        let n = order_note(&[at(1.0), at(0.0), at(0.5)]).unwrap();
        assert!(n.ends_with("x = 0, 0.5, 1"), "{n}");
        assert_eq!(order_note(&[at(0.0), at(0.5), at(0.5), at(1.0)]), None);
        assert_eq!(order_note(&[]), None);
    }

    #[test]
    fn params_that_explicit_points_override_are_named() {
        let points = vec![ControlPoint {
            x: 0.0,
            rgb: [1.0; 3],
            opacity: 0.5,
        }];
        let p = ColormapParams {
            points: points.clone(),
            ..ColormapParams::default()
        };
        assert_eq!(ignored_note(&p), None);
        let p = ColormapParams {
            points,
            reverse: true,
            preset: "nonexistent".into(),
            opacity: Opacity::Constant(0.0),
            ..ColormapParams::default()
        };
        let n = ignored_note(&p).unwrap();
        for w in ["reverse", "nonexistent", "not a known one", "Constant(0.0)"] {
            assert!(n.contains(w), "{n}");
        }
        assert_eq!(ignored_note(&ColormapParams::default()), None);
    }

    #[test]
    fn presets_build_and_reverse() {
        for name in PRESETS {
            let p = ColormapParams {
                preset: name.to_string(),
                ..Default::default()
            };
            let tf = build(&p, (0.0, 10.0)).unwrap();
            let r = build(&ColormapParams { reverse: true, ..p }, (0.0, 10.0)).unwrap();
            let (a, b) = (tf.sample(0.0), r.sample(10.0));
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() < 1e-6, "{name}");
            }
        }
    }

    #[test]
    fn opacity_ramp() {
        let tf = build(&ColormapParams::default(), (0.0, 1.0)).unwrap();
        assert!(tf.sample(0.0)[3].abs() < 1e-6);
        assert!((tf.sample(0.5)[3] - 0.5).abs() < 1e-3);
        assert!((tf.sample(1.0)[3] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn validation() {
        let p = ColormapParams {
            preset: "nope".into(),
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().field, "preset");
        let p = ColormapParams {
            range: RangeMode::Fixed(2.0, 1.0),
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().field, "range");
    }
}
