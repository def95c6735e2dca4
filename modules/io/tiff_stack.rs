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
//! - Spacing, in the file's own unit (named, not converted to mm; the field carries it):
//!   ImageJ: x, y = 1 / the X/YResolution tags, z = `spacing`, unit = `unit`; OME:
//!   PhysicalSizeX/Y/Z and their units (µm when absent, as the OME schema says; axes in
//!   different length units, such as nm in z with µm in x/y, are converted to x's unit, with
//!   a note); else the resolution tags with ResolutionUnit (cm or inch) for x/y and 1 for z,
//!   or 1 pixel with no unit.
//! - Hyperstacks (several channels or time points): channel `zarr.channel` (0 by default) of
//!   time point `frame` is read; a note says so. The reader picks them, so the parsed file
//!   holds one frame.
//! - Integrity: deflate strips and tiles are zlib streams, each inflated to its end and its
//!   Adler-32 checked before the crate decodes the page (the crate stops at the samples it
//!   needs, so the checksum would go unread); a damaged one is an error naming page and byte.
//!   LZW and PackBits carry no checksum.
//! - Lying headers: the IFD chain is walked by hand first (every pointer inside the file, every
//!   IFD's entries fitting, no IFD twice: a loop is an error naming the byte of the pointer),
//!   then pages are counted with the crate (which refuses IFD cycles too), and the volume's
//!   size is checked against the memory cap and each uncompressed page's strip/tile byte
//!   counts against the page size before any sample is decoded; samples are appended page
//!   by page, so memory grows only with data that exists.

use super::common::{self, ByteOrder, Bytes, DiskType, Encoding, Parsed, Payload};
use super::error::IoError;
use super::formats::{Format, LoadOptions};
use crate::data::{LengthUnit, VoxelType, Voxels};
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
    /// Axes whose spacing was converted to the first axis's unit (a note each).
    converted: Vec<String>,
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
    let axes: Vec<(usize, String)> = [
        "PhysicalSizeXUnit",
        "PhysicalSizeYUnit",
        "PhysicalSizeZUnit",
    ]
    .iter()
    .enumerate()
    .filter(|(a, _)| m.spacing[*a].is_some())
    .map(|(a, u)| (a, unit_name(attr(tag, u).unwrap_or("µm"))))
    .collect();
    let units: Vec<String> = axes.iter().map(|(_, u)| u.clone()).collect();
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
        let known: Option<Vec<LengthUnit>> = units.iter().map(|u| LengthUnit::parse(u)).collect();
        match known {
            // Lengths in different units (µm in x/y, nm in z): z is converted to x's unit,
            // or the geometry would be 1000× off along it.
            Some(k) => {
                for ((a, name), u) in axes.iter().zip(&k) {
                    if *u != k[0] {
                        if let Some(v) = m.spacing[*a].as_mut() {
                            *v *= u.meters() / k[0].meters();
                        }
                        m.converted.push(format!(
                            "PhysicalSize{} converted from {name} to {}",
                            ["X", "Y", "Z"][*a],
                            units[0]
                        ));
                    }
                }
            }
            None => m.unit = Some(format!("{} (axes differ: {})", units[0], units.join(", "))),
        }
    }
    Some(m)
}

/// An error of the `tiff` crate on a page, at the page's IFD.
fn terr(path: &Path, page: usize, ifd: u64, e: ::tiff::TiffError) -> IoError {
    IoError::data(
        path,
        ifd,
        format!("TIFF page {page} (its IFD starts here): {e}"),
    )
}

/// The byte offsets of the IFDs (one per page) in chain order, walked by hand (classic TIFF
/// and BigTIFF) before the decoder sees the file: every offset must lie inside the file,
/// every IFD's entries must fit in it, and no IFD may come twice (a loop). Errors name the
/// byte that holds the bad pointer or count.
fn ifd_chain(path: &Path, b: &[u8]) -> Result<Vec<u64>, IoError> {
    let big_endian = match b.get(0..2) {
        Some(b"II") => false,
        Some(b"MM") => true,
        _ => return Err(IoError::data(path, 0, "not a TIFF: expected II or MM")),
    };
    let rd = |at: u64, n: usize| -> Option<u64> {
        let at = usize::try_from(at).ok()?;
        let s = b.get(at..at.checked_add(n)?)?;
        let mut v = 0u64;
        if big_endian {
            s.iter().for_each(|&x| v = v << 8 | u64::from(x));
        } else {
            s.iter().rev().for_each(|&x| v = v << 8 | u64::from(x));
        }
        Some(v)
    };
    let short = |at: u64| IoError::data(path, at, "TIFF header is truncated");
    let (bigtiff, mut from) = match rd(2, 2) {
        Some(42) => (false, 4u64),
        Some(43) => (true, 8u64),
        other => {
            return Err(IoError::data(
                path,
                2,
                format!("TIFF version {other:?}: expected 42 (TIFF) or 43 (BigTIFF)"),
            ))
        }
    };
    let (cnt, entry, ptr) = if bigtiff { (8, 20, 8) } else { (2, 12, 4) };
    let len = b.len() as u64;
    let mut next = rd(from, ptr).ok_or_else(|| short(from))?;
    let mut seen = std::collections::HashSet::new();
    let mut out = Vec::new();
    while next != 0 {
        let k = out.len();
        if next >= len {
            return Err(IoError::data(
                path,
                from,
                format!(
                    "the pointer to IFD {k} says byte {next}, past the end of the {len}-byte file"
                ),
            ));
        }
        if !seen.insert(next) {
            return Err(IoError::data(
                path,
                from,
                format!("the IFD chain loops: the pointer to IFD {k} points back to the IFD at byte {next}"),
            ));
        }
        let n = rd(next, cnt).ok_or_else(|| short(next))?;
        let end = n
            .checked_mul(entry)
            .and_then(|x| x.checked_add(next + cnt as u64))
            .filter(|&e| e.saturating_add(ptr as u64) <= len)
            .ok_or_else(|| {
                IoError::data(
                    path,
                    next,
                    format!(
                        "IFD {k} claims {n} entries, which run past the end of the {len}-byte file"
                    ),
                )
            })?;
        out.push(next);
        from = end;
        next = rd(end, ptr).ok_or_else(|| short(end))?;
    }
    if out.is_empty() {
        return Err(IoError::data(path, from, "the TIFF has no IFD (no image)"));
    }
    Ok(out)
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
    ifd: u64,
) -> Result<(u32, u32, ColorType), IoError> {
    let (w, h) = dec.dimensions().map_err(|e| terr(path, page, ifd, e))?;
    let c = dec.colortype().map_err(|e| terr(path, page, ifd, e))?;
    Ok((w, h, c))
}

pub(crate) fn parse(path: &Path, opts: &LoadOptions) -> Result<Parsed, IoError> {
    let bytes = common::map_file(path)?;
    let file_len = bytes.len();
    let ifds = ifd_chain(path, &bytes)?;
    let at = |page: usize| ifds.get(page).copied().unwrap_or(0);
    let mut dec = Decoder::new(std::io::Cursor::new(&bytes[..])).map_err(|e| {
        // Located at page 0's IFD, and the crate's "inconsistent sizes" said in TIFF's terms.
        let e = e.to_string();
        let hint = if e.contains("inconsistent sizes") {
            " (ImageWidth × ImageLength and the strips or tiles they are stored in disagree)"
        } else {
            ""
        };
        IoError::data(
            path,
            at(0),
            format!("not a readable TIFF (page 0's IFD): {e}{hint}"),
        )
    })?;
    let cap = common::memory_cap(opts);
    let mut limits = Limits::default();
    limits.decoding_buffer_size = limits.decoding_buffer_size.min(cap as usize);
    dec = dec.with_limits(limits);
    let (w, h, color) = page_kind(path, &mut dec, 0, at(0))?;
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
        dec.next_image()
            .map_err(|e| terr(path, pages, at(pages), e))?;
        let k = page_kind(path, &mut dec, pages, at(pages))?;
        if k != (w, h, color) {
            return Err(IoError::data(
                path,
                at(pages),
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
    notes.extend(meta.iter().flat_map(|m| m.converted.iter().cloned()));
    // Not a hyperstack, or one whose page count disagrees with its metadata (then every
    // page is a slice): one time point, one channel.
    let single = |path: &Path, why: &str| -> Result<(), IoError> {
        if opts.frame > 0 || opts.zarr.channel > 0 {
            let what = if opts.frame > 0 {
                format!("time point {} requested (frame)", opts.frame)
            } else {
                format!("channel {} requested (zarr.channel)", opts.zarr.channel)
            };
            return Err(IoError::invalid(path, format!("{what}, but {why}")));
        }
        Ok(())
    };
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
                single(
                    path,
                    &format!(
                        "{}'s {z} × {c} × {t} does not match the file's {pages} pages, so they are read as one stack of slices",
                        m.source
                    ),
                )?;
                ((0..pages).collect::<Vec<_>>(), m, m.unit.clone(), m.source)
            } else {
                if opts.frame >= t {
                    return Err(IoError::invalid(
                        path,
                        format!(
                            "time point {} requested (frame) but the file has {t} (0 to {})",
                            opts.frame,
                            t - 1
                        ),
                    ));
                }
                let ch = opts.zarr.channel;
                if ch >= c {
                    return Err(IoError::invalid(
                        path,
                        format!(
                            "channel {ch} requested (zarr.channel) but the file has {c} (0 to {})",
                            c - 1
                        ),
                    ));
                }
                let st = m.strides.unwrap_or([1, z, z * c]);
                if c > 1 || t > 1 {
                    notes.push(format!(
                        "hyperstack of {c} channel(s) × {t} time point(s): channel {ch} of time point {} read",
                        opts.frame
                    ));
                }
                (
                    (0..z)
                        .map(|k| k * st[0] + ch * st[1] + opts.frame * st[2])
                        .collect(),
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
                converted: Vec::new(),
            };
            single(path, "the file has one time point and one channel")?;
            ((0..pages).collect(), &NONE, None, "TIFF tags")
        }
    };
    let from_res = |r: Option<f64>| r.filter(|x| x.is_finite() && *x > 0.0).map(|x| 1.0 / x);
    let mut z_unstated = false;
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
        } else if a == 2 && indices.len() > 1 && (xres.is_some() || meta.is_some()) {
            // x/y have a size, z has none: say what z is taken as (1 in x's unit could be a
            // µm pixel with 1 cm slices, or 72 dpi pixels with slices 72× deeper).
            z_unstated = true;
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
    if z_unstated && unit.is_some() {
        notes.push(format!(
            "the file gives no slice spacing: z taken as 1 {} (x and y are {} and {})",
            unit.as_deref().unwrap_or(""),
            sp[0],
            sp[1]
        ));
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
        dec.seek_to_image(page)
            .map_err(|e| terr(path, page, at(page), e))?;
        check_page_bytes(path, &mut dec, page, page_bytes)?;
        let r = dec
            .read_image()
            .map_err(|e| terr(path, page, at(page), e))?;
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
        space: None,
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
    let data: &[u8] = dec.inner().get_ref();
    let file_len = data.len() as u64;
    if let Some(off) = offsets.and_then(|o| o.into_u64_vec().ok()) {
        for (k, (o, c)) in off.iter().zip(&counts).enumerate() {
            if o.saturating_add(*c) > file_len {
                return Err(IoError::data(
                    path,
                    *o,
                    format!("TIFF page {page}: a strip/tile of {c} bytes starts here, past the end of the {file_len}-byte file"),
                ));
            }
            // Deflate strips/tiles are zlib streams: the crate stops once it has a strip's
            // samples, so the Adler-32 would go unchecked; each is inflated to its end here
            // first (a damaged one is an error, never wrong voxels).
            if matches!(comp, 8 | 32946) {
                let chunk = &data[*o as usize..(*o + *c) as usize];
                common::inflate_capped(path, *o as usize, chunk, page_bytes as usize).map_err(
                    |e| match e {
                        IoError::Data { path, offset, msg } => IoError::Data {
                            path,
                            offset,
                            msg: format!("TIFF page {page}, strip/tile {k}: {msg}"),
                        },
                        e => e,
                    },
                )?;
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

    /// Every (time point, channel) of an ImageJ hyperstack is reachable: `frame` picks t and
    /// `zarr.channel` picks c (a frame ≥ 1 had been refused by the generic frame check, and
    /// the channel ignored); what is not in the file is refused with the range there is.
    #[test]
    fn imagej_time_points_and_channels() {
        // make_fixtures.py: u16 TZCYX 2×2×3×3×4, value 10000t + 1000c + 100z + 10y + x.
        let p = repo_data("imagej_tczyx_u16.tif");
        for t in 0..2 {
            for c in 0..3 {
                let mut opts = LoadOptions {
                    frame: t,
                    ..Default::default()
                };
                opts.zarr.channel = c;
                let l = load(&p, &opts).unwrap();
                assert_eq!(l.field.dims(), [4, 3, 2]);
                assert_eq!(l.field.spacing(), [0.25, 0.25, 2.0]);
                let mut want = Vec::new();
                for z in 0..2 {
                    for y in 0..3 {
                        for x in 0..4 {
                            want.push(f64::from(
                                10000 * t as u32 + 1000 * c as u32 + 100 * z + 10 * y + x,
                            ));
                        }
                    }
                }
                assert!(values(l.field.voxels()) == want, "t {t} c {c}");
                let note = format!("channel {c} of time point {t} read");
                assert!(
                    l.meta.notes.iter().any(|n| n.contains(&note)),
                    "{:?}",
                    l.meta.notes
                );
            }
        }
        let err = |frame: usize, channel: usize| {
            let mut opts = LoadOptions {
                frame,
                ..Default::default()
            };
            opts.zarr.channel = channel;
            load(&p, &opts).unwrap_err().to_string()
        };
        let e = err(2, 0);
        assert!(
            e.contains("time point 2 requested (frame) but the file has 2 (0 to 1)"),
            "{e}"
        );
        let e = err(0, 3);
        assert!(
            e.contains("channel 3 requested (zarr.channel) but the file has 3 (0 to 2)"),
            "{e}"
        );
        // A stack that is not a hyperstack has one time point and one channel.
        let e = {
            let mut opts = LoadOptions::default();
            opts.zarr.channel = 1;
            load(&repo_data("plain_i16_packbits_be.tif"), &opts)
                .unwrap_err()
                .to_string()
        };
        assert!(e.contains("one time point and one channel"), "{e}");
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

    #[test]
    fn lying_ifd_chains_are_refused_with_the_byte() {
        let name = "plain_i16_packbits_be.tif"; // big-endian classic TIFF, 3 pages
        let b = std::fs::read(repo_data(name)).unwrap();
        let p = repo_data(name);
        let ifds = ifd_chain(&p, &b).unwrap();
        assert_eq!(ifds.len(), 3);
        let err = |m: &[u8], f: &str| {
            load(
                &super::super::common::test_file(f, m),
                &LoadOptions::default(),
            )
            .unwrap_err()
            .to_string()
        };
        let be16 = |at: u64| u64::from(u16::from_be_bytes([b[at as usize], b[at as usize + 1]]));
        let next_ptr = |ifd: u64| (ifd + 2 + 12 * be16(ifd)) as usize;
        // The last IFD points back to the first: a loop.
        let mut m = b.clone();
        let at = next_ptr(ifds[2]);
        m[at..at + 4].copy_from_slice(&(ifds[0] as u32).to_be_bytes());
        let e = err(&m, "loop.tif");
        assert!(
            e.contains("loop.tif") && e.contains(&format!("at byte {at}")) && e.contains("loops"),
            "{e}"
        );
        // An IFD pointer past the end.
        let mut m = b.clone();
        let at = next_ptr(ifds[0]);
        m[at..at + 4].copy_from_slice(&0x7fff_fff0u32.to_be_bytes());
        let e = err(&m, "past.tif");
        assert!(e.contains("past.tif") && e.contains("past the end"), "{e}");
        // An entry count that runs past the end.
        let mut m = b.clone();
        let at = ifds[1] as usize;
        m[at..at + 2].copy_from_slice(&0xfff0u16.to_be_bytes());
        let e = err(&m, "count.tif");
        assert!(
            e.contains("count.tif")
                && e.contains(&format!("at byte {at}"))
                && e.contains("65520 entries"),
            "{e}"
        );
        // The first pointer itself past the end, and a bad version.
        let mut m = b.clone();
        m[4..8].copy_from_slice(&u32::MAX.to_be_bytes());
        assert!(err(&m, "first.tif").contains("at byte 4"));
        let mut m = b.clone();
        m[3] = 41;
        assert!(err(&m, "ver.tif").contains("TIFF version"));
    }

    /// A page whose ImageWidth its strips cannot hold is located at its IFD and said in
    /// TIFF's terms (the crate's "inconsistent sizes encountered" at byte 0 had named neither).
    #[test]
    fn sizes_the_strips_cannot_hold_are_located() {
        let mut f = std::fs::read(repo_data("tifffile_imagej_u8.tif")).unwrap();
        let u16_at = |f: &[u8], o: usize| u16::from_le_bytes([f[o], f[o + 1]]) as usize;
        let ifd = u32::from_le_bytes([f[4], f[5], f[6], f[7]]) as usize;
        let n = u16_at(&f, ifd);
        // ImageWidth and ImageLength, both 60000.
        for tag in [256, 257] {
            let e = (0..n)
                .map(|k| ifd + 2 + 12 * k)
                .find(|&e| u16_at(&f, e) == tag)
                .expect("the entry");
            assert!(matches!(u16_at(&f, e + 2), 3 | 4), "SHORT or LONG");
            f[e + 8..e + 10].copy_from_slice(&60000u16.to_le_bytes());
        }
        let e = load(
            &super::super::common::test_file("huge.tif", &f),
            &LoadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains(&format!("at byte {ifd}"))
                && e.contains("page 0's IFD")
                && e.contains("strips or tiles they are stored in disagree"),
            "{e}"
        );
    }

    #[test]
    fn damaged_or_truncated_deflate_strips_are_errors() {
        // tifffile_ome_u16.ome.tif (tests/data/make_fixtures.py): zlib-compressed pages.
        let name = "tifffile_ome_u16.ome.tif";
        let b = std::fs::read(repo_data(name)).unwrap();
        let good = load(&repo_data(name), &LoadOptions::default()).unwrap();
        let mut dec = Decoder::new(std::io::Cursor::new(&b[..])).unwrap();
        dec.seek_to_image(2).unwrap();
        let off = dec
            .find_tag(Tag::StripOffsets)
            .unwrap()
            .unwrap()
            .into_u64_vec()
            .unwrap();
        let cnt = dec
            .find_tag(Tag::StripByteCounts)
            .unwrap()
            .unwrap()
            .into_u64_vec()
            .unwrap();
        let (o, c) = (off[0] as usize, cnt[0] as usize);
        // Every byte of the strip in turn: a changed byte is refused (zlib Adler-32, or a
        // deflate error) or, if the voxels still come out equal, harmless — never wrong voxels.
        let mut refused = 0;
        for at in o..o + c {
            let mut m = b.clone();
            m[at] ^= 0x24;
            let p = super::super::common::test_file("strip.tif", &m);
            match load(&p, &LoadOptions::default()) {
                Err(e) => {
                    let e = e.to_string();
                    assert!(e.contains("strip.tif") && e.contains("page 2"), "{e}");
                    refused += 1;
                }
                Ok(l) => assert!(
                    l.field.voxels() == good.field.voxels(),
                    "byte {at} of the strip changed: wrong voxels loaded"
                ),
            }
        }
        assert!(refused >= c - 2, "{refused} of {c}");
        // The strip's byte count cut short: the zlib stream ends before its trailer.
        let mut dec = Decoder::new(std::io::Cursor::new(&b[..])).unwrap();
        dec.seek_to_image(2).unwrap();
        let e = {
            let mut m = b.clone();
            // Find the StripByteCounts value for page 2 in the IFD and shorten it by 3.
            let needle = (c as u32).to_le_bytes();
            let pos: Vec<usize> = m
                .windows(4)
                .enumerate()
                .filter(|(_, w)| *w == needle)
                .map(|(i, _)| i)
                .collect();
            assert!(!pos.is_empty());
            for i in pos {
                m[i..i + 4].copy_from_slice(&(c as u32 - 3).to_le_bytes());
            }
            load(
                &super::super::common::test_file("short.tif", &m),
                &LoadOptions::default(),
            )
            .unwrap_err()
            .to_string()
        };
        assert!(e.contains("short.tif"), "{e}");
    }

    #[test]
    fn fuzz_new_fixtures() {
        for (k, name) in ["tifffile_imagej_u8.tif", "tifffile_ome_u16.ome.tif"]
            .iter()
            .enumerate()
        {
            let b = std::fs::read(repo_data(name)).unwrap();
            fuzz("n.tif", &b, 250, 60 + k as u64, &[]);
        }
    }

    #[test]
    fn ome_axes_in_different_length_units_are_converted_to_xs() {
        let desc = r#"<OME><Image><Pixels DimensionOrder="XYZCT" SizeX="4" SizeY="5" SizeZ="6" SizeC="1" SizeT="1" PhysicalSizeX="0.5" PhysicalSizeXUnit="µm" PhysicalSizeY="0.75" PhysicalSizeYUnit="µm" PhysicalSizeZ="2000" PhysicalSizeZUnit="nm" Type="uint16"></Pixels></Image></OME>"#;
        let m = ome(desc).unwrap();
        assert_eq!(m.spacing, [Some(0.5), Some(0.75), Some(2.0)]);
        assert_eq!(m.unit.as_deref(), Some("µm"));
        assert_eq!(m.converted, ["PhysicalSizeZ converted from nm to µm"]);
        // A unit that is not a length stays unconverted, and the mix is named.
        let m = ome(&desc.replace("\"nm\"", "\"pixel\"")).unwrap();
        assert_eq!(m.spacing[2], Some(2000.0));
        assert_eq!(m.unit.as_deref(), Some("µm (axes differ: µm, µm, pixel)"));
    }
}
