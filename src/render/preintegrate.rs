//! Pre-integrated classification (Engel, Kraus, Ertl, "High-Quality Pre-Integrated Volumetric
//! Rendering Using Hardware-Accelerated Pixel Shading", Graphics Hardware 2001).
//!
//! For a ray segment of world length `Δ` along which the reconstructed value varies linearly
//! from `s_f` (front) to `s_b` (back), the table holds the segment's premultiplied colour
//! `C = ∫₀^Δ T(s) κ(s) c(s) ds` and opacity `α = 1 − exp(−∫₀^Δ κ)`, self-attenuation
//! included, over an `n × n` grid of normalised `(s_f, s_b)`. κ = −ln(1 − a)/unit_length from
//! the transfer function's exact control points (a 4096-entry bake). Each entry integrates
//! with enough sub-steps to cross every table cell between `s_f` and `s_b` twice; a constant
//! segment (`s_f = s_b`) is exact in one step, which is what post-classification computes.
//! The kernel is pure: the renderer caches the table by (transfer function, Δ).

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

/// The `n × n` table (row = back value, column = front value) of premultiplied RGB and
/// opacity for segments of world length `delta`.
pub fn preintegrate(tf: &TransferFunction, n: usize, delta: f64) -> Vec<[f32; 4]> {
    let n = n.max(2);
    let table = tf.bake(4096);
    let ul = tf.unit_length();
    let mut out = vec![[0f32; 4]; n * n];
    out.par_chunks_mut(n).enumerate().for_each(|(ib, row)| {
        let sb = ib as f64 / (n - 1) as f64;
        for (jf, cell) in row.iter_mut().enumerate() {
            let sf = jf as f64 / (n - 1) as f64;
            let m = (2 * ib.abs_diff(jf)).clamp(1, 1024);
            let dl = delta / m as f64;
            let (mut t, mut rgb) = (1.0f64, [0.0f64; 3]);
            for k in 0..m {
                let s = sf + (sb - sf) * (k as f64 + 0.5) / m as f64;
                let c = lut_lookup(&table, s);
                let a = seg_alpha(extinction(c[3] as f64, ul), dl);
                for ch in 0..3 {
                    rgb[ch] += t * a * c[ch] as f64;
                }
                t *= 1.0 - a;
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
}
