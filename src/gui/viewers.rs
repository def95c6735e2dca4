//! Viewer panels: each `view.viewer` node's scene (renderables the worker computed upstream)
//! rendered by the same `render_scene` code as headless runs, straight into a texture on
//! eframe's device, registered with egui-wgpu and shown scaled to the panel. No readback.
//!
//! Colour: the target is `Rgba8Unorm` holding the bytes a headless PNG stores; egui-wgpu
//! treats user textures as gamma-encoded (no sRGB view), so the window shows the PNG's
//! colours exactly (a `…Srgb` view would decode them a second time).
//!
//! Camera: left drag orbits, right/middle drag pans, the wheel zooms; each changes only the
//! viewer node's params (one undo step per drag) and re-renders without evaluating anything.

use std::collections::BTreeMap;
use std::sync::Arc;

use glam::DVec3;

use crate::data::Renderable;
use crate::graph::NodeId;
use crate::modules::view::viewer::ViewerParams;
use crate::render::{render_scene_texture, scene_bounds, CameraParams, RenderContext};

/// What a viewer texture was rendered from (re-render when it changes).
#[derive(Clone, PartialEq)]
struct Key {
    items: Vec<usize>,
    params: ViewerParams,
}

struct Slot {
    key: Key,
    texture: wgpu::Texture,
    id: egui::TextureId,
    error: Option<String>,
}

/// GPU side of the viewers: eframe's device and the egui-wgpu renderer.
pub struct ViewerGpu {
    pub ctx: Arc<RenderContext>,
    pub render_state: egui_wgpu::RenderState,
}

/// Every viewer's texture.
#[derive(Default)]
pub struct Viewers {
    slots: BTreeMap<NodeId, Slot>,
    errors: BTreeMap<NodeId, String>,
    /// Number of scene renders (tests and the benchmark read it).
    pub renders: u64,
}

/// A camera change from the viewer panel.
pub struct CameraEdit {
    pub viewer: NodeId,
    pub camera: CameraParams,
    /// Still dragging (coalesce into one undo step).
    pub dragging: bool,
}

impl Viewers {
    /// Renders viewer `id` if its scene or params changed; returns its texture and size.
    pub fn update(
        &mut self,
        gpu: &ViewerGpu,
        id: NodeId,
        params: &ViewerParams,
        items: &[Arc<Renderable>],
    ) -> Option<(egui::TextureId, [u32; 2])> {
        let key = Key {
            items: items
                .iter()
                .map(|i| Arc::as_ptr(i) as *const u8 as usize)
                .collect(),
            params: params.clone(),
        };
        let size = [params.size.0, params.size.1];
        if let Some(s) = self.slots.get(&id) {
            if s.key == key {
                return s.error.is_none().then_some((s.id, size));
            }
        }
        self.renders += 1;
        let result = render_scene_texture(
            &gpu.ctx,
            items,
            &params.camera,
            params.size.0,
            params.size.1,
            params.background,
        );
        match result {
            Ok(texture) => {
                let view = texture.create_view(&Default::default());
                let mut renderer = gpu.render_state.renderer.write();
                let tex_id = match self.slots.get(&id) {
                    Some(s) => {
                        renderer.update_egui_texture_from_wgpu_texture(
                            &gpu.render_state.device,
                            &view,
                            wgpu::FilterMode::Linear,
                            s.id,
                        );
                        s.id
                    }
                    None => renderer.register_native_texture(
                        &gpu.render_state.device,
                        &view,
                        wgpu::FilterMode::Linear,
                    ),
                };
                self.errors.remove(&id);
                self.slots.insert(
                    id,
                    Slot {
                        key,
                        texture,
                        id: tex_id,
                        error: None,
                    },
                );
                Some((tex_id, size))
            }
            Err(e) => {
                self.errors.insert(id, e.clone());
                if let Some(s) = self.slots.get_mut(&id) {
                    s.key = key;
                    s.error = Some(e);
                }
                None
            }
        }
    }

    /// The last render error of a viewer.
    pub fn error(&self, id: NodeId) -> Option<&str> {
        self.errors.get(&id).map(String::as_str)
    }

    /// The wgpu texture a viewer shows (tests read it back).
    pub fn texture(&self, id: NodeId) -> Option<&wgpu::Texture> {
        self.slots.get(&id).map(|s| &s.texture)
    }

    /// Drops textures of viewers that no longer exist.
    pub fn retain(&mut self, gpu: Option<&ViewerGpu>, keep: impl Fn(NodeId) -> bool) {
        let gone: Vec<NodeId> = self.slots.keys().copied().filter(|id| !keep(*id)).collect();
        for id in gone {
            if let (Some(s), Some(g)) = (self.slots.remove(&id), gpu) {
                g.render_state.renderer.write().free_texture(&s.id);
            }
        }
    }
}

/// The camera after a view-along-axis button: `axis` 0/1/2 = X/Y/Z, `positive` = looking
/// along +axis. Along X and Y, +Z is up. Along ±Z, +Y is up: along +Z (from below, the
/// feet of a RAS volume) that is the radiological axial view, the patient's left on the
/// image's right, as scanner consoles show it; along −Z (from above) the neurological one.
/// (Along +Z with azimuth 0 had put +Y down, the radiological view turned upside down.)
pub fn along_axis(cam: &CameraParams, axis: usize, positive: bool) -> CameraParams {
    let (az, el) = match (axis, positive) {
        (0, true) => (-90.0, 0.0),
        (0, false) => (90.0, 0.0),
        (1, true) => (0.0, 0.0),
        (1, false) => (180.0, 0.0),
        (_, true) => (180.0, -90.0),
        (_, false) => (0.0, 90.0),
    };
    CameraParams {
        azimuth: az,
        elevation: el,
        ..cam.clone()
    }
}

/// The hover text of a view-along-axis button: where the eye is and which way is up (in a
/// RAS volume's terms: x right, y anterior, z superior).
fn axis_hover(axis: usize, positive: bool) -> &'static str {
    match (axis, positive) {
        (0, true) => "look along +X (from the left of a RAS volume), +Z up",
        (0, false) => "look along −X (from the right), +Z up",
        (1, true) => "look along +Y (from behind), +Z up",
        (1, false) => "look along −Y (from the front), +Z up",
        (_, true) => {
            "look along +Z (from the feet), +Y up: radiological, the patient's left on the right"
        }
        (_, false) => {
            "look along −Z (from above), +Y up: neurological, the patient's right on the right"
        }
    }
}

/// Orbits by a pointer delta in points.
pub fn orbit(cam: &CameraParams, dx: f32, dy: f32) -> CameraParams {
    let mut c = cam.clone();
    c.azimuth = (c.azimuth - f64::from(dx) * 0.4).rem_euclid(360.0);
    c.elevation = (c.elevation + f64::from(dy) * 0.4).clamp(-90.0, 90.0);
    c
}

/// Zooms by a wheel delta in points.
pub fn zoom(cam: &CameraParams, scroll: f32) -> CameraParams {
    let mut c = cam.clone();
    c.zoom = (c.zoom * (f64::from(scroll) * 0.003).exp()).clamp(0.05, 50.0);
    c
}

/// Pans by a pointer delta in image pixels of an image `h` pixels high.
pub fn pan(
    cam: &CameraParams,
    items: &[Arc<Renderable>],
    dx: f32,
    dy: f32,
    w: u32,
    h: u32,
) -> CameraParams {
    let bounds = scene_bounds(items);
    let resolved = cam.resolve(bounds, f64::from(w) / f64::from(h.max(1)));
    let (lo, hi) = (DVec3::from(bounds.0), DVec3::from(bounds.1));
    let centre = cam.target.map(DVec3::from).unwrap_or((lo + hi) * 0.5);
    let right = resolved.view.row(0).truncate();
    let up = resolved.view.row(1).truncate();
    let dist = (resolved.eye - centre).length();
    let world_per_px = 2.0 * dist * (cam.fov_deg.to_radians() * 0.5).tan() / f64::from(h.max(1));
    let t = centre - right * (f64::from(dx) * world_per_px) + up * (f64::from(dy) * world_per_px);
    CameraParams {
        target: Some([t.x, t.y, t.z]),
        ..cam.clone()
    }
}

/// Shows a viewer's image with camera controls; returns a camera edit when the user moved it.
pub fn viewer_ui(
    ui: &mut egui::Ui,
    id: NodeId,
    name: &str,
    params: &ViewerParams,
    items: &[Arc<Renderable>],
    texture: Option<(egui::TextureId, [u32; 2])>,
    error: Option<&str>,
) -> (Option<CameraEdit>, egui::Rect) {
    let mut edit: Option<CameraParams> = None;
    let mut dragging = false;
    let cam = &params.camera;
    ui.horizontal_wrapped(|ui| {
        ui.strong(name);
        if ui
            .button("Reset")
            .on_hover_text({
                let d = CameraParams::default();
                format!(
                    "Reset the camera to the viewer's default (azimuth {}°, elevation {}°, zoom {}); \
                     Undo brings back the one before",
                    d.azimuth, d.elevation, d.zoom
                )
            })
            .clicked()
        {
            edit = Some(CameraParams::default());
        }
        for (axis, label) in ["X", "Y", "Z"].iter().enumerate() {
            if ui
                .button(format!("+{label}"))
                .on_hover_text(axis_hover(axis, true))
                .clicked()
            {
                edit = Some(along_axis(cam, axis, true));
            }
            if ui
                .button(format!("−{label}"))
                .on_hover_text(axis_hover(axis, false))
                .clicked()
            {
                edit = Some(along_axis(cam, axis, false));
            }
        }
    });
    let avail = ui.available_size();
    let (w, h) = (params.size.0.max(1) as f32, params.size.1.max(1) as f32);
    // At most 1:1 (image pixels = screen pixels), smaller when the panel is smaller.
    let ppp = ui.ctx().pixels_per_point();
    let scale = ((avail.x / w).min(avail.y / h) * ppp).clamp(0.05, 1.0) / ppp;
    let size = egui::vec2(w * scale, h * scale);
    let (rect, resp) = ui.allocate_exact_size(size, egui::Sense::click_and_drag());
    // Whole pixels, so a 1:1 image is sampled at texel centres (exactly the headless PNG).
    let rect = egui::Rect::from_min_size((rect.min * ppp).round() / ppp, size);
    let resp = resp.on_hover_text("drag: orbit · right/middle drag: pan · wheel: zoom");
    match texture {
        Some((tex, _)) => {
            ui.painter().image(
                tex,
                rect,
                egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
                egui::Color32::WHITE,
            );
            // What is drawn is partial (an input blocked): say so over the image.
            if let Some(msg) = error {
                let galley = ui.painter().layout(
                    msg.to_string(),
                    egui::FontId::proportional(13.0),
                    egui::Color32::from_rgb(240, 200, 110),
                    (rect.width() - 16.0).max(40.0),
                );
                let at = rect.left_top() + egui::vec2(8.0, 8.0);
                ui.painter().rect_filled(
                    egui::Rect::from_min_size(at, galley.size()).expand(4.0),
                    3.0,
                    egui::Color32::from_black_alpha(170),
                );
                ui.painter().galley(at, galley, egui::Color32::WHITE);
            }
        }
        None => {
            ui.painter()
                .rect_filled(rect, 0.0, egui::Color32::from_gray(30));
            let msg = error.unwrap_or("waiting for the scene…");
            let galley = ui.painter().layout(
                msg.to_string(),
                egui::FontId::proportional(13.0),
                egui::Color32::LIGHT_GRAY,
                (rect.width() - 16.0).max(40.0),
            );
            let at = rect.center() - galley.size() / 2.0;
            ui.painter().galley(at, galley, egui::Color32::LIGHT_GRAY);
        }
    }
    if resp.dragged_by(egui::PointerButton::Primary) {
        let d = resp.drag_delta();
        if d != egui::Vec2::ZERO {
            edit = Some(orbit(cam, d.x, d.y));
        }
        dragging = true;
    } else if resp.dragged_by(egui::PointerButton::Secondary)
        || resp.dragged_by(egui::PointerButton::Middle)
    {
        let d = resp.drag_delta() / scale;
        if d != egui::Vec2::ZERO {
            edit = Some(pan(cam, items, d.x, d.y, params.size.0, params.size.1));
        }
        dragging = true;
    }
    if resp.hovered() {
        let scroll = ui.input(|i| i.smooth_scroll_delta.y);
        if scroll != 0.0 {
            edit = Some(zoom(cam, scroll));
            dragging = true;
        }
    }
    let edit = edit.map(|camera| CameraEdit {
        viewer: id,
        camera,
        dragging,
    });
    (edit, rect)
}

/// Reads a viewer texture back to the CPU (tests and the benchmark compare it with headless
/// renders; the editor itself never reads back).
pub fn read_texture(
    ctx: &RenderContext,
    texture: &wgpu::Texture,
) -> Result<crate::data::Image, String> {
    let (w, h) = (texture.width(), texture.height());
    let row = w * 4;
    let padded =
        row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("viewer readback"),
        size: u64::from(padded) * u64::from(h),
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    let mut enc = ctx.device.create_command_encoder(&Default::default());
    enc.copy_texture_to_buffer(
        texture.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded),
                rows_per_image: Some(h),
            },
        },
        texture.size(),
    );
    ctx.queue.submit([enc.finish()]);
    let slice = buffer.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    ctx.device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| format!("GPU wait failed: {e}"))?;
    rx.recv()
        .map_err(|_| "readback dropped".to_string())?
        .map_err(|e| format!("readback failed: {e}"))?;
    let data = slice
        .get_mapped_range()
        .map_err(|e| format!("readback failed: {e}"))?;
    let mut img = crate::data::Image::new(w, h, [0; 4]);
    for y in 0..h as usize {
        let start = y * padded as usize;
        for (x, px) in data[start..start + row as usize]
            .chunks_exact(4)
            .enumerate()
        {
            img.pixels[y * w as usize + x] = [px[0], px[1], px[2], px[3]];
        }
    }
    drop(data);
    buffer.unmap();
    Ok(img)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    /// Where a world direction goes on the screen (NDC: x right, y up), seen from the
    /// camera of a view-along-axis button on a unit box.
    fn screen(axis: usize, positive: bool, d: [f64; 3]) -> (f64, f64) {
        let p = CameraParams {
            projection: crate::render::Projection::Orthographic,
            ..CameraParams::default()
        };
        let cam = along_axis(&p, axis, positive).resolve(([-1.0; 3], [1.0; 3]), 1.0);
        let m = cam.view_proj();
        let a = m.project_point3(DVec3::ZERO);
        let b = m.project_point3(DVec3::from(d) * 0.5);
        (b.x - a.x, b.y - a.y)
    }

    #[test]
    fn axis_buttons_keep_up_and_the_radiological_convention() {
        let right = |s: (f64, f64)| s.0 > 0.1 && s.1.abs() < 1e-9;
        let left = |s: (f64, f64)| s.0 < -0.1 && s.1.abs() < 1e-9;
        let up = |s: (f64, f64)| s.1 > 0.1 && s.0.abs() < 1e-9;
        // Along X and Y: superior (+Z) up.
        for (axis, positive) in [(0, true), (0, false), (1, true), (1, false)] {
            assert!(
                up(screen(axis, positive, [0.0, 0.0, 1.0])),
                "{axis} {positive}"
            );
        }
        // Along +Z, from the feet: anterior up, the patient's left (−X of RAS) on the right.
        assert!(up(screen(2, true, [0.0, 1.0, 0.0])));
        assert!(left(screen(2, true, [1.0, 0.0, 0.0])));
        // Along −Z, from above: anterior up, the patient's right (+X) on the right.
        assert!(up(screen(2, false, [0.0, 1.0, 0.0])));
        assert!(right(screen(2, false, [1.0, 0.0, 0.0])));
        // From the front (−Y) the patient's left is on the right, as in a coronal image.
        assert!(left(screen(1, false, [1.0, 0.0, 0.0])));
    }
}
