//! DICOM series reader: a folder of single-frame slices of one series becomes one volume.
//!
//! Crates: `dicom-object` 0.10 (with `dicom-core` and `dicom-dictionary-std`, which it uses
//! itself, for tags, values and the data dictionary) parses each file's meta group and data
//! set: transfer syntax, VRs, character sets, sequences. `dicom-pixeldata` is not used: it
//! would bring image codecs for what, in native (uncompressed) transfer syntaxes, is a plain
//! array of samples; the samples are read straight from the memory-mapped file instead.
//! Compressed (encapsulated) transfer syntaxes give a clear "unsupported transfer syntax"
//! error. No DICOM file from outside is committed: the tests write their series with
//! `dicom-object` itself.
//!
//! Reference: DICOM PS3.3 C.7.6.2 (Image Plane: ImagePositionPatient, ImageOrientationPatient,
//! PixelSpacing), C.7.6.3 (Image Pixel), C.11.1 (Modality LUT: RescaleSlope/Intercept), PS3.5
//! (data set encoding), as ITK's GDCM series reader and dcm2niix read them.
//!
//! - Which files: a folder is read whole (not its subfolders); a file (`.dcm`, or any name
//!   with `DICM` at byte 128) means the folder it is in, restricted to its series. Files
//!   without the `DICM` magic, and DICOM files without pixel data (DICOMDIR, reports), are
//!   skipped with a note. Several series: the one with the most slices (or the named file's),
//!   with a note naming the others. A DICOM file that does not parse is an error naming it.
//! - Before `dicom-object` sees a file, a small scanner walks every element header and checks
//!   each defined length against the bytes left in the file (the parser allocates what a
//!   length field claims before reading); it also finds where the pixel data is. The voxel
//!   buffer is allocated only after every slice's PixelData length has been checked.
//! - Geometry: x runs along a row (ImageOrientationPatient's row cosines), y down the columns,
//!   z along the slice normal row × column. Slices are sorted by ImagePositionPatient · normal
//!   (InstanceNumber when positions are missing); spacing x, y = PixelSpacing[1], [0], z = the
//!   uniform gap between sorted positions (non-uniform gaps and duplicate positions are
//!   errors); origin = the first sorted slice's position. A gantry-tilted series, whose
//!   positions step along a line that leaves the normal, is a sheared grid: z runs along that
//!   step and its spacing is the step's length, so every slice is where its position says. World coordinates are DICOM's
//!   patient LPS taken to voxflow's RAS+ (x and y negated, as NIfTI converters and 3D Slicer
//!   do; named in `orientation`).
//! - Values: RescaleSlope/Intercept applied. Slope 1 with an integer intercept keeps 16-bit
//!   integers when the rescaled range fits (CT: uint16 + −1024 → int16); otherwise f32.
//!   8/16-bit signed or unsigned samples; 32-bit ones become f32. SamplesPerPixel must be 1.
//! - Deflated Explicit VR Little Endian (1.2.840.10008.1.2.1.99): the data set after the meta
//!   group is inflated here (`common::Inflater::raw`), checked as far as a format without a
//!   checksum allows (see [`inflate_dataset`]), then scanned and parsed as Explicit VR Little
//!   Endian; a damaged stream is an error naming the file and the byte.
//! - Unsupported, with a clear error: compressed (encapsulated) transfer syntaxes,
//!   multi-frame (enhanced) files, float pixel data, colour, files without the 128-byte
//!   preamble and `DICM`.

use super::common::{self, ByteOrder, Bytes, DiskType, Encoding, Parsed, Payload};
use super::error::IoError;
use super::formats::{Format, LoadOptions};
use crate::data::{VoxelType, Voxels};
use dicom_core::dictionary::{DataDictionary, DataDictionaryEntry, VirtualVr};
use dicom_core::{Tag, VR};
use dicom_dictionary_std::{tags, StandardDataDictionary};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const TS_IMPLICIT_LE: &str = "1.2.840.10008.1.2";
const TS_EXPLICIT_LE: &str = "1.2.840.10008.1.2.1";
const TS_EXPLICIT_BE: &str = "1.2.840.10008.1.2.2";
const TS_DEFLATED: &str = "1.2.840.10008.1.2.1.99";

/// True when `b` has the DICOM file magic: a 128-byte preamble, then `DICM`.
pub(crate) fn has_magic(b: &[u8]) -> bool {
    b.len() >= 132 && &b[128..132] == b"DICM"
}

fn ts_name(uid: &str) -> &'static str {
    match uid {
        TS_IMPLICIT_LE => "Implicit VR Little Endian",
        TS_EXPLICIT_LE => "Explicit VR Little Endian",
        TS_EXPLICIT_BE => "Explicit VR Big Endian",
        TS_DEFLATED => "Deflated Explicit VR Little Endian",
        "1.2.840.10008.1.2.4.50" => "JPEG Baseline",
        "1.2.840.10008.1.2.4.51" => "JPEG Extended",
        "1.2.840.10008.1.2.4.57" => "JPEG Lossless",
        "1.2.840.10008.1.2.4.70" => "JPEG Lossless SV1",
        "1.2.840.10008.1.2.4.80" => "JPEG-LS Lossless",
        "1.2.840.10008.1.2.4.81" => "JPEG-LS Near-Lossless",
        "1.2.840.10008.1.2.4.90" => "JPEG 2000 Lossless",
        "1.2.840.10008.1.2.4.91" => "JPEG 2000",
        "1.2.840.10008.1.2.4.201" | "1.2.840.10008.1.2.4.202" | "1.2.840.10008.1.2.4.203" => {
            "HTJ2K"
        }
        "1.2.840.10008.1.2.5" => "RLE Lossless",
        "1.2.840.10008.1.2.8.1" => "Deflated Image Frame Compression",
        u if u.starts_with("1.2.840.10008.1.2.4.10") => "MPEG",
        _ => "unknown",
    }
}

fn unsupported_ts(file: &Path, uid: &str) -> IoError {
    IoError::unsupported(
        file,
        format!(
            "unsupported transfer syntax {uid} ({}): only uncompressed pixel data (Implicit / \
             Explicit VR Little Endian, Explicit VR Big Endian, Deflated Explicit VR Little \
             Endian) is read; decompress the series \
             first (e.g. `gdcmconv --raw` or `dcmdjpeg`)",
            ts_name(uid)
        ),
    )
}

// ---------------------------------------------------------------------------------------------
// Element scanner: bounds every length field before dicom-object allocates for it.

/// What the scanner found in one file.
struct Scan {
    ts: String,
    /// Where the data set starts (after the file meta group).
    meta_end: usize,
    /// Offset of the top-level PixelData value and its length (`None`: encapsulated).
    pixel: Option<(usize, Option<usize>)>,
    /// Top-level Float / Double Float Pixel Data present.
    float_pixels: bool,
}

const LONG_VRS: [&[u8; 2]; 13] = [
    b"OB", b"OD", b"OF", b"OL", b"OV", b"OW", b"SQ", b"SV", b"UC", b"UN", b"UR", b"UT", b"UV",
];
const SHORT_VRS: [&[u8; 2]; 21] = [
    b"AE", b"AS", b"AT", b"CS", b"DA", b"DS", b"DT", b"FL", b"FD", b"IS", b"LO", b"LT", b"PN",
    b"SH", b"SL", b"SS", b"ST", b"TM", b"UI", b"UL", b"US",
];

fn rd16(b: &[u8], at: usize, big: bool) -> Option<u16> {
    let a: [u8; 2] = b.get(at..at + 2)?.try_into().ok()?;
    Some(if big {
        u16::from_be_bytes(a)
    } else {
        u16::from_le_bytes(a)
    })
}

fn rd32(b: &[u8], at: usize, big: bool) -> Option<u32> {
    let a: [u8; 4] = b.get(at..at + 4)?.try_into().ok()?;
    Some(if big {
        u32::from_be_bytes(a)
    } else {
        u32::from_le_bytes(a)
    })
}

/// One element header: tag, VR (explicit only), length (`None` = undefined), header size.
type Header = (Tag, Option<[u8; 2]>, Option<usize>, usize);

fn header(b: &[u8], pos: usize, explicit: bool, big: bool) -> Result<Header, (usize, String)> {
    let trunc = || (pos, format!("truncated element header at byte {pos}"));
    let g = rd16(b, pos, big).ok_or_else(trunc)?;
    let e = rd16(b, pos + 2, big).ok_or_else(trunc)?;
    let tag = Tag(g, e);
    let undef = |l: u32| (l != u32::MAX).then_some(l as usize);
    if g == 0xFFFE || !explicit {
        let l = rd32(b, pos + 4, big).ok_or_else(trunc)?;
        return Ok((tag, None, undef(l), 8));
    }
    let vr: [u8; 2] = b
        .get(pos + 4..pos + 6)
        .and_then(|s| s.try_into().ok())
        .ok_or_else(trunc)?;
    if LONG_VRS.contains(&&vr) {
        let l = rd32(b, pos + 8, big).ok_or_else(trunc)?;
        Ok((tag, Some(vr), undef(l), 12))
    } else if SHORT_VRS.contains(&&vr) {
        let l = rd16(b, pos + 6, big).ok_or_else(trunc)?;
        Ok((tag, Some(vr), Some(l as usize), 8))
    } else {
        Err((
            pos,
            format!(
                "element ({g:04X},{e:04X}) has no valid VR (found bytes {:02x} {:02x})",
                vr[0], vr[1]
            ),
        ))
    }
}

fn fits(b: &[u8], tag: Tag, body: usize, len: usize) -> Result<(), (usize, String)> {
    let left = b.len().saturating_sub(body);
    if len > left {
        Err((
            body,
            format!(
                "element ({:04X},{:04X}) claims {len} bytes but only {left} remain in the file (truncated?)",
                tag.0, tag.1
            ),
        ))
    } else {
        Ok(())
    }
}

/// Walks the meta group and the data set of a file with the DICM magic (for a deflated
/// data set only the meta group: see [`scan_dataset`]).
fn scan(b: &[u8]) -> Result<Scan, (usize, String)> {
    let mut pos = 132;
    let mut ts = None;
    while rd16(b, pos, false) == Some(0x0002) {
        let (tag, _, len, hdr) = header(b, pos, true, false)?;
        let len = len.ok_or((pos, "undefined length in the file meta group".to_string()))?;
        fits(b, tag, pos + hdr, len)?;
        if tag == tags::TRANSFER_SYNTAX_UID {
            let s = String::from_utf8_lossy(&b[pos + hdr..pos + hdr + len]);
            ts = Some(
                s.trim_matches(|c: char| c == '\0' || c.is_whitespace())
                    .to_string(),
            );
        }
        pos += hdr + len;
    }
    let ts = ts.ok_or((
        pos,
        "the file meta group has no TransferSyntaxUID (0002,0010)".to_string(),
    ))?;
    let mut out = Scan {
        ts,
        meta_end: pos,
        pixel: None,
        float_pixels: false,
    };
    let (explicit, big) = match out.ts.as_str() {
        TS_IMPLICIT_LE => (false, false),
        TS_EXPLICIT_BE => (true, true),
        TS_DEFLATED => return Ok(out),
        _ => (true, false),
    };
    scan_dataset(b, pos, explicit, big, &mut out)?;
    Ok(out)
}

/// Walks the data set of `b` from `pos` to its end, bounding every length by the bytes left.
fn scan_dataset(
    b: &[u8],
    mut pos: usize,
    explicit: bool,
    big: bool,
    out: &mut Scan,
) -> Result<(), (usize, String)> {
    let dict = StandardDataDictionary;
    // Ends of the open sequences and items (None: undefined length).
    let mut stack: Vec<Option<usize>> = Vec::new();
    let mut encap = false;
    while pos < b.len() {
        while let Some(Some(end)) = stack.last() {
            if pos >= *end {
                stack.pop();
            } else {
                break;
            }
        }
        if stack.len() > 64 {
            return Err((pos, "sequences nested more than 64 deep".into()));
        }
        let (tag, vr, len, hdr) = header(b, pos, explicit, big)?;
        let body = pos + hdr;
        if let Some(l) = len {
            fits(b, tag, body, l)?;
        }
        if tag.0 == 0xFFFE {
            match tag.1 {
                0xE000 if encap => {
                    let l = len.ok_or((pos, "pixel data fragment of undefined length".into()))?;
                    pos = body + l;
                }
                0xE000 => {
                    stack.push(len.map(|l| body + l));
                    pos = body;
                }
                0xE00D => {
                    stack.pop();
                    pos = body;
                }
                0xE0DD => {
                    if encap {
                        encap = false;
                    } else {
                        stack.pop();
                    }
                    pos = body;
                }
                _ => return Err((pos, format!("unexpected delimiter (FFFE,{:04X})", tag.1))),
            }
            continue;
        }
        if encap {
            return Err((
                pos,
                format!(
                    "expected a pixel data item, found element ({:04X},{:04X})",
                    tag.0, tag.1
                ),
            ));
        }
        if tag == tags::PIXEL_DATA {
            if stack.is_empty() {
                out.pixel = Some((body, len));
            }
            match len {
                None => {
                    encap = true;
                    pos = body;
                }
                Some(l) => pos = body + l,
            }
            continue;
        }
        if stack.is_empty()
            && (tag == tags::FLOAT_PIXEL_DATA || tag == tags::DOUBLE_FLOAT_PIXEL_DATA)
        {
            out.float_pixels = true;
        }
        let is_sq = match vr {
            Some(v) => &v == b"SQ",
            None => matches!(
                dict.by_tag(tag).map(|e| e.vr()),
                Some(VirtualVr::Exact(VR::SQ))
            ),
        };
        match len {
            None => {
                stack.push(None);
                pos = body;
            }
            Some(l) if is_sq => {
                stack.push(Some(body + l));
                pos = body;
            }
            Some(l) => pos = body + l,
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// One slice's header.

#[derive(Clone, Debug)]
struct Slice {
    file: PathBuf,
    name: String,
    series: String,
    series_desc: String,
    sop: String,
    rows: usize,
    cols: usize,
    spacing: Option<[f64; 2]>,
    iop: Option<[f64; 6]>,
    ipp: Option<[f64; 3]>,
    instance: Option<i64>,
    bits: u16,
    bits_stored: u16,
    /// The sample's top bit (BitsStored − 1 unless the file says otherwise).
    high_bit: u16,
    /// ImageType names it a LOCALIZER (a scout), which a series may carry among its slices.
    localizer: bool,
    signed: bool,
    slope: f64,
    intercept: f64,
    thickness: Option<f64>,
    between: Option<f64>,
    photometric: String,
    big: bool,
    /// Deflated data set: `pixel_offset` is in the inflated file ([`inflate_dataset`]).
    deflated: bool,
    pixel_offset: usize,
    pixel_len: usize,
}

enum Found {
    NotDicom,
    NoPixels(String),
    Slice(Box<Slice>),
}

type Obj = dicom_object::InMemDicomObject;
use dicom_object::InMemDicomObject as InMem;

/// A multi-valued number as DICOM writes it (`1\0\0`), or `none` where it is missing.
fn numbers<const N: usize>(v: Option<[f64; N]>) -> String {
    v.map_or("none".into(), |v| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join("\\")
    })
}

fn get_str(o: &Obj, t: Tag) -> Option<String> {
    let e = o.element_opt(t).ok().flatten()?;
    let s = e.to_str().ok()?;
    let s = s.trim_matches(|c: char| c == '\0' || c.is_whitespace());
    (!s.is_empty()).then(|| s.to_string())
}

fn get_f64s(o: &Obj, t: Tag) -> Option<Vec<f64>> {
    let e = o.element_opt(t).ok().flatten()?;
    e.to_multi_float64().ok().filter(|v| !v.is_empty())
}

fn get_f64(o: &Obj, t: Tag) -> Option<f64> {
    get_f64s(o, t).and_then(|v| v.first().copied())
}

fn get_int(o: &Obj, t: Tag) -> Option<i64> {
    let e = o.element_opt(t).ok().flatten()?;
    e.to_int::<i64>().ok()
}

/// The file with its deflated data set inflated: the meta group as it is, then the data set
/// in Explicit VR Little Endian (PS3.5 A.5: a bare RFC 1951 stream after the meta group).
///
/// The transfer syntax has no checksum, so what can be checked is: the stream decodes without
/// error up to its final block, no more than one padding byte follows it, and the inflated
/// data set then walks element by element exactly to its end ([`scan_dataset`]). A stream
/// damaged in the middle fails one of these (an invalid code or distance, a broken element
/// structure) as a rule, though an undetectable change of literal bytes is possible in
/// principle. A zlib-wrapped stream (written by some non-conforming tools) is accepted too, and
/// its Adler-32 is verified.
fn inflate_dataset(file: &Path, b: &[u8], meta_end: usize) -> Result<Vec<u8>, IoError> {
    let src = &b[meta_end.min(b.len())..];
    // Deflate cannot expand more than 1032:1.
    let cap = src
        .len()
        .saturating_mul(1032)
        .saturating_add(1 << 16)
        .min(1 << 32);
    let (data, trailing) = match common::inflate_raw_capped(file, meta_end, src, cap) {
        Ok(x) => x,
        Err(e) if common::is_zlib(src) => match common::inflate_capped(file, meta_end, src, cap) {
            Ok(d) => (d, 0),
            Err(_) => return Err(e),
        },
        Err(e) => return Err(e),
    };
    if trailing > 1 {
        return Err(IoError::data(
            file,
            (b.len() - trailing) as u64,
            format!(
                "{trailing} bytes after the end of the deflated data set: the file is damaged or \
                 not one deflate stream"
            ),
        ));
    }
    let mut v = Vec::with_capacity(meta_end + data.len());
    v.extend_from_slice(&b[..meta_end]);
    v.extend_from_slice(&data);
    Ok(v)
}

/// The SeriesInstanceUID of a DICOM file, read from its header alone (`None` when it cannot
/// be read). The scanner bounds every length first, as [`read_slice`] does: a file it
/// refuses is not handed to dicom-object, which had allocated whatever a damaged length
/// field claimed (4 GB for one lying element in a 1 KB file, before the clean error).
fn series_of(file: &Path) -> Option<String> {
    let b = common::map_file(file).ok()?;
    if !has_magic(&b) {
        return None;
    }
    let mut sc = scan(&b).ok()?;
    if sc.ts == TS_DEFLATED {
        let d = inflate_dataset(file, &b, sc.meta_end).ok()?;
        scan_dataset(&d, sc.meta_end, true, false, &mut sc).ok()?;
    }
    let obj = dicom_object::OpenFileOptions::new()
        .read_preamble(dicom_object::file::ReadPreamble::Never)
        .read_until(tags::PIXEL_DATA)
        .from_reader(&b[128..])
        .ok()?;
    get_str(&obj, tags::SERIES_INSTANCE_UID)
}

fn read_slice(file: &Path) -> Result<Found, IoError> {
    let b = common::map_file(file)?;
    if !has_magic(&b) {
        return Ok(Found::NotDicom);
    }
    let mut sc = scan(&b).map_err(|(at, m)| IoError::data(file, at as u64, m))?;
    let inflated = if sc.ts == TS_DEFLATED {
        let d = inflate_dataset(file, &b, sc.meta_end)?;
        scan_dataset(&d, sc.meta_end, true, false, &mut sc).map_err(|(at, m)| {
            IoError::invalid(
                file,
                format!(
                    "deflated data set, at byte {} of the inflated data set: {m} (damaged compressed data?)",
                    at - sc.meta_end
                ),
            )
        })?;
        Some(d)
    } else {
        None
    };
    match sc.ts.as_str() {
        TS_IMPLICIT_LE | TS_EXPLICIT_LE | TS_EXPLICIT_BE | TS_DEFLATED => {}
        other => {
            // Not a native transfer syntax: say so only when there is an image to read.
            if sc.pixel.is_none() {
                return Ok(Found::NoPixels("no pixel data".into()));
            }
            return Err(unsupported_ts(file, other));
        }
    }
    let (file_obj, mem_obj);
    let obj: &InMem = match &inflated {
        Some(d) => {
            // Parse up to the PixelData element (its explicit-VR header is 12 bytes).
            let end = match sc.pixel {
                Some((body, _)) => body.saturating_sub(12).max(sc.meta_end),
                None => d.len(),
            };
            mem_obj = InMem::read_dataset_with_ts(
                &d[sc.meta_end..end],
                &dicom_transfer_syntax_registry::entries::EXPLICIT_VR_LITTLE_ENDIAN.erased(),
            )
            .map_err(|e| {
                IoError::invalid(
                    file,
                    format!("deflated data set does not parse after inflating: {e}"),
                )
            })?;
            &mem_obj
        }
        None => {
            file_obj = dicom_object::OpenFileOptions::new()
                .read_preamble(dicom_object::file::ReadPreamble::Never)
                .read_until(tags::PIXEL_DATA)
                .from_reader(&b[128..])
                .map_err(|e| IoError::data(file, 128, format!("not a readable DICOM file: {e}")))?;
            &file_obj
        }
    };
    let (pixel_offset, pixel_len) = match sc.pixel {
        Some((o, Some(l))) => (o, l),
        Some((_, None)) => return Err(unsupported_ts(file, &sc.ts)),
        None if sc.float_pixels => {
            return Err(IoError::unsupported(
                file,
                "Float Pixel Data / Double Float Pixel Data (parametric maps)",
            ))
        }
        None => {
            let what = match get_str(obj, tags::SOP_CLASS_UID).as_deref() {
                Some("1.2.840.10008.1.3.10") => "a DICOMDIR".to_string(),
                Some(c) => format!("no pixel data (SOP class {c})"),
                None => "no pixel data".to_string(),
            };
            return Ok(Found::NoPixels(what));
        }
    };
    let need_int = |t: Tag, what: &str| -> Result<i64, IoError> {
        get_int(obj, t).ok_or_else(|| {
            IoError::invalid(
                file,
                format!("missing or unreadable {what} ({:04X},{:04X})", t.0, t.1),
            )
        })
    };
    let rows = need_int(tags::ROWS, "Rows")?;
    let cols = need_int(tags::COLUMNS, "Columns")?;
    let bits = need_int(tags::BITS_ALLOCATED, "BitsAllocated")?;
    let spp = get_int(obj, tags::SAMPLES_PER_PIXEL).unwrap_or(1);
    let pixrep = get_int(obj, tags::PIXEL_REPRESENTATION).unwrap_or(0);
    if !(1..=65535).contains(&rows) || !(1..=65535).contains(&cols) {
        return Err(IoError::invalid(
            file,
            format!("Rows × Columns = {rows} × {cols}: each must be 1..65535"),
        ));
    }
    if spp != 1 {
        return Err(IoError::unsupported(
            file,
            format!(
                "SamplesPerPixel = {spp} ({}): only single-sample (grayscale) images are read",
                get_str(obj, tags::PHOTOMETRIC_INTERPRETATION).unwrap_or_default()
            ),
        ));
    }
    if !matches!(bits, 8 | 16 | 32) {
        return Err(IoError::unsupported(
            file,
            format!("BitsAllocated = {bits} (8, 16 and 32 are read)"),
        ));
    }
    if let Some(n) = get_int(obj, tags::NUMBER_OF_FRAMES) {
        if n > 1 {
            return Err(IoError::unsupported(
                file,
                format!(
                    "a multi-frame (enhanced) image with NumberOfFrames = {n}: only series of \
                     single-frame slices are read"
                ),
            ));
        }
    }
    let (rows, cols) = (rows as usize, cols as usize);
    let need = rows * cols * (bits as usize / 8);
    if pixel_len < need {
        return Err(IoError::data(
            file,
            pixel_offset as u64,
            format!(
                "PixelData holds {pixel_len} bytes, but Rows × Columns = {rows} × {cols} of \
                 {bits}-bit samples need {need}"
            ),
        ));
    }
    let bits_stored = get_int(obj, tags::BITS_STORED)
        .filter(|&s| (1..=bits).contains(&s))
        .unwrap_or(bits) as u16;
    let high_bit = get_int(obj, tags::HIGH_BIT)
        .filter(|&h| h + 1 >= i64::from(bits_stored) && h < bits)
        .unwrap_or(i64::from(bits_stored) - 1) as u16;
    let finite = |v: Vec<f64>| v.iter().all(|x| x.is_finite()).then_some(v);
    let spacing = get_f64s(obj, tags::PIXEL_SPACING)
        .or_else(|| get_f64s(obj, tags::IMAGER_PIXEL_SPACING))
        .and_then(finite)
        .filter(|v| v.len() >= 2)
        .map(|v| [v[0], v[1]]);
    let iop = get_f64s(obj, tags::IMAGE_ORIENTATION_PATIENT)
        .and_then(finite)
        .filter(|v| v.len() >= 6)
        .map(|v| [v[0], v[1], v[2], v[3], v[4], v[5]]);
    let ipp = get_f64s(obj, tags::IMAGE_POSITION_PATIENT)
        .and_then(finite)
        .filter(|v| v.len() >= 3)
        .map(|v| [v[0], v[1], v[2]]);
    let slope = get_f64(obj, tags::RESCALE_SLOPE).unwrap_or(1.0);
    let intercept = get_f64(obj, tags::RESCALE_INTERCEPT).unwrap_or(0.0);
    if !(slope.is_finite() && intercept.is_finite() && slope != 0.0) {
        return Err(IoError::invalid(
            file,
            format!(
                "RescaleSlope {slope} / RescaleIntercept {intercept}: must be finite, slope ≠ 0"
            ),
        ));
    }
    let name = file
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok(Found::Slice(Box::new(Slice {
        file: file.to_path_buf(),
        name,
        series: get_str(obj, tags::SERIES_INSTANCE_UID).unwrap_or_default(),
        series_desc: get_str(obj, tags::SERIES_DESCRIPTION).unwrap_or_default(),
        sop: get_str(obj, tags::SOP_INSTANCE_UID).unwrap_or_default(),
        rows,
        cols,
        spacing,
        iop,
        ipp,
        instance: get_int(obj, tags::INSTANCE_NUMBER),
        bits: bits as u16,
        bits_stored,
        high_bit,
        localizer: get_str(obj, tags::IMAGE_TYPE)
            .is_some_and(|t| t.to_ascii_uppercase().contains("LOCALIZER")),
        signed: pixrep == 1,
        slope,
        intercept,
        thickness: get_f64(obj, tags::SLICE_THICKNESS).filter(|t| t.is_finite() && *t > 0.0),
        between: get_f64(obj, tags::SPACING_BETWEEN_SLICES).filter(|t| t.is_finite() && *t > 0.0),
        photometric: get_str(obj, tags::PHOTOMETRIC_INTERPRETATION).unwrap_or_default(),
        big: sc.ts == TS_EXPLICIT_BE,
        deflated: inflated.is_some(),
        pixel_offset,
        pixel_len,
    })))
}

impl Slice {
    fn disk(&self) -> DiskType {
        match (self.bits, self.signed) {
            (8, false) => DiskType::U8,
            (8, true) => DiskType::I8,
            (16, false) => DiskType::U16,
            (16, true) => DiskType::I16,
            (_, false) => DiskType::U32,
            (_, true) => DiskType::I32,
        }
    }
    fn frame_bytes(&self) -> usize {
        self.rows * self.cols * (self.bits as usize / 8)
    }
}

// ---------------------------------------------------------------------------------------------
// Series assembly.

fn list(names: &[String], max: usize) -> String {
    let mut s = names
        .iter()
        .take(max)
        .cloned()
        .collect::<Vec<_>>()
        .join(", ");
    if names.len() > max {
        s += &format!(", … ({} in all)", names.len());
    }
    s
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn unit(a: [f64; 3]) -> Option<[f64; 3]> {
    let n = dot(a, a).sqrt();
    (n.is_finite() && n > 0.0).then(|| a.map(|x| x / n))
}

/// The stored bits of a sample (PS3.5 §8.1.1): `BitsStored` bits ending at `HighBit`, two's
/// complement when PixelRepresentation is 1. The other bits of the allocated word are not the
/// value (an overlay, other data, or nothing): they are masked off, as pydicom and ITK read
/// them (they had been kept, a 12-bit CT with junk above bit 11 reading 64503).
#[derive(Clone, Copy)]
struct StoredBits {
    alloc: u32,
    shift: u32,
    stored: u32,
    signed: bool,
}

impl StoredBits {
    /// `None` when the stored bits are the whole word (nothing to mask).
    fn of(s: &Slice) -> Option<StoredBits> {
        let (alloc, stored) = (u32::from(s.bits), u32::from(s.bits_stored));
        let shift = u32::from(s.high_bit) + 1 - stored;
        (stored < alloc).then_some(StoredBits {
            alloc,
            shift,
            stored,
            signed: s.signed,
        })
    }
    /// The value of sample `x` (as read in the allocated type) and whether bits outside the
    /// stored ones held anything but the value's sign extension.
    fn value(self, x: i64) -> (i64, bool) {
        let word = (x as u64) & ((1u64 << self.alloc) - 1);
        let bits = (word >> self.shift) & ((1u64 << self.stored) - 1);
        let v = if self.signed && (bits >> (self.stored - 1)) & 1 == 1 {
            bits as i64 - (1i64 << self.stored)
        } else {
            bits as i64
        };
        let extended = ((v as u64) << self.shift) & ((1u64 << self.alloc) - 1);
        (v, word != bits << self.shift && word != extended)
    }
}

/// Calls `f` with every sample of `buf` as an integer.
#[inline]
fn for_each_sample(buf: &[u8], disk: DiskType, big: bool, mut f: impl FnMut(i64)) {
    macro_rules! each {
        ($t:ty) => {
            buf.chunks_exact(std::mem::size_of::<$t>()).for_each(|c| {
                let a = c.try_into().unwrap_or([0; std::mem::size_of::<$t>()]);
                f(if big {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                } as i64)
            })
        };
    }
    match disk {
        DiskType::U8 => buf.iter().for_each(|&b| f(i64::from(b))),
        DiskType::I8 => buf.iter().for_each(|&b| f(i64::from(b as i8))),
        DiskType::U16 => each!(u16),
        DiskType::I16 => each!(i16),
        DiskType::U32 => each!(u32),
        _ => each!(i32),
    }
}

/// The file's pixel bytes of one slice (mapped again; the file must not have shrunk).
fn pixels(s: &Slice) -> Result<Bytes, IoError> {
    let mut b = common::map_file(&s.file)?;
    if s.deflated {
        // Inflated again (memory stays one slice), verified as the first time.
        let meta_end = scan(&b)
            .map_err(|(at, m)| IoError::data(&s.file, at as u64, m))?
            .meta_end;
        b = Bytes::Owned(inflate_dataset(&s.file, &b, meta_end)?);
    }
    if b.len() < s.pixel_offset + s.frame_bytes() {
        return Err(IoError::data(
            &s.file,
            s.pixel_offset as u64,
            "the file changed while the series was read",
        ));
    }
    Ok(b)
}

fn check_cancel(path: &Path, opts: &LoadOptions) -> Result<(), IoError> {
    match opts.cancel {
        Some(c) if c() => Err(IoError::Cancelled {
            path: path.to_path_buf(),
        }),
        _ => Ok(()),
    }
}

/// A folder read as a DICOM series in which no file is one.
fn no_volume(folder: &Path, looked_at: usize, notes: &[String]) -> IoError {
    IoError::invalid(
        folder,
        format!(
            "no volume in this folder: no DICOM image files ({looked_at} file(s) looked at), and it is neither an OME-Zarr store (no .zattrs / zarr.json) nor a folder of TIFF/PNG slices{}",
            if notes.is_empty() {
                String::new()
            } else {
                format!(" ({})", notes.join("; "))
            }
        ),
    )
}

/// What `voxflow check` tells of a folder read as a DICOM series without reading it: that
/// some file in it starts as DICOM does (`DICM` at byte 128), else [`parse`]'s error.
pub(crate) fn check_folder(folder: &Path) -> Result<(), IoError> {
    use std::io::Read;
    let mut looked_at = 0;
    let mut subdirs = 0usize;
    for e in std::fs::read_dir(folder).map_err(|e| IoError::os(folder, e))? {
        let p = e.map_err(|e| IoError::os(folder, e))?.path();
        match std::fs::metadata(&p) {
            Ok(m) if m.is_file() => {
                looked_at += 1;
                let mut head = [0u8; 132];
                let ok = std::fs::File::open(&p)
                    .and_then(|mut f| f.read_exact(&mut head))
                    .is_ok();
                if ok && has_magic(&head) {
                    return Ok(());
                }
            }
            Ok(m) if m.is_dir() => subdirs += 1,
            _ => {}
        }
    }
    let notes: Vec<String> = (subdirs > 0)
        .then(|| {
            format!(
                "{subdirs} subfolder(s) of {} not searched",
                folder.display()
            )
        })
        .into_iter()
        .collect();
    Err(no_volume(folder, looked_at, &notes))
}

pub(crate) fn parse(path: &Path, opts: &LoadOptions) -> Result<Parsed, IoError> {
    let meta = std::fs::metadata(path).map_err(|e| IoError::os(path, e))?;
    let (folder, chosen) = if meta.is_dir() {
        (path.to_path_buf(), None)
    } else {
        let b = common::map_file(path)?;
        if !has_magic(&b) {
            return Err(IoError::data(
                path,
                128,
                format!(
                    "not a DICOM file: expected `DICM` at byte 128, found {}",
                    common::hex_preview(b.get(128..).unwrap_or(&[]))
                ),
            ));
        }
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        (dir, Some(path.to_path_buf()))
    };
    let mut notes = Vec::new();
    let mut files = Vec::new();
    let mut subdirs = 0usize;
    for e in std::fs::read_dir(&folder).map_err(|e| IoError::os(&folder, e))? {
        let e = e.map_err(|e| IoError::os(&folder, e))?;
        let p = e.path();
        match std::fs::metadata(&p) {
            Ok(m) if m.is_file() => files.push(p),
            Ok(m) if m.is_dir() => subdirs += 1,
            _ => {}
        }
    }
    files.sort();
    if subdirs > 0 {
        notes.push(format!(
            "{subdirs} subfolder(s) of {} not searched",
            folder.display()
        ));
    }
    let (mut not_dicom, mut no_pixels) = (Vec::new(), Vec::new());
    let mut failed: Vec<(PathBuf, String, IoError)> = Vec::new();
    let mut slices: Vec<Slice> = Vec::new();
    for (k, f) in files.iter().enumerate() {
        if k % 16 == 0 {
            check_cancel(path, opts)?;
        }
        let name = f
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        // Progress: the first half for reading every file's header, the second for samples.
        if let Some(pr) = opts.progress {
            pr(0.5 * k as f32 / files.len() as f32);
        }
        match read_slice(f) {
            Ok(Found::Slice(s)) => slices.push(*s),
            Ok(Found::NotDicom) => not_dicom.push(name),
            Ok(Found::NoPixels(why)) => no_pixels.push(format!("{name} ({why})")),
            // Decided once the series is known: a file of another series that cannot be
            // read (a dose report's RGB screenshot, a JPEG key image) need not block this one.
            Err(e) => failed.push((f.clone(), name, e)),
        }
    }
    if !not_dicom.is_empty() {
        notes.push(format!(
            "skipped {} file(s) without the DICM magic: {}",
            not_dicom.len(),
            list(&not_dicom, 5)
        ));
    }
    if !no_pixels.is_empty() {
        notes.push(format!(
            "skipped {} DICOM file(s) without an image: {}",
            no_pixels.len(),
            list(&no_pixels, 5)
        ));
    }
    if slices.is_empty() {
        if let Some((_, _, e)) = failed.into_iter().next() {
            return Err(e);
        }
        // With what was seen, which says why (subfolders not searched, files without DICM).
        return Err(no_volume(&folder, files.len(), &notes));
    }

    // Pick the series.
    let mut by_series: BTreeMap<String, Vec<Slice>> = BTreeMap::new();
    for s in slices {
        by_series.entry(s.series.clone()).or_default().push(s);
    }
    let uid = match &chosen {
        Some(c) => match by_series
            .values()
            .flatten()
            .find(|s| &s.file == c)
            .map(|s| s.series.clone())
        {
            Some(u) => u,
            None => {
                return Err(IoError::invalid(
                    c,
                    "this DICOM file has no image (see the notes of the folder)",
                ))
            }
        },
        None => by_series
            .iter()
            .max_by(|a, b| a.1.len().cmp(&b.1.len()).then(b.0.cmp(a.0)))
            .map(|(u, _)| u.clone())
            .unwrap_or_default(),
    };
    let shown = |u: &str, v: &[Slice]| {
        let desc = v.first().map(|s| s.series_desc.as_str()).unwrap_or("");
        format!(
            "{}{} ({} file(s))",
            if u.is_empty() {
                "(no SeriesInstanceUID)"
            } else {
                u
            },
            if desc.is_empty() {
                String::new()
            } else {
                format!(" \"{desc}\"")
            },
            v.len()
        )
    };
    // A file that failed blocks the load if it is the one asked for, or may be of this
    // series (its SeriesInstanceUID is this one's, or unreadable); else it is skipped, said.
    let mut skipped = Vec::new();
    for (f, name, e) in failed {
        let of_this = chosen.as_ref() == Some(&f) || series_of(&f).is_none_or(|u| u == uid);
        if of_this {
            return Err(e);
        }
        let e = e.to_string();
        let why = e.strip_prefix(&format!("{}: ", f.display())).unwrap_or(&e);
        skipped.push(format!("{name} ({why})"));
    }
    if !skipped.is_empty() {
        notes.push(format!(
            "skipped {} file(s) of other series that cannot be read: {}",
            skipped.len(),
            list(&skipped, 5)
        ));
    }
    let mut series = by_series.remove(&uid).unwrap_or_default();
    if !by_series.is_empty() {
        let others: Vec<String> = by_series.iter().map(|(u, v)| shown(u, v)).collect();
        notes.push(format!(
            "the folder holds {} series; loaded {}; not loaded: {}",
            by_series.len() + 1,
            shown(&uid, &series),
            list(&others, 5)
        ));
    }
    drop(by_series);

    // Same instance twice (copies of one file): keep one.
    series.sort_by(|a, b| a.name.cmp(&b.name));
    let mut seen = std::collections::HashSet::new();
    let mut dups = Vec::new();
    series.retain(|s| {
        if s.sop.is_empty() || seen.insert(s.sop.clone()) {
            true
        } else {
            dups.push(s.name.clone());
            false
        }
    });
    if !dups.is_empty() {
        notes.push(format!(
            "skipped {} file(s) repeating an SOPInstanceUID already read: {}",
            dups.len(),
            list(&dups, 5)
        ));
    }

    // A localizer among the series' slices (same SeriesInstanceUID, another orientation) is
    // not part of the stack: left out, said (as dcm2niix does).
    if series.iter().any(|s| s.localizer) && series.iter().any(|s| !s.localizer) {
        let (scouts, stack): (Vec<Slice>, Vec<Slice>) = std::mem::take(&mut series)
            .into_iter()
            .partition(|s| s.localizer);
        let names: Vec<String> = scouts.iter().map(|s| s.name.clone()).collect();
        notes.push(format!(
            "skipped {} localizer image(s) of the series (ImageType LOCALIZER): {}",
            names.len(),
            list(&names, 5)
        ));
        series = stack;
    }
    // Consistency of the slices.
    let first = series[0].clone();
    for s in &series[1..] {
        if (s.rows, s.cols) != (first.rows, first.cols) {
            return Err(IoError::invalid(
                &s.file,
                format!(
                    "{} rows × {} columns, but the series' file {} has {} × {}",
                    s.rows, s.cols, first.name, first.rows, first.cols
                ),
            ));
        }
        if (s.bits, s.signed) != (first.bits, first.signed) {
            return Err(IoError::invalid(
                &s.file,
                format!(
                    "{}-bit {} samples, but the series' file {} has {}-bit {}",
                    s.bits,
                    if s.signed { "signed" } else { "unsigned" },
                    first.name,
                    first.bits,
                    if first.signed { "signed" } else { "unsigned" }
                ),
            ));
        }
        let close = |a: &[f64], b: &[f64], tol: f64| {
            a.iter()
                .zip(b)
                .all(|(x, y)| (x - y).abs() <= tol * (1.0 + x.abs()))
        };
        match (s.spacing, first.spacing) {
            (Some(a), Some(b)) if close(&a, &b, 1e-4) => {}
            (None, None) => {}
            (a, b) => {
                return Err(IoError::invalid(
                    &s.file,
                    format!(
                        "PixelSpacing {}, but the series' file {} has {}",
                        numbers(a),
                        first.name,
                        numbers(b)
                    ),
                ))
            }
        }
        match (s.iop, first.iop) {
            (Some(a), Some(b)) if close(&a, &b, 1e-4) => {}
            (None, None) => {}
            (a, b) => {
                return Err(IoError::invalid(
                    &s.file,
                    format!(
                        "ImageOrientationPatient {}, but the series' file {} has {} \
                         (several stacks in one series?)",
                        numbers(a),
                        first.name,
                        numbers(b)
                    ),
                ))
            }
        }
    }
    let n = series.len();
    let long: Vec<String> = series
        .iter()
        .filter(|s| s.pixel_len > s.frame_bytes() + 1)
        .map(|s| s.name.clone())
        .collect();
    if !long.is_empty() {
        notes.push(format!(
            "{} file(s) hold more pixel data than one {}×{} frame; the rest is ignored: {}",
            long.len(),
            first.cols,
            first.rows,
            list(&long, 5)
        ));
    }

    // Orientation.
    let (row, col, normal, mut orientation) = match first.iop {
        Some(v) => {
            let r = unit([v[0], v[1], v[2]]);
            let c = unit([v[3], v[4], v[5]]);
            let (r, c) = match (r, c) {
                (Some(r), Some(c)) if dot(r, c).abs() < 1e-3 => (r, c),
                _ => {
                    return Err(IoError::invalid(
                        &first.file,
                        format!(
                            "ImageOrientationPatient {v:?}: row and column directions must be \
                             non-zero and perpendicular"
                        ),
                    ))
                }
            };
            // Make the column direction exactly perpendicular (DS round-off).
            let c = unit(cross(cross(r, c), r)).unwrap_or(c);
            let nrm = cross(r, c);
            (
                r,
                c,
                nrm,
                "DICOM ImageOrientationPatient / ImagePositionPatient, patient LPS (x along rows, \
                 y down columns, z = row × column)"
                    .to_string(),
            )
        }
        None => {
            notes.push("no ImageOrientationPatient: axes taken as the LPS axes".into());
            (
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
                "none (no ImageOrientationPatient; DICOM LPS assumed)".to_string(),
            )
        }
    };

    // Order and slice spacing.
    let all_pos = series.iter().all(|s| s.ipp.is_some());
    let mut dz = None;
    // The grid's third axis: the normal, or the slices' step where the gantry was tilted.
    let mut slice_axis = normal;
    if all_pos {
        let d = |s: &Slice| s.ipp.map(|p| dot(p, normal)).unwrap_or(0.0);
        series.sort_by(|a, b| {
            d(a).total_cmp(&d(b))
                .then(a.instance.cmp(&b.instance))
                .then(a.name.cmp(&b.name))
        });
        if n > 1 {
            let pos: Vec<f64> = series.iter().map(d).collect();
            let mean = (pos[n - 1] - pos[0]) / (n - 1) as f64;
            let gaps: Vec<f64> = pos.windows(2).map(|w| w[1] - w[0]).collect();
            if let Some(k) = gaps.iter().position(|&g| g <= 1e-4) {
                return Err(IoError::invalid(
                    &series[k + 1].file,
                    format!(
                        "at the same slice position ({:.4} mm along the normal) as {}: \
                         duplicate slices, or several volumes (time points, echoes) in one \
                         series; load the files of one volume from a folder of their own",
                        pos[k], series[k].name
                    ),
                ));
            }
            // The typical gap is the median; the gap farthest from it is the one to name.
            let mut sorted = gaps.clone();
            sorted.sort_by(f64::total_cmp);
            let median = sorted[sorted.len() / 2];
            let tol = (1e-2 * median).max(1e-4);
            let (k, worst) = gaps
                .iter()
                .enumerate()
                .map(|(k, g)| (k, (g - median).abs()))
                .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
            if worst > tol || (mean - median).abs() > tol {
                return Err(IoError::invalid(
                    &folder,
                    format!(
                        "non-uniform slice spacing: {} ({:.4} mm) → {} ({:.4} mm) is a gap of \
                         {:.4} mm, but the other slices of the series are {:.4} mm apart \
                         (a missing slice?)",
                        series[k].name,
                        pos[k],
                        series[k + 1].name,
                        pos[k + 1],
                        gaps[k],
                        median
                    ),
                ));
            }
            dz = Some(mean);
            // In-plane drift of the positions (gantry tilt). Positions on a line, each step
            // the same, are a sheared grid: its third axis runs along the step, not the
            // normal, and every slice lands where its ImagePositionPatient says. Anything
            // else is said, with the error it leaves.
            let p = |k: usize| series[k].ipp.unwrap_or([0.0; 3]);
            let p0 = p(0);
            let step = [0, 1, 2].map(|a| (p(n - 1)[a] - p0[a]) / (n - 1) as f64);
            let along = dot(step, normal);
            let in_plane = [0, 1, 2].map(|a| step[a] - along * normal[a]);
            let shift = dot(in_plane, in_plane).sqrt();
            let off_line = (0..n)
                .map(|k| {
                    let q = p(k);
                    let e = [0, 1, 2].map(|a| q[a] - p0[a] - k as f64 * step[a]);
                    dot(e, e).sqrt()
                })
                .fold(0.0f64, f64::max);
            let tol = 1e-2 * mean.max(1e-3) + 1e-3;
            let drift = series
                .iter()
                .filter_map(|s| s.ipp)
                .map(|q| {
                    let v = [q[0] - p0[0], q[1] - p0[1], q[2] - p0[2]];
                    dot(v, row).abs().max(dot(v, col).abs())
                })
                .fold(0.0f64, f64::max);
            if shift > 1e-4 * mean && off_line <= tol {
                let len = dot(step, step).sqrt();
                slice_axis = step.map(|x| x / len);
                dz = Some(len);
                orientation = orientation.replace(
                    "z = row × column",
                    "z along the slices' step, sheared off row × column by the gantry tilt",
                );
                // ITK stacks the slices along the normal, |step| apart (review25 #4).
                let itk = [0, 1, 2].map(|a| (n - 1) as f64 * (len * normal[a] - step[a]));
                let itk = dot(itk, itk).sqrt();
                notes.push(format!(
                    "slice positions move {shift:.4} mm per slice within the image plane (gantry tilt {:.2}°): the grid is sheared, its third axis along the slices' step ({len:.4} mm), so every slice is placed where its ImagePositionPatient says (ITK, which stacks the slices along the normal {len:.4} mm apart, puts the last one {itk:.3} mm off)",
                    shift.atan2(along.abs()).to_degrees()
                ));
            } else if drift > tol {
                notes.push(format!(
                    "slice positions shift up to {drift:.3} mm within the image plane and do not lie on one line (up to {off_line:.3} mm off it): the grid follows the first slice and the mean step, so positions away from the first slice are off by up to that much"
                ));
            }
            if let Some(b) = first.between {
                if (b - mean).abs() > 1e-2 * mean {
                    notes.push(format!(
                        "SpacingBetweenSlices {b} differs from the positions' spacing {mean:.4}; \
                         the positions' is used"
                    ));
                }
            }
        }
    } else {
        let missing = series.iter().filter(|s| s.ipp.is_none()).count();
        series.sort_by(|a, b| a.instance.cmp(&b.instance).then(a.name.cmp(&b.name)));
        notes.push(format!(
            "{missing} of {n} slice(s) lack ImagePositionPatient: sorted by InstanceNumber{}",
            if series.iter().any(|s| s.instance.is_none()) {
                " (then file name)"
            } else {
                ""
            }
        ));
    }
    let dz = match dz {
        Some(z) => z,
        None => match (first.between, first.thickness) {
            (Some(b), _) => {
                notes.push(format!("slice spacing from SpacingBetweenSlices ({b})"));
                b
            }
            (None, Some(t)) => {
                notes.push(format!("slice spacing from SliceThickness ({t})"));
                t
            }
            (None, None) => {
                notes.push("no slice positions or thickness: slice spacing 1".into());
                1.0
            }
        },
    };
    let ps = match first.spacing {
        Some(p) if p.iter().all(|x| x.is_finite() && *x > 0.0) => p,
        Some(p) => {
            return Err(IoError::invalid(
                &first.file,
                format!("PixelSpacing {p:?} must be > 0"),
            ))
        }
        None => {
            notes.push("no PixelSpacing: in-plane spacing 1".into());
            [1.0, 1.0]
        }
    };
    let spacing = [ps[1], ps[0], dz];
    let origin = series[0].ipp.unwrap_or([0.0; 3]);
    let direction = [
        [row[0], col[0], slice_axis[0]],
        [row[1], col[1], slice_axis[1]],
        [row[2], col[2], slice_axis[2]],
    ];

    // Values: rescale and the storage type.
    let disk = first.disk();
    let same_rescale = series
        .iter()
        .all(|s| (s.slope, s.intercept) == (first.slope, first.intercept));
    let (slope, inter) = (first.slope, first.intercept);
    let dims = [first.cols, first.rows, n];
    let count = crate::data::checked_voxel_count(dims)
        .ok_or_else(|| IoError::invalid(&folder, format!("dims {dims:?} overflow")))?;
    let fb = first.frame_bytes();
    let fits16 = |lo: i64, hi: i64, t: VoxelType| match t {
        VoxelType::U8 => lo >= 0 && hi <= i64::from(u8::MAX),
        VoxelType::U16 => lo >= 0 && hi <= i64::from(u16::MAX),
        VoxelType::I16 => lo >= i64::from(i16::MIN) && hi <= i64::from(i16::MAX),
        VoxelType::F32 => true,
    };
    let int_rescale = same_rescale
        && slope == 1.0
        && inter.fract() == 0.0
        && inter.abs() < 1e9
        && first.bits <= 16;
    let (target, rescale, shift) = if same_rescale && (slope, inter) == (1.0, 0.0) {
        (disk.voxel_type(), None, 0i64)
    } else if int_rescale {
        // The stored range over the whole series decides the type.
        let (mut lo, mut hi) = (i64::MAX, i64::MIN);
        for s in &series {
            check_cancel(path, opts)?;
            let b = pixels(s)?;
            let m = StoredBits::of(&first);
            for_each_sample(&b[s.pixel_offset..s.pixel_offset + fb], disk, s.big, |x| {
                let x = m.map_or(x, |m| m.value(x).0);
                lo = lo.min(x);
                hi = hi.max(x);
            });
        }
        let b = inter as i64;
        let (lo, hi) = (lo + b, hi + b);
        let keep = disk.voxel_type();
        let t = [keep, VoxelType::I16, VoxelType::U16]
            .into_iter()
            .find(|&t| fits16(lo, hi, t))
            .unwrap_or(VoxelType::F32);
        notes.push(if t == VoxelType::F32 {
            format!(
                "RescaleIntercept {b} applied: values {lo}..{hi} fit no 16-bit integer type, kept as f32"
            )
        } else {
            format!(
                "RescaleIntercept {b} applied exactly: stored {} → {} (values {lo}..{hi})",
                disk.name(),
                t.name()
            )
        });
        (t, Some((1.0, inter)), b)
    } else if same_rescale {
        notes.push(format!(
            "RescaleSlope {slope} and RescaleIntercept {inter} applied: values kept as f32"
        ));
        (VoxelType::F32, Some((slope, inter)), 0)
    } else {
        notes.push(
            "RescaleSlope / RescaleIntercept differ between slices: each slice's applied, values \
             kept as f32"
                .into(),
        );
        (VoxelType::F32, None, 0)
    };
    if first.bits == 32 && rescale.is_none() && same_rescale {
        notes.push(format!(
            "32-bit {} samples kept as f32",
            if first.signed { "signed" } else { "unsigned" }
        ));
    }
    if first.photometric == "MONOCHROME1" {
        notes.push(
            "MONOCHROME1: low values are meant to display bright; values kept as stored".into(),
        );
    } else if first.photometric == "PALETTE COLOR" {
        notes.push("PALETTE COLOR: values are palette indices, kept as stored".into());
    }
    let out_bytes = (count as u64).saturating_mul(target.size() as u64);
    let cap = common::memory_cap(opts);
    if out_bytes > cap {
        return Err(IoError::TooLarge {
            path: folder.clone(),
            needed: out_bytes,
            cap,
        });
    }

    // Decode, slice by slice, straight from the mapped files into the voxels.
    let mut out = common::alloc_voxels(target, count);
    let stored_bits = StoredBits::of(&first);
    let mut masked = 0u64;
    let mut inexact = 0u64;
    for (k, s) in series.iter().enumerate() {
        check_cancel(path, opts)?;
        let b = pixels(s)?;
        let buf = &b[s.pixel_offset..s.pixel_offset + fb];
        let mut value = |x: i64| match stored_bits {
            Some(m) => {
                let (v, other) = m.value(x);
                masked += u64::from(other);
                v
            }
            None => x,
        };
        match &mut out {
            Voxels::U8(v) => {
                for_each_sample(buf, disk, s.big, |x| v.push((value(x) + shift) as u8))
            }
            Voxels::U16(v) => {
                for_each_sample(buf, disk, s.big, |x| v.push((value(x) + shift) as u16))
            }
            Voxels::I16(v) => {
                for_each_sample(buf, disk, s.big, |x| v.push((value(x) + shift) as i16))
            }
            Voxels::F32(v) => {
                let (sl, ic) = if same_rescale {
                    rescale.unwrap_or((1.0, 0.0))
                } else {
                    (s.slope, s.intercept)
                };
                for_each_sample(buf, disk, s.big, |x| {
                    let y = value(x) as f64 * sl + ic;
                    let z = y as f32;
                    if f64::from(z) != y {
                        inexact += 1;
                    }
                    v.push(z)
                })
            }
        }
        if let Some(pr) = opts.progress {
            pr(0.5 + 0.5 * (k + 1) as f32 / n as f32);
        }
    }
    if masked > 0 {
        notes.push(format!(
            "{masked} sample(s) had bits set outside the {} bits of BitsStored (HighBit {}: an overlay or other data): masked off, as the standard reads them",
            first.bits_stored, first.high_bit
        ));
    }
    if inexact > 0 && rescale.is_none() && same_rescale {
        notes.push(format!(
            "{inexact} sample(s) of {} are not exactly representable in f32 and were rounded",
            disk.name()
        ));
    }
    notes.insert(
        0,
        format!(
            "series of {n} slice(s) from {}{}",
            folder.display(),
            if first.series_desc.is_empty() {
                String::new()
            } else {
                format!(" (\"{}\")", first.series_desc)
            }
        ),
    );
    let mut parsed = Parsed {
        format: Format::Dicom,
        dims,
        frames: 1,
        disk,
        byte_order: (disk.size() > 1).then_some(if first.big {
            ByteOrder::Big
        } else {
            ByteOrder::Little
        }),
        spacing,
        origin,
        direction,
        orientation,
        rescale,
        payload: Payload {
            bytes: Bytes::Owned(Vec::new()),
            offset: 0,
            encoding: Encoding::Raw,
            skip: 0,
            order: ByteOrder::Little,
            file: first.file.clone(),
        },
        decoded: Some(out),
        notes,
        unit: Some("mm".into()),
        space: Some(crate::data::WorldSpace::Scanner),
    };
    parsed.convert_to_ras(common::LPS, "LPS");
    Ok(parsed)
}

#[cfg(test)]
mod tests {
    use super::super::common::{fuzz, test_file, Rng};
    use super::super::formats::load;
    use super::super::info::info;
    use super::*;
    use dicom_core::{DataElement, PrimitiveValue};
    use dicom_object::{FileMetaTableBuilder, InMemDicomObject};

    #[derive(Clone)]
    enum Px {
        U8(Vec<u8>),
        U16(Vec<u16>),
        I16(Vec<i16>),
        U32(Vec<u32>),
    }

    /// One synthetic slice, written with dicom-object.
    #[derive(Clone)]
    struct Sl {
        rows: u16,
        cols: u16,
        ipp: Option<[f64; 3]>,
        iop: [f64; 6],
        ps: [f64; 2],
        instance: i32,
        series: String,
        sop: String,
        px: Px,
        slope: Option<f64>,
        intercept: Option<f64>,
        thickness: Option<f64>,
        ts: &'static str,
        /// BitsStored (HighBit one below it); `None`: all the allocated bits.
        stored: Option<u16>,
        image_type: Option<&'static str>,
    }

    fn ds(v: &[f64]) -> PrimitiveValue {
        PrimitiveValue::Strs(
            v.iter()
                .map(|x| format!("{}", (x * 1e6).round() / 1e6))
                .collect(),
        )
    }

    fn write(path: &Path, s: &Sl) {
        let mut o = InMemDicomObject::new_empty();
        let mut put = |t: Tag, vr: VR, v: PrimitiveValue| {
            o.put(DataElement::new(t, vr, v));
        };
        put(
            tags::SOP_CLASS_UID,
            VR::UI,
            "1.2.840.10008.5.1.4.1.1.2".into(),
        );
        put(tags::SOP_INSTANCE_UID, VR::UI, s.sop.as_str().into());
        put(tags::MODALITY, VR::CS, "CT".into());
        if let Some(t) = s.image_type {
            put(tags::IMAGE_TYPE, VR::CS, t.into());
        }
        put(tags::SERIES_INSTANCE_UID, VR::UI, s.series.as_str().into());
        put(
            tags::INSTANCE_NUMBER,
            VR::IS,
            format!("{}", s.instance).into(),
        );
        if let Some(p) = s.ipp {
            put(tags::IMAGE_POSITION_PATIENT, VR::DS, ds(&p));
        }
        put(tags::IMAGE_ORIENTATION_PATIENT, VR::DS, ds(&s.iop));
        if let Some(t) = s.thickness {
            put(tags::SLICE_THICKNESS, VR::DS, ds(&[t]));
        }
        put(tags::SAMPLES_PER_PIXEL, VR::US, PrimitiveValue::from(1u16));
        put(
            tags::PHOTOMETRIC_INTERPRETATION,
            VR::CS,
            "MONOCHROME2".into(),
        );
        put(tags::ROWS, VR::US, PrimitiveValue::from(s.rows));
        put(tags::COLUMNS, VR::US, PrimitiveValue::from(s.cols));
        put(tags::PIXEL_SPACING, VR::DS, ds(&s.ps));
        let (bits, signed) = match &s.px {
            Px::U8(_) => (8u16, 0u16),
            Px::U16(_) => (16, 0),
            Px::I16(_) => (16, 1),
            Px::U32(_) => (32, 0),
        };
        put(tags::BITS_ALLOCATED, VR::US, PrimitiveValue::from(bits));
        let stored = s.stored.unwrap_or(bits);
        put(tags::BITS_STORED, VR::US, PrimitiveValue::from(stored));
        put(tags::HIGH_BIT, VR::US, PrimitiveValue::from(stored - 1));
        put(
            tags::PIXEL_REPRESENTATION,
            VR::US,
            PrimitiveValue::from(signed),
        );
        if let Some(v) = s.slope {
            put(tags::RESCALE_SLOPE, VR::DS, ds(&[v]));
        }
        if let Some(v) = s.intercept {
            put(tags::RESCALE_INTERCEPT, VR::DS, ds(&[v]));
        }
        let (vr, v) = match &s.px {
            Px::U8(v) => (VR::OB, PrimitiveValue::U8(v.iter().copied().collect())),
            Px::U16(v) => (VR::OW, PrimitiveValue::U16(v.iter().copied().collect())),
            Px::I16(v) => (VR::OW, PrimitiveValue::I16(v.iter().copied().collect())),
            Px::U32(v) => (VR::OW, PrimitiveValue::U32(v.iter().copied().collect())),
        };
        put(tags::PIXEL_DATA, vr, v);
        let f = o
            .with_meta(FileMetaTableBuilder::new().transfer_syntax(s.ts))
            .unwrap();
        f.write_to_file(path).unwrap();
    }

    fn fresh_dir(tag: &str) -> PathBuf {
        let d = test_file("placeholder", b"").parent().unwrap().join(tag);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    const AXIAL: [f64; 6] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    const W: usize = 4;
    const H: usize = 3;
    const N: usize = 5;

    fn value(x: usize, y: usize, z: usize) -> i64 {
        1000 + 100 * z as i64 + 10 * y as i64 + x as i64
    }

    /// Slice z of a 4×3 test series: positions p0 + z·dz·normal.
    fn slice(z: usize, iop: [f64; 6], p0: [f64; 3], dz: f64, px: impl Fn(i64) -> Px) -> Sl {
        let r = [iop[0], iop[1], iop[2]];
        let c = [iop[3], iop[4], iop[5]];
        let nrm = cross(r, c);
        Sl {
            rows: H as u16,
            cols: W as u16,
            ipp: Some([0, 1, 2].map(|k| p0[k] + z as f64 * dz * nrm[k])),
            iop,
            ps: [0.5, 0.75],
            instance: (N - z) as i32, // reverse of the position order
            series: "1.2.3.4.5".into(),
            sop: format!("1.2.3.4.5.{z}"),
            px: px(z as i64),
            slope: None,
            intercept: None,
            thickness: Some(dz),
            ts: TS_EXPLICIT_LE,
            stored: None,
            image_type: Some("ORIGINAL\\PRIMARY\\AXIAL"),
        }
    }

    fn vals(z: i64) -> Vec<i64> {
        (0..H)
            .flat_map(|y| (0..W).map(move |x| value(x, y, z as usize)))
            .collect()
    }
    fn u16s(z: i64) -> Px {
        Px::U16(vals(z).iter().map(|&v| v as u16).collect())
    }

    /// Writes slices under shuffled file names; returns the folder.
    fn write_series(tag: &str, slices: &[Sl]) -> PathBuf {
        let d = fresh_dir(tag);
        let order = [3usize, 0, 4, 1, 2, 6, 5, 7, 9, 8];
        for (k, s) in slices.iter().enumerate() {
            let name = format!(
                "IM{:02}",
                order.get(k).copied().unwrap_or(k) * 7 % 10 + 10 * (k / 10)
            );
            write(&d.join(name), s);
        }
        d
    }

    fn as_i64(v: &Voxels) -> Vec<i64> {
        match v {
            Voxels::U8(v) => v.iter().map(|&x| i64::from(x)).collect(),
            Voxels::U16(v) => v.iter().map(|&x| i64::from(x)).collect(),
            Voxels::I16(v) => v.iter().map(|&x| i64::from(x)).collect(),
            Voxels::F32(v) => v.iter().map(|&x| x as i64).collect(),
        }
    }

    fn expected(f: impl Fn(i64) -> i64) -> Vec<i64> {
        (0..N)
            .flat_map(|z| (0..H).flat_map(move |y| (0..W).map(move |x| (x, y, z))))
            .map(|(x, y, z)| f(value(x, y, z)))
            .collect()
    }

    fn close3(a: [f64; 3], b: [f64; 3]) -> bool {
        a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-5)
    }

    /// A patient-LPS point or direction in voxflow's RAS world: x and y negated.
    fn ras(p: [f64; 3]) -> [f64; 3] {
        [-p[0], -p[1], p[2]]
    }

    /// A localizer (ImageType LOCALIZER) among a series' slices, in another orientation, is
    /// left out with a note (it had stopped the load as "several stacks in one series").
    #[test]
    fn a_localizer_in_the_series_is_left_out() {
        let p0 = [0.0, 0.0, 0.0];
        let mut s: Vec<Sl> = (0..N).map(|z| slice(z, AXIAL, p0, 2.0, u16s)).collect();
        s.push(Sl {
            image_type: Some("ORIGINAL\\PRIMARY\\LOCALIZER"),
            sop: "1.2.3.4.5.99".into(),
            ..slice(
                0,
                [1.0, 0.0, 0.0, 0.0, 0.0, -1.0],
                [0.0, 50.0, 0.0],
                2.0,
                u16s,
            )
        });
        let l = load(&write_series("scout", &s), &LoadOptions::default()).unwrap();
        assert_eq!(as_i64(l.field.voxels()), expected(|v| v));
        assert!(
            l.meta
                .notes
                .iter()
                .any(|m| m.starts_with("skipped 1 localizer image(s) of the series")),
            "{:?}",
            l.meta.notes
        );
        // Without the LOCALIZER type the odd one out is an error, said in DICOM's notation.
        s.last_mut().unwrap().image_type = None;
        let e = load(&write_series("scout2", &s), &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("ImageOrientationPatient 1\\0\\0\\0\\0\\-1"),
            "{e}"
        );
    }

    /// A file that cannot be read blocks the load only when it may be of the series loaded:
    /// one of another series (a dose report's screenshot) is skipped, with a note.
    #[test]
    fn an_unreadable_file_of_another_series_is_skipped() {
        let p0 = [0.0, 0.0, 0.0];
        let mut s: Vec<Sl> = (0..N).map(|z| slice(z, AXIAL, p0, 2.0, u16s)).collect();
        // Rows says one more row than PixelData holds.
        let broken = |series: &str| Sl {
            rows: H as u16 + 1,
            series: series.into(),
            sop: format!("{series}.1"),
            ..slice(0, AXIAL, p0, 2.0, u16s)
        };
        s.push(broken("9.9.9"));
        let d = write_series("other_broken", &s);
        let l = load(&d, &LoadOptions::default()).unwrap();
        assert_eq!(as_i64(l.field.voxels()), expected(|v| v));
        assert!(
            l.meta.notes.iter().any(|m| m
                .starts_with("skipped 1 file(s) of other series that cannot be read")
                && m.contains("PixelData holds")),
            "{:?}",
            l.meta.notes
        );
        s.pop();
        s.push(broken("1.2.3.4.5"));
        let d = write_series("same_broken", &s);
        let e = load(&d, &LoadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("PixelData holds"), "{e}");
    }

    /// 12 bits stored in 16: the bits above HighBit are not the value (junk or an overlay
    /// there is masked off, with a note), and a signed sample's sign is bit 11 (it had read
    /// 4096 too high); a sign extended into the top bits, as most writers store it, is no junk.
    #[test]
    fn twelve_bits_stored_are_masked_and_sign_extended() {
        let p0 = [0.0, 0.0, 0.0];
        // Unsigned, junk in bits 12-15 of every other sample.
        let junk = |z: i64| {
            Px::U16(
                vals(z)
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| v as u16 | if i % 2 == 0 { 0xA000 } else { 0 })
                    .collect(),
            )
        };
        let s: Vec<Sl> = (0..N)
            .map(|z| Sl {
                stored: Some(12),
                ..slice(z, AXIAL, p0, 2.0, junk)
            })
            .collect();
        let l = load(&write_series("bits12u", &s), &LoadOptions::default()).unwrap();
        assert_eq!(as_i64(l.field.voxels()), expected(|v| v));
        let n = N * W * H;
        let note = format!(
            "{} sample(s) had bits set outside the 12 bits of BitsStored",
            n.div_ceil(2)
        );
        assert!(
            l.meta.notes.iter().any(|m| m.starts_with(&note)),
            "{:?}",
            l.meta.notes
        );
        // Signed: value − 2048 as 12-bit two's complement, bits 12-15 zero (no sign extension)
        // in half the samples and sign-extended in the other half.
        let signed = |z: i64| {
            Px::I16(
                vals(z)
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| {
                        let x = (v - 2048) as i16;
                        if i % 2 == 0 {
                            (x as u16 & 0x0FFF) as i16
                        } else {
                            x
                        }
                    })
                    .collect(),
            )
        };
        let s: Vec<Sl> = (0..N)
            .map(|z| Sl {
                stored: Some(12),
                ..slice(z, AXIAL, p0, 2.0, signed)
            })
            .collect();
        let l = load(&write_series("bits12s", &s), &LoadOptions::default()).unwrap();
        assert_eq!(as_i64(l.field.voxels()), expected(|v| v - 2048));
        assert!(
            l.meta
                .notes
                .iter()
                .all(|m| !m.contains("outside the 12 bits")),
            "{:?}",
            l.meta.notes
        );
    }

    #[test]
    fn shuffled_u16_series_is_sorted_by_position() {
        let p0 = [-12.5, 30.0, 7.0];
        let s: Vec<Sl> = (0..N).map(|z| slice(z, AXIAL, p0, 2.5, u16s)).collect();
        let d = write_series("u16", &s);
        let l = load(&d, &LoadOptions::default()).unwrap();
        assert_eq!(l.meta.format, Format::Dicom);
        assert_eq!(l.field.dims(), [W, H, N]);
        assert_eq!(l.field.voxel_type(), VoxelType::U16);
        assert_eq!(l.meta.stored_type_on_disk, DiskType::U16);
        assert_eq!(as_i64(l.field.voxels()), expected(|v| v));
        assert!(
            close3(l.field.spacing(), [0.75, 0.5, 2.5]),
            "{:?}",
            l.field.spacing()
        );
        assert!(close3(l.field.origin(), ras(p0)));
        let lps_axes = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(l.field.direction(), lps_axes);
        assert!(l.meta.orientation.contains("LPS"), "{}", l.meta.orientation);
        assert!(
            l.meta.orientation.contains("to RAS"),
            "{}",
            l.meta.orientation
        );
        assert_eq!(l.meta.rescale, None);
        // One file of the folder stands for its series.
        let one = std::fs::read_dir(&d)
            .unwrap()
            .next()
            .unwrap()
            .unwrap()
            .path();
        let l2 = load(&one, &LoadOptions::default()).unwrap();
        assert_eq!(as_i64(l2.field.voxels()), expected(|v| v));
        // `info` on the folder.
        let i = info(&d, &LoadOptions::default()).unwrap();
        assert_eq!(i.format, "DICOM");
        assert_eq!(i.dims, vec![W, H, N]);
        assert_eq!(i.stored_type, "uint16");
        assert_eq!(
            (i.min, i.max),
            (Some(1000.0), Some(1000.0 + 100.0 * 4.0 + 20.0 + 3.0))
        );
    }

    #[test]
    fn ct_intercept_keeps_int16_and_signed_data() {
        // uint16 stored, slope 1, intercept −1024 → int16 values stored − 1024.
        let s: Vec<Sl> = (0..N)
            .map(|z| {
                let mut s = slice(z, AXIAL, [0.0; 3], 1.0, u16s);
                s.slope = Some(1.0);
                s.intercept = Some(-1024.0);
                s
            })
            .collect();
        let l = load(&write_series("ct", &s), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.voxel_type(), VoxelType::I16);
        assert_eq!(l.meta.stored_type_on_disk, DiskType::U16);
        assert_eq!(l.meta.rescale, Some((1.0, -1024.0)));
        assert_eq!(as_i64(l.field.voxels()), expected(|v| v - 1024));

        // int16 stored (PixelRepresentation 1) with negative values, no rescale.
        let neg = |z: i64| Px::I16(vals(z).iter().map(|&v| (v - 2000) as i16).collect());
        let s: Vec<Sl> = (0..N)
            .map(|z| slice(z, AXIAL, [0.0; 3], 1.0, neg))
            .collect();
        let l = load(&write_series("i16", &s), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.voxel_type(), VoxelType::I16);
        assert_eq!(l.meta.stored_type_on_disk, DiskType::I16);
        assert_eq!(as_i64(l.field.voxels()), expected(|v| v - 2000));

        // Intercept that does not fit 16 bits → f32.
        let s: Vec<Sl> = (0..N)
            .map(|z| {
                let mut s = slice(z, AXIAL, [0.0; 3], 1.0, u16s);
                s.intercept = Some(70000.0);
                s
            })
            .collect();
        let l = load(&write_series("big", &s), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.voxel_type(), VoxelType::F32);
        assert_eq!(as_i64(l.field.voxels()), expected(|v| v + 70000));
    }

    #[test]
    fn slope_gives_f32_and_8_32_bit_samples() {
        let s: Vec<Sl> = (0..N)
            .map(|z| {
                let mut s = slice(z, AXIAL, [0.0; 3], 1.0, u16s);
                s.slope = Some(0.5);
                s.intercept = Some(-3.0);
                s
            })
            .collect();
        let l = load(&write_series("slope", &s), &LoadOptions::default()).unwrap();
        assert_eq!(l.meta.rescale, Some((0.5, -3.0)));
        let Voxels::F32(v) = l.field.voxels() else {
            panic!("expected f32")
        };
        let want = expected(|v| v);
        assert!(v
            .iter()
            .zip(&want)
            .all(|(&a, &b)| a == (b as f64 * 0.5 - 3.0) as f32));

        let u8s = |z: i64| Px::U8(vals(z).iter().map(|&v| ((v - 1000) / 2) as u8).collect());
        let s: Vec<Sl> = (0..N)
            .map(|z| slice(z, AXIAL, [0.0; 3], 1.0, u8s))
            .collect();
        let l = load(&write_series("u8", &s), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.voxel_type(), VoxelType::U8);
        assert_eq!(as_i64(l.field.voxels()), expected(|v| (v - 1000) / 2));

        let u32s = |z: i64| Px::U32(vals(z).iter().map(|&v| v as u32 * 100_000).collect());
        let s: Vec<Sl> = (0..N)
            .map(|z| slice(z, AXIAL, [0.0; 3], 1.0, u32s))
            .collect();
        let l = load(&write_series("u32", &s), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.voxel_type(), VoxelType::F32);
        assert_eq!(l.meta.stored_type_on_disk, DiskType::U32);
        assert_eq!(as_i64(l.field.voxels()), expected(|v| v * 100_000));
        assert!(
            l.meta.notes.iter().any(|n| n.contains("32-bit")),
            "{:?}",
            l.meta.notes
        );
    }

    #[test]
    fn oblique_orientation_and_descending_normal() {
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let iop = [1.0, 0.0, 0.0, 0.0, c, s];
        let p0 = [5.0, -20.0, 40.0];
        let sl: Vec<Sl> = (0..N).map(|z| slice(z, iop, p0, 3.0, u16s)).collect();
        let l = load(&write_series("oblique", &sl), &LoadOptions::default()).unwrap();
        let d = l.field.direction();
        let (row, col, nrm) = (ras([1.0, 0.0, 0.0]), ras([0.0, c, s]), ras([0.0, -s, c]));
        for k in 0..3 {
            assert!((d[k][0] - row[k]).abs() < 1e-5, "{d:?}");
            assert!((d[k][1] - col[k]).abs() < 1e-5, "{d:?}");
            assert!((d[k][2] - nrm[k]).abs() < 1e-5, "{d:?}");
        }
        assert!(close3(l.field.origin(), ras(p0)), "{:?}", l.field.origin());
        assert!((l.field.spacing()[2] - 3.0).abs() < 1e-5);
        assert_eq!(as_i64(l.field.voxels()), expected(|v| v));

        // Slices whose positions run against the normal: the last written is the first.
        let back: Vec<Sl> = (0..N)
            .map(|z| {
                let mut s = slice(z, AXIAL, [0.0, 0.0, 100.0], -2.0, u16s);
                s.instance = z as i32;
                s
            })
            .collect();
        let l = load(&write_series("back", &back), &LoadOptions::default()).unwrap();
        assert!(
            close3(l.field.origin(), [0.0, 0.0, 92.0]),
            "{:?}",
            l.field.origin()
        );
        assert!((l.field.spacing()[2] - 2.0).abs() < 1e-9);
        let want: Vec<i64> = (0..N)
            .rev()
            .flat_map(|z| (0..H).flat_map(move |y| (0..W).map(move |x| value(x, y, z))))
            .collect();
        assert_eq!(as_i64(l.field.voxels()), want);
    }

    /// A CT series acquired with the gantry tilted 15°: each slice moves along the column
    /// direction as well as the normal. The grid is sheared along the step, so every slice
    /// lands where its position says; positions off one line keep the old note.
    #[test]
    fn gantry_tilt_is_a_sheared_grid_through_every_position() {
        let (dz, tilt) = (2.5, 15f64.to_radians());
        let step = [0.0, dz * tilt.tan(), dz]; // axial: column = +y, normal = +z (LPS)
        let p0 = [-10.0, 30.0, -50.0];
        let at = |z: usize, wobble: f64| {
            [0, 1, 2].map(|a| p0[a] + z as f64 * step[a] + if a == 0 { wobble } else { 0.0 })
        };
        let sl: Vec<Sl> = (0..N)
            .map(|z| {
                let mut s = slice(z, AXIAL, p0, dz, u16s);
                s.ipp = Some(at(z, 0.0));
                s
            })
            .collect();
        let l = load(&write_series("tilt", &sl), &LoadOptions::default()).unwrap();
        for z in 0..N {
            let w = l.field.world_of_index([0.0, 0.0, z as f64]);
            assert!(close3(w, ras(at(z, 0.0))), "slice {z}: {w:?}");
        }
        let len = (step[1] * step[1] + step[2] * step[2]).sqrt();
        assert!((l.field.spacing()[2] - len).abs() < 1e-5); // DS: 16 characters
        assert_eq!(as_i64(l.field.voxels()), expected(|v| v));
        assert!(
            l.meta
                .notes
                .iter()
                .any(|n| n.contains("(gantry tilt 15.00°): the grid is sheared")),
            "{:?}",
            l.meta.notes
        );
        // Positions that wobble off the line (0.4 mm on the middle slice): not a shear.
        let wobbly: Vec<Sl> = (0..N)
            .map(|z| {
                let mut s = slice(z, AXIAL, p0, dz, u16s);
                s.ipp = Some(at(z, if z == 2 { 0.4 } else { 0.0 }));
                s
            })
            .collect();
        let l = load(&write_series("wobble", &wobbly), &LoadOptions::default()).unwrap();
        assert!((l.field.spacing()[2] - dz).abs() < 1e-9);
        assert_eq!(l.field.direction()[2][2], 1.0);
        assert!(
            l.meta
                .notes
                .iter()
                .any(|n| n.contains("do not lie on one line")),
            "{:?}",
            l.meta.notes
        );
    }

    #[test]
    fn big_endian_and_implicit_transfer_syntaxes() {
        for (tag, ts) in [("be", TS_EXPLICIT_BE), ("impl", TS_IMPLICIT_LE)] {
            let s: Vec<Sl> = (0..N)
                .map(|z| {
                    let mut s = slice(z, AXIAL, [0.0; 3], 1.0, u16s);
                    s.ts = ts;
                    s
                })
                .collect();
            let l = load(&write_series(tag, &s), &LoadOptions::default()).unwrap();
            assert_eq!(as_i64(l.field.voxels()), expected(|v| v), "{ts}");
            assert_eq!(
                l.meta.byte_order,
                Some(if ts == TS_EXPLICIT_BE {
                    ByteOrder::Big
                } else {
                    ByteOrder::Little
                })
            );
        }
    }

    #[test]
    fn several_series_missing_positions_and_skipped_files() {
        let d = write_series(
            "multi",
            &(0..N)
                .map(|z| slice(z, AXIAL, [0.0; 3], 1.0, u16s))
                .collect::<Vec<_>>(),
        );
        for z in 0..3 {
            let mut s = slice(z, AXIAL, [0.0; 3], 4.0, u16s);
            s.series = "9.9.9".into();
            s.sop = format!("9.9.9.{z}");
            write(&d.join(format!("other{z}.dcm")), &s);
        }
        std::fs::write(d.join("README.txt"), b"not an image").unwrap();
        let l = load(&d, &LoadOptions::default()).unwrap();
        assert_eq!(l.field.dims(), [W, H, N]);
        let notes = l.meta.notes.join("\n");
        assert!(
            notes.contains("9.9.9") && notes.contains("README.txt"),
            "{notes}"
        );
        let l = load(&d.join("other1.dcm"), &LoadOptions::default()).unwrap();
        assert_eq!(l.field.dims(), [W, H, 3]);
        assert!((l.field.spacing()[2] - 4.0).abs() < 1e-9);

        // No positions: InstanceNumber order, SliceThickness spacing, with notes.
        let s: Vec<Sl> = (0..N)
            .map(|z| {
                let mut s = slice(z, AXIAL, [0.0; 3], 1.5, u16s);
                s.ipp = None;
                s.instance = z as i32 + 1;
                s
            })
            .collect();
        let l = load(&write_series("nopos", &s), &LoadOptions::default()).unwrap();
        assert_eq!(as_i64(l.field.voxels()), expected(|v| v));
        assert!((l.field.spacing()[2] - 1.5).abs() < 1e-9);
        let notes = l.meta.notes.join("\n");
        assert!(
            notes.contains("InstanceNumber") && notes.contains("SliceThickness"),
            "{notes}"
        );

        // Only non-DICOM files: an error.
        let e = fresh_dir("none");
        std::fs::write(e.join("a.txt"), b"hello").unwrap();
        let err = load(&e, &LoadOptions::default()).unwrap_err().to_string();
        assert!(err.contains("no DICOM image"), "{err}");
    }

    fn err_of(d: &Path) -> String {
        load(d, &LoadOptions::default()).unwrap_err().to_string()
    }

    #[test]
    fn bad_series_give_clear_errors() {
        let good = |z| slice(z, AXIAL, [0.0; 3], 1.0, u16s);
        let series = |f: &dyn Fn(usize) -> Sl| (0..N).map(f).collect::<Vec<_>>();

        // Truncated file.
        let d = write_series("trunc", &series(&good));
        let victim = std::fs::read_dir(&d)
            .unwrap()
            .next()
            .unwrap()
            .unwrap()
            .path();
        let b = std::fs::read(&victim).unwrap();
        std::fs::write(&victim, &b[..b.len() - 7]).unwrap();
        let e = err_of(&d);
        assert!(e.contains("PixelData") || e.contains("remain"), "{e}");

        // Mismatched sizes.
        let d = write_series(
            "sizes",
            &series(&|z| {
                let mut s = good(z);
                if z == 2 {
                    s.rows = 2;
                    s.px = Px::U16(vec![7; 2 * W]);
                }
                s
            }),
        );
        assert!(err_of(&d).contains("rows"), "{}", err_of(&d));

        // Duplicate positions.
        let d = write_series(
            "dup",
            &series(&|z| {
                let mut s = good(z);
                if z == 3 {
                    s.ipp = good(2).ipp;
                }
                s
            }),
        );
        assert!(err_of(&d).contains("same slice position"), "{}", err_of(&d));

        // A missing slice: non-uniform spacing.
        let mut s = series(&good);
        s.remove(2);
        let d = write_series("gap", &s);
        assert!(
            err_of(&d).contains("non-uniform slice spacing"),
            "{}",
            err_of(&d)
        );

        // Compressed transfer syntax.
        let d = write_series(
            "jpeg",
            &series(&|z| {
                let mut s = good(z);
                s.ts = "1.2.840.10008.1.2.4.50";
                s
            }),
        );
        assert!(
            err_of(&d)
                .contains("unsupported transfer syntax 1.2.840.10008.1.2.4.50 (JPEG Baseline)"),
            "{}",
            err_of(&d)
        );

        // Garbage after the preamble.
        let mut g = vec![0u8; 128];
        g.extend_from_slice(b"DICM");
        let mut rng = Rng(7);
        g.extend((0..400).map(|_| rng.next() as u8));
        let p = test_file("garbage.dcm", &g);
        assert!(load(&p, &LoadOptions::default()).is_err());
        // Not DICOM at all, named explicitly.
        let p = test_file("fake.dcm", &[0u8; 300]);
        assert!(err_of(&p).contains("DICM"), "{}", err_of(&p));
    }

    /// A length field that lies (4 GB of pixel data in a small file) is caught by the scanner.
    #[test]
    fn lying_length_is_refused_before_allocation() {
        let d = fresh_dir("lie");
        let f = d.join("a.dcm");
        write(&f, &slice(0, AXIAL, [0.0; 3], 1.0, u16s));
        let mut b = std::fs::read(&f).unwrap();
        // Explicit VR LE: (7FE0,0010) OW 00 00 len32.
        let at = b
            .windows(6)
            .rposition(|w| w == [0xE0, 0x7F, 0x10, 0x00, b'O', b'W'])
            .unwrap();
        b[at + 8..at + 12].copy_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
        std::fs::write(&f, &b).unwrap();
        let e = err_of(&d);
        assert!(e.contains("claims 4294967280 bytes"), "{e}");
    }

    /// A lying length before the pixel data, in one file of a series: the series scan reads
    /// that file's SeriesInstanceUID through the scanner too (dicom-object alone had
    /// allocated the 4 GB claimed), and the load ends with the scanner's error.
    #[test]
    fn a_lying_length_in_one_file_of_a_series_is_refused_by_the_scanner() {
        let d = fresh_dir("lie-series");
        for z in 0..3 {
            write(
                &d.join(format!("s{z}.dcm")),
                &slice(z, AXIAL, [0.0; 3], 1.0, u16s),
            );
        }
        let f = d.join("s1.dcm");
        let mut b = std::fs::read(&f).unwrap();
        // Modality, (0008,0060) CS, re-declared as UN with a 32-bit length of 4 GB.
        let at = b
            .windows(6)
            .position(|w| w == [0x08, 0x00, 0x60, 0x00, b'C', b'S'])
            .unwrap();
        b.splice(at + 4..at + 8, [b'U', b'N', 0, 0, 0xF0, 0xFF, 0xFF, 0xFF]);
        std::fs::write(&f, &b).unwrap();
        assert_eq!(series_of(&f), None);
        let e = err_of(&d);
        assert!(
            e.contains("s1.dcm") && e.contains("claims 4294967280 bytes"),
            "{e}"
        );
    }

    fn one_file() -> Vec<u8> {
        let d = fresh_dir("fuzzsrc");
        let f = d.join("a.dcm");
        let mut s = slice(
            1,
            [1.0, 0.0, 0.0, 0.0, 0.8, 0.6],
            [1.0, 2.0, 3.0],
            1.0,
            u16s,
        );
        s.slope = Some(2.0);
        s.intercept = Some(-5.0);
        write(&f, &s);
        std::fs::read(&f).unwrap()
    }

    #[test]
    fn fuzz_whole_file() {
        let v = one_file();
        assert!(load(&test_file("ok.dcm", &v), &LoadOptions::default()).is_ok());
        fuzz("s.dcm", &v, 200, 0xD1C0, &[]);
    }

    #[test]
    fn fuzz_header_bytes() {
        // Mutations confined to the meta group and data set header (before the pixels).
        let v = one_file();
        let hdr = v.len() - W * H * 2;
        let mut rng = Rng(0xBEEF);
        let p = test_file("h.dcm", &v);
        let opts = LoadOptions {
            max_bytes: Some(64 << 20),
            ..Default::default()
        };
        for case in 0..200 {
            let mut m = v.clone();
            for _ in 0..1 + rng.below(3) {
                let at = 128 + rng.below(hdr - 128);
                match rng.below(4) {
                    0 => m[at] = rng.next() as u8,
                    1 => m[at] ^= 1 << rng.below(8),
                    2 => m[at] = 0xFF,
                    _ => m[at] = b"0123456789.-\\ "[rng.below(14)],
                }
            }
            std::fs::write(&p, &m).unwrap();
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                let _ = load(&p, &opts);
                let _ = info(&p, &opts);
            }));
            assert!(r.is_ok(), "case {case} panicked; input at {}", p.display());
        }
    }

    /// The same file with its data set deflated (Deflated Explicit VR Little Endian): the
    /// meta group's TransferSyntaxUID and group length rewritten, the rest one raw deflate
    /// stream, as PS3.5 A.5 says.
    fn to_deflated(b: &[u8]) -> Vec<u8> {
        use std::io::Write;
        let meta_end = scan(b).unwrap().meta_end;
        let mut meta = b[..meta_end].to_vec();
        let old = b"1.2.840.10008.1.2.1\0";
        let at = meta.windows(old.len()).position(|w| w == old).unwrap();
        assert_eq!(u16::from_le_bytes([meta[at - 2], meta[at - 1]]), 20);
        meta[at - 2..at].copy_from_slice(&22u16.to_le_bytes());
        meta.splice(at..at + 20, TS_DEFLATED.bytes());
        // (0002,0000) UL group length: its value at byte 140.
        assert_eq!(&meta[132..138], &[2, 0, 0, 0, b'U', b'L']);
        let gl = u32::from_le_bytes(meta[140..144].try_into().unwrap()) + 2;
        meta[140..144].copy_from_slice(&gl.to_le_bytes());
        let mut e = flate2::write::DeflateEncoder::new(meta, flate2::Compression::new(6));
        e.write_all(&b[meta_end..]).unwrap();
        e.finish().unwrap()
    }

    #[test]
    fn deflated_series_reads_as_its_explicit_twin() {
        let slices: Vec<Sl> = (0..N)
            .map(|z| {
                let mut s = slice(z, AXIAL, [-5.0, 3.0, 10.0], 2.5, u16s);
                s.intercept = Some(-1024.0);
                s
            })
            .collect();
        let plain = write_series("deflate-plain", &slices);
        let defl = fresh_dir("deflate-z");
        for e in std::fs::read_dir(&plain).unwrap() {
            let p = e.unwrap().path();
            let b = to_deflated(&std::fs::read(&p).unwrap());
            std::fs::write(defl.join(p.file_name().unwrap()), b).unwrap();
        }
        let a = load(&plain, &LoadOptions::default()).unwrap();
        let b = load(&defl, &LoadOptions::default()).unwrap();
        assert_eq!(b.field.dims(), [W, H, N]);
        assert_eq!(a.field.voxels(), b.field.voxels());
        assert_eq!(as_i64(b.field.voxels()), expected(|v| v - 1024));
        assert_eq!(a.field.spacing(), b.field.spacing());
        assert_eq!(a.field.origin(), b.field.origin());
        assert_eq!(b.meta.rescale, a.meta.rescale);
        // Progress over a series: monotonic, to 1.
        let seen = std::sync::Mutex::new(Vec::new());
        let pr = |f: f32| seen.lock().unwrap().push(f);
        load(
            &defl,
            &LoadOptions {
                progress: Some(&pr),
                ..Default::default()
            },
        )
        .unwrap();
        let seen = seen.into_inner().unwrap();
        assert!(seen.len() >= 2 * N && seen.windows(2).all(|w| w[0] <= w[1]));
        assert_eq!(seen.last().copied(), Some(1.0));
    }

    #[test]
    fn damaged_deflated_data_sets_are_errors_naming_the_file() {
        let v = to_deflated(&one_file());
        let meta_end = scan(&v).unwrap().meta_end;
        assert!(load(&test_file("ok.dcm", &v), &LoadOptions::default()).is_ok());
        // Truncated anywhere in the stream (before its final block).
        for cut in [meta_end + 3, (meta_end + v.len()) / 2, v.len() - 2] {
            let p = test_file("cut.dcm", &v[..cut]);
            let e = load(&p, &LoadOptions::default()).unwrap_err().to_string();
            assert!(
                e.contains("cut.dcm") && e.contains("byte"),
                "cut {cut}: {e}"
            );
        }
        // Bytes appended after the final block.
        let mut m = v.clone();
        m.extend_from_slice(b"garbage!");
        let e = load(&test_file("tail.dcm", &m), &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("tail.dcm") && e.contains("after the end of the deflated"),
            "{e}"
        );
        // Damage in the middle: every byte of the stream in turn set to 0xFF. Raw deflate has
        // no checksum, so a flip that keeps the stream and the element structure valid could
        // go unseen; count those that load with changed voxels and show they are rare here.
        let good = load(&test_file("ok2.dcm", &v), &LoadOptions::default()).unwrap();
        let (mut errors, mut silent) = (0, 0);
        for at in meta_end..v.len() {
            let mut m = v.clone();
            if m[at] == 0xFF {
                continue;
            }
            m[at] = 0xFF;
            let p = test_file("mid.dcm", &m);
            match load(&p, &LoadOptions::default()) {
                Err(e) => {
                    let e = e.to_string();
                    assert!(e.contains("mid.dcm"), "{e}");
                    errors += 1;
                }
                Ok(l) if l.field.voxels() != good.field.voxels() => silent += 1,
                Ok(_) => {}
            }
        }
        let n = v.len() - meta_end;
        eprintln!("deflated DICOM: {errors} of {n} damaged bytes refused, {silent} changed voxels silently");
        assert!(errors * 10 >= n * 7, "{errors} of {n} refused");
    }

    #[test]
    fn deflated_slice_written_by_pydicom() {
        // tests/data/dicom_deflated_u16.dcm (tests/data/make_fixtures.py): pydicom 3, one CT
        // slice 8 × 6 u16, value 37·(8y + x) + 1000, intercept −1024, PixelSpacing 0.75 \ 0.5.
        let p = std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data"))
            .join("dicom_deflated_u16.dcm");
        let l = load(&p, &LoadOptions::default()).unwrap();
        assert_eq!(l.field.dims(), [8, 6, 1]);
        assert_eq!(l.field.spacing()[..2], [0.5, 0.75]);
        // ImagePositionPatient (−12.5, 30, 7.25), LPS, in RAS.
        assert_eq!(l.field.origin(), [12.5, -30.0, 7.25]);
        let want: Vec<i64> = (0..48).map(|i| 37 * i + 1000 - 1024).collect();
        assert_eq!(as_i64(l.field.voxels()), want);
        let b = std::fs::read(&p).unwrap();
        let meta_end = scan(&b).unwrap().meta_end;
        let mut m = b.clone();
        m[(meta_end + b.len()) / 2] ^= 0x55;
        let e = load(&test_file("pyd.dcm", &m), &LoadOptions::default());
        if let Err(e) = e {
            assert!(e.to_string().contains("pyd.dcm"), "{e}");
        } else {
            panic!("a damaged deflate stream loaded");
        }
    }
}
