//! Orbit camera (perspective or orthographic), stored in a viewer's params.
//!
//! World is Z-up. `azimuth` turns around the target's Z axis (0° looks along +Y: in the RAS+
//! world frame, a head is seen from behind; 180° from the front), `elevation` lifts the eye
//! above the XY plane; the image's up is the direction of rising elevation (world +Z below
//! the poles; at ±90° it turns with the azimuth, so an orbit there spins the image). `zoom` =
//! 1 frames the scene's bounding sphere in the narrower of the image's two directions: viewers
//! of different scenes with one camera frame them differently.

use glam::{DMat4, DVec3, DVec4};
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Projection {
    #[default]
    Perspective,
    Orthographic,
}

/// The range of `zoom` a camera takes.
pub const MIN_ZOOM: f64 = 1e-6;
pub const MAX_ZOOM: f64 = 1e6;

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
        // Bounded: a zoom near 0 puts the eye so far away that the ray set-up overflows f32
        // (zoom 1e-40 had sent every ray through 65 543 samples of nothing).
        if !(MIN_ZOOM..=MAX_ZOOM).contains(&self.zoom) {
            return Err(format!(
                "zoom must be in {MIN_ZOOM:e} – {MAX_ZOOM:e} (1 frames the scene), got {}",
                self.zoom
            ));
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
        // Radius of the bounding sphere around the target, never zero: at least 10⁻¹⁸ and
        // 10⁻¹² of the target's distance from the origin (f64's positions resolve no finer;
        // an absolute 10⁻⁶ floor had drawn a field of 10⁻⁹ voxels as an empty image, review
        // 34).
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
            .max(1e-18)
            .max(1e-12 * centre.length());
        let (az, el) = (self.azimuth.to_radians(), self.elevation.to_radians());
        let dir = DVec3::new(el.cos() * az.sin(), -el.cos() * az.cos(), el.sin());
        let half_fov = (self.fov_deg.to_radians() * 0.5).max(1e-3);
        // The narrower of the two fields of view frames the sphere: in a portrait image
        // (aspect < 1) the horizontal one.
        let aspect = if aspect.is_finite() && aspect > 0.0 {
            aspect
        } else {
            1.0
        };
        let half_narrow = (aspect.min(1.0) * half_fov.tan()).atan();
        let framed = radius / half_narrow.sin();
        // Orthographic: the eye's distance changes nothing in the image, only the clip
        // range, so it stays where zoom 1 puts it (dividing it by the zoom, as perspective
        // does, had moved the near plane into the scene and cut its front away).
        let dist = match self.projection {
            Projection::Perspective => framed / self.zoom,
            Projection::Orthographic => framed,
        };
        let eye = centre + dir * dist;
        // Up is the direction of rising elevation, (Z − sin(el)·dir)/cos(el): Z itself below
        // the pole, and at ±90° the limit of it, which turns with the azimuth (a fixed up
        // there had flipped the image at the pole and made the azimuth do nothing).
        let up = DVec3::new(-el.sin() * az.sin(), el.sin() * az.cos(), el.cos());
        let view = look_at_rh(eye, centre, up);
        let near = (dist - radius * 1.01).max(dist * 1e-3);
        let far = dist + radius * 1.01;
        let proj = match self.projection {
            Projection::Perspective => perspective_rh(2.0 * half_fov, aspect, near, far),
            Projection::Orthographic => {
                let h = radius / self.zoom / aspect.min(1.0);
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

#[cfg(test)]
mod tests {
    use super::*;

    const BOX: ([f64; 3], [f64; 3]) = ([-1.0, -2.0, -0.5], [1.0, 2.0, 0.5]);

    fn cam(azimuth: f64, elevation: f64, zoom: f64, projection: Projection) -> CameraParams {
        CameraParams {
            azimuth,
            elevation,
            zoom,
            projection,
            ..CameraParams::default()
        }
    }

    /// Where the world point `p` lands in normalised device coordinates.
    fn ndc(c: &Camera, p: DVec3) -> DVec3 {
        c.view_proj().project_point3(p)
    }

    #[test]
    fn zoom_is_bounded() {
        for z in [MIN_ZOOM, 1.0, MAX_ZOOM] {
            assert!(cam(0.0, 0.0, z, Projection::Perspective).validate().is_ok());
        }
        for z in [0.0, -1.0, 1e-40, 1e7, f64::NAN, f64::INFINITY] {
            let e = cam(0.0, 0.0, z, Projection::Orthographic)
                .validate()
                .unwrap_err();
            assert!(e.contains("zoom must be in 1e-6 – 1e6"), "{e}");
        }
    }

    #[test]
    fn the_image_turns_continuously_through_the_pole() {
        for az in [0.0, 90.0, 180.0, 250.0] {
            for proj in [Projection::Perspective, Projection::Orthographic] {
                let a = cam(az, 89.9, 1.0, proj).resolve(BOX, 1.0);
                let b = cam(az, 90.0, 1.0, proj).resolve(BOX, 1.0);
                for p in [DVec3::new(1.0, 0.0, 0.0), DVec3::new(0.0, 2.0, 0.5)] {
                    let d = (ndc(&a, p) - ndc(&b, p)).truncate().length();
                    assert!(d < 0.01, "az {az} {proj:?}: {p} moves {d} in ndc");
                }
            }
        }
        // At the pole the azimuth still turns the image: +X appears at different places.
        let px = |az| {
            ndc(
                &cam(az, 90.0, 1.0, Projection::Orthographic).resolve(BOX, 1.0),
                DVec3::X,
            )
        };
        assert!((px(0.0) - px(90.0)).truncate().length() > 0.5);
    }

    #[test]
    fn below_the_pole_world_up_is_image_up() {
        let c = cam(30.0, 20.0, 1.0, Projection::Perspective).resolve(BOX, 1.0);
        let lo = ndc(&c, DVec3::new(0.0, 0.0, -0.5));
        let hi = ndc(&c, DVec3::new(0.0, 0.0, 0.5));
        assert!(hi.y > lo.y && (hi.x - lo.x).abs() < 1e-9, "{lo} {hi}");
    }

    #[test]
    fn zoom_one_frames_the_bounding_sphere_in_portrait_and_landscape() {
        let r = (DVec3::from(BOX.1) - DVec3::from(BOX.0)).length() * 0.5;
        for aspect in [0.25, 1.0, 3.0] {
            for proj in [Projection::Perspective, Projection::Orthographic] {
                let c = cam(0.0, 0.0, 1.0, proj).resolve(BOX, aspect);
                // From azimuth 0 the image's x is world x: the sphere's side points.
                let x = ndc(&c, DVec3::new(r, 0.0, 0.0)).x;
                let z = ndc(&c, DVec3::new(0.0, 0.0, r)).y;
                assert!(
                    x <= 1.0 + 1e-9 && z <= 1.0 + 1e-9,
                    "aspect {aspect} {proj:?}: {x} {z}"
                );
                // …and fills the narrower direction (perspective: the sphere's outline, a bit
                // beyond its centre plane's points).
                let fill = x.max(z);
                assert!(fill > 0.9, "aspect {aspect} {proj:?}: fills {fill}");
            }
        }
    }

    #[test]
    fn orthographic_zoom_keeps_the_whole_scene_in_depth() {
        let r = (DVec3::from(BOX.1) - DVec3::from(BOX.0)).length() * 0.5;
        for zoom in [1.0, 10.0, 100.0] {
            let c = cam(0.0, 0.0, zoom, Projection::Orthographic).resolve(BOX, 1.0);
            // The nearest and farthest points of the bounding sphere along the view (+Y).
            for y in [-r, r] {
                let z = ndc(&c, DVec3::new(0.0, y, 0.0)).z;
                assert!((0.0..=1.0).contains(&z), "zoom {zoom}: depth {z} at y {y}");
            }
        }
    }
}
