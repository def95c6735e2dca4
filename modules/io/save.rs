//! NRRD writer (`io.save_field`): a field as `.nrrd` with raw or gzip encoding.
//!
//! Reference: teem's NRRD format definition (<https://teem.sourceforge.net/nrrd/format.html>).
//! The header records type, sizes, `space: right-anterior-superior` (voxflow's world frame, RAS+:
//! readers convert LPS files to it), `space directions` (direction · spacing per axis),
//! `space origin` and, when the field's length unit is known, `space units` (`"um"` for µm;
//! no line when no file stated a unit), numbers printed as the shortest decimal that parses
//! back to the same f64, so `load(save_nrrd(f)) == f` bit for bit (voxels, dims, origin;
//! spacing and direction exactly for axis-aligned grids, to round-off for oblique ones).
//!
//! The write is atomic: a temp file in the same folder, flushed and synced, then renamed over
//! the target, so a crash never leaves a half-written file under the real name; the temp
//! files of runs killed mid-write are swept first (`util::atomic_temp_path`).

use super::common::DiskType;
use super::error::IoError;
use super::nrrd::type_name;
use crate::data::ScalarField;
use std::io::Write;
use std::path::Path;

/// Writes `field` as NRRD at `path` (gzip-compressed when `gzip`), atomically.
pub fn save_nrrd(field: &ScalarField, path: &Path, gzip: bool) -> Result<(), IoError> {
    // `.NAME.tmpPID` beside the target; stale ones of killed runs are swept first.
    // A symlink is written through, and an existing file keeps its mode (util::write_atomic).
    let target = crate::util::resolve_write_target(path);
    // A read-only file is refused before the volume is written out.
    crate::util::refuse_read_only(&target).map_err(|e| IoError::os(path, e))?;
    let tmp = crate::util::atomic_temp_path(&target).map_err(|e| IoError::os(path, e))?;
    let res = write_to(field, &tmp, gzip)
        .and_then(|_| crate::util::replace_with(&tmp, &target).map_err(|e| IoError::os(path, e)));
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res
}

/// The NRRD header `save_nrrd` writes for a field.
pub fn nrrd_header(field: &ScalarField, gzip: bool) -> String {
    let d = field.dims();
    let s = field.spacing();
    let o = field.origin();
    let r = field.direction();
    let dirs: Vec<String> = (0..3)
        .map(|c| {
            format!(
                "({:?},{:?},{:?})",
                r[0][c] * s[c],
                r[1][c] * s[c],
                r[2][c] * s[c]
            )
        })
        .collect();
    // The field's length unit, when a file stated one (never a claimed mm; see data::units).
    let units = field
        .world_meta()
        .unit
        .map(|u| format!("space units: \"{0}\" \"{0}\" \"{0}\"\n", u.ascii()))
        .unwrap_or_default();
    format!(
        "NRRD0004\n# Written by voxflow\ntype: {}\ndimension: 3\nspace: right-anterior-superior\nsizes: {} {} {}\n\
         space directions: {}\nspace origin: ({:?},{:?},{:?})\n{units}endian: {}\nencoding: {}\n\n",
        type_name(DiskType::of_voxel(field.voxel_type())),
        d[0],
        d[1],
        d[2],
        dirs.join(" "),
        o[0],
        o[1],
        o[2],
        if cfg!(target_endian = "big") { "big" } else { "little" },
        if gzip { "gzip" } else { "raw" },
    )
}

fn write_to(field: &ScalarField, tmp: &Path, gzip: bool) -> Result<(), IoError> {
    let err = |e| IoError::os(tmp, e);
    let file = std::fs::File::create(tmp).map_err(err)?;
    let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
    w.write_all(nrrd_header(field, gzip).as_bytes())
        .map_err(err)?;
    // `as_bytes` is the native-endian storage; the header names the host's order.
    let data = field.voxels().as_bytes();
    let mut w = if gzip {
        let mut e = flate2::write::GzEncoder::new(w, flate2::Compression::new(6));
        e.write_all(data).map_err(err)?;
        e.finish().map_err(err)?
    } else {
        w.write_all(data).map_err(err)?;
        w
    };
    w.flush().map_err(err)?;
    let file = w
        .into_inner()
        .map_err(|e| IoError::os(tmp, e.into_error()))?;
    file.sync_all().map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::common::test_file;
    use super::super::formats::{load, LoadOptions};
    use super::*;
    use crate::data::{ScalarField, Voxels};

    fn fields() -> Vec<ScalarField> {
        let g = |v: Voxels| {
            ScalarField::new([3, 2, 2], [0.1, 0.7, 3.3], [-1.5, 1e-7, 123.456], v).unwrap()
        };
        vec![
            g(Voxels::U8((0..12).map(|i| (i * 21) as u8).collect())),
            g(Voxels::U16((0..12).map(|i| (i * 5000) as u16).collect())),
            g(Voxels::I16(
                (0..12).map(|i| (i * 3000 - 16000) as i16).collect(),
            )),
            g(Voxels::F32(
                (0..12).map(|i| (i as f32 - 5.5) * 1e-3).chain([]).collect(),
            )),
            g(Voxels::F32(vec![
                f32::NAN,
                f32::INFINITY,
                f32::NEG_INFINITY,
                -0.0,
                f32::MIN_POSITIVE,
                f32::MAX,
                1.0,
                2.0,
                3.0,
                4.0,
                5.0,
                6.0,
            ]))
            .with_direction([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]),
        ]
    }

    #[test]
    fn save_load_is_bit_exact() {
        for gzip in [false, true] {
            for f in fields() {
                let p = test_file("x.nrrd", b"old contents");
                save_nrrd(&f, &p, gzip).unwrap();
                let l = load(&p, &LoadOptions::default()).unwrap();
                assert_eq!(l.field.dims(), f.dims());
                assert_eq!(l.field.spacing(), f.spacing());
                assert_eq!(l.field.origin(), f.origin());
                assert_eq!(l.field.direction(), f.direction());
                assert_eq!(
                    l.field.voxels().as_bytes(),
                    f.voxels().as_bytes(),
                    "gzip {gzip}"
                );
                // No temp file left behind.
                let n = std::fs::read_dir(p.parent().unwrap()).unwrap().count();
                assert_eq!(n, 1);
            }
        }
    }

    #[test]
    fn oblique_geometry_round_trips_closely() {
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        let f = ScalarField::new(
            [2, 2, 2],
            [2.0, 2.0, 2.2],
            [1.0, 2.0, 3.0],
            Voxels::U8(vec![1; 8]),
        )
        .unwrap()
        .with_direction([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]);
        let p = test_file("o.nrrd", b"");
        save_nrrd(&f, &p, false).unwrap();
        let l = load(&p, &LoadOptions::default()).unwrap();
        for a in 0..3 {
            assert!((l.field.spacing()[a] - f.spacing()[a]).abs() < 1e-12);
            for r in 0..3 {
                assert!((l.field.direction()[r][a] - f.direction()[r][a]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn unwritable_target_is_an_error() {
        let f = &fields()[0];
        let e = save_nrrd(f, Path::new("/nonexistent-dir/x.nrrd"), false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("nonexistent-dir"), "{e}");
    }
}
