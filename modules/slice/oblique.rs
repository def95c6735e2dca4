//! `slice.oblique`: an arbitrary plane `a + λ·v1 + μ·v2` (or origin + normal, or a plane of
//! the field's grid), sampled trilinearly (or nearest) and colour-mapped after interpolation
//! on the GPU.

use serde::{Deserialize, Serialize};
use voxflow::graph::{
    Inputs, ModuleInfo, NodeError, NodeModule, Outputs, ParamDoc, ParamError, ParamMeta,
    ParamRules, RunContext,
};

use super::ortho::{check_threshold, make_slice, slice_ports, INTERPOLATION_DOC, THRESHOLD_DOC};
use super::plane::PlaneSpec;
use voxflow::data::Interpolation;

/// Params of `slice.oblique`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObliqueParams {
    pub plane: PlaneSpec,
    /// Values below this (and NaN) are not drawn (binary transparency); `None` draws
    /// everything.
    pub transparent_below: Option<f64>,
    /// `Linear` (trilinear) or `Nearest` (the nearest voxel's value: labels).
    pub interpolation: Interpolation,
}

impl Default for ObliqueParams {
    fn default() -> Self {
        ObliqueParams {
            plane: PlaneSpec::OriginNormal {
                origin: [0.0; 3],
                normal: [1.0, 1.0, 1.0],
            },
            transparent_below: None,
            interpolation: Interpolation::Linear,
        }
    }
}

impl ParamRules for ObliqueParams {
    fn validate(&self) -> Result<(), ParamError> {
        self.plane
            .validate()
            .map_err(|e| ParamError::new("plane", e))?;
        check_threshold(self.transparent_below)
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc {
                name: "plane",
                doc: "Vectors(a, v1, v2) with v1 × v2 ≠ 0 | OriginNormal(origin, normal ≠ 0) | Ortho(axis, position) | Grid(axis: I | J | K, index): the plane of the field's own grid at a (continuous) voxel index, the acquisition's slice of a tilted scan; the plane must cut the field",
            },
            THRESHOLD_DOC,
            INTERPOLATION_DOC,
        ]
    }

    fn meta() -> Vec<ParamMeta> {
        let mut m = super::plane::plane_meta();
        m.push(super::ortho::threshold_meta());
        m.push(super::ortho::interpolation_meta());
        m
    }
}

/// The `slice.oblique` module.
pub struct ObliqueSlice;

impl NodeModule for ObliqueSlice {
    type Params = ObliqueParams;
    fn info() -> ModuleInfo {
        let (inputs, outputs) = slice_ports();
        ModuleInfo {
            type_id: "slice.oblique",
            name: "Oblique slice",
            type_version: 1,
            doc: "An arbitrary plane through the field, or a plane of its grid, trilinear or nearest, colour-mapped after interpolation.",
            inputs,
            outputs,
            sink: false,
        }
    }
    fn run(p: &ObliqueParams, inputs: &Inputs, _: &RunContext) -> Result<Outputs, NodeError> {
        make_slice(&p.plane, p.transparent_below, p.interpolation, inputs)
    }
}
