//! `plot`: a small, pure, dependency-light renderer of line/marker plots into an RGBA8 [`Image`].
//!
//! Used by the benchmarks (`voxflow bench …`) to draw run time against error, but general:
//! any number of [`Series`] of `(x, y)` points on linear or logarithmic axes. Everything is drawn
//! on the CPU, pixel by pixel, with anti-aliased 2-px lines, filled 3-px-radius markers and text
//! from the public-domain `font8x8` bitmap font, so output is byte-for-byte deterministic.
//!
//! Layout: title on top, plot area with a frame, light grid lines, tick marks and numeric tick
//! labels, axis labels below and (rotated) to the left, and a legend (swatch + name per series)
//! in a corner of the plot area that no data touches, or else to the right of the plot area.
//! Optional per-point labels (e.g. the resolution `n`) sit beside their markers, on the side
//! that collides least with other labels, markers and lines. Text is 8×8 pixels (×2 on images of
//! at least 1400 × 1000), the title twice that.
//!
//! Data rules:
//! * a point whose coordinates are not finite, or not positive on a log axis, is skipped; the
//!   line of its series is broken there (like a NaN in other plotting tools);
//! * the axis range is the range of the drawable points plus a 5 % margin on each side (in log
//!   space on log axes); a degenerate range (one point, or equal values) is widened;
//! * with no drawable point at all the axes are drawn over a default range with a "no data" note;
//!   rendering never panics, whatever the data or image size (the image itself is allocated at
//!   `width × height`, so that is the caller's to keep sane).
//!
//! Usage: `plot::render(&spec).save_png(path)`.
//!
//! Tick labels: see [`fmt_tick`] (log axes, `0.01 … 100`, then `1e3`, `1e-3`) and linear axes
//! with 5–8 "nice" steps of 1, 2 or 5 × 10^k.

use crate::data::Image;
use font8x8::{
    UnicodeFonts, BASIC_FONTS, BLOCK_FONTS, BOX_FONTS, GREEK_FONTS, LATIN_FONTS, MISC_FONTS,
};

/// One named data series: points joined by a line in the given order, each with a marker.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Data points `(x, y)`, joined in this order.
    pub points: Vec<(f64, f64)>,
    /// Optional small text drawn next to each point (same index as `points`); may be shorter
    /// than `points` or empty; empty strings draw nothing.
    pub labels: Vec<String>,
}

/// Appends a labelled point to the series called `name`, creating the series (in order of
/// first appearance) when it does not exist yet.
pub fn add_point(series: &mut Vec<Series>, name: &str, point: (f64, f64), label: String) {
    let idx = match series.iter().position(|s| s.name == name) {
        Some(i) => i,
        None => {
            series.push(Series {
                name: name.to_string(),
                ..Series::default()
            });
            series.len() - 1
        }
    };
    series[idx].points.push(point);
    series[idx].labels.push(label);
}

/// Everything [`render`] needs: texts, axis kinds, data and image size in pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct PlotSpec {
    /// Title drawn centred above the plot.
    pub title: String,
    /// Label under the x axis.
    pub x_label: String,
    /// Label left of the y axis (drawn rotated, reading upwards).
    pub y_label: String,
    /// Logarithmic (base 10) x axis.
    pub x_log: bool,
    /// Logarithmic (base 10) y axis.
    pub y_log: bool,
    /// The series, coloured in order from the Tableau-10 palette.
    pub series: Vec<Series>,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl Default for PlotSpec {
    /// An empty 800 × 600 linear plot.
    fn default() -> Self {
        PlotSpec {
            title: String::new(),
            x_label: String::new(),
            y_label: String::new(),
            x_log: false,
            y_log: false,
            series: Vec::new(),
            width: 800,
            height: 600,
        }
    }
}

/// The Tableau-10 palette; series `i` gets `PALETTE[i % 10]`, and the series sharing a colour are
/// told apart by their style, cycle `i / 10`: filled markers on solid lines, hollow markers,
/// then filled and hollow markers on dashed lines (25 volume-bench series had shared styles).
pub const PALETTE: [[u8; 4]; 10] = [
    [0x4E, 0x79, 0xA7, 255], // blue
    [0xF2, 0x8E, 0x2B, 255], // orange
    [0xE1, 0x57, 0x59, 255], // red
    [0x76, 0xB7, 0xB2, 255], // teal
    [0x59, 0xA1, 0x4F, 255], // green
    [0xED, 0xC9, 0x48, 255], // yellow
    [0xB0, 0x7A, 0xA1, 255], // purple
    [0xFF, 0x9D, 0xA7, 255], // pink
    [0x9C, 0x75, 0x5F, 255], // brown
    [0xBA, 0xB0, 0xAC, 255], // grey
];

/// Series `i`'s line and marker style beside its colour: (dashed line, hollow marker).
fn series_style(i: usize) -> (bool, bool) {
    let cycle = i / PALETTE.len();
    (cycle % 4 >= 2, cycle % 2 == 1)
}

const WHITE: [u8; 4] = [255, 255, 255, 255];
const BLACK: [u8; 4] = [0, 0, 0, 255];
const TEXT: [u8; 4] = [0x22, 0x22, 0x22, 255];
const POINT_TEXT: [u8; 4] = [0x44, 0x44, 0x44, 255];
const NOTE: [u8; 4] = [0x88, 0x88, 0x88, 255];
const GRID_MAJOR: [u8; 4] = [0xE2, 0xE2, 0xE2, 255];
const GRID_MINOR: [u8; 4] = [0xF2, 0xF2, 0xF2, 255];
const LEGEND_BORDER: [u8; 4] = [0xC8, 0xC8, 0xC8, 255];

/// Glyph cell size of `font8x8`, in pixels at scale 1.
const CELL: i64 = 8;

/// Formats a tick value compactly: plain decimals for magnitudes from 0.01 to below 1000
/// (`0.01`, `0.1`, `1`, `2.5`, `10`, `100`, `500`), otherwise `<mantissa>e<exponent>`
/// (`1e3`, `2e4`, `1.5e6`, `1e-3`, `5e-4`). Values are rounded to 6 significant digits and
/// trailing zeros dropped; `0` gives `"0"`, non-finite values give `"nan"`, `"inf"`, `"-inf"`.
pub fn fmt_tick(v: f64) -> String {
    if !v.is_finite() {
        return if v.is_nan() {
            "nan".into()
        } else if v > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        };
    }
    if v == 0.0 {
        return "0".into();
    }
    // `{:.5e}` rounds to 6 significant digits, e.g. "1.00000e-2", "2.50000e3".
    let s = format!("{:.5e}", v.abs());
    let (mant, exp) = match s.split_once('e') {
        Some((m, e)) => (m, e.parse::<i32>().unwrap_or(0)),
        None => (s.as_str(), 0),
    };
    let mant = if mant.contains('.') {
        mant.trim_end_matches('0').trim_end_matches('.')
    } else {
        mant
    };
    let sign = if v < 0.0 { "-" } else { "" };
    if (-2..=2).contains(&exp) {
        let mant_decimals = mant.split_once('.').map_or(0, |(_, f)| f.len()) as i32;
        let decimals = (mant_decimals - exp).max(0) as usize;
        let value: f64 = mant.parse::<f64>().unwrap_or(0.0) * 10f64.powi(exp);
        format!("{sign}{value:.decimals$}")
    } else {
        format!("{sign}{mant}e{exp}")
    }
}

/// Formats a linear-axis tick `v` that is a multiple of `step` (= m·10^e, m ∈ {1, 2, 5}) with
/// the decimals the step needs (`0.0, 0.2, 0.4`; `200, 400`), falling back to [`fmt_tick`] for
/// very large or very small magnitudes.
fn fmt_linear(v: f64, step: f64) -> String {
    let e = step.abs().log10().floor();
    let v = if v.abs() < step.abs() * 1e-6 { 0.0 } else { v };
    if (-6.0..=6.0).contains(&e) && v.abs() < 1e7 {
        let decimals = (-e).max(0.0) as usize;
        format!("{v:.decimals$}")
    } else {
        fmt_tick(v)
    }
}

/// A tick on one axis, at transformed coordinate `t` (log10 of the value on log axes).
#[derive(Clone, Debug, PartialEq)]
struct Tick {
    t: f64,
    label: Option<String>,
    major: bool,
}

/// One axis: its kind and its range in transformed coordinates.
#[derive(Clone, Copy, Debug)]
struct Axis {
    log: bool,
    t0: f64,
    t1: f64,
}

impl Axis {
    /// The transformed coordinate of `v`, or `None` when `v` cannot be drawn on this axis.
    fn transform(log: bool, v: f64) -> Option<f64> {
        if !v.is_finite() {
            None
        } else if log {
            if v > 0.0 {
                Some(v.log10()).filter(|t| t.is_finite())
            } else {
                None
            }
        } else {
            Some(v)
        }
    }

    /// Builds the axis over the transformed values `ts` (already finite), with margin.
    fn fit(log: bool, ts: impl Iterator<Item = f64>) -> Axis {
        let (lo, hi) = ts.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
            (lo.min(t), hi.max(t))
        });
        let (mut lo, mut hi) = if lo.is_finite() && hi.is_finite() {
            (lo, hi)
        } else {
            (0.0, 1.0) // linear 0 … 1; log 1 … 10
        };
        let span = hi - lo;
        if span.is_nan() || span <= 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
            // Degenerate: widen around the value.
            let c = 0.5 * lo + 0.5 * hi;
            let half = if log {
                0.5
            } else if c != 0.0 {
                (c.abs() * 0.1).max(1e-300)
            } else {
                1.0
            };
            lo = c - half;
            hi = c + half;
        }
        // Halves keep the arithmetic finite even for ranges near ±f64::MAX.
        let m = 0.1 * (0.5 * hi - 0.5 * lo);
        let (mut t0, mut t1) = (lo - m, hi + m);
        if !t0.is_finite() || !t1.is_finite() || t1 <= t0 {
            (t0, t1) = (lo, hi);
        }
        if !t0.is_finite() || !t1.is_finite() || t1 <= t0 {
            (t0, t1) = (0.0, 1.0);
        }
        Axis { log, t0, t1 }
    }

    /// Fraction 0 … 1 of `t` along the axis.
    fn frac(&self, t: f64) -> f64 {
        (0.5 * t - 0.5 * self.t0) / (0.5 * self.t1 - 0.5 * self.t0)
    }

    /// Ticks for an axis `len_px` pixels long.
    fn ticks(&self, len_px: f64) -> Vec<Tick> {
        if self.log {
            log_ticks(self.t0, self.t1, len_px)
        } else {
            linear_ticks(self.t0, self.t1)
        }
    }
}

/// 5–8 "nice" ticks (steps 1, 2, 5 × 10^k) over `[v0, v1]`, all labelled.
fn linear_ticks(v0: f64, v1: f64) -> Vec<Tick> {
    let span = v1 - v0;
    if !span.is_finite() || span <= 0.0 {
        return Vec::new();
    }
    let e0 = span.log10().floor() as i32;
    let mut best: Option<(f64, i64, i64)> = None; // (step, first index, count)
    let mut best_score = i64::MAX;
    for e in (e0 - 2)..=(e0 + 1) {
        for m in [1.0, 2.0, 5.0] {
            let step = m * 10f64.powi(e);
            let first = (v0 / step).ceil();
            let last = (v1 / step).floor();
            if !first.is_finite() || !last.is_finite() {
                continue;
            }
            let count = (last - first) as i64 + 1;
            // Inside 5..=8: prefer the largest step (scored 0; later steps are larger, so the
            // last one wins); outside: distance to the range, too few beating too many.
            let score = if (5..=8).contains(&count) {
                0
            } else if count < 5 {
                2 * (5 - count)
            } else {
                2 * (count - 8) + 1
            };
            if score <= best_score && !(score == best_score && score > 0) {
                best_score = score;
                best = Some((step, first as i64, count));
            }
        }
    }
    let Some((step, first, count)) = best else {
        return Vec::new();
    };
    (0..count.clamp(0, 64))
        .map(|i| {
            let v = (first + i) as f64 * step;
            Tick {
                t: v,
                label: Some(fmt_linear(v, step)),
                major: true,
            }
        })
        .collect()
}

/// Ticks for a log axis over `[t0, t1]` (log10 units), `len_px` long.
///
/// At least two decades inside: labelled decades (every `s`-th when crowded) plus unlabelled
/// minor ticks at 2…9 when there is room. Less: labelled 1-2-5 (or 1…9) mantissas; narrower
/// still: nice linear ticks in value space.
fn log_ticks(t0: f64, t1: f64, len_px: f64) -> Vec<Tick> {
    let kmin = t0.ceil().clamp(-400.0, 400.0) as i64;
    let kmax = t1.floor().clamp(-400.0, 400.0) as i64;
    let ndec = kmax - kmin + 1;
    let mut ticks = Vec::new();
    if ndec >= 2 {
        let max_labels = ((len_px / 45.0).floor() as i64).clamp(2, 12);
        let step = ((ndec + max_labels - 1) / max_labels).max(1);
        let px_per_decade = len_px / (t1 - t0);
        for k in kmin..=kmax {
            let labelled = k.rem_euclid(step) == 0;
            ticks.push(Tick {
                t: k as f64,
                label: labelled.then(|| fmt_tick(10f64.powi(k as i32))),
                major: labelled,
            });
        }
        if step == 1 && px_per_decade >= 30.0 {
            for k in (kmin - 1)..=kmax {
                for m in 2..=9 {
                    let t = k as f64 + (m as f64).log10();
                    if t >= t0 && t <= t1 {
                        ticks.push(Tick {
                            t,
                            label: None,
                            major: false,
                        });
                    }
                }
            }
        }
        return ticks;
    }
    let mantissa_sets: [&[u32]; 2] = [&[1, 2, 5], &[1, 2, 3, 4, 5, 6, 7, 8, 9]];
    for (i, set) in mantissa_sets.iter().enumerate() {
        ticks.clear();
        for k in (t0.floor() as i64 - 1)..=(t1.ceil() as i64) {
            for &m in set.iter() {
                let t = k as f64 + (m as f64).log10();
                if t >= t0 && t <= t1 {
                    let v = m as f64 * 10f64.powi(k as i32);
                    ticks.push(Tick {
                        t,
                        label: Some(fmt_tick(v)),
                        major: true,
                    });
                }
            }
        }
        if ticks.len() >= 3 || (i == 1 && ticks.len() >= 2) {
            return ticks;
        }
    }
    // Very narrow: linear nice ticks of the values, placed on the log axis.
    linear_ticks(10f64.powf(t0), 10f64.powf(t1))
        .into_iter()
        .filter(|t| t.t > 0.0)
        .map(|t| Tick {
            t: t.t.log10(),
            ..t
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Raster primitives (all bounds-checked; coordinates in i64, clipping rectangle optional).

/// Inclusive-exclusive pixel rectangle `[x0, x1) × [y0, y1)`.
#[derive(Clone, Copy, Debug)]
struct Rect {
    x0: i64,
    y0: i64,
    x1: i64,
    y1: i64,
}

impl Rect {
    fn contains(&self, x: i64, y: i64) -> bool {
        x >= self.x0 && x < self.x1 && y >= self.y0 && y < self.y1
    }
}

struct Canvas {
    img: Image,
    clip: Rect,
}

impl Canvas {
    fn new(width: u32, height: u32) -> Canvas {
        Canvas {
            img: Image::new(width, height, WHITE),
            clip: Rect {
                x0: 0,
                y0: 0,
                x1: width as i64,
                y1: height as i64,
            },
        }
    }

    fn full(&self) -> Rect {
        Rect {
            x0: 0,
            y0: 0,
            x1: self.img.width as i64,
            y1: self.img.height as i64,
        }
    }

    /// Blends `c` over the pixel with coverage `a` (0 … 1); outside the clip: nothing.
    fn blend(&mut self, x: i64, y: i64, c: [u8; 4], a: f64) {
        if !self.clip.contains(x, y) || !self.full().contains(x, y) || a.is_nan() || a <= 0.0 {
            return;
        }
        let (x, y) = (x as u32, y as u32);
        if a >= 1.0 {
            self.img.set(x, y, c);
            return;
        }
        let d = self.img.get(x, y);
        let mix = |s: u8, d: u8| {
            (d as f64 + (s as f64 - d as f64) * a)
                .round()
                .clamp(0.0, 255.0) as u8
        };
        self.img.set(
            x,
            y,
            [mix(c[0], d[0]), mix(c[1], d[1]), mix(c[2], d[2]), 255],
        );
    }

    fn put(&mut self, x: i64, y: i64, c: [u8; 4]) {
        self.blend(x, y, c, 1.0);
    }

    fn hline(&mut self, x0: i64, x1: i64, y: i64, c: [u8; 4]) {
        for x in x0.min(x1)..=x0.max(x1) {
            self.put(x, y, c);
        }
    }

    fn vline(&mut self, x: i64, y0: i64, y1: i64, c: [u8; 4]) {
        for y in y0.min(y1)..=y0.max(y1) {
            self.put(x, y, c);
        }
    }

    fn rect_outline(&mut self, r: Rect, c: [u8; 4]) {
        self.hline(r.x0, r.x1 - 1, r.y0, c);
        self.hline(r.x0, r.x1 - 1, r.y1 - 1, c);
        self.vline(r.x0, r.y0, r.y1 - 1, c);
        self.vline(r.x1 - 1, r.y0, r.y1 - 1, c);
    }

    fn fill_rect(&mut self, r: Rect, c: [u8; 4]) {
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                self.put(x, y, c);
            }
        }
    }

    /// Anti-aliased segment of width `w` between pixel-space points (pixel centres at +0.5).
    fn line(&mut self, (ax, ay): (f64, f64), (bx, by): (f64, f64), w: f64, c: [u8; 4]) {
        if ![ax, ay, bx, by].iter().all(|v| v.is_finite()) {
            return;
        }
        // Keep the work bounded even for absurd coordinates.
        let lim = 1e6;
        if [ax, ay, bx, by].iter().any(|v| v.abs() > lim) {
            return;
        }
        let hw = 0.5 * w;
        let (dx, dy) = (bx - ax, by - ay);
        let len2 = dx * dx + dy * dy;
        let cover = |px: f64, py: f64| {
            let t = if len2 > 0.0 {
                (((px - ax) * dx + (py - ay) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let (qx, qy) = (ax + t * dx - px, ay + t * dy - py);
            (hw + 0.5 - (qx * qx + qy * qy).sqrt()).clamp(0.0, 1.0)
        };
        let band = (hw + 2.0).ceil() as i64;
        if dx.abs() >= dy.abs() {
            let (x0, x1) = (
                (ax.min(bx) - hw).floor() as i64 - 1,
                (ax.max(bx) + hw).ceil() as i64 + 1,
            );
            for x in x0..=x1 {
                let px = x as f64 + 0.5;
                let t = if dx != 0.0 {
                    ((px - ax) / dx).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let yc = (ay + t * dy).floor() as i64;
                for y in (yc - band)..=(yc + band) {
                    let a = cover(px, y as f64 + 0.5);
                    self.blend(x, y, c, a);
                }
            }
        } else {
            let (y0, y1) = (
                (ay.min(by) - hw).floor() as i64 - 1,
                (ay.max(by) + hw).ceil() as i64 + 1,
            );
            for y in y0..=y1 {
                let py = y as f64 + 0.5;
                let t = ((py - ay) / dy).clamp(0.0, 1.0);
                let xc = (ax + t * dx).floor() as i64;
                for x in (xc - band)..=(xc + band) {
                    let a = cover(x as f64 + 0.5, py);
                    self.blend(x, y, c, a);
                }
            }
        }
    }

    /// A segment drawn as dashes `dash` px long with gaps as long, in the line's own style.
    fn dashed_line(&mut self, a: (f64, f64), b: (f64, f64), w: f64, c: [u8; 4], dash: f64) {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len = (dx * dx + dy * dy).sqrt();
        if !len.is_finite() || len > 1e6 || dash <= 0.0 {
            return;
        }
        let mut t = 0.0;
        while t < len {
            let e = (t + dash).min(len);
            let at = |u: f64| (a.0 + dx * u / len, a.1 + dy * u / len);
            self.line(at(t), at(e), w, c);
            t += 2.0 * dash;
        }
    }

    /// Filled, anti-aliased disc of radius `r` centred at `(cx, cy)` (pixel space); `hollow`
    /// draws a 1.5-px ring with a white inside instead.
    fn disc(&mut self, cx: f64, cy: f64, r: f64, c: [u8; 4], hollow: bool) {
        if !cx.is_finite() || !cy.is_finite() || cx.abs() > 1e6 || cy.abs() > 1e6 {
            return;
        }
        let (x0, x1) = ((cx - r).floor() as i64 - 1, (cx + r).ceil() as i64 + 1);
        let (y0, y1) = ((cy - r).floor() as i64 - 1, (cy + r).ceil() as i64 + 1);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let d = ((x as f64 + 0.5 - cx).powi(2) + (y as f64 + 0.5 - cy).powi(2)).sqrt();
                let outer = (r + 0.5 - d).clamp(0.0, 1.0);
                if hollow {
                    let inner = (r - 1.5 + 0.5 - d).clamp(0.0, 1.0);
                    self.blend(x, y, c, outer);
                    self.blend(x, y, WHITE, inner);
                } else {
                    self.blend(x, y, c, outer);
                }
            }
        }
    }

    /// Draws `text` with its top-left corner at `(x, y)`, each font pixel a `scale`² block.
    fn text(&mut self, x: i64, y: i64, text: &str, scale: i64, c: [u8; 4]) {
        for (i, ch) in text.chars().enumerate() {
            let g = glyph(ch);
            let gx0 = x + i as i64 * CELL * scale;
            for (row, bits) in g.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) != 0 {
                        for sy in 0..scale {
                            for sx in 0..scale {
                                self.put(gx0 + col * scale + sx, y + row as i64 * scale + sy, c);
                            }
                        }
                    }
                }
            }
        }
    }

    /// Like [`Canvas::text`] but with a 1-px white halo first, for text over data.
    fn text_halo(&mut self, x: i64, y: i64, text: &str, scale: i64, c: [u8; 4]) {
        for (dx, dy) in [
            (-1, 0),
            (1, 0),
            (0, -1),
            (0, 1),
            (-1, -1),
            (1, -1),
            (-1, 1),
            (1, 1),
        ] {
            self.text(x + dx, y + dy, text, scale, WHITE);
        }
        self.text(x, y, text, scale, c);
    }

    /// Draws `text` rotated 90° counter-clockwise (reading upwards); `(x, y)` is the bottom-left
    /// corner of the rotated block (the start of the text).
    fn text_up(&mut self, x: i64, y: i64, text: &str, scale: i64, c: [u8; 4]) {
        for (i, ch) in text.chars().enumerate() {
            let g = glyph(ch);
            let base = y - i as i64 * CELL * scale;
            for (row, bits) in g.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) != 0 {
                        for sy in 0..scale {
                            for sx in 0..scale {
                                let px = x + row as i64 * scale + sx;
                                let py = base - col * scale - sy - 1;
                                self.put(px, py, c);
                            }
                        }
                    }
                }
            }
        }
    }
}

/// The 8×8 bitmap of `c` (bit 0 of each row byte is the leftmost pixel): Basic Latin first, then
/// Latin-1, Greek, box drawing, block elements and a few symbols; anything else draws `?`.
fn glyph(c: char) -> [u8; 8] {
    BASIC_FONTS
        .get(c)
        .or_else(|| LATIN_FONTS.get(c))
        .or_else(|| GREEK_FONTS.get(c))
        .or_else(|| MISC_FONTS.get(c))
        .or_else(|| BOX_FONTS.get(c))
        .or_else(|| BLOCK_FONTS.get(c))
        .or_else(|| BASIC_FONTS.get('?'))
        .unwrap_or([0; 8])
}

/// Width in pixels of `text` at `scale`.
fn text_width(text: &str, scale: i64) -> i64 {
    text.chars().count() as i64 * CELL * scale
}

/// `text` cut to at most `max_px` wide at `scale`, ending in `..` when cut.
fn fit_text(text: &str, max_px: i64, scale: i64) -> String {
    let max_chars = (max_px / (CELL * scale)).max(0) as usize;
    let n = text.chars().count();
    if n <= max_chars {
        text.to_string()
    } else if max_chars <= 2 {
        text.chars().take(max_chars).collect()
    } else {
        let mut s: String = text.chars().take(max_chars - 2).collect();
        s.push_str("..");
        s
    }
}

// ---------------------------------------------------------------------------------------------
// Layout.

/// Sizes that depend only on the image size (text scale `s`).
#[derive(Clone, Copy, Debug)]
struct Metrics {
    /// Small-text scale (tick labels, legend, axis labels, point labels).
    s: i64,
    /// Title scale.
    ts: i64,
    /// Small-text height.
    ch: i64,
    pad: i64,
    tick_len: i64,
}

/// The plot area and the ticks that fit it.
struct Layout {
    area: Rect,
    xa: Axis,
    ya: Axis,
    xticks: Vec<Tick>,
    yticks: Vec<Tick>,
}

impl Layout {
    /// Computes the plot area for an image `w × h` with `right` pixels kept free on the right.
    fn new(spec: &PlotSpec, m: &Metrics, xa: Axis, ya: Axis, right: i64) -> Layout {
        let (w, h) = (spec.width as i64, spec.height as i64);
        let s = m.s;
        // Vertical first: the y ticks decide the left margin, which decides the x ticks.
        let title_h = if spec.title.is_empty() {
            0
        } else {
            CELL * m.ts + m.pad
        };
        let top = m.pad + title_h;
        let xlabel_h = if spec.x_label.is_empty() {
            0
        } else {
            m.ch + 6 * s
        };
        let bottom = m.tick_len + 4 * s + m.ch + xlabel_h + m.pad;
        let plot_h = (h - top - bottom).max(1);
        let yticks = ya.ticks(plot_h as f64);
        let ylabel_w = if spec.y_label.is_empty() {
            0
        } else {
            m.ch + 8 * s
        };
        let ytick_w = yticks
            .iter()
            .filter_map(|t| t.label.as_deref())
            .map(|l| text_width(l, s))
            .max()
            .unwrap_or(0);
        let left = m.pad + ylabel_w + ytick_w + 4 * s + m.tick_len;
        let plot_w = (w - left - right).max(1);
        let xticks = xa.ticks(plot_w as f64);
        Layout {
            area: Rect {
                x0: left,
                y0: top,
                x1: left + plot_w,
                y1: top + plot_h,
            },
            xa,
            ya,
            xticks,
            yticks,
        }
    }

    fn plot_w(&self) -> i64 {
        self.area.x1 - self.area.x0
    }

    fn plot_h(&self) -> i64 {
        self.area.y1 - self.area.y0
    }

    /// Pixel-space x (pixel centres) of transformed coordinate `t`.
    fn px(&self, t: f64) -> f64 {
        self.area.x0 as f64 + 0.5 + self.xa.frac(t) * (self.plot_w() - 1) as f64
    }

    /// Pixel-space y (pixel centres, growing downwards) of transformed coordinate `t`.
    fn py(&self, t: f64) -> f64 {
        self.area.y1 as f64 - 0.5 - self.ya.frac(t) * (self.plot_h() - 1) as f64
    }

    /// Pixel positions of the drawable points (None where skipped).
    fn pixels(&self, pts: &[Vec<Option<(f64, f64)>>]) -> Vec<Vec<Option<(f64, f64)>>> {
        pts.iter()
            .map(|sp| {
                sp.iter()
                    .map(|p| {
                        // Clamped so that integer conversions downstream cannot overflow.
                        p.map(|(x, y)| (self.px(x).clamp(-1e6, 1e6), self.py(y).clamp(-1e6, 1e6)))
                            .filter(|(x, y)| x.is_finite() && y.is_finite())
                    })
                    .collect()
            })
            .collect()
    }
}

/// Points in pixel space.
type Samples = Vec<(f64, f64)>;

/// Samples every ~2 px along the drawn lines, and the marker centres, in pixel space.
fn data_samples(pix: &[Vec<Option<(f64, f64)>>]) -> (Samples, Samples) {
    let mut line = Vec::new();
    for sp in pix {
        for pair in sp.windows(2) {
            if let [Some(a), Some(b)] = pair {
                let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
                let n = (len / 2.0).ceil().clamp(1.0, 5000.0) as usize;
                for i in 0..=n {
                    let t = i as f64 / n as f64;
                    line.push((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)));
                }
            }
        }
    }
    let markers = pix.iter().flatten().flatten().copied().collect();
    (line, markers)
}

/// Overlap area of two rectangles.
fn overlap(a: Rect, b: Rect) -> i64 {
    let w = (a.x1.min(b.x1) - a.x0.max(b.x0)).max(0);
    let h = (a.y1.min(b.y1) - a.y0.max(b.y0)).max(0);
    w * h
}

/// Number of samples inside `r` grown by `grow` pixels.
fn samples_in(r: Rect, grow: f64, samples: &[(f64, f64)]) -> usize {
    samples
        .iter()
        .filter(|(x, y)| {
            *x >= r.x0 as f64 - grow
                && *x < r.x1 as f64 + grow
                && *y >= r.y0 as f64 - grow
                && *y < r.y1 as f64 + grow
        })
        .count()
}

// ---------------------------------------------------------------------------------------------

/// Renders `spec` to an RGBA8 image of `spec.width × spec.height` pixels on a white background.
///
/// The legend goes into a corner of the plot area that no data touches, or else to the right of
/// the plot area. Point labels are placed beside their markers on the side that collides least
/// with other labels, markers, lines and the legend.
///
/// Never panics: invalid points are skipped, an all-invalid or empty plot shows axes and a
/// "no data" note, and sizes too small for the layout just crop it (a 0 × 0 spec gives an empty
/// image). The output depends only on `spec`.
pub fn render(spec: &PlotSpec) -> Image {
    let mut cv = Canvas::new(spec.width, spec.height);
    let (w, h) = (spec.width as i64, spec.height as i64);
    if w == 0 || h == 0 {
        return cv.img;
    }

    // Text scales: ×2 everywhere on large images, the title one step larger where it fits.
    let s: i64 = if w >= 1400 && h >= 1000 { 2 } else { 1 };
    let ts = if text_width(&spec.title, s + 1) <= w - 20 * s {
        s + 1
    } else {
        s
    };
    let m = Metrics {
        s,
        ts,
        ch: CELL * s,
        pad: 10 * s,
        tick_len: 5 * s,
    };
    let (ch, pad, tick_len) = (m.ch, m.pad, m.tick_len);

    // Drawable points per series, in transformed coordinates (None = skipped, breaks the line).
    let pts: Vec<Vec<Option<(f64, f64)>>> = spec
        .series
        .iter()
        .map(|se| {
            se.points
                .iter()
                .map(|&(x, y)| {
                    Some((
                        Axis::transform(spec.x_log, x)?,
                        Axis::transform(spec.y_log, y)?,
                    ))
                })
                .collect()
        })
        .collect();
    let any = pts.iter().flatten().any(|p| p.is_some());
    let xa = Axis::fit(spec.x_log, pts.iter().flatten().flatten().map(|p| p.0));
    let ya = Axis::fit(spec.y_log, pts.iter().flatten().flatten().map(|p| p.1));

    // Legend contents and size.
    let legend_cap = (w / 3).max(60 * s);
    let swatch = 22 * s;
    let row_h = ch + 6 * s;
    let legend_names: Vec<String> = spec
        .series
        .iter()
        .map(|se| fit_text(&se.name, legend_cap - swatch - 14 * s, s))
        .collect();
    let n_series = spec.series.len();
    let max_rows = (((h - 2 * pad) / row_h) - 2).max(1) as usize;
    let (shown, more) = if n_series > max_rows {
        (max_rows - 1, n_series - (max_rows - 1))
    } else {
        (n_series, 0)
    };
    let more_text = format!("+{more} more");
    let legend_w = if n_series == 0 {
        0
    } else {
        let name_w = legend_names
            .iter()
            .take(shown)
            .map(|n| text_width(n, s))
            .chain((more > 0).then(|| text_width(&more_text, s)))
            .max()
            .unwrap_or(0);
        swatch + 6 * s + name_w + 8 * s
    };
    let legend_h = (shown + usize::from(more > 0)) as i64 * row_h + 6 * s;

    // Try the legend inside the plot area (in a free corner), else outside on the right.
    let inner = Layout::new(spec, &m, xa, ya, pad + 10 * s);
    let mut legend: Option<Rect> = None;
    let mut lay = inner;
    if legend_w > 0 {
        let a = lay.area;
        let fits = legend_w <= a.x1 - a.x0 - 2 * pad && legend_h <= (a.y1 - a.y0) / 2;
        if fits {
            let (line, markers) = data_samples(&lay.pixels(&pts));
            let inset = 6 * s;
            let (lx, rx) = (a.x0 + inset, a.x1 - inset - legend_w);
            let (ty, by) = (a.y0 + inset, a.y1 - inset - legend_h);
            let corners = [(rx, ty), (lx, ty), (rx, by), (lx, by)];
            legend = corners
                .iter()
                .map(|&(x, y)| Rect {
                    x0: x,
                    y0: y,
                    x1: x + legend_w,
                    y1: y + legend_h,
                })
                .find(|r| {
                    samples_in(*r, 3.0 * s as f64, &line) == 0
                        && samples_in(*r, 5.0 * s as f64, &markers) == 0
                });
        }
        if legend.is_none() {
            lay = Layout::new(spec, &m, xa, ya, legend_w + 2 * pad);
            let (x0, y0) = (lay.area.x1 + pad, lay.area.y0);
            legend = Some(Rect {
                x0,
                y0,
                x1: x0 + legend_w,
                y1: y0 + legend_h,
            });
        }
    }
    let area = lay.area;
    let (plot_w, plot_h) = (lay.plot_w(), lay.plot_h());
    let pix = lay.pixels(&pts);

    // Grid (minor first, majors over them).
    for major in [false, true] {
        let c = if major { GRID_MAJOR } else { GRID_MINOR };
        for t in lay.xticks.iter().filter(|t| t.major == major) {
            let x = lay.px(t.t).floor() as i64;
            cv.vline(x, area.y0, area.y1 - 1, c);
        }
        for t in lay.yticks.iter().filter(|t| t.major == major) {
            let y = lay.py(t.t).floor() as i64;
            cv.hline(area.x0, area.x1 - 1, y, c);
        }
    }

    // Data: lines, then markers, then point labels, clipped to the plot area.
    cv.clip = area;
    let lw = 2.0 * s as f64;
    let mr = 3.0 * s as f64;
    for (i, sp) in pix.iter().enumerate() {
        let c = PALETTE[i % PALETTE.len()];
        let (dashed, _) = series_style(i);
        for pair in sp.windows(2) {
            if let [Some(a), Some(b)] = pair {
                if dashed {
                    cv.dashed_line(*a, *b, lw, c, 6.0 * s as f64);
                } else {
                    cv.line(*a, *b, lw, c);
                }
            }
        }
    }
    for (i, sp) in pix.iter().enumerate() {
        let c = PALETTE[i % PALETTE.len()];
        let (_, hollow) = series_style(i);
        for p in sp.iter().flatten() {
            cv.disc(p.0, p.1, mr, c, hollow);
        }
    }
    let (line, markers) = data_samples(&pix);
    let marker_rects: Vec<Rect> = markers
        .iter()
        .map(|&(x, y)| {
            let (x, y, r) = (x.floor() as i64, y.floor() as i64, mr as i64 + 1);
            Rect {
                x0: x - r,
                y0: y - r,
                x1: x + r + 1,
                y1: y + r + 1,
            }
        })
        .collect();
    let mut placed: Vec<Rect> = legend.into_iter().collect();
    for (se, sp) in spec.series.iter().zip(&pix) {
        for (j, p) in sp.iter().enumerate() {
            let (Some(p), Some(label)) = (p, se.labels.get(j)) else {
                continue;
            };
            if label.is_empty() {
                continue;
            }
            let (x, y) = (p.0.floor() as i64, p.1.floor() as i64);
            let tw = text_width(label, s);
            let (d, dd) = (4 * s, 6 * s);
            let candidates = [
                (x + d, y - d - ch),       // upper right
                (x + d, y + d),            // lower right
                (x - d - tw, y - d - ch),  // upper left
                (x - d - tw, y + d),       // lower left
                (x + dd, y - ch / 2),      // right
                (x - dd - tw, y - ch / 2), // left
                (x - tw / 2, y - dd - ch), // above
                (x - tw / 2, y + dd),      // below
            ];
            let cost = |&(lx, ly): &(i64, i64)| {
                let r = Rect {
                    x0: lx - 1,
                    y0: ly - 1,
                    x1: lx + tw + 1,
                    y1: ly + ch + 1,
                };
                let outside = (r.x1 - r.x0) * (r.y1 - r.y0) - overlap(r, area);
                let labels: i64 = placed.iter().map(|q| overlap(r, *q)).sum();
                let marks: i64 = marker_rects.iter().map(|q| overlap(r, *q)).sum();
                let lines = samples_in(r, 1.0, &line) as i64;
                outside * 8 + labels * 8 + marks * 3 + lines * 4
            };
            // First candidate with the least cost (ties keep the preferred order).
            let mut best = candidates[0];
            let mut best_cost = cost(&best);
            for c in &candidates[1..] {
                if best_cost == 0 {
                    break;
                }
                let k = cost(c);
                if k < best_cost {
                    best = *c;
                    best_cost = k;
                }
            }
            cv.text_halo(best.0, best.1, label, s, POINT_TEXT);
            placed.push(Rect {
                x0: best.0 - 1,
                y0: best.1 - 1,
                x1: best.0 + tw + 1,
                y1: best.1 + ch + 1,
            });
        }
    }
    cv.clip = cv.full();

    // Frame, ticks and tick labels.
    cv.rect_outline(
        Rect {
            x0: area.x0 - 1,
            y0: area.y0 - 1,
            x1: area.x1 + 1,
            y1: area.y1 + 1,
        },
        BLACK,
    );
    let mut last_right = i64::MIN;
    let mut x_sorted: Vec<&Tick> = lay.xticks.iter().collect();
    x_sorted.sort_by(|a, b| a.t.total_cmp(&b.t));
    for t in x_sorted {
        let x = lay.px(t.t).floor() as i64;
        let len = if t.major { tick_len } else { tick_len / 2 + 1 };
        cv.vline(x, area.y1, area.y1 + len - 1, BLACK);
        if let Some(l) = &t.label {
            let tw = text_width(l, s);
            let lx = (x - tw / 2).clamp(0, (w - tw).max(0));
            if lx > last_right + 4 * s {
                cv.text(lx, area.y1 + tick_len + 4 * s, l, s, TEXT);
                last_right = lx + tw;
            }
        }
    }
    let mut last_top = i64::MAX;
    let mut y_sorted: Vec<&Tick> = lay.yticks.iter().collect();
    y_sorted.sort_by(|a, b| a.t.total_cmp(&b.t));
    for t in y_sorted {
        let y = lay.py(t.t).floor() as i64;
        let len = if t.major { tick_len } else { tick_len / 2 + 1 };
        cv.hline(area.x0 - len, area.x0 - 1, y, BLACK);
        if let Some(l) = &t.label {
            let tw = text_width(l, s);
            let ly = y - ch / 2;
            if ly + ch + 2 * s < last_top {
                cv.text(area.x0 - tick_len - 4 * s - tw, ly, l, s, TEXT);
                last_top = ly;
            }
        }
    }

    // Axis labels and title.
    if !spec.x_label.is_empty() {
        let label = fit_text(&spec.x_label, w - 2 * pad, s);
        let tw = text_width(&label, s);
        let lx = (area.x0 + (plot_w - tw) / 2).min(w - tw - pad).max(0);
        let ly = area.y1 + tick_len + 4 * s + ch + 6 * s;
        cv.text(lx, ly, &label, s, TEXT);
    }
    if !spec.y_label.is_empty() {
        let label = fit_text(&spec.y_label, plot_h.max(h - 2 * pad), s);
        let tw = text_width(&label, s);
        let ly = (area.y1 - (plot_h - tw) / 2).min(h - pad).max(tw + pad);
        cv.text_up(pad, ly, &label, s, TEXT);
    }
    if !spec.title.is_empty() {
        let title = fit_text(&spec.title, w - 2 * pad, m.ts);
        let tw = text_width(&title, m.ts);
        let tx = area.x0 + (plot_w - tw) / 2;
        let tx = tx.min(w - tw - pad).max(pad.min(w));
        cv.text(tx, pad, &title, m.ts, TEXT);
    }

    // Legend.
    if let Some(bx) = legend {
        cv.fill_rect(bx, WHITE);
        cv.rect_outline(bx, LEGEND_BORDER);
        let text_x = bx.x0 + swatch + 6 * s;
        for (i, name) in legend_names.iter().take(shown).enumerate() {
            let c = PALETTE[i % PALETTE.len()];
            let y = bx.y0 + 3 * s + i as i64 * row_h;
            let cy = y as f64 + row_h as f64 / 2.0;
            let (sx0, sx1) = ((bx.x0 + 5 * s) as f64, (bx.x0 + swatch) as f64);
            let (dashed, hollow) = series_style(i);
            if dashed {
                cv.dashed_line((sx0, cy), (sx1, cy), lw, c, 4.0 * s as f64);
            } else {
                cv.line((sx0, cy), (sx1, cy), lw, c);
            }
            cv.disc(0.5 * (sx0 + sx1), cy, mr, c, hollow);
            cv.text(text_x, y + (row_h - ch) / 2, name, s, TEXT);
        }
        if more > 0 {
            let y = bx.y0 + 3 * s + shown as i64 * row_h;
            cv.text(text_x, y + (row_h - ch) / 2, &more_text, s, NOTE);
        }
    }

    if !any {
        let note = "no data";
        let nw = text_width(note, m.ts);
        let nx = area.x0 + (plot_w - nw) / 2;
        let ny = area.y0 + (plot_h - CELL * m.ts) / 2;
        cv.text(nx, ny, note, m.ts, NOTE);
    }
    cv.img
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count_color(img: &Image, c: [u8; 4]) -> usize {
        img.pixels.iter().filter(|p| **p == c).count()
    }

    fn two_series() -> PlotSpec {
        PlotSpec {
            title: "time vs error".into(),
            x_label: "median ms".into(),
            y_label: "mean distance (voxels)".into(),
            x_log: true,
            y_log: true,
            series: vec![
                Series {
                    name: "mc × sphere".into(),
                    points: vec![(1.0, 0.1), (5.0, 0.02), (40.0, 0.004)],
                    labels: vec!["16".into(), "32".into(), "64".into()],
                },
                Series {
                    name: "dc × torus".into(),
                    points: vec![(2.0, 0.05), (12.0, 0.006), (90.0, 0.0008)],
                    labels: vec![],
                },
            ],
            width: 640,
            height: 480,
        }
    }

    #[test]
    fn fmt_tick_formats() {
        assert_eq!(fmt_tick(0.01), "0.01");
        assert_eq!(fmt_tick(0.1), "0.1");
        assert_eq!(fmt_tick(1.0), "1");
        assert_eq!(fmt_tick(10.0), "10");
        assert_eq!(fmt_tick(100.0), "100");
        assert_eq!(fmt_tick(1000.0), "1e3");
        assert_eq!(fmt_tick(1e-3), "1e-3");
        assert_eq!(fmt_tick(5e-4), "5e-4");
        assert_eq!(fmt_tick(2e4), "2e4");
        assert_eq!(fmt_tick(1.5e6), "1.5e6");
        assert_eq!(fmt_tick(2.5), "2.5");
        assert_eq!(fmt_tick(0.05), "0.05");
        assert_eq!(fmt_tick(500.0), "500");
        assert_eq!(fmt_tick(0.0), "0");
        assert_eq!(fmt_tick(-0.2), "-0.2");
        assert_eq!(fmt_tick(10f64.powi(-2)), "0.01");
        assert_eq!(fmt_tick(10f64.powi(-7)), "1e-7");
        assert_eq!(fmt_tick(f64::NAN), "nan");
    }

    #[test]
    fn fmt_linear_formats() {
        assert_eq!(fmt_linear(0.4, 0.2), "0.4");
        assert_eq!(fmt_linear(3.0 * 0.1, 0.1), "0.3");
        assert_eq!(fmt_linear(400.0, 200.0), "400");
        assert_eq!(fmt_linear(-1e-17, 0.1), "0.0");
        assert_eq!(fmt_linear(2e9, 1e9), "2e9");
    }

    #[test]
    fn linear_ticks_are_nice() {
        for (a, b) in [
            (0.0, 1.0),
            (-3.0, 17.0),
            (0.013, 0.021),
            (1e6, 3.7e6),
            (-1.0, 1.0),
            (5.0, 5.2),
        ] {
            let ticks = linear_ticks(a, b);
            assert!(
                (4..=8).contains(&ticks.len()),
                "{a}..{b}: {} ticks",
                ticks.len()
            );
            assert!(ticks.iter().all(|t| t.t >= a - 1e-12 && t.t <= b + 1e-12));
        }
        let labels: Vec<_> = linear_ticks(0.0, 1.0)
            .into_iter()
            .filter_map(|t| t.label)
            .collect();
        assert_eq!(labels, ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]);
    }

    #[test]
    fn log_ticks_decades_and_narrow_ranges() {
        let t = log_ticks(-2.1, 3.2, 500.0);
        let labels: Vec<_> = t.iter().filter_map(|t| t.label.clone()).collect();
        assert_eq!(labels, ["0.01", "0.1", "1", "10", "100", "1e3"]);
        assert!(t.iter().filter(|t| !t.major).count() >= 8 * 5);
        // Less than two decades: 1-2-5 labels.
        let t = log_ticks(0.1, 0.95, 400.0);
        let labels: Vec<_> = t.iter().filter_map(|t| t.label.clone()).collect();
        assert_eq!(labels, ["2", "3", "4", "5", "6", "7", "8"]);
        // Very narrow: still at least two labelled ticks.
        let t = log_ticks(1.0f64.log10(), 1.05f64.log10(), 400.0);
        assert!(t.iter().filter(|t| t.label.is_some()).count() >= 2);
        // Many decades: thinned labels.
        let t = log_ticks(-30.0, 30.0, 300.0);
        assert!(t.iter().filter(|t| t.label.is_some()).count() <= 8);
    }

    #[test]
    fn two_series_have_both_colours() {
        let img = render(&two_series());
        assert_eq!((img.width, img.height), (640, 480));
        assert!(count_color(&img, PALETTE[0]) > 50);
        assert!(count_color(&img, PALETTE[1]) > 50);
        assert!(count_color(&img, PALETTE[2]) == 0);
        assert_eq!(img.get(0, 0), WHITE);
    }

    #[test]
    fn log_axis_skips_non_positive_points() {
        let mut spec = two_series();
        spec.series[0].points = vec![
            (1.0, 0.1),
            (0.0, 0.02),
            (-3.0, 1.0),
            (40.0, 0.0),
            (f64::NAN, 1.0),
            (9.0, 0.01),
        ];
        spec.series[1].points = vec![(f64::INFINITY, 0.5)];
        let img = render(&spec);
        assert!(count_color(&img, PALETTE[0]) > 20);
        // Series 1 has no drawable point: only its legend swatch shows its colour.
        let only_legend = render(&PlotSpec {
            series: vec![spec.series[1].clone()],
            ..spec.clone()
        });
        assert!(count_color(&only_legend, PALETTE[0]) > 0);
    }

    #[test]
    fn empty_and_degenerate_plots_render() {
        for spec in [
            PlotSpec::default(),
            PlotSpec {
                series: vec![Series::default()],
                x_log: true,
                y_log: true,
                ..PlotSpec::default()
            },
            PlotSpec {
                series: vec![Series {
                    name: "one".into(),
                    points: vec![(3.0, 3.0)],
                    labels: vec!["n".into()],
                }],
                x_log: true,
                ..PlotSpec::default()
            },
            PlotSpec {
                series: vec![Series {
                    name: "flat".into(),
                    points: vec![(0.0, 0.0), (0.0, 0.0)],
                    labels: vec![],
                }],
                ..PlotSpec::default()
            },
            PlotSpec {
                series: vec![Series {
                    name: "huge".into(),
                    points: vec![(-1e308, 1e-308), (1e308, 1e308)],
                    labels: vec![],
                }],
                y_log: true,
                ..PlotSpec::default()
            },
            PlotSpec {
                width: 0,
                height: 0,
                ..two_series()
            },
            PlotSpec {
                width: 1,
                height: 1,
                ..two_series()
            },
            PlotSpec {
                width: 37,
                height: 20,
                ..two_series()
            },
            PlotSpec {
                width: 1600,
                height: 1200,
                ..two_series()
            },
        ] {
            let img = render(&spec);
            assert_eq!(img.pixels.len(), spec.width as usize * spec.height as usize);
        }
        // "no data" note: grey text pixels present.
        let img = render(&PlotSpec {
            series: vec![Series::default()],
            ..PlotSpec::default()
        });
        assert!(count_color(&img, NOTE) > 0);
    }

    #[test]
    fn many_series_and_long_names() {
        let series = (0..25)
            .map(|i| Series {
                name: format!("series number {i} with a rather long descriptive name"),
                points: (1..6).map(|k| (k as f64, (k * (i + 1)) as f64)).collect(),
                labels: vec![],
            })
            .collect();
        let img = render(&PlotSpec {
            series,
            height: 300,
            ..PlotSpec::default()
        });
        assert!(PALETTE.iter().all(|c| count_color(&img, *c) > 0));
    }

    #[test]
    fn point_labels_and_legend_are_drawn() {
        let img = render(&two_series());
        assert!(count_color(&img, POINT_TEXT) > 0, "point labels");
        assert!(count_color(&img, LEGEND_BORDER) > 0, "legend box");
        assert!(count_color(&img, TEXT) > 0, "title, tick and axis labels");
        // Without labels there is no point-label text.
        let mut spec = two_series();
        spec.series[0].labels.clear();
        assert_eq!(count_color(&render(&spec), POINT_TEXT), 0);
    }

    #[test]
    fn legend_leaves_the_data_alone() {
        // Data along the top-left to bottom-right diagonal leaves two corners free: the legend
        // goes inside, so the plot area is as wide as without any series names.
        let diag = Series {
            name: "d".into(),
            points: vec![(1.0, 1.0), (10.0, 0.1)],
            labels: vec![],
        };
        let inside = render(&PlotSpec {
            series: vec![diag.clone()],
            ..PlotSpec::default()
        });
        // A box through all four corners: the legend must go outside, right of the frame.
        let frame = Series {
            name: "a rather long legend entry".into(),
            points: vec![(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0)],
            labels: vec![],
        };
        let outside = render(&PlotSpec {
            series: vec![frame],
            ..PlotSpec::default()
        });
        let frame_right = |img: &Image| {
            let y = img.height / 2;
            (0..img.width).rev().find(|&x| img.get(x, y) == BLACK)
        };
        let (a, b) = (frame_right(&inside), frame_right(&outside));
        assert!(a.is_some() && b.is_some());
        assert!(a > b, "{a:?} vs {b:?}");
    }

    #[test]
    fn odd_values_never_panic() {
        // A deterministic battery of awkward values on every axis kind.
        let vals = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            1e-300,
            1e300,
            -1e300,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            f64::EPSILON,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            3.5,
            1e-7,
            123456.0,
        ];
        let mut state = 0x2545F491u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            vals[(state % vals.len() as u64) as usize]
        };
        for case in 0..24 {
            let points: Vec<(f64, f64)> = (0..(case % 6)).map(|_| (next(), next())).collect();
            let labels = points.iter().map(|p| format!("{}", p.0)).collect();
            let spec = PlotSpec {
                title: "ünïcödé ✓ title that is quite a lot longer than the image is wide".into(),
                x_log: case % 2 == 0,
                y_log: case % 3 == 0,
                series: vec![Series {
                    name: format!("s{case}"),
                    points,
                    labels,
                }],
                width: 160 + case * 7,
                height: 90 + case * 5,
                ..PlotSpec::default()
            };
            let img = render(&spec);
            assert_eq!(img.pixels.len(), (spec.width * spec.height) as usize);
        }
    }

    #[test]
    fn rendering_is_deterministic() {
        let a = render(&two_series());
        let b = render(&two_series());
        assert!(a == b);
    }
}
