//! `Image`: an RGBA8 picture (what a viewer produces), with PNG output.

use std::path::Path;

/// An 8-bit RGBA image, rows top to bottom, straight (non-premultiplied) alpha.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[u8; 4]>,
}

impl Image {
    pub fn new(width: u32, height: u32, fill: [u8; 4]) -> Self {
        Image {
            width,
            height,
            pixels: vec![fill; width as usize * height as usize],
        }
    }
    #[inline]
    pub fn get(&self, x: u32, y: u32) -> [u8; 4] {
        self.pixels[(y * self.width + x) as usize]
    }
    #[inline]
    pub fn set(&mut self, x: u32, y: u32, c: [u8; 4]) {
        let w = self.width;
        self.pixels[(y * w + x) as usize] = c;
    }
    /// Writes a PNG atomically (temporary file + rename).
    pub fn save_png(&self, path: &Path) -> std::io::Result<()> {
        let bytes: Vec<u8> = self.pixels.iter().flatten().copied().collect();
        let mut encoded = Vec::new();
        image::codecs::png::PngEncoder::new(&mut encoded)
            .write_image(
                &bytes,
                self.width,
                self.height,
                image::ExtendedColorType::Rgba8,
            )
            .map_err(std::io::Error::other)?;
        crate::util::write_atomic(path, &encoded)
    }
    /// Reads a PNG (used by golden-image tests).
    pub fn load_png(path: &Path) -> Result<Image, String> {
        let img = image::open(path)
            .map_err(|e| format!("{}: {e}", path.display()))?
            .to_rgba8();
        let (width, height) = img.dimensions();
        let pixels = img.pixels().map(|p| p.0).collect();
        Ok(Image {
            width,
            height,
            pixels,
        })
    }
}

use image::ImageEncoder;

/// Per-channel comparison of two images of the same size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageDiff {
    /// Largest per-channel difference (0–255).
    pub max: u8,
    /// Mean absolute per-channel difference (0–255).
    pub mean: f64,
    /// Fraction of pixels whose largest channel difference exceeds the tolerance.
    pub frac_over: f64,
}

/// Compares `a` with `b`: `frac_over` counts pixels differing by more than `tol` in any channel.
pub fn diff_images(a: &Image, b: &Image, tol: u8) -> Result<ImageDiff, String> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(format!(
            "image sizes differ: {}×{} vs {}×{}",
            a.width, a.height, b.width, b.height
        ));
    }
    let (mut max, mut sum, mut over) = (0u8, 0u64, 0usize);
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        let mut m = 0u8;
        for c in 0..4 {
            let d = p[c].abs_diff(q[c]);
            m = m.max(d);
            sum += d as u64;
        }
        max = max.max(m);
        if m > tol {
            over += 1;
        }
    }
    let n = a.pixels.len().max(1);
    Ok(ImageDiff {
        max,
        mean: sum as f64 / (4 * n) as f64,
        frac_over: over as f64 / n as f64,
    })
}
