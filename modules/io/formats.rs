//! Format choice and the `load` entry point.
//!
//! The format comes from `LoadOptions::format`, else a folder is an OME-Zarr store (it holds
//! `zarr.json` / `.zattrs` / `.zgroup` / `.zarray`), a slice stack (TIFF / PNG files) or a
//! DICOM series, else from the file name (`.nrrd`, `.nhdr`, `.nii`, `.nii.gz`, `.hdr`, `.vtk`,
//! `.vti`, `.mhd`, `.mha`, `.am`, `.raw`, `.dcm`, `.tif`, `.zarr`), else from the first bytes (magic lines such as `NRRD0004`,
//! `# vtk DataFile`, `# AmiraMesh`, DICOM's `DICM` at byte 128, the NIfTI `sizeof_hdr` = 348,
//! gzip). Each reader parses its header into a `Parsed` description; the
//! shared decoder in `common` then turns the payload into voxels of the field's storage type.

use super::common::{self, ByteOrder, DiskType, Parsed};
use super::error::IoError;
use super::raw::RawParams;
use crate::data::{LengthUnit, ScalarField, WorldMeta};
use std::path::Path;

/// A file format the readers know.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Format {
    /// NRRD (`.nrrd` attached, `.nhdr` + detached data).
    Nrrd,
    /// NIfTI-1 (`.nii`, `.nii.gz`, `.hdr` + `.img`); also reads NIfTI-2 files.
    Nifti,
    /// VTK legacy `STRUCTURED_POINTS` (`.vtk`).
    VtkLegacy,
    /// VTK XML `ImageData` (`.vti`).
    Vti,
    /// MetaImage (`.mhd` + data, `.mha`).
    MetaImage,
    /// AmiraMesh uniform lattice (`.am`).
    Amira,
    /// Headerless samples described by [`RawParams`].
    Raw,
    /// DICOM series: a folder of single-frame slices, or one slice (`.dcm`, or `DICM` at
    /// byte 128) standing for its series in its folder.
    Dicom,
    /// NIfTI-2 (540-byte header; same files as NIfTI-1): what a NIfTI-2 file reports.
    Nifti2,
    /// Multi-page TIFF stack (`.tif`, `.tiff`; ImageJ and OME-TIFF metadata).
    Tiff,
    /// A folder of 2D slice images (TIFF or PNG), in natural order.
    Slices,
    /// OME-Zarr image (NGFF 0.4 on Zarr v2, 0.5 on v3): a folder (`.zarr`, `.ome.zarr`).
    OmeZarr,
}

impl Format {
    /// Display name, as `voxflow info` prints it.
    pub fn name(self) -> &'static str {
        match self {
            Format::Nrrd => "NRRD",
            Format::Nifti => "NIfTI-1",
            Format::Nifti2 => "NIfTI-2",
            Format::Tiff => "TIFF",
            Format::Slices => "slice images",
            Format::VtkLegacy => "VTK legacy",
            Format::Vti => "VTK XML ImageData",
            Format::MetaImage => "MetaImage",
            Format::Amira => "AmiraMesh",
            Format::Raw => "raw",
            Format::Dicom => "DICOM",
            Format::OmeZarr => "OME-Zarr",
        }
    }

    /// The format a file name implies, if any.
    pub fn from_path(path: &Path) -> Option<Format> {
        let name = path.file_name()?.to_string_lossy().to_ascii_lowercase();
        if super::zarr::is_metadata_name(&name) {
            return Some(Format::OmeZarr);
        }
        let name = name
            .strip_suffix(".gz")
            .map(|s| s.to_owned())
            .unwrap_or(name);
        let ext = name.rsplit_once('.')?.1;
        Some(match ext {
            "nrrd" | "nhdr" => Format::Nrrd,
            "nii" | "hdr" | "img" => Format::Nifti,
            "vtk" => Format::VtkLegacy,
            "vti" => Format::Vti,
            "mhd" | "mha" => Format::MetaImage,
            "am" | "amiramesh" => Format::Amira,
            "raw" => Format::Raw,
            "dcm" | "dicom" => Format::Dicom,
            "tif" | "tiff" | "btf" | "tf8" => Format::Tiff,
            "zarr" => Format::OmeZarr,
            _ => return None,
        })
    }

    /// The format the first bytes of a file show, if any.
    pub fn sniff(b: &[u8]) -> Option<Format> {
        let starts = |s: &[u8]| b.len() >= s.len() && b[..s.len()].eq_ignore_ascii_case(s);
        if starts(b"NRRD") {
            Some(Format::Nrrd)
        } else if starts(b"II*\0") || starts(b"MM\0*") || starts(b"II+\0") || starts(b"MM\0+") {
            Some(Format::Tiff)
        } else if starts(b"# vtk DataFile") {
            Some(Format::VtkLegacy)
        } else if starts(b"# AmiraMesh") || starts(b"# Avizo") {
            Some(Format::Amira)
        } else if (starts(b"<?xml") || starts(b"<VTKFile"))
            && b[..b.len().min(4096)].windows(9).any(|w| w == b"ImageData")
        {
            Some(Format::Vti)
        } else if super::dicom::has_magic(b) {
            Some(Format::Dicom)
        } else if b.len() >= 348
            && (b[..4] == 348i32.to_le_bytes()
                || b[..4] == 348i32.to_be_bytes()
                || b[..4] == 540i32.to_le_bytes()
                || b[..4] == 540i32.to_be_bytes())
        {
            Some(Format::Nifti)
        } else if starts(&[0x1f, 0x8b]) {
            // A gzip file without a telling name: NIfTI is the usual suspect.
            Some(Format::Nifti)
        } else if starts(b"ObjectType") || starts(b"NDims") {
            Some(Format::MetaImage)
        } else {
            None
        }
    }
}

/// How to load a file.
#[derive(Clone, Copy, Default)]
pub struct LoadOptions<'a> {
    /// Force a format (else by file name, then by content).
    pub format: Option<Format>,
    /// Layout of a headerless file (required for [`Format::Raw`]).
    pub raw: Option<RawParams>,
    /// Frame (4th index) of a 4D file to load; 0 for 3D files.
    pub frame: usize,
    /// Memory cap for the decoded frame in bytes (default: physical memory).
    pub max_bytes: Option<u64>,
    /// Polled between 1 MiB chunks; returning true aborts with [`IoError::Cancelled`].
    pub cancel: Option<&'a (dyn Fn() -> bool + Sync)>,
    /// Called with the fraction done (0..=1) while decoding.
    pub progress: Option<&'a (dyn Fn(f32) + Sync)>,
    /// OME-Zarr: level, channel and what absent chunks mean (`frame` is the time point).
    pub zarr: super::zarr::ZarrParams,
}

/// What was read besides the voxels.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FieldMeta {
    pub format: Format,
    /// Sample type in the file (the field keeps u8/u16/i16/f32; see `notes` for conversions).
    pub stored_type_on_disk: DiskType,
    /// Byte order of the file's samples (`None` for 1-byte samples and text encodings).
    pub byte_order: Option<ByteOrder>,
    /// All dims of the file, x fastest: 3 entries, or 4 for a time series.
    pub dims4: Vec<usize>,
    /// The frame loaded (0 for 3D files).
    pub frame: usize,
    /// `value = slope · stored + intercept` applied while loading, if not the identity.
    pub rescale: Option<(f64, f64)>,
    /// Where the orientation came from (e.g. `NIfTI sform (code 2)`), or `none`.
    pub orientation: String,
    /// NaN/±Inf voxels in the loaded frame. They are kept as they are (f32 data only) and
    /// skipped by `ScalarField::stats`; downstream modules decide how to treat them.
    pub non_finite: usize,
    /// Conversions and oddities worth telling the user (type widening, ignored fields …).
    pub notes: Vec<String>,
    /// Unit of spacing and origin as the file names it (`mm`, `µm` …), `None` if unstated.
    pub unit: Option<String>,
}

/// A loaded field and its metadata.
#[derive(Clone, Debug)]
pub struct Loaded {
    pub field: ScalarField,
    pub meta: FieldMeta,
}

/// Picks the format and runs the reader's header parser.
pub(crate) fn parse(path: &Path, opts: &LoadOptions) -> Result<Parsed, IoError> {
    let format = pick(path, opts)?;
    parse_as(path, opts, format)
}

/// What `voxflow check` reads of a file: its header, checked against the file's size as a
/// load checks it before decoding (raw data all there, compressed data able to inflate to
/// it, the frame there, the voxels within the memory cap), without decoding the voxels.
pub(crate) fn check_header(path: &Path, opts: &LoadOptions) -> Result<(), IoError> {
    let p = parse(path, opts)?;
    check_geometry(path, &p)?;
    if p.decoded.is_none() {
        super::common::check_payload(path, &p, opts.frame, opts)?;
    }
    Ok(())
}

/// What a field refuses in a header's geometry (spacing, origin, an orientation that is not
/// finite and invertible): [`build_field`] asks it before building, `check` before any voxel
/// is read, so the two say the same.
fn check_geometry(path: &Path, p: &Parsed) -> Result<(), IoError> {
    use crate::data::FieldError;
    let bad = |e: FieldError| Err(IoError::invalid(path, e.to_string()));
    if p.spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
        return bad(FieldError::BadSpacing(p.spacing));
    }
    if p.origin.iter().any(|o| !o.is_finite()) {
        return bad(FieldError::BadOrigin(p.origin));
    }
    if p.direction.iter().flatten().any(|x| !x.is_finite()) {
        return Err(IoError::invalid(
            path,
            format!("orientation is not finite: {:?}", p.direction),
        ));
    }
    if crate::data::invert3(p.direction).is_none() {
        return bad(FieldError::BadDirection(p.direction));
    }
    Ok(())
}

/// The format to read `path` as: the option, else by folder content, name, first bytes.
pub(crate) fn pick(path: &Path, opts: &LoadOptions) -> Result<Format, IoError> {
    Ok(match opts.format {
        Some(f) => f,
        None if path.is_dir()
            && (super::zarr::is_zarr_dir(path)
                || Format::from_path(path) == Some(Format::OmeZarr)) =>
        {
            Format::OmeZarr
        }
        None if path.is_dir() && super::slices::is_slice_folder(path) => Format::Slices,
        None if path.is_dir() => Format::Dicom,
        None => match Format::from_path(path) {
            Some(Format::Raw) if opts.raw.is_none() => {
                return Err(IoError::invalid(
                    path,
                    "a .raw file has no header: give its dims, type, byte order and spacing as raw parameters",
                ))
            }
            Some(f) => f,
            None => {
                if opts.raw.is_some() {
                    Format::Raw
                } else {
                    let bytes = common::map_file(path)?;
                    Format::sniff(&bytes).ok_or_else(|| {
                        IoError::unsupported(
                            path,
                            "unknown file type (by name and by content); known: .nrrd .nhdr .nii .nii.gz .vtk .vti .mhd .mha .am .dcm .tif, a folder (.zarr OME-Zarr store, DICOM series or TIFF/PNG slices), or raw with parameters",
                        )
                    })?
                }
            }
        },
    })
}

/// Runs the header parser of `format`.
fn parse_as(path: &Path, opts: &LoadOptions, format: Format) -> Result<Parsed, IoError> {
    match format {
        Format::Nrrd => super::nrrd::parse(path),
        Format::Nifti | Format::Nifti2 => super::nifti::parse(path),
        Format::Tiff => super::tiff_stack::parse(path, opts),
        Format::Slices => super::slices::parse(path, opts),
        Format::VtkLegacy => super::vtk::parse_legacy(path),
        Format::Vti => super::vtk::parse_vti(path),
        Format::MetaImage => super::metaimage::parse(path),
        Format::Amira => super::amira::parse(path),
        Format::Dicom => super::dicom::parse(path, opts),
        Format::OmeZarr => super::zarr::parse(path, opts),
        Format::Raw => match &opts.raw {
            Some(r) => super::raw::parse(path, r),
            None => Err(IoError::invalid(
                path,
                "raw format needs raw parameters (dims, type, …)",
            )),
        },
    }
}

pub(crate) fn build_field(
    path: &Path,
    p: &Parsed,
    voxels: crate::data::Voxels,
) -> Result<ScalarField, IoError> {
    // The geometry as `check` judges it, in one place.
    check_geometry(path, p)?;
    let f = ScalarField::new(p.dims, p.spacing, p.origin, voxels)
        .map_err(|e| IoError::invalid(path, e.to_string()))?;
    Ok(f.try_with_direction(p.direction)
        .map_err(|e| IoError::invalid(path, e.to_string()))?
        .with_world_meta(WorldMeta {
            unit: p.unit.as_deref().and_then(LengthUnit::parse),
            space: p.space,
        }))
}

/// Loads one frame of a file as a field (format by `opts.format`, name or content).
pub fn load(path: &Path, opts: &LoadOptions) -> Result<Loaded, IoError> {
    let mut p = parse(path, opts)?;
    let mut notes = p.notes.clone();
    if let Some(u) = p.unit.as_deref().filter(|u| LengthUnit::parse(u).is_none()) {
        notes.push(format!(
            "unit `{u}` is not a length unit voxflow knows (m, cm, mm, µm, nm, inch): a file saved from this field says the unit is unknown"
        ));
    }
    let mut field = None;
    // The OME-Zarr and TIFF readers already picked the time point (`frame`) among their axes
    // (a TIFF hyperstack's pages): what they parsed is that one frame.
    let first = if matches!(p.format, Format::OmeZarr | Format::Tiff) {
        0
    } else {
        opts.frame
    };
    common::frames(path, &mut p, first, 1, opts, &mut notes, |p, _, v| {
        field = Some(build_field(path, p, v)?);
        Ok(())
    })?;
    let field = field.ok_or_else(|| IoError::invalid(path, "no frame decoded"))?;
    let non_finite = if field.voxel_type() == crate::data::VoxelType::F32 {
        field.stats().non_finite
    } else {
        0
    };
    if non_finite > 0 {
        notes.push(format!(
            "{non_finite} NaN/Inf voxel(s) kept as they are; value range and mean skip them"
        ));
    }
    if p.frames > 1 {
        notes.push(format!("frame {} of {} loaded", opts.frame, p.frames));
    }
    Ok(Loaded {
        meta: FieldMeta {
            format: p.format,
            stored_type_on_disk: p.disk,
            byte_order: p.byte_order,
            dims4: p.dims4(),
            frame: opts.frame,
            rescale: p.rescale,
            orientation: p.orientation.clone(),
            non_finite,
            notes,
            unit: p.unit.as_deref().map(common::unit_symbol),
        },
        field,
    })
}
