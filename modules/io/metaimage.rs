//! MetaImage reader (`.mha` with the data inline, `.mhd` + a detached data file).
//!
//! Reference: MetaIO (ITK), <https://itk.org/Wiki/ITK/MetaIO/Documentation>, and the
//! MetaIO sources' tag names and type sizes (`MET_LONG` is 4 bytes, `MET_LONG_LONG` 8).
//! Implemented by hand: no maintained Rust crate reads MetaImage.
//!
//! Supported: `NDims` 1–4 (a 4th axis is read as frames), `DimSize`, `ElementType`
//! (all scalar `MET_*` types), `ElementSpacing` (or `ElementSize`), `Offset`/`Origin`/
//! `Position`, `TransformMatrix`/`Rotation`/`Orientation` (ITK convention: the first three
//! numbers are the world direction of axis i), `BinaryData`, `BinaryDataByteOrderMSB` /
//! `ElementByteOrderMSB`, `CompressedData` (zlib or gzip), `HeaderSize` (including -1), and
//! `ElementDataFile` = `LOCAL` or one file name (relative to the header). Multi-channel data,
//! `LIST` and file patterns are reported as unsupported. World coordinates are ITK's
//! LPS, taken to voxflow's RAS+ (x and y negated; named in `orientation`).

use super::common::{self, ByteOrder, Bytes, DiskType, Encoding, Parsed, Payload};
use super::error::IoError;
use super::formats::Format;
use crate::data::IDENTITY3;
use std::path::Path;

fn disk_type(s: &str) -> Option<DiskType> {
    Some(match s {
        "MET_CHAR" => DiskType::I8,
        "MET_UCHAR" => DiskType::U8,
        "MET_SHORT" => DiskType::I16,
        "MET_USHORT" => DiskType::U16,
        "MET_INT" | "MET_LONG" => DiskType::I32,
        "MET_UINT" | "MET_ULONG" => DiskType::U32,
        "MET_LONG_LONG" => DiskType::I64,
        "MET_ULONG_LONG" => DiskType::U64,
        "MET_FLOAT" => DiskType::F32,
        "MET_DOUBLE" => DiskType::F64,
        _ => return None,
    })
}

/// A MetaImage boolean (`True`/`False`, as ITK writes them; `1`/`0`, `yes`/`no` taken too),
/// or what the line says instead (review37: `BinaryDataByteOrderMSB = Maybe` had been read
/// as little-endian without a word).
fn flag(
    syn: &dyn Fn(usize, String) -> IoError,
    line: usize,
    key: &str,
    v: &str,
) -> Result<bool, IoError> {
    match v.trim().to_ascii_lowercase().as_str() {
        "true" | "1" | "yes" => Ok(true),
        "false" | "0" | "no" => Ok(false),
        _ => Err(syn(
            line,
            format!("`{key}` must be True or False, found `{v}`"),
        )),
    }
}

pub(crate) fn parse(path: &Path) -> Result<Parsed, IoError> {
    let bytes = common::map_file(path)?;
    let b: &[u8] = &bytes;
    let mut fields: Vec<(usize, String, String)> = Vec::new();
    let mut pos = 0;
    let mut lineno = 0;
    let mut data_start = None;
    while let Some((line, next)) = common::next_line(b, pos) {
        let line_start = pos;
        lineno += 1;
        pos = next;
        let text = String::from_utf8_lossy(line);
        let t = text.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let Some((k, v)) = t.split_once('=') else {
            if common::looks_binary(line) && !fields.is_empty() {
                // Samples right after the header: its last line, ElementDataFile, is missing.
                return Err(IoError::invalid(
                    path,
                    format!(
                        "MetaImage header lacks `ElementDataFile` (its last line): binary data starts at line {lineno} (byte {line_start}) without it"
                    ),
                ));
            }
            return Err(IoError::syntax(
                path,
                lineno,
                1,
                format!(
                    "expected `Key = value`, found `{}`",
                    common::printable(line, 60)
                ),
            ));
        };
        let k = k.trim().to_string();
        let last = k.eq_ignore_ascii_case("ElementDataFile");
        fields.push((lineno, k, v.trim().to_string()));
        if last {
            data_start = Some(pos);
            break;
        }
        if lineno > 10_000 {
            return Err(IoError::syntax(
                path,
                lineno,
                1,
                "header too long (no ElementDataFile line?)",
            ));
        }
    }
    let get = |k: &str| {
        fields
            .iter()
            .find(|(_, key, _)| key.eq_ignore_ascii_case(k))
            .map(|(l, _, v)| (*l, v.as_str()))
    };
    let any = |ks: &[&str]| ks.iter().find_map(|k| get(k));
    let need = |k: &str| {
        get(k).ok_or_else(|| IoError::invalid(path, format!("MetaImage header lacks `{k}`")))
    };
    let syn = |l: usize, m: String| IoError::syntax(path, l, 1, m);

    if let Some((l, v)) = get("ObjectType") {
        if !v.eq_ignore_ascii_case("Image") {
            return Err(IoError::unsupported(
                path,
                format!("line {l}: ObjectType `{v}` (only Image)"),
            ));
        }
    }
    let (nl, nv) = need("NDims")?;
    let nd: usize = nv
        .parse()
        .map_err(|_| syn(nl, format!("expected NDims 1..4, found `{nv}`")))?;
    if !(1..=4).contains(&nd) {
        return Err(syn(nl, format!("NDims must be 1..4, found {nd}")));
    }
    let (dl, dv) = need("DimSize")?;
    let sizes = common::parse_usizes(dv)
        .filter(|s| s.len() == nd && !s.contains(&0))
        .ok_or_else(|| syn(dl, format!("expected {nd} sizes ≥ 1, found `{dv}`")))?;
    let (tl, tv) = need("ElementType")?;
    let disk = disk_type(tv).ok_or_else(|| {
        if tv.ends_with("_ARRAY") || tv.contains("COMPLEX") {
            IoError::unsupported(path, format!("ElementType {tv} (only scalar types)"))
        } else {
            syn(tl, format!("unknown ElementType `{tv}`"))
        }
    })?;
    if let Some((l, v)) = get("ElementNumberOfChannels") {
        if v != "1" {
            return Err(IoError::unsupported(
                path,
                format!("line {l}: ElementNumberOfChannels = {v} (only scalar data)"),
            ));
        }
    }
    let nums = |l: usize, v: &str, n: usize, what: &str| -> Result<Vec<f64>, IoError> {
        match common::parse_f64s(v) {
            Some(x) if x.len() >= n && x.iter().all(|y| y.is_finite()) => Ok(x),
            _ => Err(syn(
                l,
                format!("expected {n} finite numbers for {what}, found `{v}`"),
            )),
        }
    };
    let ns = nd.min(3);
    let mut spacing = [1.0; 3];
    if let Some((l, v)) = any(&["ElementSpacing", "ElementSize"]) {
        let s = nums(l, v, ns, "ElementSpacing")?;
        for a in 0..ns {
            if s[a] <= 0.0 {
                return Err(syn(l, format!("spacing must be > 0, found `{v}`")));
            }
            spacing[a] = s[a];
        }
    }
    let mut origin = [0.0; 3];
    if let Some((l, v)) = any(&["Offset", "Origin", "Position"]) {
        let o = nums(l, v, ns, "Offset")?;
        origin[..ns].copy_from_slice(&o[..ns]);
    }
    let mut direction = IDENTITY3;
    let mut orientation = "none".to_string();
    if let Some((l, v)) = any(&["TransformMatrix", "Rotation", "Orientation"]) {
        let m = nums(l, v, nd * nd, "TransformMatrix")?;
        for axis in 0..ns {
            for r in 0..ns {
                direction[r][axis] = m[axis * nd + r];
            }
        }
        orientation = "MetaImage TransformMatrix, LPS".into();
    }
    if let Some((_, v)) = get("AnatomicalOrientation") {
        orientation = format!("{orientation} (AnatomicalOrientation {v})");
    }
    let mut notes = Vec::new();
    let flag_of = |keys: &[&str], default: bool| -> Result<bool, IoError> {
        for &k in keys {
            if let Some((l, v)) = get(k) {
                return flag(&syn, l, k, v);
            }
        }
        Ok(default)
    };
    let msb = flag_of(&["BinaryDataByteOrderMSB", "ElementByteOrderMSB"], false)?;
    let order = if msb {
        ByteOrder::Big
    } else {
        ByteOrder::Little
    };
    let binary = flag_of(&["BinaryData"], true)?;
    let compressed = flag_of(&["CompressedData"], false)?;
    let mut dims = [1usize; 3];
    dims[..ns].copy_from_slice(&sizes[..ns]);
    let frames = if nd == 4 { sizes[3] } else { 1 };
    if frames > 1 {
        notes.push(format!("4th axis read as {frames} frames"));
    }
    let (fl, fv) = get("ElementDataFile").ok_or_else(|| {
        IoError::invalid(
            path,
            "MetaImage header lacks `ElementDataFile` (its last line)",
        )
    })?;
    let (data, file, mut offset) = if fv.eq_ignore_ascii_case("LOCAL") {
        {
            let start = data_start.unwrap_or(bytes.len());
            (bytes, path.to_path_buf(), start)
        }
    } else if fv.trim().is_empty() {
        return Err(syn(
            fl,
            "`ElementDataFile` is empty: expected LOCAL or the data file's name".into(),
        ));
    } else if fv.starts_with("LIST") || fv.contains('%') || fv.split_whitespace().count() > 1 {
        return Err(IoError::unsupported(
            path,
            format!("line {fl}: multi-file data `ElementDataFile = {fv}`"),
        ));
    } else {
        let f = path.parent().unwrap_or(Path::new(".")).join(fv);
        // Said at the header's line: the data file's own error names only itself.
        let d =
            common::map_file(&f).map_err(|e| syn(fl, format!("`ElementDataFile = {fv}`: {e}")))?;
        (d, f, 0)
    };
    let count = sizes.iter().try_fold(1u64, |a, &s| a.checked_mul(s as u64));
    let total = count
        .and_then(|c| c.checked_mul(disk.size() as u64))
        .ok_or_else(|| IoError::invalid(path, format!("DimSize {sizes:?} overflows")))?;
    if let Some((l, v)) = get("HeaderSize") {
        let hs: i64 = v.parse().map_err(|_| {
            syn(
                l,
                format!("HeaderSize must be an integer ≥ -1, found `{v}`"),
            )
        })?;
        if hs == -1 {
            if compressed {
                return Err(syn(l, "HeaderSize = -1 with compressed data".into()));
            }
            offset = (data.len() as u64).checked_sub(total).ok_or_else(|| {
                IoError::data(
                    &file,
                    0,
                    format!(
                        "HeaderSize -1: the file's {} bytes cannot hold the {total} bytes of data",
                        data.len()
                    ),
                )
            })? as usize;
        } else if hs >= 0 {
            offset = offset.saturating_add(hs as usize);
        } else {
            return Err(syn(l, format!("HeaderSize must be ≥ -1, found {hs}")));
        }
    }
    let (payload_bytes, encoding, porder) = if !binary {
        let n = usize::try_from(count.unwrap_or(u64::MAX))
            .map_err(|_| IoError::invalid(path, "too many samples"))?;
        let (v, _) = common::parse_ascii(&file, &data, offset, disk, n)?;
        offset = 0;
        (Bytes::Owned(v), Encoding::Raw, ByteOrder::Little)
    } else if compressed {
        if let Some((_, v)) = get("CompressedDataSize") {
            if let Ok(n) = v.parse::<usize>() {
                let end = offset.saturating_add(n);
                if end > data.len() {
                    return Err(IoError::data(
                        &file,
                        offset as u64,
                        format!(
                            "CompressedDataSize {n} runs past the end of the file ({} bytes)",
                            data.len()
                        ),
                    ));
                }
            }
        }
        (data, Encoding::Zlib, order)
    } else {
        (data, Encoding::Raw, order)
    };
    let mut parsed = Parsed {
        format: Format::MetaImage,
        dims,
        frames,
        disk,
        byte_order: (disk.size() > 1 && binary).then_some(order),
        spacing,
        origin,
        direction,
        orientation,
        rescale: None,
        payload: Payload {
            bytes: payload_bytes,
            offset,
            encoding,
            skip: 0,
            order: porder,
            file,
        },
        decoded: None,
        notes,
        // MetaIO has no unit field; its world is ITK's, in mm by ITK's (and Slicer's) rule.
        unit: Some("mm".into()),
        space: None,
    };
    // MetaIO's world is ITK's, LPS.
    parsed.convert_to_ras(common::LPS, "LPS");
    Ok(parsed)
}

#[cfg(test)]
mod tests {
    use super::super::common::{fuzz, test_file};
    use super::super::formats::{load, LoadOptions};
    use crate::data::Voxels;

    fn zlib(b: &[u8]) -> Vec<u8> {
        use std::io::Write;
        let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
        e.write_all(b).unwrap();
        e.finish().unwrap()
    }

    fn head(extra: &str) -> String {
        format!("ObjectType = Image\nNDims = 3\nDimSize = 2 2 1\nElementType = MET_SHORT\nElementSpacing = 0.5 0.25 2\nOffset = 1 2 3\n\
                 TransformMatrix = 0 1 0 -1 0 0 0 0 1\n{extra}")
    }

    #[test]
    fn mha_mhd_endianness_compression_text() {
        let vals = [1i16, -2, 300, -32768];
        let le: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
        let be: Vec<u8> = vals.iter().flat_map(|v| v.to_be_bytes()).collect();
        let want = Voxels::I16(vals.to_vec());
        let cases: Vec<(String, Vec<u8>)> = vec![
            (head("BinaryData = True\nBinaryDataByteOrderMSB = False\nElementDataFile = LOCAL\n"), le.clone()),
            (head("BinaryData = True\nBinaryDataByteOrderMSB = True\nElementDataFile = LOCAL\n"), be.clone()),
            (head(&format!("BinaryData = True\nCompressedData = True\nCompressedDataSize = {}\nElementDataFile = LOCAL\n", zlib(&le).len())), zlib(&le)),
            (head("BinaryData = False\nElementDataFile = LOCAL\n"), b"1 -2\n300 -32768\n".to_vec()),
        ];
        for (h, d) in cases {
            let mut f = h.into_bytes();
            f.extend_from_slice(&d);
            let l = load(&test_file("a.mha", &f), &LoadOptions::default()).unwrap();
            assert_eq!(l.field.voxels(), &want);
            assert_eq!(l.field.spacing(), [0.5, 0.25, 2.0]);
            // Offset (1, 2, 3) in ITK's LPS, in voxflow's RAS.
            assert_eq!(l.field.origin(), [-1.0, -2.0, 3.0]);
            // First triple (0 1 0) is the direction of axis i (LPS; rows x, y negated).
            assert_eq!(
                l.field.direction(),
                [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
            );
        }
        let p = test_file(
            "d.raw",
            &[0, 0, 0, 0, 0, 0, 0, 0]
                .iter()
                .chain(be.iter())
                .copied()
                .collect::<Vec<u8>>(),
        );
        std::fs::write(
            p.with_file_name("d.mhd"),
            head("HeaderSize = 8\nElementByteOrderMSB = True\nElementDataFile = d.raw\n"),
        )
        .unwrap();
        let l = load(&p.with_file_name("d.mhd"), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.voxels(), &want);
        std::fs::write(
            p.with_file_name("e.mhd"),
            head("HeaderSize = -1\nElementByteOrderMSB = True\nElementDataFile = d.raw\n"),
        )
        .unwrap();
        assert_eq!(
            load(&p.with_file_name("e.mhd"), &LoadOptions::default())
                .unwrap()
                .field
                .voxels(),
            &want
        );
    }

    #[test]
    fn bad_metaimage() {
        let mut f = head("ElementDataFile = LOCAL\n").into_bytes();
        f.extend_from_slice(&[1, 2, 3]);
        let e = load(&test_file("t.mha", &f), &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("truncated"), "{e}");
        let e = load(
            &test_file(
                "t.mha",
                head("ElementNumberOfChannels = 3\nElementDataFile = LOCAL\n").as_bytes(),
            ),
            &LoadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("unsupported"), "{e}");
        let e = load(
            &test_file("t.mha", head("ElementDataFile = missing.raw\n").as_bytes()),
            &LoadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("missing.raw"), "{e}");
        // …at the header's line (review37: only the data file's name was given).
        let lines = head("").lines().count() + 1;
        assert!(
            e.contains(&format!("t.mha:{lines}:1: `ElementDataFile")),
            "{e}"
        );
        // A flag that is neither True nor False is an error at its line, not little-endian.
        let mut f = head("BinaryDataByteOrderMSB = Maybe\nElementDataFile = LOCAL\n").into_bytes();
        f.extend_from_slice(&[1, 0, 2, 0, 3, 0, 4, 0]);
        let e = load(&test_file("t.mha", &f), &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(&format!(
                "t.mha:{lines}:1: `BinaryDataByteOrderMSB` must be True or False, found `Maybe`"
            )),
            "{e}"
        );
        let e = load(
            &test_file(
                "t.mha",
                b"NDims = 3\nDimSize = 2 x 1\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n",
            ),
            &LoadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains(":2:1:") && e.contains("sizes"), "{e}");
    }

    #[test]
    fn fuzz_metaimage() {
        let mut f = head("BinaryData = True\nElementDataFile = LOCAL\n").into_bytes();
        f.extend_from_slice(&[1, 0, 2, 0, 3, 0, 4, 0]);
        fuzz("f.mha", &f, 300, 21, &[]);
        let mut z = head("CompressedData = True\nElementDataFile = LOCAL\n").into_bytes();
        z.extend_from_slice(&zlib(&[1, 0, 2, 0, 3, 0, 4, 0]));
        fuzz("z.mha", &z, 200, 22, &[]);
    }

    #[test]
    fn samples_without_element_data_file_say_so() {
        let mut f = head("BinaryData = True\n").into_bytes();
        let at = f.len();
        f.extend([0u8, 0, 1, 0, 2, 0, 3, 0]);
        let e = load(&test_file("n.mha", &f), &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("lacks `ElementDataFile`") && e.contains(&format!("line 9 (byte {at})")),
            "{e}"
        );
        assert!(!e.contains('\0'), "{e}");
        // A text line that is not `Key = value` is still a syntax error, shown escaped.
        let e = load(
            &test_file("m.mha", b"NDims = 3\nfoo\tbar\n"),
            &LoadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("m.mha:2:1") && e.contains("foo\\x09bar"), "{e}");
    }
}
