//! AmiraMesh reader (`.am`, also `# Avizo` headers): uniform lattices of scalars.
//!
//! Reference: "AmiraMesh File Format" in the Amira/Avizo reference guide (Thermo Fisher),
//! and the HxByteRLE scheme it documents (control byte c: c & 0x80 → c & 0x7f literal bytes
//! follow; else the next byte repeats c times). Implemented by hand: no crate reads it.
//!
//! Supported: `ASCII`, `BINARY` (big-endian), `BINARY-LITTLE-ENDIAN`; `define Lattice nx ny nz`;
//! `Lattice { <type> <name> } @N` with type byte/sbyte/short/ushort/int/float/double, raw, or
//! `@N(HxByteRLE,n)` / `@N(HxZip,n)`; geometry from `BoundingBox xmin xmax ymin ymax zmin
//! zmax` (voxel centres: spacing = extent / (n − 1)) and the unit from Avizo's
//! `Units { Coordinates "µm" }` (a parameter's value ends at its `,` or `}`, so a
//! `Parameters { … }` block may be written on one line). `CoordType` other than `uniform`,
//! vector fields (`float[3]`) and non-lattice data are reported as unsupported. The first
//! scalar Lattice field is read; others are noted.

use super::common::{self, ByteOrder, Bytes, DiskType, Encoding, Parsed, Payload};
use super::error::IoError;
use super::formats::Format;
use crate::data::IDENTITY3;
use std::path::Path;

fn am_type(s: &str) -> Option<DiskType> {
    Some(match s {
        "byte" | "uchar" => DiskType::U8,
        "sbyte" | "char" => DiskType::I8,
        "short" => DiskType::I16,
        "ushort" => DiskType::U16,
        "int" => DiskType::I32,
        "float" => DiskType::F32,
        "double" => DiskType::F64,
        _ => return None,
    })
}

/// Decodes HxByteRLE into exactly `expected` bytes.
fn unrle(file: &Path, at: usize, src: &[u8], expected: usize) -> Result<Vec<u8>, IoError> {
    let mut out = Vec::with_capacity(expected.min(src.len().saturating_mul(127)));
    let mut i = 0;
    while out.len() < expected {
        let Some(&c) = src.get(i) else {
            return Err(IoError::data(
                file,
                (at + i) as u64,
                format!(
                    "HxByteRLE data ends after {} of {expected} bytes",
                    out.len()
                ),
            ));
        };
        i += 1;
        let n = usize::from(c & 0x7f);
        if n == 0 {
            return Err(IoError::data(
                file,
                (at + i - 1) as u64,
                "HxByteRLE control byte of length 0",
            ));
        }
        if out.len() + n > expected {
            return Err(IoError::data(
                file,
                (at + i - 1) as u64,
                format!("HxByteRLE run overflows the {expected} bytes the lattice holds"),
            ));
        }
        if c & 0x80 != 0 {
            let lit = src.get(i..i + n).ok_or_else(|| {
                IoError::data(
                    file,
                    (at + i) as u64,
                    "HxByteRLE literal run past the end of the data",
                )
            })?;
            out.extend_from_slice(lit);
            i += n;
        } else {
            let &v = src.get(i).ok_or_else(|| {
                IoError::data(
                    file,
                    (at + i) as u64,
                    "HxByteRLE run past the end of the data",
                )
            })?;
            out.resize(out.len() + n, v);
            i += 1;
        }
    }
    Ok(out)
}

/// A header line without a `#` comment after its content (a `#` inside quotes is text).
fn without_comment(t: &str) -> &str {
    let (mut quoted, mut escaped) = (false, false);
    for (i, c) in t.char_indices() {
        match c {
            _ if escaped => escaped = false,
            '\\' if quoted => escaped = true,
            '"' => quoted = !quoted,
            '#' if !quoted => return t[..i].trim_end(),
            _ => {}
        }
    }
    t
}

/// Notes bytes after the data that no declared field accounts for: most often a `define
/// Lattice` that does not give all the sizes (`8 8` over 8³ data). With more than one field
/// declared, the others' sections follow and are noted as not read already.
fn trailing(notes: &mut Vec<String>, rest: &[u8], fields: usize, raw: bool) {
    let n = rest.trim_ascii().len();
    if n > 0 && fields <= 1 {
        // Raw data is cut by the sizes; compressed and text data end by themselves.
        let hint = if raw {
            " (does `define Lattice` give all the sizes?)"
        } else {
            ""
        };
        notes.push(format!("{n} byte(s) after the data ignored{hint}"));
    }
}

pub(crate) fn parse(path: &Path) -> Result<Parsed, IoError> {
    let bytes = common::map_file(path)?;
    let b: &[u8] = &bytes;
    let syn = |l: usize, m: String| IoError::syntax(path, l, 1, m);
    let (first, mut pos) = common::next_line(b, 0).ok_or_else(|| syn(1, "empty file".into()))?;
    let first = String::from_utf8_lossy(first).to_string();
    let words: Vec<&str> = first.split_whitespace().collect();
    if !(words.first() == Some(&"#") && matches!(words.get(1), Some(&"AmiraMesh") | Some(&"Avizo")))
    {
        return Err(syn(
            1,
            format!(
                "expected `# AmiraMesh BINARY-LITTLE-ENDIAN 2.1` or similar, found `{}`",
                common::printable(first.as_bytes(), 60)
            ),
        ));
    }
    let (binary, order) = if words.contains(&"BINARY-LITTLE-ENDIAN") {
        (true, ByteOrder::Little)
    } else if words.contains(&"BINARY") {
        (true, ByteOrder::Big)
    } else if words.contains(&"ASCII") {
        (false, ByteOrder::Little)
    } else {
        return Err(syn(
            1,
            "the first line must say ASCII, BINARY or BINARY-LITTLE-ENDIAN".into(),
        ));
    };
    // The versions the reference guide describes; Avizo writes 2.1 as well.
    let version = words.last().copied().unwrap_or("");
    let mut notes = Vec::new();
    if !matches!(version, "1.0" | "2.0" | "2.1" | "3.0") {
        notes.push(format!(
            "AmiraMesh version `{}` is not one this reader knows (1.0, 2.0, 2.1, 3.0): read as 2.1",
            common::printable(version.as_bytes(), 20)
        ));
    }
    let mut lineno = 1;
    // Braces outside quotes: `(depth, line of the outermost open one)`.
    let mut depth = 0usize;
    let mut opened_at = 0;
    let mut dims: Option<[usize; 3]> = None;
    let mut bbox: Option<Vec<f64>> = None;
    let mut unit: Option<String> = None;
    // type, name, label, (codec, compressed size)
    type Field = (DiskType, String, String, Option<(String, usize)>);
    let mut field: Option<Field> = None;
    let mut data_start = None;
    // Data sections declared (`… } @N`, Lattice or not): with more than one, the others'
    // data follow the one read. Their labels, and whether the header has ended.
    let mut fields = 0usize;
    let mut labels: Vec<String> = Vec::new();
    let mut in_data = false;
    while let Some((line, next)) = common::next_line(b, pos) {
        lineno += 1;
        pos = next;
        let text = String::from_utf8_lossy(line).to_string();
        let t = text.trim();
        if t.starts_with('@') && field.as_ref().is_some_and(|f| t == f.2) {
            if in_data {
                // The header was checked where its first data section began.
                data_start = Some(pos);
                break;
            }
            if depth > 0 {
                // Amira's own parser refuses this; read on, a parameter after the brace that
                // should have closed the block would be taken for one inside it.
                return Err(syn(
                    opened_at,
                    format!(
                        "the `{{` opened on line {opened_at} is not closed before the data section `{t}` on line {lineno}"
                    ),
                ));
            }
            data_start = Some(pos);
            break;
        }
        // Past the header (the data of a field before the one read: a vector field first),
        // the bytes are data, not lines: only the label of the data read is looked for
        // (review41: brace bytes in a vector field's data had failed the load).
        if in_data {
            continue;
        }
        if t.starts_with('@') && labels.iter().any(|l| l == t) {
            if depth > 0 {
                return Err(syn(
                    opened_at,
                    format!(
                        "the `{{` opened on line {opened_at} is not closed before the data section `{t}` on line {lineno}"
                    ),
                ));
            }
            in_data = true;
            continue;
        }
        if t.starts_with('#') || t.is_empty() {
            continue;
        }
        let t = without_comment(t);
        let mut quoted = false;
        let mut escaped = false;
        for c in t.chars() {
            if escaped {
                escaped = false;
                continue;
            }
            match c {
                '\\' if quoted => escaped = true,
                '"' => quoted = !quoted,
                '{' if !quoted => {
                    if depth == 0 {
                        opened_at = lineno;
                    }
                    depth += 1;
                }
                '}' if !quoted => {
                    depth = depth
                        .checked_sub(1)
                        .ok_or_else(|| syn(lineno, format!("a `}}` that closes no `{{`: `{t}`")))?;
                }
                _ => {}
            }
        }
        let w: Vec<&str> = t.split_whitespace().collect();
        if w[0] == "define" {
            if w.get(1) == Some(&"Lattice") {
                let v: Option<Vec<usize>> = w[2..].iter().map(|x| x.parse().ok()).collect();
                match v {
                    Some(v) if (1..=3).contains(&v.len()) && !v.contains(&0) => {
                        let mut d = [1; 3];
                        d[..v.len()].copy_from_slice(&v);
                        dims = Some(d);
                    }
                    _ => {
                        return Err(syn(
                            lineno,
                            format!(
                                "expected `define Lattice nx ny nz` with sizes ≥ 1, found `{t}`"
                            ),
                        ))
                    }
                }
            }
            continue;
        }
        // A parameter's value ends at the `,` or `}` after it (Parameters { … } may be one line).
        let value = |k: usize| {
            let rest = &t[k..];
            rest[..rest.find([',', '}', '{']).unwrap_or(rest.len())].trim()
        };
        if let Some(k) = t.find("BoundingBox") {
            let v: Vec<f64> = value(k + 11)
                .split(|c: char| c.is_whitespace() || c == ',')
                .filter_map(|x| x.parse().ok())
                .collect();
            if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
                return Err(syn(
                    lineno,
                    format!("expected BoundingBox with 6 finite numbers, found `{t}`"),
                ));
            }
            bbox = Some(v);
        }
        if let Some(k) = t.find("Coordinates") {
            // Avizo: Parameters { Units { Coordinates "µm" } }
            let v = value(k + 11).trim_matches('"');
            if !v.is_empty() {
                unit = Some(v.to_string());
            }
        }
        if let Some(k) = t.find("CoordType") {
            let v = value(k + 9).trim_matches('"');
            if v != "uniform" {
                return Err(IoError::unsupported(
                    path,
                    format!("line {lineno}: CoordType \"{v}\" (only uniform lattices)"),
                ));
            }
        }
        if let Some((_, after)) = t.rsplit_once('}') {
            let after = after.trim();
            if after.starts_with('@') {
                let end = after.find('(').unwrap_or(after.len());
                labels.push(after[..end].trim().to_string());
                fields += 1;
            }
        }
        if w[0] == "Lattice" && t.contains('{') {
            // Lattice { short Data } @1(HxByteRLE,123)
            let inner = t.split_once('{').and_then(|(_, r)| r.split_once('}'));
            let Some((decl, rest)) = inner else {
                return Err(syn(
                    lineno,
                    format!("expected `Lattice {{ type name }} @N`, found `{t}`"),
                ));
            };
            let dw: Vec<&str> = decl.split_whitespace().collect();
            let rest = rest.trim();
            let label_end = rest.find('(').unwrap_or(rest.len());
            let label = rest[..label_end].trim().to_string();
            if dw.len() != 2 || !label.starts_with('@') {
                return Err(syn(
                    lineno,
                    format!("expected `Lattice {{ type name }} @N`, found `{t}`"),
                ));
            }
            let codec = if label_end < rest.len() {
                let c = rest[label_end + 1..].trim_end_matches(')');
                let (name, n) = c
                    .split_once(',')
                    .ok_or_else(|| syn(lineno, format!("expected `(codec,size)`, found `{c}`")))?;
                let n: usize = n
                    .trim()
                    .parse()
                    .map_err(|_| syn(lineno, format!("expected a compressed size, found `{n}`")))?;
                Some((name.trim().to_string(), n))
            } else {
                None
            };
            match (am_type(dw[0]), field.is_some()) {
                (Some(ty), false) => field = Some((ty, dw[1].to_string(), label, codec)),
                (_, true) => notes.push(format!("lattice field `{}` ({}) not read", dw[1], dw[0])),
                (None, false) => {
                    if dw[0].contains('[') {
                        notes.push(format!(
                            "lattice field `{}` ({}) is not scalar",
                            dw[1], dw[0]
                        ));
                    } else {
                        return Err(syn(lineno, format!("unknown lattice type `{}`", dw[0])));
                    }
                }
            }
        }
        if lineno > 100_000 {
            return Err(syn(lineno, "header too long".into()));
        }
    }
    let dims = dims.ok_or_else(|| IoError::invalid(path, "no `define Lattice nx ny nz`"))?;
    let (disk, name, label, codec) = field.ok_or_else(|| {
        if notes.iter().any(|n| n.contains("not scalar")) {
            IoError::unsupported(path, "no scalar Lattice field (vector data)")
        } else {
            IoError::invalid(path, "no `Lattice { type name } @N` declaration")
        }
    })?;
    let start = data_start
        .ok_or_else(|| IoError::invalid(path, format!("data section {label} not found")))?;
    notes.insert(0, format!("lattice field `{name}`"));
    let mut spacing = [1.0; 3];
    let mut origin = [0.0; 3];
    match bbox {
        Some(v) => {
            for a in 0..3 {
                origin[a] = v[2 * a];
                if dims[a] > 1 {
                    let s = (v[2 * a + 1] - v[2 * a]) / (dims[a] - 1) as f64;
                    if !(s.is_finite() && s > 0.0) {
                        return Err(IoError::invalid(
                            path,
                            format!("BoundingBox {v:?} gives spacing {s} on axis {a}"),
                        ));
                    }
                    spacing[a] = s;
                }
            }
        }
        None => notes.push("no BoundingBox: unit spacing at the origin".into()),
    }
    let n = crate::data::checked_voxel_count(dims)
        .ok_or_else(|| IoError::invalid(path, format!("Lattice {dims:?} overflows")))?;
    let expected = n
        .checked_mul(disk.size())
        .ok_or_else(|| IoError::invalid(path, format!("Lattice {dims:?} overflows")))?;
    let (payload, offset, encoding, porder) = match (&codec, binary) {
        (_, false) => {
            let (v, end) = common::parse_ascii(path, b, start, disk, n)?;
            trailing(&mut notes, &b[end.min(b.len())..], fields, false);
            (Bytes::Owned(v), 0, Encoding::Raw, ByteOrder::Little)
        }
        (None, true) => {
            trailing(
                &mut notes,
                &b[start.saturating_add(expected).min(b.len())..],
                fields,
                true,
            );
            (bytes, start, Encoding::Raw, order)
        }
        (Some((c, size)), true) => {
            let end = start
                .checked_add(*size)
                .filter(|&e| e <= b.len())
                .ok_or_else(|| {
                    IoError::data(
                        path,
                        start as u64,
                        format!("{c} data of {size} bytes runs past the end of the file"),
                    )
                })?;
            let decoded = match c.as_str() {
                "HxByteRLE" => (
                    Bytes::Owned(unrle(path, start, &b[start..end], expected)?),
                    0,
                    Encoding::Raw,
                    order,
                ),
                "HxZip" => {
                    // review37: a 1 KB stream for 1500³ had been inflated, then said to leave
                    // "only 1024 bytes" at byte 0, as if the file held no more.
                    let claim = |what: String| {
                        IoError::data(
                            path,
                            start as u64,
                            format!("the lattice needs {expected} bytes but its {size} bytes of HxZip data {what}"),
                        )
                    };
                    if expected as u64
                        > (*size as u64)
                            .saturating_mul(common::MAX_INFLATE_RATIO)
                            .saturating_add(1 << 16)
                    {
                        return Err(claim("cannot inflate to that much".into()));
                    }
                    let v = common::inflate_capped(path, start, &b[start..end], expected)?;
                    if v.len() < expected {
                        return Err(claim(format!("inflate to only {}", v.len())));
                    }
                    (Bytes::Owned(v), 0, Encoding::Raw, order)
                }
                other => return Err(IoError::unsupported(path, format!("data codec {other}"))),
            };
            trailing(&mut notes, &b[end..], fields, false);
            decoded
        }
    };
    Ok(Parsed {
        format: Format::Amira,
        dims,
        frames: 1,
        disk,
        byte_order: (binary && disk.size() > 1).then_some(order),
        spacing,
        origin,
        direction: IDENTITY3,
        orientation: "none".into(),
        rescale: None,
        payload: Payload {
            bytes: payload,
            offset,
            encoding,
            skip: 0,
            order: porder,
            file: path.to_path_buf(),
        },
        decoded: None,
        notes,
        unit,
        space: None,
    })
}

#[cfg(test)]
mod tests {
    use super::super::common::{fuzz, test_file};
    use super::super::formats::{load, LoadOptions};
    use crate::data::Voxels;

    fn head(mode: &str, ty: &str, codec: &str) -> String {
        format!(
            "# AmiraMesh {mode} 2.1\n\n\ndefine Lattice 3 2 2\n\nParameters {{\n    Content \"3x2x2 {ty}, uniform coordinates\",\n    \
             BoundingBox 1 2 0 3 -1 1,\n    CoordType \"uniform\"\n}}\n\nLattice {{ {ty} Data }} @1{codec}\n\n# Data section follows\n@1\n"
        )
    }

    /// HxByteRLE encoder for tests: runs of equal bytes, literals otherwise.
    fn rle(d: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        let mut i = 0;
        while i < d.len() {
            let mut r = 1;
            while i + r < d.len() && d[i + r] == d[i] && r < 127 {
                r += 1;
            }
            if r >= 2 {
                out.extend_from_slice(&[r as u8, d[i]]);
                i += r;
            } else {
                let mut l = 1;
                while i + l < d.len()
                    && l < 127
                    && !(i + l + 1 < d.len() && d[i + l] == d[i + l + 1])
                {
                    l += 1;
                }
                out.push(0x80 | l as u8);
                out.extend_from_slice(&d[i..i + l]);
                i += l;
            }
        }
        out
    }

    #[test]
    fn amira_binary_ascii_rle_zip() {
        let vals: Vec<i16> = vec![1, 1, 1, -2, 300, 300, 0, 0, 0, 0, 7, -32768];
        let want = Voxels::I16(vals.clone());
        let le: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
        let be: Vec<u8> = vals.iter().flat_map(|v| v.to_be_bytes()).collect();
        let zl = {
            use std::io::Write;
            let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
            e.write_all(&le).unwrap();
            e.finish().unwrap()
        };
        let cases: Vec<(String, Vec<u8>)> = vec![
            (head("BINARY-LITTLE-ENDIAN", "short", ""), le.clone()),
            (head("3D BINARY", "short", ""), be.clone()),
            (
                head(
                    "BINARY-LITTLE-ENDIAN",
                    "short",
                    &format!("(HxByteRLE,{})", rle(&le).len()),
                ),
                rle(&le),
            ),
            (
                head(
                    "BINARY-LITTLE-ENDIAN",
                    "short",
                    &format!("(HxZip,{})", zl.len()),
                ),
                zl.clone(),
            ),
            (
                head("3D ASCII", "short", ""),
                b"1 1 1 -2\n300 300 0 0\n0 0 7 -32768\n".to_vec(),
            ),
        ];
        for (h, d) in &cases {
            let mut f = h.clone().into_bytes();
            f.extend_from_slice(d);
            f.extend_from_slice(b"\n");
            let l = load(&test_file("a.am", &f), &LoadOptions::default())
                .unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(l.field.voxels(), &want, "{h}");
            assert_eq!(l.field.spacing(), [0.5, 3.0, 2.0]);
            assert_eq!(l.field.origin(), [1.0, 0.0, -1.0]);
            fuzz("f.am", &f, 150, 50 + f.len() as u64, &[]);
        }
        let e = load(
            &test_file("b.am", head("BINARY", "float[3]", "").as_bytes()),
            &LoadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("unsupported"), "{e}");
        let mut f = head("BINARY", "short", "").into_bytes();
        f.extend_from_slice(&be[..5]);
        let e = load(&test_file("c.am", &f), &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("truncated"), "{e}");
        let bytes: Vec<u8> = vec![5; 12];
        let mut f = head("BINARY-LITTLE-ENDIAN", "byte", "(HxByteRLE,2)").into_bytes();
        f.extend_from_slice(&[12, 5]);
        assert_eq!(
            load(&test_file("d.am", &f), &LoadOptions::default())
                .unwrap()
                .field
                .voxels(),
            &Voxels::U8(bytes)
        );
    }

    /// review37: a `define Lattice` short of a size, an unclosed `Parameters {` and an unknown
    /// version had all loaded without a word.
    #[test]
    fn header_faults_are_said() {
        let le: Vec<u8> = (0..12i16).flat_map(|v| v.to_le_bytes()).collect();
        let with = |h: &str| {
            let mut f = h.as_bytes().to_vec();
            f.extend_from_slice(&le);
            f.push(b'\n');
            load(&test_file("h.am", &f), &LoadOptions::default())
        };
        let good = head("BINARY-LITTLE-ENDIAN", "short", "");
        let l = with(&good).unwrap();
        assert_eq!(l.meta.notes, ["lattice field `Data`"]);
        // 3×2 of the 3×2×2 shorts: the other 12 bytes are said.
        let l = with(&good.replace("Lattice 3 2 2", "Lattice 3 2")).unwrap();
        assert_eq!(l.field.dims(), [3, 2, 1]);
        assert!(
            l.meta
                .notes
                .iter()
                .any(|n| n.starts_with("12 byte(s) after the data ignored")),
            "{:?}",
            l.meta.notes
        );
        // With a second field declared, its section follows: nothing more to say.
        let two = good.replace("} @1\n", "} @1\nLattice { float Other } @2\n");
        let l = with(&two).unwrap();
        assert!(l
            .meta
            .notes
            .iter()
            .any(|n| n.contains("`Other` (float) not read")));
        assert!(!l.meta.notes.iter().any(|n| n.contains("after the data")));
        let e = with(&good.replace("\n}\n", "\n")).unwrap_err().to_string();
        assert!(
            e.contains(":6:") && e.contains("not closed before the data section `@1` on line 14"),
            "{e}"
        );
        let e = with(&good.replace("}\n\nLattice", "}}\n\nLattice"))
            .unwrap_err()
            .to_string();
        assert!(e.contains(":10:") && e.contains("closes no"), "{e}");
        // Braces inside quotes (escaped quotes too) and after a `#` are text.
        for (from, to) in [
            ("uniform coordinates", "a { in quotes"),
            ("uniform coordinates", "a \\\" { in quotes"),
            ("CoordType \"uniform\"", "CoordType \"uniform\" # a { here"),
        ] {
            let h = good.replace(from, to);
            assert_ne!(h, good);
            let l = with(&h).unwrap_or_else(|e| panic!("{h}: {e}"));
            assert_eq!(l.field.dims(), [3, 2, 2]);
        }
        // review41: a vector field's data before the scalar's are data, braces and all.
        let vec_first = good.replace(
            "Lattice { short Data } @1\n\n# Data section follows\n@1\n",
            "Lattice { float[3] Vec } @1\nLattice { short Data } @2\n\n@1\n",
        );
        assert_ne!(vec_first, good);
        let mut f = vec_first.into_bytes();
        f.extend(b"{}}{\n}\x00{".iter().cycle().take(3 * 12 * 4));
        f.extend_from_slice(b"\n@2\n");
        f.extend_from_slice(&le);
        f.push(b'\n');
        let l =
            load(&test_file("v.am", &f), &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(l.field.voxels(), &Voxels::I16((0..12).collect()));
        assert!(
            l.meta.notes.iter().any(|n| n.contains("not scalar")),
            "{:?}",
            l.meta.notes
        );
        // HxZip data that cannot hold the lattice is said at its start, in its own terms.
        let zl = {
            use std::io::Write;
            let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
            e.write_all(&le[..20]).unwrap();
            e.finish().unwrap()
        };
        let h = head(
            "BINARY-LITTLE-ENDIAN",
            "short",
            &format!("(HxZip,{})", zl.len()),
        );
        let mut f = h.clone().into_bytes();
        f.extend_from_slice(&zl);
        let e = load(&test_file("z.am", &f), &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(&format!("at byte {}", h.len()))
                && e.contains(&format!(
                    "needs 24 bytes but its {} bytes of HxZip data inflate to only 20",
                    zl.len()
                )),
            "{e}"
        );
        let mut f = h
            .replace("Lattice 3 2 2", "Lattice 1500 1500 1500")
            .into_bytes();
        f.extend_from_slice(&zl);
        let e = load(&test_file("z.am", &f), &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("cannot inflate to that much"), "{e}");
        let l = with(&good.replace(" 2.1\n", " 99.9\n")).unwrap();
        assert!(
            l.meta
                .notes
                .iter()
                .any(|n| n.contains("version `99.9` is not one")),
            "{:?}",
            l.meta.notes
        );
    }

    #[test]
    fn one_line_parameters_and_units() {
        let le: Vec<u8> = (0..12i16).flat_map(|v| v.to_le_bytes()).collect();
        let mut f = b"# AmiraMesh BINARY-LITTLE-ENDIAN 2.1\ndefine Lattice 3 2 2\nParameters { Units { Coordinates \"\xc2\xb5m\" }, BoundingBox 1 2 0 3 -1 1, CoordType \"uniform\" }\nLattice { short Data } @1\n@1\n".to_vec();
        f.extend_from_slice(&le);
        let l =
            load(&test_file("o.am", &f), &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(l.field.spacing(), [0.5, 3.0, 2.0]);
        assert_eq!(l.field.origin(), [1.0, 0.0, -1.0]);
        assert_eq!(l.meta.unit.as_deref(), Some("µm"));
        assert_eq!(
            l.field.world_meta().unit,
            Some(crate::data::LengthUnit::Micrometer)
        );
    }
}
