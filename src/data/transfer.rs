//! `TransferFunction`: maps a scalar value to colour and opacity.
//!
//! A transfer function is a value range plus control points at normalised positions
//! `x ∈ [0, 1]` (0 = range.min, 1 = range.max); colour and opacity are interpolated linearly
//! between points and clamped outside. It is baked into a LUT of [`LUT_SIZE`] entries that the
//! GPU and the CPU reference read identically (linear interpolation between entries), so the
//! two agree to rounding.
//!
//! Opacity is defined **per unit length** (`unit_length`, world units): a ray segment of
//! length `Δ` has opacity `1 − (1 − α)^(Δ / unit_length)`, so images do not change when the
//! step size changes (opacity correction; Engel et al., *Real-Time Volume Graphics*, 2006).

use serde::{Deserialize, Serialize};

/// Relative width above a range of no width's value within which a value still reads as the
/// value ([`TransferFunction::normalize`]; the shaders' `DEGENERATE_STEP_TOL`).
pub const DEGENERATE_STEP_TOL: f64 = 5e-7;

/// Entries in the baked lookup table.
pub const LUT_SIZE: usize = 256;

/// One control point of a transfer function.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControlPoint {
    /// Normalised position in the value range, 0 – 1.
    pub x: f64,
    /// Linear RGB, 0 – 1.
    pub rgb: [f32; 3],
    /// Opacity per `unit_length`, 0 – 1.
    pub opacity: f32,
}

impl ControlPoint {
    fn rgba(&self) -> [f32; 4] {
        [self.rgb[0], self.rgb[1], self.rgb[2], self.opacity]
    }
}

/// A value range with colour/opacity control points. Immutable; share with `Arc`.
#[derive(Clone, Debug, PartialEq)]
pub struct TransferFunction {
    range: (f64, f64),
    points: Vec<ControlPoint>,
    unit_length: f64,
    lut: Vec<[f32; 4]>,
}

impl TransferFunction {
    /// Builds a transfer function; points are sorted by `x`. Errors on an empty point list,
    /// non-finite values or a non-positive unit length. A degenerate range (`min == max`) is
    /// allowed: every value then maps to the point at x = 0 below/at min and x = 1 above.
    pub fn new(
        range: (f64, f64),
        mut points: Vec<ControlPoint>,
        unit_length: f64,
    ) -> Result<Self, String> {
        if points.is_empty() {
            return Err("a transfer function needs at least one control point".into());
        }
        if !range.0.is_finite() || !range.1.is_finite() {
            return Err(format!("range must be finite, got {range:?}"));
        }
        if range.1 < range.0 {
            return Err(format!("range min {} is above max {}", range.0, range.1));
        }
        if !(unit_length.is_finite() && unit_length > 0.0) {
            return Err(format!("unit_length must be > 0, got {unit_length}"));
        }
        for p in &points {
            let finite =
                p.x.is_finite() && p.rgb.iter().all(|c| c.is_finite()) && p.opacity.is_finite();
            if !finite {
                return Err(format!("control point {p:?} is not finite"));
            }
        }
        points.sort_by(|a, b| a.x.total_cmp(&b.x));
        let mut tf = TransferFunction {
            range,
            points,
            unit_length,
            lut: Vec::new(),
        };
        tf.lut = (0..LUT_SIZE)
            .map(|i| tf.eval_points(i as f64 / (LUT_SIZE - 1) as f64))
            .collect();
        Ok(tf)
    }

    pub fn range(&self) -> (f64, f64) {
        self.range
    }
    pub fn points(&self) -> &[ControlPoint] {
        &self.points
    }
    pub fn unit_length(&self) -> f64 {
        self.unit_length
    }
    /// The baked LUT, `LUT_SIZE` RGBA entries (opacity per unit length in `a`).
    pub fn lut(&self) -> &[[f32; 4]] {
        &self.lut
    }

    /// A table of `n ≥ 2` entries evaluated exactly from the control points at
    /// `i / (n − 1)`, read with the same linear interpolation as [`Self::lut`]. Volume
    /// rendering uses 4096 entries so a sharp transfer function's error is not the table's.
    pub fn bake(&self, n: usize) -> Vec<[f32; 4]> {
        let n = n.max(2);
        (0..n)
            .map(|i| self.eval_points(i as f64 / (n - 1) as f64))
            .collect()
    }

    /// Exact colour and opacity from the control points at normalised position `x ∈ [0, 1]`.
    pub fn eval_normalized(&self, x: f64) -> [f32; 4] {
        self.eval_points(x.clamp(0.0, 1.0))
    }

    /// The largest opacity over the normalised interval `[a, b]` (exact: opacity is
    /// piecewise linear between control points, so its maximum is at an end or a point).
    pub fn max_opacity_in(&self, a: f64, b: f64) -> f32 {
        let (a, b) = (a.clamp(0.0, 1.0).min(b), b.clamp(0.0, 1.0).max(a));
        let ends = self.eval_points(a)[3].max(self.eval_points(b)[3]);
        self.points
            .iter()
            .filter(|p| p.x > a && p.x < b)
            .fold(ends, |m, p| m.max(p.opacity))
    }

    /// Exact evaluation of the control points at normalised position `x`.
    fn eval_points(&self, x: f64) -> [f32; 4] {
        let (a, b, t) = self.segment(x);
        let (ca, cb) = (a.rgba(), b.rgba());
        let t = t as f32;
        [0, 1, 2, 3].map(|c| ca[c] + (cb[c] - ca[c]) * t)
    }

    /// The control points around normalised position `x` and the weight of the second:
    /// below the first and above the last point both ends are that point.
    fn segment(&self, x: f64) -> (&ControlPoint, &ControlPoint, f64) {
        let pts = &self.points;
        if x <= pts[0].x {
            return (&pts[0], &pts[0], 0.0);
        }
        let last = &pts[pts.len() - 1];
        if x >= last.x {
            return (last, last, 0.0);
        }
        let i = pts.partition_point(|p| p.x <= x);
        let (a, b) = (&pts[i - 1], &pts[i]);
        let t = if b.x > a.x {
            (x - a.x) / (b.x - a.x)
        } else {
            1.0
        };
        (a, b, t)
    }

    /// Normalised position of a value in the range (clamped to 0 – 1). NaN maps to 0. A
    /// range of no width is a step: 1 above its value by more than [`DEGENERATE_STEP_TOL`]
    /// of it (a few f32 ulps, which a constant field's interpolated samples can be off),
    /// else 0.
    #[inline]
    pub fn normalize(&self, v: f64) -> f64 {
        let (lo, hi) = self.range;
        if v.is_nan() {
            0.0
        } else if hi > lo {
            ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
        } else if v > hi + hi.abs() * DEGENERATE_STEP_TOL {
            1.0
        } else {
            0.0
        }
    }

    /// Colour and opacity of a value from the control points themselves, in f64 (no LUT):
    /// what the CPU volume reference integrates. NaN maps to the bottom of the range.
    pub fn eval_exact(&self, v: f64) -> [f64; 4] {
        let (a, b, t) = self.segment(self.normalize(v));
        let (ca, cb) = (a.rgba().map(f64::from), b.rgba().map(f64::from));
        [0, 1, 2, 3].map(|c| ca[c] + (cb[c] - ca[c]) * t)
    }

    /// Colour and opacity of a value through the LUT, exactly as the shaders read it.
    #[inline]
    pub fn sample(&self, v: f64) -> [f32; 4] {
        lut_lookup(&self.lut, self.normalize(v))
    }
}

/// Linear interpolation in a LUT at normalised position `t ∈ [0, 1]` (the GPU does the same).
#[inline]
pub fn lut_lookup(lut: &[[f32; 4]], t: f64) -> [f32; 4] {
    let n = lut.len();
    let pos = t.clamp(0.0, 1.0) * (n - 1) as f64;
    let i = (pos.floor() as usize).min(n - 2);
    let f = (pos - i as f64) as f32;
    let (a, b) = (lut[i], lut[i + 1]);
    [0, 1, 2, 3].map(|c| a[c] + (b[c] - a[c]) * f)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gray() -> TransferFunction {
        let pts = vec![
            ControlPoint {
                x: 0.0,
                rgb: [0.0; 3],
                opacity: 0.0,
            },
            ControlPoint {
                x: 1.0,
                rgb: [1.0; 3],
                opacity: 1.0,
            },
        ];
        TransferFunction::new((10.0, 20.0), pts, 1.0).unwrap()
    }

    #[test]
    fn linear_ramp_is_reproduced_by_the_lut() {
        let tf = gray();
        for v in [10.0, 12.5, 15.0, 19.9, 20.0] {
            let c = tf.sample(v);
            let want = ((v - 10.0) / 10.0) as f32;
            assert!(
                (c[0] - want).abs() < 1e-6 && (c[3] - want).abs() < 1e-6,
                "{v}: {c:?}"
            );
        }
        assert_eq!(tf.sample(-1e9), [0.0; 4]);
        assert_eq!(tf.sample(1e9), [1.0; 4]);
        assert_eq!(tf.sample(f64::NAN), [0.0; 4]);
    }

    #[test]
    fn bake_and_max_opacity_follow_the_points() {
        let pts = vec![
            ControlPoint {
                x: 0.0,
                rgb: [0.0; 3],
                opacity: 0.0,
            },
            ControlPoint {
                x: 0.5,
                rgb: [1.0; 3],
                opacity: 0.8,
            },
            ControlPoint {
                x: 0.5,
                rgb: [1.0; 3],
                opacity: 0.0,
            },
            ControlPoint {
                x: 1.0,
                rgb: [1.0; 3],
                opacity: 0.0,
            },
        ];
        let tf = TransferFunction::new((0.0, 1.0), pts, 1.0).unwrap();
        let t = tf.bake(4097);
        assert_eq!(t.len(), 4097);
        assert!((t[1024][3] - 0.4).abs() < 1e-6);
        assert!((tf.max_opacity_in(0.1, 0.9) - 0.8).abs() < 1e-6);
        assert!((tf.max_opacity_in(0.0, 0.25) - 0.4).abs() < 1e-6);
        assert_eq!(tf.max_opacity_in(0.6, 1.0), 0.0);
        assert_eq!(tf.max_opacity_in(0.7, 0.7), 0.0);
    }

    #[test]
    fn rejects_bad_input() {
        assert!(TransferFunction::new((0.0, 1.0), vec![], 1.0).is_err());
        assert!(TransferFunction::new((1.0, 0.0), gray().points.clone(), 1.0).is_err());
        assert!(TransferFunction::new((0.0, f64::NAN), gray().points.clone(), 1.0).is_err());
        assert!(TransferFunction::new((0.0, 1.0), gray().points.clone(), 0.0).is_err());
    }

    #[test]
    fn a_range_of_no_width_is_a_step_a_few_ulps_above_its_value() {
        let t = TransferFunction::new((3.0, 3.0), gray().points.clone(), 1.0).unwrap();
        for v in [
            3.0,
            3.0 + 4.0 * f64::from(f32::EPSILON),
            2.0,
            f64::NEG_INFINITY,
        ] {
            assert_eq!(t.normalize(v), 0.0, "{v}");
        }
        for v in [3.0001, 4.0, f64::INFINITY] {
            assert_eq!(t.normalize(v), 1.0, "{v}");
        }
        let t = TransferFunction::new((0.0, 0.0), gray().points.clone(), 1.0).unwrap();
        assert_eq!((t.normalize(0.0), t.normalize(1e-30)), (0.0, 1.0));
    }

    #[test]
    fn degenerate_range_does_not_divide_by_zero() {
        let tf = TransferFunction::new((5.0, 5.0), gray().points.clone(), 1.0).unwrap();
        assert_eq!(tf.sample(5.0)[0], 0.0);
        assert_eq!(tf.sample(6.0)[0], 1.0);
    }
}
