//! Shared machinery of the readers: on-disk sample types and byte order, the file bytes
//! (memory-mapped), the payload (where the samples are and how they are encoded) and the one
//! decoder every format goes through.
//!
//! The decoder is where the robustness rules live, so each reader only has to parse its
//! header: sizes are computed with checked arithmetic, the claimed data size is compared with
//! what the file can hold *before* anything is allocated (for compressed data: with the
//! 1032:1 bound of deflate), compressed streams are inflated in 1 MiB chunks straight into the
//! output vector (never more than the claimed size), and the decoded frame is checked against
//! a memory cap. Samples are converted once, from the mapped file or the inflater's chunk into
//! the field's storage type; there is no intermediate full copy.

use super::error::IoError;
use super::formats::{Format, LoadOptions};
use crate::data::{VoxelType, Voxels};
use std::io::Read;
use std::ops::Deref;
use std::path::{Path, PathBuf};

/// A sample type as stored in a file. In params (`raw.voxel_type`) the canonical spelling is
/// the variant's, `U8` … `F64`, as `voxflow modules` and the errors print it and as every
/// other enum of a project is written; the lower-case `u8` … `f64` that earlier versions
/// wrote are accepted too.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum DiskType {
    #[serde(alias = "i8")]
    I8,
    #[serde(alias = "u8")]
    U8,
    #[serde(alias = "i16")]
    I16,
    #[serde(alias = "u16")]
    U16,
    #[serde(alias = "i32")]
    I32,
    #[serde(alias = "u32")]
    U32,
    #[serde(alias = "i64")]
    I64,
    #[serde(alias = "u64")]
    U64,
    #[serde(alias = "f32")]
    F32,
    #[serde(alias = "f64")]
    F64,
}

impl DiskType {
    /// Bytes per sample.
    pub fn size(self) -> usize {
        match self {
            DiskType::I8 | DiskType::U8 => 1,
            DiskType::I16 | DiskType::U16 => 2,
            DiskType::I32 | DiskType::U32 | DiskType::F32 => 4,
            DiskType::I64 | DiskType::U64 | DiskType::F64 => 8,
        }
    }
    /// numpy-style name (`uint8`, `int16`, `float32` …), as nibabel and `voxflow info` print.
    pub fn name(self) -> &'static str {
        match self {
            DiskType::I8 => "int8",
            DiskType::U8 => "uint8",
            DiskType::I16 => "int16",
            DiskType::U16 => "uint16",
            DiskType::I32 => "int32",
            DiskType::U32 => "uint32",
            DiskType::I64 => "int64",
            DiskType::U64 => "uint64",
            DiskType::F32 => "float32",
            DiskType::F64 => "float64",
        }
    }
    pub fn is_float(self) -> bool {
        matches!(self, DiskType::F32 | DiskType::F64)
    }
    /// The in-memory type a sample of this type is kept in (see [`target_type`]).
    pub fn voxel_type(self) -> VoxelType {
        match self {
            DiskType::U8 => VoxelType::U8,
            DiskType::I8 | DiskType::I16 => VoxelType::I16,
            DiskType::U16 => VoxelType::U16,
            _ => VoxelType::F32,
        }
    }
    /// The disk type that stores a voxel type without conversion.
    pub fn of_voxel(t: VoxelType) -> DiskType {
        match t {
            VoxelType::U8 => DiskType::U8,
            VoxelType::U16 => DiskType::U16,
            VoxelType::I16 => DiskType::I16,
            VoxelType::F32 => DiskType::F32,
        }
    }
}

/// Byte order of multi-byte samples (params: `Little` | `Big`; `little` / `big` accepted).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum ByteOrder {
    #[serde(alias = "little")]
    Little,
    #[serde(alias = "big")]
    Big,
}

impl ByteOrder {
    pub fn name(self) -> &'static str {
        match self {
            ByteOrder::Little => "little-endian",
            ByteOrder::Big => "big-endian",
        }
    }
}

/// The in-memory type for samples of `disk`, with a rescale `(slope, intercept)` forcing f32.
/// i8 widens to i16 (exact); 32/64-bit integers and f64 go to f32 (noted when inexact).
pub fn target_type(disk: DiskType, rescale: Option<(f64, f64)>) -> VoxelType {
    if rescale.is_some() {
        VoxelType::F32
    } else {
        disk.voxel_type()
    }
}

/// The bytes of a file: memory-mapped (large data without a copy) or owned (small, decoded).
pub(crate) enum Bytes {
    Mapped(memmap2::Mmap),
    Owned(Vec<u8>),
}

impl Deref for Bytes {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match self {
            Bytes::Mapped(m) => m,
            Bytes::Owned(v) => v,
        }
    }
}

/// Maps a file read-only. An empty file gives an empty buffer (mapping zero bytes fails).
pub(crate) fn map_file(path: &Path) -> Result<Bytes, IoError> {
    // Before opening: opening a named pipe waits for a writer (a FIFO had hung every command),
    // and a pipe's size of 0 had made `/dev/stdin` an empty file "unknown by content".
    let meta = std::fs::metadata(path).map_err(|e| IoError::os(path, e))?;
    if !meta.is_file() {
        return Err(IoError::invalid(path, not_regular(&meta)));
    }
    let file = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
    let len = file.metadata().map_err(|e| IoError::os(path, e))?.len();
    if len == 0 {
        return Ok(Bytes::Owned(Vec::new()));
    }
    // SAFETY: the map is read-only and private to this load; a file truncated by another
    // process while we read it is the one hazard of mmap, as in every mmap-based reader.
    match unsafe { memmap2::Mmap::map(&file) } {
        Ok(m) => Ok(Bytes::Mapped(m)),
        Err(_) => {
            // Some file systems cannot map; fall back to reading.
            let v = std::fs::read(path).map_err(|e| IoError::os(path, e))?;
            Ok(Bytes::Owned(v))
        }
    }
}

/// Why a path that is not a regular file cannot be read as a volume.
pub(crate) fn not_regular(meta: &std::fs::Metadata) -> String {
    let ft = meta.file_type();
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if ft.is_fifo() || ft.is_socket() {
            return "not a regular file but a pipe or socket: voxflow reads a volume from a file \
                    (save the stream to one first)"
                .into();
        }
        if ft.is_char_device() || ft.is_block_device() {
            return "not a regular file but a device".into();
        }
    }
    if ft.is_dir() {
        return "a folder, not a file".into();
    }
    "not a regular file".into()
}

/// How the samples of a payload are encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Encoding {
    Raw,
    /// gzip (or a zlib stream: recognised by its first bytes, as MetaIO and teem accept both).
    Gzip,
    Zlib,
}

/// Where the samples are: `bytes[offset..]`, encoded, then `skip` decoded bytes to skip.
pub(crate) struct Payload {
    pub bytes: Bytes,
    pub offset: usize,
    pub encoding: Encoding,
    pub skip: u64,
    /// Order of the samples in the payload (may differ from the file's, e.g. text decoded to
    /// little-endian bytes).
    pub order: ByteOrder,
    /// The file the payload comes from (a detached data file for .nhdr / .mhd).
    pub file: PathBuf,
}

/// What a reader found in a header: geometry, sample type and the payload.
pub(crate) struct Parsed {
    pub format: Format,
    pub dims: [usize; 3],
    pub frames: usize,
    pub disk: DiskType,
    /// Byte order as the file states it (`None` for 1-byte samples and text).
    pub byte_order: Option<ByteOrder>,
    pub spacing: [f64; 3],
    pub origin: [f64; 3],
    pub direction: [[f64; 3]; 3],
    /// What the orientation came from (e.g. `NIfTI sform (scanner)`, `NRRD space: RAS`).
    pub orientation: String,
    /// `value = slope · stored + intercept`, when not the identity.
    pub rescale: Option<(f64, f64)>,
    pub payload: Payload,
    /// Voxels the reader already decoded (DICOM: one volume assembled from many files); the
    /// payload is then empty and [`frames`] hands these over instead of decoding.
    pub decoded: Option<Voxels>,
    /// Unit of spacing and origin as the file names it (`mm`, `µm` …), `None` when unstated.
    pub unit: Option<String>,
    /// The frame the orientation refers to, where the file names one (NIfTI's sform/qform
    /// code, DICOM: scanner), kept so that a NIfTI written from the field says the same.
    pub space: Option<crate::data::WorldSpace>,
    pub notes: Vec<String>,
}

impl Parsed {
    /// Takes world coordinates from an anatomical space whose axes point along `signs` times
    /// RAS's (LPS: `[-1, -1, 1]`) to voxflow's world frame, RAS+ (NIfTI's), so that volumes
    /// from DICOM, MetaImage or an LPS NRRD lie where a NIfTI of the same anatomy does (and a
    /// NIfTI written from them says the truth); `orientation` says so.
    pub fn convert_to_ras(&mut self, signs: [f64; 3], from: &str) {
        self.convert_frame(signs, from, "RAS")
    }

    /// Negates the world axes where `signs` is −1 (origin and direction rows), saying so in
    /// `orientation` (`from` → `to`).
    pub fn convert_frame(&mut self, signs: [f64; 3], from: &str, to: &str) {
        if signs == [1.0; 3] {
            return;
        }
        for (r, s) in signs.iter().enumerate() {
            self.origin[r] *= s;
            for a in 0..3 {
                // (+0.0 for a zero: −0.0 would print as "-0".)
                self.direction[r][a] = self.direction[r][a] * s + 0.0;
            }
        }
        self.origin = self.origin.map(|v| v + 0.0);
        let axes: Vec<&str> = ["x", "y", "z"]
            .iter()
            .zip(signs)
            .filter(|(_, s)| *s < 0.0)
            .map(|(a, _)| *a)
            .collect();
        self.orientation = format!(
            "{}; from {from} to {to} ({} negated)",
            self.orientation,
            axes.join(", ")
        );
    }

    pub fn dims4(&self) -> Vec<usize> {
        let mut d = self.dims.to_vec();
        if self.frames > 1 {
            d.push(self.frames);
        }
        d
    }
}

/// Default memory cap: the machine's physical memory (Linux), else 16 GiB.
pub(crate) fn memory_cap(opts: &LoadOptions) -> u64 {
    if let Some(c) = opts.max_bytes {
        return c;
    }
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            let line = s.lines().find(|l| l.starts_with("MemTotal:"))?.to_owned();
            let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
            kb.checked_mul(1024)
        })
        .unwrap_or(16 << 30)
}

/// Deflate never expands more than 1032:1; a claim beyond that is a lie.
pub(crate) const MAX_INFLATE_RATIO: u64 = 1032;
const CHUNK: usize = 1 << 20;

/// Why a compressed stream was refused: where (byte offset in the compressed bytes) and what.
#[derive(Debug)]
pub(crate) struct InflateError {
    pub offset: u64,
    pub msg: String,
}

impl std::fmt::Display for InflateError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.msg)
    }
}

impl std::error::Error for InflateError {}

/// A gzip (RFC 1952, any number of members) or zlib (RFC 1950) stream that is verified to
/// its end: `read` returns 0 only after the last member's trailer has been checked (gzip:
/// CRC-32 and ISIZE; zlib: Adler-32, both computed here over the inflated bytes). A
/// stream that ends before its trailer, corrupt deflate data or a checksum mismatch is an
/// error ([`InflateError`] inside the `io::Error`), never an early end.
///
/// flate2's own readers verify the trailer only when the caller reads to the end, and a
/// truncated zlib stream reads as a clean end; a reader that stops once it has the bytes the
/// header claims never sees either. So the decoder parses the wrappers itself and drives a
/// raw-deflate `flate2::Decompress`, which also lets errors name the check that failed.
pub(crate) struct Inflater<'a> {
    src: &'a [u8],
    pos: usize,
    gzip: bool,
    /// A bare RFC 1951 stream (DICOM's deflated data sets): no wrapper, no checksum; it must
    /// still decode without error to its final block.
    raw: bool,
    dec: flate2::Decompress,
    crc: flate2::Crc,
    adler: adler2::Adler32,
    member_start: usize,
    members: usize,
    done: bool,
    /// Bytes after the end of the last stream (ignored; the caller may note them).
    pub trailing: usize,
}

fn ierr(offset: usize, msg: impl Into<String>) -> InflateError {
    InflateError {
        offset: offset as u64,
        msg: msg.into(),
    }
}

/// Parses a gzip member header at `at`; returns where its deflate data starts.
fn gzip_header(src: &[u8], at: usize) -> Result<usize, InflateError> {
    let short = |p: usize| ierr(p, "gzip header is truncated");
    let h = src.get(at..at + 10).ok_or_else(|| short(at))?;
    if h[0] != 0x1f || h[1] != 0x8b {
        return Err(ierr(at, "not a gzip member (expected 1f 8b)"));
    }
    if h[2] != 8 {
        return Err(ierr(
            at + 2,
            format!("gzip compression method {} is not deflate (8)", h[2]),
        ));
    }
    let flg = h[3];
    if flg & 0xe0 != 0 {
        return Err(ierr(
            at + 3,
            format!("gzip flags {flg:#04x} set reserved bits"),
        ));
    }
    let mut p = at + 10;
    if flg & 4 != 0 {
        let x = src.get(p..p + 2).ok_or_else(|| short(p))?;
        let xlen = usize::from(u16::from_le_bytes([x[0], x[1]]));
        p = p
            .checked_add(2 + xlen)
            .filter(|&e| e <= src.len())
            .ok_or_else(|| short(p))?;
    }
    for bit in [8u8, 16] {
        if flg & bit != 0 {
            let z = src
                .get(p..)
                .and_then(|s| s.iter().position(|&c| c == 0))
                .ok_or_else(|| short(p))?;
            p += z + 1;
        }
    }
    if flg & 2 != 0 {
        let x = src.get(p..p + 2).ok_or_else(|| short(p))?;
        let want = u16::from_le_bytes([x[0], x[1]]);
        let mut c = flate2::Crc::new();
        c.update(&src[at..p]);
        if (c.sum() & 0xffff) as u16 != want {
            return Err(ierr(p, "gzip header CRC-16 mismatch"));
        }
        p += 2;
    }
    Ok(p)
}

/// Whether `src` starts with a zlib header (CM 8, FCHECK).
pub(crate) fn is_zlib(src: &[u8]) -> bool {
    src.len() >= 2 && (src[0] & 0x0f) == 8 && (u16::from(src[0]) << 8 | u16::from(src[1])) % 31 == 0
}

impl<'a> Inflater<'a> {
    /// A verified decoder for `src`, which must start with a gzip or zlib header.
    pub fn new(src: &'a [u8]) -> Result<Self, InflateError> {
        let gzip = src.len() >= 2 && src[0] == 0x1f && src[1] == 0x8b;
        let pos = if gzip {
            gzip_header(src, 0)?
        } else if is_zlib(src) {
            if src[1] & 0x20 != 0 {
                return Err(ierr(1, "zlib stream with a preset dictionary (FDICT)"));
            }
            2
        } else {
            return Err(ierr(
                0,
                format!(
                    "expected compressed data (gzip 1f 8b or a zlib header), found {}",
                    hex_preview(src)
                ),
            ));
        };
        Ok(Inflater {
            src,
            pos,
            gzip,
            raw: false,
            dec: flate2::Decompress::new(false),
            crc: flate2::Crc::new(),
            adler: adler2::Adler32::new(),
            member_start: 0,
            members: 1,
            done: false,
            trailing: 0,
        })
    }

    /// A decoder of a bare deflate stream (RFC 1951, no gzip/zlib wrapper). The format has
    /// no checksum: what is verified is that it decodes without error up to its final block.
    pub fn raw(src: &'a [u8]) -> Self {
        Inflater {
            src,
            pos: 0,
            gzip: false,
            raw: true,
            dec: flate2::Decompress::new(false),
            crc: flate2::Crc::new(),
            adler: adler2::Adler32::new(),
            member_start: 0,
            members: 1,
            done: false,
            trailing: 0,
        }
    }

    fn what(&self) -> &'static str {
        if self.gzip {
            "gzip"
        } else if self.raw {
            "deflate"
        } else {
            "zlib"
        }
    }

    fn trailer_name(&self) -> &'static str {
        if self.gzip {
            "CRC-32 trailer"
        } else if self.raw {
            "final block"
        } else {
            "Adler-32 trailer"
        }
    }

    /// The end of a deflate stream: check the trailer, go on to a following gzip member.
    fn finish_member(&mut self) -> Result<(), InflateError> {
        if self.raw {
            // Nothing to check after the final block.
        } else if self.gzip {
            let t = self.src.get(self.pos..self.pos + 8).ok_or_else(|| {
                ierr(
                    self.pos,
                    format!(
                        "gzip member {} ends here, before its 8-byte trailer (CRC-32, length): truncated",
                        self.members
                    ),
                )
            })?;
            let crc = u32::from_le_bytes([t[0], t[1], t[2], t[3]]);
            let isize = u32::from_le_bytes([t[4], t[5], t[6], t[7]]);
            if crc != self.crc.sum() {
                return Err(ierr(
                    self.pos,
                    format!(
                        "gzip CRC-32 mismatch in member {} (starting at byte {}): the trailer says {crc:08x}, the inflated data gives {:08x}: the compressed data is corrupt",
                        self.members,
                        self.member_start,
                        self.crc.sum()
                    ),
                ));
            }
            if isize != self.crc.amount() {
                return Err(ierr(
                    self.pos + 4,
                    format!(
                        "gzip length (ISIZE) mismatch in member {}: the trailer says {isize} bytes, the data inflates to {} (mod 2^32): the compressed data is corrupt",
                        self.members,
                        self.crc.amount()
                    ),
                ));
            }
            self.pos += 8;
            let rest = &self.src[self.pos..];
            if rest.len() >= 2 && rest[0] == 0x1f && rest[1] == 0x8b {
                self.member_start = self.pos;
                self.members += 1;
                self.pos = gzip_header(self.src, self.pos)?;
                self.dec.reset(false);
                self.crc.reset();
                return Ok(());
            }
        } else {
            let t = self.src.get(self.pos..self.pos + 4).ok_or_else(|| {
                ierr(
                    self.pos,
                    "zlib stream ends here, before its 4-byte Adler-32 trailer: truncated",
                )
            })?;
            let want = u32::from_be_bytes([t[0], t[1], t[2], t[3]]);
            let got = self.adler.checksum();
            if want != got {
                return Err(ierr(
                    self.pos,
                    format!(
                        "zlib Adler-32 mismatch: the trailer says {want:08x}, the inflated data gives {got:08x}: the compressed data is corrupt"
                    ),
                ));
            }
            self.pos += 4;
        }
        self.done = true;
        self.trailing = self.src.len() - self.pos;
        Ok(())
    }

    pub(crate) fn read_verified(&mut self, buf: &mut [u8]) -> Result<usize, InflateError> {
        loop {
            if self.done || buf.is_empty() {
                return Ok(0);
            }
            let (i0, o0) = (self.dec.total_in(), self.dec.total_out());
            let st = self
                .dec
                .decompress(&self.src[self.pos..], buf, flate2::FlushDecompress::None)
                .map_err(|e| {
                    ierr(
                        self.pos,
                        format!(
                            "{} data does not inflate (corrupt at or after this byte): {e}",
                            self.what()
                        ),
                    )
                })?;
            let used = (self.dec.total_in() - i0) as usize;
            let wrote = (self.dec.total_out() - o0) as usize;
            if self.gzip {
                self.crc.update(&buf[..wrote]);
            } else if !self.raw {
                self.adler.write_slice(&buf[..wrote]);
            }
            self.pos += used;
            if st == flate2::Status::StreamEnd {
                self.finish_member()?;
            } else if used == 0 && wrote == 0 {
                return Err(if self.pos >= self.src.len() {
                    ierr(
                        self.pos,
                        format!(
                            "the file ends inside the {} stream (before its {}): truncated, the data does not inflate to its end",
                            self.what(),
                            self.trailer_name()
                        ),
                    )
                } else {
                    ierr(self.pos, format!("{} data makes no progress", self.what()))
                });
            }
            if wrote > 0 {
                return Ok(wrote);
            }
        }
    }
}

impl Read for Inflater<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.read_verified(buf)
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e))
    }
}

/// The offset and message of an [`InflateError`] inside an `io::Error`.
fn inflate_detail(e: &std::io::Error) -> Option<(u64, String)> {
    e.get_ref()
        .and_then(|x| x.downcast_ref::<InflateError>())
        .map(|x| (x.offset, x.msg.clone()))
}

/// Raw bytes or a verified compressed stream.
enum Stream<'a> {
    Raw(&'a [u8]),
    Z(Inflater<'a>),
}

impl Read for Stream<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self {
            Stream::Raw(r) => r.read(buf),
            Stream::Z(z) => z.read(buf),
        }
    }
}

/// Counters of samples that a conversion to f32 could not keep exactly.
#[derive(Default)]
struct Loss {
    inexact: u64,
    /// Finite values beyond f32's range, which became ±Inf.
    overflow: u64,
}

/// Frames `first..first + n` of a parsed file: the reader's decoded voxels (taken from `p`),
/// else [`decode_frames`].
pub(crate) fn frames(
    path: &Path,
    p: &mut Parsed,
    first: usize,
    n: usize,
    opts: &LoadOptions,
    notes: &mut Vec<String>,
    mut each: impl FnMut(&Parsed, usize, Voxels) -> Result<(), IoError>,
) -> Result<(), IoError> {
    match p.decoded.take() {
        Some(v) => {
            check_frames(path, first, n, p.frames)?;
            each(p, first, v)
        }
        None => {
            let p: &Parsed = p;
            decode_frames(path, p, first, n, opts, notes, |f, v| each(p, f, v))
        }
    }
}

/// Checks that frames `first..first + n` exist (without overflowing on a huge `first`, which
/// comes straight from the `frame` param of a project).
fn check_frames(path: &Path, first: usize, n: usize, frames: usize) -> Result<(), IoError> {
    if first.checked_add(n).is_none_or(|end| end > frames) {
        return Err(IoError::invalid(
            path,
            format!(
                "frame {} requested but the file has {frames} frame(s)",
                first.saturating_add(n.max(1) - 1)
            ),
        ));
    }
    Ok(())
}

/// The sizes a payload's frames take, from a header checked against the file it names.
pub(crate) struct PayloadPlan {
    /// Voxels in one frame.
    count: usize,
    /// Bytes of one frame as stored.
    frame_bytes: usize,
    /// Decoded bytes the payload must hold: the skip, then every frame.
    total: u64,
    target: VoxelType,
}

/// Checks what a header claims against the file before anything is decoded or allocated:
/// frames `first..first + n` exist, the sizes do not overflow, the voxels fit the memory cap,
/// the data starts within the file, raw data is all there, compressed data could inflate to
/// it. `voxflow check` runs it on the header alone, `decode_frames` before decoding.
pub(crate) fn plan_payload(
    path: &Path,
    p: &Parsed,
    first: usize,
    n: usize,
    opts: &LoadOptions,
) -> Result<PayloadPlan, IoError> {
    let pl = &p.payload;
    let file = pl.file.as_path();
    let lie = |msg: String| IoError::invalid(path, msg);
    if p.dims.contains(&0) || p.frames == 0 {
        return Err(lie(format!(
            "dims {:?} × {} frames: every size must be ≥ 1",
            p.dims, p.frames
        )));
    }
    check_frames(path, first, n, p.frames)?;
    let count = crate::data::checked_voxel_count(p.dims)
        .ok_or_else(|| lie(format!("dims {:?} overflow the address space", p.dims)))?;
    let es = p.disk.size();
    let frame_bytes = count
        .checked_mul(es)
        .ok_or_else(|| lie(format!("dims {:?} overflow the address space", p.dims)))?;
    let total = (frame_bytes as u64)
        .checked_mul(p.frames as u64)
        .and_then(|t| t.checked_add(pl.skip))
        .ok_or_else(|| lie(format!("dims {:?} × {} frames overflow", p.dims, p.frames)))?;
    let target = target_type(p.disk, p.rescale);
    let out_bytes = (count as u64).saturating_mul(target.size() as u64);
    let cap = memory_cap(opts);
    if out_bytes > cap {
        return Err(IoError::TooLarge {
            path: path.to_path_buf(),
            needed: out_bytes,
            cap,
        });
    }
    if pl.offset > pl.bytes.len() {
        return Err(IoError::data(
            file,
            pl.offset as u64,
            format!(
                "data should start at byte {} but the file has only {} bytes",
                pl.offset,
                pl.bytes.len()
            ),
        ));
    }
    let avail = (pl.bytes.len() - pl.offset) as u64;
    let expect_what = || {
        format!(
            "{} × {} frame(s) of {} ({} bytes)",
            dims_str(&p.dims),
            p.frames,
            p.disk.name(),
            total - pl.skip
        )
    };
    match pl.encoding {
        Encoding::Raw if avail < total => Err(IoError::data(
            file,
            pl.offset as u64,
            format!(
                "truncated: expected {} starting here, the file has only {} bytes left",
                expect_what(),
                avail
            ),
        )),
        Encoding::Gzip | Encoding::Zlib
            if total
                > avail
                    .saturating_mul(MAX_INFLATE_RATIO)
                    .saturating_add(1 << 16) =>
        {
            Err(IoError::data(
                file,
                pl.offset as u64,
                format!(
                    "the header claims {} but {} compressed bytes cannot inflate to that much",
                    expect_what(),
                    avail
                ),
            ))
        }
        _ => Ok(PayloadPlan {
            count,
            frame_bytes,
            total,
            target,
        }),
    }
}

/// What `voxflow check` sets a header against without decoding it: [`plan_payload`], and for
/// a gzip payload its trailer, whose last four bytes hold the inflated size (mod 2³²). An
/// interrupted copy (a `.nii.gz` cut short) ends in bytes of the deflate stream instead, so
/// where the trailer disagrees with the header the stream is inflated, verified and counted
/// without being kept (a multi-member or padded gzip disagrees too, and reads fine).
pub(crate) fn check_payload(
    path: &Path,
    p: &Parsed,
    frame: usize,
    opts: &LoadOptions,
) -> Result<(), IoError> {
    let plan = plan_payload(path, p, frame, 1, opts)?;
    let pl = &p.payload;
    if pl.encoding != Encoding::Gzip {
        return Ok(());
    }
    let src = &pl.bytes[pl.offset..];
    let trailer = src
        .len()
        .checked_sub(4)
        .map(|at| u32::from_le_bytes([src[at], src[at + 1], src[at + 2], src[at + 3]]));
    if trailer == Some(plan.total as u32) {
        return Ok(());
    }
    let file = pl.file.as_path();
    let mut z =
        Inflater::new(src).map_err(|e| IoError::data(file, pl.offset as u64 + e.offset, e.msg))?;
    let mut buf = vec![0u8; CHUNK];
    let mut got: u64 = 0;
    while got < plan.total {
        let k = read_full(&mut z, &mut buf, file, pl.offset, true, got)?;
        if k == 0 {
            break;
        }
        got += k as u64;
    }
    if got < plan.total {
        return Err(truncated(file, pl, true, got, plan.total));
    }
    Ok(())
}

/// Decodes frames `first..first + n` of a parsed file, calling `each(frame, voxels)` per frame.
pub(crate) fn decode_frames(
    path: &Path,
    p: &Parsed,
    first: usize,
    n: usize,
    opts: &LoadOptions,
    notes: &mut Vec<String>,
    mut each: impl FnMut(usize, Voxels) -> Result<(), IoError>,
) -> Result<(), IoError> {
    let PayloadPlan {
        count,
        frame_bytes,
        total,
        target,
    } = plan_payload(path, p, first, n, opts)?;
    let pl = &p.payload;
    let file = pl.file.as_path();
    let es = p.disk.size();
    let src = &pl.bytes[pl.offset..];
    let mut reader: Stream<'_> = match pl.encoding {
        Encoding::Raw => Stream::Raw(src),
        Encoding::Gzip | Encoding::Zlib => Stream::Z(
            Inflater::new(src)
                .map_err(|e| IoError::data(file, pl.offset as u64 + e.offset, e.msg))?,
        ),
    };
    let compressed = pl.encoding != Encoding::Raw;
    let mut pos: u64 = 0; // decoded bytes consumed so far
    let mut buf = vec![0u8; CHUNK.min(frame_bytes.max(es))];
    let skip_to = pl.skip + (first as u64) * frame_bytes as u64;
    while pos < skip_to {
        let want = ((skip_to - pos) as usize).min(buf.len());
        let got = read_full(
            &mut reader,
            &mut buf[..want],
            file,
            pl.offset,
            compressed,
            pos,
        )?;
        if got < want {
            return Err(truncated(file, pl, compressed, pos + got as u64, total));
        }
        pos += want as u64;
        check_cancel(path, opts)?;
    }
    let mut loss = Loss::default();
    for f in first..first + n {
        let mut out = alloc_voxels(target, if compressed { count.min(CHUNK) } else { count });
        let mut done = 0usize;
        while done < frame_bytes {
            let want = (frame_bytes - done).min(buf.len());
            let got = read_full(
                &mut reader,
                &mut buf[..want],
                file,
                pl.offset,
                compressed,
                pos,
            )?;
            if got < want {
                return Err(truncated(file, pl, compressed, pos + got as u64, total));
            }
            convert(
                &buf[..want],
                p.disk,
                pl.order,
                p.rescale,
                &mut out,
                &mut loss,
            );
            done += want;
            pos += want as u64;
            check_cancel(path, opts)?;
            if let Some(pr) = opts.progress {
                let all = (n * frame_bytes) as f64;
                pr((((f - first) * frame_bytes + done) as f64 / all) as f32);
            }
        }
        each(f, out)?;
    }
    // Read a compressed stream to its end, so that its checksum (gzip CRC-32 + ISIZE, zlib
    // Adler-32) is verified even when only some frames were wanted: a damaged stream must be
    // an error, never wrong voxels.
    if let Stream::Z(z) = &mut reader {
        let mut rest: u64 = 0;
        loop {
            let got = read_full(z, &mut buf, file, pl.offset, true, pos + rest)?;
            if got == 0 {
                break;
            }
            rest += got as u64;
            check_cancel(path, opts)?;
        }
        let expected_rest = total - pos;
        if rest > expected_rest {
            notes.push(format!(
                "the compressed data inflates to {} bytes more than the header describes (ignored)",
                rest - expected_rest
            ));
        }
        if z.trailing > 0 {
            notes.push(format!(
                "{} byte(s) after the end of the compressed data (ignored)",
                z.trailing
            ));
        }
    }
    if loss.inexact > 0 {
        notes.push(format!(
            "{} sample(s) of {}{} are not exactly representable in f32 and were rounded",
            loss.inexact,
            p.disk.name(),
            if p.rescale.is_some() {
                " after scaling"
            } else {
                ""
            }
        ));
    }
    if loss.overflow > 0 {
        notes.push(format!(
            "{} finite sample(s) of {}{} lie beyond f32's range (±3.4e38) and became ±Inf \
             (counted among the NaN/Inf voxels)",
            loss.overflow,
            p.disk.name(),
            if p.rescale.is_some() {
                " after scaling"
            } else {
                ""
            }
        ));
    }
    Ok(())
}

fn truncated(file: &Path, pl: &Payload, compressed: bool, at: u64, total: u64) -> IoError {
    if compressed {
        IoError::data(
            file,
            pl.offset as u64,
            format!(
                "compressed data starting here inflates to only {at} bytes, expected {total} (truncated file?)"
            ),
        )
    } else {
        IoError::data(
            file,
            pl.offset as u64 + at,
            format!("truncated: expected {total} bytes of data"),
        )
    }
}

fn check_cancel(path: &Path, opts: &LoadOptions) -> Result<(), IoError> {
    match opts.cancel {
        Some(c) if c() => Err(IoError::Cancelled {
            path: path.to_path_buf(),
        }),
        _ => Ok(()),
    }
}

/// Reads until `buf` is full or the stream ends; returns the bytes read.
fn read_full(
    r: &mut dyn Read,
    buf: &mut [u8],
    file: &Path,
    offset: usize,
    compressed: bool,
    pos: u64,
) -> Result<usize, IoError> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(k) => got += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => break,
            Err(e) => {
                if let Some((at, msg)) = inflate_detail(&e) {
                    return Err(IoError::data(file, offset as u64 + at, msg));
                }
                return Err(IoError::data(
                    file,
                    offset as u64,
                    if compressed {
                        format!(
                            "compressed data starting here does not inflate (after {} bytes): {e}",
                            pos + got as u64
                        )
                    } else {
                        format!("read error: {e}")
                    },
                ));
            }
        }
    }
    Ok(got)
}

pub(crate) fn alloc_voxels(t: VoxelType, cap: usize) -> Voxels {
    match t {
        VoxelType::U8 => Voxels::U8(Vec::with_capacity(cap)),
        VoxelType::U16 => Voxels::U16(Vec::with_capacity(cap)),
        VoxelType::I16 => Voxels::I16(Vec::with_capacity(cap)),
        VoxelType::F32 => Voxels::F32(Vec::with_capacity(cap)),
    }
}

macro_rules! samples {
    ($buf:expr, $t:ty, $order:expr) => {{
        const N: usize = std::mem::size_of::<$t>();
        let big = $order == ByteOrder::Big;
        $buf.chunks_exact(N).map(move |c| {
            let a: [u8; N] = c.try_into().unwrap_or([0; N]);
            if big {
                <$t>::from_be_bytes(a)
            } else {
                <$t>::from_le_bytes(a)
            }
        })
    }};
}

/// Converts a chunk of samples (a whole number of them) and appends it to `out`.
fn convert(
    buf: &[u8],
    disk: DiskType,
    order: ByteOrder,
    rescale: Option<(f64, f64)>,
    out: &mut Voxels,
    loss: &mut Loss,
) {
    const EXACT: f64 = (1u64 << 24) as f64;
    match (disk, out) {
        (DiskType::U8, Voxels::U8(v)) => v.extend_from_slice(buf),
        (DiskType::I8, Voxels::I16(v)) => v.extend(buf.iter().map(|&b| i16::from(b as i8))),
        (DiskType::U16, Voxels::U16(v)) => v.extend(samples!(buf, u16, order)),
        (DiskType::I16, Voxels::I16(v)) => v.extend(samples!(buf, i16, order)),
        (DiskType::F32, Voxels::F32(v)) if rescale.is_none() => v.extend(samples!(buf, f32, order)),
        (_, Voxels::F32(v)) => {
            let scaled = rescale.is_some();
            let (s, i) = rescale.unwrap_or((1.0, 0.0));
            // `x`: the sample in f64, `x_exact` whether it is the file's value exactly (a 64-bit
            // integer beyond 2⁵³ is rounded on its way to f64); `check`: whether f32 can lose
            // any of it unscaled (integers beyond 2²⁴, f64); `int`: an integer sample, whose
            // scaled value is lost when f32 moves it by more than half a step of the stored
            // integers (`|slope|/2`: neighbouring values could merge; finer rounding loses
            // nothing the file held, as on every MRI stored as u8 or i16 with a slope).
            let mut push = |x: f64, x_exact: bool, check: bool, int: bool| {
                let y = if scaled { x * s + i } else { x };
                let z = y as f32;
                if y.is_finite() && !z.is_finite() {
                    loss.overflow += 1;
                } else if y.is_finite() {
                    let lost = !x_exact
                        || if scaled && int {
                            (f64::from(z) - y).abs() > 0.5 * s.abs()
                        } else {
                            check && f64::from(z) != y
                        };
                    if lost {
                        loss.inexact += 1;
                    }
                }
                v.push(z);
            };
            match disk {
                DiskType::I8 => buf
                    .iter()
                    .for_each(|&b| push(f64::from(b as i8), true, false, true)),
                DiskType::U8 => buf
                    .iter()
                    .for_each(|&b| push(f64::from(b), true, false, true)),
                DiskType::I16 => {
                    samples!(buf, i16, order).for_each(|x| push(f64::from(x), true, false, true))
                }
                DiskType::U16 => {
                    samples!(buf, u16, order).for_each(|x| push(f64::from(x), true, false, true))
                }
                DiskType::I32 => samples!(buf, i32, order)
                    .for_each(|x| push(f64::from(x), true, f64::from(x).abs() > EXACT, true)),
                DiskType::U32 => samples!(buf, u32, order)
                    .for_each(|x| push(f64::from(x), true, f64::from(x) > EXACT, true)),
                DiskType::I64 => samples!(buf, i64, order).for_each(|x| {
                    let y = x as f64;
                    push(y, y as i128 == i128::from(x), true, true)
                }),
                DiskType::U64 => samples!(buf, u64, order).for_each(|x| {
                    let y = x as f64;
                    push(y, y as u128 == u128::from(x), true, true)
                }),
                DiskType::F32 => {
                    samples!(buf, f32, order).for_each(|x| push(f64::from(x), true, false, false))
                }
                DiskType::F64 => samples!(buf, f64, order).for_each(|x| push(x, true, true, false)),
            }
        }
        // target_type() pairs every disk type with one of the arms above.
        _ => {}
    }
}

pub(crate) fn dims_str(d: &[usize]) -> String {
    d.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join("×")
}

pub(crate) fn hex_preview(b: &[u8]) -> String {
    if b.is_empty() {
        return "end of file".into();
    }
    b.iter()
        .take(4)
        .map(|x| format!("{x:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// 1-based line and column of byte `pos` in `text`.
pub(crate) fn line_col(text: &[u8], pos: usize) -> (usize, usize) {
    let pos = pos.min(text.len());
    let before = &text[..pos];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let col = pos
        - before
            .iter()
            .rposition(|&b| b == b'\n')
            .map(|p| p + 1)
            .unwrap_or(0)
        + 1;
    (line, col)
}

/// Parses `count` whitespace- or comma-separated numbers of `text[start..]` into little-endian
/// samples of `disk`. Integer types accept only integral values within range. Errors give the
/// `line:col` in the file (`text` is the whole file). Returns the bytes and where parsing stopped.
pub(crate) fn parse_ascii(
    path: &Path,
    text: &[u8],
    start: usize,
    disk: DiskType,
    count: usize,
) -> Result<(Vec<u8>, usize), IoError> {
    let region = text.len().saturating_sub(start);
    // Each number takes at least one character and one separator.
    if count > region / 2 + 1 {
        let (l, c) = line_col(text, start);
        return Err(IoError::syntax(
            path,
            l,
            c,
            format!("expected {count} numbers of text data, but only {region} bytes remain"),
        ));
    }
    let bytes_len = count
        .checked_mul(disk.size())
        .ok_or_else(|| IoError::invalid(path, "data size overflows"))?;
    let mut out = Vec::with_capacity(bytes_len);
    let mut i = start;
    let mut n = 0;
    while n < count {
        while i < text.len() && (text[i].is_ascii_whitespace() || text[i] == b',') {
            i += 1;
        }
        if i >= text.len() {
            let (l, c) = line_col(text, i);
            return Err(IoError::syntax(
                path,
                l,
                c,
                format!("text data ends after {n} of {count} numbers"),
            ));
        }
        let s0 = i;
        while i < text.len() && !(text[i].is_ascii_whitespace() || text[i] == b',') {
            i += 1;
        }
        let tok = std::str::from_utf8(&text[s0..i]).unwrap_or("");
        let bad = |what: &str| {
            let (l, c) = line_col(text, s0);
            IoError::syntax(
                path,
                l,
                c,
                format!(
                    "expected {what}, found `{}`",
                    tok.chars().take(40).collect::<String>()
                ),
            )
        };
        let v: f64 = tok
            .parse()
            .map_err(|_| bad(&format!("a number ({})", disk.name())))?;
        macro_rules! int {
            ($t:ty) => {{
                if v.fract() != 0.0 || v < <$t>::MIN as f64 || v > <$t>::MAX as f64 {
                    return Err(bad(&format!("an integer in the range of {}", disk.name())));
                }
                // Parse integers exactly (f64 loses precision beyond 2^53).
                let x: $t = tok.parse().unwrap_or(v as $t);
                out.extend_from_slice(&x.to_le_bytes());
            }};
        }
        match disk {
            DiskType::I8 => int!(i8),
            DiskType::U8 => int!(u8),
            DiskType::I16 => int!(i16),
            DiskType::U16 => int!(u16),
            DiskType::I32 => int!(i32),
            DiskType::U32 => int!(u32),
            DiskType::I64 => int!(i64),
            DiskType::U64 => int!(u64),
            DiskType::F32 => out.extend_from_slice(&(v as f32).to_le_bytes()),
            DiskType::F64 => out.extend_from_slice(&v.to_le_bytes()),
        }
        n += 1;
    }
    Ok((out, i))
}

/// Inflates a zlib (or gzip) buffer verified to its end (see [`Inflater`]), refusing more
/// than `cap` bytes of output. `offset` is where `src` starts in `file`.
pub(crate) fn inflate_capped(
    file: &Path,
    offset: usize,
    src: &[u8],
    cap: usize,
) -> Result<Vec<u8>, IoError> {
    let z = Inflater::new(src).map_err(|e| IoError::data(file, offset as u64 + e.offset, e.msg))?;
    inflate_all(file, offset, z, cap)
}

/// [`inflate_capped`] for a bare deflate stream ([`Inflater::raw`]); also returns the bytes
/// after its final block.
pub(crate) fn inflate_raw_capped(
    file: &Path,
    offset: usize,
    src: &[u8],
    cap: usize,
) -> Result<(Vec<u8>, usize), IoError> {
    let mut z = Inflater::raw(src);
    let mut out = Vec::with_capacity(cap.min(CHUNK));
    read_capped(file, offset, &mut z, cap, &mut out)?;
    Ok((out, z.trailing))
}

fn inflate_all(
    file: &Path,
    offset: usize,
    mut z: Inflater,
    cap: usize,
) -> Result<Vec<u8>, IoError> {
    let mut out = Vec::with_capacity(cap.min(CHUNK));
    read_capped(file, offset, &mut z, cap, &mut out)?;
    Ok(out)
}

fn read_capped(
    file: &Path,
    offset: usize,
    z: &mut Inflater,
    cap: usize,
    out: &mut Vec<u8>,
) -> Result<(), IoError> {
    let mut lim = z.take(cap as u64 + 1);
    lim.read_to_end(out).map_err(|e| match inflate_detail(&e) {
        Some((at, msg)) => IoError::data(file, offset as u64 + at, msg),
        None => IoError::data(
            file,
            offset as u64,
            format!("compressed block does not inflate: {e}"),
        ),
    })?;
    if out.len() > cap {
        return Err(IoError::data(
            file,
            offset as u64,
            format!("compressed block inflates to more than the {cap} bytes it should hold"),
        ));
    }
    Ok(())
}

/// Header text helpers shared by the key/value formats (NRRD, MetaImage, VTK, Amira).
pub(crate) fn parse_f64s(s: &str) -> Option<Vec<f64>> {
    s.split(|c: char| c.is_whitespace() || c == ',' || c == '(' || c == ')')
        .filter(|t| !t.is_empty())
        .map(|t| t.parse::<f64>().ok())
        .collect()
}

pub(crate) fn parse_usizes(s: &str) -> Option<Vec<usize>> {
    s.split_whitespace()
        .map(|t| t.parse::<usize>().ok())
        .collect()
}

/// Splits a column vector from `direction · spacing` vectors: spacing = lengths, direction =
/// unit columns. An axis-aligned vector gives its |component| exactly (no sqrt round-off).
/// Signs taking an anatomical NRRD `space` to RAS ([`Parsed::convert_to_ras`]): `Some` for
/// right-anterior-superior, left-anterior-superior, left-posterior-superior (and their `-time`
/// forms and abbreviations); `None` for spaces with no anatomical meaning (scanner-xyz,
/// 3D-right-handed …), which are kept as they are.
pub(crate) fn anatomical_signs(space: &str) -> Option<([f64; 3], &'static str)> {
    let s = space.trim().to_ascii_lowercase();
    let s = s.strip_suffix("-time").unwrap_or(&s);
    match s {
        "right-anterior-superior" | "ras" | "rast" => Some(([1.0, 1.0, 1.0], "RAS")),
        "left-anterior-superior" | "las" | "last" => Some(([-1.0, 1.0, 1.0], "LAS")),
        "left-posterior-superior" | "lps" | "lpst" => Some(([-1.0, -1.0, 1.0], "LPS")),
        _ => None,
    }
}

/// LPS (DICOM's patient coordinates, ITK's world) to RAS.
pub(crate) const LPS: [f64; 3] = [-1.0, -1.0, 1.0];

pub(crate) fn split_axes(vecs: [[f64; 3]; 3]) -> Option<([f64; 3], [[f64; 3]; 3])> {
    let mut spacing = [0.0; 3];
    let mut dir = [[0.0; 3]; 3];
    for (a, v) in vecs.iter().enumerate() {
        let nz: Vec<usize> = (0..3).filter(|&r| v[r] != 0.0).collect();
        let len = if nz.len() == 1 {
            v[nz[0]].abs()
        } else {
            (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
        };
        if !(len.is_finite() && len > 0.0) {
            return None;
        }
        spacing[a] = len;
        for r in 0..3 {
            dir[r][a] = v[r] / len;
        }
    }
    Some((spacing, dir))
}

pub(crate) fn is_identity(d: &[[f64; 3]; 3]) -> bool {
    *d == crate::data::IDENTITY3
}

/// `b` as text for an error message: at most `max` characters, control characters escaped
/// (`\x00`), bytes that are not UTF-8 shown as `\u{fffd}`, `…` when cut, so that a binary
/// "line" (samples where a header line was expected) never floods or garbles a message.
pub(crate) fn printable(b: &[u8], max: usize) -> String {
    let text = String::from_utf8_lossy(b);
    let text = text.trim();
    let mut out = String::new();
    for (n, c) in text.chars().enumerate() {
        if n == max {
            out.push('…');
            break;
        }
        if c.is_control() {
            out.push_str(&format!("\\x{:02x}", u32::from(c)));
        } else {
            out.push(c);
        }
    }
    out
}

/// Whether a header "line" is binary data: control bytes other than tab/CR/LF/FF, or not UTF-8.
pub(crate) fn looks_binary(line: &[u8]) -> bool {
    line.iter()
        .any(|&c| c < 0x09 || (0x0e..0x20).contains(&c) || c == 0x7f)
        || std::str::from_utf8(line).is_err()
}

/// Finds the next line of `b` from `pos`: returns (line without CR/LF, position after it).
pub(crate) fn next_line(b: &[u8], pos: usize) -> Option<(&[u8], usize)> {
    if pos >= b.len() {
        return None;
    }
    let end = b[pos..].iter().position(|&c| c == b'\n').map(|k| pos + k);
    let (line, next) = match end {
        Some(e) => (&b[pos..e], e + 1),
        None => (&b[pos..], b.len()),
    };
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    Some((line, next))
}

/// A unit as voxflow names it: a length unit it knows by its symbol (`micrometer`,
/// `microns`, `um` → `µm`), another word as the file wrote it. Every reader's unit goes out
/// (in `voxflow info` and the load's meta) through this, so scripts see one spelling.
pub(crate) fn unit_symbol(u: &str) -> String {
    crate::data::LengthUnit::parse(u).map_or_else(|| u.to_string(), |k| k.symbol().to_string())
}

/// A small deterministic PRNG (xorshift64*) for the fuzz-style tests of every parser.
#[cfg(test)]
pub(crate) struct Rng(pub u64);
#[cfg(test)]
impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    /// A random mutation of `v`: truncation, byte flips, digit changes, inserted or removed
    /// bytes.
    pub fn mutate(&mut self, v: &[u8]) -> Vec<u8> {
        let mut m = v.to_vec();
        let k = 1 + self.below(4);
        for _ in 0..k {
            if m.is_empty() {
                break;
            }
            let at = self.below(m.len());
            match self.below(7) {
                0 => m.truncate(at),
                1 => m[at] = self.next() as u8,
                2 => m[at] ^= 1 << self.below(8),
                3 => m[at] = b"0123456789-9"[self.below(12)],
                4 => {
                    let b = self.next() as u8;
                    m.insert(at, b)
                }
                5 => {
                    m.remove(at);
                }
                _ => {
                    // Duplicate a run of digits to inflate a number.
                    let end = (at + 1 + self.below(6)).min(m.len());
                    let run: Vec<u8> = m[at..end].to_vec();
                    for (o, b) in run.into_iter().enumerate() {
                        m.insert(at + o, b);
                    }
                }
            }
        }
        m
    }
}

/// Writes `bytes` into a fresh temp dir file for tests; returns the path.
#[cfg(test)]
pub(crate) fn test_file(name: &str, bytes: &[u8]) -> PathBuf {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static N: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "voxflow-io-test-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// Test data folder: `VOXFLOW_DATA`, else `../shared/data` beside the crate; `None` (with a
/// message) when neither exists. A set `VOXFLOW_DATA` that lacks a file makes tests fail.
#[cfg(test)]
pub(crate) fn data_file(name: &str) -> Option<PathBuf> {
    match std::env::var_os("VOXFLOW_DATA") {
        Some(d) => {
            let p = PathBuf::from(d).join(name);
            assert!(
                p.is_file(),
                "VOXFLOW_DATA is set but {} is missing",
                p.display()
            );
            Some(p)
        }
        None => {
            let d = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data"));
            let p = d.join(name);
            if p.is_file() {
                Some(p)
            } else {
                eprintln!("skipped: VOXFLOW_DATA not set and ../shared/data missing ({name})");
                None
            }
        }
    }
}

/// Runs a loader over mutations of a valid file: each must give Ok or Err, never panic.
#[cfg(test)]
pub(crate) fn fuzz(name: &str, valid: &[u8], cases: usize, seed: u64, extra: &[(&str, &[u8])]) {
    let mut rng = Rng(seed);
    let dir = test_file(name, valid).parent().unwrap().to_path_buf();
    for (n, b) in extra {
        std::fs::write(dir.join(n), b).unwrap();
    }
    let p = dir.join(name);
    let opts = LoadOptions {
        max_bytes: Some(64 << 20),
        ..Default::default()
    };
    for case in 0..cases {
        let m = rng.mutate(valid);
        std::fs::write(&p, &m).unwrap();
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let _ = super::formats::load(&p, &opts);
            let _ = super::info::info(&p, &opts);
        }));
        assert!(
            r.is_ok(),
            "{name}: case {case} panicked; input saved at {}",
            p.display()
        );
    }
}

#[cfg(test)]
mod convert_tests {
    use super::*;

    fn run(disk: DiskType, bytes: &[u8], rescale: Option<(f64, f64)>) -> (Vec<f32>, Loss) {
        let mut out = Voxels::F32(Vec::new());
        let mut loss = Loss::default();
        convert(bytes, disk, ByteOrder::Little, rescale, &mut out, &mut loss);
        match out {
            Voxels::F32(v) => (v, loss),
            _ => unreachable!(),
        }
    }

    /// Scaled integers are rounded only where f32 moves a value by more than half a step of
    /// the stored integers (neighbours could merge): int32 · 2 beyond 2²⁴ is, a u8 MRI · 0.1
    /// is not; a scaled value beyond f32's range is an overflow, not a rounding.
    #[test]
    fn scaled_samples_are_counted_where_f32_loses_them() {
        let i32s: Vec<u8> = [16_777_217i32, 3, -16_777_217]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let (v, loss) = run(DiskType::I32, &i32s, Some((2.0, 0.0)));
        assert_eq!((loss.inexact, loss.overflow), (2, 0));
        assert_eq!(v[1], 6.0);
        let (_, loss) = run(DiskType::U8, &[0, 1, 7, 255], Some((0.1, -3.0)));
        assert_eq!((loss.inexact, loss.overflow), (0, 0));
        let f64s: Vec<u8> = [1e300f64, 2.0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let (v, loss) = run(DiskType::F64, &f64s, Some((1e-3, 0.0)));
        assert_eq!((loss.inexact, loss.overflow), (1, 1));
        assert!(v[0].is_infinite());
    }
}
