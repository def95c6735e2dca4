//! Orbit camera (perspective or orthographic), stored in a viewer's params.
//!
//! World is Z-up. `azimuth` turns around the target's Z axis (0° looks along +Y: in the RAS+
//! world frame, a head is seen from behind; 180° from the front), `elevation` lifts the eye
//! above the XY plane. `zoom` = 1 frames the scene's bounding sphere: viewers of different
//! scenes with one camera frame them differently.

use glam::{DMat4, DVec3, DVec4};
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Projection {
    #[default]
    Perspective,
    Orthographic,
}

/// Camera settings as a project stores them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraParams {
    /// Degrees around the vertical (Z) axis.
    pub azimuth: f64,
    /// Degrees above the horizontal plane, −90 – 90.
    pub elevation: f64,
    /// 1 frames the scene's bounding sphere; larger is closer.
    pub zoom: f64,
    pub projection: Projection,
    /// Vertical field of view in degrees (perspective).
    pub fov_deg: f64,
    /// Point looked at; `None` = centre of the scene's bounds.
    pub target: Option<[f64; 3]>,
}

impl Default for CameraParams {
    fn default() -> Self {
        CameraParams {
            azimuth: 30.0,
            elevation: 20.0,
            zoom: 1.0,
            projection: Projection::Perspective,
            fov_deg: 30.0,
            target: None,
        }
    }
}

impl CameraParams {
    pub fn validate(&self) -> Result<(), String> {
        if !self.azimuth.is_finite() {
            return Err("azimuth must be finite".into());
        }
        if !(-90.0..=90.0).contains(&self.elevation) {
            return Err(format!(
                "elevation must be in −90 – 90, got {}",
                self.elevation
            ));
        }
        if !(self.zoom.is_finite() && self.zoom > 0.0) {
            return Err(format!("zoom must be > 0, got {}", self.zoom));
        }
        if !(1.0..=170.0).contains(&self.fov_deg) {
            return Err(format!("fov_deg must be in 1 – 170, got {}", self.fov_deg));
        }
        if let Some(t) = self.target {
            if t.iter().any(|v| !v.is_finite()) {
                return Err("target must be finite".into());
            }
        }
        Ok(())
    }

    /// Resolves the camera for a scene with the given world bounds and image aspect.
    pub fn resolve(&self, bounds: ([f64; 3], [f64; 3]), aspect: f64) -> Camera {
        let (lo, hi) = (DVec3::from(bounds.0), DVec3::from(bounds.1));
        let centre = self.target.map(DVec3::from).unwrap_or((lo + hi) * 0.5);
        // Radius of the bounding sphere around the target, never zero.
        let corners = (0..8).map(|i| {
            DVec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        });
        let radius = corners
            .map(|c| (c - centre).length())
            .fold(0.0, f64::max)
            .max(1e-6);
        let (az, el) = (self.azimuth.to_radians(), self.elevation.to_radians());
        let dir = DVec3::new(el.cos() * az.sin(), -el.cos() * az.cos(), el.sin());
        let half_fov = (self.fov_deg.to_radians() * 0.5).max(1e-3);
        let dist = radius / half_fov.sin() / self.zoom;
        let eye = centre + dir * dist;
        let up = if dir.z.abs() > 0.999 {
            DVec3::Y
        } else {
            DVec3::Z
        };
        let view = look_at_rh(eye, centre, up);
        let near = (dist - radius * 1.01).max(dist * 1e-3);
        let far = dist + radius * 1.01;
        let proj = match self.projection {
            Projection::Perspective => perspective_rh(2.0 * half_fov, aspect, near, far),
            Projection::Orthographic => {
                let h = radius / self.zoom;
                let w = h * aspect;
                orthographic_rh(w, h, near, far)
            }
        };
        Camera {
            eye,
            view,
            proj,
            projection: self.projection,
        }
    }

    /// The same camera turned by `degrees` around the vertical axis (`--orbit`).
    pub fn orbited(&self, degrees: f64) -> CameraParams {
        CameraParams {
            azimuth: self.azimuth + degrees,
            ..self.clone()
        }
    }
}

/// A resolved camera: matrices in f64 (the CPU reference uses them as is; the GPU gets f32).
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    pub eye: DVec3,
    pub view: DMat4,
    pub proj: DMat4,
    pub projection: Projection,
}

impl Camera {
    pub fn view_proj(&self) -> DMat4 {
        self.proj * self.view
    }
    /// The world-space ray through a pixel centre: `(origin, unit direction)`.
    pub fn pixel_ray(&self, x: f64, y: f64, w: u32, h: u32) -> (DVec3, DVec3) {
        let ndc_x = 2.0 * (x + 0.5) / w as f64 - 1.0;
        let ndc_y = 1.0 - 2.0 * (y + 0.5) / h as f64;
        let inv = self.view_proj().inverse();
        let p0 = inv.project_point3(DVec3::new(ndc_x, ndc_y, 0.0));
        let p1 = inv.project_point3(DVec3::new(ndc_x, ndc_y, 1.0));
        (p0, (p1 - p0).normalize())
    }
}

/// Right-handed view matrix looking from `eye` at `centre`.
pub fn look_at_rh(eye: DVec3, centre: DVec3, up: DVec3) -> DMat4 {
    let f = (centre - eye).normalize();
    let s = f.cross(up).normalize();
    let u = s.cross(f);
    DMat4::from_cols(
        DVec4::new(s.x, u.x, -f.x, 0.0),
        DVec4::new(s.y, u.y, -f.y, 0.0),
        DVec4::new(s.z, u.z, -f.z, 0.0),
        DVec4::new(-s.dot(eye), -u.dot(eye), f.dot(eye), 1.0),
    )
}

/// Right-handed perspective projection with depth in 0 – 1 (wgpu's convention).
pub fn perspective_rh(fov_y: f64, aspect: f64, near: f64, far: f64) -> DMat4 {
    let f = 1.0 / (0.5 * fov_y).tan();
    let r = far / (near - far);
    DMat4::from_cols(
        DVec4::new(f / aspect, 0.0, 0.0, 0.0),
        DVec4::new(0.0, f, 0.0, 0.0),
        DVec4::new(0.0, 0.0, r, -1.0),
        DVec4::new(0.0, 0.0, r * near, 0.0),
    )
}

/// Right-handed orthographic projection of the box ±half_w × ±half_h, depth 0 – 1.
pub fn orthographic_rh(half_w: f64, half_h: f64, near: f64, far: f64) -> DMat4 {
    let r = 1.0 / (near - far);
    DMat4::from_cols(
        DVec4::new(1.0 / half_w, 0.0, 0.0, 0.0),
        DVec4::new(0.0, 1.0 / half_h, 0.0, 0.0),
        DVec4::new(0.0, 0.0, r, 0.0),
        DVec4::new(0.0, 0.0, r * near, 1.0),
    )
}

/// f32 column-major matrix for uniforms.
pub fn mat4_f32(m: DMat4) -> [[f32; 4]; 4] {
    let c = m.to_cols_array_2d();
    c.map(|col| col.map(|v| v as f32))
}
