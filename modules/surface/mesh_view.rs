//! `surface.view`: a mesh as a lit surface for a viewer (Amira's SurfaceView): one colour, or
//! the mesh's per-vertex scalar through a colour map when both are there. Lets the results of
//! the mesh tools (connectivity, smooth, simplify) be shown, which output only meshes.

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use voxflow::data::{Renderable, SurfaceColoring, SurfaceRenderable};
use voxflow::graph::{
    Inputs, ModuleInfo, NodeError, NodeModule, Outputs, ParamDoc, ParamError, ParamMeta,
    ParamRules, PortSpec, PortType, RunContext, Value,
};

/// Params of `surface.view`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SurfaceViewParams {
    /// Surface colour (RGB 0 – 1) when no colour map is connected or the mesh has no scalar.
    pub color: [f32; 3],
    /// Light back faces too.
    pub two_sided: bool,
}

impl Default for SurfaceViewParams {
    fn default() -> Self {
        SurfaceViewParams {
            color: [0.85, 0.75, 0.55],
            two_sided: true,
        }
    }
}

impl ParamRules for SurfaceViewParams {
    fn validate(&self) -> Result<(), ParamError> {
        if self.color.iter().any(|c| !(0.0..=1.0).contains(c)) {
            return Err(ParamError::new("color", "components must lie in 0 – 1"));
        }
        Ok(())
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc {
                name: "color",
                doc: "(r, g, b) 0 – 1, used without a colour map",
            },
            ParamDoc {
                name: "two_sided",
                doc: "true | false",
            },
        ]
    }
    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::*;
        vec![
            ParamMeta::new("color", "Colour", ParamKind::Color)
                .doc("used when no colour map is connected or the mesh has no scalar"),
            ParamMeta::new("two_sided", "Two-sided", ParamKind::Bool).doc("light back faces too"),
        ]
    }
}

/// The `surface.view` module.
pub struct SurfaceView;

impl NodeModule for SurfaceView {
    type Params = SurfaceViewParams;
    fn info() -> ModuleInfo {
        ModuleInfo {
            type_id: "surface.view",
            name: "Surface view",
            type_version: 1,
            doc: "Shows a mesh as a lit surface: one colour, or its scalar through a colour map.",
            inputs: vec![
                PortSpec::input("mesh", PortType::Mesh, "the mesh"),
                PortSpec::input("colormap", PortType::Colormap, "colours the mesh's scalar")
                    .optional(),
            ],
            outputs: vec![PortSpec::output(
                "surface",
                PortType::Scene,
                "the lit surface, for a viewer",
            )],
            sink: false,
        }
    }
    fn run(
        p: &SurfaceViewParams,
        inputs: &Inputs,
        _ctx: &RunContext,
    ) -> Result<Outputs, NodeError> {
        p.validate().map_err(|e| e.to_string())?;
        let mesh = inputs.mesh("mesh")?;
        mesh.validate().map_err(|e| format!("input mesh: {e}"))?;
        let coloring = match (inputs.opt_colormap("colormap"), &mesh.scalars) {
            (Some(tf), Some(_)) => SurfaceColoring::Mapped(tf.clone()),
            _ => SurfaceColoring::Solid(p.color),
        };
        let r = Renderable::Surface(SurfaceRenderable {
            mesh: mesh.clone(),
            coloring,
            two_sided: p.two_sided,
        });
        Ok(Outputs::new().with("surface", Value::Scene(Arc::new(r))))
    }
}
