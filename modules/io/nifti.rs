//! NIfTI-1 and NIfTI-2 reader (`.nii`, `.nii.gz`, and the `.hdr` + `.img` pair).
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
//! - NIfTI-2 (`nifti2.h`, sizeof_hdr 540, magic `n+2` / `ni2`): the same rules on its own
//!   header, parsed here by hand (the crate reads NIfTI-1 only): 64-bit dims (checked against
//!   the address space here, the file's bytes and the memory cap in the shared decoder before
//!   anything is allocated), f64 pixdim, sform, qform, slope and intercept, 64-bit vox_offset.
//! - Complex/RGB types are reported as unsupported.

use super::common::{self, ByteOrder, DiskType, Encoding, Parsed, Payload};
use super::error::IoError;
use super::formats::Format;
use crate::data::{LengthUnit, WorldSpace};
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

fn xform_name(code: i32) -> &'static str {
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

/// The qform's affine, `(columns, origin)`, by nifti1.h's quaternion formula (qfac from
/// `pixdim[0]`).
fn qform_affine(h: &Hdr) -> ([[f64; 3]; 3], [f64; 3]) {
    let pix = |a: usize| h.pixdim[a];
    let (b, c, d) = (h.quatern[0], h.quatern[1], h.quatern[2]);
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
    let o = [h.quatern[3], h.quatern[4], h.quatern[5]];
    (cols, o)
}

/// The largest distance between where the sform and the qform put a corner voxel of a
/// `dims` volume, in the file's length unit.
fn sform_qform_gap(h: &Hdr, dims: [usize; 3]) -> f64 {
    let r = h.srow;
    let (q, qo) = qform_affine(h);
    let mut gap = 0.0f64;
    for corner in 0..8 {
        let ijk = [0, 1, 2].map(|a| {
            if corner >> a & 1 == 1 {
                dims[a].saturating_sub(1) as f64
            } else {
                0.0
            }
        });
        let d = [0, 1, 2].map(|row| {
            let s = r[row][3] + (0..3).map(|c| r[row][c] * ijk[c]).sum::<f64>();
            let q = qo[row] + (0..3).map(|c| q[c][row] * ijk[c]).sum::<f64>();
            s - q
        });
        gap = gap.max((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt());
    }
    gap
}

/// The header fields the reader uses, from either version (NIfTI-1's f32/i16 widened).
struct Hdr {
    /// 1 or 2.
    version: u8,
    big: bool,
    datatype: i16,
    bitpix: i16,
    dim: [i64; 8],
    intent_code: i32,
    pixdim: [f64; 8],
    vox_offset: f64,
    scl_slope: f64,
    scl_inter: f64,
    qform_code: i32,
    sform_code: i32,
    /// quatern_b, c, d, qoffset_x, y, z.
    quatern: [f64; 6],
    srow: [[f64; 4]; 3],
    xyzt_units: i32,
    /// `ni1` / `ni2`: the data is in a separate `.img` file.
    pair: bool,
    /// Byte offsets of fields, for messages.
    at_dim: u64,
    at_bitpix: u64,
    at_vox_offset: u64,
    at_sform: u64,
    /// Offset of `pixdim[0]`, and the size of one entry (f32 or f64).
    at_pixdim: (u64, u64),
}

impl Hdr {
    fn size(&self) -> usize {
        if self.version == 2 {
            540
        } else {
            348
        }
    }
}

fn hdr1(path: &Path, head: &[u8]) -> Result<Hdr, IoError> {
    // Said as for NIfTI-2, at the field (the crate says only "Invalid NIfTI-1 file").
    let sized = head
        .get(0..4)
        .is_some_and(|b| b == 348i32.to_le_bytes() || b == 348i32.to_be_bytes());
    if let Some(magic) = head.get(344..348).filter(|_| sized) {
        if magic != b"n+1\0" && magic != b"ni1\0" {
            return Err(IoError::data(
                path,
                344,
                format!(
                    "NIfTI-1 magic must be \"n+1\" or \"ni1\", found {}",
                    hex_preview(magic)
                ),
            ));
        }
    }
    let h = ::nifti::NiftiHeader::from_reader(head)
        .map_err(|e| IoError::data(path, 0, format!("not a NIfTI-1 header: {e}")))?;
    if h.sizeof_hdr != 348 {
        // The crate takes the byte order from dim[0] (1–7 in the file's order): a header whose
        // sizeof_hdr reads 348 in one order but whose dim[0] is out of range in it is a bad
        // dim[0], not a bad size.
        let raw = |at: usize| -> Option<[u8; 2]> { head.get(at..at + 2)?.try_into().ok() };
        let size_le = head
            .get(0..4)
            .and_then(|b| b.try_into().ok())
            .map(i32::from_le_bytes);
        let size_be = head
            .get(0..4)
            .and_then(|b| b.try_into().ok())
            .map(i32::from_be_bytes);
        let dim0 = match (size_le, size_be) {
            (Some(348), _) => raw(40).map(i16::from_le_bytes),
            (_, Some(348)) => raw(40).map(i16::from_be_bytes),
            _ => None,
        };
        if let Some(d0) = dim0.filter(|d| !(1..=7).contains(d)) {
            return Err(IoError::data(
                path,
                40,
                format!("dim[0] (the number of dimensions) must be 1 to 7, found {d0}"),
            ));
        }
        return Err(IoError::data(
            path,
            0,
            format!("sizeof_hdr must be 348, found {}", h.sizeof_hdr),
        ));
    }
    let f = |x: [f32; 4]| x.map(f64::from);
    let mut dim = [0i64; 8];
    for (d, &v) in dim.iter_mut().zip(h.dim.iter()) {
        // dim[] is i16 in nifti1.h; the crate reads u16, so values ≥ 2^15 are negative.
        *d = i64::from(v as i16);
    }
    Ok(Hdr {
        version: 1,
        big: h.endianness == ::nifti::Endianness::Big,
        datatype: h.datatype,
        bitpix: h.bitpix,
        dim,
        intent_code: i32::from(h.intent_code),
        pixdim: h.pixdim.map(f64::from),
        vox_offset: f64::from(h.vox_offset),
        scl_slope: f64::from(h.scl_slope),
        scl_inter: f64::from(h.scl_inter),
        qform_code: i32::from(h.qform_code),
        sform_code: i32::from(h.sform_code),
        quatern: [
            h.quatern_b,
            h.quatern_c,
            h.quatern_d,
            h.quatern_x,
            h.quatern_y,
            h.quatern_z,
        ]
        .map(f64::from),
        srow: [f(h.srow_x), f(h.srow_y), f(h.srow_z)],
        xyzt_units: i32::from(h.xyzt_units),
        pair: &h.magic == b"ni1\0",
        at_dim: 40,
        at_bitpix: 72,
        at_vox_offset: 108,
        at_sform: 252,
        at_pixdim: (76, 4),
    })
}

/// The NIfTI-2 header (`nifti2.h`): 540 bytes, 64-bit dims and offset, f64 geometry.
fn hdr2(path: &Path, h: &[u8], big: bool) -> Result<Hdr, IoError> {
    let magic = &h[4..8];
    if !(magic == b"n+2\0" || magic == b"ni2\0") {
        return Err(IoError::data(
            path,
            4,
            format!(
                "NIfTI-2 magic must be \"n+2\" or \"ni2\", found {}",
                hex_preview(magic)
            ),
        ));
    }
    let b = |at: usize, n: usize| -> Vec<u8> {
        let mut v = h[at..at + n].to_vec();
        if big {
            v.reverse();
        }
        v
    };
    let i16_at = |at: usize| {
        let v = b(at, 2);
        i16::from_le_bytes([v[0], v[1]])
    };
    let i32_at = |at: usize| {
        let v = b(at, 4);
        i32::from_le_bytes([v[0], v[1], v[2], v[3]])
    };
    let i64_at = |at: usize| {
        let v = b(at, 8);
        i64::from_le_bytes([v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7]])
    };
    let f64_at = |at: usize| f64::from_bits(i64_at(at) as u64);
    let dim = [0, 1, 2, 3, 4, 5, 6, 7].map(|i| i64_at(16 + 8 * i));
    let pixdim = [0, 1, 2, 3, 4, 5, 6, 7].map(|i| f64_at(104 + 8 * i));
    let vo = i64_at(168);
    let srow = [0, 1, 2].map(|r| [0, 1, 2, 3].map(|c| f64_at(400 + 32 * r + 8 * c)));
    Ok(Hdr {
        version: 2,
        big,
        datatype: i16_at(12),
        bitpix: i16_at(14),
        dim,
        intent_code: i32_at(504),
        pixdim,
        vox_offset: vo as f64,
        scl_slope: f64_at(176),
        scl_inter: f64_at(184),
        qform_code: i32_at(344),
        sform_code: i32_at(348),
        quatern: [0, 1, 2, 3, 4, 5].map(|i| f64_at(352 + 8 * i)),
        srow,
        xyzt_units: i32_at(500),
        pair: magic == b"ni2\0",
        at_dim: 16,
        at_bitpix: 14,
        at_vox_offset: 168,
        at_sform: 344,
        at_pixdim: (104, 8),
    })
}

fn hex_preview(b: &[u8]) -> String {
    b.iter()
        .map(|x| format!("{x:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

pub(crate) fn parse(path: &Path) -> Result<Parsed, IoError> {
    let bytes = common::map_file(path)?;
    let gz = is_gz(&bytes);
    let mut head = Vec::with_capacity(540);
    if gz {
        // The verified decoder, so that a stream cut inside the header names the byte.
        let bad = |e: common::InflateError| {
            IoError::data(
                path,
                e.offset,
                format!("gzip data does not inflate: {}", e.msg),
            )
        };
        let mut z = common::Inflater::new(&bytes).map_err(bad)?;
        let mut buf = [0u8; 540];
        let mut got = 0;
        while got < buf.len() {
            match z.read_verified(&mut buf[got..]).map_err(bad)? {
                0 => break,
                n => got += n,
            }
        }
        head.extend_from_slice(&buf[..got]);
    } else {
        head.extend_from_slice(&bytes[..bytes.len().min(540)]);
    }
    let v2 =
        head.len() >= 4 && (head[..4] == 540i32.to_le_bytes() || head[..4] == 540i32.to_be_bytes());
    let need = if v2 { 540 } else { 348 };
    if head.len() < need {
        return Err(IoError::data(
            path,
            head.len() as u64,
            format!(
                "truncated: a NIfTI-{} header is {need} bytes, the {}file has {}",
                if v2 { 2 } else { 1 },
                if gz { "inflated " } else { "" },
                head.len()
            ),
        ));
    }
    let h = if v2 {
        hdr2(path, &head[..540], head[..4] == 540i32.to_be_bytes())?
    } else {
        hdr1(path, &head[..348])?
    };
    let order = if h.big {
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
            h.at_bitpix,
            format!(
                "bitpix {} does not match datatype {} ({} bits)",
                h.bitpix,
                disk.name(),
                disk.size() * 8
            ),
        ));
    }
    let dim = h.dim;
    let nd = dim[0];
    if !(1..=7).contains(&nd) {
        return Err(IoError::data(
            path,
            h.at_dim,
            format!("dim[0] must be 1..7, found {nd}"),
        ));
    }
    let nd = nd as usize;
    for (a, &d) in dim.iter().enumerate().take(nd + 1).skip(1) {
        if d <= 0 {
            return Err(IoError::data(
                path,
                h.at_dim + (a as u64) * if h.version == 2 { 8 } else { 2 },
                format!("dim[{a}] must be ≥ 1, found {d}"),
            ));
        }
    }
    // Sizes beyond the address space are refused here; sizes beyond the file's bytes or the
    // memory cap by the shared decoder, before it allocates anything.
    let mut sizes = [1usize; 8];
    for a in 1..=nd {
        sizes[a] = usize::try_from(dim[a]).map_err(|_| {
            IoError::data(
                path,
                h.at_dim,
                format!("dim[{a}] = {} overflows the address space", dim[a]),
            )
        })?;
    }
    let size = |a: usize| sizes[a];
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
    if h.version == 2 {
        notes.push("NIfTI-2 header (540 bytes, 64-bit dims, f64 geometry)".into());
    }
    let magic_pair = h.pair;

    // Rescale.
    let (s, i) = (h.scl_slope, h.scl_inter);
    let rescale = if s == 0.0 || !s.is_finite() || (s == 1.0 && (i == 0.0 || !i.is_finite())) {
        None
    } else {
        Some((s, if i.is_finite() { i } else { 0.0 }))
    };
    if let Some((s, i)) = rescale {
        notes.push(format!(
            "scl_slope {s} and scl_inter {i} applied: values are slope·stored + inter, kept as f32"
        ));
        if !h.scl_inter.is_finite() {
            notes.push(format!(
                "scl_inter is {} (not a number): taken as 0 (nibabel refuses such a file)",
                h.scl_inter
            ));
        }
    } else if s == 1.0 && !i.is_finite() {
        notes.push(format!(
            "scl_slope 1 with scl_inter {i}: taken as no scaling"
        ));
    } else if !s.is_finite() {
        notes.push(format!(
            "scl_slope is {s}: taken as no scaling (as nibabel takes it), the stored values read as they are"
        ));
    }

    // Geometry.
    let pix = |a: usize| h.pixdim[a];
    let (cols, origin, orientation) = if h.sform_code > 0 {
        if h.qform_code > 0 {
            // Readers differ on which of the two wins (nibabel and FSL: the sform; ITK's
            // NIfTI reader can take the qform), so a file whose two disagree loads in two
            // places: say so.
            let gap = sform_qform_gap(&h, dims);
            let voxel = (0..3)
                .map(|a| h.pixdim[a + 1].abs())
                .fold(f64::INFINITY, f64::min);
            if gap.is_finite() && gap > 1e-2 * voxel.clamp(1e-6, 1e6) {
                notes.push(format!(
                    "the sform and the qform disagree: they put a corner of the volume up to {gap:.4} apart (in the file's unit); the sform is used, as nibabel and FSL do, and a reader that takes the qform places the volume elsewhere"
                ));
            }
        }
        let r = h.srow;
        let cols = [0, 1, 2].map(|c| [0, 1, 2].map(|row| r[row][c]));
        let o = [0, 1, 2].map(|row| r[row][3]);
        (
            cols,
            o,
            format!("NIfTI sform ({}), RAS", xform_name(h.sform_code)),
        )
    } else if h.qform_code > 0 {
        let (cols, o) = qform_affine(&h);
        let [b, c, d] = [h.quatern[0], h.quatern[1], h.quatern[2]];
        let n2 = b * b + c * c + d * d;
        if n2 > 1.0 + 1e-6 {
            // nifti1_io's reading (a = 0, (b, c, d) normalised), which nibabel refuses.
            notes.push(format!(
                "qform quaternion (b, c, d) = ({b}, {c}, {d}) has b²+c²+d² = {n2:.4} > 1, \
                 which is no rotation: read as nifti1_io does, with a = 0 and (b, c, d) \
                 normalised (nibabel refuses the file)"
            ));
        }
        (
            cols,
            o,
            format!("NIfTI qform ({}), RAS", xform_name(h.qform_code)),
        )
    } else {
        notes.push(
            "no sform or qform: pixdim spacing at the origin (ANALYZE 7.5 orientation)".into(),
        );
        // A pixdim that is no number is said where it is (not at the form codes).
        if let Some(a) = (1..4).find(|&a| !pix(a).is_finite()) {
            let (at, size) = h.at_pixdim;
            return Err(IoError::data(
                path,
                at + size * a as u64,
                format!(
                    "pixdim[{a}] is {}, and no sform or qform gives the spacing instead",
                    pix(a)
                ),
            ));
        }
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
            h.at_sform,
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
    // Spacing and origin stay in the file's unit, which the field carries (see data::units).
    let unit = LengthUnit::from_nifti_code(h.xyzt_units);
    if let Some(u @ (LengthUnit::Meter | LengthUnit::Micrometer)) = unit {
        notes.push(format!(
            "spatial unit is {} (not mm): spacing and origin kept in {0}, and saved so",
            u.symbol()
        ));
    }
    let unit = unit.map(|u| u.symbol().to_string());
    // The frame of the transform used (sform preferred), kept for a NIfTI written from it.
    let space = if h.sform_code > 0 {
        WorldSpace::from_nifti_code(h.sform_code)
    } else {
        WorldSpace::from_nifti_code(h.qform_code)
    };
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
    let vo = h.vox_offset;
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
        if vo < h.size() as f64 {
            return Err(IoError::data(
                path,
                h.at_vox_offset,
                format!(
                    "vox_offset must be ≥ {} in a .nii file, found {vo}",
                    h.size()
                ),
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
            h.at_vox_offset,
            format!("vox_offset must be a whole number of bytes, found {vo}"),
        ));
    }
    let skip_or_offset = skip_or_offset as u64;
    let (offset, skip) = match enc {
        Encoding::Raw => (usize::try_from(skip_or_offset).unwrap_or(usize::MAX), 0),
        _ => (0, skip_or_offset),
    };
    if enc == Encoding::Raw {
        // As raw files say it (gzip data says it while inflating): bytes past the voxels are
        // most often a header whose dims do not describe the data.
        let total = crate::data::checked_voxel_count(dims)
            .and_then(|n| n.checked_mul(frames))
            .and_then(|n| n.checked_mul(disk.size()));
        let after = payload_bytes.len().saturating_sub(offset);
        if let Some(total) = total.filter(|&t| after > t) {
            notes.push(format!(
                "{} byte(s) after the data ignored (do dim and datatype describe all of it?)",
                after - total
            ));
        }
    }
    Ok(Parsed {
        format: if h.version == 2 {
            Format::Nifti2
        } else {
            Format::Nifti
        },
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
        unit,
        space,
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

    /// Both transforms set: one that agrees with the sform says nothing; one half a voxel off
    /// is said, as readers differ on which they take.
    #[test]
    fn an_sform_and_qform_that_disagree_are_said() {
        let file = |qz: f32| {
            let mut f = header(&[2, 3, 2], 2, 8, false, 1.0, 0.0, true);
            f[252..254].copy_from_slice(&1i16.to_le_bytes());
            // −90° about z: the sform's i → −y, j → x.
            let h = std::f32::consts::FRAC_1_SQRT_2;
            for (at, v) in [
                (256, 0.0f32),
                (260, 0.0),
                (264, -h),
                (268, 1.0),
                (272, 2.0),
                (276, qz),
            ] {
                f[at..at + 4].copy_from_slice(&v.to_le_bytes());
            }
            f.extend_from_slice(&[0u8; 12]);
            f
        };
        let notes = |qz| {
            load(&test_file("sq.nii", &file(qz)), &LoadOptions::default())
                .unwrap()
                .meta
                .notes
        };
        let says = |n: &[String]| {
            n.iter()
                .any(|n| n.starts_with("the sform and the qform disagree"))
        };
        assert!(!says(&notes(3.0)), "{:?}", notes(3.0));
        let n = notes(3.5);
        assert!(
            n.iter().any(|n| n.starts_with("the sform and the qform disagree: they put a corner of the volume up to 0.5000 apart")),
            "{n:?}"
        );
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
        assert_eq!((i.min, i.max, i.mean), (Some(1.0), Some(6.0), Some(3.5)));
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
        // dim[0] out of 1..=7 (the crate then reads the header in the other byte order)
        for d0 in [0i16, 8, 9, -1] {
            let mut g = f.clone();
            g[40..42].copy_from_slice(&d0.to_le_bytes());
            let e = load(&test_file("x.nii", &g), &LoadOptions::default())
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("dim[0]") && e.contains(&format!("found {d0}")),
                "{d0}: {e}"
            );
        }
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
        assert!(l.meta.notes.iter().all(|n| !n.contains("after the data")));
        // Bytes past the voxels (a .nii with dims one slice short, or anything appended) are
        // said, in a pair and in a single file.
        std::fs::write(p.with_extension("img"), [7u8, 9, 0, 0, 0]).unwrap();
        let l = load(&p, &LoadOptions::default()).unwrap();
        assert_eq!(l.field.voxels(), &Voxels::U8(vec![7, 9]));
        assert!(
            l.meta
                .notes
                .iter()
                .any(|n| n.starts_with("3 byte(s) after the data ignored")),
            "{:?}",
            l.meta.notes
        );
        let mut f = header(&[2, 1, 1], 2, 8, false, 0.0, 0.0, true);
        f.extend_from_slice(&[7, 9, 1]);
        let l = load(&test_file("t.nii", &f), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.voxels(), &Voxels::U8(vec![7, 9]));
        assert!(
            l.meta
                .notes
                .iter()
                .any(|n| n.starts_with("1 byte(s) after the data ignored")),
            "{:?}",
            l.meta.notes
        );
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

    /// A NIfTI-2 header written by hand from nifti2.h (independent of the reader's offsets).
    fn header2(dims: &[i64], datatype: i16, bitpix: i16, big: bool, pair: bool) -> Vec<u8> {
        let mut h = vec![0u8; 544];
        let put = |h: &mut Vec<u8>, at: usize, le: &[u8]| {
            let mut v = le.to_vec();
            if big {
                v.reverse();
            }
            h[at..at + v.len()].copy_from_slice(&v);
        };
        put(&mut h, 0, &540i32.to_le_bytes());
        h[4..12].copy_from_slice(if pair {
            b"ni2\0\r\n\x1a\n"
        } else {
            b"n+2\0\r\n\x1a\n"
        });
        put(&mut h, 12, &datatype.to_le_bytes());
        put(&mut h, 14, &bitpix.to_le_bytes());
        put(&mut h, 16, &(dims.len() as i64).to_le_bytes());
        for (i, &d) in dims.iter().enumerate() {
            put(&mut h, 24 + 8 * i, &d.to_le_bytes());
        }
        for (i, p) in [1.0f64, 0.1, 0.2, 0.3, 2.0].iter().enumerate() {
            put(&mut h, 104 + 8 * i, &p.to_le_bytes());
        }
        put(&mut h, 168, &(if pair { 0i64 } else { 544 }).to_le_bytes());
        put(&mut h, 176, &2.0f64.to_le_bytes()); // slope
        put(&mut h, 184, &0.5f64.to_le_bytes()); // inter
        put(&mut h, 344, &1i32.to_le_bytes()); // qform_code
                                               // 90° about z: b = c = 0, d = sin(45°); offsets in f64 beyond f32 precision.
        put(&mut h, 368, &std::f64::consts::FRAC_1_SQRT_2.to_le_bytes());
        for (i, o) in [1.000000001f64, -2.5, 1e-9].iter().enumerate() {
            put(&mut h, 376 + 8 * i, &o.to_le_bytes());
        }
        put(&mut h, 500, &10i32.to_le_bytes()); // mm, s
        if pair {
            h.truncate(540);
        }
        h
    }

    fn repo_data(name: &str) -> std::path::PathBuf {
        std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data")).join(name)
    }

    #[test]
    fn nifti2_written_by_nibabel() {
        // tests/data/nifti2_oblique_4d.nii.gz: nibabel 5.5 Nifti2Image of int16
        // (x + 4y + 12z + 24t)·7 − 50 over 4×3×2×2, slope 0.5, inter −3, the f64 affine below.
        let p = repo_data("nifti2_oblique_4d.nii.gz");
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        for frame in 0..2 {
            let l = load(
                &p,
                &LoadOptions {
                    frame,
                    ..Default::default()
                },
            )
            .unwrap();
            assert_eq!(l.field.dims(), [4, 3, 2]);
            assert_eq!(l.meta.dims4, vec![4, 3, 2, 2]);
            assert_eq!(l.meta.stored_type_on_disk, DiskType::I16);
            assert_eq!(l.meta.rescale, Some((0.5, -3.0)));
            for i in 0..24 {
                let want = ((i + 24 * frame) as f64 * 7.0 - 50.0) * 0.5 - 3.0;
                assert_eq!(l.field.voxels().get_f64(i), want);
            }
            assert_eq!(l.field.spacing(), [0.1, 0.2, 0.3]);
            // f64 kept: neither offset survives a trip through f32.
            assert_eq!(l.field.origin(), [-10.123456789, 20.5, 1e-9]);
            let d = l.field.direction();
            let want = [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]];
            for r in 0..3 {
                for k in 0..3 {
                    assert!((d[r][k] - want[r][k]).abs() < 1e-12, "{d:?}");
                }
            }
            assert!(
                l.meta.orientation.contains("sform"),
                "{}",
                l.meta.orientation
            );
        }
        let i = info(&p, &LoadOptions::default()).unwrap();
        assert_eq!(i.format, "NIfTI-2");
        assert_eq!(i.dims, vec![4, 3, 2, 2]);
        assert_eq!((i.min, i.max), (Some(-28.0), Some(52.5 + 24.0 * 3.5)));
        // tests/data/nifti2_f32.nii: frame 0 as float32 · 0.25, no scaling.
        let l = load(&repo_data("nifti2_f32.nii"), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.voxel_type(), VoxelType::F32);
        let want: Vec<f32> = (0..24).map(|i| (i as f32 * 7.0 - 50.0) * 0.25).collect();
        assert_eq!(l.field.voxels(), &Voxels::F32(want));
    }

    #[test]
    fn nifti2_orders_pairs_qform_and_frames() {
        for big in [false, true] {
            for pair in [false, true] {
                let mut h = header2(&[2, 3, 1, 2], 512, 16, big, pair);
                let vals: Vec<u16> = (0..12).map(|v| v * 1000).collect();
                let data: Vec<u8> = vals
                    .iter()
                    .flat_map(|v| {
                        if big {
                            v.to_be_bytes()
                        } else {
                            v.to_le_bytes()
                        }
                    })
                    .collect();
                let p = if pair {
                    let p = test_file("p2.hdr", &h);
                    std::fs::write(p.with_extension("img"), &data).unwrap();
                    p
                } else {
                    h.extend(&data);
                    test_file("p2.nii", &h)
                };
                let l = load(
                    &p,
                    &LoadOptions {
                        frame: 1,
                        ..Default::default()
                    },
                )
                .unwrap();
                assert_eq!(l.meta.dims4, vec![2, 3, 1, 2]);
                let got: Vec<f64> = (0..6).map(|i| l.field.voxels().get_f64(i)).collect();
                let want: Vec<f64> = (6..12).map(|v| f64::from(v * 1000) * 2.0 + 0.5).collect();
                assert_eq!(got, want, "big {big} pair {pair}");
                assert_eq!(l.field.spacing(), [0.1, 0.2, 0.3]);
                assert_eq!(l.field.origin(), [1.000000001, -2.5, 1e-9]);
                let d = l.field.direction();
                assert!(
                    (d[1][0] - 1.0).abs() < 1e-12 && (d[0][1] + 1.0).abs() < 1e-12,
                    "{d:?}"
                );
                assert!(l.meta.orientation.contains("qform"));
                if !pair {
                    let z = gz(&std::fs::read(&p).unwrap());
                    let l2 = load(
                        &test_file("p2.nii.gz", &z),
                        &LoadOptions {
                            frame: 1,
                            ..Default::default()
                        },
                    )
                    .unwrap();
                    assert_eq!(l2.field.voxels(), l.field.voxels());
                }
            }
        }
    }

    #[test]
    fn nifti2_lying_headers_are_refused_before_allocation() {
        let body = |h: Vec<u8>| {
            let mut h = h;
            h.extend([0u8; 24]);
            h
        };
        let err = |b: &[u8], name: &str| {
            load(&test_file(name, b), &LoadOptions::default())
                .unwrap_err()
                .to_string()
        };
        // 2^40 × 2^40 voxels: overflows; 2^20 × 2^20 × 16: far more than the file holds.
        let e = err(
            &body(header2(&[1 << 40, 1 << 40, 1 << 20], 512, 16, false, false)),
            "a.nii",
        );
        assert!(e.contains("overflow") || e.contains("cap"), "{e}");
        let e = err(
            &body(header2(&[1 << 20, 1 << 20, 16], 2, 8, false, false)),
            "a.nii",
        );
        assert!(e.contains("truncated") || e.contains("cap"), "{e}");
        let e = err(
            &gz(&body(header2(&[1 << 14, 1 << 14, 64], 2, 8, false, false))),
            "a.nii.gz",
        );
        assert!(e.contains("cannot inflate") || e.contains("cap"), "{e}");
        let e = err(
            &body(header2(&[i64::MAX, 1, 1], 2, 8, false, false)),
            "a.nii",
        );
        assert!(e.contains("a.nii"), "{e}");
        let e = err(&body(header2(&[4, -3, 1], 2, 8, false, false)), "a.nii");
        assert!(e.contains("dim[2]") && e.contains("at byte 32"), "{e}");
        let mut h = body(header2(&[2, 2, 2], 2, 8, false, false));
        h[168..176].copy_from_slice(&(1i64 << 50).to_le_bytes());
        let e = err(&h, "a.nii");
        assert!(e.contains("a.nii"), "{e}");
        let mut h = body(header2(&[2, 2, 2], 2, 8, false, false));
        h[168..176].copy_from_slice(&100i64.to_le_bytes());
        let e = err(&h, "a.nii");
        assert!(e.contains("vox_offset must be ≥ 540"), "{e}");
        let e = err(&header2(&[2, 2, 2], 2, 8, false, false)[..300], "a.nii");
        assert!(e.contains("NIfTI-2 header is 540 bytes"), "{e}");
        let mut h = body(header2(&[2, 2, 2], 2, 8, false, false));
        h[4] = b'x';
        assert!(err(&h, "a.nii").contains("magic"));
        let mut f = header2(&[3, 2, 2], 4, 16, true, false);
        f.extend((0..12u8).flat_map(|v| [0, v]));
        fuzz("n2.nii", &f, 300, 21, &[]);
        fuzz("n2.nii.gz", &gz(&f), 150, 22, &[]);
    }

    /// A bad NIfTI-1 magic is named at its field; a quaternion of no rotation and an
    /// infinite slope are read as nifti1_io and nibabel read them, with a note each.
    #[test]
    fn a_bad_magic_a_non_unit_quaternion_and_an_infinite_slope_are_said() {
        let mut h = header(&[2, 2, 2], 2, 8, false, 0.0, 0.0, false);
        h.extend([1u8; 8]);
        h[344..348].copy_from_slice(b"xx+1");
        let e = load(&test_file("m.nii", &h), &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("at byte 344") && e.contains("NIfTI-1 magic must be"),
            "{e}"
        );
        h[344..348].copy_from_slice(b"n+1\0");
        for at in [256, 260, 264] {
            h[at..at + 4].copy_from_slice(&0.9f32.to_le_bytes());
        }
        h[112..116].copy_from_slice(&f32::INFINITY.to_le_bytes());
        let f = test_file("q.nii", &h);
        let l = load(&f, &LoadOptions::default()).unwrap();
        let notes = l.meta.notes.join(" | ");
        assert!(notes.contains("b²+c²+d² = 2.4300 > 1"), "{notes}");
        assert!(
            notes.contains("scl_slope is inf: taken as no scaling"),
            "{notes}"
        );
        assert_eq!(l.field.voxel_type(), VoxelType::U8);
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
        assert_eq!((i.min, i.max), (Some(0.0), Some(1162.0)));
        let mean = i.mean.unwrap();
        assert!(close(mean, 172.9081, 5e-5), "{mean}");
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

    #[test]
    fn gzip_cut_inside_the_header_names_the_byte() {
        let mut f = header(&[3, 2, 2], 2, 8, false, 1.0, 0.0, true);
        f.extend(0..12u8);
        let z = gz(&f);
        assert!(z.len() > 40, "{}", z.len());
        for cut in [12, z.len() / 2] {
            let e = load(&test_file("c.nii.gz", &z[..cut]), &LoadOptions::default())
                .unwrap_err()
                .to_string();
            assert!(e.contains(&format!("at byte {cut}")), "{cut}: {e}");
            assert!(!e.contains("at byte 0"), "{e}");
        }
    }
}
