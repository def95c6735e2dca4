//! Multi-page TIFF stacks (microscopy, Amira's "image stack"), through the `tiff` crate.
//!
//! References: TIFF 6.0; ImageJ's hyperstack ImageDescription (`ImageJ=…`, `images`,
//! `slices`, `channels`, `frames`, `spacing`, `unit`); OME-TIFF's OME-XML (`<Pixels
//! DimensionOrder SizeZ/C/T PhysicalSizeX/Y/Z[Unit]>`).
//!
//! - Every page must be one grey channel of the same width, height and sample type as page
//!   0 (an error names the page otherwise). u8, u16, i16 and f32 are kept; i8 widens to i16;
//!   32/64-bit integers and f64 become f32. Compression, strips and tiles are the crate's
//!   (uncompressed, deflate, LZW, PackBits built in here).
//! - Spacing, in the file's own unit (named, never converted): ImageJ: x, y = 1 / the
//!   X/YResolution tags, z = `spacing`, unit = `unit`; OME: PhysicalSizeX/Y/Z and their units
//!   (µm when absent, as the OME schema says); else the resolution tags with ResolutionUnit
//!   (cm or inch) for x/y and 1 for z, or 1 pixel with no unit.
//! - Hyperstacks (several channels or time points): channel 0 of time point `frame` is read;
//!   a note says so.
//! - Lying headers: pages are counted first (the crate refuses IFD cycles), and the volume's
//!   size is checked against the memory cap and each uncompressed page's strip/tile byte
//!   counts against the page size before any sample is decoded; samples are appended page
//!   by page, so memory grows only with data that exists.

use super::common::{self, ByteOrder, Bytes, DiskType, Encoding, Parsed, Payload};
use super::error::IoError;
use super::formats::{Format, LoadOptions};
use crate::data::{VoxelType, Voxels};
use ::tiff::decoder::{Decoder, DecodingResult, Limits};
use ::tiff::tags::Tag;
use ::tiff::ColorType;
use std::path::Path;

/// What the metadata says about layout and spacing.
#[derive(Debug, Default)]
struct Meta {
    spacing: [Option<f64>; 3],
    unit: Option<String>,
    /// (slices, channels, frames) and the page index of (z, c, t).
    slices: Option<usize>,
    channels: usize,
    times: usize,
    /// Strides of z, c, t in page order.
    strides: Option<[usize; 3]>,
    source: &'static str,
}

/// The usual spellings of micrometres, named one way; other units are kept as written.
fn unit_name(u: &str) -> String {
    match u.trim() {
        "micron" | "microns" | "um" | "µm" | "μm" | "\\u00B5m" | "&#181;m" | "micrometer" => {
            "µm".into()
        }
        other => other.to_string(),
    }
}

fn imagej(desc: &str) -> Option<Meta> {
    if !desc.starts_with("ImageJ=") {
        return None;
    }
    let mut m = Meta {
        channels: 1,
        times: 1,
        source: "ImageJ metadata",
        ..Default::default()
    };
    let mut images = None;
    for line in desc.lines() {
        let Some((k, v)) = line.split_once('=') else {
            continue;
        };
        let v = v.trim();
        match k.trim() {
            "images" => images = v.parse::<usize>().ok(),
            "slices" => m.slices = v.parse().ok(),
            "channels" => m.channels = v.parse().unwrap_or(1),
            "frames" => m.times = v.parse().unwrap_or(1),
            "spacing" => m.spacing[2] = v.parse().ok(),
            "unit" => m.unit = Some(unit_name(v)),
            _ => {}
        }
    }
    let (c, t) = (m.channels.max(1), m.times.max(1));
    if m.slices.is_none() {
        m.slices = images.map(|n| n / (c * t).max(1));
    }
    // ImageJ's page order: channel fastest, then slice, then frame.
    let z = m.slices.unwrap_or(1);
    m.strides = Some([c, 1, c * z]);
    Some(m)
}

/// The value of `name="…"` inside a tag's text.
fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let mut from = 0;
    while let Some(i) = tag[from..].find(name) {
        let at = from + i;
        let before = tag[..at].chars().last();
        let rest = &tag[at + name.len()..];
        if before.is_some_and(char::is_whitespace) {
            if let Some(r) = rest.trim_start().strip_prefix('=') {
                let r = r.trim_start();
                let q = r.chars().next()?;
                if q == '"' || q == '\'' {
                    let end = r[1..].find(q)?;
                    return Some(&r[1..1 + end]);
                }
            }
        }
        from = at + name.len();
    }
    None
}

fn ome(desc: &str) -> Option<Meta> {
    if !desc.contains("<OME") {
        return None;
    }
    let p0 = desc.find("<Pixels").or_else(|| desc.find(":Pixels "))?;
    let p1 = desc[p0..].find('>').map_or(desc.len(), |e| p0 + e);
    let tag = &desc[p0..p1];
    let num = |n: &str| attr(tag, n).and_then(|v| v.parse::<f64>().ok());
    let size = |n: &str| attr(tag, n).and_then(|v| v.parse::<usize>().ok());
    let mut m = Meta {
        spacing: [
            num("PhysicalSizeX"),
            num("PhysicalSizeY"),
            num("PhysicalSizeZ"),
        ],
        channels: size("SizeC").unwrap_or(1),
        times: size("SizeT").unwrap_or(1),
        slices: size("SizeZ"),
        source: "OME-XML",
        ..Default::default()
    };
    let units: Vec<String> = [
        "PhysicalSizeXUnit",
        "PhysicalSizeYUnit",
        "PhysicalSizeZUnit",
    ]
    .iter()
    .enumerate()
    .filter(|(a, _)| m.spacing[*a].is_some())
    .map(|(_, u)| unit_name(attr(tag, u).unwrap_or("µm")))
    .collect();
    if let Some(u) = units.first() {
        m.unit = Some(u.clone());
    }
    let (z, c) = (m.slices.unwrap_or(1), m.channels.max(1));
    let t = m.times.max(1);
    let order = attr(tag, "DimensionOrder").unwrap_or("XYZCT");
    let mut stride = 1;
    let mut st = [0usize; 3];
    for ch in order.chars().skip(2) {
        let (i, n) = match ch {
            'Z' => (0, z),
            'C' => (1, c),
            'T' => (2, t),
            _ => continue,
        };
        st[i] = stride;
        stride *= n;
    }
    m.strides = Some(st);
    if units.iter().any(|u| Some(u) != m.unit.as_ref()) {
        m.unit = Some(format!("{} (axes differ: {})", units[0], units.join(", ")));
    }
    Some(m)
}

fn terr(path: &Path, page: usize, e: ::tiff::TiffError) -> IoError {
    IoError::invalid(path, format!("TIFF page {page}: {e}"))
}

fn rational(v: Option<::tiff::decoder::ifd::Value>) -> Option<f64> {
    use ::tiff::decoder::ifd::Value;
    match v? {
        Value::Rational(n, d) if d != 0 => Some(f64::from(n) / f64::from(d)),
        Value::Float(f) => Some(f64::from(f)),
        Value::Double(f) => Some(f),
        _ => None,
    }
}

/// Width, height and sample type of the current page.
fn page_kind(
    path: &Path,
    dec: &mut Decoder<std::io::Cursor<&[u8]>>,
    page: usize,
) -> Result<(u32, u32, ColorType), IoError> {
    let (w, h) = dec.dimensions().map_err(|e| terr(path, page, e))?;
    let c = dec.colortype().map_err(|e| terr(path, page, e))?;
    Ok((w, h, c))
}

pub(crate) fn parse(path: &Path, opts: &LoadOptions) -> Result<Parsed, IoError> {
    let bytes = common::map_file(path)?;
    let file_len = bytes.len();
    let mut dec = Decoder::new(std::io::Cursor::new(&bytes[..]))
        .map_err(|e| IoError::data(path, 0, format!("not a readable TIFF: {e}")))?;
    let cap = common::memory_cap(opts);
    let mut limits = Limits::default();
    limits.decoding_buffer_size = limits.decoding_buffer_size.min(cap as usize);
    dec = dec.with_limits(limits);
    let (w, h, color) = page_kind(path, &mut dec, 0)?;
    let bits = match color {
        ColorType::Gray(b) => b,
        other => {
            return Err(IoError::unsupported(
                path,
                format!("TIFF page 0 is {other:?}: only single-channel grey images form a volume"),
            ))
        }
    };
    let desc = match dec.find_tag(Tag::ImageDescription) {
        Ok(Some(v)) => v.into_string().unwrap_or_default(),
        _ => String::new(),
    };
    let xres = rational(dec.find_tag(Tag::XResolution).ok().flatten());
    let yres = rational(dec.find_tag(Tag::YResolution).ok().flatten());
    let res_unit = dec
        .find_tag_unsigned::<u16>(Tag::ResolutionUnit)
        .ok()
        .flatten()
        .unwrap_or(2);
    // Count the pages and check they agree, before decoding anything. Each IFD takes at
    // least 18 bytes, which bounds an honest count.
    let mut pages = 1usize;
    while dec.more_images() {
        if pages > file_len / 18 + 1 {
            return Err(IoError::invalid(
                path,
                format!("more than {pages} pages in a {file_len}-byte file: the IFD chain lies"),
            ));
        }
        dec.next_image().map_err(|e| terr(path, pages, e))?;
        let k = page_kind(path, &mut dec, pages)?;
        if k != (w, h, color) {
            return Err(IoError::invalid(
                path,
                format!(
                    "TIFF page {pages} is {}×{} {:?}, page 0 is {w}×{h} {color:?}: pages of a stack must agree",
                    k.0, k.1, k.2
                ),
            ));
        }
        pages += 1;
    }
    let mut notes = Vec::new();
    let meta = imagej(&desc).or_else(|| ome(&desc));
    let (indices, spacing, unit, source) = match &meta {
        Some(m) => {
            let (c, t) = (m.channels.max(1), m.times.max(1));
            let z = m.slices.unwrap_or(pages / (c * t).max(1)).max(1);
            let need = z.checked_mul(c).and_then(|x| x.checked_mul(t));
            if need != Some(pages) {
                notes.push(format!(
                    "{} says {z} slices × {c} channels × {t} time points, the file has {pages} pages: read as {pages} slices",
                    m.source
                ));
                ((0..pages).collect::<Vec<_>>(), m, m.unit.clone(), m.source)
            } else {
                if opts.frame >= t {
                    return Err(IoError::invalid(
                        path,
                        format!("time point {} requested but the file has {t}", opts.frame),
                    ));
                }
                let st = m.strides.unwrap_or([1, z, z * c]);
                if c > 1 || t > 1 {
                    notes.push(format!(
                        "hyperstack of {c} channel(s) × {t} time point(s): channel 0 of time point {} read",
                        opts.frame
                    ));
                }
                (
                    (0..z).map(|k| k * st[0] + opts.frame * st[2]).collect(),
                    m,
                    m.unit.clone(),
                    m.source,
                )
            }
        }
        None => {
            static NONE: Meta = Meta {
                spacing: [None; 3],
                unit: None,
                slices: None,
                channels: 1,
                times: 1,
                strides: None,
                source: "",
            };
            ((0..pages).collect(), &NONE, None, "TIFF tags")
        }
    };
    let from_res = |r: Option<f64>| r.filter(|x| x.is_finite() && *x > 0.0).map(|x| 1.0 / x);
    let mut sp = [1.0f64; 3];
    let mut unit = unit;
    for (a, out) in sp.iter_mut().enumerate() {
        let tagged = match a {
            0 => from_res(xres),
            1 => from_res(yres),
            _ => None,
        };
        let v = if meta.is_some() && source == "OME-XML" {
            spacing.spacing[a].or(tagged)
        } else if meta.is_some() {
            if a == 2 {
                spacing.spacing[2]
            } else {
                tagged
            }
        } else if res_unit == 3 || res_unit == 2 {
            tagged
        } else {
            None
        };
        if let Some(v) = v.filter(|v| v.is_finite() && *v > 0.0) {
            *out = v;
        }
    }
    if meta.is_none() {
        unit = match (res_unit, xres.is_some()) {
            (3, true) => Some("cm".into()),
            (2, true) => Some("inch".into()),
            _ => None,
        };
        if unit.is_none() {
            notes.push("no ImageJ or OME metadata and no resolution unit: spacing 1 pixel".into());
        }
    }
    let nz = indices.len();
    let count = (w as u64) * (h as u64) * nz as u64;
    if !matches!(bits, 8 | 16 | 32 | 64) {
        return Err(IoError::unsupported(
            path,
            format!("{bits}-bit grey TIFF samples"),
        ));
    }
    let dims = [w as usize, h as usize, nz];
    if dims.contains(&0) {
        return Err(IoError::invalid(
            path,
            format!("TIFF pages of {w}×{h} pixels"),
        ));
    }
    // In memory: 8 → 1 byte, 16 → 2, 32 and 64 → 4 (f32).
    let needed = count.saturating_mul((u64::from(bits) / 8).min(4));
    if needed > cap {
        return Err(IoError::TooLarge {
            path: path.to_path_buf(),
            needed,
            cap,
        });
    }
    let page_bytes = (w as u64) * (h as u64) * u64::from(bits) / 8;
    let mut out: Option<Voxels> = None;
    let mut disk_type = DiskType::U8;
    let mut loss = 0u64;
    for (zi, &page) in indices.iter().enumerate() {
        dec.seek_to_image(page).map_err(|e| terr(path, page, e))?;
        check_page_bytes(path, &mut dec, page, page_bytes)?;
        let r = dec.read_image().map_err(|e| terr(path, page, e))?;
        let (t, v) = convert(r, &mut loss)
            .ok_or_else(|| IoError::unsupported(path, format!("TIFF page {page}: sample type")))?;
        if zi == 0 {
            disk_type = t;
            out = Some(alloc(&v, (count as usize).min(1 << 28)));
        }
        if t != disk_type {
            return Err(IoError::invalid(
                path,
                format!(
                    "TIFF page {page} decodes to {}, page 0 to {}",
                    t.name(),
                    disk_type.name()
                ),
            ));
        }
        if let Some(o) = out.as_mut() {
            if v.len() != (w as usize) * (h as usize) || !append(o, v) {
                return Err(IoError::invalid(
                    path,
                    format!("TIFF page {page} decodes to a wrong number of samples"),
                ));
            }
        }
        if let Some(c) = opts.cancel {
            if c() {
                return Err(IoError::Cancelled {
                    path: path.to_path_buf(),
                });
            }
        }
        if let Some(pr) = opts.progress {
            pr((zi + 1) as f32 / nz as f32);
        }
    }
    if loss > 0 {
        notes.push(format!(
            "{loss} sample(s) not exactly representable in f32 were rounded"
        ));
    }
    let out = out.ok_or_else(|| IoError::invalid(path, "no TIFF page decoded"))?;
    let orientation = match &meta {
        Some(m) => format!("none (TIFF; spacing from {})", m.source),
        None => "none (TIFF)".into(),
    };
    Ok(Parsed {
        format: Format::Tiff,
        dims,
        frames: 1,
        disk: disk_type,
        byte_order: (disk_type.size() > 1).then_some(if bytes.starts_with(b"MM") {
            ByteOrder::Big
        } else {
            ByteOrder::Little
        }),
        spacing: sp,
        origin: [0.0; 3],
        direction: crate::data::IDENTITY3,
        orientation,
        rescale: None,
        payload: Payload {
            bytes: Bytes::Owned(Vec::new()),
            offset: 0,
            encoding: Encoding::Raw,
            skip: 0,
            order: ByteOrder::Little,
            file: path.to_path_buf(),
        },
        decoded: Some(out),
        unit,
        notes,
    })
}

/// An uncompressed page must have the bytes its size needs; a compressed one cannot hold
/// more than a bounded ratio (LZW's longest code is 4096 bytes).
fn check_page_bytes(
    path: &Path,
    dec: &mut Decoder<std::io::Cursor<&[u8]>>,
    page: usize,
    page_bytes: u64,
) -> Result<(), IoError> {
    let counts = dec
        .find_tag(Tag::StripByteCounts)
        .ok()
        .flatten()
        .or_else(|| dec.find_tag(Tag::TileByteCounts).ok().flatten());
    let offsets = dec
        .find_tag(Tag::StripOffsets)
        .ok()
        .flatten()
        .or_else(|| dec.find_tag(Tag::TileOffsets).ok().flatten());
    let comp = dec
        .find_tag_unsigned::<u16>(Tag::Compression)
        .ok()
        .flatten()
        .unwrap_or(1);
    let Some(counts) = counts.and_then(|c| c.into_u64_vec().ok()) else {
        return Err(IoError::invalid(
            path,
            format!("TIFF page {page} has no strip or tile byte counts"),
        ));
    };
    let file_len = dec.inner().get_ref().len() as u64;
    if let Some(off) = offsets.and_then(|o| o.into_u64_vec().ok()) {
        for (o, c) in off.iter().zip(&counts) {
            if o.saturating_add(*c) > file_len {
                return Err(IoError::data(
                    path,
                    *o,
                    format!("TIFF page {page}: a strip/tile of {c} bytes starts here, past the end of the {file_len}-byte file"),
                ));
            }
        }
    }
    let have: u64 = counts.iter().fold(0u64, |a, &c| a.saturating_add(c));
    let bound = if comp == 1 {
        have
    } else {
        have.saturating_mul(4096).saturating_add(1 << 16)
    };
    if bound < page_bytes && comp == 1 {
        return Err(IoError::invalid(
            path,
            format!("TIFF page {page}: {page_bytes} bytes of samples needed, its strips/tiles hold {have}"),
        ));
    }
    if bound < page_bytes {
        return Err(IoError::invalid(
            path,
            format!("TIFF page {page}: {have} compressed bytes cannot hold {page_bytes} bytes of samples"),
        ));
    }
    Ok(())
}

fn convert(r: DecodingResult, loss: &mut u64) -> Option<(DiskType, Voxels)> {
    const EXACT: f64 = (1u64 << 24) as f64;
    let mut lossy = |x: f64| {
        if x.abs() > EXACT && f64::from(x as f32) != x {
            *loss += 1;
        }
        x as f32
    };
    Some(match r {
        DecodingResult::U8(v) => (DiskType::U8, Voxels::U8(v)),
        DecodingResult::U16(v) => (DiskType::U16, Voxels::U16(v)),
        DecodingResult::I16(v) => (DiskType::I16, Voxels::I16(v)),
        DecodingResult::F32(v) => (DiskType::F32, Voxels::F32(v)),
        DecodingResult::I8(v) => (
            DiskType::I8,
            Voxels::I16(v.into_iter().map(i16::from).collect()),
        ),
        DecodingResult::U32(v) => (
            DiskType::U32,
            Voxels::F32(v.into_iter().map(|x| lossy(f64::from(x))).collect()),
        ),
        DecodingResult::I32(v) => (
            DiskType::I32,
            Voxels::F32(v.into_iter().map(|x| lossy(f64::from(x))).collect()),
        ),
        DecodingResult::U64(v) => (
            DiskType::U64,
            Voxels::F32(v.into_iter().map(|x| lossy(x as f64)).collect()),
        ),
        DecodingResult::I64(v) => (
            DiskType::I64,
            Voxels::F32(v.into_iter().map(|x| lossy(x as f64)).collect()),
        ),
        DecodingResult::F64(v) => (
            DiskType::F64,
            Voxels::F32(v.into_iter().map(|x| x as f32).collect()),
        ),
        DecodingResult::F16(v) => (
            DiskType::F32,
            Voxels::F32(v.into_iter().map(f32::from).collect()),
        ),
    })
}

fn alloc(v: &Voxels, cap: usize) -> Voxels {
    let t = match v {
        Voxels::U8(_) => VoxelType::U8,
        Voxels::U16(_) => VoxelType::U16,
        Voxels::I16(_) => VoxelType::I16,
        Voxels::F32(_) => VoxelType::F32,
    };
    common::alloc_voxels(t, cap)
}

fn append(o: &mut Voxels, v: Voxels) -> bool {
    match (o, v) {
        (Voxels::U8(a), Voxels::U8(b)) => a.extend(b),
        (Voxels::U16(a), Voxels::U16(b)) => a.extend(b),
        (Voxels::I16(a), Voxels::I16(b)) => a.extend(b),
        (Voxels::F32(a), Voxels::F32(b)) => a.extend(b),
        _ => return false,
    }
    true
}

#[cfg(test)]
mod tests {
    use super::super::common::fuzz;
    use super::super::formats::load;
    use super::super::info::info;
    use super::*;

    fn repo_data(name: &str) -> std::path::PathBuf {
        std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data")).join(name)
    }

    fn values(v: &Voxels) -> Vec<f64> {
        (0..v.len()).map(|i| v.get_f64(i)).collect()
    }

    #[test]
    fn imagej_hyperstack_from_tifffile() {
        // tifffile 2025 (imagej=True, zlib): u16 ZCYX 3×2×4×5, value 1000c + 100z + 10y + x,
        // resolution (1/0.25, 1/0.5) px per µm, spacing 2.0, unit um.
        let p = repo_data("imagej_zcyx_u16.tif");
        let l = load(&p, &LoadOptions::default()).unwrap();
        assert_eq!(l.field.dims(), [5, 4, 3]);
        assert_eq!(l.field.voxel_type(), VoxelType::U16);
        assert_eq!(l.field.spacing(), [0.25, 0.5, 2.0]);
        assert_eq!(l.meta.unit.as_deref(), Some("µm"));
        let mut want = Vec::new();
        for z in 0..3 {
            for y in 0..4 {
                for x in 0..5 {
                    want.push(f64::from(100 * z + 10 * y + x));
                }
            }
        }
        assert!(values(l.field.voxels()) == want, "values differ");
        assert!(
            l.meta.notes.iter().any(|n| n.contains("2 channel")),
            "{:?}",
            l.meta.notes
        );
        let i = info(&p, &LoadOptions::default()).unwrap();
        assert_eq!(i.format, "TIFF");
        assert_eq!(i.to_json()["unit"], "µm");
    }

    #[test]
    fn ome_tiff_tiled_lzw_f32() {
        // tifffile (ome=True, tile 16×16, LZW): f32 ZYX 2×32×32, v = z + 0.5y − 0.25x,
        // PhysicalSize X/Y/Z = 0.125 / 0.25 / 1.5 µm.
        let l = load(&repo_data("ome_tiled_f32.ome.tif"), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.dims(), [32, 32, 2]);
        assert_eq!(l.field.spacing(), [0.125, 0.25, 1.5]);
        assert_eq!(l.meta.unit.as_deref(), Some("µm"));
        let mut want = Vec::new();
        for z in 0..2 {
            for y in 0..32 {
                for x in 0..32 {
                    want.push(f64::from((z as f32) + 0.5 * y as f32 - 0.25 * x as f32));
                }
            }
        }
        assert!(values(l.field.voxels()) == want, "values differ");
    }

    #[test]
    fn plain_big_endian_packbits_i16_and_mixed_pages() {
        // tifffile (packbits, big-endian, 2 rows per strip): i16 3×7×6, v = −300 + 50z + 7y + x.
        let l = load(
            &repo_data("plain_i16_packbits_be.tif"),
            &LoadOptions::default(),
        )
        .unwrap();
        assert_eq!(l.field.dims(), [6, 7, 3]);
        assert_eq!(l.field.voxel_type(), VoxelType::I16);
        assert_eq!(l.meta.byte_order, Some(ByteOrder::Big));
        let mut want = Vec::new();
        for z in 0..3 {
            for y in 0..7 {
                for x in 0..6 {
                    want.push(f64::from(-300 + 50 * z + 7 * y + x));
                }
            }
        }
        assert!(values(l.field.voxels()) == want, "values differ");
        let e = load(&repo_data("mixed_sizes.tif"), &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("page 1") && e.contains("mixed_sizes.tif"), "{e}");
    }

    #[test]
    fn fuzz_tiff() {
        for (k, name) in [
            "imagej_zcyx_u16.tif",
            "ome_tiled_f32.ome.tif",
            "plain_i16_packbits_be.tif",
        ]
        .iter()
        .enumerate()
        {
            let b = std::fs::read(repo_data(name)).unwrap();
            fuzz("f.tif", &b, 300, 40 + k as u64, &[]);
        }
    }

    #[test]
    fn lying_strip_counts_are_refused() {
        // Uncompressed 1-page u8 TIFF written by hand: 4×4, one strip.
        let mut b = Vec::new();
        b.extend_from_slice(b"II*\0");
        b.extend_from_slice(&8u32.to_le_bytes());
        let entries: [(u16, u16, u32, u32); 8] = [
            (256, 4, 1, 60000), // width: a lie, 60000 px
            (257, 4, 1, 60000), // height
            (258, 3, 1, 8),
            (259, 3, 1, 1),
            (262, 3, 1, 1),
            (273, 4, 1, 200),
            (278, 4, 1, 60000),
            (279, 4, 1, 16),
        ];
        b.extend_from_slice(&(entries.len() as u16).to_le_bytes());
        for (tag, ty, n, v) in entries {
            b.extend_from_slice(&tag.to_le_bytes());
            b.extend_from_slice(&ty.to_le_bytes());
            b.extend_from_slice(&n.to_le_bytes());
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&0u32.to_le_bytes());
        b.resize(216, 7);
        let p = super::super::common::test_file("lie.tif", &b);
        let e = load(&p, &LoadOptions::default()).unwrap_err().to_string();
        assert!(
            e.contains("lie.tif") && (e.contains("hold") || e.contains("cap")),
            "{e}"
        );
    }
}
