//! `filter.window`: clamp, window/level, rescale, or convert the voxel type of a field.
//!
//! # Algorithm
//! Every mode is one per-voxel affine map with clamping, evaluated in f64, then converted to the
//! output type with rounding to nearest (ties away from zero) and saturation; NaN becomes 0 in
//! integer types and stays NaN in f32:
//! - `Cast`: `y = x` (type conversion only, e.g. f32 → u8 saturates at 0 and 255).
//! - `Clamp { min, max }`: `y = clamp(x, min, max)` (±∞ allowed for a one-sided clamp).
//! - `WindowLevel { window, level, to }`: the window `[level − window/2, level + window/2]` is
//!   mapped linearly onto the output range `to` and values outside it saturate (the plain linear
//!   VOI window; DICOM's PS3.3 C.11.2.1.2 formula differs from it by half a grey level).
//! - `Rescale { from, to }`: `from` (the field's finite value range, or an explicit range whose
//!   outside saturates) is mapped linearly onto `to`. A constant field maps to the lower end of
//!   `to`. A reversed `to` inverts.
//!
//! `OutputRange::TypeRange` is the full range of the output type (u8 0..255, u16 0..65535,
//! i16 −32768..32767) and 0..1 for f32. Parallel over chunks; deterministic.

use serde::{Deserialize, Serialize};
use voxflow::data::{ScalarField, Voxel, VoxelType};
use voxflow::with_voxels;

use super::{build_voxels, invalid, make_field, FilterError, OutputType};

/// Input interval of a rescale.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub enum InputRange {
    /// The field's finite value range (min, max).
    #[default]
    Data,
    /// An explicit `(low, high)`; values outside saturate.
    Range(f64, f64),
}

/// Output interval of a window or rescale.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub enum OutputRange {
    /// The output type's full range (0..1 for f32).
    #[default]
    TypeRange,
    /// An explicit `(at_low, at_high)`; may be reversed to invert.
    Range(f64, f64),
}

/// What the window filter does to each value.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub enum WindowMode {
    /// Convert to the output type only (round + saturate).
    #[default]
    Cast,
    /// Clamp to `[min, max]`.
    Clamp { min: f64, max: f64 },
    /// Map `[level − window/2, level + window/2]` onto `to`, saturating outside.
    WindowLevel {
        window: f64,
        level: f64,
        to: OutputRange,
    },
    /// Map `from` onto `to`.
    Rescale { from: InputRange, to: OutputRange },
}

/// Params of `filter.window`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindowParams {
    pub mode: WindowMode,
    /// Output voxel type (default: the input's).
    pub output_type: OutputType,
}

impl Default for WindowParams {
    fn default() -> Self {
        WindowParams {
            mode: WindowMode::Cast,
            output_type: OutputType::SameAsInput,
        }
    }
}

/// `y = c + (clamp(x, lo, hi) − a)·num / den`. Multiplying before dividing keeps exact
/// mid-points exact (W 400/L 40: 40 HU → 200·255/400 = 127.5 → 128, where `200·0.6375`
/// would give 127.4999…).
#[derive(Clone, Copy, Debug)]
struct Affine {
    lo: f64,
    hi: f64,
    a: f64,
    c: f64,
    num: f64,
    den: f64,
}

impl Affine {
    #[inline(always)]
    fn apply(&self, x: f64) -> f64 {
        // `max`/`min` would turn NaN into a bound; keep NaN as NaN.
        let x = if x < self.lo {
            self.lo
        } else if x > self.hi {
            self.hi
        } else {
            x
        };
        self.c + (x - self.a) * self.num / self.den
    }
}

fn type_range(t: VoxelType) -> (f64, f64) {
    match t {
        VoxelType::U8 => (0.0, u8::MAX as f64),
        VoxelType::U16 => (0.0, u16::MAX as f64),
        VoxelType::I16 => (i16::MIN as f64, i16::MAX as f64),
        VoxelType::F32 => (0.0, 1.0),
    }
}

fn out_range(to: OutputRange, t: VoxelType) -> Result<(f64, f64), FilterError> {
    match to {
        OutputRange::TypeRange => Ok(type_range(t)),
        OutputRange::Range(c, d) if c.is_finite() && d.is_finite() => Ok((c, d)),
        OutputRange::Range(c, d) => Err(invalid(
            "to",
            format!("output range must be finite, got ({c}, {d})"),
        )),
    }
}

/// Maps `[a, b]` onto `[c, d]`, clamping to `[a, b]` first.
fn linear(a: f64, b: f64, c: f64, d: f64) -> Affine {
    if b > a {
        Affine {
            lo: a,
            hi: b,
            a,
            c,
            num: d - c,
            den: b - a,
        }
    } else {
        Affine {
            lo: a,
            hi: b,
            a,
            c,
            num: 0.0,
            den: 1.0,
        }
    }
}

fn plan(field: &ScalarField, mode: &WindowMode, out: VoxelType) -> Result<Affine, FilterError> {
    let identity = Affine {
        lo: f64::NEG_INFINITY,
        hi: f64::INFINITY,
        a: 0.0,
        c: 0.0,
        num: 1.0,
        den: 1.0,
    };
    Ok(match *mode {
        WindowMode::Cast => identity,
        WindowMode::Clamp { min, max } => {
            if min.is_nan() || max.is_nan() || min > max {
                return Err(invalid(
                    "mode",
                    format!("Clamp needs min ≤ max (numbers), got min {min}, max {max}"),
                ));
            }
            Affine {
                lo: min,
                hi: max,
                ..identity
            }
        }
        WindowMode::WindowLevel { window, level, to } => {
            if !(window.is_finite() && window > 0.0 && level.is_finite()) {
                return Err(invalid(
                    "mode",
                    format!("WindowLevel needs a finite window > 0 and a finite level, got window {window}, level {level}"),
                ));
            }
            let (c, d) = out_range(to, out)?;
            linear(level - 0.5 * window, level + 0.5 * window, c, d)
        }
        WindowMode::Rescale { from, to } => {
            let (a, b) = match from {
                InputRange::Data => field.value_range(),
                InputRange::Range(a, b) => {
                    if !(a.is_finite() && b.is_finite() && a < b) {
                        return Err(invalid(
                            "mode",
                            format!(
                                "Rescale needs a finite input range low < high, got ({a}, {b})"
                            ),
                        ));
                    }
                    (a, b)
                }
            };
            let (c, d) = out_range(to, out)?;
            linear(a, b, c, d)
        }
    })
}

/// Applies `params.mode` to every voxel and converts to `params.output_type`.
pub fn window(field: &ScalarField, params: &WindowParams) -> Result<ScalarField, FilterError> {
    let out = params.output_type.resolve(field.voxel_type());
    let map = plan(field, &params.mode, out)?;
    fn run<T: Voxel>(
        v: &[T],
        out: VoxelType,
        map: Affine,
    ) -> Result<voxflow::data::Voxels, FilterError> {
        build_voxels(v.len(), out, |i| map.apply(v[i].to_f64()))
    }
    let voxels = with_voxels!(field.voxels(), v => run(v, out, map))?;
    make_field(field, field.dims(), field.spacing(), field.origin(), voxels)
}

#[cfg(test)]
mod tests {
    use super::super::testutil::*;
    use super::*;
    use voxflow::data::Voxels;

    fn line(v: Voxels) -> ScalarField {
        let n = v.len();
        ScalarField::new([n, 1, 1], [1.0; 3], [0.0; 3], v).unwrap()
    }
    fn wp(mode: WindowMode, output_type: OutputType) -> WindowParams {
        WindowParams { mode, output_type }
    }

    #[test]
    fn cast_saturates_to_u8_and_i16() {
        let f = line(Voxels::I16(vec![-1000, -1, 0, 100, 255, 256, 30000]));
        let out = window(&f, &wp(WindowMode::Cast, OutputType::U8)).unwrap();
        assert_eq!(out.voxels(), &Voxels::U8(vec![0, 0, 0, 100, 255, 255, 255]));
        let g = line(Voxels::F32(vec![
            1e6,
            -1e6,
            12.5,
            -12.5,
            0.49,
            f32::NAN,
            f32::INFINITY,
        ]));
        let out = window(&g, &wp(WindowMode::Cast, OutputType::I16)).unwrap();
        assert_eq!(
            out.voxels(),
            &Voxels::I16(vec![32767, -32768, 13, -13, 0, 0, 32767])
        );
        let u = line(Voxels::U16(vec![0, 40000, 65535]));
        let out = window(&u, &wp(WindowMode::Cast, OutputType::I16)).unwrap();
        assert_eq!(out.voxels(), &Voxels::I16(vec![0, 32767, 32767]));
    }

    #[test]
    fn window_level_maps_a_ct_window_to_u8() {
        // W 400 / L 40: [−160, 240] → [0, 255].
        let f = line(Voxels::I16(vec![-1000, -160, 40, 240, 3000, 0]));
        let mode = WindowMode::WindowLevel {
            window: 400.0,
            level: 40.0,
            to: OutputRange::TypeRange,
        };
        let out = window(&f, &wp(mode, OutputType::U8)).unwrap();
        // 0 HU → (160/400)·255 = 102.
        assert_eq!(out.voxels(), &Voxels::U8(vec![0, 0, 128, 255, 255, 102]));
        // To f32 the type range is 0..1.
        let out = window(&f, &wp(mode, OutputType::F32)).unwrap();
        assert_eq!(values(&out), vec![0.0, 0.0, 0.5, 1.0, 1.0, 0.4f32 as f64]);
    }

    #[test]
    fn rescale_from_data_and_explicit_ranges() {
        let f = line(Voxels::U16(vec![100, 300, 500]));
        let to_u8 = WindowMode::Rescale {
            from: InputRange::Data,
            to: OutputRange::TypeRange,
        };
        assert_eq!(
            window(&f, &wp(to_u8, OutputType::U8)).unwrap().voxels(),
            &Voxels::U8(vec![0, 128, 255])
        );
        let inv = WindowMode::Rescale {
            from: InputRange::Range(100.0, 300.0),
            to: OutputRange::Range(10.0, -10.0),
        };
        assert_eq!(
            values(&window(&f, &wp(inv, OutputType::F32)).unwrap()),
            vec![10.0, -10.0, -10.0]
        );
        // A constant field maps to the low end, without dividing by zero.
        let c = line(Voxels::U8(vec![7, 7]));
        assert_eq!(
            values(&window(&c, &wp(to_u8, OutputType::F32)).unwrap()),
            vec![0.0, 0.0]
        );
        // Clamp keeps the type by default.
        let cl = WindowParams {
            mode: WindowMode::Clamp {
                min: 200.0,
                max: f64::INFINITY,
            },
            ..Default::default()
        };
        assert_eq!(
            window(&f, &cl).unwrap().voxels(),
            &Voxels::U16(vec![200, 300, 500])
        );
    }

    #[test]
    fn matches_reference_on_random_data() {
        let f = random_f32([9, 6, 5], [1.0; 3], [0.0; 3], 51);
        let (lo, hi) = f.value_range();
        type Reference = Box<dyn Fn(f64) -> f64>;
        let cases: Vec<(WindowMode, Reference)> = vec![
            (
                WindowMode::Clamp {
                    min: -20.0,
                    max: 35.0,
                },
                Box::new(|x: f64| x.clamp(-20.0, 35.0)),
            ),
            (
                WindowMode::WindowLevel {
                    window: 50.0,
                    level: 10.0,
                    to: OutputRange::Range(-1.0, 1.0),
                },
                Box::new(|x: f64| -1.0 + 2.0 * ((x.clamp(-15.0, 35.0) + 15.0) / 50.0)),
            ),
            (
                WindowMode::Rescale {
                    from: InputRange::Data,
                    to: OutputRange::Range(0.0, 1000.0),
                },
                Box::new(move |x: f64| 1000.0 * (x - lo) / (hi - lo)),
            ),
        ];
        for (mode, reference) in cases {
            for ot in [OutputType::F32, OutputType::I16] {
                let out = window(&f, &wp(mode, ot)).unwrap();
                for (v, x) in values(&out).iter().zip(values(&f)) {
                    // Tolerance: f32 rounding, or half a grey level for i16 (plus round-off).
                    let r = reference(x);
                    // The shared reference (bench) agrees with the hand-written formulas.
                    let shared = super::super::reference::window_value(
                        &mode,
                        (lo, hi),
                        ot.resolve(f.voxel_type()),
                        x,
                    );
                    assert!((shared - r).abs() <= 1e-9 * r.abs().max(1.0), "{mode:?}");
                    let tol = if ot == OutputType::I16 {
                        0.5 + 1e-9
                    } else {
                        1e-6 * r.abs().max(1.0)
                    };
                    assert!((*v - r).abs() <= tol, "{mode:?} {ot:?} x={x}: {v} vs {r}");
                }
            }
        }
    }

    #[test]
    fn bad_params_are_errors() {
        let f = random_u16([4, 3, 2], 52);
        for mode in [
            WindowMode::Clamp { min: 5.0, max: 1.0 },
            WindowMode::Clamp {
                min: f64::NAN,
                max: 1.0,
            },
            WindowMode::WindowLevel {
                window: 0.0,
                level: 1.0,
                to: OutputRange::TypeRange,
            },
            WindowMode::WindowLevel {
                window: -3.0,
                level: 1.0,
                to: OutputRange::TypeRange,
            },
            WindowMode::WindowLevel {
                window: 3.0,
                level: f64::NAN,
                to: OutputRange::TypeRange,
            },
            WindowMode::Rescale {
                from: InputRange::Range(3.0, 3.0),
                to: OutputRange::TypeRange,
            },
            WindowMode::Rescale {
                from: InputRange::Data,
                to: OutputRange::Range(0.0, f64::INFINITY),
            },
        ] {
            let e = window(&f, &wp(mode, OutputType::U8)).unwrap_err();
            assert!(matches!(e, FilterError::InvalidParam { .. }), "{mode:?}");
        }
    }

    #[test]
    fn thread_count_does_not_change_output() {
        let f = random_u16([50, 40, 30], 53);
        let mode = WindowMode::Rescale {
            from: InputRange::Data,
            to: OutputRange::TypeRange,
        };
        assert_thread_invariant(|| window(&f, &wp(mode, OutputType::U8)).unwrap());
    }

    #[test]
    fn params_round_trip_through_ron() {
        let p = wp(
            WindowMode::WindowLevel {
                window: 400.0,
                level: 40.0,
                to: OutputRange::Range(0.0, 255.0),
            },
            OutputType::U8,
        );
        assert_eq!(
            ron::from_str::<WindowParams>(&ron::to_string(&p).unwrap()).unwrap(),
            p
        );
        let q: WindowParams =
            ron::from_str("(mode: Rescale(from: Data, to: TypeRange), output_type: U8)").unwrap();
        assert_eq!(
            q.mode,
            WindowMode::Rescale {
                from: InputRange::Data,
                to: OutputRange::TypeRange
            }
        );
        assert!(ron::from_str::<WindowParams>("(mod: Cast)").is_err());
    }
}
