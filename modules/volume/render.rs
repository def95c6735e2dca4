//! `volume.render`: a field and a transfer function as a [`Renderable::Volume`] that a viewer
//! ray casts after its opaque pass (see `src/render/volume.rs` and `shaders/volume.wgsl`):
//! emission–absorption (thesis eq. 3.7) with post-, pre- or pre-integrated classification
//! (Engel et al. 2001), MIP, MinIP, average intensity, first-hit isosurface.

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use voxflow::data::{
    Classification, Filtering, Renderable, Sampling, TransferFunction, VolumeMode,
    VolumeRenderable, VolumeStyle,
};
use voxflow::graph::meta::{self, ParamKind, ParamMeta};
use voxflow::graph::{
    Inputs, ModuleInfo, NodeError, NodeModule, Outputs, ParamDoc, ParamError, ParamRules, PortSpec,
    PortType, RunContext, Value,
};

/// Params of `volume.render` (the fields of [`VolumeStyle`], saved in full).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VolumeParams {
    pub mode: VolumeMode,
    /// Sample distance in voxels of the finest spacing.
    pub step: f64,
    /// Stop a ray once its opacity reaches this (1 = off).
    pub early_termination: f64,
    pub classification: Classification,
    pub sampling: Sampling,
    pub skipping: bool,
    pub shading: bool,
    pub jitter: bool,
    pub blend_bits: u32,
    pub isovalue: f64,
    pub filtering: Filtering,
}

impl Default for VolumeParams {
    fn default() -> Self {
        VolumeParams::from_style(&VolumeStyle::default())
    }
}

impl VolumeParams {
    pub fn from_style(s: &VolumeStyle) -> Self {
        VolumeParams {
            mode: s.mode,
            step: s.step,
            early_termination: s.early_termination,
            classification: s.classification,
            sampling: s.sampling,
            skipping: s.skipping,
            shading: s.shading,
            jitter: s.jitter,
            blend_bits: s.blend_bits,
            isovalue: s.isovalue,
            filtering: s.filtering,
        }
    }
    pub fn style(&self) -> VolumeStyle {
        VolumeStyle {
            mode: self.mode,
            step: self.step,
            early_termination: self.early_termination,
            classification: self.classification,
            sampling: self.sampling,
            skipping: self.skipping,
            shading: self.shading,
            jitter: self.jitter,
            blend_bits: self.blend_bits,
            isovalue: self.isovalue,
            filtering: self.filtering,
        }
    }
}

impl ParamRules for VolumeParams {
    fn validate(&self) -> Result<(), ParamError> {
        self.style()
            .validate()
            .map_err(|(field, msg)| ParamError::new(field, msg))
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc { name: "mode", doc: "Emission | Mip | MinIp | Average | Isosurface" },
            ParamDoc { name: "step", doc: "sample distance in voxels of the finest spacing, (0, 1000]; MIP / MinIP on a grid oblique to the rays: keep it ≤ 1, a coarser step misses faint extrema between the planes it crosses" },
            ParamDoc { name: "early_termination", doc: "opacity at which a ray stops, (0, 1]; 1 = off" },
            ParamDoc { name: "classification", doc: "Post (the transfer function at each sample) | Pre (classified voxels interpolated: a sharp edge of the transfer function is blurred over a voxel at any step, a different picture, not a cheaper one) | PreIntegrated (each segment between samples integrated through the transfer function: sharp ones at coarser steps) (Emission mode)" },
            ParamDoc { name: "sampling", doc: "Fixed | Adaptive(tolerance: (0, 1]) (Emission mode, post-classified)" },
            ParamDoc { name: "skipping", doc: "true | false: jump over blocks the transfer function makes transparent (Emission, fixed step)" },
            ParamDoc { name: "shading", doc: "true | false: Blinn–Phong on the gradient (Emission)" },
            ParamDoc { name: "jitter", doc: "true | false: deterministic per-pixel offset of the samples in [0, step)" },
            ParamDoc { name: "blend_bits", doc: "32 | 16 | 8: emulated precision of the accumulator" },
            ParamDoc { name: "isovalue", doc: "isovalue of the Isosurface mode, field units, finite" },
            ParamDoc { name: "filtering", doc: "Hardware | Shader: trilinear reconstruction and table reads by the texture unit (R32Float, linear sampler; Shader where the adapter cannot filter f32) or by eight loads in the shader" },
        ]
    }
    fn meta() -> Vec<ParamMeta> {
        vec![
            ParamMeta::new(
                "mode",
                "Mode",
                meta::choice(&["Emission", "Mip", "MinIp", "Average", "Isosurface"]),
            )
            .doc("what each ray computes"),
            ParamMeta::new("step", "Step", meta::log_number(1e-3, 1e3, "voxels"))
                .doc("sample distance in voxels of the finest spacing"),
            ParamMeta::new(
                "early_termination",
                "Early termination",
                meta::number(0.01, 1.0, 0.01, ""),
            )
            .doc("stop a ray at this opacity; 1 = off"),
            ParamMeta::new(
                "classification",
                "Classification",
                meta::choice(&["Post", "Pre", "PreIntegrated"]),
            )
            .doc("where the transfer function is applied")
            .used_only_when("mode", &["Emission"]),
            ParamMeta::new(
                "sampling",
                "Sampling",
                ParamKind::Variant {
                    variants: vec!["Fixed", "Adaptive"],
                    defaults: vec!["\"Fixed\"", "{\"Adaptive\":{\"tolerance\":0.004}}"],
                },
            )
            .doc("fixed step, or intervals chosen by an error tolerance")
            .used_only_when("mode", &["Emission"]),
            ParamMeta::new(
                "sampling.Adaptive.tolerance",
                "Tolerance",
                meta::log_number(1e-5, 1.0, ""),
            )
            .doc("allowed error per ray (RGBA 0–1)")
            .used_only_when("mode", &["Emission"]),
            ParamMeta::new("skipping", "Empty-space skipping", ParamKind::Bool)
                .used_only_when("mode", &["Emission"]),
            ParamMeta::new("shading", "Shading", ParamKind::Bool)
                .used_only_when("mode", &["Emission", "Isosurface"]),
            ParamMeta::new("jitter", "Jitter", ParamKind::Bool),
            ParamMeta::new(
                "blend_bits",
                "Blend bits",
                ParamKind::Number {
                    min: 8.0,
                    max: 32.0,
                    step: 8.0,
                    unit: "bits",
                    integer: true,
                    log: false,
                },
            )
            .doc("emulated precision of the compositing accumulator"),
            ParamMeta::new(
                "isovalue",
                "Isovalue",
                meta::number(f64::NEG_INFINITY, f64::INFINITY, 0.01, ""),
            )
            .doc("value of the Isosurface mode")
            .range_from_info("value_range")
            .used_only_when("mode", &["Isosurface"]),
            ParamMeta::new(
                "filtering",
                "Filtering",
                meta::choice(&["Hardware", "Shader"]),
            )
            .doc("trilinear reconstruction by the texture unit or in the shader"),
        ]
    }
}

/// Emission–absorption with a `unit_length` far from the field's size: over the whole field an
/// opacity below 1 builds up to almost nothing (unit ≫ diagonal) or every opacity above a
/// trace to a wall (unit ≪ diagonal), while an opacity of exactly 1 is opaque at any length.
/// Review 34: a 0.5 µm-voxel volume in mm with the default unit 1 showed only its brightest
/// voxels, a 3×3-pixel dot, with nothing said. Says how far opacity 0.5 builds over the
/// diagonal, and what to set.
fn unit_length_note(mode: VolumeMode, unit: f64, diagonal: f64) -> Option<String> {
    if mode != VolumeMode::Emission || diagonal.is_nan() || diagonal <= 0.0 {
        return None;
    }
    let ratio = unit / diagonal;
    if (1e-5..=10.0).contains(&ratio) {
        return None;
    }
    let built = 1.0 - 0.5f64.powf(diagonal / unit);
    Some(format!(
        "the colour map's unit_length {} is {}× the field's diagonal {}: across the whole field \
         an opacity of 0.5 builds up to {} of 1{}; set unit_length near the field's size or \
         its voxel spacing",
        voxflow::util::num(unit),
        voxflow::util::num(ratio),
        voxflow::util::num(diagonal),
        voxflow::util::num(built),
        if ratio > 1.0 {
            ", so only voxels of opacity 1 show"
        } else {
            ", a wall"
        }
    ))
}

/// The Isosurface mode with an isovalue that no finite voxel crosses draws nothing: says so,
/// with the values there are, in `surface.isosurface`'s words and by its tie rule (the
/// shader's `above`: a voxel equal to a positive isovalue counts as above it), rather than
/// leave a blank image unexplained.
/// A transfer function of opacity 0 over every value the field has draws nothing in the
/// modes that weigh by opacity (review40: a blank emission image, status ok, no word, while
/// the Isosurface mode said why). Fields with NaN or ±Inf voxels are left alone: the shader's
/// rules for them may reach values outside the finite range.
fn transparent_note(
    mode: VolumeMode,
    tf: &TransferFunction,
    st: voxflow::data::FieldStats,
) -> Option<String> {
    if mode == VolumeMode::Isosurface || st.non_finite > 0 || st.min.is_nan() || st.max.is_nan() {
        return None;
    }
    let (a, b) = (tf.normalize(st.min), tf.normalize(st.max));
    if tf.max_opacity_in(a, b) > 0.0 {
        return None;
    }
    let (lo, hi) = tf.range();
    let num = voxflow::util::num;
    Some(format!(
        "nothing is drawn: the transfer function's opacity is 0 over all the field's values, \
         {} … {} (at {} … {} of its range {} … {})",
        num(st.min),
        num(st.max),
        num(a),
        num(b),
        num(lo),
        num(hi)
    ))
}

/// The shader reconstructs values in f32: far from zero for the colour map's range, f32's
/// steps there are a visible part of it, and interpolated values round to them (review40:
/// 1e6 + [0, 1.3] in MIP, contour bands up to 19/255 that the data do not have, no word).
/// Said when a step at the field's largest magnitude exceeds a level of 8-bit colour (1e5 +
/// [0, 1.3]: 0.6 %, up to 5/255 off in review40's MIP; 1e4: 0.08 %, within 1/255).
fn f32_steps_note(st: voxflow::data::FieldStats, (lo, hi): (f64, f64)) -> Option<String> {
    let m = st.min.abs().max(st.max.abs());
    if !(m.is_finite() && hi > lo) {
        return None;
    }
    let x = m as f32;
    let ulp = f64::from(f32::from_bits(x.to_bits() + 1) - x);
    let share = ulp / (hi - lo);
    (share > 1.0 / 255.0).then(|| {
        let num = voxflow::util::num;
        format!(
            "the field's values reach {} and the colour map's range is {} … {}: f32, in which \
             the GPU interpolates, steps by {} there, {:.1} % of the range, so the image shows \
             bands; rescale the field first (filter.window, e.g. to 0 … 1)",
            num(m),
            num(lo),
            num(hi),
            num(ulp),
            share * 100.0
        )
    })
}

fn iso_outside_note(
    p: &VolumeParams,
    st: voxflow::data::FieldStats,
    finite: bool,
) -> Option<String> {
    if p.mode != VolumeMode::Isosurface {
        return None;
    }
    // (Stats of a field with no finite value read 0 … 0: `finite` says so.)
    if !(finite && st.min.is_finite() && st.max.is_finite()) {
        return Some(format!(
            "no surface: the field has no finite value, so the isovalue {} is never crossed",
            p.isovalue
        ));
    }
    crate::modules::surface::isosurface::empty_note(p.isovalue, st)
}

/// The `volume.render` module.
pub struct VolumeRender;

impl NodeModule for VolumeRender {
    type Params = VolumeParams;
    fn info() -> ModuleInfo {
        ModuleInfo {
            type_id: "volume.render",
            name: "Volume render",
            // 2: `iso_value` became `isovalue`, as `surface.isosurface` spells it.
            type_version: 2,
            doc: "Ray casts a field through a transfer function (emission–absorption, MIP, MinIP, average, isosurface); the viewer mixes it with its opaque geometry.",
            inputs: vec![
                PortSpec::input("field", PortType::Field, "the field to render"),
                PortSpec::input(
                    "colormap",
                    PortType::Colormap,
                    "colour and opacity per unit length",
                ),
            ],
            outputs: vec![PortSpec::output(
                "scene",
                PortType::Scene,
                "the volume, for a viewer",
            )],
            sink: false,
        }
    }
    fn run(p: &VolumeParams, inputs: &Inputs, _: &RunContext) -> Result<Outputs, NodeError> {
        let field = inputs.field("field")?.clone();
        let transfer = inputs.colormap("colormap")?.clone();
        // The raycaster takes at most MAX_STEPS samples a ray (shaders/volume.wgsl); a step
        // that needs more on the box's diagonal would cut rays short without a sign.
        let (lo, hi) = field.bounds();
        let diagonal = (0..3).map(|a| (hi[a] - lo[a]).powi(2)).sum::<f64>().sqrt();
        let style = p.style();
        let h = voxflow::render::world_step(&VolumeRenderable {
            field: field.clone(),
            transfer: transfer.clone(),
            style: style.clone(),
        });
        let (samples, most) = (diagonal / h, f64::from(voxflow::render::MAX_RAY_SAMPLES));
        if samples.is_nan() || samples > most {
            // The bound from the world step per unit of `step` (a subnormal step made `samples`
            // infinite and the advice `step ≥ inf`).
            let sp = field.spacing();
            let fine = diagonal / (sp[0].min(sp[1]).min(sp[2]) * most);
            return Err(NodeError::Failed(format!(
                "step {} is too small for this field: a ray along its diagonal would take \
                 {:.3e} samples, more than the {most} a ray takes at most; use step ≥ {fine:.3e}",
                voxflow::util::num(p.step),
                samples
            )));
        }
        let (vlo, vhi) = field.value_range();
        let unit_length = transfer.unit_length();
        let stats = field.stats();
        let finite = field.finite_range().is_some();
        let non_finite = stats.non_finite;
        let transparent = transparent_note(p.mode, &transfer, stats);
        let coarse = f32_steps_note(stats, transfer.range());
        let r = Renderable::Volume(VolumeRenderable {
            field,
            transfer,
            style,
        });
        let out = Outputs::new()
            .with("scene", Value::Scene(Arc::new(r)))
            .with_info("world_step", h)
            .with_info("diagonal_samples", samples.ceil());
        let out = if non_finite > 0 && p.filtering == Filtering::Hardware {
            out.with_note(format!(
                "{non_finite} voxels are NaN or ±Inf: reconstructed in the shader (filtering \
                 Shader), whose rules keep them; the texture unit would spread them as NaN"
            ))
        } else {
            out
        };
        let out = match unit_length_note(p.mode, unit_length, diagonal) {
            Some(n) => out.with_note(n),
            None => out,
        };
        let out = match iso_outside_note(p, stats, finite) {
            Some(n) => out.with_note(n),
            None => out,
        };
        let out = match transparent {
            Some(n) => out.with_note(n),
            None => out,
        };
        let out = match coarse {
            Some(n) => out.with_note(n),
            None => out,
        };
        // The field's finite values, for the editor's isovalue slider (as the isosurface's).
        Ok(if finite && vlo.is_finite() && vhi.is_finite() {
            out.with_info("value_range", vec![vlo, vhi])
        } else {
            out
        })
    }
    fn migrate(from_version: u32, text: &str) -> Result<String, String> {
        match from_version {
            // The key renamed in place, padded to its old length so that a later error in
            // the params is still located at the right column.
            1 => Ok(rename_key(text, "iso_value", "isovalue ")),
            2 => Ok(text.to_string()),
            0 => Err("no migration from type_version 0 to 2 (versions start at 1)".to_string()),
            v => Err(crate::graph::newer_version_message(v, 2)),
        }
    }
}

/// `text` (a params tuple) with the field name `old` (followed by `:`) renamed to `new`; a
/// word that merely contains `old`, or is not a key, is left.
fn rename_key(text: &str, old: &str, new: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(at) = rest.find(old) {
        let before_ok = !rest[..at]
            .chars()
            .next_back()
            .is_some_and(|c| c.is_alphanumeric() || c == '_');
        let after = &rest[at + old.len()..];
        let key = before_ok && after.trim_start().starts_with(':');
        out.push_str(&rest[..at]);
        out.push_str(if key { new } else { old });
        rest = after;
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_unit_length_far_from_the_fields_size_is_noted() {
        // 0.5 µm voxels in mm, 16³: diagonal ≈ 0.013, unit 1.
        let n = unit_length_note(VolumeMode::Emission, 1.0, 0.013).unwrap();
        assert!(n.contains("only voxels of opacity 1 show"), "{n}");
        assert!(unit_length_note(VolumeMode::Emission, 1e-3, 1e4)
            .unwrap()
            .contains("a wall"));
        // Voxel-sized and field-sized units say nothing; nor do the other modes.
        assert_eq!(unit_length_note(VolumeMode::Emission, 1.0, 443.0), None);
        assert_eq!(unit_length_note(VolumeMode::Emission, 2.0, 2.0), None);
        assert_eq!(unit_length_note(VolumeMode::Mip, 1.0, 0.013), None);
    }

    #[test]
    fn f32_steps_that_show_in_the_colour_range_are_noted() {
        let st = |min, max| voxflow::data::FieldStats {
            min,
            max,
            mean: 0.0,
            non_finite: 0,
        };
        let n = f32_steps_note(st(1e6, 1e6 + 1.3), (1e6, 1e6 + 1.3)).unwrap();
        assert!(n.contains("steps by 0.0625 there, 4.8 %"), "{n}");
        // A CT in HU, u16 counts, a unit range: f32 is fine.
        assert_eq!(f32_steps_note(st(-1024.0, 3071.0), (-1000.0, 2000.0)), None);
        assert_eq!(f32_steps_note(st(0.0, 65535.0), (0.0, 10.0)), None);
        assert_eq!(f32_steps_note(st(0.0, 1.0), (0.0, 1.0)), None);
        assert!(f32_steps_note(st(1e5, 1e5 + 1.3), (1e5, 1e5 + 1.3)).is_some());
        assert_eq!(f32_steps_note(st(1e4, 1e4 + 1.3), (1e4, 1e4 + 1.3)), None);
        assert_eq!(f32_steps_note(st(1e6, 1e6), (1e6, 1e6)), None);
    }

    /// review40: a CT window in HU on data in other units drew a blank image with no word.
    #[test]
    fn a_transfer_function_transparent_over_the_data_is_noted() {
        use voxflow::data::ControlPoint;
        let st = |min, max, non_finite| voxflow::data::FieldStats {
            min,
            max,
            mean: 0.0,
            non_finite,
        };
        let pt = |x, opacity| ControlPoint {
            x,
            rgb: [1.0; 3],
            opacity,
        };
        let tf =
            TransferFunction::new((150.0, 200.0), vec![pt(0.0, 0.0), pt(1.0, 0.8)], 1.0).unwrap();
        let n = transparent_note(VolumeMode::Emission, &tf, st(-39.0, 98.0, 0)).unwrap();
        assert!(
            n.contains("opacity is 0 over all the field's values, -39 … 98")
                && n.contains("range 150 … 200"),
            "{n}"
        );
        assert!(transparent_note(VolumeMode::Mip, &tf, st(-39.0, 98.0, 0)).is_some());
        // Data reaching the opaque part, the Isosurface mode (its own note) and fields with
        // NaN or Inf voxels are not noted.
        assert_eq!(
            transparent_note(VolumeMode::Emission, &tf, st(-39.0, 160.0, 0)),
            None
        );
        assert_eq!(
            transparent_note(VolumeMode::Isosurface, &tf, st(-39.0, 98.0, 0)),
            None
        );
        assert_eq!(
            transparent_note(VolumeMode::Emission, &tf, st(-39.0, 98.0, 3)),
            None
        );
        // Opaque only below the range: data below it take its first point's opacity.
        let low =
            TransferFunction::new((150.0, 200.0), vec![pt(0.0, 0.5), pt(1.0, 0.0)], 1.0).unwrap();
        assert_eq!(
            transparent_note(VolumeMode::Emission, &low, st(-39.0, 98.0, 0)),
            None
        );
    }

    #[test]
    fn an_isovalue_no_voxel_reaches_is_noted_in_the_isosurface_mode() {
        let p = |mode, isovalue| VolumeParams {
            mode,
            isovalue,
            ..VolumeParams::default()
        };
        let st = |min, max| voxflow::data::FieldStats {
            min,
            max,
            mean: 0.0,
            non_finite: 0,
        };
        let iso = |v| iso_outside_note(&p(VolumeMode::Isosurface, v), st(0.0, 250.0), true);
        let n = iso(900.0).unwrap();
        assert!(n.contains("every voxel is below the isovalue 900"), "{n}");
        assert!(n.contains("finite values 0 … 250"), "{n}");
        assert!(iso(-1.0).unwrap().contains("at or above"));
        // At the lowest value the tie rule puts every voxel above it: nothing is drawn.
        assert!(iso(0.0).unwrap().contains("at or above"));
        let none = st(f64::NAN, f64::NAN);
        assert!(iso_outside_note(&p(VolumeMode::Isosurface, 1.0), none, true).is_some());
        // All NaN: stats of 0 … 0, and no finite value.
        let n = iso_outside_note(&p(VolumeMode::Isosurface, 1.0), st(0.0, 0.0), false).unwrap();
        assert!(n.contains("no finite value"), "{n}");
        // Inside the range, at its top, and in the other modes: nothing.
        for v in [125.0, 250.0] {
            assert_eq!(iso(v), None);
        }
        assert_eq!(
            iso_outside_note(&p(VolumeMode::Mip, 900.0), st(0.0, 250.0), true),
            None
        );
    }

    /// The inspector greys out the isovalue outside the Isosurface mode, saying why.
    #[test]
    fn the_isovalue_is_marked_unused_outside_the_isosurface_mode() {
        let metas = <VolumeParams as voxflow::graph::ParamRules>::meta();
        let iso = metas
            .iter()
            .find(|m| m.path == "isovalue")
            .expect("isovalue");
        let mut j = serde_json::to_value(VolumeParams::default()).expect("json");
        for (mode, used) in [
            ("Emission", false),
            ("Mip", false),
            ("Average", false),
            ("Isosurface", true),
        ] {
            j["mode"] = serde_json::json!(mode);
            let why = iso.ignored_reason(&j);
            assert_eq!(why.is_none(), used, "{mode}: {why:?}");
            if let Some(w) = why {
                assert!(w.contains("`mode` is Isosurface"), "{w}");
            }
        }
        // Shading is used by Emission and Isosurface, not by the projections.
        let shading = metas.iter().find(|m| m.path == "shading").expect("shading");
        j["mode"] = serde_json::json!("Mip");
        assert!(shading.is_ignored(&j));
        j["mode"] = serde_json::json!("Isosurface");
        assert!(!shading.is_ignored(&j));
    }

    #[test]
    fn a_type_version_1_project_with_iso_value_loads_as_isovalue() {
        let mut r = voxflow::graph::Registry::new();
        r.register::<VolumeRender>();
        let r = Arc::new(r);
        let old = "Project(format_version: 1, nodes: [Node(id: 1, name: \"v\", \
            type_id: \"volume.render\", type_version: 1, pos: (0, 0), \
            params: (mode: Isosurface, iso_value : 3.5, step: 0.5))], links: [])";
        let net = voxflow::project::load_str(old, "old.ron", r.clone()).unwrap();
        let p = net.node(1).unwrap().params_as::<VolumeParams>().unwrap();
        assert_eq!((p.isovalue, p.step), (3.5, 0.5));
        let saved = voxflow::project::to_string(&net);
        assert!(saved.contains("type_version: 2") && saved.contains("isovalue: 3.5"));
        // A later error in migrated params is still located at its column.
        let bad = old.replace("step: 0.5", "step: x");
        let Err(e) = voxflow::project::load_str(&bad, "old.ron", r.clone()) else {
            panic!("loaded");
        };
        let current = bad
            .replace("type_version: 1", "type_version: 2")
            .replace("iso_value :", "isovalue  :");
        let Err(e2) = voxflow::project::load_str(&current, "new.ron", r.clone()) else {
            panic!("loaded");
        };
        assert_eq!((e.line, e.col), (e2.line, e2.col), "{e}");
        // And a refused value at its key.
        let bad = old.replace("iso_value : 3.5", "iso_value : NaN");
        let Err(e) = voxflow::project::load_str(&bad, "old.ron", r.clone()) else {
            panic!("loaded");
        };
        assert_eq!(e.col, bad.find("iso_value").unwrap() + 1, "{e}");
        assert!(e.message.contains("isovalue"), "{e}");
        // Only the key is renamed.
        assert_eq!(
            rename_key(
                "(a_iso_value: 1, iso_value: 2, b: iso_value)",
                "iso_value",
                "isovalue "
            ),
            "(a_iso_value: 1, isovalue : 2, b: iso_value)"
        );
    }

    #[test]
    fn params_round_trip_and_validate() {
        let p = VolumeParams::default();
        assert_eq!(p.style(), VolumeStyle::default());
        assert!(p.validate().is_ok());
        let text = ron::to_string(&p).unwrap();
        let back: VolumeParams = ron::from_str(&text).unwrap();
        assert_eq!(back, p);
        let bad = VolumeParams {
            step: 0.0,
            ..p.clone()
        };
        assert_eq!(bad.validate().unwrap_err().field, "step");
        let bad = VolumeParams {
            blend_bits: 12,
            ..p.clone()
        };
        assert_eq!(bad.validate().unwrap_err().field, "blend_bits");
        let bad = VolumeParams {
            sampling: Sampling::Adaptive { tolerance: -1.0 },
            ..p.clone()
        };
        assert_eq!(bad.validate().unwrap_err().field, "sampling");
        let bad = VolumeParams {
            early_termination: 1.5,
            ..p
        };
        assert_eq!(bad.validate().unwrap_err().field, "early_termination");
        // `filtering` is saved by name and an unknown one is refused at load.
        let shader = VolumeParams {
            filtering: Filtering::Shader,
            ..VolumeParams::default()
        };
        let text = ron::to_string(&shader).unwrap();
        assert!(text.contains("filtering:Shader"), "{text}");
        assert_eq!(ron::from_str::<VolumeParams>(&text).unwrap(), shader);
        let err = ron::from_str::<VolumeParams>("(filtering: Bilinear)").unwrap_err();
        assert!(err.to_string().contains("Bilinear"), "{err}");
        // A project saved before `filtering` existed loads with the default.
        let old: VolumeParams = ron::from_str("(step: 2.0)").unwrap();
        assert_eq!(old.filtering, Filtering::default());
        // Every metadata path exists in the params' JSON (the tolerance under its variant).
        let json = serde_json::to_value(VolumeParams {
            sampling: Sampling::Adaptive { tolerance: 0.01 },
            ..VolumeParams::default()
        })
        .unwrap();
        for m in VolumeParams::meta() {
            assert!(meta::json_get(&json, m.path).is_some(), "{}", m.path);
        }
    }
}
