//! `slice.ortho`: an axis-aligned slice, sampled trilinearly and colour-mapped after
//! interpolation on the GPU (see `shaders/slice.wgsl`).

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use voxflow::data::{Interpolation, Renderable, SliceRenderable};
use voxflow::graph::{
    Inputs, ModuleInfo, NodeError, NodeModule, Outputs, ParamDoc, ParamError, ParamMeta,
    ParamRules, PortSpec, PortType, RunContext, Value,
};

use super::plane::{Axis, PlaneSpec};

/// Params of `slice.ortho`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct OrthoParams {
    pub axis: Axis,
    /// World coordinate along the axis (inside the field's bounds).
    pub position: f64,
    /// Values below this (and NaN) are not drawn (binary transparency); `None` draws
    /// everything.
    pub transparent_below: Option<f64>,
    /// `Linear` (trilinear) or `Nearest` (the nearest voxel's value: labels).
    pub interpolation: Interpolation,
}

impl ParamRules for OrthoParams {
    fn validate(&self) -> Result<(), ParamError> {
        if !self.position.is_finite() {
            return Err(ParamError::new("position", "must be finite"));
        }
        check_threshold(self.transparent_below)
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc {
                name: "axis",
                doc: "X | Y | Z",
            },
            ParamDoc {
                name: "position",
                doc: "world coordinate along the axis, within the field's bounds (±1e-6 voxel)",
            },
            THRESHOLD_DOC,
            INTERPOLATION_DOC,
        ]
    }

    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::{units::*, *};
        let inf = f64::INFINITY;
        vec![
            ParamMeta::new("axis", "Axis", choice(&["X", "Y", "Z"])),
            ParamMeta::new("position", "Position", number(-inf, inf, 0.01, WORLD))
                .doc("world coordinate along the axis, within the field's bounds (±1e-6 voxel)")
                .range_from_info("position_range"),
            threshold_meta(),
            interpolation_meta(),
        ]
    }
}

pub(crate) fn slice_ports() -> (Vec<PortSpec>, Vec<PortSpec>) {
    (
        vec![
            PortSpec::input("field", PortType::Field, "the field to slice"),
            PortSpec::input(
                "colormap",
                PortType::Colormap,
                "colours applied after interpolation",
            ),
        ],
        vec![PortSpec::output(
            "slice",
            PortType::Scene,
            "the slice, for a viewer",
        )],
    )
}

pub(crate) const THRESHOLD_DOC: ParamDoc = ParamDoc {
    name: "transparent_below",
    doc: "None | Some(value): values below it, and NaN, are not drawn",
};

pub(crate) const INTERPOLATION_DOC: ParamDoc = ParamDoc {
    name: "interpolation",
    doc: "Linear (trilinear) | Nearest (the nearest voxel's value, for labels and masks)",
};

pub(crate) fn interpolation_meta() -> ParamMeta {
    use voxflow::graph::meta::*;
    ParamMeta::new(
        "interpolation",
        "Interpolation",
        choice(&["Linear", "Nearest"]),
    )
    .doc(
        "Linear reads the field trilinearly; Nearest shows each voxel's own value, as a label \
         or segmentation volume needs (no label appears between two others)",
    )
}

pub(crate) fn threshold_meta() -> ParamMeta {
    use voxflow::graph::meta::*;
    let inf = f64::INFINITY;
    ParamMeta::new(
        "transparent_below",
        "Transparent below",
        optional(number(-inf, inf, 0.01, "")),
    )
    .doc("values below this (data units), and NaN, are not drawn; unset draws everything")
}

pub(crate) fn check_threshold(t: Option<f64>) -> Result<(), ParamError> {
    if t.is_some_and(|t| !t.is_finite()) {
        return Err(ParamError::new("transparent_below", "must be finite"));
    }
    Ok(())
}

pub(crate) fn make_slice(
    spec: &PlaneSpec,
    transparent_below: Option<f64>,
    interpolation: Interpolation,
    inputs: &Inputs,
) -> Result<Outputs, NodeError> {
    let field = inputs.field("field")?.clone();
    let colormap = inputs.colormap("colormap")?.clone();
    let plane = spec.resolve(&field)?;
    let r = Renderable::Slice(SliceRenderable {
        field,
        colormap,
        a: plane.a,
        v1: plane.v1,
        v2: plane.v2,
        transparent_below,
        interpolation,
    });
    Ok(Outputs::new().with("slice", Value::Scene(Arc::new(r))))
}

/// The `slice.ortho` module.
pub struct OrthoSlice;

impl NodeModule for OrthoSlice {
    type Params = OrthoParams;
    fn info() -> ModuleInfo {
        let (inputs, outputs) = slice_ports();
        ModuleInfo {
            type_id: "slice.ortho",
            name: "Ortho slice",
            type_version: 1,
            doc: "An axis-aligned slice, trilinear or nearest, colour-mapped after interpolation.",
            inputs,
            outputs,
            sink: false,
        }
    }
    fn run(p: &OrthoParams, inputs: &Inputs, _: &RunContext) -> Result<Outputs, NodeError> {
        let out = make_slice(
            &PlaneSpec::Ortho {
                axis: p.axis,
                position: p.position,
            },
            p.transparent_below,
            p.interpolation,
            inputs,
        )?;
        // The extent along the axis, for the editor's position slider.
        let (lo, hi) = inputs.field("field")?.bounds();
        let a = p.axis as usize;
        Ok(out.with_info("position_range", vec![lo[a], hi[a]]))
    }
}
