//! NIfTI-1 reader (`.nii`, `.nii.gz`, and the `.hdr` + `.img` pair).
//!
//! Reference: the NIfTI-1 header `nifti1.h` (<https://nifti.nimh.nih.gov/pub/dist/src/niftilib/nifti1.h>)
//! and nibabel's reading of it (sform preferred over qform, as nibabel's `get_best_affine`).
//!
//! The 348-byte header is parsed by the `nifti` crate (`NiftiHeader::from_reader`: byte order
//! detection, all fields). Its volume readers are not used: they read the whole data into a
//! buffer sized from the header before checking it against the file, and its affine helpers
//! need nalgebra and panic on negative pixdim. The samples instead go through the shared
//! streaming decoder (memory-mapped `.nii`, chunked inflate for `.nii.gz`).
//!
//! - `scl_slope`/`scl_inter` are applied when not (0 or 1, 0); the field is then f32.
//! - Orientation: sform if `sform_code > 0`, else qform (quaternion, qfac = pixdim[0]) if
//!   `qform_code > 0`, else pixdim scaling at the origin (ANALYZE 7.5 method). World
//!   coordinates are RAS+ (NIfTI's convention). Spacing = pixdim[1..3] when it agrees with the
//!   affine's column lengths, the column lengths otherwise.
//! - dim[4] > 1 is a series of frames; dim[5..7] > 1 (vector intents) is refused.
//! - NIfTI-2 (sizeof_hdr 540) and complex/RGB types are reported as unsupported.

use super::common::{self, ByteOrder, DiskType, Encoding, Parsed, Payload};
use super::error::IoError;
use super::formats::Format;
use std::io::Read;
use std::path::Path;

fn disk_type(code: i16) -> Option<DiskType> {
    Some(match code {
        2 => DiskType::U8,
        4 => DiskType::I16,
        8 => DiskType::I32,
        16 => DiskType::F32,
        64 => DiskType::F64,
        256 => DiskType::I8,
        512 => DiskType::U16,
        768 => DiskType::U32,
        1024 => DiskType::I64,
        1280 => DiskType::U64,
        _ => return None,
    })
}

fn xform_name(code: i16) -> &'static str {
    match code {
        1 => "scanner",
        2 => "aligned",
        3 => "talairach",
        4 => "mni_152",
        5 => "template",
        _ => "unknown",
    }
}

fn is_gz(b: &[u8]) -> bool {
    b.len() >= 2 && b[0] == 0x1f && b[1] == 0x8b
}

pub(crate) fn parse(path: &Path) -> Result<Parsed, IoError> {
    let bytes = common::map_file(path)?;
    let gz = is_gz(&bytes);
    let mut head = Vec::with_capacity(348);
    if gz {
        let d = flate2::read::MultiGzDecoder::new(&bytes[..]);
        d.take(348)
            .read_to_end(&mut head)
            .map_err(|e| IoError::data(path, 0, format!("gzip data does not inflate: {e}")))?;
    } else {
        head.extend_from_slice(&bytes[..bytes.len().min(348)]);
    }
    if head.len() >= 4 && (head[..4] == 540i32.to_le_bytes() || head[..4] == 540i32.to_be_bytes()) {
        return Err(IoError::unsupported(path, "NIfTI-2 (sizeof_hdr = 540)"));
    }
    if head.len() < 348 {
        return Err(IoError::data(
            path,
            head.len() as u64,
            format!(
                "truncated: a NIfTI-1 header is 348 bytes, the {}file has {}",
                if gz { "inflated " } else { "" },
                head.len()
            ),
        ));
    }
    let h = ::nifti::NiftiHeader::from_reader(&head[..])
        .map_err(|e| IoError::data(path, 0, format!("not a NIfTI-1 header: {e}")))?;
    if h.sizeof_hdr != 348 {
        return Err(IoError::data(
            path,
            0,
            format!("sizeof_hdr must be 348, found {}", h.sizeof_hdr),
        ));
    }
    let order = if h.endianness == ::nifti::Endianness::Big {
        ByteOrder::Big
    } else {
        ByteOrder::Little
    };
    let disk = disk_type(h.datatype).ok_or_else(|| {
        IoError::unsupported(
            path,
            format!(
                "NIfTI datatype code {} (only integer and real scalar types)",
                h.datatype
            ),
        )
    })?;
    if i32::from(h.bitpix) != disk.size() as i32 * 8 {
        return Err(IoError::data(
            path,
            72,
            format!(
                "bitpix {} does not match datatype {} ({} bits)",
                h.bitpix,
                disk.name(),
                disk.size() * 8
            ),
        ));
    }
    // dim[] is i16 in nifti1.h; the crate reads u16, so values ≥ 2^15 are negative.
    let dim: Vec<i32> = h.dim.iter().map(|&d| i32::from(d as i16)).collect();
    let nd = dim[0];
    if !(1..=7).contains(&nd) {
        return Err(IoError::data(
            path,
            40,
            format!("dim[0] must be 1..7, found {nd}"),
        ));
    }
    let nd = nd as usize;
    for (a, &d) in dim.iter().enumerate().take(nd + 1).skip(1) {
        if d <= 0 {
            return Err(IoError::data(
                path,
                40 + 2 * a as u64,
                format!("dim[{a}] must be ≥ 1, found {d}"),
            ));
        }
    }
    let size = |a: usize| if a <= nd { dim[a] as usize } else { 1 };
    let dims = [size(1), size(2), size(3)];
    let frames = size(4);
    if (5..=7).any(|a| size(a) > 1) {
        return Err(IoError::unsupported(
            path,
            format!(
                "dims {:?}: 5D+ data (vector or other intent {})",
                &dim[1..=nd],
                h.intent_code
            ),
        ));
    }
    let mut notes = Vec::new();
    let magic_pair = &h.magic == b"ni1\0";

    // Rescale.
    let (s, i) = (f64::from(h.scl_slope), f64::from(h.scl_inter));
    let rescale = if s == 0.0 || !s.is_finite() || (s == 1.0 && (i == 0.0 || !i.is_finite())) {
        None
    } else {
        Some((s, if i.is_finite() { i } else { 0.0 }))
    };
    if let Some((s, i)) = rescale {
        notes.push(format!(
            "scl_slope {s} and scl_inter {i} applied: values are slope·stored + inter, kept as f32"
        ));
    }

    // Geometry.
    let pix = |a: usize| f64::from(h.pixdim[a]);
    let (cols, origin, orientation) = if h.sform_code > 0 {
        let r = [h.srow_x, h.srow_y, h.srow_z];
        let cols = [0, 1, 2].map(|c| [0, 1, 2].map(|row| f64::from(r[row][c])));
        let o = [0, 1, 2].map(|row| f64::from(r[row][3]));
        (
            cols,
            o,
            format!("NIfTI sform ({}), RAS", xform_name(h.sform_code)),
        )
    } else if h.qform_code > 0 {
        let (b, c, d) = (
            f64::from(h.quatern_b),
            f64::from(h.quatern_c),
            f64::from(h.quatern_d),
        );
        let aa = 1.0 - (b * b + c * c + d * d);
        let (a, b, c, d) = if aa < 1e-7 {
            let n = (b * b + c * c + d * d).sqrt();
            (0.0, b / n, c / n, d / n)
        } else {
            (aa.sqrt(), b, c, d)
        };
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
        let qfac = if pix(0) < 0.0 { -1.0 } else { 1.0 };
        let sc = [pix(1).abs(), pix(2).abs(), pix(3).abs() * qfac];
        let cols = [0, 1, 2].map(|col| [0, 1, 2].map(|row| r[row][col] * sc[col]));
        let o = [h.quatern_x, h.quatern_y, h.quatern_z].map(f64::from);
        (
            cols,
            o,
            format!("NIfTI qform ({}), RAS", xform_name(h.qform_code)),
        )
    } else {
        notes.push(
            "no sform or qform: pixdim spacing at the origin (ANALYZE 7.5 orientation)".into(),
        );
        let sc = [pix(1).abs(), pix(2).abs(), pix(3).abs()];
        (
            [[sc[0], 0.0, 0.0], [0.0, sc[1], 0.0], [0.0, 0.0, sc[2]]],
            [0.0; 3],
            "none (NIfTI method 1)".to_string(),
        )
    };
    if cols
        .iter()
        .flatten()
        .chain(origin.iter())
        .any(|x| !x.is_finite())
    {
        return Err(IoError::data(
            path,
            252,
            format!("the orientation (sform/qform) is not finite: {cols:?} + {origin:?}"),
        ));
    }
    let (mut spacing, direction) = common::split_axes(cols).ok_or_else(|| {
        IoError::invalid(
            path,
            format!("the affine has a zero column (zero voxel size): {cols:?}"),
        )
    })?;
    for a in 0..3 {
        let p = pix(a + 1).abs();
        if p.is_finite() && p > 0.0 && (p - spacing[a]).abs() <= 1e-5 * spacing[a] {
            spacing[a] = p;
        } else if dims[a] > 1 || a < nd {
            notes.push(format!(
                "pixdim[{}] = {} differs from the affine's voxel size {}; the affine's is used",
                a + 1,
                pix(a + 1),
                spacing[a]
            ));
        }
    }
    let su = h.xyzt_units & 0x07;
    if su == 1 || su == 3 {
        notes.push(format!(
            "spatial unit is {} (not mm)",
            if su == 1 { "m" } else { "µm" }
        ));
    }
    if frames > 1 {
        let tu = match h.xyzt_units & 0x38 {
            8 => " s",
            16 => " ms",
            24 => " µs",
            _ => "",
        };
        notes.push(format!("{frames} frames, step {}{tu}", pix(4)));
    }

    // Data location.
    let vo = f64::from(h.vox_offset);
    let (payload_bytes, file, skip_or_offset, enc) = if magic_pair {
        let img = [".img", ".img.gz", ".IMG"]
            .iter()
            .map(|e| {
                let name = path
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                let stem = name.strip_suffix(".gz").unwrap_or(&name);
                let stem = stem.rsplit_once('.').map(|x| x.0).unwrap_or(stem);
                path.with_file_name(format!("{stem}{e}"))
            })
            .find(|p| p.is_file())
            .ok_or_else(|| {
                IoError::invalid(
                    path,
                    "NIfTI header with magic `ni1` but no .img data file beside it",
                )
            })?;
        let b = common::map_file(&img)?;
        let enc = if is_gz(&b) {
            Encoding::Gzip
        } else {
            Encoding::Raw
        };
        (b, img, vo, enc)
    } else {
        if vo < 348.0 {
            return Err(IoError::data(
                path,
                108,
                format!("vox_offset must be ≥ 348 in a .nii file, found {vo}"),
            ));
        }
        (
            bytes,
            path.to_path_buf(),
            vo,
            if gz { Encoding::Gzip } else { Encoding::Raw },
        )
    };
    if !(vo.is_finite() && vo >= 0.0 && vo.fract() == 0.0 && vo < 1e15) {
        return Err(IoError::data(
            path,
            108,
            format!("vox_offset must be a whole number of bytes, found {vo}"),
        ));
    }
    let skip_or_offset = skip_or_offset as u64;
    let (offset, skip) = match enc {
        Encoding::Raw => (usize::try_from(skip_or_offset).unwrap_or(usize::MAX), 0),
        _ => (0, skip_or_offset),
    };
    Ok(Parsed {
        format: Format::Nifti,
        dims,
        frames,
        disk,
        byte_order: (disk.size() > 1).then_some(order),
        spacing,
        origin,
        direction,
        orientation,
        rescale,
        payload: Payload {
            bytes: payload_bytes,
            offset,
            encoding: enc,
            skip,
            order,
            file,
        },
        decoded: None,
        notes,
    })
}

#[cfg(test)]
mod tests {
    use super::super::common::{data_file, fuzz, test_file};
    use super::super::formats::{load, LoadOptions};
    use super::super::info::info;
    use super::*;
    use crate::data::{VoxelType, Voxels};

    /// A minimal NIfTI-1 header writer for tests.
    pub(crate) fn header(
        dims: &[i16],
        datatype: i16,
        bitpix: i16,
        big: bool,
        slope: f32,
        inter: f32,
        sform: bool,
    ) -> Vec<u8> {
        let mut h = vec![0u8; 352];
        let w16 = |h: &mut Vec<u8>, at: usize, v: i16| {
            h[at..at + 2].copy_from_slice(&if big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            })
        };
        let w32 = |h: &mut Vec<u8>, at: usize, v: i32| {
            h[at..at + 4].copy_from_slice(&if big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            })
        };
        let wf = |h: &mut Vec<u8>, at: usize, v: f32| {
            h[at..at + 4].copy_from_slice(&if big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            })
        };
        w32(&mut h, 0, 348);
        w16(&mut h, 40, dims.len() as i16);
        for (i, &d) in dims.iter().enumerate() {
            w16(&mut h, 42 + 2 * i, d);
        }
        w16(&mut h, 70, datatype);
        w16(&mut h, 72, bitpix);
        for (i, p) in [1.0f32, 0.5, 1.5, 2.0].iter().enumerate() {
            wf(&mut h, 76 + 4 * i, *p);
        }
        wf(&mut h, 108, 352.0);
        wf(&mut h, 112, slope);
        wf(&mut h, 116, inter);
        h[123] = 2 | 16; // mm, ms
        if sform {
            w16(&mut h, 254, 2);
            // srow: axis i → -y, j → x, k → z, origin (1, 2, 3)
            let rows = [
                [0.0f32, 1.5, 0.0, 1.0],
                [-0.5, 0.0, 0.0, 2.0],
                [0.0, 0.0, 2.0, 3.0],
            ];
            for (r, row) in rows.iter().enumerate() {
                for (c, v) in row.iter().enumerate() {
                    wf(&mut h, 280 + 16 * r + 4 * c, *v);
                }
            }
        } else {
            w16(&mut h, 252, 1);
            // 90° about z: b = c = 0, d = sin(45°)
            wf(&mut h, 264, std::f32::consts::FRAC_1_SQRT_2);
            wf(&mut h, 268, 10.0);
            wf(&mut h, 272, 20.0);
            wf(&mut h, 276, 30.0);
        }
        h[344..348].copy_from_slice(b"n+1\0");
        h
    }

    fn gz(b: &[u8]) -> Vec<u8> {
        use std::io::Write;
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        e.write_all(b).unwrap();
        e.finish().unwrap()
    }

    #[test]
    fn types_orders_rescale_and_orientation() {
        for big in [false, true] {
            for (code, bits) in [
                (2i16, 8i16),
                (4, 16),
                (8, 32),
                (16, 32),
                (64, 64),
                (256, 8),
                (512, 16),
                (768, 32),
                (1024, 64),
                (1280, 64),
            ] {
                let t = disk_type(code).unwrap();
                let mut f = header(&[2, 3, 2], code, bits, big, 0.0, 0.0, big);
                for v in 0..12u8 {
                    let x = v as u64;
                    let b8 = |b: [u8; 8]| b;
                    let bytes: Vec<u8> = match t {
                        DiskType::U8 | DiskType::I8 => vec![v],
                        DiskType::I16 | DiskType::U16 => (if big {
                            (x as u16).to_be_bytes()
                        } else {
                            (x as u16).to_le_bytes()
                        })
                        .to_vec(),
                        DiskType::I32 | DiskType::U32 => (if big {
                            (x as u32).to_be_bytes()
                        } else {
                            (x as u32).to_le_bytes()
                        })
                        .to_vec(),
                        DiskType::F32 => (if big {
                            (x as f32).to_be_bytes()
                        } else {
                            (x as f32).to_le_bytes()
                        })
                        .to_vec(),
                        DiskType::F64 => b8(if big {
                            (x as f64).to_be_bytes()
                        } else {
                            (x as f64).to_le_bytes()
                        })
                        .to_vec(),
                        DiskType::I64 | DiskType::U64 => (if big {
                            x.to_be_bytes()
                        } else {
                            x.to_le_bytes()
                        })
                        .to_vec(),
                    };
                    f.extend(bytes);
                }
                for compress in [false, true] {
                    let (name, b) = if compress {
                        ("a.nii.gz", gz(&f))
                    } else {
                        ("a.nii", f.clone())
                    };
                    let l = load(&test_file(name, &b), &LoadOptions::default())
                        .unwrap_or_else(|e| panic!("{t:?} {e}"));
                    assert_eq!(l.meta.stored_type_on_disk, t);
                    assert_eq!(l.field.dims(), [2, 3, 2]);
                    assert_eq!(l.field.spacing(), [0.5, 1.5, 2.0]);
                    for i in 0..12 {
                        assert_eq!(l.field.voxels().get_f64(i), i as f64);
                    }
                    if big {
                        // sform: columns i → (0,-1,0), j → (1,0,0), k → (0,0,1)
                        assert_eq!(
                            l.field.direction(),
                            [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
                        );
                        assert_eq!(l.field.origin(), [1.0, 2.0, 3.0]);
                        assert!(l.meta.orientation.contains("sform"));
                    } else {
                        let d = l.field.direction();
                        let want = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
                        for r in 0..3 {
                            for c in 0..3 {
                                assert!((d[r][c] - want[r][c]).abs() < 1e-6, "{d:?}");
                            }
                        }
                        assert_eq!(l.field.origin(), [10.0, 20.0, 30.0]);
                        assert!(l.meta.orientation.contains("qform"));
                    }
                }
            }
        }
        let mut f = header(&[2, 1, 1], 4, 16, false, 0.5, -3.0, true);
        f.extend_from_slice(&[10, 0, 20, 0]);
        let l = load(&test_file("s.nii", &f), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.voxels(), &Voxels::F32(vec![2.0, 7.0]));
        assert_eq!(l.meta.rescale, Some((0.5, -3.0)));
    }

    #[test]
    fn four_d_and_bad_headers() {
        let mut f = header(&[2, 1, 1, 3], 2, 8, false, 1.0, 0.0, true);
        f.extend_from_slice(&[1, 2, 3, 4, 5, 6]);
        let p = test_file("t.nii", &f);
        let l = load(
            &p,
            &LoadOptions {
                frame: 1,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(l.field.voxels(), &Voxels::U8(vec![3, 4]));
        assert_eq!(l.meta.dims4, vec![2, 1, 1, 3]);
        let i = info(&p, &LoadOptions::default()).unwrap();
        assert_eq!((i.min, i.max, i.mean), (1.0, 6.0, 3.5));
        // truncated data
        let e = load(
            &test_file("x.nii", &f[..f.len() - 1]),
            &LoadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("truncated") && e.contains("at byte 352"), "{e}");
        // negative dim
        let mut g = f.clone();
        g[44..46].copy_from_slice(&(-4i16).to_le_bytes());
        let e = load(&test_file("x.nii", &g), &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("dim[2]"), "{e}");
        // bitpix lie
        let mut g = f.clone();
        g[72..74].copy_from_slice(&16i16.to_le_bytes());
        assert!(load(&test_file("x.nii", &g), &LoadOptions::default())
            .unwrap_err()
            .to_string()
            .contains("bitpix"));
        // header claims huge dims
        let mut g = f.clone();
        for a in 0..3 {
            g[42 + 2 * a..44 + 2 * a].copy_from_slice(&32000i16.to_le_bytes());
        }
        let e = load(&test_file("x.nii.gz", &gz(&g)), &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("cannot inflate") || e.contains("cap"), "{e}");
        // unsupported type
        let mut g = f.clone();
        g[70..72].copy_from_slice(&128i16.to_le_bytes());
        g[72..74].copy_from_slice(&24i16.to_le_bytes());
        assert!(load(&test_file("x.nii", &g), &LoadOptions::default())
            .unwrap_err()
            .to_string()
            .contains("unsupported"));
        // truncated gzip
        let z = gz(&f);
        let e = load(
            &test_file("x.nii.gz", &z[..z.len() / 2]),
            &LoadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("inflate") || e.contains("truncated"), "{e}");
    }

    #[test]
    fn header_pair() {
        let mut h = header(&[2, 1, 1], 2, 8, false, 0.0, 0.0, true);
        h[108..112].copy_from_slice(&0f32.to_le_bytes());
        h[344..348].copy_from_slice(b"ni1\0");
        let p = test_file("p.hdr", &h[..348]);
        std::fs::write(p.with_extension("img"), [7u8, 9]).unwrap();
        let l = load(&p, &LoadOptions::default()).unwrap();
        assert_eq!(l.field.voxels(), &Voxels::U8(vec![7, 9]));
    }

    #[test]
    fn fuzz_nifti() {
        let mut f = header(&[3, 2, 2], 4, 16, false, 0.0, 0.0, true);
        f.extend((0..12u8).flat_map(|v| [v, 0]));
        fuzz("f.nii", &f, 400, 11, &[]);
        fuzz("g.nii.gz", &gz(&f), 200, 12, &[]);
        let mut b = header(&[3, 2, 2], 4, 16, true, 2.0, 1.0, false);
        b.extend((0..12u8).flat_map(|v| [0, v]));
        fuzz("b.nii", &b, 300, 13, &[]);
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn real_mni152() {
        let Some(p) = data_file("mni152_t1_1mm.nii.gz") else {
            return;
        };
        let l = load(&p, &LoadOptions::default()).unwrap();
        assert_eq!(l.field.dims(), [197, 233, 189]);
        assert_eq!(l.meta.stored_type_on_disk, DiskType::U8);
        assert_eq!(l.field.voxel_type(), VoxelType::U8);
        assert_eq!(l.field.spacing(), [1.0, 1.0, 1.0]);
        assert_eq!(l.field.origin(), [-98.0, -134.0, -72.0]);
        let s = l.field.stats();
        assert_eq!((s.min, s.max), (0.0, 255.0));
        assert!(close(s.mean, 38.4389, 5e-5), "{}", s.mean);
        let zeros = with_zeros(l.field.voxels());
        // The README says "75% zeros"; the exact fraction is 78.25%.
        assert!((0.74..0.80).contains(&zeros), "zero fraction {zeros}");
    }

    fn with_zeros(v: &Voxels) -> f64 {
        match v {
            Voxels::U8(v) => v.iter().filter(|&&x| x == 0).count() as f64 / v.len() as f64,
            _ => 0.0,
        }
    }

    #[test]
    fn real_example4d() {
        let Some(p) = data_file("nibabel_example4d.nii.gz") else {
            return;
        };
        let i = info(&p, &LoadOptions::default()).unwrap();
        assert_eq!(i.dims, vec![128, 96, 24, 2]);
        assert_eq!(i.stored_type, "int16");
        assert_eq!(i.byte_order.as_deref(), Some("little-endian"));
        assert!(
            close(i.spacing[0], 2.0, 1e-6)
                && close(i.spacing[1], 2.0, 1e-6)
                && close(i.spacing[2], 2.2, 1e-6),
            "{:?}",
            i.spacing
        );
        assert_eq!((i.min, i.max), (0.0, 1162.0));
        assert!(close(i.mean, 172.9081, 5e-5), "{}", i.mean);
        let l = load(
            &p,
            &LoadOptions {
                frame: 1,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(l.field.voxel_type(), VoxelType::I16);
        // Oblique: a rotation about x, so the i axis stays ±x and j, k mix y and z.
        let d = l.field.direction();
        assert!(
            close(d[0][0].abs(), 1.0, 1e-6)
                && close(d[1][0], 0.0, 1e-6)
                && close(d[2][0], 0.0, 1e-6),
            "{d:?}"
        );
        assert!(
            d[2][1].abs() > 1e-3 && d[1][2].abs() > 1e-3,
            "not oblique: {d:?}"
        );
        assert!(load(
            &p,
            &LoadOptions {
                frame: 2,
                ..Default::default()
            }
        )
        .is_err());
    }

    #[test]
    fn real_anatomical_big_endian() {
        let Some(p) = data_file("nibabel_anatomical.nii") else {
            return;
        };
        let l = load(&p, &LoadOptions::default()).unwrap();
        assert_eq!(l.field.dims(), [33, 41, 25]);
        assert_eq!(l.meta.stored_type_on_disk, DiskType::I16);
        assert_eq!(l.meta.byte_order, Some(ByteOrder::Big));
        assert_eq!(l.field.spacing(), [2.0, 2.0, 2.0]);
        let s = l.field.stats();
        assert_eq!((s.min, s.max), (-610.0, 30393.0));
        assert!(close(s.mean, 8401.0667, 5e-5), "{}", s.mean);
    }
}
