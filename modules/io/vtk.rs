//! VTK readers: legacy `STRUCTURED_POINTS` (`.vtk`) and XML `ImageData` (`.vti`).
//!
//! References: "VTK File Formats" (<https://docs.vtk.org/en/latest/design_documents/VTKFileFormats.html>)
//! and the vtkXMLDataParser / vtkDataReader behaviour for the binary layouts.
//!
//! Hand-written on purpose: `vtkio` 0.7 is an rc with a full XML and mesh model for what is, for
//! image data, a handful of tags; this subset is small enough to check line by line.
//!
//! Legacy: ASCII or BINARY (big-endian, as the format fixes), `DIMENSIONS`, `SPACING` /
//! `ASPECT_RATIO`, `ORIGIN`; the point scalars are the first 1-component `SCALARS` or
//! `COLOR_SCALARS` of `POINT_DATA` (vtkDataReader's rule; COLOR_SCALARS are unsigned char in
//! binary files and floats 0–1 standing for `round(255·v)` in ASCII ones, which is how VTK
//! writes a uint8 volume), else its first 1-component `FIELD` array; every numeric type
//! (`long` read as 8 bytes, LP64). Everything else is skipped by its declared size (ASCII:
//! tokens, binary: bytes), as VTK writes it: dataset-level `FIELD` blocks (ParaView's
//! `TimeValue`) before or after `DIMENSIONS`, `CELL_DATA` (VTK writes it before the point
//! data) and other attributes (`VECTORS`, `NORMALS`, `TENSORS`, `TEXTURE_COORDINATES`,
//! `LOOKUP_TABLE`, `METADATA`); the node's notes list what was skipped.
//!
//! XML: `VTKFile type="ImageData"`, `byte_order`, `header_type` (UInt32/UInt64), compressor
//! none or `vtkZLibDataCompressor`; one `Piece`; the `PointData` array named by its
//! `Scalars` attribute, else the first 1-component one; `format` ascii, binary (base64,
//! header and data encoded together or apart) and appended (raw or base64). `WholeExtent`,
//! `Origin`, `Spacing` and `Direction` (row-major) give the geometry; world = Origin +
//! Direction·(index · spacing), with the extent's start folded into the origin.

use super::common::{self, ByteOrder, Bytes, DiskType, Encoding, Parsed, Payload};
use super::error::IoError;
use super::formats::Format;
use crate::data::IDENTITY3;
use base64::Engine;
use std::path::Path;

fn legacy_type(s: &str) -> Option<DiskType> {
    Some(match s.to_ascii_lowercase().as_str() {
        "unsigned_char" | "vtktypeuint8" => DiskType::U8,
        "char" | "signed_char" | "vtktypeint8" => DiskType::I8,
        "unsigned_short" | "vtktypeuint16" => DiskType::U16,
        "short" | "vtktypeint16" => DiskType::I16,
        "unsigned_int" | "vtktypeuint32" => DiskType::U32,
        "int" | "vtktypeint32" => DiskType::I32,
        "unsigned_long" | "vtktypeuint64" => DiskType::U64,
        "long" | "vtktypeint64" | "vtkidtype" => DiskType::I64,
        "float" | "vtktypefloat32" => DiskType::F32,
        "double" | "vtktypefloat64" => DiskType::F64,
        _ => return None,
    })
}

pub(crate) fn parse_legacy(path: &Path) -> Result<Parsed, IoError> {
    let bytes = common::map_file(path)?;
    let b: &[u8] = &bytes;
    let syn = |l: usize, m: String| IoError::syntax(path, l, 1, m);
    let (l1, mut pos) = common::next_line(b, 0).ok_or_else(|| syn(1, "empty file".into()))?;
    if !l1.starts_with(b"# vtk DataFile") {
        return Err(syn(1, "expected `# vtk DataFile Version x.y`".into()));
    }
    let (_, p2) = common::next_line(b, pos).ok_or_else(|| syn(2, "missing title line".into()))?;
    let (l3, p3) =
        common::next_line(b, p2).ok_or_else(|| syn(3, "missing ASCII/BINARY line".into()))?;
    pos = p3;
    let binary = match String::from_utf8_lossy(l3)
        .trim()
        .to_ascii_uppercase()
        .as_str()
    {
        "ASCII" => false,
        "BINARY" => true,
        o => return Err(syn(3, format!("expected ASCII or BINARY, found `{o}`"))),
    };
    let mut lineno = 3;
    let (mut dims, mut spacing, mut origin) = (None, [1.0; 3], [0.0; 3]);
    let mut npoints: Option<usize> = None;
    let mut ncells: Option<usize> = None;
    let mut section = Section::Dataset;
    let mut notes = Vec::new();
    let mut skipped: Vec<String> = Vec::new();
    let mut found: Option<Found> = None;
    // Skips the data of an array at `pos` (binary: `count` samples of `size` bytes; ASCII:
    // `count` tokens), counting the lines it spans.
    let skip = |pos: &mut usize, lineno: &mut usize, count: u64, size: usize, what: &str| {
        let end = skip_values(path, b, *pos, count, size, binary, what)?;
        *lineno += b[*pos..end].iter().filter(|&&c| c == b'\n').count();
        *pos = end;
        Ok::<(), IoError>(())
    };
    'sections: while let Some((line, next)) = common::next_line(b, pos) {
        lineno += 1;
        pos = next;
        let text = String::from_utf8_lossy(line);
        let t: Vec<&str> = text.split_whitespace().collect();
        let Some(kw) = t.first() else { continue };
        let here = lineno;
        let shown = || common::printable(line, 60);
        let nums = |n: usize| -> Result<Vec<f64>, IoError> {
            let v: Option<Vec<f64>> = t[1..].iter().map(|x| x.parse().ok()).collect();
            match v {
                Some(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(v),
                _ => Err(syn(
                    here,
                    format!("expected `{kw}` and {n} numbers, found `{}`", shown()),
                )),
            }
        };
        // The whole number `t[i]` (a count or size).
        let count = |i: usize| -> Result<usize, IoError> {
            t.get(i)
                .and_then(|x| x.parse::<usize>().ok())
                .filter(|&c| c <= 1 << 50)
                .ok_or_else(|| {
                    syn(
                        here,
                        format!("expected a count ≥ 0 as word {} of `{}`", i + 1, shown()),
                    )
                })
        };
        let ty_at = |i: usize| -> Result<DiskType, IoError> {
            let name = t.get(i).copied().unwrap_or("");
            legacy_type(name).ok_or_else(|| {
                if ["bit", "string", "utf8_string", "variant"].contains(&name) {
                    IoError::unsupported(
                        path,
                        format!("line {here}: array of type `{name}` (only numeric arrays are read or skipped)"),
                    )
                } else {
                    syn(
                        here,
                        format!("expected a numeric VTK type in `{}`", shown()),
                    )
                }
            })
        };
        // Tuples of an attribute array in the current section.
        let tuples = |what: &str| -> Result<usize, IoError> {
            match section {
                Section::Point => Ok(npoints.unwrap_or(0)),
                Section::Cell => Ok(ncells.unwrap_or(0)),
                Section::Dataset => Err(IoError::unsupported(
                    path,
                    format!("line {here}: {what} outside POINT_DATA / CELL_DATA"),
                )),
            }
        };
        let upper = kw.to_ascii_uppercase();
        match upper.as_str() {
            "DATASET"
                if t.get(1).map(|s| s.to_ascii_uppercase()) != Some("STRUCTURED_POINTS".into()) =>
            {
                return Err(IoError::unsupported(
                    path,
                    format!(
                        "line {lineno}: `{}` (only DATASET STRUCTURED_POINTS)",
                        shown()
                    ),
                ));
            }
            "DIMENSIONS" => {
                let v = nums(3)?;
                if v.iter().any(|&x| x < 1.0 || x.fract() != 0.0 || x > 1e12) {
                    return Err(syn(
                        lineno,
                        format!("dimensions must be integers ≥ 1, found `{}`", shown()),
                    ));
                }
                dims = Some([v[0] as usize, v[1] as usize, v[2] as usize]);
            }
            "SPACING" | "ASPECT_RATIO" => {
                let v = nums(3)?;
                // Negative is a flipped axis (VTK itself draws it so); zero has no geometry.
                if v.iter().any(|&x| x == 0.0 || !x.is_finite()) {
                    return Err(syn(
                        lineno,
                        format!("spacing must be finite and non-zero, found `{}`", shown()),
                    ));
                }
                spacing = [v[0], v[1], v[2]];
            }
            "ORIGIN" => {
                let v = nums(3)?;
                origin = [v[0], v[1], v[2]];
            }
            "POINT_DATA" => {
                npoints = Some(count(1)?);
                section = Section::Point;
            }
            "CELL_DATA" => {
                ncells = Some(count(1)?);
                section = Section::Cell;
            }
            "SCALARS" => {
                let ty = ty_at(2)?;
                let nc = match t.get(3) {
                    Some(x) => x
                        .parse::<usize>()
                        .ok()
                        .filter(|n| (1..=4).contains(n))
                        .ok_or_else(|| {
                            syn(
                                lineno,
                                format!("expected 1 to 4 components in `{}`", shown()),
                            )
                        })?,
                    None => 1,
                };
                // The keyword in any case, as the other keywords (vtkDataReader lower-cases
                // what it reads): a `lookup_table default` line read as voxels had shifted
                // the data by its length.
                let rest = &b[pos.min(b.len())..];
                let rest = &rest[rest
                    .iter()
                    .position(|c| !matches!(c, b' ' | b'\t'))
                    .unwrap_or(rest.len())..];
                if rest.len() >= 12 && rest[..12].eq_ignore_ascii_case(b"LOOKUP_TABLE") {
                    pos = common::next_line(b, pos).map(|x| x.1).unwrap_or(b.len());
                    lineno += 1;
                }
                // The first SCALARS / COLOR_SCALARS of the point data are the active scalars
                // (vtkDataReader's rule); SCALARS before any POINT_DATA are taken as point data.
                if section != Section::Cell {
                    if nc != 1 {
                        return Err(IoError::unsupported(
                            path,
                            format!("line {lineno}: SCALARS with {nc} components"),
                        ));
                    }
                    found = Some(Found {
                        disk: ty,
                        start: pos,
                        color: false,
                    });
                    break 'sections;
                }
                let n = tuples("SCALARS")? as u64 * nc as u64;
                skip(&mut pos, &mut lineno, n, ty.size(), "SCALARS")?;
                skipped.push(format!("cell SCALARS `{}`", t.get(1).unwrap_or(&"")));
            }
            "COLOR_SCALARS" => {
                // Binary: unsigned char; ASCII: floats in [0, 1] (value / 255), VTK's rule.
                let nc = count(2)?;
                if section != Section::Cell {
                    if nc != 1 {
                        return Err(IoError::unsupported(
                            path,
                            format!("line {lineno}: COLOR_SCALARS with {nc} components (RGB/RGBA colour data; only a 1-component, grey-value array is read)"),
                        ));
                    }
                    found = Some(Found {
                        disk: DiskType::U8,
                        start: pos,
                        color: true,
                    });
                    break 'sections;
                }
                let n = tuples("COLOR_SCALARS")? as u64 * nc as u64;
                skip(&mut pos, &mut lineno, n, 1, "COLOR_SCALARS")?;
                skipped.push(format!("cell COLOR_SCALARS `{}`", t.get(1).unwrap_or(&"")));
            }
            "LOOKUP_TABLE" => {
                // A table of `size` RGBA entries (binary: unsigned char; ASCII: floats).
                let n = count(2)? as u64 * 4;
                skip(&mut pos, &mut lineno, n, 1, "LOOKUP_TABLE")?;
            }
            "VECTORS" | "NORMALS" | "TENSORS" | "TENSORS6" | "TEXTURE_COORDINATES" => {
                let (per, ti) = match upper.as_str() {
                    "TENSORS" => (9, 2),
                    "TENSORS6" => (6, 2),
                    "TEXTURE_COORDINATES" => (count(2)?, 3),
                    _ => (3, 2),
                };
                let ty = ty_at(ti)?;
                let n = tuples(kw)? as u64 * per as u64;
                skip(&mut pos, &mut lineno, n, ty.size(), kw)?;
                skipped.push(format!("{} `{}`", kw, t.get(1).unwrap_or(&"")));
            }
            "FIELD" => {
                let narrays = count(2)?;
                for _ in 0..narrays {
                    // Array header `name ncomp ntuples type` (blank lines and METADATA between).
                    let (al, an) = loop {
                        let (al, an) = common::next_line(b, pos).ok_or_else(|| {
                            syn(
                                lineno + 1,
                                format!(
                                    "FIELD `{}`: the file ends before its {narrays} arrays",
                                    t.get(1).unwrap_or(&"")
                                ),
                            )
                        })?;
                        lineno += 1;
                        pos = an;
                        if al.iter().all(|c| c.is_ascii_whitespace()) {
                            continue;
                        }
                        if al.starts_with(b"METADATA") {
                            skip_metadata(b, &mut pos, &mut lineno);
                            continue;
                        }
                        break (al, an);
                    };
                    let at = String::from_utf8_lossy(al);
                    let a: Vec<&str> = at.split_whitespace().collect();
                    let dims_of = |x: &str| x.parse::<u64>().ok().filter(|&n| n <= 1 << 50);
                    let (Some(nc), Some(nt), true) = (
                        a.get(1).and_then(|x| dims_of(x)),
                        a.get(2).and_then(|x| dims_of(x)),
                        a.len() == 4,
                    ) else {
                        return Err(syn(
                            lineno,
                            format!(
                                "expected a FIELD array `name components tuples type`, found `{}`",
                                common::printable(al, 60)
                            ),
                        ));
                    };
                    let ty = legacy_type(a[3]).ok_or_else(|| {
                        IoError::unsupported(
                            path,
                            format!("line {lineno}: FIELD array `{}` of type `{}` (only numeric arrays are read or skipped)", a[0], a[3]),
                        )
                    })?;
                    if section == Section::Point && nc == 1 && Some(nt as usize) == npoints {
                        notes.push(format!("FIELD array `{}` read as the scalars", a[0]));
                        found = Some(Found {
                            disk: ty,
                            start: an,
                            color: false,
                        });
                        break 'sections;
                    }
                    skip(
                        &mut pos,
                        &mut lineno,
                        nc.saturating_mul(nt),
                        ty.size(),
                        a[0],
                    )?;
                    skipped.push(format!(
                        "{}FIELD array `{}`",
                        match section {
                            Section::Dataset => "dataset ",
                            Section::Cell => "cell ",
                            Section::Point => "point ",
                        },
                        a[0]
                    ));
                }
            }
            "METADATA" => skip_metadata(b, &mut pos, &mut lineno),
            _ => {}
        }
    }
    if !skipped.is_empty() {
        notes.push(format!("skipped: {}", skipped.join(", ")));
    }
    let dims = dims.ok_or_else(|| IoError::invalid(path, "no DIMENSIONS line"))?;
    if found.is_none() && ncells.is_some() && npoints.is_none() {
        return Err(IoError::unsupported(
            path,
            "only CELL_DATA arrays (cell-centred data), no POINT_DATA scalars",
        ));
    }
    let Found { disk, start, color } = found.ok_or_else(|| {
        IoError::invalid(
            path,
            "no point scalars (POINT_DATA with SCALARS, COLOR_SCALARS or a 1-component FIELD array)",
        )
    })?;
    let n = crate::data::checked_voxel_count(dims)
        .ok_or_else(|| IoError::invalid(path, format!("DIMENSIONS {dims:?} overflow")))?;
    if let Some(np) = npoints {
        if np != n {
            return Err(IoError::invalid(
                path,
                format!(
                    "POINT_DATA {np} does not match DIMENSIONS {} = {n}",
                    common::dims_str(&dims)
                ),
            ));
        }
    }
    if disk == DiskType::I64 || disk == DiskType::U64 {
        notes.push("VTK `long` read as 8 bytes (LP64)".into());
    }
    let (payload, offset, order) = if binary {
        (bytes, start, ByteOrder::Big)
    } else if color {
        // ASCII COLOR_SCALARS are floats in [0, 1]; VTK stores (unsigned char)(255·v + 0.5).
        let (v, _) = common::parse_ascii(path, b, start, DiskType::F32, n)?;
        let mut clamped = 0usize;
        let u: Vec<u8> = v
            .chunks_exact(4)
            .map(|c| {
                let x = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
                if !(0.0..=1.0).contains(&x) {
                    clamped += 1;
                }
                (255.0 * f64::from(x.clamp(0.0, 1.0)) + 0.5) as u8
            })
            .collect();
        if clamped > 0 {
            notes.push(format!(
                "{clamped} COLOR_SCALARS value(s) outside [0, 1] clamped"
            ));
        }
        (Bytes::Owned(u), 0, ByteOrder::Little)
    } else {
        let (v, _) = common::parse_ascii(path, b, start, disk, n)?;
        (Bytes::Owned(v), 0, ByteOrder::Little)
    };
    let mut direction = IDENTITY3;
    fold_negative_spacing(&mut spacing, &mut direction, &mut notes);
    Ok(Parsed {
        format: Format::VtkLegacy,
        dims,
        frames: 1,
        disk,
        byte_order: (binary && disk.size() > 1).then_some(ByteOrder::Big),
        spacing,
        origin,
        orientation: if direction == IDENTITY3 {
            "none".into()
        } else {
            "negative SPACING (a flipped axis)".into()
        },
        direction,
        rescale: None,
        payload: Payload {
            bytes: payload,
            offset,
            encoding: Encoding::Raw,
            skip: 0,
            order,
            file: path.to_path_buf(),
        },
        decoded: None,
        notes,
        unit: None,
        space: None,
    })
}

/// Where the legacy reader is: before any attribute data, in POINT_DATA or in CELL_DATA.
#[derive(Clone, Copy, PartialEq)]
enum Section {
    Dataset,
    Point,
    Cell,
}

/// The point scalars found: stored type, first data byte, and whether they are
/// COLOR_SCALARS (ASCII: floats 0–1 standing for unsigned chars).
struct Found {
    disk: DiskType,
    start: usize,
    color: bool,
}

/// Skips `count` values at `pos`: `count · size` bytes in a binary file, `count` whitespace-
/// separated tokens in an ASCII one. Returns where they end, or an error naming where the
/// file ran out (nothing is allocated for the claimed count).
fn skip_values(
    path: &Path,
    b: &[u8],
    pos: usize,
    count: u64,
    size: usize,
    binary: bool,
    what: &str,
) -> Result<usize, IoError> {
    let pos = pos.min(b.len());
    if binary {
        let left = (b.len() - pos) as u64;
        return match count.checked_mul(size as u64).filter(|&n| n <= left) {
            Some(n) => Ok(pos + n as usize),
            None => Err(IoError::data(
                path,
                pos as u64,
                format!(
                    "`{what}`: {count} values of {size} byte(s) run past the end of the file ({left} bytes left)"
                ),
            )),
        };
    }
    let mut i = pos;
    let mut n = 0u64;
    while n < count {
        while i < b.len() && b[i].is_ascii_whitespace() {
            i += 1;
        }
        if i >= b.len() {
            let (l, c) = common::line_col(b, i);
            return Err(IoError::syntax(
                path,
                l,
                c,
                format!("`{what}`: the file ends after {n} of its {count} values"),
            ));
        }
        let s0 = i;
        while i < b.len() && !b[i].is_ascii_whitespace() {
            i += 1;
        }
        // A keyword where a value should be: the count is wrong (VTK fails here too).
        if std::str::from_utf8(&b[s0..i])
            .ok()
            .and_then(|t| t.parse::<f64>().ok())
            .is_none()
        {
            let (l, c) = common::line_col(b, s0);
            return Err(IoError::syntax(
                path,
                l,
                c,
                format!(
                    "`{what}`: expected value {} of {count}, found `{}`",
                    n + 1,
                    common::printable(&b[s0..i], 30)
                ),
            ));
        }
        n += 1;
    }
    Ok(i)
}

/// Skips a `METADATA` block (VTK 5.1 writers: `INFORMATION n` and key lines) up to and
/// including the blank line that ends it.
fn skip_metadata(b: &[u8], pos: &mut usize, lineno: &mut usize) {
    while let Some((l, next)) = common::next_line(b, *pos) {
        *pos = next;
        *lineno += 1;
        if l.iter().all(|c| c.is_ascii_whitespace()) {
            break;
        }
    }
}

/// One XML start tag: its attributes, where it starts and where its `>` ends.
struct Tag {
    attrs: Vec<(String, String)>,
    start: usize,
    end: usize,
    empty: bool,
}

impl Tag {
    fn get(&self, k: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|(a, _)| a == k)
            .map(|(_, v)| v.as_str())
    }
}

/// Finds the next `<name …>` start tag in `b[from..to]`.
fn find_tag(b: &[u8], from: usize, to: usize, name: &str) -> Option<Tag> {
    let pat = format!("<{name}");
    let mut i = from;
    while i < to {
        let k = b[i..to]
            .windows(pat.len())
            .position(|w| w == pat.as_bytes())?
            + i;
        let after = b.get(k + pat.len()).copied().unwrap_or(b'>');
        if after.is_ascii_whitespace() || after == b'>' || after == b'/' {
            let close = b[k..to].iter().position(|&c| c == b'>')? + k;
            let inner = String::from_utf8_lossy(&b[k + pat.len()..close]).into_owned();
            let empty = inner.trim_end().ends_with('/');
            return Some(Tag {
                attrs: attrs(&inner),
                start: k,
                end: close + 1,
                empty,
            });
        }
        i = k + 1;
    }
    None
}

fn attrs(s: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut rest = s;
    while let Some(eq) = rest.find('=') {
        let key = rest[..eq].trim().to_string();
        let after = rest[eq + 1..].trim_start();
        let Some(q) = after.chars().next().filter(|c| *c == '"' || *c == '\'') else {
            break;
        };
        let Some(end) = after[1..].find(q) else { break };
        out.push((key, after[1..1 + end].to_string()));
        rest = &after[end + 2..];
    }
    out
}

fn xml_type(s: &str) -> Option<DiskType> {
    Some(match s {
        "Int8" | "Char" => DiskType::I8,
        "UInt8" => DiskType::U8,
        "Int16" => DiskType::I16,
        "UInt16" => DiskType::U16,
        "Int32" => DiskType::I32,
        "UInt32" => DiskType::U32,
        "Int64" => DiskType::I64,
        "UInt64" => DiskType::U64,
        "Float32" => DiskType::F32,
        "Float64" => DiskType::F64,
        _ => return None,
    })
}

/// Decodes base64 that may be several padded pieces back to back (VTK encodes the block
/// header and the data separately when compressing).
fn base64_pieces(file: &Path, at: usize, text: &[u8]) -> Result<Vec<u8>, IoError> {
    use base64::engine::{
        general_purpose::GeneralPurpose, DecodePaddingMode, GeneralPurposeConfig,
    };
    let eng = GeneralPurpose::new(
        &base64::alphabet::STANDARD,
        GeneralPurposeConfig::new()
            .with_decode_padding_mode(DecodePaddingMode::Indifferent)
            .with_decode_allow_trailing_bits(true),
    );
    let clean: Vec<u8> = text
        .iter()
        .copied()
        .filter(|c| !c.is_ascii_whitespace())
        .collect();
    let mut out = Vec::with_capacity(clean.len() / 4 * 3 + 3);
    let mut s = 0;
    while s < clean.len() {
        let mut e = s;
        while e < clean.len() && clean[e] != b'=' {
            e += 1;
        }
        while e < clean.len() && clean[e] == b'=' {
            e += 1;
        }
        eng.decode_vec(&clean[s..e], &mut out).map_err(|err| {
            IoError::data(
                file,
                at as u64,
                format!("base64 data does not decode: {err}"),
            )
        })?;
        s = e;
    }
    Ok(out)
}

/// Reads a VTK binary block (header + data): uncompressed `[nbytes][data]`, or zlib
/// `[nblocks][blocksize][lastsize][csize…][blocks…]`. Returns (decoded bytes or a sub-range).
enum Block {
    Range(usize, usize),
    Owned(Vec<u8>),
}

fn read_block(
    file: &Path,
    at: usize,
    raw: &[u8],
    hs: usize,
    order: ByteOrder,
    zlib: bool,
    expected: usize,
) -> Result<Block, IoError> {
    let word = |i: usize| -> Result<u64, IoError> {
        let s = raw
            .get(i * hs..(i + 1) * hs)
            .ok_or_else(|| IoError::data(file, (at + i * hs) as u64, "truncated block header"))?;
        let mut a = [0u8; 8];
        if order == ByteOrder::Big {
            a[8 - hs..].copy_from_slice(s);
            Ok(u64::from_be_bytes(a))
        } else {
            a[..hs].copy_from_slice(s);
            Ok(u64::from_le_bytes(a))
        }
    };
    if !zlib {
        let n = word(0)?;
        if n != expected as u64 {
            return Err(IoError::data(
                file,
                at as u64,
                format!("data block holds {n} bytes, the extent and type need {expected}"),
            ));
        }
        if raw.len() < hs + expected {
            return Err(IoError::data(
                file,
                (at + hs) as u64,
                format!(
                    "truncated: expected {expected} bytes of data, {} remain",
                    raw.len().saturating_sub(hs)
                ),
            ));
        }
        return Ok(Block::Range(hs, hs + expected));
    }
    let nb = word(0)? as usize;
    let bs = word(1)? as usize;
    let last = word(2)? as usize;
    if nb == 0 || bs == 0 || nb > raw.len() / hs {
        return Err(IoError::data(
            file,
            at as u64,
            format!("compressed header: {nb} blocks of {bs} bytes is impossible here"),
        ));
    }
    let last_size = if last == 0 { bs } else { last };
    let total = (nb - 1)
        .checked_mul(bs)
        .and_then(|t| t.checked_add(last_size));
    if total != Some(expected) {
        return Err(IoError::data(
            file,
            at as u64,
            format!(
                "compressed blocks hold {} bytes, the extent and type need {expected}",
                total.map_or("more than 2^64".to_string(), |t| t.to_string())
            ),
        ));
    }
    let mut pos = hs * (3 + nb);
    let mut out = Vec::with_capacity(expected.min(raw.len().saturating_mul(1032)));
    for k in 0..nb {
        let c = word(3 + k)? as usize;
        let end = pos
            .checked_add(c)
            .filter(|&e| e <= raw.len())
            .ok_or_else(|| {
                IoError::data(
                    file,
                    (at + pos) as u64,
                    format!("compressed block {k} ({c} bytes) runs past the end of the data"),
                )
            })?;
        let want = if k + 1 == nb { last_size } else { bs };
        let v = common::inflate_capped(file, at + pos, &raw[pos..end], want)?;
        if v.len() != want {
            return Err(IoError::data(
                file,
                (at + pos) as u64,
                format!(
                    "compressed block {k} inflates to {} bytes, expected {want}",
                    v.len()
                ),
            ));
        }
        out.extend_from_slice(&v);
        pos = end;
    }
    Ok(Block::Owned(out))
}

pub(crate) fn parse_vti(path: &Path) -> Result<Parsed, IoError> {
    let bytes = common::map_file(path)?;
    let b: &[u8] = &bytes;
    let appended = b.windows(13).position(|w| w == b"<AppendedData");
    let hend = appended.unwrap_or(b.len());
    let lc = |pos: usize| common::line_col(b, pos);
    let bad = |pos: usize, m: String| {
        let (l, c) = lc(pos);
        IoError::syntax(path, l, c, m)
    };
    let vf = find_tag(b, 0, hend, "VTKFile")
        .ok_or_else(|| IoError::invalid(path, "no <VTKFile> element"))?;
    match vf.get("type") {
        Some("ImageData") => {}
        t => {
            return Err(IoError::unsupported(
                path,
                format!("VTKFile type {t:?} (only ImageData)"),
            ))
        }
    }
    let order = match vf.get("byte_order").unwrap_or("LittleEndian") {
        "LittleEndian" => ByteOrder::Little,
        "BigEndian" => ByteOrder::Big,
        o => {
            return Err(bad(
                vf.start,
                format!("byte_order must be LittleEndian or BigEndian, found `{o}`"),
            ))
        }
    };
    let hs = match vf.get("header_type").unwrap_or("UInt32") {
        "UInt32" => 4,
        "UInt64" => 8,
        o => {
            return Err(bad(
                vf.start,
                format!("header_type must be UInt32 or UInt64, found `{o}`"),
            ))
        }
    };
    let zlib = match vf.get("compressor") {
        None | Some("") => false,
        Some("vtkZLibDataCompressor") => true,
        Some(c) => {
            return Err(IoError::unsupported(
                path,
                format!("compressor {c} (only vtkZLibDataCompressor)"),
            ))
        }
    };
    let im = find_tag(b, vf.end, hend, "ImageData")
        .ok_or_else(|| IoError::invalid(path, "no <ImageData> element"))?;
    let nums = |t: &Tag, k: &str, n: usize| -> Result<Option<Vec<f64>>, IoError> {
        match t.get(k) {
            None => Ok(None),
            Some(v) => match common::parse_f64s(v) {
                Some(x) if x.len() == n && x.iter().all(|y| y.is_finite()) => Ok(Some(x)),
                _ => Err(bad(
                    t.start,
                    format!("{k} must be {n} finite numbers, found `{v}`"),
                )),
            },
        }
    };
    let ext = nums(&im, "WholeExtent", 6)?
        .ok_or_else(|| bad(im.start, "ImageData lacks WholeExtent".into()))?;
    let mut dims = [0usize; 3];
    for a in 0..3 {
        let (lo, hi) = (ext[2 * a], ext[2 * a + 1]);
        if lo.fract() != 0.0 || hi.fract() != 0.0 || hi < lo || hi - lo > 1e12 {
            return Err(bad(
                im.start,
                format!("WholeExtent must be integer pairs lo ≤ hi, found {ext:?}"),
            ));
        }
        dims[a] = (hi - lo) as usize + 1;
    }
    let spacing = nums(&im, "Spacing", 3)?
        .map(|v| [v[0], v[1], v[2]])
        .unwrap_or([1.0; 3]);
    let o = nums(&im, "Origin", 3)?
        .map(|v| [v[0], v[1], v[2]])
        .unwrap_or([0.0; 3]);
    let direction = nums(&im, "Direction", 9)?
        .map(|v| [[v[0], v[1], v[2]], [v[3], v[4], v[5]], [v[6], v[7], v[8]]])
        .unwrap_or(IDENTITY3);
    let shift = [
        ext[0] * spacing[0],
        ext[2] * spacing[1],
        ext[4] * spacing[2],
    ];
    let origin = [0, 1, 2].map(|r| o[r] + (0..3).map(|c| direction[r][c] * shift[c]).sum::<f64>());
    let piece = find_tag(b, im.end, hend, "Piece")
        .ok_or_else(|| IoError::invalid(path, "no <Piece> element"))?;
    if find_tag(b, piece.end, hend, "Piece").is_some() {
        return Err(IoError::unsupported(path, "more than one Piece"));
    }
    if let Some(pe) = nums(&piece, "Extent", 6)? {
        if pe != ext {
            return Err(IoError::unsupported(
                path,
                format!("Piece Extent {pe:?} differs from WholeExtent {ext:?}"),
            ));
        }
    }
    let pd = find_tag(b, piece.end, hend, "PointData");
    let pd_end = pd
        .as_ref()
        .and_then(|t| {
            b[t.end..hend]
                .windows(12)
                .position(|w| w == b"</PointData>")
                .map(|k| k + t.end)
        })
        .unwrap_or(hend);
    let mut arrays = Vec::new();
    if let Some(pd) = &pd {
        if !pd.empty {
            let mut at = pd.end;
            while let Some(t) = find_tag(b, at, pd_end, "DataArray") {
                at = t.end;
                arrays.push(t);
            }
        }
    }
    let want_name = pd
        .as_ref()
        .and_then(|t| t.get("Scalars").map(|s| s.to_string()));
    let one = |t: &&Tag| t.get("NumberOfComponents").unwrap_or("1") == "1";
    let arr = match &want_name {
        Some(n) => arrays.iter().find(|t| t.get("Name") == Some(n.as_str())),
        None => None,
    }
    .or_else(|| arrays.iter().find(one))
    .ok_or_else(|| {
        if find_tag(b, piece.end, hend, "CellData")
            .map(|t| !t.empty)
            .unwrap_or(false)
            && arrays.is_empty()
        {
            IoError::unsupported(path, "only CellData arrays (cell-centred data)")
        } else {
            IoError::invalid(path, "no 1-component PointData DataArray")
        }
    })?;
    if !one(&arr) {
        return Err(IoError::unsupported(
            path,
            format!(
                "array `{}` has {} components",
                arr.get("Name").unwrap_or("(unnamed)"),
                arr.get("NumberOfComponents").unwrap_or("?")
            ),
        ));
    }
    let tname = arr.get("type").unwrap_or("");
    let disk = xml_type(tname)
        .ok_or_else(|| bad(arr.start, format!("unknown DataArray type `{tname}`")))?;
    let n = crate::data::checked_voxel_count(dims)
        .ok_or_else(|| IoError::invalid(path, "extent overflows"))?;
    let expected = n
        .checked_mul(disk.size())
        .ok_or_else(|| IoError::invalid(path, "extent overflows"))?;
    let content_end = |from: usize| {
        b[from..hend]
            .windows(12)
            .position(|w| w == b"</DataArray>")
            .map(|k| k + from)
            .unwrap_or(hend)
    };
    let mut notes = Vec::new();
    if let Some(name) = arr.get("Name") {
        notes.push(format!("array `{name}`"));
    }
    let (payload, offset, porder, byte_order) = match arr.get("format").unwrap_or("ascii") {
        "ascii" => {
            let (v, _) = common::parse_ascii(path, &b[..content_end(arr.end)], arr.end, disk, n)?;
            (Bytes::Owned(v), 0, ByteOrder::Little, None)
        }
        "binary" => {
            let dec = base64_pieces(path, arr.end, &b[arr.end..content_end(arr.end)])?;
            match read_block(path, arr.end, &dec, hs, order, zlib, expected)? {
                Block::Range(s, e) => (Bytes::Owned(dec[s..e].to_vec()), 0, order, Some(order)),
                Block::Owned(v) => (Bytes::Owned(v), 0, order, Some(order)),
            }
        }
        "appended" => {
            let ap = appended.ok_or_else(|| {
                bad(
                    arr.start,
                    "format=\"appended\" but no <AppendedData>".into(),
                )
            })?;
            let at = find_tag(b, ap, b.len(), "AppendedData")
                .ok_or_else(|| bad(ap, "malformed <AppendedData>".into()))?;
            let us = b[at.end..]
                .iter()
                .position(|&c| c == b'_')
                .map(|k| k + at.end + 1)
                .ok_or_else(|| bad(at.end, "AppendedData lacks its `_` marker".into()))?;
            let off: usize = arr
                .get("offset")
                .unwrap_or("0")
                .trim()
                .parse()
                .map_err(|_| bad(arr.start, format!("bad offset {:?}", arr.get("offset"))))?;
            let start = us
                .checked_add(off)
                .filter(|&s| s <= b.len())
                .ok_or_else(|| {
                    IoError::data(
                        path,
                        us as u64,
                        format!("appended offset {off} is past the end of the file"),
                    )
                })?;
            match at.get("encoding").unwrap_or("raw") {
                "raw" => match read_block(path, start, &b[start..], hs, order, zlib, expected)? {
                    Block::Range(s, _) => (bytes, start + s, order, Some(order)),
                    Block::Owned(v) => (Bytes::Owned(v), 0, order, Some(order)),
                },
                "base64" => {
                    let end = b[start..]
                        .iter()
                        .position(|&c| c == b'<')
                        .map(|k| k + start)
                        .unwrap_or(b.len());
                    let dec = base64_pieces(path, start, &b[start..end])?;
                    match read_block(path, start, &dec, hs, order, zlib, expected)? {
                        Block::Range(s, e) => {
                            (Bytes::Owned(dec[s..e].to_vec()), 0, order, Some(order))
                        }
                        Block::Owned(v) => (Bytes::Owned(v), 0, order, Some(order)),
                    }
                }
                e => {
                    return Err(bad(
                        at.start,
                        format!("AppendedData encoding must be raw or base64, found `{e}`"),
                    ))
                }
            }
        }
        f => {
            return Err(bad(
                arr.start,
                format!("DataArray format must be ascii, binary or appended, found `{f}`"),
            ))
        }
    };
    let (mut spacing, mut direction) = (spacing, direction);
    if spacing.iter().any(|&x| x == 0.0 || !x.is_finite()) {
        return Err(IoError::invalid(
            path,
            format!("Spacing must be finite and non-zero, found {spacing:?}"),
        ));
    }
    fold_negative_spacing(&mut spacing, &mut direction, &mut notes);
    let orientation = if direction == IDENTITY3 {
        "none".to_string()
    } else {
        "VTK ImageData Direction".to_string()
    };
    Ok(Parsed {
        format: Format::Vti,
        dims,
        frames: 1,
        disk,
        byte_order: byte_order.filter(|_| disk.size() > 1),
        spacing,
        origin,
        direction,
        orientation,
        rescale: None,
        payload: Payload {
            bytes: payload,
            offset,
            encoding: Encoding::Raw,
            skip: 0,
            order: porder,
            file: path.to_path_buf(),
        },
        decoded: None,
        notes,
        unit: None,
        space: None,
    })
}

/// A negative spacing is a flipped axis, as VTK draws it: kept as a positive spacing with
/// that axis's direction column negated (world = origin + D·(index · spacing) unchanged).
fn fold_negative_spacing(
    spacing: &mut [f64; 3],
    direction: &mut [[f64; 3]; 3],
    notes: &mut Vec<String>,
) {
    for (a, s) in spacing.iter_mut().enumerate() {
        if *s < 0.0 {
            *s = -*s;
            for row in direction.iter_mut().filter(|r| r[a] != 0.0) {
                row[a] = -row[a]; // (zeros stay +0, not −0)
            }
            notes.push(format!(
                "negative spacing on axis {}: read as a flipped direction",
                ["x", "y", "z"][a]
            ));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::common::{fuzz, test_file};
    use super::super::formats::{load, LoadOptions};
    use super::*;
    use crate::data::Voxels;

    const VALS: [f32; 6] = [0.5, -1.0, 2.25, 1e10, -0.0, 7.0];

    #[test]
    fn legacy_ascii_and_binary() {
        let h = "# vtk DataFile Version 3.0\ntitle\n{MODE}\nDATASET STRUCTURED_POINTS\nDIMENSIONS 3 2 1\nSPACING 0.5 2 1\nORIGIN 1 2 3\nPOINT_DATA 6\nSCALARS s float 1\nLOOKUP_TABLE default\n";
        let mut a = h.replace("{MODE}", "ASCII").into_bytes();
        a.extend_from_slice(b"0.5 -1 2.25\n1e10 -0 7\n");
        let mut bin = h.replace("{MODE}", "BINARY").into_bytes();
        bin.extend(VALS.iter().flat_map(|v| v.to_be_bytes()));
        bin.extend_from_slice(b"\n");
        for f in [&a, &bin] {
            let l = load(&test_file("a.vtk", f), &LoadOptions::default()).unwrap();
            assert_eq!(l.field.voxels(), &Voxels::F32(VALS.to_vec()));
            assert_eq!(l.field.spacing(), [0.5, 2.0, 1.0]);
            assert_eq!(l.field.origin(), [1.0, 2.0, 3.0]);
        }
        let mut s = h
            .replace("{MODE}", "BINARY")
            .replace("float", "short")
            .into_bytes();
        s.extend([1i16, 2, 3, 4, 5, -6].iter().flat_map(|v| v.to_be_bytes()));
        let l = load(&test_file("s.vtk", &s), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.voxels(), &Voxels::I16(vec![1, 2, 3, 4, 5, -6]));
        assert_eq!(l.meta.byte_order, Some(ByteOrder::Big));
        let e = load(
            &test_file("t.vtk", &s[..s.len() - 3]),
            &LoadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("truncated"), "{e}");
        let e = load(
            &test_file(
                "t.vtk",
                h.replace("{MODE}", "ASCII")
                    .replace("POINT_DATA 6", "POINT_DATA 7")
                    .as_bytes(),
            ),
            &LoadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("POINT_DATA"), "{e}");
        fuzz("f.vtk", &bin, 300, 31, &[]);
        fuzz("g.vtk", &a, 300, 32, &[]);
    }

    /// A negative SPACING is a flipped axis, placed as VTK places it (it had been refused);
    /// zero is refused.
    #[test]
    fn negative_spacing_is_a_flipped_axis() {
        let h = "# vtk DataFile Version 3.0\nt\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS 3 2 1\nSPACING 0.5 -2 1\nORIGIN 1 2 3\nPOINT_DATA 6\nSCALARS s float 1\nLOOKUP_TABLE default\n0.5 -1 2.25 1e10 -0 7\n";
        let l = load(&test_file("neg.vtk", h.as_bytes()), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.voxels(), &Voxels::F32(VALS.to_vec()));
        assert_eq!(l.field.spacing(), [0.5, 2.0, 1.0]);
        // VTK: point (i, j, k) at origin + (i·0.5, j·(−2), k·1).
        assert_eq!(l.field.world_of_index([2.0, 1.0, 0.0]), [2.0, 0.0, 3.0]);
        assert!(
            l.meta
                .notes
                .iter()
                .any(|n| n.contains("negative spacing on axis y")),
            "{:?}",
            l.meta.notes
        );
        let z = h.replace("SPACING 0.5 -2 1", "SPACING 0.5 0 1");
        let e = load(
            &test_file("zero.vtk", z.as_bytes()),
            &LoadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("spacing must be finite and non-zero"), "{e}");
    }

    /// `lookup_table` in lower case (keywords are case-insensitive, as in vtkDataReader) is
    /// the lookup-table line, not voxels: its bytes had been read as the first floats.
    #[test]
    fn lower_case_lookup_table_is_skipped() {
        let h = "# vtk DataFile Version 3.0\ntitle\n{MODE}\nDATASET STRUCTURED_POINTS\nDIMENSIONS 3 2 1\nSPACING 1 1 1\nORIGIN 0 0 0\npoint_data 6\nscalars s float 1\n{LUT}\n";
        for lut in ["lookup_table default", "  Lookup_Table my_table"] {
            let mut bin = h
                .replace("{MODE}", "BINARY")
                .replace("{LUT}", lut)
                .into_bytes();
            bin.extend(VALS.iter().flat_map(|v| v.to_be_bytes()));
            let mut a = h
                .replace("{MODE}", "ASCII")
                .replace("{LUT}", lut)
                .into_bytes();
            a.extend_from_slice(b"0.5 -1 2.25 1e10 -0 7\n");
            for f in [&bin, &a] {
                let l = load(&test_file("lc.vtk", f), &LoadOptions::default()).unwrap();
                assert_eq!(l.field.voxels(), &Voxels::F32(VALS.to_vec()), "{lut}");
            }
        }
    }

    /// A 3×2×1 legacy file: `before` between DATASET and DIMENSIONS, `after` after ORIGIN
    /// (where CELL_DATA / POINT_DATA go).
    fn legacy(mode: &str, before: &[u8], after: &[u8]) -> Vec<u8> {
        let mut f =
            format!("# vtk DataFile Version 5.1\nvtk output\n{mode}\nDATASET STRUCTURED_POINTS\n")
                .into_bytes();
        f.extend_from_slice(before);
        f.extend_from_slice(b"DIMENSIONS 3 2 1\nSPACING 0.5 2 1\nORIGIN 1 2 3\n");
        f.extend_from_slice(after);
        f
    }

    #[test]
    fn legacy_color_scalars_field_blocks_and_cell_data_as_vtk_writes_them() {
        let ok = |f: &[u8]| {
            load(&test_file("v.vtk", f), &LoadOptions::default())
                .unwrap_or_else(|e| panic!("{e}\n{}", String::from_utf8_lossy(f)))
        };
        // COLOR_SCALARS with 1 component: binary unsigned char (10 = '\n' among them) …
        let mut b = b"POINT_DATA 6\nCOLOR_SCALARS s 1\n".to_vec();
        b.extend([0u8, 10, 13, 128, 254, 255]);
        b.push(b'\n');
        let l = ok(&legacy("BINARY", b"", &b));
        assert_eq!(
            l.field.voxels(),
            &Voxels::U8(vec![0, 10, 13, 128, 254, 255])
        );
        // … ASCII floats v/255 (VTK writes %g), read as round(255·v).
        let a = b"POINT_DATA 6\nCOLOR_SCALARS s 1\n0 0.0392157 0.0509804\n0.501961 0.996078 1\n";
        let l = ok(&legacy("ASCII", b"", a));
        assert_eq!(
            l.field.voxels(),
            &Voxels::U8(vec![0, 10, 13, 128, 254, 255])
        );
        // RGB colours are not a scalar field.
        let e = load(
            &test_file(
                "c.vtk",
                &legacy("ASCII", b"", b"POINT_DATA 6\nCOLOR_SCALARS c 3\n"),
            ),
            &LoadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("COLOR_SCALARS with 3 components"), "{e}");

        // A dataset FIELD before DIMENSIONS (ParaView's TimeValue), another after ORIGIN, cell
        // data first (a FIELD, SCALARS with a lookup table, VECTORS, a LOOKUP_TABLE), then
        // the point scalars; binary payloads hold '\n' bytes.
        let be = |v: &[f64]| -> Vec<u8> { v.iter().flat_map(|x| x.to_be_bytes()).collect() };
        let mut before = b"FIELD FieldData 2\nTimeValue 1 1 double\n".to_vec();
        before.extend(be(&[3.5]));
        before.extend_from_slice(b"\nCycle 2 1 int\n");
        before.extend([0, 0, 0, 10, 0, 0, 10, 10]);
        before.extend_from_slice(b"\nMETADATA\nINFORMATION 0\n\n");
        let mut after = b"FIELD Extra 1\nnote 1 3 unsigned_char\n\n\n\n\n".to_vec();
        after.extend_from_slice(b"CELL_DATA 2\nFIELD FieldData 1\ncellid 1 2 float\n");
        after.extend([10u8, 10, 10, 10, 0, 0, 0, 10]);
        after.extend_from_slice(b"\nSCALARS cs short 1\nLOOKUP_TABLE my\n\n\n\n\n");
        after.extend_from_slice(b"\nVECTORS v float\n");
        after.extend([10u8; 24]);
        after.extend_from_slice(b"\nLOOKUP_TABLE my 2\n");
        after.extend([10u8; 8]);
        after.extend_from_slice(b"\nPOINT_DATA 6\nSCALARS s float\nLOOKUP_TABLE default\n");
        after.extend(VALS.iter().flat_map(|v| v.to_be_bytes()));
        after.push(b'\n');
        let l = ok(&legacy("BINARY", &before, &after));
        assert_eq!(l.field.voxels(), &Voxels::F32(VALS.to_vec()));
        assert_eq!(
            (l.field.dims(), l.field.spacing()),
            ([3, 2, 1], [0.5, 2.0, 1.0])
        );
        let skipped = l
            .meta
            .notes
            .iter()
            .find(|n| n.starts_with("skipped"))
            .unwrap();
        for what in [
            "dataset FIELD array `TimeValue`",
            "cell FIELD array `cellid`",
            "cell SCALARS `cs`",
            "VECTORS `v`",
        ] {
            assert!(skipped.contains(what), "{skipped}");
        }
        // The same in ASCII.
        let before = b"FIELD FieldData 1\nTimeValue 1 1 double\n3.5\n";
        let after = b"CELL_DATA 2\nFIELD FieldData 1\ncellid 1 2 float\n0 1\nNORMALS n float\n0 0 1\n0 0 1\nPOINT_DATA 6\nSCALARS s float 1\nLOOKUP_TABLE default\n0.5 -1 2.25\n1e10 -0 7\n";
        let l = ok(&legacy("ASCII", before, after));
        assert_eq!(l.field.voxels(), &Voxels::F32(VALS.to_vec()));

        // Skipped arrays that run past the end are errors naming where (nothing allocated).
        let mut cut = b"CELL_DATA 2\nFIELD FieldData 1\ncellid 1 999999999999 double\n".to_vec();
        cut.extend([0u8; 16]);
        let f = legacy("BINARY", b"", &cut);
        let at = f.len() - 16;
        let e = load(&test_file("t.vtk", &f), &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(&format!("at byte {at}")) && e.contains("cellid"),
            "{e}"
        );
        let e = load(
            &test_file(
                "u.vtk",
                &legacy("ASCII", b"FIELD f 1\nt 1 4 float\n1 2\n", b""),
            ),
            &LoadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("u.vtk:8:1") && e.contains("value 3 of 4"), "{e}");
        let e = load(
            &test_file("w.vtk", b"# vtk DataFile Version 3.0\nt\nASCII\nDATASET STRUCTURED_POINTS\nFIELD f 1\nt 1 4 float\n1 2"),
            &LoadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("w.vtk:7:4") && e.contains("2 of its 4 values"),
            "{e}"
        );
        let e = load(
            &test_file(
                "s.vtk",
                &legacy("ASCII", b"FIELD f 1\nnames 1 1 string\nabc\n", b""),
            ),
            &LoadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("unsupported") && e.contains("string"), "{e}");
        let e = load(
            &test_file(
                "k.vtk",
                &legacy(
                    "ASCII",
                    b"",
                    b"CELL_DATA 2\nSCALARS c float\nLOOKUP_TABLE default\n1 2\n",
                ),
            ),
            &LoadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("unsupported: only CELL_DATA"), "{e}");
        fuzz(
            "h.vtk",
            &legacy("BINARY", &before[..], &after[..]),
            200,
            33,
            &[],
        );
    }

    fn zlib(b: &[u8]) -> Vec<u8> {
        use std::io::Write;
        let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
        e.write_all(b).unwrap();
        e.finish().unwrap()
    }

    /// A block as VTK writes it: uncompressed `[n][data]` or zlib with 2 blocks.
    fn block(data: &[u8], z: bool, big: bool) -> (Vec<u8>, Vec<u8>) {
        let w = |x: u32| {
            if big {
                x.to_be_bytes()
            } else {
                x.to_le_bytes()
            }
        };
        if !z {
            return (w(data.len() as u32).to_vec(), data.to_vec());
        }
        let bs = 16;
        let chunks: Vec<Vec<u8>> = data.chunks(bs).map(zlib).collect();
        let mut h = Vec::new();
        h.extend(w(chunks.len() as u32));
        h.extend(w(bs as u32));
        h.extend(w((data.len() % bs) as u32));
        for c in &chunks {
            h.extend(w(c.len() as u32));
        }
        (h, chunks.concat())
    }

    fn vti(format: &str, z: bool, big: bool, enc: &str) -> Vec<u8> {
        let data: Vec<u8> = VALS
            .iter()
            .flat_map(|v| {
                if big {
                    v.to_be_bytes()
                } else {
                    v.to_le_bytes()
                }
            })
            .collect();
        let (h, d) = block(&data, z, big);
        let b64 = |x: &[u8]| base64::engine::general_purpose::STANDARD.encode(x);
        let comp = if z {
            " compressor=\"vtkZLibDataCompressor\""
        } else {
            ""
        };
        let bo = if big { "BigEndian" } else { "LittleEndian" };
        let mut out = format!(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"{bo}\" header_type=\"UInt32\"{comp}>\n\
             <ImageData WholeExtent=\"1 3 0 1 2 2\" Origin=\"10 20 30\" Spacing=\"0.5 2 1\" Direction=\"0 -1 0 1 0 0 0 0 1\">\n\
             <Piece Extent=\"1 3 0 1 2 2\">\n<PointData Scalars=\"s\">\n<DataArray type=\"Int32\" Name=\"other\" format=\"ascii\">1 2 3 4 5 6</DataArray>\n\
             <DataArray type=\"Float32\" Name=\"s\" format=\"{format}\" offset=\"0\">"
        )
        .into_bytes();
        match format {
            "ascii" => out.extend_from_slice(b"0.5 -1 2.25 1e10 -0 7"),
            "binary" => out.extend((b64(&h) + &b64(&d)).into_bytes()),
            _ => {}
        }
        out.extend_from_slice(b"</DataArray>\n</PointData>\n<CellData/>\n</Piece>\n</ImageData>\n");
        if format == "appended" {
            out.extend(format!("<AppendedData encoding=\"{enc}\">\n   _").into_bytes());
            if enc == "raw" {
                out.extend(&h);
                out.extend(&d);
            } else {
                out.extend((b64(&h) + &b64(&d)).into_bytes());
            }
            out.extend_from_slice(b"\n</AppendedData>\n");
        }
        out.extend_from_slice(b"</VTKFile>\n");
        out
    }

    #[test]
    fn vti_every_layout() {
        let mut all = Vec::new();
        for big in [false, true] {
            for z in [false, true] {
                all.push(vti("binary", z, big, ""));
                all.push(vti("appended", z, big, "raw"));
                all.push(vti("appended", z, big, "base64"));
            }
        }
        all.push(vti("ascii", false, false, ""));
        for f in &all {
            let l = load(&test_file("a.vti", f), &LoadOptions::default())
                .unwrap_or_else(|e| panic!("{e}\n{}", String::from_utf8_lossy(f)));
            assert_eq!(l.field.voxels(), &Voxels::F32(VALS.to_vec()));
            assert_eq!(l.field.dims(), [3, 2, 1]);
            // Origin + D·(extent start · spacing): D maps i → (0,1,0)·0.5, k → z·2
            assert_eq!(l.field.origin(), [10.0, 20.5, 32.0]);
            assert_eq!(
                l.field.direction(),
                [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
            );
        }
        // Joint base64 of header + data (meshio's uncompressed layout).
        let data: Vec<u8> = VALS.iter().flat_map(|v| v.to_le_bytes()).collect();
        let (h, d) = block(&data, false, false);
        let joint = base64::engine::general_purpose::STANDARD.encode([h, d].concat());
        let f = String::from_utf8(vti("binary", false, false, "")).unwrap();
        let start = f.find("format=\"binary\" offset=\"0\">").unwrap() + 27;
        let end = start + f[start..].find("</DataArray>").unwrap();
        let g = format!("{}{}{}", &f[..start], joint, &f[end..]);
        assert_eq!(
            load(&test_file("j.vti", g.as_bytes()), &LoadOptions::default())
                .unwrap()
                .field
                .voxels(),
            &Voxels::F32(VALS.to_vec())
        );
        for (i, f) in all.iter().enumerate() {
            fuzz("f.vti", f, 120, 40 + i as u64, &[]);
        }
    }
}
