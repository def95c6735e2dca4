//! `view.viewer`: composes its scene inputs with depth and renders them on the shared GPU
//! device to an image (offscreen headless; the GUI shows the same image).

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use voxflow::data::Renderable;
use voxflow::graph::{
    Inputs, ModuleInfo, NodeError, NodeModule, Outputs, ParamDoc, ParamError, ParamMeta,
    ParamRules, PortSpec, PortType, RunContext, Value,
};
use voxflow::render::{render_scene, render_scene_counted, CameraParams};

/// Params of `view.viewer`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ViewerParams {
    /// Image width and height in pixels.
    pub size: (u32, u32),
    pub camera: CameraParams,
    /// Background colour, RGB 0 – 1.
    pub background: [f32; 3],
}

impl Default for ViewerParams {
    fn default() -> Self {
        ViewerParams {
            size: (512, 512),
            camera: CameraParams::default(),
            background: [0.08, 0.08, 0.1],
        }
    }
}

impl ParamRules for ViewerParams {
    fn validate(&self) -> Result<(), ParamError> {
        let (w, h) = self.size;
        if w == 0 || h == 0 || w > 8192 || h > 8192 {
            return Err(ParamError::new(
                "size",
                format!("each side must be 1 – 8192, got ({w}, {h})"),
            ));
        }
        self.camera
            .validate()
            .map_err(|e| ParamError::new("camera", e))?;
        if self.background.iter().any(|c| !(0.0..=1.0).contains(c)) {
            return Err(ParamError::new(
                "background",
                "components must lie in 0 – 1",
            ));
        }
        Ok(())
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc { name: "size", doc: "(width, height), 1 – 8192 each" },
            ParamDoc { name: "camera", doc: "(azimuth°, elevation° −90–90, zoom 1e-6–1e6, projection: Perspective | Orthographic, fov_deg 1–170, target: None | Some((x, y, z)))" },
            ParamDoc { name: "background", doc: "(r, g, b), 0 – 1" },
        ]
    }

    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::{units::*, *};
        let inf = f64::INFINITY;
        vec![
            ParamMeta::new(
                "size",
                "Image size",
                int_vector_unit(2, 1.0, 8192.0, PIXELS),
            )
            .doc("(width, height), 1 – 8192 each"),
            ParamMeta::new(
                "camera.azimuth",
                "Azimuth",
                number(-360.0, 360.0, 1.0, DEGREES),
            )
            .doc("turn around the vertical (Z) axis; 0° looks along +Y (from −Y: RAS data, such as NIfTI, are then seen from behind; 180° from the front)"),
            ParamMeta::new(
                "camera.elevation",
                "Elevation",
                number(-90.0, 90.0, 1.0, DEGREES),
            )
            .doc("lift of the eye above the horizontal plane"),
            ParamMeta::new("camera.zoom", "Zoom", log_number(0.01, 100.0, ""))
                .doc("1 frames this viewer's scene's bounding sphere (viewers of different scenes frame differently); larger is closer"),
            ParamMeta::new(
                "camera.projection",
                "Projection",
                choice(&["Perspective", "Orthographic"]),
            ),
            ParamMeta::new(
                "camera.fov_deg",
                "Field of view",
                number(1.0, 170.0, 1.0, DEGREES),
            )
            .doc("vertical field of view (perspective)"),
            ParamMeta::new(
                "camera.target",
                "Target",
                optional(vector(3, -inf, inf, 0.01, WORLD)),
            )
            .doc("point looked at; unset = centre of the scene's bounds"),
            ParamMeta::new("background", "Background", ParamKind::Color),
        ]
    }
}

/// The `view.viewer` module.
pub struct Viewer;

impl NodeModule for Viewer {
    type Params = ViewerParams;
    fn info() -> ModuleInfo {
        ModuleInfo {
            type_id: "view.viewer",
            name: "Viewer",
            type_version: 1,
            doc: "Renders every connected scene item with depth into an image.",
            inputs: vec![
                PortSpec::input("scene", PortType::Scene, "slices, surfaces, volumes").multi(),
            ],
            outputs: vec![PortSpec::output(
                "image",
                PortType::Image,
                "the rendered image",
            )],
            sink: true,
        }
    }
    fn run(p: &ViewerParams, inputs: &Inputs, ctx: &RunContext) -> Result<Outputs, NodeError> {
        let gpu = ctx.gpu.get()?;
        let scene = inputs.scenes("scene");
        let (w, h, bg) = (p.size.0, p.size.1, p.background);
        if !scene
            .iter()
            .any(|r| matches!(r.as_ref(), Renderable::Volume(_)))
        {
            let img = render_scene(&gpu, &scene, &p.camera, w, h, bg)?;
            return Ok(Outputs::new().with("image", Value::Image(Arc::new(img))));
        }
        // With volumes, what the raycaster did goes into the report: samples taken (fewer
        // with empty-space skipping and early termination), rays, and the skip grid's
        // empty blocks.
        let (img, c) = render_scene_counted(&gpu, &scene, &p.camera, w, h, bg)?;
        let mut out = Outputs::new()
            .with("image", Value::Image(Arc::new(img)))
            .with_info("volumes", c.volumes)
            .with_info("volume_samples", c.samples)
            .with_info("volume_rays", c.rays)
            .with_info(
                "samples_per_ray",
                if c.rays > 0 {
                    c.samples as f64 / c.rays as f64
                } else {
                    0.0
                },
            );
        if c.blocks > 0 {
            out = out
                .with_info("skip_blocks", c.blocks)
                .with_info("skip_blocks_empty", c.blocks_empty);
        }
        // A volume that no ray met: thinner than a pixel from this camera (spacing 1000:1
        // had made a needle of it and a blank image, said nowhere; review31), or off screen.
        // (Rays that skipping ends before a sample, every block empty under a transparent map,
        // are not counted either: that is no such case.)
        let all_empty = c.blocks > 0 && c.blocks_empty == c.blocks;
        if c.volumes > 0 && c.rays == 0 && !all_empty {
            out = out.with_note(
                "no ray met the volume: from this camera it covers no pixel's centre (thinner \
                 than a pixel, e.g. one axis's extent far smaller than the others', or out of \
                 view); zoom in or aim the camera at it"
                    .to_string(),
            );
        }
        Ok(out)
    }
}
