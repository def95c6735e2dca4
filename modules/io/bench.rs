//! Load throughput of the readers (the data behind `voxflow bench io`).
//!
//! One CT-like u16 field of N³ voxels (the filter benchmark's [`bench_field`]: a smooth
//! function plus hash noise, so compressed files are as hard as real CT, not runs of zeros),
//! N = 256 (32 MiB; quick: 128, 4 MiB), is written by voxflow's writers and the `tiff`
//! crate into a temporary folder as each format, then loaded with [`load`] (default options:
//! format by extension, integrity checks on, one thread) repeatedly: one warm-up load, then
//! until at least 5 runs (quick: 3) and 1 s (quick: 0.3 s) of samples, at most 25 runs.
//!
//! Each row reports the median load time, the throughput in MB/s **of the file's size** and
//! in Mvoxels/s, and, beside it, the median time of `std::fs::read` of the same file from the
//! page cache (warm: it was just written and read), the floor any reader of that file has. The
//! ratio load / read says how much the decoding (inflate, checksums, byte swapping, TIFF strip
//! handling, conversion to the stored type) costs over moving the bytes. Every load is checked
//! against the written voxels once, so a row never times a reader that returns wrong data.

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::{load, ByteOrder, DiskType, LoadOptions, RawParams};
use crate::data::ScalarField;
use crate::modules::filter::bench::bench_field;

/// One format's measurement.
#[derive(Clone, Debug, PartialEq)]
pub struct IoBenchRow {
    /// Format and variant, e.g. `NRRD gzip`.
    pub format: String,
    /// The file's name in the benchmark folder.
    pub file: String,
    pub dims: [usize; 3],
    pub file_bytes: u64,
    pub runs: usize,
    /// Median wall time of [`load`].
    pub load_ms: f64,
    /// File size / median load time, in MB/s (10⁶ bytes).
    pub load_mb_per_s: f64,
    /// Voxels / median load time, in millions per second.
    pub mvoxels_per_s: f64,
    /// Median wall time of `std::fs::read` of the whole file (page cache, warm).
    pub read_ms: f64,
    /// File size / median read time, in MB/s.
    pub read_mb_per_s: f64,
}

impl IoBenchRow {
    /// How many times the read floor a load takes.
    pub fn load_over_read(&self) -> f64 {
        self.load_ms / self.read_ms.max(1e-9)
    }
}

fn dims_str(d: [usize; 3]) -> String {
    format!("{}x{}x{}", d[0], d[1], d[2])
}

/// The header of the table [`IoBenchRow`]'s `Display` prints.
pub const TABLE_HEADER: &str = "format           file                  dims          file MB  runs   load ms   load MB/s  Mvox/s |   read ms  read MB/s  load/read";

impl fmt::Display for IoBenchRow {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:<16} {:<21} {:<12} {:>8.2} {:>5} {:>9.2} {:>11.1} {:>7.1} | {:>9.3} {:>10.0} {:>10.1}",
            self.format,
            self.file,
            dims_str(self.dims),
            self.file_bytes as f64 / 1e6,
            self.runs,
            self.load_ms,
            self.load_mb_per_s,
            self.mvoxels_per_s,
            self.read_ms,
            self.read_mb_per_s,
            self.load_over_read()
        )
    }
}

/// Median of a non-empty sample.
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Times `f` (after one warm-up call) until `min_runs` runs and `min_s` seconds, at most 25.
fn sample(
    min_runs: usize,
    min_s: f64,
    mut f: impl FnMut() -> Result<(), String>,
) -> Result<Vec<f64>, String> {
    f()?;
    let mut ms = Vec::new();
    let t_all = Instant::now();
    while ms.len() < min_runs || (t_all.elapsed().as_secs_f64() < min_s && ms.len() < 25) {
        let t = Instant::now();
        f()?;
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    Ok(ms)
}

/// Bytes of a file, or of every file under a folder (a directory store such as OME-Zarr).
fn read_once(path: &Path) -> std::io::Result<u64> {
    if path.is_dir() {
        let mut n = 0;
        for e in std::fs::read_dir(path)? {
            n += read_once(&e?.path())?;
        }
        Ok(n)
    } else {
        Ok(std::fs::read(path)?.len() as u64)
    }
}

/// One file to load: what it is, where, and the options it needs.
struct Case {
    format: &'static str,
    path: PathBuf,
    raw: Option<RawParams>,
}

fn u16_samples(f: &ScalarField) -> Result<&[u16], String> {
    match f.voxels() {
        crate::data::Voxels::U16(v) => Ok(v),
        _ => Err("the benchmark field is u16".into()),
    }
}

fn write_tiff(f: &ScalarField, path: &Path, deflate: bool) -> Result<(), String> {
    use ::tiff::encoder::{colortype::Gray16, compression::DeflateLevel, Compression, TiffEncoder};
    let v = u16_samples(f)?;
    let [w, h, d] = f.dims();
    let file = std::fs::File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut enc = TiffEncoder::new(std::io::BufWriter::new(file))
        .map_err(|e| e.to_string())?
        .with_compression(if deflate {
            Compression::Deflate(DeflateLevel::Balanced)
        } else {
            Compression::Uncompressed
        });
    for z in 0..d {
        enc.write_image::<Gray16>(w as u32, h as u32, &v[z * w * h..(z + 1) * w * h])
            .map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(())
}

/// Writes the field as an OME-Zarr NGFF 0.4 store (Zarr v2, one level, 64³ chunks, `/`
/// separated keys, uncompressed or gzip level 1), as ome-zarr-py lays it out. Written here
/// by hand, independently of the reader, so the bench's check of the loaded voxels is a real
/// round trip.
fn write_ome_zarr(f: &ScalarField, path: &Path, gzip: bool) -> Result<(), String> {
    use std::io::Write;
    const C: usize = 64;
    let v = u16_samples(f)?;
    let [w, h, d] = f.dims();
    let [sx, sy, sz] = f.spacing();
    let [ox, oy, oz] = f.origin();
    let err = |p: &Path, e: std::io::Error| format!("{}: {e}", p.display());
    let level = path.join("0");
    std::fs::create_dir_all(&level).map_err(|e| err(&level, e))?;
    let write = |p: PathBuf, bytes: &[u8]| std::fs::write(&p, bytes).map_err(|e| err(&p, e));
    write(path.join(".zgroup"), br#"{"zarr_format": 2}"#)?;
    let attrs = serde_json::json!({"multiscales": [{
        "version": "0.4",
        "axes": [
            {"name": "z", "type": "space", "unit": "micrometer"},
            {"name": "y", "type": "space", "unit": "micrometer"},
            {"name": "x", "type": "space", "unit": "micrometer"}
        ],
        "datasets": [{"path": "0", "coordinateTransformations": [
            {"type": "scale", "scale": [sz, sy, sx]},
            {"type": "translation", "translation": [oz, oy, ox]}
        ]}]
    }]});
    write(path.join(".zattrs"), attrs.to_string().as_bytes())?;
    let compressor = if gzip {
        serde_json::json!({"id": "gzip", "level": 1})
    } else {
        serde_json::Value::Null
    };
    let zarray = serde_json::json!({
        "zarr_format": 2, "shape": [d, h, w], "chunks": [C, C, C], "dtype": "<u2",
        "compressor": compressor, "fill_value": 0, "order": "C", "filters": null,
        "dimension_separator": "/"
    });
    write(level.join(".zarray"), zarray.to_string().as_bytes())?;
    // Every chunk is stored whole (edge chunks padded with the fill value), z, y, x order.
    let mut chunk = vec![0u8; C * C * C * 2];
    for cz in 0..d.div_ceil(C) {
        for cy in 0..h.div_ceil(C) {
            let dir = level.join(cz.to_string()).join(cy.to_string());
            std::fs::create_dir_all(&dir).map_err(|e| err(&dir, e))?;
            for cx in 0..w.div_ceil(C) {
                chunk.fill(0);
                for z in 0..C.min(d - cz * C) {
                    for y in 0..C.min(h - cy * C) {
                        let src = ((cz * C + z) * h + cy * C + y) * w + cx * C;
                        let n = C.min(w - cx * C);
                        let dst = (z * C + y) * C * 2;
                        for (i, x) in v[src..src + n].iter().enumerate() {
                            chunk[dst + 2 * i..dst + 2 * i + 2].copy_from_slice(&x.to_le_bytes());
                        }
                    }
                }
                let file = dir.join(cx.to_string());
                if gzip {
                    let mut enc =
                        flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::new(1));
                    enc.write_all(&chunk).map_err(|e| err(&file, e))?;
                    let bytes = enc.finish().map_err(|e| err(&file, e))?;
                    write(file, &bytes)?;
                } else {
                    write(file, &chunk)?;
                }
            }
        }
    }
    Ok(())
}

/// Writes the field in every benchmarked format into `dir`.
fn write_cases(f: &ScalarField, dir: &Path) -> Result<Vec<Case>, String> {
    let e = |e: super::IoError| e.to_string();
    let p = |name: &str| dir.join(name);
    let mut cases = Vec::new();
    // Raw: the samples alone, little-endian.
    let raw: Vec<u8> = u16_samples(f)?
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    std::fs::write(p("field.raw"), &raw).map_err(|e| e.to_string())?;
    cases.push(Case {
        format: "raw",
        path: p("field.raw"),
        raw: Some(RawParams {
            dims: f.dims(),
            frames: 1,
            voxel_type: DiskType::U16,
            byte_order: ByteOrder::Little,
            spacing: f.spacing(),
            origin: f.origin(),
            header_offset: 0,
        }),
    });
    super::save_nrrd(f, &p("raw.nrrd"), false).map_err(e)?;
    cases.push(Case {
        format: "NRRD raw",
        path: p("raw.nrrd"),
        raw: None,
    });
    super::save_nrrd(f, &p("gzip.nrrd"), true).map_err(e)?;
    cases.push(Case {
        format: "NRRD gzip",
        path: p("gzip.nrrd"),
        raw: None,
    });
    super::save_nifti(f, &p("field.nii"), false).map_err(e)?;
    cases.push(Case {
        format: "NIfTI-1",
        path: p("field.nii"),
        raw: None,
    });
    super::save_nifti(f, &p("field.nii.gz"), true).map_err(e)?;
    cases.push(Case {
        format: "NIfTI-1 .gz",
        path: p("field.nii.gz"),
        raw: None,
    });
    write_tiff(f, &p("plain.tif"), false)?;
    cases.push(Case {
        format: "TIFF",
        path: p("plain.tif"),
        raw: None,
    });
    write_tiff(f, &p("deflate.tif"), true)?;
    cases.push(Case {
        format: "TIFF deflate",
        path: p("deflate.tif"),
        raw: None,
    });
    for (gzip, name, format) in [
        (false, "raw.ome.zarr", "OME-Zarr raw"),
        (true, "gzip.ome.zarr", "OME-Zarr gzip"),
    ] {
        write_ome_zarr(f, &p(name), gzip)?;
        cases.push(Case {
            format,
            path: p(name),
            raw: None,
        });
    }
    Ok(cases)
}

/// The benchmark at N³ voxels: files under `dir` (created, and removed afterwards).
pub fn run_bench_size(
    n: usize,
    min_runs: usize,
    min_s: f64,
    dir: &Path,
) -> Result<Vec<IoBenchRow>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let field = bench_field(n);
    let result = (|| {
        let cases = write_cases(&field, dir)?;
        let mut rows = Vec::new();
        for c in &cases {
            let opts = LoadOptions {
                raw: c.raw,
                ..Default::default()
            };
            let l = load(&c.path, &opts).map_err(|e| e.to_string())?;
            if l.field.voxels() != field.voxels() || l.field.dims() != field.dims() {
                return Err(format!(
                    "{}: the loaded voxels differ from the written ones",
                    c.path.display()
                ));
            }
            drop(l);
            let file_bytes = read_once(&c.path).map_err(|e| e.to_string())?;
            let load_ms = sample(min_runs, min_s, || {
                load(&c.path, &opts).map(drop).map_err(|e| e.to_string())
            })?;
            let read_ms = sample(min_runs, min_s, || {
                read_once(&c.path).map(drop).map_err(|e| e.to_string())
            })?;
            let runs = load_ms.len();
            let (load_ms, read_ms) = (median(load_ms), median(read_ms));
            let voxels = field.len() as f64;
            rows.push(IoBenchRow {
                format: c.format.to_string(),
                file: c
                    .path
                    .file_name()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default(),
                dims: field.dims(),
                file_bytes,
                runs,
                load_ms,
                load_mb_per_s: file_bytes as f64 / 1e6 / (load_ms / 1e3),
                mvoxels_per_s: voxels / 1e6 / (load_ms / 1e3),
                read_ms,
                read_mb_per_s: file_bytes as f64 / 1e6 / (read_ms / 1e3),
            });
        }
        Ok(rows)
    })();
    let _ = std::fs::remove_dir_all(dir);
    result
}

/// The benchmark: N = 256 (quick: 128), files in a fresh folder under the system temp dir.
pub fn run_bench(quick: bool) -> Result<Vec<IoBenchRow>, String> {
    let dir = std::env::temp_dir().join(format!("voxflow-bench-io-{}", std::process::id()));
    if quick {
        run_bench_size(128, 3, 0.3, &dir)
    } else {
        run_bench_size(256, 5, 1.0, &dir)
    }
}

/// The CSV header line of [`write_csv`].
pub const CSV_HEADER: &str = "format,file,dims,file_bytes,runs,load_ms,load_mb_per_s,\
mvoxels_per_s,read_ms,read_mb_per_s,load_over_read";

/// Writes the rows as CSV (one header line).
pub fn write_csv(rows: &[IoBenchRow], path: &Path) -> std::io::Result<()> {
    let mut s = format!("{CSV_HEADER}\n");
    for r in rows {
        s.push_str(&format!(
            "{},{},{},{},{},{:.4},{:.2},{:.2},{:.4},{:.1},{:.3}\n",
            r.format,
            r.file,
            dims_str(r.dims),
            r.file_bytes,
            r.runs,
            r.load_ms,
            r.load_mb_per_s,
            r.mvoxels_per_s,
            r.read_ms,
            r.read_mb_per_s,
            r.load_over_read()
        ));
    }
    crate::util::write_atomic(path, s.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_loads_every_format_and_writes_csv() {
        let dir = std::env::temp_dir().join(format!("voxflow-io-bench-t-{}", std::process::id()));
        let rows = run_bench_size(16, 2, 0.0, &dir).unwrap();
        assert!(!dir.exists(), "the benchmark files are removed");
        let formats: Vec<&str> = rows.iter().map(|r| r.format.as_str()).collect();
        assert_eq!(
            formats,
            [
                "raw",
                "NRRD raw",
                "NRRD gzip",
                "NIfTI-1",
                "NIfTI-1 .gz",
                "TIFF",
                "TIFF deflate",
                "OME-Zarr raw",
                "OME-Zarr gzip"
            ]
        );
        for r in &rows {
            assert!(r.runs >= 2 && r.load_ms > 0.0 && r.read_ms > 0.0, "{r}");
            assert!(r.file_bytes > 0 && r.load_mb_per_s > 0.0, "{r}");
        }
        // Raw holds exactly the samples; gzip makes the file smaller.
        assert_eq!(rows[0].file_bytes, 16 * 16 * 16 * 2);
        assert!(rows[2].file_bytes < rows[1].file_bytes);
        let csv = dir.with_extension("csv");
        write_csv(&rows, &csv).unwrap();
        let text = std::fs::read_to_string(&csv).unwrap();
        let _ = std::fs::remove_file(&csv);
        let cols = CSV_HEADER.split(',').count();
        assert_eq!(text.lines().count(), rows.len() + 1);
        assert!(text.lines().all(|l| l.split(',').count() == cols), "{text}");
    }

    #[test]
    fn median_of_odd_and_even_samples() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
