//! Raw (headerless) reader: the user states dims, sample type, byte order, spacing, origin and
//! a header offset (bytes to skip), as in ImageJ's "Import > Raw" or Amira's raw reader.
//!
//! The file must hold at least `offset + dims · frames · size` bytes; bytes after the data are
//! ignored (and noted).

use super::common::{self, ByteOrder, DiskType, Encoding, Parsed, Payload};
use super::error::IoError;
use super::formats::Format;
use crate::data::IDENTITY3;
use std::path::Path;

/// Layout of a headerless file. A module param (serde), so every field has a default.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct RawParams {
    /// Samples along x (fastest), y, z.
    pub dims: [usize; 3],
    /// Number of consecutive volumes (4th axis); 1 for a single volume.
    pub frames: usize,
    /// Sample type in the file.
    pub voxel_type: DiskType,
    pub byte_order: ByteOrder,
    /// Voxel size (world units), each finite and > 0.
    pub spacing: [f64; 3],
    /// World position of voxel (0, 0, 0).
    pub origin: [f64; 3],
    /// Bytes to skip before the first sample.
    pub header_offset: u64,
}

impl Default for RawParams {
    fn default() -> Self {
        RawParams {
            dims: [1, 1, 1],
            frames: 1,
            voxel_type: DiskType::U8,
            byte_order: ByteOrder::Little,
            spacing: [1.0; 3],
            origin: [0.0; 3],
            header_offset: 0,
        }
    }
}

pub(crate) fn parse(path: &Path, r: &RawParams) -> Result<Parsed, IoError> {
    if r.dims.contains(&0) || r.frames == 0 {
        return Err(IoError::invalid(
            path,
            format!(
                "raw dims {:?} × {} frames: every size must be ≥ 1",
                r.dims, r.frames
            ),
        ));
    }
    if r.spacing.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(IoError::invalid(
            path,
            format!("raw spacing must be finite and > 0, got {:?}", r.spacing),
        ));
    }
    let bytes = common::map_file(path)?;
    let offset = usize::try_from(r.header_offset).unwrap_or(usize::MAX);
    let mut notes = Vec::new();
    let need = crate::data::checked_voxel_count(r.dims)
        .and_then(|n| n.checked_mul(r.frames))
        .and_then(|n| n.checked_mul(r.voxel_type.size()))
        .and_then(|n| n.checked_add(offset));
    if let Some(need) = need {
        if bytes.len() > need {
            notes.push(format!(
                "{} byte(s) after the data ignored",
                bytes.len() - need
            ));
        }
    }
    Ok(Parsed {
        format: Format::Raw,
        dims: r.dims,
        frames: r.frames,
        disk: r.voxel_type,
        byte_order: (r.voxel_type.size() > 1).then_some(r.byte_order),
        spacing: r.spacing,
        origin: r.origin,
        direction: IDENTITY3,
        orientation: "none (raw)".into(),
        rescale: None,
        payload: Payload {
            bytes,
            offset,
            encoding: Encoding::Raw,
            skip: 0,
            order: r.byte_order,
            file: path.to_path_buf(),
        },
        decoded: None,
        notes,
        unit: None,
        space: None,
    })
}

#[cfg(test)]
mod tests {
    use super::super::common::{test_file, Rng};
    use super::super::formats::{load, Format, LoadOptions};
    use super::*;
    use crate::data::Voxels;

    #[test]
    fn raw_big_endian_with_offset_and_frames() {
        let mut b = vec![0xAA; 5];
        for v in [1i16, -2, 300, -400, 5, 6, 7, 8] {
            b.extend_from_slice(&v.to_be_bytes());
        }
        let p = test_file("x.raw", &b);
        let rp = RawParams {
            dims: [2, 2, 1],
            frames: 2,
            voxel_type: DiskType::I16,
            byte_order: ByteOrder::Big,
            spacing: [1.0, 2.0, 3.0],
            origin: [1.0, 1.0, 1.0],
            header_offset: 5,
        };
        let o = LoadOptions {
            raw: Some(rp),
            frame: 1,
            ..Default::default()
        };
        let l = load(&p, &o).unwrap();
        assert_eq!(l.field.voxels(), &Voxels::I16(vec![5, 6, 7, 8]));
        assert_eq!(l.field.spacing(), [1.0, 2.0, 3.0]);
        assert_eq!(l.meta.format, Format::Raw);
        // Too short for the stated dims.
        let o = LoadOptions {
            raw: Some(RawParams {
                dims: [3, 2, 2],
                ..rp
            }),
            ..Default::default()
        };
        assert!(load(&p, &o).unwrap_err().to_string().contains("truncated"));
        // Without params a .raw file is a clear error.
        assert!(load(&p, &LoadOptions::default())
            .unwrap_err()
            .to_string()
            .contains("raw parameters"));
        let s = ron_like(&rp);
        let back: RawParams = serde_json::from_str(&s).unwrap();
        assert_eq!(back, rp);
    }

    /// A `frame` param near usize::MAX (from a project file) is an error, not an overflow.
    #[test]
    fn huge_frame_index_is_an_error() {
        let p = test_file("h.raw", &[1u8; 8]);
        let rp = RawParams {
            dims: [2, 2, 2],
            ..Default::default()
        };
        for frame in [1, usize::MAX, usize::MAX - 1] {
            let e = load(
                &p,
                &LoadOptions {
                    raw: Some(rp),
                    frame,
                    ..Default::default()
                },
            )
            .unwrap_err();
            assert!(e.to_string().contains("frame"), "{e}");
        }
    }

    fn ron_like(r: &RawParams) -> String {
        serde_json::to_string(r).unwrap()
    }

    #[test]
    fn fuzz_raw_params() {
        let p = test_file("f.raw", &[1u8; 64]);
        let mut rng = Rng(99);
        for _ in 0..300 {
            let rp = RawParams {
                dims: [
                    rng.below(9),
                    rng.below(9),
                    if rng.below(4) == 0 {
                        usize::MAX / 2
                    } else {
                        rng.below(5)
                    },
                ],
                frames: rng.below(3),
                voxel_type: [DiskType::U8, DiskType::I16, DiskType::F64, DiskType::U32]
                    [rng.below(4)],
                byte_order: if rng.below(2) == 0 {
                    ByteOrder::Big
                } else {
                    ByteOrder::Little
                },
                spacing: [1.0, [0.0, -1.0, f64::NAN, 2.0][rng.below(4)], 1.0],
                origin: [0.0; 3],
                header_offset: [0, 3, 70, u64::MAX][rng.below(4)],
            };
            let _ = load(
                &p,
                &LoadOptions {
                    raw: Some(rp),
                    frame: rng.below(3),
                    ..Default::default()
                },
            );
        }
    }

    #[test]
    fn params_take_the_documented_spelling_and_the_old_one() {
        // `voxflow modules` documents `voxel_type: I16, byte_order: Little`; lower case, which
        // earlier versions wrote, still reads. Written back in the documented spelling.
        for (ty, bo) in [("I16", "Little"), ("i16", "little")] {
            let text = format!(
                "(dims: (4, 5, 6), frames: 1, voxel_type: {ty}, byte_order: {bo}, spacing: (1.0, 1.0, 1.0), origin: (0.0, 0.0, 0.0), header_offset: 0)"
            );
            let r: RawParams = ron::from_str(&text).unwrap_or_else(|e| panic!("{text}: {e}"));
            assert_eq!(
                (r.voxel_type, r.byte_order),
                (DiskType::I16, ByteOrder::Little)
            );
            let back = ron::to_string(&r).unwrap();
            assert!(
                back.contains("voxel_type:I16") && back.contains("byte_order:Little"),
                "{back}"
            );
        }
        let e = ron::from_str::<DiskType>("I17").unwrap_err().to_string();
        assert!(e.contains("I16"), "{e}");
    }
}
