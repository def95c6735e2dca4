//! Node wrappers: `io.load` (one reader node; format by extension, content or param) and
//! `io.save_field` (NRRD, raw or gzip, atomic).

use std::path::Path;
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use voxflow::graph::{
    Inputs, ModuleInfo, NodeError, NodeModule, Outputs, ParamDoc, ParamError, ParamMeta,
    ParamRules, PortSpec, PortType, RunContext, Value,
};

use super::{load, save_nifti, save_nrrd, Format, LoadOptions, RawParams, ZarrParams};

/// What to do with NaN / ±Inf voxels (f32 data only).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum NonFinite {
    /// Keep them: statistics skip them, slices show them at the bottom of the colour map,
    /// isosurfaces skip the cells that touch them.
    #[default]
    Keep,
    /// Refuse the file with an error naming how many there are.
    Fail,
}

/// File extensions `io.load` reads (the file dialog's filter).
pub const LOAD_EXTENSIONS: &[&str] = &[
    "nrrd", "nhdr", "nii", "nii.gz", "hdr", "vtk", "vti", "mhd", "mha", "am", "raw", "dcm", "tif",
    "tiff", "zarr",
];

/// Params of `io.load`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoadParams {
    /// File to read; relative paths are relative to the project file.
    pub path: String,
    /// Force a format; `None` = by extension, then by content.
    pub format: Option<Format>,
    /// Layout of a headerless raw file (needed with `format: Some(Raw)` or a `.raw` file).
    pub raw: Option<RawParams>,
    /// Volume of a 4D file (0-based).
    pub frame: usize,
    pub non_finite: NonFinite,
    /// OME-Zarr: level (or memory budget), channel, absent chunks.
    pub zarr: ZarrParams,
}

impl LoadParams {
    /// The reader's options these params give (no cap, no cancel, no progress).
    pub fn options(&self) -> LoadOptions<'static> {
        LoadOptions {
            format: self.format,
            raw: self.raw,
            frame: self.frame,
            zarr: self.zarr,
            ..Default::default()
        }
    }
}

impl Default for LoadParams {
    fn default() -> Self {
        LoadParams {
            path: String::new(),
            format: None,
            raw: None,
            frame: 0,
            non_finite: NonFinite::Keep,
            zarr: ZarrParams::default(),
        }
    }
}

impl ParamRules for LoadParams {
    fn validate(&self) -> Result<(), ParamError> {
        // An empty path is valid (a node just added in the editor, saved before a file was
        // chosen); running it fails with a message instead.
        if let Some(r) = &self.raw {
            if r.dims.contains(&0) || r.frames == 0 {
                return Err(ParamError::new("raw", "raw dims and frames must be ≥ 1"));
            }
            if r.spacing.iter().any(|s| !(s.is_finite() && *s > 0.0))
                || r.origin.iter().any(|o| !o.is_finite())
            {
                return Err(ParamError::new(
                    "raw",
                    "raw spacing must be finite and > 0, origin finite",
                ));
            }
        }
        if self.zarr.max_level_bytes == Some(0) {
            return Err(ParamError::new(
                "zarr",
                "max_level_bytes must be ≥ 1 (or None for no budget)",
            ));
        }
        Ok(())
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc { name: "path", doc: ".nrrd .nhdr .nii .nii.gz .vtk .vti .mhd .mha .am .raw .tif, an OME-Zarr folder (.zarr), a folder of DICOM slices, or a folder of TIFF/PNG slices — relative to the project file" },
            ParamDoc { name: "format", doc: "None (auto) | Some(Nrrd | Nifti | VtkLegacy | Vti | MetaImage | Amira | Raw | Dicom | Tiff | Slices | OmeZarr)" },
            ParamDoc { name: "raw", doc: "None | Some((dims, frames, voxel_type: U8|I8|U16|I16|U32|I32|U64|I64|F32|F64, byte_order: Little|Big (lower case accepted), spacing, origin, header_offset)); for a folder of TIFF/PNG slices only spacing and origin are used" },
            ParamDoc { name: "frame", doc: "volume index of a 4D file, from 0" },
            ParamDoc { name: "non_finite", doc: "Keep | Fail" },
            ParamDoc { name: "zarr", doc: "OME-Zarr: (level: None | Some(index, 0 = finest), max_level_bytes: None | Some(bytes: the finest level that fits), channel: index on the c axis (also a TIFF hyperstack's channel), absent_chunks: FillValue | Fail); the time point is `frame`" },
        ]
    }

    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::{units::*, *};
        let inf = f64::INFINITY;
        vec![
            ParamMeta::new("path", "File", open_path(LOAD_EXTENSIONS, true))
                .doc("a volume file or a folder of DICOM slices, relative to the project file"),
            ParamMeta::new(
                "format",
                "Format",
                optional(choice(&[
                    "Nrrd",
                    "Nifti",
                    "VtkLegacy",
                    "Vti",
                    "MetaImage",
                    "Amira",
                    "Raw",
                    "Dicom",
                    "Tiff",
                    "Slices",
                    "OmeZarr",
                ])),
            )
            .doc("unset = by extension, then by content"),
            ParamMeta::new("raw", "Raw layout", optional_fields())
                .doc("layout of a headerless file (format Raw or a .raw file)"),
            ParamMeta::new("raw.dims", "Dims", int_vector_unit(3, 1.0, 65536.0, VOXELS))
                .doc("samples along x (fastest), y, z"),
            ParamMeta::new("raw.frames", "Frames", integer(1.0, 65536.0))
                .doc("consecutive volumes (4th axis)"),
            ParamMeta::new(
                "raw.voxel_type",
                "Sample type",
                choice(&[
                    "I8", "U8", "I16", "U16", "I32", "U32", "I64", "U64", "F32", "F64",
                ]),
            ),
            ParamMeta::new("raw.byte_order", "Byte order", choice(&["Little", "Big"])),
            ParamMeta::new("raw.spacing", "Spacing", vector(3, 1e-9, inf, 0.01, WORLD))
                .doc("voxel size, each > 0"),
            ParamMeta::new("raw.origin", "Origin", vector(3, -inf, inf, 0.01, WORLD))
                .doc("world position of voxel (0, 0, 0)"),
            ParamMeta::new(
                "raw.header_offset",
                "Header bytes",
                integer_unit(0.0, 9_007_199_254_740_991.0, BYTES),
            )
            .doc("bytes to skip before the first sample"),
            ParamMeta::new("frame", "Frame", integer(0.0, 65535.0))
                .doc("volume of a 4D file, from 0"),
            ParamMeta::new("non_finite", "NaN / Inf", choice(&["Keep", "Fail"]))
                .doc("keep NaN/Inf voxels (skipped by statistics) or refuse the file"),
            ParamMeta::new("zarr.level", "Zarr level", optional(integer(0.0, 64.0)))
                .doc("OME-Zarr multiscale level, 0 = finest; unset = finest (within the budget)"),
            ParamMeta::new(
                "zarr.max_level_bytes",
                "Zarr budget",
                optional(integer_unit(1.0, 9_007_199_254_740_991.0, BYTES)),
            )
            .doc("read the finest OME-Zarr level whose voxels fit in this many bytes"),
            ParamMeta::new("zarr.channel", "Zarr channel", integer(0.0, 65535.0))
                .doc("index on an OME-Zarr channel axis, or a TIFF hyperstack's channel (the time point is Frame)"),
            ParamMeta::new(
                "zarr.absent_chunks",
                "Absent chunks",
                choice(&["FillValue", "Fail"]),
            )
            .doc("absent Zarr chunks read as the fill value (counted in the notes), or refuse the store"),
        ]
    }
}

/// The `io.load` module.
pub struct Load;

impl NodeModule for Load {
    type Params = LoadParams;
    fn info() -> ModuleInfo {
        ModuleInfo {
            type_id: "io.load",
            name: "Load field",
            type_version: 1,
            doc: "Reads a volume: NRRD, NIfTI-1/2, VTK legacy / XML ImageData, MetaImage, AmiraMesh, TIFF stacks, raw, OME-Zarr (a .zarr folder), a DICOM series or a folder of TIFF/PNG slices.",
            inputs: vec![],
            outputs: vec![PortSpec::output("field", PortType::Field, "the volume, in its stored voxel type")],
            sink: false,
        }
    }
    fn run(p: &LoadParams, _: &Inputs, ctx: &RunContext) -> Result<Outputs, NodeError> {
        if p.path.trim().is_empty() {
            return Err("no file chosen: set `path` to a volume file or a DICOM folder".into());
        }
        let path = ctx.resolve(&p.path);
        if std::fs::symlink_metadata(&path).is_err_and(|e| e.kind() == std::io::ErrorKind::NotFound)
        {
            // Said with where it was looked for (a clone without the data folder beside it
            // had only the OS's "No such file or directory"); `voxflow run` adds how to point
            // a run elsewhere, the editor's browse button is beside the param.
            let relative = if Path::new(&p.path).is_absolute() {
                ""
            } else {
                ", relative to the project's folder"
            };
            return Err(NodeError::Failed(format!(
                "{}: no such file (`path` is \"{}\"{relative})",
                path.display(),
                p.path
            )));
        }
        let cancel = || ctx.cancelled();
        let progress = |f: f32| (ctx.progress)(f);
        let opts = LoadOptions {
            cancel: Some(&cancel),
            progress: Some(&progress),
            ..p.options()
        };
        let loaded = load(&path, &opts).map_err(|e| match e {
            super::IoError::Cancelled { .. } => NodeError::Cancelled,
            e => NodeError::Failed(e.to_string()),
        })?;
        if p.non_finite == NonFinite::Fail && loaded.meta.non_finite > 0 {
            return Err(NodeError::Failed(format!(
                "{}: {} NaN/Inf voxels as read into f32 (NaN or Inf in the file, or a 64-bit \
                 value beyond ±3.4e38, f32's range, after any scl_slope; set non_finite: Keep to \
                 accept them)",
                path.display(),
                loaded.meta.non_finite
            )));
        }
        // What was read, as `voxflow info` says it (the editor's Info shows it; the unit also
        // names the inspector's lengths downstream).
        let f = &loaded.field;
        let unit = f.world_meta().unit.map_or("unknown", |u| u.symbol());
        let mut out = Outputs::new()
            .with_info("dims", f.dims().to_vec())
            // `type` as `voxflow info` says it: the file's sample type, numpy-style
            // (`uint16`, `float64`); `voxel_type` the type it is held in (`u16`, `f32`).
            .with_info("type", loaded.meta.stored_type_on_disk.name())
            .with_info("voxel_type", f.voxel_type().name())
            .with_info("spacing", f.spacing().to_vec())
            .with_info("origin", f.origin().to_vec())
            .with_info("unit", unit)
            .with_info("value_range", f.finite_range().map(|(lo, hi)| vec![lo, hi]))
            .with("field", Value::Field(Arc::new(loaded.field)));
        for n in loaded.meta.notes {
            out = out.with_note(n);
        }
        Ok(out)
    }
    /// The file's identity (size, mtime, inode); with a folder (a DICOM series) that of each
    /// entry; with a detached header (`.nhdr`, `.mhd`, `.hdr`) also that of the files beside
    /// it that share its stem (the usual data file names: `x.raw`, `x.img`, `x.raw.gz`).
    fn external_key(p: &LoadParams, base_dir: &std::path::Path) -> Option<u64> {
        if p.path.trim().is_empty() {
            return None;
        }
        let path = std::path::Path::new(&p.path);
        let path = if path.is_absolute() {
            path.to_path_buf()
        } else {
            base_dir.join(path)
        };
        Some(voxflow::graph::file_identity_key(
            std::iter::once(path.clone())
                .chain(companions(&path))
                .collect::<Vec<_>>()
                .iter()
                .map(|p| p.as_path()),
        ))
    }
}

/// Files whose change changes what `io.load` reads from `path` besides `path` itself,
/// sorted: a folder's entries, or a detached header's same-stem siblings.
fn companions(path: &std::path::Path) -> Vec<std::path::PathBuf> {
    let list = |dir: &std::path::Path, keep: &dyn Fn(&str) -> bool| {
        let mut v: Vec<_> = std::fs::read_dir(dir)
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(keep))
            .collect();
        v.sort();
        v
    };
    if path.is_dir() {
        return list(path, &|_| true);
    }
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let lower = name.to_ascii_lowercase();
    let Some(stem) = [".nhdr", ".mhd", ".hdr"]
        .iter()
        .find_map(|ext| lower.strip_suffix(ext).map(|s| &name[..s.len()]))
    else {
        return Vec::new();
    };
    let prefix = format!("{stem}.");
    match path.parent() {
        Some(dir) => list(dir, &|n: &str| n.starts_with(&prefix) && n != name),
        None => Vec::new(),
    }
}

/// File endings `io.save_field` writes.
const SAVE_EXTENSIONS: [&str; 3] = [".nrrd", ".nii", ".nii.gz"];

/// Params of `io.save_field`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SaveFieldParams {
    /// Output `.nrrd`, `.nii` or `.nii.gz` file, relative to the run's output folder (or the
    /// project's folder).
    pub path: String,
    /// NRRD only: gzip encoding. For NIfTI the extension decides (`.nii.gz` is gzip).
    pub gzip: bool,
}

impl Default for SaveFieldParams {
    fn default() -> Self {
        SaveFieldParams {
            path: "field.nrrd".into(),
            gzip: true,
        }
    }
}

impl ParamRules for SaveFieldParams {
    fn validate(&self) -> Result<(), ParamError> {
        if !SAVE_EXTENSIONS.iter().any(|e| self.path.ends_with(e)) {
            return Err(ParamError::new(
                "path",
                format!("must end in .nrrd, .nii or .nii.gz, got \"{}\"", self.path),
            ));
        }
        Ok(())
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc {
                name: "path",
                doc: "output .nrrd, .nii or .nii.gz file",
            },
            ParamDoc {
                name: "gzip",
                doc: "NRRD: true = gzip encoding, false = raw (NIfTI: the extension decides)",
            },
        ]
    }

    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::*;
        vec![
            ParamMeta::new("path", "File", save_path(&["nrrd", "nii", "nii.gz"]))
                .doc("output .nrrd, .nii or .nii.gz file, relative to the run's output folder"),
            ParamMeta::new("gzip", "Gzip", ParamKind::Bool)
                .doc("NRRD: gzip encoding (else raw); NIfTI: .nii.gz is gzip, .nii is not"),
        ]
    }
}

/// The `io.save_field` module (a sink).
pub struct SaveField;

impl NodeModule for SaveField {
    type Params = SaveFieldParams;
    fn info() -> ModuleInfo {
        ModuleInfo {
            type_id: "io.save_field",
            name: "Save field",
            type_version: 1,
            doc: "Writes a field as NRRD (raw or gzip) or NIfTI-1 (.nii, .nii.gz), read back bit-exactly.",
            inputs: vec![PortSpec::input(
                "field",
                PortType::Field,
                "the field to write",
            )],
            outputs: vec![],
            sink: true,
        }
    }
    fn run(p: &SaveFieldParams, inputs: &Inputs, ctx: &RunContext) -> Result<Outputs, NodeError> {
        let f = inputs.field("field")?;
        let path = ctx.resolve_output(&p.path)?;
        let nifti = p.path.ends_with(".nii.gz") || p.path.ends_with(".nii");
        if nifti {
            save_nifti(f, &path, p.path.ends_with(".gz"))
        } else {
            save_nrrd(f, &path, p.gzip)
        }
        .map_err(|e| e.to_string())?;
        // A sheared grid (a tilted gantry's CT, a sheared affine) is right in the sform, but
        // ITK refuses a NIfTI whose directions are not orthonormal (review25 #1).
        if nifti && !super::save_nifti::orthonormal(&f.direction()) {
            return Ok(Outputs::new().with_note(
                "the grid is sheared (a gantry-tilted CT, a sheared affine): the NIfTI holds it in the sform alone (qform_code 0), which nibabel and FSL read, but ITK-based tools (3D Slicer, ITK-SNAP, ANTs, SimpleITK) refuse directions that are not orthonormal; save as .nrrd for those (its space directions keep the shear)",
            ));
        }
        Ok(Outputs::new())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Saving a sheared grid as NIfTI says ITK will refuse it; NRRD and an orthonormal grid
    /// say nothing (review25 #1).
    #[test]
    fn a_sheared_nifti_says_itk_refuses_it() {
        use voxflow::data::ScalarField;
        use voxflow::graph::{Inputs, Value};
        let dir = std::env::temp_dir().join(format!("voxflow-shear-save-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let s = 20f64.to_radians();
        let plain = ScalarField::from_fn::<u8>([3, 2, 2], [1.0; 3], [0.0; 3], |p| p[0]).unwrap();
        let sheared = ScalarField::from_fn::<u8>([3, 2, 2], [1.0; 3], [0.0; 3], |p| p[0])
            .unwrap()
            .with_direction([[1.0, 0.0, 0.0], [0.0, 1.0, s.sin()], [0.0, 0.0, s.cos()]]);
        let notes = |f: &ScalarField, name: &str| {
            let inputs =
                Inputs::from_values(vec![("field", vec![Value::Field(Arc::new(f.clone()))])]);
            let p = SaveFieldParams {
                path: dir.join(name).display().to_string(),
                ..Default::default()
            };
            voxflow::graph::run_alone::<SaveField>(&p, &inputs)
                .unwrap()
                .notes
        };
        let n = notes(&sheared, "s.nii.gz");
        assert_eq!(n.len(), 1, "{n:?}");
        assert!(n[0].contains("ITK-based tools (3D Slicer, ITK-SNAP, ANTs, SimpleITK) refuse"));
        assert!(notes(&sheared, "s.nrrd").is_empty());
        assert!(notes(&plain, "p.nii").is_empty());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn detached_headers_and_folders_bring_their_companions() {
        let dir = std::env::temp_dir().join(format!("voxflow-companions-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for f in ["a.nhdr", "a.raw.gz", "a.img", "ab.raw", "b.nrrd"] {
            std::fs::write(dir.join(f), f).unwrap();
        }
        let names = |v: Vec<std::path::PathBuf>| -> Vec<String> {
            v.iter()
                .filter_map(|p| p.file_name()?.to_str().map(String::from))
                .collect()
        };
        assert_eq!(
            names(companions(&dir.join("a.nhdr"))),
            ["a.img", "a.raw.gz"]
        );
        assert!(companions(&dir.join("b.nrrd")).is_empty());
        assert_eq!(names(companions(&dir)).len(), 5);
        // A data file beside a detached header changes the key.
        let p = LoadParams {
            path: "a.nhdr".into(),
            ..LoadParams::default()
        };
        let k0 = Load::external_key(&p, &dir);
        assert_eq!(
            k0,
            Load::external_key(&p, &dir),
            "stable while nothing changes"
        );
        std::fs::write(dir.join("a.raw.gz"), "longer content").unwrap();
        assert_ne!(k0, Load::external_key(&p, &dir));
        // An empty path reads nothing.
        assert_eq!(Load::external_key(&LoadParams::default(), &dir), None);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
