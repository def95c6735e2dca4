//! Named colour maps, as control points a transfer function (and its editor) can hold.
//!
//! - `viridis`, `magma`: matplotlib's maps (van der Walt, Smith & Firing), sampled from the
//!   `colorous` crate's 256-entry tables. colorous evaluates a B-spline through its 8-bit
//!   table and truncates it to u8, so its samples read low, by 0.19–0.31 of a step on average
//!   against matplotlib's float table (by channel, at the 256 table points). A quarter step
//!   added takes the bias out: every channel's mean error is under 0.07/255, and the largest
//!   0.72/255. Half a step, as added before review 33, had biased every channel high, by up to
//!   0.31/255 on average and 0.97/255 at worst. The stops below add at most their own 1/255:
//!   against matplotlib, viridis's are then within 1.2/255 and magma's within 0.9/255 (measured
//!   with matplotlib 3.11).
//! - `cool_warm`: K. Moreland, "Diverging Color Maps for Scientific Visualization" (ISVC
//!   2009): the interpolation in his Msh space (polar CIELAB) between blue (0.230, 0.299,
//!   0.754) and red (0.706, 0.016, 0.150) through an unsaturated white, written here (no crate
//!   has it).
//! - `hot` (matplotlib's, piecewise linear per channel) and `gray` are exact as stops.
//!
//! A preset is sampled at 256 points and cut to the fewest stops whose linear interpolation
//! stays within [`STOP_TOLERANCE`] of the samples (viridis 21, magma 23, cool_warm 18): few enough to
//! edit by hand in the transfer-function editor, close enough that the 256-entry LUT shows
//! the map itself. (Ten evenly spread stops had put magma up to 43/255 off, with its 0.9
//! stop missing, and viridis 13/255 near the top.)

/// Named colour maps (perceptually uniform ones from matplotlib, Moreland's cool–warm).
pub const PRESETS: &[&str] = &["gray", "viridis", "magma", "cool_warm", "hot"];

/// Largest distance (per channel, 0–1) between a preset's stops, interpolated linearly, and
/// the map they stand for, at its 256 samples.
pub const STOP_TOLERANCE: f64 = 1.0 / 255.0;

/// Colour stops of a preset, `(x, rgb)`, or `None` for an unknown name.
pub fn preset_stops(name: &str) -> Option<Vec<(f64, [f32; 3])>> {
    let gradient = |g: colorous::Gradient| {
        move |t: f64| {
            let c = g.eval_continuous(t);
            [c.r, c.g, c.b].map(|v| ((f64::from(v) + 0.25) / 255.0).min(1.0))
        }
    };
    Some(match name {
        "gray" | "grey" => vec![(0.0, [0.0; 3]), (1.0, [1.0; 3])],
        "viridis" => fitted(gradient(colorous::VIRIDIS)),
        "magma" => fitted(gradient(colorous::MAGMA)),
        "cool_warm" | "coolwarm" => fitted(cool_warm),
        "hot" => vec![
            (0.0, [0.0416, 0.0, 0.0]),
            (0.365079, [1.0, 0.0, 0.0]),
            (0.746032, [1.0, 1.0, 0.0]),
            (1.0, [1.0, 1.0, 1.0]),
        ],
        _ => return None,
    })
}

/// `f` sampled at 256 points, cut to the stops [`fit_stops`] keeps.
fn fitted(f: impl Fn(f64) -> [f64; 3]) -> Vec<(f64, [f32; 3])> {
    let n = 256;
    let samples: Vec<[f64; 3]> = (0..n).map(|i| f(i as f64 / (n - 1) as f64)).collect();
    fit_stops(&samples, STOP_TOLERANCE)
        .into_iter()
        .map(|i| {
            (
                i as f64 / (n - 1) as f64,
                samples[i].map(|v| v.clamp(0.0, 1.0) as f32),
            )
        })
        .collect()
}

/// Indices of the samples to keep as stops (first and last included) so that linear
/// interpolation between them is within `tol` of every sample, per channel: each stop is
/// placed as far along as the segment from the previous one stays within `tol` (greedy).
pub fn fit_stops(samples: &[[f64; 3]], tol: f64) -> Vec<usize> {
    let n = samples.len();
    let mut stops = vec![0];
    let fits = |i: usize, k: usize| {
        (i + 1..k).all(|m| {
            let t = (m - i) as f64 / (k - i) as f64;
            (0..3).all(|c| {
                let lin = samples[i][c] + (samples[k][c] - samples[i][c]) * t;
                (lin - samples[m][c]).abs() <= tol
            })
        })
    };
    let mut i = 0;
    while i + 1 < n {
        let mut k = i + 1;
        while k + 1 < n && fits(i, k + 1) {
            k += 1;
        }
        stops.push(k);
        i = k;
    }
    stops
}

/// Moreland's cool–warm map at `t ∈ [0, 1]` (sRGB, 0–1).
pub fn cool_warm(t: f64) -> [f64; 3] {
    const BLUE: [f64; 3] = [0.230, 0.299, 0.754];
    const RED: [f64; 3] = [0.706, 0.016, 0.150];
    let (mut a, mut b) = (msh(BLUE), msh(RED));
    let mut t = t.clamp(0.0, 1.0);
    // Saturated ends with hues more than 60° apart pass through white, M = max(M₁, M₂, 88).
    let far = (a[2] - b[2])
        .abs()
        .min(std::f64::consts::TAU - (a[2] - b[2]).abs());
    if a[1] > 0.05 && b[1] > 0.05 && far > std::f64::consts::FRAC_PI_3 {
        let white = [a[0].max(b[0]).max(88.0), 0.0, 0.0];
        if t < 0.5 {
            b = white;
            t *= 2.0;
        } else {
            a = white;
            t = 2.0 * t - 1.0;
        }
    }
    // Towards an unsaturated colour the hue spins, so the ramp stays perceptually even.
    if a[1] < 0.05 && b[1] > 0.05 {
        a[2] = adjust_hue(b, a[0]);
    } else if b[1] < 0.05 && a[1] > 0.05 {
        b[2] = adjust_hue(a, b[0]);
    }
    let m = [0, 1, 2].map(|c| (1.0 - t) * a[c] + t * b[c]);
    lab_to_srgb([
        m[0] * m[1].cos(),
        m[0] * m[1].sin() * m[2].cos(),
        m[0] * m[1].sin() * m[2].sin(),
    ])
}

fn adjust_hue(saturated: [f64; 3], m_unsat: f64) -> f64 {
    let [m, s, h] = saturated;
    if m >= m_unsat {
        return h;
    }
    let spin = s * (m_unsat * m_unsat - m * m).sqrt() / (m * s.sin());
    if h > -std::f64::consts::FRAC_PI_3 {
        h + spin
    } else {
        h - spin
    }
}

/// D65 white in XYZ.
const WHITE: [f64; 3] = [0.95047, 1.0, 1.08883];

fn msh(rgb: [f64; 3]) -> [f64; 3] {
    let [l, a, b] = srgb_to_lab(rgb);
    let m = (l * l + a * a + b * b).sqrt();
    [m, (l / m).acos(), b.atan2(a)]
}

fn srgb_to_lab(rgb: [f64; 3]) -> [f64; 3] {
    let lin = rgb.map(|c| {
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    });
    let xyz = [
        0.4124564 * lin[0] + 0.3575761 * lin[1] + 0.1804375 * lin[2],
        0.2126729 * lin[0] + 0.7151522 * lin[1] + 0.0721750 * lin[2],
        0.0193339 * lin[0] + 0.1191920 * lin[1] + 0.9503041 * lin[2],
    ];
    let f = |t: f64| {
        if t > 0.008856 {
            t.cbrt()
        } else {
            7.787 * t + 16.0 / 116.0
        }
    };
    let [fx, fy, fz] = [0, 1, 2].map(|c| f(xyz[c] / WHITE[c]));
    [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
}

fn lab_to_srgb([l, a, b]: [f64; 3]) -> [f64; 3] {
    let fy = (l + 16.0) / 116.0;
    let finv = |f: f64| {
        if f.powi(3) > 0.008856 {
            f.powi(3)
        } else {
            (f - 16.0 / 116.0) / 7.787
        }
    };
    let xyz = [fy + a / 500.0, fy, fy - b / 200.0]
        .iter()
        .zip(WHITE)
        .map(|(&f, w)| finv(f) * w)
        .collect::<Vec<_>>();
    let lin = [
        3.2404542 * xyz[0] - 1.5371385 * xyz[1] - 0.4985314 * xyz[2],
        -0.9692660 * xyz[0] + 1.8760108 * xyz[1] + 0.0415560 * xyz[2],
        0.0556434 * xyz[0] - 0.2040259 * xyz[1] + 1.0572252 * xyz[2],
    ];
    lin.map(|c| {
        let s = if c <= 0.0031308 {
            12.92 * c
        } else {
            1.055 * c.powf(1.0 / 2.4) - 0.055
        };
        s.clamp(0.0, 1.0)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stops, interpolated linearly as the LUT does, at `t`.
    fn at(stops: &[(f64, [f32; 3])], t: f64) -> [f64; 3] {
        let k = stops
            .iter()
            .position(|s| s.0 >= t)
            .unwrap_or(stops.len() - 1)
            .max(1);
        let ((x0, c0), (x1, c1)) = (stops[k - 1], stops[k]);
        let f = ((t - x0) / (x1 - x0)).clamp(0.0, 1.0);
        [0, 1, 2].map(|c| f64::from(c0[c]) + (f64::from(c1[c]) - f64::from(c0[c])) * f)
    }

    fn max_diff(a: [f64; 3], b: [f64; 3]) -> f64 {
        (0..3).map(|c| (a[c] - b[c]).abs()).fold(0.0, f64::max)
    }

    #[test]
    fn presets_exist_and_are_sorted() {
        for p in PRESETS {
            let s = preset_stops(p).unwrap();
            assert!(s.windows(2).all(|w| w[0].0 < w[1].0), "{p}");
            assert_eq!(s[0].0, 0.0);
            assert_eq!(s[s.len() - 1].0, 1.0);
            eprintln!("{p}: {} stops", s.len());
            assert!(s.len() <= 24, "{p}: {} stops", s.len());
        }
        assert!(preset_stops("jet").is_none());
    }

    /// matplotlib 3.10's tables (`cm(i)`, entry i of 256 at t = i/255): the stops must stay
    /// within 1.25/255 (1/255 for the stops, colorous's samples within 0.72/255 of
    /// matplotlib's), and be unbiased: the mean signed error over these 48 channel values
    /// under 0.15/255 (review 33: half a step added to colorous's truncated samples read
    /// high, +0.19 to +0.31/255 by channel). The old 10-stop magma was 42/255 off at entry 230.
    #[test]
    fn matplotlib_maps_match_its_tables() {
        let viridis = [
            (0, [0.267004, 0.004874, 0.329415]),
            (26, [0.28229, 0.145912, 0.46151]),
            (64, [0.229739, 0.322361, 0.545706]),
            (128, [0.127568, 0.566949, 0.550556]),
            (191, [0.360741, 0.785964, 0.387814]),
            (230, [0.741388, 0.873449, 0.149561]),
            (242, [0.866013, 0.889868, 0.095953]),
            (255, [0.993248, 0.906157, 0.143936]),
        ];
        let magma = [
            (0, [0.001462, 0.000466, 0.013866]),
            (26, [0.083446, 0.056225, 0.220755]),
            (64, [0.316654, 0.07169, 0.48538]),
            (128, [0.716387, 0.214982, 0.47529]),
            (191, [0.985693, 0.528148, 0.379371]),
            (230, [0.99568, 0.812706, 0.572645]),
            (242, [0.991688, 0.898627, 0.654202]),
            (255, [0.987053, 0.991438, 0.749504]),
        ];
        let mut signed = Vec::new();
        for (name, table) in [("viridis", viridis), ("magma", magma)] {
            let s = preset_stops(name).unwrap();
            for (i, want) in table {
                let got = at(&s, i as f64 / 255.0);
                let d = max_diff(got, want);
                assert!(
                    d <= 1.25 / 255.0,
                    "{name} at {i}/255: {:.2}/255 off",
                    d * 255.0
                );
                signed.extend((0..3).map(|c| got[c] - want[c]));
            }
        }
        let bias = signed.iter().sum::<f64>() / signed.len() as f64;
        assert!(bias.abs() < 0.15 / 255.0, "bias {:.3}/255", bias * 255.0);
    }

    /// Moreland's published table (the paper's, to 3 decimals) at eighths.
    #[test]
    fn cool_warm_is_morelands_table() {
        let table = [
            [0.230, 0.299, 0.754],
            [0.384, 0.510, 0.917],
            [0.553, 0.690, 0.996],
            [0.722, 0.816, 0.976],
            [0.865, 0.865, 0.865],
            [0.961, 0.769, 0.678],
            [0.958, 0.604, 0.482],
            [0.871, 0.376, 0.302],
            [0.706, 0.016, 0.150],
        ];
        for (k, want) in table.iter().enumerate() {
            let t = k as f64 / 8.0;
            let d = max_diff(cool_warm(t), *want);
            assert!(
                d < 0.003,
                "cool_warm({t}) = {:?}, table {want:?}",
                cool_warm(t)
            );
            let d = max_diff(at(&preset_stops("cool_warm").unwrap(), t), *want);
            assert!(d < 0.003 + STOP_TOLERANCE, "stops at {t}: {d}");
        }
    }

    #[test]
    fn fitted_stops_are_within_the_tolerance_of_every_sample() {
        let f = |t: f64| [t * t, (6.0 * t).sin() * 0.5 + 0.5, 1.0 - t];
        let samples: Vec<[f64; 3]> = (0..256).map(|i| f(i as f64 / 255.0)).collect();
        for tol in [0.5 / 255.0, 1.0 / 255.0, 0.02] {
            let keep = fit_stops(&samples, tol);
            assert_eq!((keep[0], *keep.last().unwrap()), (0, 255));
            for w in keep.windows(2) {
                for m in w[0]..=w[1] {
                    let t = (m - w[0]) as f64 / (w[1] - w[0]) as f64;
                    let (a, b, v) = (samples[w[0]], samples[w[1]], samples[m]);
                    for ((a, b), v) in a.iter().zip(b).zip(v) {
                        assert!((a + (b - a) * t - v).abs() <= tol + 1e-12);
                    }
                }
            }
        }
        // A straight line needs its two ends only.
        let line: Vec<[f64; 3]> = (0..256).map(|i| [i as f64 / 255.0; 3]).collect();
        assert_eq!(fit_stops(&line, 1e-9), vec![0, 255]);
    }
}
