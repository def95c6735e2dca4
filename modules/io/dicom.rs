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
//!   errors); origin = the first sorted slice's position. World coordinates are DICOM's
//!   patient LPS, kept as they are (named in `orientation`).
//! - Values: RescaleSlope/Intercept applied. Slope 1 with an integer intercept keeps 16-bit
//!   integers when the rescaled range fits (CT: uint16 + −1024 → int16); otherwise f32.
//!   8/16-bit signed or unsigned samples; 32-bit ones become f32. SamplesPerPixel must be 1.
//! - Unsupported, with a clear error: compressed transfer syntaxes, deflated data sets,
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
             Explicit VR Little Endian, Explicit VR Big Endian) is read; decompress the series \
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
fn header(
    b: &[u8],
    pos: usize,
    explicit: bool,
    big: bool,
) -> Result<(Tag, Option<[u8; 2]>, Option<usize>, usize), (usize, String)> {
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

/// Walks the meta group and the data set of a file with the DICM magic.
fn scan(b: &[u8]) -> Result<Scan, (usize, String)> {
    let mut pos = 132;
    let mut ts = None;
    while rd16(b, pos, false) == Some(0x0002) {
        let (tag, _, len, hdr) = header(b, pos, true, false)?;
        let len = len.ok_or((pos, "undefined length in the file meta group".to_string()))?;
        fits(b, tag, pos + hdr, len)?;
        if tag == tags::TRANSFER_SYNTAX_UID {
            let s = String::from_utf8_lossy(&b[pos + hdr..pos + hdr + len]);
            ts = Some(s.trim_matches(|c: char| c == '\0' || c.is_whitespace()).to_string());
        }
        pos += hdr + len;
    }
    let ts = ts.ok_or((
        pos,
        "the file meta group has no TransferSyntaxUID (0002,0010)".to_string(),
    ))?;
    let mut out = Scan {
        ts,
        pixel: None,
        float_pixels: false,
    };
    let (explicit, big) = match out.ts.as_str() {
        TS_IMPLICIT_LE => (false, false),
        TS_EXPLICIT_BE => (true, true),
        TS_DEFLATED => return Ok(out),
        _ => (true, false),
    };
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
                _ => {
                    return Err((
                        pos,
                        format!("unexpected delimiter (FFFE,{:04X})", tag.1),
                    ))
                }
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
    Ok(out)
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
    signed: bool,
    slope: f64,
    intercept: f64,
    thickness: Option<f64>,
    between: Option<f64>,
    photometric: String,
    big: bool,
    pixel_offset: usize,
    pixel_len: usize,
}

enum Read {
    NotDicom,
    NoPixels(String),
    Slice(Box<Slice>),
}

type Obj = dicom_object::DefaultDicomObject;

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

fn read_slice(file: &Path) -> Result<Read, IoError> {
    let b = common::map_file(file)?;
    if !has_magic(&b) {
        return Ok(Read::NotDicom);
    }
    let sc = scan(&b).map_err(|(at, m)| IoError::data(file, at as u64, m))?;
    match sc.ts.as_str() {
        TS_IMPLICIT_LE | TS_EXPLICIT_LE | TS_EXPLICIT_BE => {}
        other => {
            // Not a native transfer syntax: say so only when there is an image to read.
            if sc.pixel.is_none() && other != TS_DEFLATED {
                return Ok(Read::NoPixels("no pixel data".into()));
            }
            return Err(unsupported_ts(file, other));
        }
    }
    let obj = dicom_object::OpenFileOptions::new()
        .read_preamble(dicom_object::file::ReadPreamble::Never)
        .read_until(tags::PIXEL_DATA)
        .from_reader(&b[128..])
        .map_err(|e| IoError::data(file, 128, format!("not a readable DICOM file: {e}")))?;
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
            let what = match get_str(&obj, tags::SOP_CLASS_UID).as_deref() {
                Some("1.2.840.10008.1.3.10") => "a DICOMDIR".to_string(),
                Some(c) => format!("no pixel data (SOP class {c})"),
                None => "no pixel data".to_string(),
            };
            return Ok(Read::NoPixels(what));
        }
    };
    let need_int = |t: Tag, what: &str| -> Result<i64, IoError> {
        get_int(&obj, t).ok_or_else(|| {
            IoError::invalid(
                file,
                format!("missing or unreadable {what} ({:04X},{:04X})", t.0, t.1),
            )
        })
    };
    let rows = need_int(tags::ROWS, "Rows")?;
    let cols = need_int(tags::COLUMNS, "Columns")?;
    let bits = need_int(tags::BITS_ALLOCATED, "BitsAllocated")?;
    let spp = get_int(&obj, tags::SAMPLES_PER_PIXEL).unwrap_or(1);
    let pixrep = get_int(&obj, tags::PIXEL_REPRESENTATION).unwrap_or(0);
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
                get_str(&obj, tags::PHOTOMETRIC_INTERPRETATION).unwrap_or_default()
            ),
        ));
    }
    if !matches!(bits, 8 | 16 | 32) {
        return Err(IoError::unsupported(
            file,
            format!("BitsAllocated = {bits} (8, 16 and 32 are read)"),
        ));
    }
    if let Some(n) = get_int(&obj, tags::NUMBER_OF_FRAMES) {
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
    let bits_stored = get_int(&obj, tags::BITS_STORED)
        .filter(|&s| (1..=bits).contains(&s))
        .unwrap_or(bits) as u16;
    let finite = |v: Vec<f64>| v.iter().all(|x| x.is_finite()).then_some(v);
    let spacing = get_f64s(&obj, tags::PIXEL_SPACING)
        .or_else(|| get_f64s(&obj, tags::IMAGER_PIXEL_SPACING))
        .and_then(finite)
        .filter(|v| v.len() >= 2)
        .map(|v| [v[0], v[1]]);
    let iop = get_f64s(&obj, tags::IMAGE_ORIENTATION_PATIENT)
        .and_then(finite)
        .filter(|v| v.len() >= 6)
        .map(|v| [v[0], v[1], v[2], v[3], v[4], v[5]]);
    let ipp = get_f64s(&obj, tags::IMAGE_POSITION_PATIENT)
        .and_then(finite)
        .filter(|v| v.len() >= 3)
        .map(|v| [v[0], v[1], v[2]]);
    let slope = get_f64(&obj, tags::RESCALE_SLOPE).unwrap_or(1.0);
    let intercept = get_f64(&obj, tags::RESCALE_INTERCEPT).unwrap_or(0.0);
    if !(slope.is_finite() && intercept.is_finite() && slope != 0.0) {
        return Err(IoError::invalid(
            file,
            format!("RescaleSlope {slope} / RescaleIntercept {intercept}: must be finite, slope ≠ 0"),
        ));
    }
    let name = file
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok(Read::Slice(Box::new(Slice {
        file: file.to_path_buf(),
        name,
        series: get_str(&obj, tags::SERIES_INSTANCE_UID).unwrap_or_default(),
        series_desc: get_str(&obj, tags::SERIES_DESCRIPTION).unwrap_or_default(),
        sop: get_str(&obj, tags::SOP_INSTANCE_UID).unwrap_or_default(),
        rows,
        cols,
        spacing,
        iop,
        ipp,
        instance: get_int(&obj, tags::INSTANCE_NUMBER),
        bits: bits as u16,
        bits_stored,
        signed: pixrep == 1,
        slope,
        intercept,
        thickness: get_f64(&obj, tags::SLICE_THICKNESS).filter(|t| t.is_finite() && *t > 0.0),
        between: get_f64(&obj, tags::SPACING_BETWEEN_SLICES)
            .filter(|t| t.is_finite() && *t > 0.0),
        photometric: get_str(&obj, tags::PHOTOMETRIC_INTERPRETATION).unwrap_or_default(),
        big: sc.ts == TS_EXPLICIT_BE,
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
    let b = common::map_file(&s.file)?;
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
    let mut slices: Vec<Slice> = Vec::new();
    for (k, f) in files.iter().enumerate() {
        if k % 16 == 0 {
            check_cancel(path, opts)?;
        }
        let name = f
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        match read_slice(f) {
            Ok(Read::Slice(s)) => slices.push(*s),
            Ok(Read::NotDicom) => not_dicom.push(name),
            Ok(Read::NoPixels(why)) => no_pixels.push(format!("{name} ({why})")),
            Err(e) => return Err(e),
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
        return Err(IoError::invalid(
            &folder,
            format!(
                "no DICOM image files in this folder ({} file(s) looked at)",
                files.len()
            ),
        ));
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
            if u.is_empty() { "(no SeriesInstanceUID)" } else { u },
            if desc.is_empty() {
                String::new()
            } else {
                format!(" \"{desc}\"")
            },
            v.len()
        )
    };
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
            a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol * (1.0 + x.abs()))
        };
        match (s.spacing, first.spacing) {
            (Some(a), Some(b)) if close(&a, &b, 1e-4) => {}
            (None, None) => {}
            (a, b) => {
                return Err(IoError::invalid(
                    &s.file,
                    format!(
                        "PixelSpacing {a:?}, but the series' file {} has {b:?}",
                        first.name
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
                        "ImageOrientationPatient {a:?}, but the series' file {} has {b:?} \
                         (several stacks in one series?)",
                        first.name
                    ),
                ))
            }
        }
    }
    let n = series.len();

    // Orientation.
    let (row, col, normal, orientation) = match first.iop {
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
            let tol = (1e-2 * mean).max(1e-4);
            for k in 0..n - 1 {
                let gap = pos[k + 1] - pos[k];
                if gap <= 1e-4 {
                    return Err(IoError::invalid(
                        &series[k + 1].file,
                        format!(
                            "at the same slice position ({:.4} mm along the normal) as {}: \
                             duplicate slices, or several volumes (time points, echoes) in one \
                             series; load the files of one volume from a folder of their own",
                            pos[k],
                            series[k].name
                        ),
                    ));
                }
                if (gap - mean).abs() > tol {
                    return Err(IoError::invalid(
                        &folder,
                        format!(
                            "non-uniform slice spacing: {} ({:.4} mm) → {} ({:.4} mm) is a gap of \
                             {:.4} mm, but the series averages {:.4} mm over {n} slices \
                             (a missing slice?)",
                            series[k].name,
                            pos[k],
                            series[k + 1].name,
                            pos[k + 1],
                            gap,
                            mean
                        ),
                    ));
                }
            }
            dz = Some(mean);
            // In-plane drift of the positions (gantry tilt): not representable by the grid.
            let p0 = series[0].ipp.unwrap_or([0.0; 3]);
            let drift = series
                .iter()
                .filter_map(|s| s.ipp)
                .map(|p| {
                    let v = [p[0] - p0[0], p[1] - p0[1], p[2] - p0[2]];
                    dot(v, row).abs().max(dot(v, col).abs())
                })
                .fold(0.0f64, f64::max);
            if drift > 1e-2 * mean.max(1e-3) + 1e-3 {
                notes.push(format!(
                    "slice positions shift up to {drift:.3} mm within the image plane \
                     (gantry tilt?): the grid is not sheared, so positions away from the first \
                     slice are off by up to that much"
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
        [row[0], col[0], normal[0]],
        [row[1], col[1], normal[1]],
        [row[2], col[2], normal[2]],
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
            for_each_sample(&b[s.pixel_offset..s.pixel_offset + fb], disk, s.big, |x| {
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
        notes.push("MONOCHROME1: low values are meant to display bright; values kept as stored".into());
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
    let (smin, smax) = if first.signed {
        (-(1i64 << (first.bits_stored - 1)), (1i64 << (first.bits_stored - 1)) - 1)
    } else {
        (0, (1i64 << first.bits_stored) - 1)
    };
    let mut outside = 0u64;
    let mut inexact = 0u64;
    for (k, s) in series.iter().enumerate() {
        check_cancel(path, opts)?;
        let b = pixels(s)?;
        let buf = &b[s.pixel_offset..s.pixel_offset + fb];
        let mut watch = |x: i64| {
            if x < smin || x > smax {
                outside += 1;
            }
        };
        match &mut out {
            Voxels::U8(v) => for_each_sample(buf, disk, s.big, |x| {
                watch(x);
                v.push((x + shift) as u8)
            }),
            Voxels::U16(v) => for_each_sample(buf, disk, s.big, |x| {
                watch(x);
                v.push((x + shift) as u16)
            }),
            Voxels::I16(v) => for_each_sample(buf, disk, s.big, |x| {
                watch(x);
                v.push((x + shift) as i16)
            }),
            Voxels::F32(v) => {
                let (sl, ic) = if same_rescale {
                    rescale.unwrap_or((1.0, 0.0))
                } else {
                    (s.slope, s.intercept)
                };
                for_each_sample(buf, disk, s.big, |x| {
                    watch(x);
                    let y = x as f64 * sl + ic;
                    let z = y as f32;
                    if f64::from(z) != y {
                        inexact += 1;
                    }
                    v.push(z)
                })
            }
        }
        if let Some(pr) = opts.progress {
            pr((k + 1) as f32 / n as f32);
        }
    }
    if outside > 0 {
        notes.push(format!(
            "{outside} sample(s) lie outside the {}-bit range of BitsStored; kept as stored",
            first.bits_stored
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
    Ok(Parsed {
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
    })
}
