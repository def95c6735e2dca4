//! NRRD reader (`.nrrd` with attached data, `.nhdr` with a detached data file).
//!
//! Reference: "Definition of NRRD File Format", teem, <https://teem.sourceforge.net/nrrd/format.html>
//! (NRRD0001–NRRD0005). Implemented by hand: no maintained Rust crate reads NRRD.
//!
//! Supported: all scalar types (every spelling of the spec), `endian`, encodings `raw`,
//! `gzip`/`gz`, `text`/`txt`/`ascii` and `hex`; `sizes`, `spacings`, `space directions`,
//! `space origin`, `space` / `space dimension`, `kinds`, `data file` (single file, relative to
//! the header), `line skip`, `byte skip` (including -1 for raw data at the end of the file).
//! Axes: up to three spatial axes (those with a space direction, or the first three) plus one
//! trailing non-spatial axis read as frames (a 4D series). A leading non-spatial axis of size
//! above 1 (vector/RGB data) is refused rather than silently mis-read. `bzip2` and multi-file
//! `data file: LIST` / format strings are reported as unsupported.
//!
//! Geometry: world = origin + Σ index_a · direction_a (space directions carry the spacing).
//! Coordinates in an anatomical `space` (right-anterior-superior, left-anterior-superior,
//! left-posterior-superior, and their abbreviations and `-time` forms) are taken to voxflow's
//! world frame, RAS+ (NIfTI's: LPS has x and y negated); scanner-xyz, 3D-right-handed and
//! files without a space are kept as they are; 3D-left-handed has world z negated (voxflow's
//! world is right-handed: taken as it is, the volume would be mirrored). Any other `space`
//! is an error naming the line (teem refuses it too). Named in `orientation`. Without space
//! directions: `spacings`, else `axis mins`/`axis maxs` with `centers` by teem's
//! nrrdOriginCalculate (see the code). `space units` (or the spatial axes' `units`) name the
//! length unit, kept with the field and written back by the writers.

use super::common::{self, ByteOrder, DiskType, Encoding, Parsed, Payload};
use super::error::IoError;
use super::formats::Format;
use crate::data::IDENTITY3;
use std::path::Path;

pub(crate) fn disk_type(s: &str) -> Option<DiskType> {
    Some(match s.trim() {
        "signed char" | "int8" | "int8_t" => DiskType::I8,
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => DiskType::U8,
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => {
            DiskType::I16
        }
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => DiskType::U16,
        "int" | "signed int" | "int32" | "int32_t" => DiskType::I32,
        "uint" | "unsigned int" | "uint32" | "uint32_t" => DiskType::U32,
        "longlong"
        | "long long"
        | "long long int"
        | "signed long long"
        | "signed long long int"
        | "int64"
        | "int64_t" => DiskType::I64,
        "ulonglong" | "unsigned long long" | "unsigned long long int" | "uint64" | "uint64_t" => {
            DiskType::U64
        }
        "float" => DiskType::F32,
        "double" => DiskType::F64,
        _ => return None,
    })
}

/// The NRRD spelling of a voxel type, as `save_nrrd` writes it.
pub(crate) fn type_name(t: DiskType) -> &'static str {
    match t {
        DiskType::I8 => "int8",
        DiskType::U8 => "uint8",
        DiskType::I16 => "int16",
        DiskType::U16 => "uint16",
        DiskType::I32 => "int32",
        DiskType::U32 => "uint32",
        DiskType::I64 => "int64",
        DiskType::U64 => "uint64",
        DiskType::F32 => "float",
        DiskType::F64 => "double",
    }
}

#[derive(PartialEq)]
enum Enc {
    Raw,
    Gzip,
    Text,
    Hex,
}

/// Parses a `(x,y,z)` vector or `none`.
fn vector(s: &str) -> Option<Option<Vec<f64>>> {
    let s = s.trim();
    if s == "none" {
        return Some(None);
    }
    let inner = s.strip_prefix('(')?.strip_suffix(')')?;
    let v: Option<Vec<f64>> = inner
        .split(',')
        .map(|t| t.trim().parse::<f64>().ok())
        .collect();
    Some(Some(v?))
}

/// The axis kinds of the NRRD format with the other spellings teem's reader takes for them
/// (`_nrrdKindStr_Eqv` in teem's enumsNrrd.c), lower case.
const NRRD_KINDS: &[&str] = &[
    "domain",
    "space",
    "time",
    "list",
    "point",
    "vector",
    "contravariant-vector",
    "covariant-vector",
    "normal",
    "stub",
    "scalar",
    "complex",
    "2-vector",
    "3-color",
    "rgb-color",
    "rgbcolor",
    "rgb",
    "hsv-color",
    "hsvcolor",
    "hsv",
    "xyz-color",
    "4-color",
    "rgba-color",
    "rgbacolor",
    "rgba",
    "3-vector",
    "3-gradient",
    "3-normal",
    "4-vector",
    "quaternion",
    "2d-symmetric-matrix",
    "2d-sym-matrix",
    "2d-symmetric-tensor",
    "2d-sym-tensor",
    "2d-masked-symmetric-matrix",
    "2d-masked-sym-matrix",
    "2d-masked-symmetric-tensor",
    "2d-masked-sym-tensor",
    "2d-matrix",
    "2d-tensor",
    "2d-masked-matrix",
    "2d-masked-tensor",
    "3d-symmetric-matrix",
    "3d-sym-matrix",
    "3d-symmetric-tensor",
    "3d-sym-tensor",
    "3d-masked-symmetric-matrix",
    "3d-masked-sym-matrix",
    "3d-masked-symmetric-tensor",
    "3d-masked-sym-tensor",
    "3d-matrix",
    "3d-tensor",
    "3d-masked-matrix",
    "3d-masked-tensor",
    "???",
    "none",
];

/// Splits `(a,b,c) none (d,e,f)` into its items.
fn vector_items(s: &str) -> Vec<String> {
    let mut items = Vec::new();
    let mut cur = String::new();
    let mut depth = 0;
    for c in s.chars() {
        match c {
            '(' => {
                depth += 1;
                cur.push(c)
            }
            ')' => {
                depth -= 1;
                cur.push(c);
                if depth == 0 {
                    items.push(std::mem::take(&mut cur));
                }
            }
            c if c.is_whitespace() && depth == 0 => {
                if !cur.is_empty() {
                    items.push(std::mem::take(&mut cur));
                }
            }
            c => cur.push(c),
        }
    }
    if !cur.is_empty() {
        items.push(cur);
    }
    items
}

pub(crate) fn parse(path: &Path) -> Result<Parsed, IoError> {
    let bytes = common::map_file(path)?;
    let b: &[u8] = &bytes;
    let syn = |line: usize, msg: String| IoError::syntax(path, line, 1, msg);
    let (magic, mut pos) =
        common::next_line(b, 0).ok_or_else(|| syn(1, "empty file, expected NRRD000x".into()))?;
    // Trailing blanks after the magic, as after any field's value (teem and pynrrd read it).
    let magic = magic.trim_ascii_end();
    if !(magic.len() == 8 && magic.starts_with(b"NRRD000") && (b'1'..=b'5').contains(&magic[7])) {
        let hint = match Format::sniff(b) {
            Some(f) if f != Format::Nrrd => format!(
                " (the content looks like {}: rename the file or set `format`)",
                f.name()
            ),
            _ => String::new(),
        };
        return Err(syn(
            1,
            format!(
                "expected the magic line NRRD0001..NRRD0005, found `{}`{hint}",
                common::printable(magic, 20)
            ),
        ));
    }
    let mut fields: Vec<(usize, String, String)> = Vec::new();
    let mut seen: std::collections::HashMap<String, usize> = Default::default();
    let mut data_start = None;
    let mut lineno = 1;
    while let Some((line, next)) = common::next_line(b, pos) {
        lineno += 1;
        pos = next;
        if line.is_empty() {
            data_start = Some(pos);
            break;
        }
        if line[0] == b'#' {
            continue;
        }
        let line = String::from_utf8_lossy(line);
        if line.contains(":=") {
            continue; // key/value pair: free-form metadata
        }
        let Some((k, v)) = line.split_once(": ") else {
            return Err(syn(
                lineno,
                format!(
                    "expected `field: value`, found `{}`",
                    common::printable(line.as_bytes(), 60)
                ),
            ));
        };
        let key = k.trim().to_ascii_lowercase();
        if matches!(key.as_str(), "data file" | "datafile") && v.trim().starts_with("LIST") {
            // The file names follow, one a line, to the end of the header: not fields.
            return Err(IoError::unsupported(
                path,
                format!(
                    "line {lineno}: multi-file data (`{}: {}`)",
                    k.trim(),
                    v.trim()
                ),
            ));
        }
        // The spec's two spellings of a field are one field (teem's rule).
        let key = match key.as_str() {
            "datafile" => "data file".to_string(),
            "lineskip" => "line skip".to_string(),
            "byteskip" => "byte skip".to_string(),
            "centerings" => "centers".to_string(),
            "axismins" => "axis mins".to_string(),
            "axismaxs" => "axis maxs".to_string(),
            "oldmin" => "old min".to_string(),
            "oldmax" => "old max".to_string(),
            _ => key,
        };
        // A field is given at most once (the NRRD spec; teem and pynrrd refuse a repeat
        // too): the first of two `sizes` had won silently.
        if let Some(first) = seen.insert(key.clone(), lineno) {
            return Err(syn(
                lineno,
                format!("field `{}` given again (first on line {first})", k.trim()),
            ));
        }
        fields.push((lineno, key, v.trim().to_string()));
        if lineno > 100_000 {
            return Err(syn(
                lineno,
                "header too long (no blank line ending it?)".into(),
            ));
        }
    }
    let get = |k: &str| {
        fields
            .iter()
            .find(|(_, key, _)| key == k)
            .map(|(l, _, v)| (*l, v.as_str()))
    };
    let need = |k: &str| {
        get(k).ok_or_else(|| {
            IoError::invalid(path, format!("NRRD header lacks the required field `{k}`"))
        })
    };

    let (tl, tv) = need("type")?;
    let disk = disk_type(tv).ok_or_else(|| {
        if tv == "block" {
            IoError::unsupported(path, "type `block`")
        } else {
            syn(tl, format!("unknown type `{tv}`"))
        }
    })?;
    let (dl, dv) = need("dimension")?;
    let ndim: usize = dv
        .parse()
        .map_err(|_| syn(dl, format!("expected a dimension ≥ 1, found `{dv}`")))?;
    if ndim == 0 || ndim > 16 {
        return Err(syn(dl, format!("dimension must be 1..16, found {ndim}")));
    }
    let (sl, sv) = need("sizes")?;
    let sizes = common::parse_usizes(sv).ok_or_else(|| {
        syn(
            sl,
            format!("expected {ndim} positive integer sizes, found `{sv}`"),
        )
    })?;
    if sizes.len() != ndim || sizes.contains(&0) {
        return Err(syn(sl, format!("expected {ndim} sizes ≥ 1, found `{sv}`")));
    }
    let enc = match need("encoding")?.1 {
        "raw" => Enc::Raw,
        "gzip" | "gz" => Enc::Gzip,
        "text" | "txt" | "ascii" => Enc::Text,
        "hex" => Enc::Hex,
        e @ ("bzip2" | "bz2" | "zstd" | "zstandard") => {
            return Err(IoError::unsupported(path, format!("encoding `{e}`")))
        }
        e => {
            return Err(syn(
                get("encoding").map(|x| x.0).unwrap_or(0),
                format!("unknown encoding `{e}` (expected raw, gzip, text or hex)"),
            ))
        }
    };
    let order = match get("endian") {
        Some((_, "little")) => ByteOrder::Little,
        Some((_, "big")) => ByteOrder::Big,
        Some((l, v)) => {
            return Err(syn(
                l,
                format!("endian must be `little` or `big`, found `{v}`"),
            ))
        }
        None if disk.size() > 1 && (enc == Enc::Raw || enc == Enc::Gzip) => {
            return Err(IoError::invalid(
                path,
                "NRRD header lacks `endian`, required for multi-byte raw/gzip data",
            ))
        }
        None => ByteOrder::Little,
    };
    let mut notes = Vec::new();

    // Which axes are spatial: those with a space direction, else by `kinds`, else the first three.
    let dirs: Option<Vec<Option<Vec<f64>>>> = match get("space directions") {
        Some((l, v)) => {
            let items = vector_items(v);
            if items.len() != ndim {
                return Err(syn(
                    l,
                    format!(
                        "expected {ndim} space directions (vectors or `none`), found {}",
                        items.len()
                    ),
                ));
            }
            let mut out = Vec::new();
            for it in items {
                out.push(vector(&it).ok_or_else(|| {
                    syn(l, format!("expected `(x,y,z)` or `none`, found `{it}`"))
                })?);
            }
            Some(out)
        }
        None => None,
    };
    let kinds: Option<Vec<String>> = match get("kinds") {
        Some((l, v)) => {
            let k: Vec<String> = v
                .split_whitespace()
                .map(|s| s.to_ascii_lowercase())
                .collect();
            if k.len() != ndim {
                return Err(syn(l, format!("expected {ndim} kinds, found {}", k.len())));
            }
            // A word the format does not know (a typo of `domain`) must not turn a spatial
            // axis into frames.
            if let Some(bad) = k.iter().find(|w| !NRRD_KINDS.contains(&w.as_str())) {
                return Err(syn(
                    l,
                    format!(
                        "unknown kind `{bad}` (expected one of domain, space, time, list, \
                         point, vector, scalar, …, `???` or none, as the NRRD format lists)"
                    ),
                ));
            }
            Some(k)
        }
        None => None,
    };
    let spatial: Vec<usize> = if let Some(d) = &dirs {
        (0..ndim).filter(|&a| d[a].is_some()).collect()
    } else if let Some(k) = &kinds {
        let s: Vec<usize> = (0..ndim)
            .filter(|&a| matches!(k[a].as_str(), "domain" | "space"))
            .collect();
        if s.is_empty() {
            (0..ndim.min(3)).collect()
        } else {
            s
        }
    } else {
        (0..ndim.min(3)).collect()
    };
    if spatial.len() > 3 {
        return Err(IoError::unsupported(
            path,
            format!("{} spatial axes (at most 3)", spatial.len()),
        ));
    }
    let others: Vec<usize> = (0..ndim).filter(|a| !spatial.contains(a)).collect();
    // Non-spatial axes of size 1 are harmless; one trailing axis is a frame axis.
    let big_others: Vec<usize> = others.iter().copied().filter(|&a| sizes[a] > 1).collect();
    let frames = match big_others.as_slice() {
        [] => 1,
        [a] if spatial.iter().all(|s| s < a) => sizes[*a],
        [a] => {
            return Err(IoError::unsupported(
                path,
                format!("axis {a} (size {}) is a non-spatial axis before the spatial ones (vector or colour data); only scalar fields are read", sizes[*a]),
            ))
        }
        _ => return Err(IoError::unsupported(path, "more than one non-spatial axis")),
    };
    if frames > 1 {
        notes.push(format!("axis {} read as {} frames", big_others[0], frames));
    }
    let mut dims = [1usize; 3];
    for (i, &a) in spatial.iter().enumerate() {
        dims[i] = sizes[a];
    }

    // Geometry.
    // review37: `space dimension: 99999999999` had been reported as directions "of dimension 3".
    let sdim = match get("space dimension") {
        Some((l, v)) => match v.parse::<usize>() {
            Ok(d @ 1..=3) => Some(d),
            // (Digits beyond usize are a dimension too.)
            Ok(4..) | Err(_) if !v.is_empty() && v.bytes().all(|c| c.is_ascii_digit()) => {
                return Err(IoError::unsupported(
                    path,
                    format!(
                        "line {l}: `space dimension` {} (voxflow reads 1 to 3)",
                        common::printable(v.as_bytes(), 40)
                    ),
                ))
            }
            _ => {
                return Err(syn(
                    l,
                    format!(
                        "expected `space dimension` to be a positive integer, found `{}`",
                        common::printable(v.as_bytes(), 40)
                    ),
                ))
            }
        },
        None => None,
    };
    let space = get("space").map(|(_, v)| v.to_string());
    let space_kind = match get("space") {
        Some((l, v)) => Some(space_kind(v).ok_or_else(|| {
            syn(
                l,
                format!(
                    "unknown space `{v}` (expected one of the NRRD spaces: right-anterior-superior (RAS), left-anterior-superior (LAS), left-posterior-superior (LPS), their -time forms (RAST, LAST, LPST), scanner-xyz(-time), 3D-right-handed(-time), 3D-left-handed(-time))"
                ),
            )
        })?),
        None => None,
    };
    let mut spacing = [1.0; 3];
    let mut direction = IDENTITY3;
    let mut origin = [0.0; 3];
    let mut orientation = "none".to_string();
    if let Some(d) = &dirs {
        let mut vecs = IDENTITY3;
        for (i, &a) in spatial.iter().enumerate() {
            let v = d[a].as_deref().unwrap_or(&[]);
            if let Some(s) = sdim.filter(|&s| s != v.len()) {
                return Err(IoError::invalid(
                    path,
                    format!(
                        "the space direction of axis {a} has {} component(s), but `space dimension` is {s}",
                        v.len()
                    ),
                ));
            }
            if v.len() > 3 || v.is_empty() {
                return Err(IoError::unsupported(
                    path,
                    format!(
                        "space directions of dimension {} (1 to 3 components)",
                        v.len()
                    ),
                ));
            }
            let mut c = [0.0; 3];
            c[..v.len()].copy_from_slice(v);
            vecs[i] = c;
        }
        // Missing spatial axes (2D images) get a unit vector orthogonal to the others.
        let n = spatial.len();
        vecs[n..].copy_from_slice(&IDENTITY3[n..]);
        let (s, dir) = common::split_axes(vecs).ok_or_else(|| {
            IoError::invalid(
                path,
                format!(
                    "space directions must be finite and non-zero, found {:?}",
                    &vecs[..spatial.len()]
                ),
            )
        })?;
        spacing = s;
        direction = dir;
        orientation = format!(
            "NRRD space directions{}",
            space
                .as_ref()
                .map(|s| format!(", space {s}"))
                .unwrap_or_default()
        );
    } else if let Some((l, v)) = get("spacings") {
        let vals: Vec<&str> = v.split_whitespace().collect();
        if vals.len() != ndim {
            return Err(syn(l, format!("expected {ndim} spacings, found `{v}`")));
        }
        for (i, &a) in spatial.iter().enumerate() {
            let s: f64 = vals[a]
                .parse()
                .map_err(|_| syn(l, format!("expected a number, found `{}`", vals[a])))?;
            if s.is_nan() {
                // NaN = unknown (the spec): 1, said.
                notes.push(format!(
                    "line {l}: spacing of axis {a} is NaN (unknown): taken as 1"
                ));
                continue;
            }
            if !(s.is_finite() && s != 0.0) {
                return Err(syn(
                    l,
                    format!("spacing of axis {a} must be finite and non-zero, found {s}"),
                ));
            }
            if s < 0.0 {
                direction[i][i] = -1.0;
                notes.push(format!(
                    "negative spacing on axis {a}: read as a flipped direction"
                ));
            }
            spacing[i] = s.abs();
        }
    }
    if let Some((l, v)) = get("space origin") {
        let o = vector(v)
            .flatten()
            .ok_or_else(|| syn(l, format!("expected `(x,y,z)`, found `{v}`")))?;
        if o.len() > 3 || o.iter().any(|x| !x.is_finite()) {
            return Err(syn(
                l,
                format!("space origin must have ≤ 3 finite components, found `{v}`"),
            ));
        }
        origin[..o.len()].copy_from_slice(&o);
    } else if let Some((l, v)) = get("axis mins") {
        // teem's nrrdOriginCalculate (ITK's NRRD reader uses it): the first sample is at
        // `min` for node-centred axes and at `min + spacing/2` for cell-centred ones (an axis
        // without `centers` is cell-centred, teem's default), where the spacing is the
        // axis's `spacings` entry or, without one, `(max − min) / (size − 1)` (node) or
        // `(max − min) / size` (cell) from `axis maxs`.
        let mins = axis_numbers(v, ndim).ok_or_else(|| {
            syn(
                l,
                format!("expected {ndim} numbers (or nan) as axis mins, found `{v}`"),
            )
        })?;
        let maxs = match get("axis maxs") {
            Some((l, v)) => Some(axis_numbers(v, ndim).ok_or_else(|| {
                syn(
                    l,
                    format!("expected {ndim} numbers (or nan) as axis maxs, found `{v}`"),
                )
            })?),
            None => None,
        };
        let centers: Vec<String> = get("centers")
            .map(|(_, v)| {
                v.split_whitespace()
                    .map(|c| c.to_ascii_lowercase())
                    .collect()
            })
            .unwrap_or_default();
        let has_spacings = get("spacings").is_some();
        let mut defaulted = false;
        for (i, &a) in spatial.iter().enumerate() {
            let Some(min) = mins[a].filter(|x| x.is_finite()) else {
                continue;
            };
            let cell = match centers.get(a).map(String::as_str) {
                Some("node") => false,
                Some("cell") => true,
                _ => {
                    defaulted = true;
                    true
                }
            };
            let n = sizes[a] as f64;
            let has_max = maxs
                .as_ref()
                .and_then(|m| m[a])
                .is_some_and(|x| x.is_finite());
            if !has_spacings && dirs.is_none() && !has_max {
                // teem cannot place such an axis (nrrdOriginStatusNoMaxOrSpacing); the min
                // is the best guess for where it starts.
                origin[i] = min;
                notes.push(format!(
                    "axis {a} has an axis min but no spacing or axis max: origin at the min, spacing 1"
                ));
                continue;
            }
            if !has_spacings && dirs.is_none() {
                if let Some(max) = maxs.as_ref().and_then(|m| m[a]).filter(|x| x.is_finite()) {
                    let denom = if cell { n } else { n - 1.0 };
                    let sp = (max - min) / denom;
                    if denom > 0.0 && sp.is_finite() && sp != 0.0 {
                        spacing[i] = sp.abs();
                        if sp < 0.0 {
                            direction[i][i] = -1.0;
                            notes.push(format!(
                                "axis max below axis min on axis {a}: read as a flipped direction"
                            ));
                        }
                    }
                }
            }
            // Signed step along world axis i (a flipped axis runs from min downwards).
            let step = spacing[i] * direction[i][i];
            origin[i] = if cell { min + step / 2.0 } else { min };
        }
        let how = if defaulted {
            "axes without `centers` are cell-centred (teem's default)"
        } else {
            "teem's rule"
        };
        notes.push(format!(
            "origin from axis mins: node-centred axes start at the min, cell-centred ones half a voxel in ({how})"
        ));
    }
    for k in ["measurement frame", "old min", "old max"] {
        if get(k).is_some() {
            notes.push(format!("field `{k}` ignored"));
        }
    }

    // Data location.
    let line_skip: usize = match get("line skip") {
        Some((l, v)) => v
            .parse()
            .map_err(|_| syn(l, format!("line skip must be ≥ 0, found `{v}`")))?,
        None => 0,
    };
    let byte_skip: i64 = match get("byte skip") {
        Some((l, v)) => {
            let s: i64 = v
                .parse()
                .map_err(|_| syn(l, format!("byte skip must be an integer ≥ -1, found `{v}`")))?;
            if s < -1 {
                return Err(syn(l, format!("byte skip must be ≥ -1, found {s}")));
            }
            s
        }
        None => 0,
    };
    let (data_bytes, file, mut offset) = match get("data file") {
        Some((l, v)) => {
            if v.starts_with("LIST") || v.split_whitespace().count() > 1 {
                return Err(IoError::unsupported(
                    path,
                    format!("line {l}: multi-file data (`data file: {v}`)"),
                ));
            }
            let f = if Path::new(v).is_absolute() {
                std::path::PathBuf::from(v)
            } else {
                path.parent().unwrap_or(Path::new(".")).join(v)
            };
            // Named with the header's line: in a batch over many headers the data file's
            // name alone does not say which header points at it.
            let db = common::map_file(&f)
                .map_err(|e| IoError::invalid(path, format!("line {l}: `data file: {v}`: {e}")))?;
            drop(bytes);
            (db, f, 0usize)
        }
        None => {
            let s = data_start.ok_or_else(|| {
                IoError::invalid(
                    path,
                    "NRRD header has no blank line ending it and no `data file`",
                )
            })?;
            (bytes, path.to_path_buf(), s)
        }
    };
    for _ in 0..line_skip {
        match data_bytes[offset.min(data_bytes.len())..]
            .iter()
            .position(|&c| c == b'\n')
        {
            Some(k) => offset += k + 1,
            None => {
                return Err(IoError::data(
                    &file,
                    offset as u64,
                    format!("line skip {line_skip} passes the end of the file"),
                ))
            }
        }
    }
    let count: u64 = dims
        .iter()
        .map(|&d| d as u64)
        .try_fold(frames as u64, |a, d| a.checked_mul(d))
        .ok_or_else(|| IoError::invalid(path, format!("sizes {sizes:?} overflow")))?;
    let total = count
        .checked_mul(disk.size() as u64)
        .ok_or_else(|| IoError::invalid(path, format!("sizes {sizes:?} overflow")))?;
    let mut skip = 0u64;
    let (encoding, payload_bytes, payload_order) = match enc {
        Enc::Raw => {
            if byte_skip == -1 {
                let len = data_bytes.len() as u64;
                if total > len.saturating_sub(offset as u64) {
                    return Err(IoError::data(&file, offset as u64, format!("byte skip -1: the file's {len} bytes cannot hold the {total} bytes of data")));
                }
                offset = (len - total) as usize;
            } else {
                offset = offset.saturating_add(byte_skip as usize);
                let after = (data_bytes.len() as u64).saturating_sub(offset as u64);
                // As raw files say it: a `sizes` one slice short had loaded silently. A header
                // with a `byte skip` of its own addresses a part of its file (one of several
                // volumes in one raw file): bytes after that part are no sign of an error.
                if after > total && get("byte skip").is_none() {
                    notes.push(format!(
                        "{} byte(s) after the data ignored (do `sizes` and `type` describe all of it?)",
                        after - total
                    ));
                }
            }
            (Encoding::Raw, data_bytes, order)
        }
        Enc::Gzip => {
            if byte_skip == -1 {
                return Err(IoError::invalid(
                    path,
                    "byte skip -1 is only allowed with raw encoding",
                ));
            }
            skip = byte_skip as u64;
            (Encoding::Gzip, data_bytes, order)
        }
        Enc::Text | Enc::Hex => {
            let start = offset
                .saturating_add(byte_skip.max(0) as usize)
                .min(data_bytes.len());
            let n =
                usize::try_from(count).map_err(|_| IoError::invalid(path, "too many samples"))?;
            let v = if enc == Enc::Text {
                common::parse_ascii(&file, &data_bytes, start, disk, n)?.0
            } else {
                let mut v = decode_hex(&file, &data_bytes, start, total)?;
                if order == ByteOrder::Big && disk.size() > 1 {
                    v.chunks_exact_mut(disk.size()).for_each(|c| c.reverse());
                }
                v
            };
            offset = 0;
            (Encoding::Raw, common::Bytes::Owned(v), ByteOrder::Little)
        }
    };
    // Length unit: `space units` (one per world axis) or, without a space, the spatial axes'
    // `units`. Kept as the file's unit (see data::units), noted when the axes disagree.
    let unit = match get("space units").or_else(|| get("units")) {
        Some((l, v)) => {
            let all = quoted_items(v);
            let picked: Vec<&str> = if get("space units").is_some() {
                all.iter().map(String::as_str).collect()
            } else {
                spatial
                    .iter()
                    .filter_map(|&a| all.get(a).map(String::as_str))
                    .collect()
            };
            let named: Vec<String> = picked
                .iter()
                .filter(|u| !u.is_empty() && **u != "???")
                .map(|u| common::unit_symbol(u))
                .collect();
            match named.first() {
                None => None,
                Some(first) if named.iter().all(|u| u == first) => Some(first.clone()),
                Some(first) => {
                    notes.push(format!(
                        "line {l}: the axes' units differ ({}): spacing and origin kept as written",
                        named.join(", ")
                    ));
                    Some(format!("{first} (axes differ: {})", named.join(", ")))
                }
            }
        }
        None => None,
    };
    let byte_order = (disk.size() > 1 && matches!(enc, Enc::Raw | Enc::Gzip)).then_some(order);
    let mut parsed = Parsed {
        format: Format::Nrrd,
        dims,
        frames,
        disk,
        byte_order,
        spacing,
        origin,
        direction,
        orientation,
        rescale: None,
        payload: Payload {
            bytes: payload_bytes,
            offset,
            encoding,
            skip,
            order: payload_order,
            file,
        },
        decoded: None,
        notes,
        unit: None,
        space: None,
    };
    match space_kind {
        Some(SpaceKind::Anatomical(signs, name)) => parsed.convert_to_ras(signs, name),
        Some(SpaceKind::LeftHanded) => {
            // voxflow's world is right-handed: left-handed coordinates taken as they are would
            // show the volume mirrored. Negating z keeps x and y and the volume's handedness.
            parsed.convert_frame([1.0, 1.0, -1.0], "3D-left-handed", "3D-right-handed");
            parsed.notes.push(
                "space 3D-left-handed: world z negated to give a right-handed frame (otherwise the volume would be mirrored)".into(),
            );
        }
        Some(SpaceKind::Other) | None => {}
    }
    parsed.unit = unit;
    Ok(parsed)
}

/// What a NRRD `space` means for voxflow's world frame.
enum SpaceKind {
    /// RAS / LAS / LPS (and -time): the signs to RAS and the short name.
    Anatomical([f64; 3], &'static str),
    /// `3D-left-handed(-time)`: a frame of the other handedness.
    LeftHanded,
    /// `scanner-xyz(-time)`, `3D-right-handed(-time)`: kept as they are.
    Other,
}

/// The NRRD spaces of the spec (teem's `nrrdSpace` enum, case-insensitive), else `None`.
fn space_kind(v: &str) -> Option<SpaceKind> {
    if let Some((signs, name)) = common::anatomical_signs(v) {
        return Some(SpaceKind::Anatomical(signs, name));
    }
    let l = v.trim().to_ascii_lowercase();
    match l.strip_suffix("-time").unwrap_or(&l) {
        "scanner-xyz" | "3d-right-handed" => Some(SpaceKind::Other),
        "3d-left-handed" => Some(SpaceKind::LeftHanded),
        _ => None,
    }
}

/// `n` per-axis numbers (`nan` for unknown, as teem writes them), or `None` if malformed.
fn axis_numbers(v: &str, n: usize) -> Option<Vec<Option<f64>>> {
    let vals: Vec<Option<f64>> = v
        .split_whitespace()
        .map(|t| {
            if t.eq_ignore_ascii_case("nan") {
                Some(None)
            } else {
                t.parse::<f64>().ok().map(Some)
            }
        })
        .collect::<Option<_>>()?;
    (vals.len() == n).then_some(vals)
}

/// The items of `"mm" "mm" "um"` (quoted, as the spec writes them) or of `mm mm um`.
fn quoted_items(v: &str) -> Vec<String> {
    if v.contains('"') {
        v.split('"')
            .skip(1)
            .step_by(2)
            .map(|x| x.trim().to_string())
            .collect()
    } else {
        v.split_whitespace().map(String::from).collect()
    }
}

fn decode_hex(file: &Path, b: &[u8], start: usize, total: u64) -> Result<Vec<u8>, IoError> {
    let region = (b.len() - start.min(b.len())) as u64;
    if total > region / 2 {
        return Err(IoError::data(
            file,
            start as u64,
            format!(
                "hex data: expected {total} bytes ({} hex digits), only {region} characters remain",
                u128::from(total) * 2
            ),
        ));
    }
    let mut out = Vec::with_capacity(total as usize);
    let mut hi: Option<u8> = None;
    for (i, &c) in b[start..].iter().enumerate() {
        if out.len() as u64 == total {
            break;
        }
        if c.is_ascii_whitespace() {
            continue;
        }
        let d = (c as char).to_digit(16).ok_or_else(|| {
            let (l, col) = common::line_col(b, start + i);
            IoError::syntax(
                file,
                l,
                col,
                format!("expected a hex digit, found `{}`", c as char),
            )
        })? as u8;
        match hi.take() {
            None => hi = Some(d),
            Some(h) => out.push(h << 4 | d),
        }
    }
    if (out.len() as u64) < total {
        return Err(IoError::data(
            file,
            b.len() as u64,
            format!("hex data ends after {} of {total} bytes", out.len()),
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::super::common::{fuzz, test_file};
    use super::super::formats::{load, LoadOptions};
    use super::*;
    use crate::data::Voxels;

    /// Hex data claiming more than 2^63 bytes: the error message must not overflow.
    #[test]
    fn hex_size_near_u64_max_is_an_error() {
        // (2^60 + 1) doubles = 2^63 + 8 bytes.
        let h = "NRRD0004\ntype: double\ndimension: 1\nsizes: 1152921504606846977\nendian: little\nencoding: hex\n\n00ff\n";
        let p = test_file("big.nrrd", h.as_bytes());
        let e = load(&p, &LoadOptions::default()).unwrap_err();
        assert!(e.to_string().contains("hex"), "{e}");
    }

    fn hdr(ty: &str, enc: &str, endian: &str, extra: &str) -> String {
        format!("NRRD0004\n# test\ntype: {ty}\ndimension: 3\nsizes: 3 2 2\nendian: {endian}\nencoding: {enc}\n{}\n", if extra.is_empty() { String::new() } else { format!("{extra}\n") })
    }

    fn samples(t: DiskType, order: ByteOrder) -> Vec<u8> {
        let mut out = Vec::new();
        for i in 0..12i64 {
            let v = i * 7 - 20;
            macro_rules! put {
                ($x:expr) => {
                    if order == ByteOrder::Big {
                        out.extend_from_slice(&$x.to_be_bytes())
                    } else {
                        out.extend_from_slice(&$x.to_le_bytes())
                    }
                };
            }
            match t {
                DiskType::I8 => put!(v as i8),
                DiskType::U8 => put!((v + 20) as u8),
                DiskType::I16 => put!((v * 100) as i16),
                DiskType::U16 => put!(((v + 20) * 500) as u16),
                DiskType::I32 => put!((v * 100_000) as i32),
                DiskType::U32 => put!(((v + 20) * 100_000) as u32),
                DiskType::I64 => put!(v),
                DiskType::U64 => put!((v + 20) as u64),
                DiskType::F32 => put!(v as f32 * 0.5),
                DiskType::F64 => put!(v as f64 * 0.25),
            }
        }
        out
    }

    fn expected(t: DiskType, i: usize) -> f64 {
        let v = i as i64 * 7 - 20;
        match t {
            DiskType::I8 | DiskType::I64 => v as f64,
            DiskType::U8 | DiskType::U64 => (v + 20) as f64,
            DiskType::I16 => (v * 100) as f64,
            DiskType::U16 => ((v + 20) * 500) as f64,
            DiskType::I32 => (v * 100_000) as f64,
            DiskType::U32 => ((v + 20) * 100_000) as f64,
            DiskType::F32 => v as f64 * 0.5,
            DiskType::F64 => v as f64 * 0.25,
        }
    }

    const ALL: [DiskType; 10] = [
        DiskType::I8,
        DiskType::U8,
        DiskType::I16,
        DiskType::U16,
        DiskType::I32,
        DiskType::U32,
        DiskType::I64,
        DiskType::U64,
        DiskType::F32,
        DiskType::F64,
    ];

    fn gz(b: &[u8]) -> Vec<u8> {
        use std::io::Write;
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        e.write_all(b).unwrap();
        e.finish().unwrap()
    }

    #[test]
    fn every_type_order_and_encoding() {
        for t in ALL {
            for order in [ByteOrder::Little, ByteOrder::Big] {
                let e = if order == ByteOrder::Big {
                    "big"
                } else {
                    "little"
                };
                let data = samples(t, order);
                for enc in ["raw", "gzip", "text", "hex"] {
                    let mut f = hdr(type_name(t), enc, e, "spacings: 0.5 1 2").into_bytes();
                    match enc {
                        "raw" => f.extend_from_slice(&data),
                        "gzip" => f.extend_from_slice(&gz(&data)),
                        "hex" => {
                            f.extend(data.iter().flat_map(|b| format!("{b:02x}\n").into_bytes()))
                        }
                        _ => (0..12)
                            .for_each(|i| f.extend(format!("{} ", expected(t, i)).into_bytes())),
                    }
                    let p = test_file("a.nrrd", &f);
                    let l = load(&p, &LoadOptions::default())
                        .unwrap_or_else(|e| panic!("{t:?} {enc} {e}"));
                    assert_eq!(l.field.dims(), [3, 2, 2]);
                    assert_eq!(l.field.spacing(), [0.5, 1.0, 2.0]);
                    assert_eq!(l.meta.stored_type_on_disk, t);
                    assert_eq!(l.field.voxel_type(), t.voxel_type());
                    for i in 0..12 {
                        assert_eq!(
                            l.field.voxels().get_f64(i),
                            expected(t, i),
                            "{t:?} {enc} {e} voxel {i}"
                        );
                    }
                }
            }
        }
    }

    /// Samples f32 cannot hold are said: 64-bit integers beyond 2²⁴ (also those beyond 2⁵³,
    /// which f64 itself rounds), f64 beyond f32's range (±Inf, counted apart from the file's own
    /// NaN/Inf), and nothing for samples that fit.
    #[test]
    fn samples_f32_cannot_hold_are_noted() {
        let load_raw = |name: &str, ty: &str, payload: &[u8]| {
            let n = payload.len() / 8;
            let mut f = format!(
                "NRRD0004\ntype: {ty}\ndimension: 3\nsizes: {n} 1 1\nencoding: raw\nendian: little\n\n"
            )
            .into_bytes();
            f.extend_from_slice(payload);
            load(&test_file(name, &f), &LoadOptions::default()).unwrap()
        };
        let notes = |l: &super::super::formats::Loaded| l.meta.notes.join(" | ");
        let i64s: Vec<u8> = [(1i64 << 60) + 1, (1 << 53) + 1, 7]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let l = load_raw("i64.nrrd", "int64", &i64s);
        assert!(notes(&l).contains("2 sample(s) of int64"), "{}", notes(&l));
        let u64s: Vec<u8> = [u64::MAX, 1 << 40, 5]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let l = load_raw("u64.nrrd", "uint64", &u64s);
        assert!(notes(&l).contains("1 sample(s) of uint64"), "{}", notes(&l));
        let f64s: Vec<u8> = [1e300, -1e300, 0.5, f64::NAN]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let l = load_raw("f64.nrrd", "double", &f64s);
        let n = notes(&l);
        assert!(
            n.contains("2 finite sample(s) of float64") && n.contains("±Inf"),
            "{n}"
        );
        assert!(!n.contains("rounded"), "{n}");
        let fits: Vec<u8> = [3i64, -4, 1 << 20]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let l = load_raw("fits.nrrd", "int64", &fits);
        assert!(!notes(&l).contains("representable"), "{}", notes(&l));
    }

    #[test]
    fn detached_header_space_directions_and_skips() {
        let data = samples(DiskType::I16, ByteOrder::Big);
        let mut raw = b"junk line\n".to_vec();
        raw.extend_from_slice(&[9, 9, 9]);
        raw.extend_from_slice(&data);
        let dir = test_file("d.raw", &raw).parent().unwrap().to_path_buf();
        let h = "NRRD0005\ntype: short\ndimension: 3\nspace: left-posterior-superior\nsizes: 3 2 2\n\
                 space directions: (0,2,0) (-1.5,0,0) (0,0,3)\nspace origin: (10,20,-30)\nendian: big\n\
                 encoding: raw\nline skip: 1\nbyte skip: 3\ndata file: d.raw\n";
        std::fs::write(dir.join("d.nhdr"), h).unwrap();
        let l = load(&dir.join("d.nhdr"), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.spacing(), [2.0, 1.5, 3.0]);
        // In LPS (10, 20, −30) and axes (0,2,0), (−1.5,0,0): in voxflow's RAS, x and y negated.
        assert_eq!(l.field.origin(), [-10.0, -20.0, -30.0]);
        assert_eq!(
            l.field.direction(),
            [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
        );
        assert_eq!(l.meta.byte_order, Some(ByteOrder::Big));
        assert!(l.meta.orientation.contains("left-posterior-superior"));
        assert!(l.meta.orientation.contains("to RAS (x, y negated)"));
        // The same header in RAS, or in a space with no anatomy, is kept as it is.
        for space in ["right-anterior-superior", "RAS", "scanner-xyz"] {
            let h = h.replace("left-posterior-superior", space);
            std::fs::write(dir.join("e.nhdr"), h).unwrap();
            let l = load(&dir.join("e.nhdr"), &LoadOptions::default()).unwrap();
            assert_eq!(l.field.origin(), [10.0, 20.0, -30.0], "{space}");
            assert_eq!(
                l.field.direction(),
                [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
            );
        }
        // LAS: x alone.
        std::fs::write(
            dir.join("f.nhdr"),
            h.replace("left-posterior-superior", "LAS"),
        )
        .unwrap();
        let l = load(&dir.join("f.nhdr"), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.origin(), [-10.0, 20.0, -30.0]);
        assert_eq!(
            l.field.voxels(),
            &Voxels::I16((0..12).map(|i| expected(DiskType::I16, i) as i16).collect())
        );
        // byte skip -1: data at the end.
        let h2 = h.replace("line skip: 1\nbyte skip: 3", "byte skip: -1");
        std::fs::write(dir.join("e.nhdr"), h2).unwrap();
        let l2 = load(&dir.join("e.nhdr"), &LoadOptions::default()).unwrap();
        assert_eq!(l2.field.voxels(), l.field.voxels());
    }

    /// An axis kind the format does not know, or a count that is not the dimension, is an
    /// error at its line (review37: `domain domain wibble` read an 8³ volume as 8 frames of
    /// 8×8 and delivered one).
    #[test]
    fn unknown_or_missing_kinds_are_errors_at_their_line() {
        for (kinds, want) in [
            ("domain domain wibble", "unknown kind `wibble`"),
            ("domain domain", "expected 3 kinds, found 2"),
        ] {
            let mut f = format!(
                "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nkinds: {kinds}\nencoding: raw\n\n"
            )
            .into_bytes();
            f.extend(0u8..8);
            let p = test_file("kinds.nrrd", &f);
            let e = load(&p, &LoadOptions::default()).unwrap_err().to_string();
            assert!(
                e.contains("kinds.nrrd:5:1") && e.contains(want),
                "{kinds}: {e}"
            );
        }
        // Any case, teem's other spellings, and `???`.
        let mut f = b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nkinds: Domain SPACE ???\nencoding: raw\n\n".to_vec();
        f.extend(0u8..8);
        let p = test_file("kinds.nrrd", &f);
        assert!(load(&p, &LoadOptions::default()).is_ok());
        let mut f = b"NRRD0004\ntype: uint8\ndimension: 4\nsizes: 3 2 2 2\nkinds: RGB domain domain domain\nencoding: raw\n\n".to_vec();
        f.extend(0u8..24);
        let p = test_file("kinds.nrrd", &f);
        let e = load(&p, &LoadOptions::default())
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(!e.contains("unknown kind"), "{e}");
        let mut f = b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nkinds: Domain SPACE ???\nencoding: raw\n\n".to_vec();
        f.extend(0u8..8);
        let p = test_file("kinds.nrrd", &f);
        assert!(load(&p, &LoadOptions::default()).is_ok());
    }

    #[test]
    fn four_d_frames_and_2d() {
        let mut f = b"NRRD0004\ntype: uint8\ndimension: 4\nsizes: 2 2 1 3\nkinds: space space space time\nencoding: raw\n\n".to_vec();
        f.extend(0u8..12);
        let p = test_file("t.nrrd", &f);
        let l = load(
            &p,
            &LoadOptions {
                frame: 2,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(l.meta.dims4, vec![2, 2, 1, 3]);
        assert_eq!(l.field.voxels(), &Voxels::U8(vec![8, 9, 10, 11]));
        assert!(load(
            &p,
            &LoadOptions {
                frame: 3,
                ..Default::default()
            }
        )
        .is_err());
        let mut f = b"NRRD0004\ntype: uint8\ndimension: 2\nsizes: 2 3\nencoding: raw\n\n".to_vec();
        f.extend(0u8..6);
        let l = load(&test_file("i.nrrd", &f), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.dims(), [2, 3, 1]);
        // A leading vector axis is refused.
        let mut f = b"NRRD0004\ntype: uint8\ndimension: 4\nsizes: 3 2 2 1\nkinds: vector space space space\nencoding: raw\n\n".to_vec();
        f.extend(0u8..12);
        let e = load(&test_file("v.nrrd", &f), &LoadOptions::default()).unwrap_err();
        assert!(e.to_string().contains("non-spatial"), "{e}");
    }

    #[test]
    fn bad_files_give_clear_errors() {
        let data = samples(DiskType::I16, ByteOrder::Little);
        let case = |h: String, d: &[u8]| {
            let mut f = h.into_bytes();
            f.extend_from_slice(d);
            load(&test_file("bad.nrrd", &f), &LoadOptions::default())
                .unwrap_err()
                .to_string()
        };
        let e = case(hdr("short", "raw", "little", ""), &data[..20]);
        assert!(e.contains("truncated") && e.contains("bad.nrrd"), "{e}");
        let e = case(hdr("short", "gzip", "little", ""), &gz(&data)[..20]);
        assert!(e.contains("inflate"), "{e}");
        let e = case(
            hdr("short", "gzip", "little", ""),
            b"not gzip at all........",
        );
        assert!(e.contains("gzip"), "{e}");
        let e = case(hdr("short", "bzip2", "little", ""), &data);
        assert!(e.contains("unsupported"), "{e}");
        let e = case(hdr("short", "rle", "little", ""), &data);
        assert!(e.contains("unknown encoding") && e.contains(":7:"), "{e}");
        let e = case(hdr("quaternion", "raw", "little", ""), &data);
        assert!(e.contains("unknown type"), "{e}");
        let e = case(
            hdr("short", "raw", "little", "").replace("3 2 2", "3 0 2"),
            &data,
        );
        assert!(e.contains("sizes"), "{e}");
        let e = case(
            hdr("short", "raw", "little", "").replace("3 2 2", "4294967296 4294967296 4294967296"),
            &data,
        );
        assert!(e.contains("overflow"), "{e}");
        let e = case(
            hdr("short", "gzip", "little", "").replace("3 2 2", "100000 100000 10"),
            &gz(&data),
        );
        assert!(e.contains("cannot inflate") || e.contains("cap"), "{e}");
        let e = case(hdr("short", "raw", "little", "spacings: 1 0 1"), &data);
        assert!(e.contains("spacing"), "{e}");
        let e = case(
            hdr("short", "text", "little", ""),
            b"1 2 3 x 5 6 7 8 9 10 11 12",
        );
        assert!(
            e.contains("expected a number") && e.contains(":9:7:"),
            "{e}"
        );
        let e = case(
            hdr("uchar", "text", "little", ""),
            b"1 2 3 300 5 6 7 8 9 10 11 12",
        );
        assert!(e.contains("range"), "{e}");
        // A field given twice is refused at the repeat (the first had won silently).
        let e = case(hdr("short", "raw", "little", "sizes: 3 2 1"), &data);
        assert!(
            e.contains(":8:") && e.contains("`sizes` given again (first on line 5)"),
            "{e}"
        );
        // The two spellings of a field are one field.
        let e = case(
            hdr(
                "short",
                "raw",
                "little",
                "datafile: a.raw\ndata file: b.raw",
            ),
            &data,
        );
        assert!(
            e.contains("`data file` given again (first on line 8)"),
            "{e}"
        );
        // A detached data file that is missing is named with the header's line.
        let e = case(hdr("short", "raw", "little", "data file: nowhere.raw"), &[]);
        assert!(
            e.contains("bad.nrrd: line 8: `data file: nowhere.raw`") && e.contains("nowhere.raw"),
            "{e}"
        );
    }

    /// Blanks after the magic are read as after any value; bytes past the voxels are said
    /// (a `sizes` one slice short had loaded without a word).
    #[test]
    fn trailing_blanks_and_trailing_bytes() {
        let data = samples(DiskType::I16, ByteOrder::Little);
        let mut f = hdr("short", "raw", "little", "")
            .replacen("NRRD0004", "NRRD0004  \t", 1)
            .into_bytes();
        f.extend_from_slice(&data);
        let l = load(&test_file("blank.nrrd", &f), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.dims(), [3, 2, 2]);
        assert!(
            l.meta.notes.iter().all(|n| !n.contains("after the data")),
            "{:?}",
            l.meta.notes
        );
        let mut f = hdr("short", "raw", "little", "")
            .replace("3 2 2", "3 2 1")
            .into_bytes();
        f.extend_from_slice(&data);
        let l = load(&test_file("short.nrrd", &f), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.dims(), [3, 2, 1]);
        let mut g = hdr("short", "raw", "little", "spacings: 2 nan 3").into_bytes();
        g.extend_from_slice(&data);
        let m = load(&test_file("nan.nrrd", &g), &LoadOptions::default()).unwrap();
        assert_eq!(m.field.spacing(), [2.0, 1.0, 3.0]);
        assert!(
            m.meta
                .notes
                .iter()
                .any(|n| n.contains("line 8: spacing of axis 1 is NaN (unknown): taken as 1")),
            "{:?}",
            m.meta.notes
        );
        assert!(
            l.meta
                .notes
                .iter()
                .any(|n| n.starts_with("12 byte(s) after the data ignored")),
            "{:?}",
            l.meta.notes
        );
        // The first of two volumes in one raw file, addressed with `byte skip: 0`: no note.
        let mut two = hdr("short", "raw", "little", "byte skip: 0")
            .replace("3 2 2", "3 2 1")
            .into_bytes();
        two.extend_from_slice(&data);
        let l = load(&test_file("first.nrrd", &two), &LoadOptions::default()).unwrap();
        assert!(
            l.meta.notes.iter().all(|n| !n.contains("after the data")),
            "{:?}",
            l.meta.notes
        );
    }

    #[test]
    fn memory_cap_cancel_and_progress() {
        let mut f = hdr("short", "raw", "little", "").into_bytes();
        f.extend_from_slice(&samples(DiskType::I16, ByteOrder::Little));
        let p = test_file("c.nrrd", &f);
        let e = load(
            &p,
            &LoadOptions {
                max_bytes: Some(10),
                ..Default::default()
            },
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                IoError::TooLarge {
                    needed: 24,
                    cap: 10,
                    ..
                }
            ),
            "{e}"
        );
        let yes = || true;
        let e = load(
            &p,
            &LoadOptions {
                cancel: Some(&yes),
                ..Default::default()
            },
        )
        .unwrap_err();
        assert!(matches!(e, IoError::Cancelled { .. }), "{e}");
        let last = std::sync::Mutex::new(0.0f32);
        let pr = |x: f32| *last.lock().unwrap() = x;
        load(
            &p,
            &LoadOptions {
                progress: Some(&pr),
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(*last.lock().unwrap(), 1.0);
    }

    #[test]
    fn nan_voxels_are_kept_and_reported() {
        let mut f =
            b"NRRD0004\ntype: float\ndimension: 3\nsizes: 2 1 1\nendian: little\nencoding: raw\n\n"
                .to_vec();
        f.extend_from_slice(&f32::NAN.to_le_bytes());
        f.extend_from_slice(&2.5f32.to_le_bytes());
        let l = load(&test_file("n.nrrd", &f), &LoadOptions::default()).unwrap();
        assert_eq!(l.meta.non_finite, 1);
        assert!(l.meta.notes.iter().any(|n| n.contains("NaN")));
        assert_eq!(l.field.stats().max, 2.5);
    }

    #[test]
    fn fuzz_nrrd() {
        let data = samples(DiskType::I16, ByteOrder::Little);
        let mut raw = hdr(
            "short",
            "raw",
            "little",
            "space directions: (1,0,0) (0,1,0) (0,0,1)\nspace origin: (1,2,3)",
        )
        .into_bytes();
        raw.extend_from_slice(&data);
        fuzz("f.nrrd", &raw, 300, 1, &[]);
        let mut g = hdr("short", "gzip", "little", "spacings: 1 1 1").into_bytes();
        g.extend_from_slice(&gz(&data));
        fuzz("g.nrrd", &g, 300, 2, &[]);
        let mut t = hdr("float", "text", "little", "").into_bytes();
        t.extend_from_slice(b"1 2 3 4 5 6 7 8 9 10 11 12\n");
        fuzz("t.nrrd", &t, 200, 3, &[]);
        let h = "NRRD0004\ntype: short\ndimension: 3\nsizes: 3 2 2\nendian: little\nencoding: raw\ndata file: f.raw\n";
        fuzz("h.nhdr", h.as_bytes(), 200, 4, &[("f.raw", &data)]);
    }

    /// A 4×5×6 int16 NRRD with `extra` header lines (data: the sample index).
    fn with_lines(extra: &str) -> Vec<u8> {
        let mut f = format!(
            "NRRD0004\ntype: short\ndimension: 3\nsizes: 4 5 6\nendian: little\nencoding: raw\n{extra}\n"
        )
        .into_bytes();
        f.extend((0..120i16).flat_map(|v| v.to_le_bytes()));
        f
    }

    fn load_lines(extra: &str) -> Result<super::super::Loaded, IoError> {
        load(
            &test_file("a.nrrd", &with_lines(extra)),
            &LoadOptions::default(),
        )
    }

    #[test]
    fn axis_mins_and_maxs_follow_teems_centering_rule() {
        // Cell-centred: the first sample is half a spacing past the min.
        let l = load_lines("spacings: 1 1 1\ncenters: cell cell cell\naxis mins: 0 0 0\n").unwrap();
        assert_eq!(l.field.origin(), [0.5, 0.5, 0.5]);
        assert!(
            l.meta.notes.iter().any(|n| n.contains("axis mins")),
            "{:?}",
            l.meta.notes
        );
        // Node-centred, spacing from the maxs: (max − min) / (n − 1).
        let l =
            load_lines("centers: node node node\naxis mins: 1 2 3\naxis maxs: 4 10 13\n").unwrap();
        assert_eq!(l.field.spacing(), [1.0, 2.0, 2.0]);
        assert_eq!(l.field.origin(), [1.0, 2.0, 3.0]);
        // Cell-centred from maxs: (max − min) / n, origin min + spacing/2; no `centers` is
        // teem's default, cell; a nan min leaves the axis at 0 and its spacing at 1.
        let l = load_lines("axis mins: 0 0 nan\naxis maxs: 8 10 12\n").unwrap();
        assert_eq!(l.field.spacing(), [2.0, 2.0, 1.0]);
        assert_eq!(l.field.origin(), [1.0, 1.0, 0.0]);
        assert!(
            l.meta.notes.iter().any(|n| n.contains("teem's default")),
            "{:?}",
            l.meta.notes
        );
        // A max below the min: a flipped axis, origin still half a (negative) step in.
        let l =
            load_lines("centers: cell node node\naxis mins: 4 0 0\naxis maxs: 0 4 5\n").unwrap();
        assert_eq!(l.field.spacing(), [1.0, 1.0, 1.0]);
        assert_eq!(l.field.direction()[0][0], -1.0);
        assert_eq!(l.field.origin(), [3.5, 0.0, 0.0]);
        // A min with neither spacing nor max: the origin is the min, no half-voxel guess.
        let l = load_lines("axis mins: 2 3 4\n").unwrap();
        assert_eq!(
            (l.field.origin(), l.field.spacing()),
            ([2.0, 3.0, 4.0], [1.0; 3])
        );
        let e = load_lines("axis mins: 0 zero 0\n").unwrap_err().to_string();
        assert!(e.contains("a.nrrd:7:1") && e.contains("axis mins"), "{e}");
    }

    #[test]
    fn list_data_files_and_spaces_are_reported_clearly() {
        let mut f = b"NRRD0004\ntype: short\ndimension: 3\nsizes: 4 5 6\nendian: little\nencoding: raw\ndata file: LIST\nsl0.raw\nsl1.raw\n".to_vec();
        f.push(b'\n');
        let e = load(&test_file("l.nhdr", &f), &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("unsupported: line 7: multi-file data"), "{e}");
        let sp = "space directions: (1,0,0) (0,1,0) (0,0,1)\nspace origin: (5,6,7)\n";
        for bad in ["bogus-space", "right-posterior-superior"] {
            let e = load_lines(&format!("space: {bad}\n{sp}"))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("a.nrrd:7:1: unknown space") && e.contains(bad),
                "{e}"
            );
        }
        // Left-handed: z negated into voxflow's right-handed world, with a note.
        let l = load_lines(&format!("space: 3D-left-handed\n{sp}")).unwrap();
        assert_eq!(l.field.origin(), [5.0, 6.0, -7.0]);
        assert_eq!(l.field.direction()[2][2], -1.0);
        assert!(
            l.meta.orientation.contains("3D-left-handed"),
            "{}",
            l.meta.orientation
        );
        assert!(l.meta.notes.iter().any(|n| n.contains("mirrored")));
        // Right-handed and scanner spaces stay as they are; case does not matter.
        for ok in [
            "3D-right-handed",
            "scanner-xyz",
            "RAS",
            "Left-Posterior-Superior",
        ] {
            load_lines(&format!("space: {ok}\n{sp}")).unwrap();
        }
    }

    #[test]
    fn space_units_are_read_and_mixed_ones_noted() {
        let sp = "space: RAS\nspace directions: (1.5,0,0) (0,2,0) (0,0,2.5)\n";
        let l = load_lines(&format!(
            "{sp}space units: \"microns\" \"microns\" \"microns\"\n"
        ))
        .unwrap();
        assert_eq!(l.meta.unit.as_deref(), Some("µm"));
        assert_eq!(
            l.field.world_meta().unit,
            Some(crate::data::LengthUnit::Micrometer)
        );
        assert_eq!(l.field.spacing(), [1.5, 2.0, 2.5]);
        let l = load_lines("spacings: 1 1 1\nunits: mm mm mm\n").unwrap();
        assert_eq!(l.meta.unit.as_deref(), Some("mm"));
        let l = load_lines(&format!("{sp}space units: \"mm\" \"mm\" \"um\"\n")).unwrap();
        assert_eq!(l.field.world_meta().unit, None);
        assert!(
            l.meta.notes.iter().any(|n| n.contains("units differ")),
            "{:?}",
            l.meta.notes
        );
        let l = load_lines(&format!(
            "{sp}space units: \"furlong\" \"furlong\" \"furlong\"\n"
        ))
        .unwrap();
        assert_eq!(l.meta.unit.as_deref(), Some("furlong"));
        assert!(
            l.meta.notes.iter().any(|n| n.contains("not a length unit")),
            "{:?}",
            l.meta.notes
        );
    }

    /// review37: a huge `space dimension` had been reported as directions "of dimension 3".
    #[test]
    fn space_dimension_is_checked_at_its_line() {
        let dirs = "space directions: (1.5,0,0) (0,2,0) (0,0,2.5)\n";
        let l = load_lines(&format!("space dimension: 3\n{dirs}")).unwrap();
        assert_eq!(l.field.spacing(), [1.5, 2.0, 2.5]);
        for (v, want) in [
            ("99999999999", "unsupported"),
            ("999999999999999999999999999", "unsupported"),
            ("4", "`space dimension` 4 (voxflow reads 1 to 3)"),
            ("0", "positive integer, found `0`"),
            ("three", "positive integer, found `three`"),
        ] {
            let e = load_lines(&format!("space dimension: {v}\n{dirs}"))
                .unwrap_err()
                .to_string();
            assert!(e.contains(want) && e.contains(v), "{v}: {e}");
        }
        let e = load_lines(&format!("space dimension: 2\n{dirs}"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("axis 0 has 3 component(s), but `space dimension` is 2"),
            "{e}"
        );
    }

    #[test]
    fn binary_where_the_magic_should_be_is_escaped_and_recognised() {
        let mut nii = vec![0u8; 352];
        nii[..4].copy_from_slice(&348i32.to_le_bytes());
        let e = load(&test_file("n.nrrd", &nii), &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("`\\\\x01\\x00"), "{e}");
        assert!(e.contains("looks like NIfTI-1"), "{e}");
        assert!(!e.contains('\0'), "{e}");
    }
}
