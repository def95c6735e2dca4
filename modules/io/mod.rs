//! Data in and out: readers for the volume formats users have, the NRRD writer and `info`.
//!
//! Entry points: [`load`] (one frame of a file as a [`ScalarField`](crate::data::ScalarField)
//! plus [`FieldMeta`]), [`info`] (what `voxflow info` prints) and [`save_nrrd`]. Each format
//! file parses its header into a description; `common` holds the one decoder they share, where
//! sizes are checked against the file and the memory cap before anything is allocated.
//!
//! Every compressed payload is verified to its end (gzip CRC-32 + ISIZE per member, zlib
//! Adler-32 per stream or block, TIFF deflate strips and tiles each; see `common::Inflater`):
//! a damaged file is an error, never wrong voxels. DICOM's Deflated Explicit VR Little Endian
//! is bare deflate without a checksum: it must decode to its final block and its data set walk
//! to its end (see `dicom`). Writers: NRRD (`save_nrrd`) and NIfTI-1 (`save_nifti`).
//!
//! Crates: `nifti` (NIfTI-1 header; NIfTI-2's is parsed by hand), `tiff` (TIFF stacks),
//! `image` (PNG slices), `flate2` (gzip/zlib), `memmap2` (large files without a
//! copy), `base64` (VTK XML). NRRD, MetaImage, VTK legacy/XML (the small ImageData subset;
//! `vtkio` would pull a full XML stack and mesh model for it), AmiraMesh and raw are by hand:
//! no maintained crate reads them. DICOM series: `dicom-object` (see `dicom`). OME-Zarr:
//! `zarrs` (see `zarr`).

pub mod amira;
pub mod bench;
mod common;
pub mod dicom;
pub mod error;
#[cfg(test)]
mod fixtures;
pub mod formats;
pub mod info;
#[cfg(test)]
mod integrity;
pub mod metaimage;
pub mod nifti;
pub mod node;
pub mod nrrd;
pub mod raw;
pub mod save;
pub mod save_nifti;
pub mod slices;
pub mod tiff_stack;
pub mod vtk;
pub mod zarr;

#[cfg(test)]
pub(crate) use common::data_file;
pub use common::{target_type, ByteOrder, DiskType};
pub use error::IoError;
pub use formats::{load, FieldMeta, Format, LoadOptions, Loaded};
pub use info::{info, Info};
pub use raw::RawParams;
pub use save::{nrrd_header, save_nrrd};
pub use save_nifti::save_nifti;
pub use zarr::{read_ome_zarr, AbsentChunks, ZarrParams};
