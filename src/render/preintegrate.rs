//! Pre-integrated classification (Engel, Kraus, Ertl, "High-Quality Pre-Integrated Volumetric
//! Rendering Using Hardware-Accelerated Pixel Shading", Graphics Hardware 2001).
//!
//! For a ray segment of world length `Δ` along which the reconstructed value varies linearly
//! from `s_f` (front) to `s_b` (back), the table holds the segment's premultiplied colour
//! `C = ∫₀^Δ T(s) κ(s) c(s) ds` and opacity `α = 1 − exp(−∫₀^Δ κ)`, self-attenuation
//! included, over an `n × n` grid of normalised `(s_f, s_b)`. κ = −ln(1 − a)/unit_length from
//! the transfer function's exact control points (a 4096-entry bake). Each entry's optical
//! depth is exact for the bake (prefix integrals of κ and κ·c over the value); its
//! self-attenuation is resolved to two sub-steps per table cell between `s_f` and `s_b`; a
//! constant segment (`s_f = s_b`) is exact in one step, which is what post-classification
//! computes.
//! The kernel is pure: the renderer caches the table by (transfer function, Δ).
//!
//! The shader reads a segment whose values lie within two cells of the diagonal
//! (`|s_b − s_f| < 2/(n − 1)`) from the transfer function itself, in four sub-steps per cell,
//! and only longer ones from this table: bilinear reads near the diagonal, between entries
//! that miss or span an opacity peak narrower than a cell, had made finer steps worse
//! (`PREINT_NEAR` in `shaders/volume.wgsl`).

use rayon::prelude::*;

use crate::data::{lut_lookup, TransferFunction};

/// Table resolution per axis.
pub const PREINT_SIZE: usize = 256;

/// Segment opacity of extinction `kappa` (may be ∞) over length `len`.
fn seg_alpha(kappa: f64, len: f64) -> f64 {
    if kappa.is_infinite() {
        1.0
    } else {
        1.0 - (-kappa * len).exp()
    }
}

/// Extinction of opacity `a` per `unit_length`.
pub fn extinction(a: f64, unit_length: f64) -> f64 {
    if a >= 1.0 {
        f64::INFINITY
    } else {
        -(1.0 - a.max(0.0)).ln() / unit_length
    }
}

/// Prefix integrals over normalised value of the bake's extinction and extinction-weighted
/// colour, per bake cell by the midpoint rule (a cell whose midpoint is opaque is marked, and
/// counted in `opaque`), so that the optical depth of any value interval is two lookups: the
/// bake's to within its cells' midpoint rule (1 % on a tent four cells wide), however narrow
/// its opacity peaks. (Simpson on the cells would make every cell next to an entry of
/// opacity 1 opaque, though ∫ −ln(1 − α) stays finite there.)
struct Prefix {
    /// Cells of the bake: `n − 1` for `n` entries.
    cells: usize,
    /// `k[j]` = ∫ κ over cells `0 … j − 1` (in normalised value), `kc[j]` likewise for κ·c.
    k: Vec<f64>,
    kc: Vec<[f64; 3]>,
    /// Opaque cells among `0 … j − 1`.
    opaque: Vec<u32>,
    /// Colour at each cell's midpoint.
    mid: Vec<[f64; 3]>,
}

impl Prefix {
    fn new(table: &[[f32; 4]], unit_length: f64) -> Prefix {
        let cells = table.len() - 1;
        let ds = 1.0 / cells as f64;
        let mut p = Prefix {
            cells,
            k: vec![0.0; cells + 1],
            kc: vec![[0.0; 3]; cells + 1],
            opaque: vec![0; cells + 1],
            mid: vec![[0.0; 3]; cells],
        };
        for j in 0..cells {
            let c = lut_lookup(table, (j as f64 + 0.5) * ds);
            let kappa = extinction(c[3] as f64, unit_length);
            let rgb = [c[0] as f64, c[1] as f64, c[2] as f64];
            p.mid[j] = rgb;
            let (kk, op) = if kappa.is_finite() {
                (kappa * ds, 0)
            } else {
                (0.0, 1)
            };
            p.k[j + 1] = p.k[j] + kk;
            let prev = p.kc[j];
            p.kc[j + 1] = [0, 1, 2].map(|ch| prev[ch] + kk * rgb[ch]);
            p.opaque[j + 1] = p.opaque[j] + op;
        }
        p
    }

    /// Cell index and fraction of normalised value `s`.
    fn locate(&self, s: f64) -> (usize, f64) {
        let x = s.clamp(0.0, 1.0) * self.cells as f64;
        let j = (x.floor() as usize).min(self.cells - 1);
        (j, x - j as f64)
    }

    /// ∫ κ and ∫ κ·c from 0 to `s`.
    fn at(&self, s: f64) -> (f64, [f64; 3]) {
        let (j, f) = self.locate(s);
        let k = self.k[j] + f * (self.k[j + 1] - self.k[j]);
        let kc = [0, 1, 2].map(|ch| self.kc[j][ch] + f * (self.kc[j + 1][ch] - self.kc[j][ch]));
        (k, kc)
    }

    /// The first opaque cell met going from `a` to `b` (either direction), if any.
    fn first_opaque(&self, a: f64, b: f64) -> Option<usize> {
        let (ja, _) = self.locate(a.min(b));
        let (jb, _) = self.locate(a.max(b));
        if self.opaque[jb + 1] == self.opaque[ja] {
            return None;
        }
        let mut cells = ja..=jb;
        let hit = |j: &usize| self.opaque[j + 1] > self.opaque[*j];
        if a <= b {
            cells.find(hit)
        } else {
            cells.rev().find(hit)
        }
    }
}

/// The `n × n` table (row = back value, column = front value) of premultiplied RGB and
/// opacity for segments of world length `delta`.
///
/// An entry with `s_f ≠ s_b` is composited from `2·|i_b − j_f|` sub-steps (up to 1024) in ray
/// order; each sub-step's optical depth is exact for the bake (prefix integrals: an opacity
/// spike narrower than a sub-step counts in full; sampling it at sub-step midpoints had lost
/// 82 % of a spike 0.002 wide) and its colour is the extinction-weighted mean over it. A
/// sub-step over an opaque cell is opaque with that cell's colour. A constant entry uses the
/// transfer function at its value, as post-classification does.
pub fn preintegrate(tf: &TransferFunction, n: usize, delta: f64) -> Vec<[f32; 4]> {
    let n = n.max(2);
    let table = tf.bake(4096);
    let ul = tf.unit_length();
    let pre = Prefix::new(&table, ul);
    let mut out = vec![[0f32; 4]; n * n];
    out.par_chunks_mut(n).enumerate().for_each(|(ib, row)| {
        let sb = ib as f64 / (n - 1) as f64;
        for (jf, cell) in row.iter_mut().enumerate() {
            let sf = jf as f64 / (n - 1) as f64;
            if ib == jf {
                let c = lut_lookup(&table, sf);
                let a = seg_alpha(extinction(c[3] as f64, ul), delta);
                *cell = [
                    (a * c[0] as f64) as f32,
                    (a * c[1] as f64) as f32,
                    (a * c[2] as f64) as f32,
                    a as f32,
                ];
                continue;
            }
            let m = (2 * ib.abs_diff(jf)).clamp(1, 1024);
            // World length per unit of normalised value along this entry's ramp.
            let per_value = delta / (sb - sf).abs();
            let (mut t, mut rgb) = (1.0f64, [0.0f64; 3]);
            let mut s0 = sf;
            let (mut k0, mut kc0) = pre.at(s0);
            for k in 0..m {
                let s1 = sf + (sb - sf) * (k + 1) as f64 / m as f64;
                let (k1, kc1) = pre.at(s1);
                if let Some(j) = pre.first_opaque(s0, s1) {
                    for (acc, c) in rgb.iter_mut().zip(pre.mid[j]) {
                        *acc += t * c;
                    }
                    t = 0.0;
                    break;
                }
                let dk = (k1 - k0).abs();
                let tau = dk * per_value;
                let a = 1.0 - (-tau).exp();
                let c = if dk > 0.0 {
                    [0, 1, 2].map(|ch| (kc1[ch] - kc0[ch]).abs() / dk)
                } else {
                    let l = lut_lookup(&table, 0.5 * (s0 + s1));
                    [l[0] as f64, l[1] as f64, l[2] as f64]
                };
                for ch in 0..3 {
                    rgb[ch] += t * a * c[ch];
                }
                t *= 1.0 - a;
                (s0, k0, kc0) = (s1, k1, kc1);
            }
            *cell = [
                rgb[0] as f32,
                rgb[1] as f32,
                rgb[2] as f32,
                (1.0 - t) as f32,
            ];
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::ControlPoint;

    fn ramp(opacity: f32) -> TransferFunction {
        let p = |x, o| ControlPoint {
            x,
            rgb: [x as f32, 0.5, 1.0 - x as f32],
            opacity: o,
        };
        TransferFunction::new((0.0, 1.0), vec![p(0.0, 0.0), p(1.0, opacity)], 1.0).unwrap()
    }

    #[test]
    fn constant_segments_match_post_classification() {
        let tf = ramp(0.5);
        let t = preintegrate(&tf, 64, 0.1);
        for i in [0, 10, 63] {
            let s = i as f64 / 63.0;
            let c = tf.eval_normalized(s);
            let a = seg_alpha(extinction(c[3] as f64, 1.0), 0.1);
            let e = t[i * 64 + i];
            assert!((e[3] as f64 - a).abs() < 1e-6, "{e:?} vs {a}");
            assert!((e[0] as f64 - a * c[0] as f64).abs() < 1e-6);
        }
    }

    #[test]
    fn opacity_is_symmetric_and_matches_the_closed_form() {
        // Opacity along a linear ramp depends only on ∫κ, not on direction; for a = x·0.5,
        // ∫κ over s_f → s_b is the mean of −ln(1 − x/2) over the interval times Δ.
        let tf = ramp(0.5);
        let n = 32;
        let t = preintegrate(&tf, n, 0.2);
        let (jf, ib) = (3, 29);
        let (sf, sb) = (jf as f64 / 31.0, ib as f64 / 31.0);
        let prim = |x: f64| {
            // ∫ −ln(1 − x/2) dx = 2(1 − x/2)ln(1 − x/2) − 2(1 − x/2)·… simplified:
            let y = 1.0 - x / 2.0;
            2.0 * (y * y.ln() - y)
        };
        let tau = (prim(sb) - prim(sf)) / (sb - sf) * 0.2;
        let want = 1.0 - (-tau).exp();
        let (a, b) = (t[ib * n + jf][3] as f64, t[jf * n + ib][3] as f64);
        assert!((a - b).abs() < 1e-6);
        assert!((a - want).abs() < 1e-3, "{a} vs {want}");
    }

    #[test]
    fn opaque_entries_stay_finite() {
        let tf = ramp(1.0);
        let t = preintegrate(&tf, 16, 10.0);
        assert!(t.iter().flatten().all(|v| v.is_finite()));
        assert!((t[15 * 16 + 15][3] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn a_spike_narrower_than_a_sub_step_keeps_its_optical_depth() {
        // Opacity 0.9 per unit in a tent of half-width 0.001 at 0.3 (between the sub-step
        // midpoints 152.5/510 and 153.5/510 of the entry 0 → 1), zero elsewhere.
        let p = |x, o| ControlPoint {
            x,
            rgb: [1.0, 0.5, 0.25],
            opacity: o,
        };
        let tf = TransferFunction::new(
            (0.0, 1.0),
            vec![
                p(0.0, 0.0),
                p(0.299, 0.0),
                p(0.3, 0.9),
                p(0.301, 0.0),
                p(1.0, 0.0),
            ],
            1.0,
        )
        .unwrap();
        let (n, delta) = (256, 50.0);
        let t = preintegrate(&tf, n, delta);
        // ∫ κ over the value, 10⁶ midpoints: of the 4096-entry bake the table promises to
        // integrate exactly, and of the exact control points (the bake, 1/4095 of the range
        // a cell, rounds the tent's tip off: about 5 % of its area).
        let steps = 1_000_000;
        let bake = tf.bake(4096);
        let opacity = |a: &dyn Fn(f64) -> f64| {
            let tau: f64 = (0..steps)
                .map(|i| extinction(a((i as f64 + 0.5) / steps as f64), 1.0) / steps as f64)
                .sum::<f64>();
            1.0 - (-tau * delta).exp()
        };
        let of_bake = opacity(&|s| lut_lookup(&bake, s)[3] as f64);
        let exact = opacity(&|s| tf.eval_normalized(s)[3] as f64);
        for e in [t[(n - 1) * n], t[n - 1]] {
            let a = e[3] as f64;
            // (The cells' midpoint rule: κ = −ln(1 − α) is convex on the tent's flanks.)
            assert!(
                (a - of_bake).abs() < 0.02 * of_bake,
                "opacity {a} vs {of_bake} (bake)"
            );
            assert!((a - exact).abs() < 0.08 * exact, "opacity {a} vs {exact}");
            // Its colour is the tent's: premultiplied colour / opacity.
            assert!((e[1] / e[3] - 0.5).abs() < 1e-3, "{e:?}");
        }
    }
}
