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

/// Radius of the scene's bounding sphere beyond which the renderer's f32 arithmetic (ray set-up,
/// clip-space products) no longer holds: measured in review 34's sweep, a 16³ field at
/// spacing 10¹⁹ (radius 1.3·10²⁰) drew as at spacing 1, at 10²⁰ its MIP was empty; down to
/// a radius of 1.3·10⁻¹⁸ it drew as at 1, below the camera's 10⁻¹⁸ floor it shrinks.
const SCENE_RADIUS_DRAWN: (f64, f64) = (1e-18, 5e20);

/// A note when the scene is too small or too large for the renderer to draw it right (rather
/// than a blank or wrong image with nothing said).
fn scale_note((lo, hi): ([f64; 3], [f64; 3])) -> Option<String> {
    let r = 0.5 * (0..3).map(|a| (hi[a] - lo[a]).powi(2)).sum::<f64>().sqrt();
    let far = (0..3)
        .map(|a| lo[a].abs().max(hi[a].abs()))
        .fold(0.0, f64::max);
    let (small, big) = SCENE_RADIUS_DRAWN;
    let what = if r > big || far > big || !r.is_finite() {
        "large"
    } else if r < small && r > 0.0 {
        "small"
    } else {
        return None;
    };
    Some(format!(
        "the scene is too {what} for the renderer to draw it right: its bounding sphere's \
         radius is {} world units, with coordinates up to {} (drawn right within {small:e} – \
         {big:e}); give the data's spacing in another length unit",
        voxflow::util::num(r),
        voxflow::util::num(far)
    ))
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
        let scale = scale_note(voxflow::render::scene_bounds(&scene));
        if !scene
            .iter()
            .any(|r| matches!(r.as_ref(), Renderable::Volume(_)))
        {
            let img = render_scene(&gpu, &scene, &p.camera, w, h, bg)?;
            let out = Outputs::new().with("image", Value::Image(Arc::new(img)));
            return Ok(match scale {
                Some(n) => out.with_note(n),
                None => out,
            });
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
        if let Some(n) = scale {
            out = out.with_note(n);
        } else if c.volumes > 0 && c.rays == 0 && !all_empty {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenes_beyond_what_f32_draws_are_noted() {
        let cube = |h: f64| ([0.0; 3], [h; 3]);
        assert_eq!(scale_note(cube(1.0)), None);
        assert_eq!(scale_note(cube(1e-15)), None);
        assert_eq!(scale_note(cube(1e20)), None);
        assert!(scale_note(cube(1e-19)).unwrap().contains("too small"));
        assert!(scale_note(cube(1e21)).unwrap().contains("too large"));
        // A small field far out: its coordinates are what overflow.
        assert!(scale_note(([1e21; 3], [1e21 + 1e6; 3]))
            .unwrap()
            .contains("too large"));
    }
}
