//! NIfTI-1 writer (`io.save_field` with a `.nii` or `.nii.gz` path).
//!
//! Reference: `nifti1.h` (<https://nifti.nimh.nih.gov/pub/dist/src/niftilib/nifti1.h>) and
//! `nifti_mat44_to_quatern` of nifti1_io.c for the quaternion.
//!
//! - One 348-byte little-endian header, 4 zero extension bytes, then the samples at
//!   `vox_offset` 352, in the field's own type (uint8 → 2, int16 → 4, uint16 → 512,
//!   float32 → 16) and x-fastest order; `scl_slope` 1, `scl_inter` 0.
//! - Orientation: the field's `origin + D·diag(spacing)` as the sform and, when D is
//!   orthonormal, the same as a qform: D's proper rotation as a quaternion,
//!   `qfac = pixdim[0] = -1` when D is a reflection. A sheared D has no qform (code 0).
//!   World coordinates are written as the field holds them: RAS+, voxflow's world frame, which
//!   is NIfTI's (the readers convert DICOM, MetaImage and LPS NRRD files to it).
//!   Both codes are the frame the field's file named (a NIfTI's sform/qform code: scanner 1,
//!   aligned 2, Talairach 3, MNI 4, template 5; a DICOM series: scanner), else 2 (aligned).
//! - Units: `xyzt_units` is the field's length unit (m 1, mm 2, µm 3; spacing and origin as
//!   the field holds them), 0 (unknown) when no file stated one: never a claimed mm. Units
//!   NIfTI cannot name are scaled: cm and inch to mm, nm to µm.
//! - Header numbers are f32 (NIfTI-1): geometry survives to f32 precision; samples are exact.
//! - Dims are 16-bit in NIfTI-1: a side over 32767 is refused (use NRRD).
//! - Atomic like the NRRD writer: temp file, sync, rename (stale temp files swept first).

use super::error::IoError;
use crate::data::{det3, LengthUnit, ScalarField, VoxelType};
use std::io::Write;
use std::path::Path;

/// NIfTI datatype code and bits per voxel of a voxel type.
pub fn nifti_type(t: VoxelType) -> (i16, i16) {
    match t {
        VoxelType::U8 => (2, 8),
        VoxelType::I16 => (4, 16),
        VoxelType::U16 => (512, 16),
        VoxelType::F32 => (16, 32),
    }
}

/// Whether `d` is orthonormal to within f32 round-off.
pub(crate) fn orthonormal(d: &[[f64; 3]; 3]) -> bool {
    (0..3).all(|a| {
        (0..3).all(|b| {
            let dot: f64 = (0..3).map(|r| d[r][a] * d[r][b]).sum();
            (dot - if a == b { 1.0 } else { 0.0 }).abs() < 1e-6
        })
    })
}

/// `(qfac, [b, c, d])` of an orthonormal `d` (nifti_mat44_to_quatern).
pub fn quaternion(d: &[[f64; 3]; 3]) -> (f64, [f64; 3]) {
    let mut r = *d;
    let qfac = if det3(&r) < 0.0 { -1.0 } else { 1.0 };
    for row in r.iter_mut() {
        row[2] *= qfac;
    }
    let (r11, r12, r13) = (r[0][0], r[0][1], r[0][2]);
    let (r21, r22, r23) = (r[1][0], r[1][1], r[1][2]);
    let (r31, r32, r33) = (r[2][0], r[2][1], r[2][2]);
    let t = r11 + r22 + r33 + 1.0;
    let (a, mut b, mut c, mut dd): (f64, f64, f64, f64);
    if t > 0.5 {
        a = 0.5 * t.sqrt();
        b = 0.25 * (r32 - r23) / a;
        c = 0.25 * (r13 - r31) / a;
        dd = 0.25 * (r21 - r12) / a;
    } else {
        let xd = 1.0 + r11 - (r22 + r33);
        let yd = 1.0 + r22 - (r11 + r33);
        let zd = 1.0 + r33 - (r11 + r22);
        if xd > 1.0 {
            b = 0.5 * xd.sqrt();
            c = 0.25 * (r12 + r21) / b;
            dd = 0.25 * (r13 + r31) / b;
            a = 0.25 * (r32 - r23) / b;
        } else if yd > 1.0 {
            c = 0.5 * yd.sqrt();
            b = 0.25 * (r12 + r21) / c;
            dd = 0.25 * (r23 + r32) / c;
            a = 0.25 * (r13 - r31) / c;
        } else {
            dd = 0.5 * zd.sqrt();
            b = 0.25 * (r13 + r31) / dd;
            c = 0.25 * (r23 + r32) / dd;
            a = 0.25 * (r21 - r12) / dd;
        }
        if a < 0.0 {
            b = -b;
            c = -c;
            dd = -dd;
        }
    }
    (qfac, [b, c, dd])
}

/// The 352 bytes (header + empty extension flag) written before the samples.
pub fn nifti1_header(field: &ScalarField) -> Result<Vec<u8>, String> {
    let dims = field.dims();
    if let Some(&d) = dims.iter().find(|&&d| d > i16::MAX as usize) {
        return Err(format!(
            "dims {dims:?}: NIfTI-1 holds at most 32767 voxels per side, found {d} (write NRRD)"
        ));
    }
    let (code, bits) = nifti_type(field.voxel_type());
    let world = field.world_meta();
    // NIfTI names m, mm and µm only: cm and inch are written in mm, nm in µm (scaled).
    let (unit_code, scale) = match world.unit {
        None => (0u8, 1.0),
        Some(u) => match u.nifti_code() {
            Some(c) => (c, 1.0),
            None if u == LengthUnit::Nanometer => (3, 1e-3),
            None => (2, u.meters() / LengthUnit::Millimeter.meters()),
        },
    };
    let s = field.spacing().map(|v| v * scale);
    let o = field.origin().map(|v| v * scale);
    let d = field.direction();
    // The frame the field's file named (scanner, MNI …), else "aligned" (2).
    let xform = world.space.map_or(2, |w| w.nifti_code());
    let mut h = vec![0u8; 352];
    let i16_at =
        |h: &mut Vec<u8>, at: usize, v: i16| h[at..at + 2].copy_from_slice(&v.to_le_bytes());
    let f32_at = |h: &mut Vec<u8>, at: usize, v: f64| {
        h[at..at + 4].copy_from_slice(&(v as f32).to_le_bytes())
    };
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    h[38] = b'r';
    let dim = [
        3,
        dims[0] as i16,
        dims[1] as i16,
        dims[2] as i16,
        1,
        1,
        1,
        1,
    ];
    for (i, v) in dim.iter().enumerate() {
        i16_at(&mut h, 40 + 2 * i, *v);
    }
    i16_at(&mut h, 70, code);
    i16_at(&mut h, 72, bits);
    let ortho = orthonormal(&d);
    let (qfac, q) = if ortho {
        quaternion(&d)
    } else {
        (1.0, [0.0; 3])
    };
    let pixdim = [qfac, s[0], s[1], s[2], 1.0, 1.0, 1.0, 1.0];
    for (i, v) in pixdim.iter().enumerate() {
        f32_at(&mut h, 76 + 4 * i, *v);
    }
    f32_at(&mut h, 108, 352.0);
    f32_at(&mut h, 112, 1.0);
    f32_at(&mut h, 116, 0.0);
    h[123] = unit_code; // xyzt_units: spatial unit (0 unknown, 1 m, 2 mm, 3 µm), no time unit
    let desc = b"voxflow";
    h[148..148 + desc.len()].copy_from_slice(desc);
    i16_at(&mut h, 252, if ortho { xform } else { 0 });
    i16_at(&mut h, 254, xform);
    for (i, v) in q.iter().enumerate() {
        f32_at(&mut h, 256 + 4 * i, *v);
    }
    for (i, v) in o.iter().enumerate() {
        f32_at(&mut h, 268 + 4 * i, *v);
    }
    for r in 0..3 {
        for c in 0..3 {
            f32_at(&mut h, 280 + 16 * r + 4 * c, d[r][c] * s[c]);
        }
        f32_at(&mut h, 280 + 16 * r + 12, o[r]);
    }
    h[344..348].copy_from_slice(b"n+1\0");
    Ok(h)
}

/// Writes `field` as NIfTI-1 at `path` (gzip-compressed when `gzip`), atomically.
pub fn save_nifti(field: &ScalarField, path: &Path, gzip: bool) -> Result<(), IoError> {
    let head = nifti1_header(field).map_err(|m| IoError::invalid(path, m))?;
    // `.NAME.tmpPID` beside the target; stale ones of killed runs are swept first.
    // A symlink is written through, and an existing file keeps its mode (util::write_atomic).
    let target = crate::util::resolve_write_target(path);
    // A read-only file is refused before the volume is written out.
    crate::util::refuse_read_only(&target).map_err(|e| IoError::os(path, e))?;
    let tmp = crate::util::atomic_temp_path(&target).map_err(|e| IoError::os(path, e))?;
    let res = write_to(field, &head, &tmp, gzip)
        .and_then(|_| crate::util::replace_with(&tmp, &target).map_err(|e| IoError::os(path, e)));
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res
}

fn write_to(field: &ScalarField, head: &[u8], tmp: &Path, gzip: bool) -> Result<(), IoError> {
    let err = |e| IoError::os(tmp, e);
    let file = std::fs::File::create(tmp).map_err(err)?;
    let w = std::io::BufWriter::with_capacity(1 << 20, file);
    let data = field.voxels().as_bytes();
    // The header is little-endian; so must the samples be (storage is native-endian).
    let le: std::borrow::Cow<[u8]> = if cfg!(target_endian = "big") {
        let n = field.voxel_type().size();
        std::borrow::Cow::Owned(
            data.chunks(n)
                .flat_map(|c| c.iter().rev().copied())
                .collect(),
        )
    } else {
        std::borrow::Cow::Borrowed(data)
    };
    let mut w = if gzip {
        let mut e = flate2::write::GzEncoder::new(w, flate2::Compression::new(6));
        e.write_all(head).map_err(err)?;
        e.write_all(&le).map_err(err)?;
        e.finish().map_err(err)?
    } else {
        let mut w = w;
        w.write_all(head).map_err(err)?;
        w.write_all(&le).map_err(err)?;
        w
    };
    w.flush().map_err(err)?;
    let file = w
        .into_inner()
        .map_err(|e| IoError::os(tmp, e.into_error()))?;
    file.sync_all().map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::common::test_file;
    use super::super::formats::{load, LoadOptions};
    use super::*;
    use crate::data::Voxels;
    use std::io::Read;

    fn le16(b: &[u8], at: usize) -> i16 {
        i16::from_le_bytes([b[at], b[at + 1]])
    }
    fn lef(b: &[u8], at: usize) -> f32 {
        f32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
    }

    fn fields() -> Vec<ScalarField> {
        let dims = [3, 2, 2];
        let g =
            |v: Voxels| ScalarField::new(dims, [0.5, 0.75, 2.5], [-90.0, 12.25, 7.5], v).unwrap();
        vec![
            g(Voxels::U8((0..12).map(|i| (i * 21) as u8).collect())),
            g(Voxels::U16((0..12).map(|i| (i * 5000) as u16).collect())),
            g(Voxels::I16(
                (0..12).map(|i| (i * 3000 - 16000) as i16).collect(),
            )),
            g(Voxels::F32(vec![
                f32::NAN,
                f32::INFINITY,
                -0.0,
                f32::MIN_POSITIVE,
                f32::MAX,
                1e-3,
                2.0,
                3.0,
                4.0,
                5.0,
                6.0,
                -7.25,
            ]))
            // LAS-like: x flipped, a reflection (qfac −1).
            .with_direction([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
            // Oblique: 30° about x (cos, sin exact enough for f32 checks below).
            g(Voxels::U8(vec![9; 12])).with_direction({
                let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
                [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
            }),
        ]
    }

    fn read(p: &Path, gz: bool) -> Vec<u8> {
        let b = std::fs::read(p).unwrap();
        if gz {
            let mut v = Vec::new();
            flate2::read::GzDecoder::new(&b[..])
                .read_to_end(&mut v)
                .unwrap();
            v
        } else {
            b
        }
    }

    /// Affine from the quaternion by the nifti1.h formula, written out here independently.
    fn qform_matrix(b: f64, c: f64, d: f64, qfac: f64, s: [f64; 3]) -> [[f64; 3]; 3] {
        let a = (1.0 - (b * b + c * c + d * d)).max(0.0).sqrt();
        let r = [
            [
                a * a + b * b - c * c - d * d,
                2.0 * (b * c - a * d),
                2.0 * (b * d + a * c),
            ],
            [
                2.0 * (b * c + a * d),
                a * a + c * c - b * b - d * d,
                2.0 * (c * d - a * b),
            ],
            [
                2.0 * (b * d - a * c),
                2.0 * (c * d + a * b),
                a * a + d * d - c * c - b * b,
            ],
        ];
        let sc = [s[0], s[1], s[2] * qfac];
        [0, 1, 2].map(|row| [0, 1, 2].map(|col| r[row][col] * sc[col]))
    }

    #[test]
    fn header_bytes_decode_by_hand() {
        for gz in [false, true] {
            for f in fields() {
                let p = test_file(if gz { "x.nii.gz" } else { "x.nii" }, b"old");
                save_nifti(&f, &p, gz).unwrap();
                let b = read(&p, gz);
                assert_eq!(i32::from_le_bytes([b[0], b[1], b[2], b[3]]), 348);
                assert_eq!(&b[344..348], b"n+1\0");
                let dims: Vec<i16> = (0..4).map(|i| le16(&b, 40 + 2 * i)).collect();
                assert_eq!(dims, [3, 3, 2, 2]);
                let (code, bits) = match f.voxel_type() {
                    VoxelType::U8 => (2, 8),
                    VoxelType::I16 => (4, 16),
                    VoxelType::U16 => (512, 16),
                    VoxelType::F32 => (16, 32),
                };
                assert_eq!((le16(&b, 70), le16(&b, 72)), (code, bits));
                assert_eq!([lef(&b, 80), lef(&b, 84), lef(&b, 88)], [0.5, 0.75, 2.5]);
                assert_eq!(lef(&b, 108), 352.0);
                assert_eq!((le16(&b, 252), le16(&b, 254)), (2, 2));
                // sform rows = origin + D·diag(spacing), computed from the field here.
                let (d, s, o) = (f.direction(), f.spacing(), f.origin());
                for r in 0..3 {
                    for c in 0..3 {
                        assert_eq!(lef(&b, 280 + 16 * r + 4 * c), (d[r][c] * s[c]) as f32);
                    }
                    assert_eq!(lef(&b, 280 + 16 * r + 12), o[r] as f32);
                    assert_eq!(lef(&b, 268 + 4 * r), o[r] as f32);
                }
                // qform: the quaternion decodes to the same matrix.
                let q = [256, 260, 264].map(|at| f64::from(lef(&b, at)));
                let qfac = f64::from(lef(&b, 76));
                assert_eq!(qfac, if det3(&d) < 0.0 { -1.0 } else { 1.0 });
                let m = qform_matrix(q[0], q[1], q[2], qfac, s);
                for r in 0..3 {
                    for c in 0..3 {
                        assert!((m[r][c] - d[r][c] * s[c]).abs() < 1e-6, "{m:?} vs {d:?}");
                    }
                }
                // Samples: little-endian, x fastest, right after the 352 header bytes.
                assert_eq!(&b[352..], f.voxels().as_bytes());
            }
        }
    }

    #[test]
    fn voxflow_reads_it_back_exactly() {
        for gz in [false, true] {
            for f in fields() {
                let p = test_file(if gz { "y.nii.gz" } else { "y.nii" }, b"");
                save_nifti(&f, &p, gz).unwrap();
                let l = load(&p, &LoadOptions::default()).unwrap();
                assert_eq!(l.field.voxel_type(), f.voxel_type());
                assert_eq!(l.field.voxels().as_bytes(), f.voxels().as_bytes());
                assert_eq!(l.field.dims(), f.dims());
                assert_eq!(l.field.spacing(), f.spacing());
                assert_eq!(l.field.origin(), f.origin());
                for r in 0..3 {
                    for c in 0..3 {
                        assert!((l.field.direction()[r][c] - f.direction()[r][c]).abs() < 1e-6);
                    }
                }
                assert!(l.meta.orientation.contains("sform"));
                assert_eq!(std::fs::read_dir(p.parent().unwrap()).unwrap().count(), 1);
            }
        }
    }

    #[test]
    fn sheared_directions_have_no_qform_and_big_dims_are_refused() {
        let f = ScalarField::new([2, 2, 2], [1.0; 3], [0.0; 3], Voxels::U8(vec![0; 8]))
            .unwrap()
            .with_direction([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        let h = nifti1_header(&f).unwrap();
        assert_eq!((le16(&h, 252), le16(&h, 254)), (0, 2));
        let big = ScalarField::new(
            [40000, 1, 1],
            [1.0; 3],
            [0.0; 3],
            Voxels::U8(vec![0; 40000]),
        )
        .unwrap();
        let e = save_nifti(&big, &test_file("b.nii", b""), false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("32767"), "{e}");
    }

    #[test]
    fn units_and_frame_codes_survive_a_save_and_reload() {
        use crate::data::{LengthUnit, WorldMeta, WorldSpace};
        // nibabel's µm file (sform code 4 = MNI, qform 1), tests/data/make_vtk_unit_fixtures.py.
        let src = std::path::PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/nib_micron_mni_i16.nii"
        ));
        let l = load(&src, &LoadOptions::default()).unwrap();
        let w = l.field.world_meta();
        assert_eq!(w.unit, Some(LengthUnit::Micrometer));
        assert_eq!(w.space, Some(WorldSpace::Mni152));
        assert_eq!(l.field.spacing(), [1.5, 2.0, 2.5]);
        for gz in [false, true] {
            let p = test_file(if gz { "u.nii.gz" } else { "u.nii" }, b"");
            save_nifti(&l.field, &p, gz).unwrap();
            let b = read(&p, gz);
            assert_eq!(b[123], 3, "xyzt_units: µm");
            assert_eq!((le16(&b, 252), le16(&b, 254)), (4, 4), "qform, sform: MNI");
            let back = load(&p, &LoadOptions::default()).unwrap();
            assert_eq!(back.field.world_meta(), w);
            assert_eq!(back.meta.unit.as_deref(), Some("µm"));
            assert_eq!(back.field.spacing(), l.field.spacing());
            assert_eq!(back.field.origin(), l.field.origin());
        }
        // NRRD: `space units`, read back as µm with the same numbers.
        let p = test_file("u.nrrd", b"");
        super::super::save_nrrd(&l.field, &p, false).unwrap();
        let text = String::from_utf8_lossy(&std::fs::read(&p).unwrap()).into_owned();
        assert!(
            text.contains("space units: \"um\" \"um\" \"um\"\n"),
            "{text}"
        );
        let back = load(&p, &LoadOptions::default()).unwrap();
        assert_eq!(back.field.world_meta().unit, Some(LengthUnit::Micrometer));
        assert_eq!(back.meta.unit.as_deref(), Some("µm"));
        assert_eq!(back.field.spacing(), l.field.spacing());
        assert_eq!(back.field.origin(), l.field.origin());
        // No stated unit: "unknown" (0), never a claimed mm, and no `space units` line; no
        // stated frame: aligned (2). Metre stays metre; nm (not in NIfTI) becomes µm.
        let f = &fields()[0];
        let h = nifti1_header(f).unwrap();
        assert_eq!((h[123], le16(&h, 252), le16(&h, 254)), (0, 2, 2));
        assert!(!super::super::nrrd_header(f, false).contains("space units"));
        let with = |unit, space| {
            f.clone().with_world_meta(WorldMeta {
                unit: Some(unit),
                space,
            })
        };
        let h = nifti1_header(&with(LengthUnit::Meter, Some(WorldSpace::Scanner))).unwrap();
        assert_eq!((h[123], le16(&h, 252), le16(&h, 254)), (1, 1, 1));
        assert_eq!(lef(&h, 80), 0.5);
        let h = nifti1_header(&with(LengthUnit::Nanometer, None)).unwrap();
        assert_eq!(h[123], 3);
        assert_eq!([lef(&h, 80), lef(&h, 84)], [0.5e-3, 0.75e-3]);
        assert_eq!(lef(&h, 268), (-90.0f64 * 1e-3) as f32);
    }
}
