//! OME-Zarr images (NGFF 0.4 on Zarr v2, NGFF 0.5 on Zarr v3), local directory stores,
//! through the `zarrs` crate (metadata, chunk keys, codecs).
//!
//! References: OME-NGFF 0.4 and 0.5 (`multiscales`: `axes`, `datasets[].path`,
//! `coordinateTransformations` of type `scale` / `translation` / `identity`); Zarr v2 (`.zarray`,
//! `.zattrs`, `.zgroup`) and v3 (`zarr.json`) storage specifications.
//!
//! - One multiscale level is read: the finest (`datasets[0]`) by default, a chosen index
//!   ([`ZarrParams::level`]), or the finest whose decoded voxels fit a budget
//!   ([`ZarrParams::max_level_bytes`]). Each level's size is checked against the budget and the
//!   memory cap from its metadata alone, before any voxel is allocated.
//! - Axes: the spatial axes (`type: space`, or named x / y / z) give the field's x (fastest),
//!   y, z; a 2D image is one slice thick. On a time axis the index `frame` is read, on a
//!   channel axis [`ZarrParams::channel`] (both 0 by default), on any other axis index 0; a
//!   note says what was chosen.
//! - Spacing and origin: the dataset's `scale` / `translation`, then the multiscale's own
//!   `coordinateTransformations` composed after them (world = s_m · (s_d · i + t_d) + t_m),
//!   in the unit the axes name (the file's word, e.g. `micrometer`; never converted).
//! - Samples: u8, u16, i16 are kept; i8 widens to i16; u32 / i32 / u64 / i64 / f32 / f64 become
//!   f32 (a note counts values that f32 cannot hold exactly).
//! - Absent chunks are the fill value by the Zarr spec (writers skip empty chunks), but never
//!   silently: a note says "N of M chunks absent, read as fill value V", and
//!   [`AbsentChunks::Fail`] makes them an error. A chunk that does not decode is an error naming
//!   its key and file. With sharding, a "chunk" is a shard (inner chunks are the codec's).
//! - Codecs in this build: `bytes`, `gzip`, `zstd`, `blosc` (with its lz4 / zstd /
//!   zlib / blosclz compressors), `crc32c`, `transpose`, `sharding_indexed` (v3), and their v2
//!   numcodecs spellings; any other codec is refused with its name.
//! - Metadata that does not parse is an error with the file and `line:column` (serde_json's);
//!   metadata that parses but lies (axes vs shape, transforms vs axes, huge shapes, paths out
//!   of the store) is an error naming the file and the JSON path.

use super::common::{self, ByteOrder, Bytes, DiskType, Encoding, Parsed, Payload};
use super::error::IoError;
use super::formats::{Format, LoadOptions, Loaded};
use crate::data::{VoxelType, Voxels};
use serde::{Deserialize, Serialize};
use serde_json::Value as Json;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use zarrs::array::{Array, ArraySubset};
use zarrs::filesystem::FilesystemStore;
use zarrs::storage::{ReadableStorageTraits, StoreKey};

/// Codecs this build decodes (the `zarrs` features enabled in Cargo.toml).
pub const CODECS: &str =
    "bytes, gzip, zstd, blosc (lz4, zstd, zlib, blosclz), crc32c, transpose, sharding";

/// What an absent chunk means.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum AbsentChunks {
    /// The fill value, as the Zarr spec says; the load's notes count them.
    #[default]
    FillValue,
    /// An error naming how many chunks are absent and the first one.
    Fail,
}

/// OME-Zarr choices of `io.load` (`zarr: (...)` in a project).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ZarrParams {
    /// Multiscale level to read (0 = finest); `None` = the finest, or the finest that fits
    /// `max_level_bytes`.
    pub level: Option<usize>,
    /// Memory budget in bytes for the decoded level: the finest level within it is read.
    pub max_level_bytes: Option<u64>,
    /// Index on a channel (`c`) axis.
    pub channel: usize,
    pub absent_chunks: AbsentChunks,
}

/// One axis of the image, as the multiscales metadata names it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Axis {
    pub name: String,
    /// `space`, `time`, `channel`, another word, or empty when unstated.
    #[serde(rename = "type")]
    pub kind: String,
    pub unit: Option<String>,
}

/// One multiscale level (a Zarr array), from its metadata.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Level {
    /// Path of the array in the store (`0`, `s0` …).
    pub path: String,
    /// Spatial dims, x fastest (z = 1 for a 2D image).
    pub dims: [usize; 3],
    /// Spacing and origin of x, y, z in the axes' unit.
    pub spacing: [f64; 3],
    pub origin: [f64; 3],
    /// The array's shape in its own axis order (slowest first, as the metadata lists it).
    pub shape: Vec<u64>,
    /// Chunk shape (of chunk 0) in the array's axis order.
    pub chunk_shape: Vec<u64>,
    /// Chunks per axis, in the array's axis order.
    pub chunk_grid: Vec<u64>,
    /// numpy-style sample type (`uint16`, `float32` …).
    pub data_type: String,
    /// Bytes of the decoded spatial volume in memory (after type conversion).
    pub bytes: u64,
}

/// What the store's metadata says, before any chunk is read.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Store {
    /// Zarr format (2 or 3).
    pub zarr_format: u8,
    /// NGFF version (`0.4`, `0.5`), or `none` for a plain array.
    pub ngff: String,
    pub axes: Vec<Axis>,
    /// Finest first, as `datasets` lists them.
    pub levels: Vec<Level>,
    /// Unit of the spatial axes (`micrometer` …), `None` if unstated.
    pub unit: Option<String>,
    #[serde(skip)]
    root: PathBuf,
    #[serde(skip)]
    disk: Vec<DiskType>,
    notes: Vec<String>,
}

/// The chunks of the level read: their grid, how many exist, the fill value.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ChunkReport {
    /// Level index read and its path.
    pub level: usize,
    pub path: String,
    /// Chunks that intersect the region read (the spatial volume at the chosen t / c).
    pub total: u64,
    pub absent: u64,
    pub fill_value: f64,
}

/// Whether a folder is a Zarr store or array (holds `.zattrs`, `.zgroup`, `.zarray` or
/// `zarr.json`).
pub fn is_zarr_dir(dir: &Path) -> bool {
    [".zattrs", ".zgroup", ".zarray", "zarr.json"]
        .iter()
        .any(|f| dir.join(f).is_file())
}

/// A metadata file's name, for format detection from a path such as `img.zarr/zarr.json`.
pub(crate) fn is_metadata_name(name: &str) -> bool {
    matches!(name, ".zattrs" | ".zgroup" | ".zarray" | "zarr.json")
}

/// Reads one level of an OME-Zarr store as a field (see the module docs for the choices).
/// The same as [`super::load`] on a Zarr folder; `opts.zarr` picks level, channel and what
/// absent chunks mean, `opts.frame` the time point.
pub fn read_ome_zarr(path: &Path, opts: &LoadOptions) -> Result<Loaded, IoError> {
    let mut o = *opts;
    o.format = Some(Format::OmeZarr);
    super::formats::load(path, &o)
}

/// Reads the store's metadata (every level's array metadata, no chunk).
pub fn inspect(path: &Path) -> Result<Store, IoError> {
    let root = store_root(path);
    let mut notes = Vec::new();
    let (fmt, attrs_file, attrs) = root_metadata(&root)?;
    let Some(attrs) = attrs else {
        // A plain array at the root.
        return plain_array(&root, fmt, notes);
    };
    let (ms_file, ms, ngff, prefix) = match find_multiscales(&root, fmt, &attrs_file, &attrs)? {
        Some(found) => found,
        None => {
            return Err(IoError::invalid(
                &attrs_file,
                "no OME `multiscales` in the attributes (not an OME-Zarr image; open one of its arrays' folders to read a plain Zarr array)",
            ))
        }
    };
    if !prefix.is_empty() {
        notes.push(format!(
            "bioformats2raw layout: image `{prefix}` of the store read"
        ));
    }
    let list = ms
        .as_array()
        .filter(|a| !a.is_empty())
        .ok_or_else(|| IoError::invalid(&ms_file, "`multiscales` must be a non-empty list"))?;
    if list.len() > 1 {
        notes.push(format!(
            "{} multiscale images in the store: the first (`{}`) read",
            list.len(),
            list[0].get("name").and_then(Json::as_str).unwrap_or("")
        ));
    }
    let m = &list[0];
    let at = |what: &str| format!("multiscales[0].{what}");
    let ngff = ngff
        .or_else(|| m.get("version").and_then(Json::as_str).map(String::from))
        .unwrap_or_else(|| "unstated".into());
    let datasets = m
        .get("datasets")
        .and_then(Json::as_array)
        .filter(|d| !d.is_empty())
        .ok_or_else(|| {
            IoError::invalid(
                &ms_file,
                format!("{}: a non-empty list of levels is required", at("datasets")),
            )
        })?;
    let axes_json = m.get("axes");
    let level_tf = match m.get("coordinateTransformations") {
        None | Some(Json::Null) => None,
        Some(t) => Some((t, at("coordinateTransformations"))),
    };
    let store = Arc::new(
        FilesystemStore::new(&root)
            .map_err(|e| IoError::invalid(&root, format!("cannot open the store: {e}")))?,
    );
    let mut levels = Vec::new();
    let mut disks = Vec::new();
    let mut axes: Option<Vec<Axis>> = None;
    for (k, d) in datasets.iter().enumerate() {
        let rel = d.get("path").and_then(Json::as_str).ok_or_else(|| {
            IoError::invalid(
                &ms_file,
                format!(
                    "{}: `path` (a string) is required",
                    at(&format!("datasets[{k}]"))
                ),
            )
        })?;
        let full = if prefix.is_empty() {
            rel.to_string()
        } else {
            format!("{prefix}/{rel}")
        };
        let (array, ndim) = open_array(&root, &store, &full, fmt)?;
        let ax = match &axes {
            Some(a) => a.clone(),
            None => {
                let a = parse_axes(&ms_file, axes_json, ndim)?;
                axes = Some(a.clone());
                a
            }
        };
        if ax.len() != ndim {
            return Err(IoError::invalid(
                &ms_file,
                format!(
                    "{}: {} axes, but level `{full}` has {ndim} dimensions",
                    at("axes"),
                    ax.len()
                ),
            ));
        }
        let (scale, trans) = transforms(
            &ms_file,
            d.get("coordinateTransformations"),
            &at(&format!("datasets[{k}].coordinateTransformations")),
            ndim,
        )?;
        let (ms_scale, ms_trans) = match level_tf {
            Some((t, ref w)) => transforms(&ms_file, Some(t), w, ndim)?,
            None => (vec![1.0; ndim], vec![0.0; ndim]),
        };
        let (lvl, disk) = level(&root, &full, &array, &ax, |a| {
            (ms_scale[a] * scale[a], ms_scale[a] * trans[a] + ms_trans[a])
        })?;
        levels.push(lvl);
        disks.push(disk);
    }
    let axes = axes.unwrap_or_default();
    let unit = spatial_unit(&axes);
    Ok(Store {
        zarr_format: fmt,
        ngff,
        axes,
        levels,
        unit,
        root,
        disk: disks,
        notes,
    })
}

/// The store folder for a path that may name one of its metadata files.
fn store_root(path: &Path) -> PathBuf {
    match path.file_name().and_then(|n| n.to_str()) {
        Some(n) if path.is_file() && is_metadata_name(n) => path
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf),
        _ => path.to_path_buf(),
    }
}

/// Reads a JSON metadata file: `None` when absent, a `line:col` error when it does not parse.
fn read_json(file: &Path) -> Result<Option<(Vec<u8>, Json)>, IoError> {
    let bytes = match std::fs::read(file) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(IoError::os(file, e)),
    };
    let v: Json = serde_json::from_slice(&bytes).map_err(|e| json_err(file, &e))?;
    Ok(Some((bytes, v)))
}

fn json_err(file: &Path, e: &serde_json::Error) -> IoError {
    // serde_json appends " at line L column C" to its message; the error carries both.
    let msg = e.to_string();
    let msg = msg
        .rsplit_once(" at line ")
        .map_or(msg.as_str(), |(m, _)| m)
        .to_string();
    IoError::syntax(file, e.line().max(1), e.column().max(1), msg)
}

/// The root's Zarr format, attributes file and attributes (`None` for a plain array root).
fn root_metadata(root: &Path) -> Result<(u8, PathBuf, Option<Json>), IoError> {
    let v3 = root.join("zarr.json");
    if let Some((_, j)) = read_json(&v3)? {
        return match j.get("node_type").and_then(Json::as_str) {
            Some("group") => Ok((
                3,
                v3,
                Some(j.get("attributes").cloned().unwrap_or(Json::Null)),
            )),
            Some("array") => Ok((3, v3, None)),
            other => Err(IoError::invalid(
                &v3,
                format!("`node_type` must be \"group\" or \"array\", found {other:?}"),
            )),
        };
    }
    let attrs = root.join(".zattrs");
    let zarray = root.join(".zarray");
    if zarray.is_file() {
        return Ok((2, zarray, None));
    }
    match read_json(&attrs)? {
        Some((_, j)) => Ok((2, attrs, Some(j))),
        None if root.join(".zgroup").is_file() => Err(IoError::invalid(
            root,
            "a Zarr v2 group without .zattrs: no OME `multiscales` to read",
        )),
        None => Err(IoError::invalid(
            root,
            "not a Zarr store: no zarr.json, .zattrs, .zgroup or .zarray in this folder",
        )),
    }
}

type Multiscales = (PathBuf, Json, Option<String>, String);

/// The `multiscales` list (file, value, NGFF version if stated at `ome`, path prefix) of the
/// root, or of image `0` of a bioformats2raw store.
fn find_multiscales(
    root: &Path,
    fmt: u8,
    file: &Path,
    attrs: &Json,
) -> Result<Option<Multiscales>, IoError> {
    let (ome, ver) = match attrs.get("ome") {
        Some(o) => (o, o.get("version").and_then(Json::as_str).map(String::from)),
        None => (attrs, None),
    };
    if let Some(ms) = ome.get("multiscales") {
        return Ok(Some((file.to_path_buf(), ms.clone(), ver, String::new())));
    }
    if ome.get("bioformats2raw.layout").is_some() {
        let sub = root.join("0");
        let f = if fmt == 3 {
            sub.join("zarr.json")
        } else {
            sub.join(".zattrs")
        };
        if let Some((_, j)) = read_json(&f)? {
            let a = if fmt == 3 {
                j.get("attributes").cloned().unwrap_or(Json::Null)
            } else {
                j
            };
            let (o, v) = match a.get("ome") {
                Some(o) => (
                    o.clone(),
                    o.get("version").and_then(Json::as_str).map(String::from),
                ),
                None => (a, None),
            };
            if let Some(ms) = o.get("multiscales") {
                return Ok(Some((f, ms.clone(), v.or(ver), "0".into())));
            }
        }
    }
    Ok(None)
}

fn parse_axes(file: &Path, axes: Option<&Json>, ndim: usize) -> Result<Vec<Axis>, IoError> {
    let bad = |msg: String| IoError::invalid(file, format!("multiscales[0].axes: {msg}"));
    let Some(axes) = axes else {
        // NGFF 0.1 / 0.2: always t, c, z, y, x (the last `ndim` of them).
        let all = ["t", "c", "z", "y", "x"];
        if ndim > 5 {
            return Err(bad(format!(
                "absent, and the arrays have {ndim} dimensions"
            )));
        }
        return Ok(all[5 - ndim..]
            .iter()
            .map(|n| Axis {
                name: n.to_string(),
                kind: String::new(),
                unit: None,
            })
            .collect());
    };
    let list = axes
        .as_array()
        .ok_or_else(|| bad("must be a list".into()))?;
    list.iter()
        .enumerate()
        .map(|(i, a)| match a {
            // NGFF 0.3: a list of names.
            Json::String(n) => Ok(Axis {
                name: n.clone(),
                kind: String::new(),
                unit: None,
            }),
            Json::Object(o) => Ok(Axis {
                name: o
                    .get("name")
                    .and_then(Json::as_str)
                    .ok_or_else(|| bad(format!("[{i}] has no `name`")))?
                    .to_string(),
                kind: o
                    .get("type")
                    .and_then(Json::as_str)
                    .unwrap_or("")
                    .to_string(),
                unit: o.get("unit").and_then(Json::as_str).map(String::from),
            }),
            _ => Err(bad(format!("[{i}] must be an object or a name"))),
        })
        .collect()
}

/// Scale and translation of a `coordinateTransformations` list (identity when absent).
fn transforms(
    file: &Path,
    t: Option<&Json>,
    at: &str,
    ndim: usize,
) -> Result<(Vec<f64>, Vec<f64>), IoError> {
    let mut scale = vec![1.0; ndim];
    let mut trans = vec![0.0; ndim];
    let Some(t) = t else {
        return Ok((scale, trans));
    };
    let bad = |msg: String| IoError::invalid(file, format!("{at}: {msg}"));
    let list = t.as_array().ok_or_else(|| bad("must be a list".into()))?;
    for (i, tf) in list.iter().enumerate() {
        let kind = tf.get("type").and_then(Json::as_str).unwrap_or("");
        let values = |key: &str| -> Result<Vec<f64>, IoError> {
            if tf.get("path").is_some() && tf.get(key).is_none() {
                return Err(IoError::unsupported(
                    file,
                    format!("{at}[{i}]: a {kind} stored in a separate array (`path`)"),
                ));
            }
            let v = tf
                .get(key)
                .and_then(Json::as_array)
                .ok_or_else(|| bad(format!("[{i}] ({kind}) has no `{key}` list")))?;
            if v.len() != ndim {
                return Err(bad(format!(
                    "[{i}] ({kind}) has {} values for {ndim} axes",
                    v.len()
                )));
            }
            v.iter()
                .map(|x| {
                    x.as_f64()
                        .filter(|f| f.is_finite())
                        .ok_or_else(|| bad(format!("[{i}] ({kind}): `{x}` is not a finite number")))
                })
                .collect()
        };
        match kind {
            "identity" => {}
            "scale" => {
                let s = values("scale")?;
                for (a, x) in s.into_iter().enumerate() {
                    // A later scale also scales an earlier translation.
                    scale[a] *= x;
                    trans[a] *= x;
                }
            }
            "translation" => {
                for (a, x) in values("translation")?.into_iter().enumerate() {
                    trans[a] += x;
                }
            }
            other => {
                return Err(IoError::unsupported(
                    file,
                    format!("{at}[{i}]: transformation type `{other}` (known: scale, translation, identity)"),
                ))
            }
        }
    }
    Ok((scale, trans))
}

/// The array metadata file of a node (v2 `.zarray`, v3 `zarr.json`).
fn array_meta_file(root: &Path, rel: &str, fmt: u8) -> PathBuf {
    let dir = if rel.is_empty() {
        root.to_path_buf()
    } else {
        root.join(rel)
    };
    dir.join(if fmt == 3 { "zarr.json" } else { ".zarray" })
}

type FsArray = Array<FilesystemStore>;

/// Opens the array at `rel` (checked to stay inside the store), after checking its metadata
/// file parses (errors with `line:col`).
fn open_array(
    root: &Path,
    store: &Arc<FilesystemStore>,
    rel: &str,
    fmt: u8,
) -> Result<(FsArray, usize), IoError> {
    let file = array_meta_file(root, rel, fmt);
    if rel.split('/').any(|c| c == ".." || c == ".")
        || rel.starts_with('/')
        || rel.contains('\\')
        || rel.contains('\0')
    {
        return Err(IoError::invalid(
            root,
            format!("level path `{rel}` leaves the store or is not a relative path"),
        ));
    }
    let Some((bytes, _)) = read_json(&file)? else {
        return Err(IoError::invalid(
            &file,
            format!("missing: level `{rel}` has no array metadata"),
        ));
    };
    // The schema, with serde's line:col.
    let parsed = if fmt == 3 {
        serde_json::from_slice::<zarrs::array::ArrayMetadataV3>(&bytes).map(|_| ())
    } else {
        serde_json::from_slice::<zarrs::array::ArrayMetadataV2>(&bytes).map(|_| ())
    };
    parsed.map_err(|e| json_err(&file, &e))?;
    let node = format!("/{}", rel.trim_end_matches('/'));
    let node = if node == "/" { "/".to_string() } else { node };
    let array = Array::open(store.clone(), &node).map_err(|e| {
        let msg = e.to_string();
        if msg.contains("unsupported") || msg.contains("not supported") || msg.contains("unknown") {
            IoError::unsupported(&file, format!("{msg} (this build reads codecs: {CODECS})"))
        } else {
            IoError::invalid(&file, msg)
        }
    })?;
    let ndim = array.dimensionality();
    if ndim == 0 {
        return Err(IoError::invalid(
            &file,
            "a 0-dimensional array is not an image",
        ));
    }
    Ok((array, ndim))
}

/// Indices of the array's x, y and (if any) z axes.
fn spatial_axes(file: &Path, axes: &[Axis]) -> Result<(usize, usize, Option<usize>), IoError> {
    let find = |n: &str| axes.iter().position(|a| a.name.eq_ignore_ascii_case(n));
    if let (Some(x), Some(y)) = (find("x"), find("y")) {
        return Ok((x, y, find("z")));
    }
    // Other names: the axes of type `space`, the last fastest.
    let sp: Vec<usize> = (0..axes.len())
        .filter(|&i| axes[i].kind == "space")
        .collect();
    match sp.len() {
        2 => Ok((sp[1], sp[0], None)),
        3 => Ok((sp[2], sp[1], Some(sp[0]))),
        n => Err(IoError::invalid(
            file,
            format!(
                "axes {}: need x and y (and z), or 2 or 3 axes of type `space`; found {n}",
                axis_names(axes)
            ),
        )),
    }
}

fn axis_names(axes: &[Axis]) -> String {
    axes.iter()
        .map(|a| a.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

fn spatial_unit(axes: &[Axis]) -> Option<String> {
    let units: Vec<&str> = axes
        .iter()
        .filter(|a| {
            a.kind == "space" || ["x", "y", "z"].contains(&a.name.to_ascii_lowercase().as_str())
        })
        .filter_map(|a| a.unit.as_deref())
        .collect();
    let first = *units.first()?;
    if units.iter().all(|u| *u == first) {
        Some(first.to_string())
    } else {
        Some(format!("{first} (axes differ: {})", units.join(", ")))
    }
}

fn disk_of(file: &Path, array: &FsArray) -> Result<DiskType, IoError> {
    use zarrs::array::data_type::*;
    let dt = array.data_type();
    Ok(if dt.is::<UInt8DataType>() {
        DiskType::U8
    } else if dt.is::<Int8DataType>() {
        DiskType::I8
    } else if dt.is::<UInt16DataType>() {
        DiskType::U16
    } else if dt.is::<Int16DataType>() {
        DiskType::I16
    } else if dt.is::<UInt32DataType>() {
        DiskType::U32
    } else if dt.is::<Int32DataType>() {
        DiskType::I32
    } else if dt.is::<UInt64DataType>() {
        DiskType::U64
    } else if dt.is::<Int64DataType>() {
        DiskType::I64
    } else if dt.is::<Float32DataType>() {
        DiskType::F32
    } else if dt.is::<Float64DataType>() {
        DiskType::F64
    } else {
        return Err(IoError::unsupported(
            file,
            format!(
                "data type `{}`: images of (u)int8/16/32/64, float32 or float64 are read",
                type_name(array)
            ),
        ));
    })
}

/// Byte order of the stored samples: v2 `dtype` `>…`, or a v3 `bytes` codec with
/// `endian: big` (little otherwise).
fn byte_order(array: &FsArray) -> ByteOrder {
    let j = match array.metadata() {
        zarrs::array::ArrayMetadata::V3(m) => serde_json::to_value(m),
        zarrs::array::ArrayMetadata::V2(m) => serde_json::to_value(m),
    }
    .unwrap_or(Json::Null);
    let v2_big = j["dtype"].as_str().is_some_and(|d| d.starts_with('>'));
    let v3_big = j["codecs"].as_array().is_some_and(|c| {
        c.iter()
            .any(|c| c["name"] == "bytes" && c["configuration"]["endian"] == "big")
    });
    if v2_big || v3_big {
        ByteOrder::Big
    } else {
        ByteOrder::Little
    }
}

fn type_name(array: &FsArray) -> String {
    match array.metadata() {
        zarrs::array::ArrayMetadata::V3(m) => m.data_type.name().to_string(),
        zarrs::array::ArrayMetadata::V2(m) => format!("{:?}", m.dtype),
    }
}

/// The level's geometry; `world(a)` gives (scale, translation) of array axis `a`.
fn level(
    root: &Path,
    rel: &str,
    array: &FsArray,
    axes: &[Axis],
    world: impl Fn(usize) -> (f64, f64),
) -> Result<(Level, DiskType), IoError> {
    let fmt = match array.metadata() {
        zarrs::array::ArrayMetadata::V3(_) => 3,
        zarrs::array::ArrayMetadata::V2(_) => 2,
    };
    let file = array_meta_file(root, rel, fmt);
    let disk = disk_of(&file, array)?;
    let (x, y, z) = spatial_axes(&file, axes)?;
    let shape = array.shape().to_vec();
    let to_usize = |a: usize| usize::try_from(shape[a]).ok();
    let dims = [to_usize(x), to_usize(y), z.map_or(Some(1), to_usize)];
    let [Some(nx), Some(ny), Some(nz)] = dims else {
        return Err(IoError::invalid(
            &file,
            format!("shape {shape:?} overflows"),
        ));
    };
    if nx == 0 || ny == 0 || nz == 0 {
        return Err(IoError::invalid(
            &file,
            format!("shape {shape:?} has an empty spatial axis"),
        ));
    }
    if let Some(a) = shape.iter().position(|&s| s == 0) {
        return Err(IoError::invalid(
            &file,
            format!("shape {shape:?}: axis `{}` is empty", axes[a].name),
        ));
    }
    let size = disk.voxel_type().size() as u64;
    let bytes = (nx as u64)
        .checked_mul(ny as u64)
        .and_then(|v| v.checked_mul(nz as u64))
        .and_then(|v| v.checked_mul(size))
        .ok_or_else(|| IoError::invalid(&file, format!("shape {shape:?} overflows")))?;
    let mut spacing = [1.0; 3];
    let mut origin = [0.0; 3];
    for (k, a) in [Some(x), Some(y), z].into_iter().enumerate() {
        if let Some(a) = a {
            let (s, t) = world(a);
            if !(s.is_finite() && s > 0.0 && t.is_finite()) {
                return Err(IoError::invalid(
                    &file,
                    format!(
                        "axis `{}`: scale {s} and translation {t} must be finite, the scale > 0",
                        axes[a].name
                    ),
                ));
            }
            spacing[k] = s;
            origin[k] = t;
        }
    }
    let zero = vec![0u64; shape.len()];
    let chunk_shape = array
        .chunk_shape(&zero)
        .map(|c| c.iter().map(|n| n.get()).collect())
        .map_err(|e| IoError::invalid(&file, e.to_string()))?;
    Ok((
        Level {
            path: rel.to_string(),
            dims: [nx, ny, nz],
            spacing,
            origin,
            chunk_grid: array.chunk_grid_shape().to_vec(),
            shape,
            chunk_shape,
            data_type: disk.name().to_string(),
            bytes,
        },
        disk,
    ))
}

/// A plain Zarr array at the root (no OME metadata): axes from `dimension_names` (v3), else
/// the last dims read as z, y, x; spacing 1.
fn plain_array(root: &Path, fmt: u8, mut notes: Vec<String>) -> Result<Store, IoError> {
    let store = Arc::new(
        FilesystemStore::new(root)
            .map_err(|e| IoError::invalid(root, format!("cannot open the store: {e}")))?,
    );
    let (array, ndim) = open_array(root, &store, "", fmt)?;
    let names: Option<Vec<String>> = array.dimension_names().as_ref().and_then(|d| {
        d.iter()
            .map(|n| n.as_ref().map(|s| s.to_string()))
            .collect::<Option<Vec<_>>>()
    });
    let all = ["t", "c", "z", "y", "x"];
    let axes: Vec<Axis> = match names {
        Some(n) if n.iter().any(|s| s == "x") && n.iter().any(|s| s == "y") => n
            .into_iter()
            .map(|name| Axis {
                name,
                kind: String::new(),
                unit: None,
            })
            .collect(),
        _ if (2..=5).contains(&ndim) => all[5 - ndim..]
            .iter()
            .map(|n| Axis {
                name: n.to_string(),
                kind: String::new(),
                unit: None,
            })
            .collect(),
        _ => {
            return Err(IoError::invalid(
                array_meta_file(root, "", fmt),
                format!("a plain {ndim}-dimensional array without axis names: 2 to 5 dimensions (…, z, y, x) are read"),
            ))
        }
    };
    notes.push(format!(
        "plain Zarr v{fmt} array (no OME multiscales): axes read as {}, spacing 1",
        axis_names(&axes)
    ));
    let (lvl, disk) = level(root, "", &array, &axes, |_| (1.0, 0.0))?;
    Ok(Store {
        zarr_format: fmt,
        ngff: "none".into(),
        axes,
        levels: vec![lvl],
        unit: None,
        root: root.to_path_buf(),
        disk: vec![disk],
        notes,
    })
}

fn fmt_bytes(b: u64) -> String {
    if b >= 1 << 30 {
        format!("{:.1} GiB", b as f64 / (1u64 << 30) as f64)
    } else if b >= 1 << 20 {
        format!("{:.1} MiB", b as f64 / (1u64 << 20) as f64)
    } else {
        format!("{b} B")
    }
}

/// The level to read: explicit, else the finest within the budget, else the finest; then
/// checked against the memory cap.
fn choose_level(s: &Store, z: &ZarrParams, cap: u64) -> Result<usize, IoError> {
    let sizes = || {
        s.levels
            .iter()
            .enumerate()
            .map(|(i, l)| {
                format!(
                    "{i}: {} = {}",
                    common::dims_str(&l.dims),
                    fmt_bytes(l.bytes)
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    };
    let k = match (z.level, z.max_level_bytes) {
        (Some(k), _) if k >= s.levels.len() => {
            return Err(IoError::invalid(
                &s.root,
                format!(
                    "level {k} requested but the image has {} level(s) ({})",
                    s.levels.len(),
                    sizes()
                ),
            ))
        }
        (Some(k), _) => k,
        (None, Some(b)) => s.levels.iter().position(|l| l.bytes <= b).ok_or_else(|| {
            IoError::invalid(
                &s.root,
                format!(
                    "no level fits the budget of {b} bytes (max_level_bytes); levels: {}",
                    sizes()
                ),
            )
        })?,
        (None, None) => 0,
    };
    let need = s.levels[k].bytes;
    if need > cap {
        let coarser = s.levels.len() > k + 1;
        if coarser {
            return Err(IoError::invalid(
                &s.root,
                format!(
                    "level {k} needs {need} bytes of memory, more than the cap of {cap} bytes: pick a coarser level with `zarr.level` or `zarr.max_level_bytes` (levels: {})",
                    sizes()
                ),
            ));
        }
        return Err(IoError::TooLarge {
            path: s.root.clone(),
            needed: need,
            cap,
        });
    }
    Ok(k)
}

/// One sample type converted to the field's storage type, counting values f32 cannot hold.
trait Sample: zarrs::array::ElementOwned + bytemuck::Pod + Send + Sync {
    type Out: Copy;
    fn as_f64(self) -> f64;
    fn conv(self, inexact: &mut u64) -> Self::Out;
    fn wrap(v: Vec<Self::Out>) -> Voxels;
}

macro_rules! same {
    ($t:ty, $o:ty, $variant:ident) => {
        impl Sample for $t {
            type Out = $o;
            fn as_f64(self) -> f64 {
                self as f64
            }
            fn conv(self, _: &mut u64) -> $o {
                <$o>::from(self)
            }
            fn wrap(v: Vec<$o>) -> Voxels {
                Voxels::$variant(v)
            }
        }
    };
}
same!(u8, u8, U8);
same!(i8, i16, I16);
same!(u16, u16, U16);
same!(i16, i16, I16);

macro_rules! to_f32 {
    ($t:ty) => {
        impl Sample for $t {
            type Out = f32;
            fn as_f64(self) -> f64 {
                self as f64
            }
            #[allow(clippy::cast_lossless)]
            fn conv(self, inexact: &mut u64) -> f32 {
                let y = self as f64;
                let z = y as f32;
                if y.is_finite() && f64::from(z) != y {
                    *inexact += 1;
                }
                z
            }
            fn wrap(v: Vec<f32>) -> Voxels {
                Voxels::F32(v)
            }
        }
    };
}
to_f32!(u32);
to_f32!(i32);
to_f32!(u64);
to_f32!(i64);
to_f32!(f32);
to_f32!(f64);

/// The region read: per array axis the index range, and the output stride of each axis.
struct Region {
    lo: Vec<u64>,
    hi: Vec<u64>,
    stride: Vec<usize>,
}

/// Copies the part of a decoded chunk (C order, `cstart` + `cshape`) inside the region.
fn place<T: Sample>(
    chunk: &[T],
    cstart: &[u64],
    cshape: &[u64],
    r: &Region,
    out: &mut [T::Out],
    inexact: &mut u64,
) {
    let n = cshape.len();
    let mut lo = vec![0u64; n];
    let mut hi = vec![0u64; n];
    for d in 0..n {
        lo[d] = r.lo[d].max(cstart[d]);
        hi[d] = r.hi[d].min(cstart[d].saturating_add(cshape[d]));
        if lo[d] >= hi[d] {
            return;
        }
    }
    // C-order strides of the chunk.
    let mut cstride = vec![1usize; n];
    for d in (0..n.saturating_sub(1)).rev() {
        cstride[d] = cstride[d + 1] * cshape[d + 1] as usize;
    }
    let last = n - 1;
    let mut idx = lo.clone();
    loop {
        let mut src = 0usize;
        let mut dst = 0usize;
        for d in 0..last {
            src += (idx[d] - cstart[d]) as usize * cstride[d];
            dst += (idx[d] - r.lo[d]) as usize * r.stride[d];
        }
        let s0 = src + (lo[last] - cstart[last]) as usize;
        let d0 = dst + (lo[last] - r.lo[last]) as usize * r.stride[last];
        let len = (hi[last] - lo[last]) as usize;
        let row = &chunk[s0..s0 + len];
        if r.stride[last] == 1 {
            for (o, &v) in out[d0..d0 + len].iter_mut().zip(row) {
                *o = v.conv(inexact);
            }
        } else {
            for (k, &v) in row.iter().enumerate() {
                out[d0 + k * r.stride[last]] = v.conv(inexact);
            }
        }
        // Next row (odometer over all but the last axis).
        let mut d = last;
        loop {
            if d == 0 {
                return;
            }
            d -= 1;
            idx[d] += 1;
            if idx[d] < hi[d] {
                break;
            }
            idx[d] = lo[d];
        }
    }
}

/// What [`read_level`] found besides the voxels.
struct ReadReport {
    chunks: ChunkReport,
    inexact: u64,
}

#[allow(clippy::too_many_arguments)]
fn read_level<T: Sample>(
    root: &Path,
    array: &FsArray,
    level_index: usize,
    level: &Level,
    region: &Region,
    n: usize,
    zp: &ZarrParams,
    opts: &LoadOptions,
    cap: u64,
) -> Result<(Voxels, ReadReport), IoError> {
    let fill_bytes = array.fill_value().as_ne_bytes();
    let mut a = vec![0u8; std::mem::size_of::<T>()];
    let k = a.len().min(fill_bytes.len());
    a[..k].copy_from_slice(&fill_bytes[..k]);
    let fill_t: T = bytemuck::pod_read_unaligned(&a);
    let fill_v = fill_t.as_f64();
    let mut inexact = 0u64;
    let fill: T::Out = fill_t.conv(&mut inexact);
    inexact = 0;
    let ranges: Vec<_> = region
        .lo
        .iter()
        .zip(&region.hi)
        .map(|(&a, &b)| a..b)
        .collect();
    let file = array_meta_file(
        root,
        &level.path,
        if matches!(array.metadata(), zarrs::array::ArrayMetadata::V3(_)) {
            3
        } else {
            2
        },
    );
    let chunks = array
        .chunks_in_array_subset(&ArraySubset::new_with_ranges(&ranges))
        .map_err(|e| IoError::invalid(&file, e.to_string()))?
        .ok_or_else(|| IoError::invalid(&file, "the chunk grid does not cover the array"))?;
    let total: u64 = chunks.shape().iter().product();
    // Which chunks exist (one stat each), before anything is decoded.
    let store = array.storage();
    let mut present = Vec::new();
    let mut absent = 0u64;
    let mut first_absent = None;
    for idx in &chunks.indices() {
        let key = array.chunk_key(&idx);
        match store.size_key(&key) {
            Ok(Some(_)) => present.push(idx),
            Ok(None) => {
                absent += 1;
                first_absent.get_or_insert(key);
            }
            Err(e) => {
                return Err(IoError::invalid(
                    chunk_file(root, &key),
                    format!("chunk `{key}`: {e}"),
                ))
            }
        }
    }
    if absent > 0 && zp.absent_chunks == AbsentChunks::Fail {
        return Err(IoError::invalid(
            &file,
            format!(
                "{absent} of {total} chunks absent (first: `{}`), and absent_chunks is Fail (an absent chunk means all fill value {})",
                first_absent.map(|k| k.to_string()).unwrap_or_default(),
                fmt_num(fill_v)
            ),
        ));
    }
    let mut out: Vec<T::Out> = vec![fill; n];
    let total_present = present.len().max(1);
    for (done, idx) in present.iter().enumerate() {
        if opts.cancel.is_some_and(|c| c()) {
            return Err(IoError::Cancelled {
                path: root.to_path_buf(),
            });
        }
        let key = array.chunk_key(idx);
        let sub = array
            .chunk_subset(idx)
            .map_err(|e| IoError::invalid(chunk_file(root, &key), format!("chunk `{key}`: {e}")))?;
        // The decoded chunk must fit in memory before the codec allocates it.
        let elems = sub
            .shape()
            .iter()
            .try_fold(1u64, |a, &s| a.checked_mul(s))
            .and_then(|e| e.checked_mul(std::mem::size_of::<T>() as u64));
        match elems {
            Some(b) if b <= cap => {}
            _ => {
                return Err(IoError::invalid(
                    &file,
                    format!(
                        "chunk shape {:?} needs more than the memory cap of {cap} bytes to decode",
                        sub.shape()
                    ),
                ))
            }
        }
        let data: Vec<T> = match array.retrieve_chunk_if_exists::<Vec<T>>(idx) {
            Ok(Some(d)) => d,
            Ok(None) => {
                // Removed since the existence check: the spec's fill value, counted.
                absent += 1;
                continue;
            }
            Err(e) => {
                return Err(IoError::invalid(
                    chunk_file(root, &key),
                    format!(
                        "chunk `{key}` of level `{}` does not decode: {e}",
                        level.path
                    ),
                ))
            }
        };
        let expect: u64 = sub.shape().iter().product();
        if data.len() as u64 != expect {
            return Err(IoError::invalid(
                chunk_file(root, &key),
                format!(
                    "chunk `{key}` decodes to {} samples, its shape {:?} holds {expect}",
                    data.len(),
                    sub.shape()
                ),
            ));
        }
        place(
            &data,
            sub.start(),
            sub.shape(),
            region,
            &mut out,
            &mut inexact,
        );
        if let Some(p) = opts.progress {
            p((done + 1) as f32 / total_present as f32);
        }
    }
    Ok((
        T::wrap(out),
        ReadReport {
            chunks: ChunkReport {
                level: level_index,
                path: level.path.clone(),
                total,
                absent,
                fill_value: fill_v,
            },
            inexact,
        },
    ))
}

/// Chunk files of a level whose indices fall outside its chunk grid: a shape smaller than
/// what was written (or stray files). Keys are read as `[c/|c.]i<sep>j<sep>k` with `.` or
/// `/` separators; other file names are not chunks. Stops after `limit` entries.
fn chunks_outside_grid(dir: &Path, grid: &[u64], limit: usize) -> u64 {
    let mut outside = 0u64;
    let mut seen = 0usize;
    let mut stack = vec![(dir.to_path_buf(), String::new(), 0usize)];
    while let Some((d, rel, depth)) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            seen += 1;
            if seen > limit {
                return outside;
            }
            let name = e.file_name().to_string_lossy().to_string();
            if name.starts_with('.') || name == "zarr.json" {
                continue;
            }
            let key = if rel.is_empty() {
                name.clone()
            } else {
                format!("{rel}/{name}")
            };
            let Ok(ft) = e.file_type() else { continue };
            if ft.is_dir() {
                // A nested array (another level) has its own metadata: not chunks of this one.
                let p = e.path();
                if depth < grid.len() + 1 && !is_zarr_dir(&p) {
                    stack.push((p, key, depth + 1));
                }
                continue;
            }
            let k = key
                .strip_prefix("c/")
                .or_else(|| key.strip_prefix("c."))
                .unwrap_or(&key);
            let idx: Option<Vec<u64>> = k.split(['.', '/']).map(|t| t.parse().ok()).collect();
            if let Some(idx) = idx {
                if idx.len() == grid.len() && idx.iter().zip(grid).any(|(i, g)| i >= g) {
                    outside += 1;
                }
            }
        }
    }
    outside
}

fn chunk_file(root: &Path, key: &StoreKey) -> PathBuf {
    root.join(key.as_str())
}

fn fmt_num(v: f64) -> String {
    if v.is_nan() {
        "NaN".into()
    } else {
        format!("{v}")
    }
}

/// The `absent chunks` sentence of a load's notes (also what `voxflow info` prints).
pub fn absent_note(c: &ChunkReport) -> String {
    format!(
        "{} of {} chunks absent, read as fill value {}",
        c.absent,
        c.total,
        fmt_num(c.fill_value)
    )
}

/// Reads the chosen level and t / c indices; returns the parsed description (voxels decoded)
/// and the chunk report.
pub(crate) fn parse_with_report(
    path: &Path,
    opts: &LoadOptions,
) -> Result<(Parsed, Store, ChunkReport), IoError> {
    let s = inspect(path)?;
    let zp = opts.zarr;
    let cap = common::memory_cap(opts);
    let k = choose_level(&s, &zp, cap)?;
    let lvl = &s.levels[k];
    let disk = s.disk[k];
    let fmt = s.zarr_format;
    let file = array_meta_file(&s.root, &lvl.path, fmt);
    let store = Arc::new(
        FilesystemStore::new(&s.root)
            .map_err(|e| IoError::invalid(&s.root, format!("cannot open the store: {e}")))?,
    );
    let (array, ndim) = open_array(&s.root, &store, &lvl.path, fmt)?;
    let (x, y, z) = spatial_axes(&file, &s.axes)?;
    let mut notes = s.notes.clone();
    // The region: all of x, y, z; one index of every other axis.
    let mut lo = vec![0u64; ndim];
    let mut hi = lo.clone();
    let mut stride = vec![0usize; ndim];
    let mut chosen = Vec::new();
    let mut frame_used = false;
    let mut channel_used = false;
    for a in 0..ndim {
        let ax = &s.axes[a];
        if a == x || a == y || Some(a) == z {
            hi[a] = lvl.shape[a];
            stride[a] = if a == x {
                1
            } else if a == y {
                lvl.dims[0]
            } else {
                lvl.dims[0] * lvl.dims[1]
            };
            continue;
        }
        let is_t = ax.kind == "time" || ax.name.eq_ignore_ascii_case("t");
        let is_c = ax.kind == "channel" || ax.name.eq_ignore_ascii_case("c");
        let i = if is_t && !frame_used {
            frame_used = true;
            opts.frame
        } else if is_c {
            channel_used = true;
            zp.channel
        } else {
            0
        };
        let what = if is_t {
            "frame"
        } else if is_c {
            "zarr.channel"
        } else {
            "index"
        };
        if i as u64 >= lvl.shape[a] {
            return Err(IoError::invalid(
                &file,
                format!(
                    "{what} {i} requested on axis `{}`, which has {} entries",
                    ax.name, lvl.shape[a]
                ),
            ));
        }
        lo[a] = i as u64;
        hi[a] = i as u64 + 1;
        chosen.push(format!("{} = {i} of {}", ax.name, lvl.shape[a]));
    }
    if !frame_used && opts.frame > 0 {
        return Err(IoError::invalid(
            &file,
            format!(
                "frame {} requested but the image has no time axis",
                opts.frame
            ),
        ));
    }
    // As the TIFF reader says it: a channel asked of an image that has one channel.
    if !channel_used && zp.channel > 0 {
        return Err(IoError::invalid(
            &file,
            format!(
                "zarr.channel {} requested but the image has no channel axis (axes {})",
                zp.channel,
                axis_names(&s.axes)
            ),
        ));
    }
    if !chosen.is_empty() {
        notes.push(format!(
            "axes {}: {} read (set `frame` / `zarr.channel` for others)",
            axis_names(&s.axes),
            chosen.join(", ")
        ));
    }
    let region = Region { lo, hi, stride };
    let n = lvl.dims[0] * lvl.dims[1] * lvl.dims[2];
    macro_rules! read {
        ($t:ty) => {
            read_level::<$t>(&s.root, &array, k, lvl, &region, n, &zp, opts, cap)
        };
    }
    let (voxels, rep) = match disk {
        DiskType::U8 => read!(u8),
        DiskType::I8 => read!(i8),
        DiskType::U16 => read!(u16),
        DiskType::I16 => read!(i16),
        DiskType::U32 => read!(u32),
        DiskType::I32 => read!(i32),
        DiskType::U64 => read!(u64),
        DiskType::I64 => read!(i64),
        DiskType::F32 => read!(f32),
        DiskType::F64 => read!(f64),
    }?;
    notes.insert(
        0,
        format!(
            "OME-Zarr (NGFF {}, Zarr v{fmt}): level {k} of {} (`{}`), {} chunks of {} ({} per axis, {})",
            s.ngff,
            s.levels.len(),
            lvl.path,
            rep.chunks.total,
            lvl.chunk_shape
                .iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join("×"),
            lvl.chunk_grid
                .iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join("×"),
            axis_names(&s.axes),
        ),
    );
    if rep.chunks.absent > 0 {
        notes.push(absent_note(&rep.chunks));
    }
    let level_dir = file
        .parent()
        .map_or_else(|| s.root.clone(), Path::to_path_buf);
    let outside = chunks_outside_grid(&level_dir, &lvl.chunk_grid, 1_000_000);
    if outside > 0 {
        notes.push(format!(
            "{outside} chunk file(s) in `{}` lie outside the chunk grid {:?} of shape {:?}: ignored (the shape may be smaller than what was written)",
            level_dir.display(),
            lvl.chunk_grid,
            lvl.shape
        ));
    }
    if rep.inexact > 0 {
        notes.push(format!(
            "{} {} value(s) are not exactly representable in f32 and were rounded",
            rep.inexact,
            disk.name()
        ));
    } else if disk.voxel_type() == VoxelType::F32 && disk != DiskType::F32 {
        notes.push(format!(
            "{} samples stored as f32 (all values exact)",
            disk.name()
        ));
    }
    let parsed = Parsed {
        format: Format::OmeZarr,
        dims: lvl.dims,
        frames: 1,
        disk,
        byte_order: (disk.size() > 1).then_some(byte_order(&array)),
        spacing: lvl.spacing,
        origin: lvl.origin,
        direction: crate::data::IDENTITY3,
        orientation: "none (OME-Zarr axes x, y, z)".into(),
        rescale: None,
        payload: Payload {
            bytes: Bytes::Owned(Vec::new()),
            offset: 0,
            encoding: Encoding::Raw,
            skip: 0,
            order: ByteOrder::Little,
            file,
        },
        decoded: Some(voxels),
        unit: s.unit.clone(),
        space: None,
        notes,
    };
    Ok((parsed, s.clone(), rep.chunks))
}

pub(crate) fn parse(path: &Path, opts: &LoadOptions) -> Result<Parsed, IoError> {
    parse_with_report(path, opts).map(|(p, _, _)| p)
}

#[cfg(test)]
mod tests {
    //! Stores written here by hand (JSON text and chunk bytes, raw or gzip through flate2),
    //! independent of the reader; the fixtures in tests/data come from zarr-python and
    //! ome-zarr-py (see tests/data/make_zarr_fixtures.py).
    use super::super::common::Rng;
    use super::super::formats::load;
    use super::super::info::info;
    use super::*;
    use std::io::Write;

    fn fresh_dir(tag: &str) -> PathBuf {
        use std::sync::atomic::{AtomicUsize, Ordering};
        static N: AtomicUsize = AtomicUsize::new(0);
        let d = std::env::temp_dir().join(format!(
            "voxflow-zarr-{tag}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn gz(b: &[u8]) -> Vec<u8> {
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        e.write_all(b).unwrap();
        e.finish().unwrap()
    }

    /// Value of voxel (x, y, z) in the hand-written u16 stores.
    fn val(x: u64, y: u64, z: u64) -> u16 {
        (1000 + x + 10 * y + 100 * z) as u16
    }

    /// A v2 array at `dir/rel`, u16 z, y, x = `shape`, chunks `ch`, `.` separated keys;
    /// chunks listed in `skip` are not written. `gzip` picks the compressor.
    fn write_v2_u16(
        dir: &Path,
        rel: &str,
        shape: [u64; 3],
        ch: [u64; 3],
        gzip: bool,
        skip: &[[u64; 3]],
    ) {
        let a = dir.join(rel);
        std::fs::create_dir_all(&a).unwrap();
        let comp = if gzip {
            r#"{"id": "gzip", "level": 1}"#
        } else {
            "null"
        };
        std::fs::write(
            a.join(".zarray"),
            format!(
                "{{\n  \"zarr_format\": 2,\n  \"shape\": {shape:?},\n  \"chunks\": {ch:?},\n  \"dtype\": \"<u2\",\n  \"compressor\": {comp},\n  \"fill_value\": 7,\n  \"order\": \"C\",\n  \"filters\": null\n}}\n"
            ),
        )
        .unwrap();
        let grid: Vec<u64> = (0..3).map(|d| shape[d].div_ceil(ch[d])).collect();
        for cz in 0..grid[0] {
            for cy in 0..grid[1] {
                for cx in 0..grid[2] {
                    if skip.contains(&[cz, cy, cx]) {
                        continue;
                    }
                    // Full-size chunk in C order; samples outside the array are padding.
                    let mut b = Vec::new();
                    for z in 0..ch[0] {
                        for y in 0..ch[1] {
                            for x in 0..ch[2] {
                                let (gx, gy, gz) = (cx * ch[2] + x, cy * ch[1] + y, cz * ch[0] + z);
                                b.extend_from_slice(&val(gx, gy, gz).to_le_bytes());
                            }
                        }
                    }
                    let b = if gzip { gz(&b) } else { b };
                    std::fs::write(a.join(format!("{cz}.{cy}.{cx}")), b).unwrap();
                }
            }
        }
    }

    /// NGFF 0.4 `.zattrs` + `.zgroup` with the given datasets (path, scale z y x, translation).
    fn write_v2_group(dir: &Path, datasets: &[(&str, [f64; 3], [f64; 3])], extra: &str) {
        let ds: Vec<String> = datasets
            .iter()
            .map(|(p, s, t)| {
                format!(
                    r#"{{"path": "{p}", "coordinateTransformations": [{{"type": "scale", "scale": {s:?}}}, {{"type": "translation", "translation": {t:?}}}]}}"#
                )
            })
            .collect();
        std::fs::write(dir.join(".zgroup"), r#"{"zarr_format": 2}"#).unwrap();
        std::fs::write(
            dir.join(".zattrs"),
            format!(
                r#"{{"multiscales": [{{"version": "0.4", "name": "hand",
  "axes": [{{"name": "z", "type": "space", "unit": "micrometer"}}, {{"name": "y", "type": "space", "unit": "micrometer"}}, {{"name": "x", "type": "space", "unit": "micrometer"}}],
  "datasets": [{}]{extra}}}]}}"#,
                ds.join(", ")
            ),
        )
        .unwrap();
    }

    fn u16s(v: &Voxels) -> &[u16] {
        match v {
            Voxels::U16(v) => v,
            other => panic!("expected u16, got {:?}", other.voxel_type()),
        }
    }

    #[test]
    fn v2_raw_and_gzip_chunks_read_exactly_and_absent_chunks_are_counted() {
        for gzip in [false, true] {
            let d = fresh_dir("v2");
            write_v2_u16(&d, "0", [3, 4, 5], [2, 2, 3], gzip, &[[1, 0, 1]]);
            write_v2_group(&d, &[("0", [2.0, 0.5, 0.25], [1.0, 2.0, 3.0])], "");
            let l = load(&d, &LoadOptions::default()).unwrap();
            assert_eq!(l.meta.format, Format::OmeZarr);
            assert_eq!(l.field.dims(), [5, 4, 3]);
            assert_eq!(l.field.spacing(), [0.25, 0.5, 2.0]);
            assert_eq!(l.field.origin(), [3.0, 2.0, 1.0]);
            // The file's `micrometer`, named as every reader names it.
            assert_eq!(l.meta.unit.as_deref(), Some("µm"));
            let v = u16s(l.field.voxels());
            for z in 0..3u64 {
                for y in 0..4u64 {
                    for x in 0..5u64 {
                        let i = (x + 5 * (y + 4 * z)) as usize;
                        // Chunk (1, 0, 1) = z 2, y 0..2, x 3..5 is absent: fill value 7.
                        let want = if z >= 2 && y < 2 && x >= 3 {
                            7
                        } else {
                            val(x, y, z)
                        };
                        assert_eq!(v[i], want, "gzip {gzip} at {x} {y} {z}");
                    }
                }
            }
            assert!(
                l.meta
                    .notes
                    .iter()
                    .any(|n| n == "1 of 8 chunks absent, read as fill value 7"),
                "{:?}",
                l.meta.notes
            );
            // A param makes absent chunks an error.
            let mut o = LoadOptions::default();
            o.zarr.absent_chunks = AbsentChunks::Fail;
            let e = load(&d, &o).unwrap_err().to_string();
            assert!(
                e.contains("1 of 8 chunks absent") && e.contains("1.0.1"),
                "{e}"
            );
            // A chunk file beyond the grid (a shape that lies) is reported.
            std::fs::write(d.join("0/5.0.0"), b"x").unwrap();
            let l = load(&d, &LoadOptions::default()).unwrap();
            assert!(
                l.meta
                    .notes
                    .iter()
                    .any(|n| n.starts_with("1 chunk file(s)")
                        && n.contains("outside the chunk grid")),
                "{:?}",
                l.meta.notes
            );
            std::fs::remove_file(d.join("0/5.0.0")).unwrap();
            // A dense store passes with Fail.
            write_v2_u16(&d, "0", [3, 4, 5], [2, 2, 3], gzip, &[]);
            let l = load(&d, &o).unwrap();
            assert!(
                !l.meta.notes.iter().any(|n| n.contains("absent")),
                "{:?}",
                l.meta.notes
            );
        }
    }

    #[test]
    fn v3_big_endian_channels_time_and_composed_transforms() {
        // t, c, z, y, x = 2, 3, 2, 2, 3 of int16, big-endian bytes codec, one chunk per (t, c).
        let d = fresh_dir("v3");
        let a = d.join("lvl0");
        std::fs::create_dir_all(&a).unwrap();
        std::fs::write(
            a.join("zarr.json"),
            r#"{"zarr_format": 3, "node_type": "array", "shape": [2, 3, 2, 2, 3], "data_type": "int16",
 "chunk_grid": {"name": "regular", "configuration": {"chunk_shape": [1, 1, 2, 2, 3]}},
 "chunk_key_encoding": {"name": "default", "configuration": {"separator": "/"}},
 "fill_value": -5, "codecs": [{"name": "bytes", "configuration": {"endian": "big"}}],
 "dimension_names": ["t", "c", "z", "y", "x"], "attributes": {}}"#,
        )
        .unwrap();
        let value = |t: i16, c: i16, i: i16| t * 1000 + c * 100 - i;
        for t in 0..2i16 {
            for c in 0..3i16 {
                if (t, c) == (1, 2) {
                    continue; // absent
                }
                let b: Vec<u8> = (0..12i16)
                    .flat_map(|i| value(t, c, i).to_be_bytes())
                    .collect();
                let p = a.join(format!("c/{t}/{c}/0/0/0"));
                std::fs::create_dir_all(p.parent().unwrap()).unwrap();
                std::fs::write(p, b).unwrap();
            }
        }
        std::fs::write(
            d.join("zarr.json"),
            r#"{"zarr_format": 3, "node_type": "group", "attributes": {"ome": {"version": "0.5", "multiscales": [{
  "axes": [{"name": "t", "type": "time", "unit": "second"}, {"name": "c", "type": "channel"},
           {"name": "z", "type": "space", "unit": "nanometer"}, {"name": "y", "type": "space", "unit": "nanometer"},
           {"name": "x", "type": "space", "unit": "nanometer"}],
  "datasets": [{"path": "lvl0", "coordinateTransformations": [
      {"type": "scale", "scale": [1, 1, 4, 2, 1]}, {"type": "translation", "translation": [0, 0, 1, 1, 1]}]}],
  "coordinateTransformations": [{"type": "scale", "scale": [1, 1, 0.5, 0.5, 0.5]},
                                {"type": "translation", "translation": [0, 0, 10, 20, 30]}]}]}}}"#,
        )
        .unwrap();
        let i16s = |l: &Loaded| match l.field.voxels() {
            Voxels::I16(v) => v.clone(),
            _ => panic!("i16 expected"),
        };
        let l = load(&d, &LoadOptions::default()).unwrap();
        assert_eq!(l.field.dims(), [3, 2, 2]);
        // world = s_m · (s_d · i + t_d) + t_m: spacing 0.5·s_d, origin 0.5·1 + t_m.
        assert_eq!(l.field.spacing(), [0.5, 1.0, 2.0]);
        assert_eq!(l.field.origin(), [30.5, 20.5, 10.5]);
        assert_eq!(l.meta.unit.as_deref(), Some("nm"));
        assert_eq!(l.meta.byte_order, Some(ByteOrder::Big));
        assert_eq!(
            i16s(&l),
            (0..12).map(|i| value(0, 0, i)).collect::<Vec<_>>()
        );
        assert!(
            l.meta
                .notes
                .iter()
                .any(|n| n.contains("t = 0 of 2, c = 0 of 3")),
            "{:?}",
            l.meta.notes
        );
        let mut o = LoadOptions {
            frame: 1,
            ..Default::default()
        };
        o.zarr.channel = 1;
        assert_eq!(
            i16s(&load(&d, &o).unwrap()),
            (0..12).map(|i| value(1, 1, i)).collect::<Vec<_>>()
        );
        o.zarr.channel = 2;
        let l = load(&d, &o).unwrap();
        assert_eq!(i16s(&l), vec![-5; 12]);
        assert!(l
            .meta
            .notes
            .iter()
            .any(|n| n == "1 of 1 chunks absent, read as fill value -5"));
        o.zarr.channel = 3;
        let e = load(&d, &o).unwrap_err().to_string();
        assert!(
            e.contains("zarr.channel 3") && e.contains("3 entries"),
            "{e}"
        );
        o.zarr.channel = 0;
        o.frame = 2;
        assert!(load(&d, &o).unwrap_err().to_string().contains("frame 2"));
    }

    fn two_levels(tag: &str) -> PathBuf {
        let d = fresh_dir(tag);
        write_v2_u16(&d, "0", [4, 8, 8], [2, 4, 4], true, &[]);
        write_v2_u16(&d, "1", [4, 4, 4], [2, 4, 4], true, &[]);
        write_v2_group(
            &d,
            &[
                ("0", [1.0, 1.0, 1.0], [0.0; 3]),
                ("1", [1.0, 2.0, 2.0], [0.0, 0.5, 0.5]),
            ],
            "",
        );
        d
    }

    /// A channel asked of a store with no channel axis is an error, as for a TIFF (it had
    /// been ignored: channel 0 read, and the run said ok).
    #[test]
    fn a_channel_of_a_store_without_a_channel_axis_is_refused() {
        let d = two_levels("no-channel");
        let mut o = LoadOptions::default();
        assert!(load(&d, &o).is_ok());
        o.zarr.channel = 2;
        let e = load(&d, &o).unwrap_err().to_string();
        assert!(
            e.contains("zarr.channel 2 requested but the image has no channel axis"),
            "{e}"
        );
    }

    #[test]
    fn level_is_the_finest_a_chosen_one_or_the_finest_within_the_budget() {
        let d = two_levels("levels");
        let s = inspect(&d).unwrap();
        assert_eq!(s.levels.len(), 2);
        assert_eq!(s.levels[0].bytes, 8 * 8 * 4 * 2);
        assert_eq!(s.levels[1].dims, [4, 4, 4]);
        assert_eq!(s.levels[1].chunk_grid, vec![2, 1, 1]);
        let dims = |z: ZarrParams| {
            load(
                &d,
                &LoadOptions {
                    zarr: z,
                    ..Default::default()
                },
            )
            .map(|l| l.field.dims())
        };
        assert_eq!(dims(ZarrParams::default()).unwrap(), [8, 8, 4]);
        let lvl1 = ZarrParams {
            level: Some(1),
            ..Default::default()
        };
        assert_eq!(dims(lvl1).unwrap(), [4, 4, 4]);
        let l = load(
            &d,
            &LoadOptions {
                zarr: lvl1,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(l.field.spacing(), [2.0, 2.0, 1.0]);
        assert_eq!(l.field.origin(), [0.5, 0.5, 0.0]);
        // The budget: 512 B fits level 0 exactly, 511 B only level 1, 100 B none.
        let budget = |b| ZarrParams {
            max_level_bytes: Some(b),
            ..Default::default()
        };
        assert_eq!(dims(budget(512)).unwrap(), [8, 8, 4]);
        assert_eq!(dims(budget(511)).unwrap(), [4, 4, 4]);
        let e = dims(budget(100)).unwrap_err().to_string();
        assert!(e.contains("no level fits") && e.contains("8×8×4"), "{e}");
        let e = dims(ZarrParams {
            level: Some(2),
            ..Default::default()
        })
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("level 2 requested") && e.contains("2 level(s)"),
            "{e}"
        );
        // The memory cap refuses level 0 from its metadata and points at the coarser one.
        let e = load(
            &d,
            &LoadOptions {
                max_bytes: Some(300),
                ..Default::default()
            },
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("coarser level"), "{e}");
        // info lists the levels and the chunks.
        let i = info(&d, &LoadOptions::default()).unwrap();
        let j = i.to_json();
        assert_eq!(j["levels"].as_array().unwrap().len(), 2);
        assert_eq!(j["levels"][1]["dims"], serde_json::json!([4, 4, 4]));
        assert_eq!(j["chunks"]["total"], 8);
        assert_eq!(j["dims"], serde_json::json!([8, 8, 4]));
        let text = i.to_string();
        assert!(
            text.contains("*0 `0`: 8×8×4") && text.contains("0 of 8 chunks absent"),
            "{text}"
        );
    }

    #[test]
    fn bad_metadata_names_the_file_and_line_col() {
        let d = two_levels("badmeta");
        let zarray = d.join("0/.zarray");
        let good = std::fs::read_to_string(&zarray).unwrap();
        // Syntax error: a missing comma on line 3.
        std::fs::write(
            &zarray,
            good.replace("\"shape\": [4, 8, 8],", "\"shape\": [4, 8, 8]"),
        )
        .unwrap();
        match load(&d, &LoadOptions::default()).unwrap_err() {
            IoError::Syntax { path, line, .. } => {
                assert!(path.ends_with("0/.zarray"));
                assert_eq!(line, 4);
            }
            e => panic!("{e}"),
        }
        // Schema error: no shape.
        std::fs::write(&zarray, good.replace("\"shape\": [4, 8, 8],", "")).unwrap();
        let e = load(&d, &LoadOptions::default()).unwrap_err();
        assert!(
            matches!(e, IoError::Syntax { .. }) && e.to_string().contains("shape"),
            "{e}"
        );
        // Missing.
        std::fs::remove_file(&zarray).unwrap();
        let e = load(&d, &LoadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("0/.zarray") && e.contains("missing"), "{e}");
        // .zattrs that does not parse.
        std::fs::write(&zarray, &good).unwrap();
        std::fs::write(
            d.join(".zattrs"),
            "{\"multiscales\": [\n  {\"datasets\": }]}",
        )
        .unwrap();
        match load(&d, &LoadOptions::default()).unwrap_err() {
            IoError::Syntax {
                path, line, col, ..
            } => {
                assert!(path.ends_with(".zattrs"));
                assert_eq!((line, col), (2, 16)); // the `}` where a value should be
            }
            e => panic!("{e}"),
        }
        // Transforms that do not match the axes.
        write_v2_group(&d, &[("0", [1.0, 1.0, 1.0], [0.0; 3])], "");
        let t = std::fs::read_to_string(d.join(".zattrs")).unwrap();
        std::fs::write(
            d.join(".zattrs"),
            t.replace("[1.0, 1.0, 1.0]", "[1.0, 1.0]"),
        )
        .unwrap();
        let e = load(&d, &LoadOptions::default()).unwrap_err().to_string();
        assert!(
            e.contains("datasets[0].coordinateTransformations")
                && e.contains("2 values for 3 axes"),
            "{e}"
        );
        // A level path that leaves the store.
        write_v2_group(&d, &[("../0", [1.0; 3], [0.0; 3])], "");
        assert!(load(&d, &LoadOptions::default())
            .unwrap_err()
            .to_string()
            .contains("leaves the store"));
        // Not a store at all.
        let empty = fresh_dir("e").join("empty.zarr");
        std::fs::create_dir_all(&empty).unwrap();
        assert!(load(&empty, &LoadOptions::default())
            .unwrap_err()
            .to_string()
            .contains("not a Zarr store"));
    }

    #[test]
    fn corrupt_and_wrong_size_chunks_are_errors_naming_the_chunk() {
        let d = two_levels("corrupt");
        let chunk = d.join("0/1.0.1");
        let good = std::fs::read(&chunk).unwrap();
        // Damage the middle of the deflate stream.
        let mut bad = good.clone();
        let mid = bad.len() / 2;
        bad[mid] ^= 0x55;
        bad[mid + 1] ^= 0xaa;
        std::fs::write(&chunk, &bad).unwrap();
        let e = load(&d, &LoadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("1.0.1") && e.contains("does not decode"), "{e}");
        // Truncated.
        std::fs::write(&chunk, &good[..good.len() - 6]).unwrap();
        let e = load(&d, &LoadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("1.0.1"), "{e}");
        // An uncompressed chunk of the wrong size.
        write_v2_u16(&d, "0", [4, 8, 8], [2, 4, 4], false, &[]);
        std::fs::write(&chunk, vec![0u8; 2 * 4 * 4 * 2 - 2]).unwrap();
        let e = load(&d, &LoadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("1.0.1"), "{e}");
    }

    #[test]
    fn lying_shapes_and_unknown_codecs_are_refused_before_allocation() {
        let d = fresh_dir("lying");
        write_v2_u16(&d, "0", [2, 2, 2], [2, 2, 2], false, &[]);
        write_v2_group(&d, &[("0", [1.0; 3], [0.0; 3])], "");
        let z = d.join("0/.zarray");
        let good = std::fs::read_to_string(&z).unwrap();
        // A shape of 10^15 voxels with 8 chunks on disk.
        std::fs::write(
            &z,
            good.replace(
                "\"shape\": [2, 2, 2]",
                "\"shape\": [100000, 100000, 100000]",
            ),
        )
        .unwrap();
        let t0 = std::time::Instant::now();
        let e = load(
            &d,
            &LoadOptions {
                max_bytes: Some(1 << 30),
                ..Default::default()
            },
        )
        .unwrap_err();
        assert!(matches!(e, IoError::TooLarge { .. }), "{e}");
        assert!(t0.elapsed().as_secs() < 5);
        // A chunk shape beyond the cap: refused before the codec allocates it.
        std::fs::write(
            &z,
            good.replace("\"chunks\": [2, 2, 2]", "\"chunks\": [2, 100000, 100000]"),
        )
        .unwrap();
        let e = load(
            &d,
            &LoadOptions {
                max_bytes: Some(1 << 30),
                ..Default::default()
            },
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("chunk shape"), "{e}");
        // Shape overflow.
        std::fs::write(
            &z,
            good.replace(
                "\"shape\": [2, 2, 2]",
                "\"shape\": [18446744073709551615, 18446744073709551615, 2]",
            ),
        )
        .unwrap();
        assert!(load(&d, &LoadOptions::default()).is_err());
        // An unknown codec is named.
        std::fs::write(
            &z,
            good.replace(
                "\"compressor\": null",
                "\"compressor\": {\"id\": \"lzma\", \"preset\": 1}",
            ),
        )
        .unwrap();
        let e = load(&d, &LoadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("lzma"), "{e}");
        // An unsupported data type is named.
        std::fs::write(&z, good.replace("<u2", "<c8")).unwrap();
        assert!(load(&d, &LoadOptions::default()).is_err());
    }

    #[test]
    fn plain_arrays_and_detection_by_name_and_content() {
        let d = fresh_dir("plain");
        write_v2_u16(&d, "", [2, 3, 4], [2, 3, 4], true, &[]);
        let l = load(&d, &LoadOptions::default()).unwrap();
        assert_eq!(l.field.dims(), [4, 3, 2]);
        assert!(
            l.meta
                .notes
                .iter()
                .any(|n| n.contains("plain Zarr v2 array")),
            "{:?}",
            l.meta.notes
        );
        assert_eq!(
            Format::from_path(Path::new("a/b.ome.zarr")),
            Some(Format::OmeZarr)
        );
        assert_eq!(
            Format::from_path(Path::new("a/zarr.json")),
            Some(Format::OmeZarr)
        );
        // A path naming the metadata file reads its folder.
        assert_eq!(
            load(&d.join(".zarray"), &LoadOptions::default())
                .unwrap()
                .field
                .dims(),
            [4, 3, 2]
        );
    }

    #[test]
    fn mutated_metadata_and_chunks_never_panic() {
        let d = two_levels("fuzz");
        let files = ["0/.zarray", ".zattrs", "0/0.0.0", "1/.zarray"];
        let originals: Vec<Vec<u8>> = files
            .iter()
            .map(|f| std::fs::read(d.join(f)).unwrap())
            .collect();
        let mut rng = Rng(0x5eed_2a22);
        let opts = LoadOptions {
            max_bytes: Some(64 << 20),
            ..Default::default()
        };
        for case in 0..400 {
            let k = case % files.len();
            let m = rng.mutate(&originals[k]);
            std::fs::write(d.join(files[k]), &m).unwrap();
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                let _ = load(&d, &opts);
                let _ = info(&d, &opts);
            }));
            assert!(
                r.is_ok(),
                "case {case}: mutating {} panicked; input in {}",
                files[k],
                d.display()
            );
            std::fs::write(d.join(files[k]), &originals[k]).unwrap();
        }
        // The restored store still reads.
        assert_eq!(load(&d, &opts).unwrap().field.dims(), [8, 8, 4]);
    }

    /// The fixtures written by zarr-python / ome-zarr-py read with the writer's values.
    #[test]
    fn fixtures_from_ome_zarr_py_read_as_numpy_says() {
        let dir = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data"));
        let exp: Json =
            serde_json::from_slice(&std::fs::read(dir.join("zarr_expected.json")).unwrap())
                .unwrap();
        let f3 = |v: &Json| -> [f64; 3] { [0, 1, 2].map(|i| v[i].as_f64().unwrap()) };
        for (name, e) in exp.as_object().unwrap() {
            let l = load(&dir.join(name), &LoadOptions::default())
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            let dims = [0, 1, 2].map(|i| e["dims"][i].as_u64().unwrap() as usize);
            assert_eq!(l.field.dims(), dims, "{name}");
            let close = |a: [f64; 3], b: [f64; 3]| (0..3).all(|i| (a[i] - b[i]).abs() < 1e-12);
            assert!(
                close(l.field.spacing(), f3(&e["spacing"])),
                "{name}: {:?}",
                l.field.spacing()
            );
            assert!(
                close(l.field.origin(), f3(&e["origin"])),
                "{name}: {:?}",
                l.field.origin()
            );
            assert_eq!(
                l.meta.unit,
                e["unit"].as_str().map(super::super::common::unit_symbol),
                "{name}"
            );
            assert_eq!(
                l.meta.stored_type_on_disk.name(),
                e["type"].as_str().unwrap(),
                "{name}"
            );
            let s = l.field.stats();
            assert_eq!(s.min, e["min"].as_f64().unwrap(), "{name}");
            assert_eq!(s.max, e["max"].as_f64().unwrap(), "{name}");
            assert!(
                (s.mean - e["mean"].as_f64().unwrap()).abs() < 1e-6 * s.mean.abs().max(1.0),
                "{name}: mean {}",
                s.mean
            );
            let absent = e["absent"].as_u64().unwrap();
            let note = format!(
                "{absent} of {} chunks absent, read as fill value 0",
                e["chunks"]
            );
            assert_eq!(
                l.meta.notes.contains(&note),
                absent > 0,
                "{name}: {:?}",
                l.meta.notes
            );
            let st = inspect(&dir.join(name)).unwrap();
            let levels = e["levels"].as_array().unwrap();
            assert_eq!(st.levels.len(), levels.len(), "{name}");
            for (lv, le) in st.levels.iter().zip(levels) {
                assert_eq!(lv.path, le["path"].as_str().unwrap());
                assert_eq!(
                    lv.dims.map(|d| d as u64),
                    [0, 1, 2].map(|i| le["dims"][i].as_u64().unwrap())
                );
                assert!(
                    close(lv.spacing, f3(&le["spacing"])) && close(lv.origin, f3(&le["origin"])),
                    "{name} {}",
                    lv.path
                );
            }
            if let Some(sel) = e.get("select") {
                for (k, v) in sel.as_object().unwrap() {
                    let t: usize = k[1..2].parse().unwrap();
                    let c: usize = k[3..4].parse().unwrap();
                    let mut o = LoadOptions {
                        frame: t,
                        ..Default::default()
                    };
                    o.zarr.channel = c;
                    let s = load(&dir.join(name), &o).unwrap().field.stats();
                    assert_eq!(
                        (s.min, s.max),
                        (v["min"].as_f64().unwrap(), v["max"].as_f64().unwrap()),
                        "{name} {k}"
                    );
                }
            }
        }
    }
}
