//! A folder of 2D slices (TIFF or PNG, 8/16-bit grey) read as one volume, slice files in
//! natural order (`slice_2` before `slice_10`).
//!
//! - Each file is one slice: PNG through the `image` crate (grey 8 or 16-bit only), TIFF
//!   through [`super::tiff_stack`] (one page). Every slice must have the first one's size and
//!   type; an error names the file that differs.
//! - Spacing and origin come from the load params (`raw.spacing`, `raw.origin` when set; the
//!   other raw fields are ignored for a folder), else x/y from the first TIFF's metadata and
//!   1 for z, at the origin.
//! - The volume's size (first slice × number of files) is checked against the memory cap
//!   before the second slice is decoded.

use super::common::{self, ByteOrder, Bytes, DiskType, Encoding, Parsed, Payload};
use super::error::IoError;
use super::formats::{Format, LoadOptions};
use crate::data::Voxels;
use std::cmp::Ordering;
use std::path::{Path, PathBuf};

/// The file endings a slice folder is made of.
pub const SLICE_EXTENSIONS: [&str; 3] = ["tif", "tiff", "png"];

fn is_slice(p: &Path) -> bool {
    p.is_file()
        && p.extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| SLICE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

/// Whether a folder holds 2D slice images (TIFF or PNG).
pub fn is_slice_folder(dir: &Path) -> bool {
    std::fs::read_dir(dir)
        .map(|rd| rd.flatten().any(|e| is_slice(&e.path())))
        .unwrap_or(false)
}

/// Natural order: runs of digits compare as numbers, the rest as text.
pub fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (mut x, mut y) = (a.as_bytes(), b.as_bytes());
    loop {
        match (x.first(), y.first()) {
            (None, None) => return a.cmp(b),
            (None, _) => return Ordering::Less,
            (_, None) => return Ordering::Greater,
            (Some(c), Some(d)) if c.is_ascii_digit() && d.is_ascii_digit() => {
                let n = x.iter().take_while(|c| c.is_ascii_digit()).count();
                let m = y.iter().take_while(|c| c.is_ascii_digit()).count();
                let (s, t) = (&x[..n], &y[..m]);
                let strip = |v: &[u8]| -> Vec<u8> {
                    let z = v.iter().take_while(|&&c| c == b'0').count();
                    v[z..].to_vec()
                };
                let (s2, t2) = (strip(s), strip(t));
                let o = s2.len().cmp(&t2.len()).then_with(|| s2.cmp(&t2));
                if o != Ordering::Equal {
                    return o;
                }
                x = &x[n..];
                y = &y[m..];
            }
            (Some(c), Some(d)) => {
                let o = c.to_ascii_lowercase().cmp(&d.to_ascii_lowercase());
                if o != Ordering::Equal {
                    return o;
                }
                x = &x[1..];
                y = &y[1..];
            }
        }
    }
}

/// One decoded slice: width, height, disk type, samples, x/y spacing and unit if known.
struct Slice {
    w: usize,
    h: usize,
    disk: DiskType,
    voxels: Voxels,
    spacing_xy: Option<([f64; 2], Option<String>)>,
}

fn read_slice(file: &Path, opts: &LoadOptions) -> Result<Slice, IoError> {
    let is_png = file
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if is_png {
        let img = image::ImageReader::open(file)
            .map_err(|e| IoError::os(file, e))?
            .with_guessed_format()
            .map_err(|e| IoError::os(file, e))?
            .decode()
            .map_err(|e| IoError::invalid(file, format!("PNG does not decode: {e}")))?;
        let (w, h) = (img.width() as usize, img.height() as usize);
        return match img {
            image::DynamicImage::ImageLuma8(b) => Ok(Slice {
                w,
                h,
                disk: DiskType::U8,
                voxels: Voxels::U8(b.into_raw()),
                spacing_xy: None,
            }),
            image::DynamicImage::ImageLuma16(b) => Ok(Slice {
                w,
                h,
                disk: DiskType::U16,
                voxels: Voxels::U16(b.into_raw()),
                spacing_xy: None,
            }),
            other => Err(IoError::unsupported(
                file,
                format!(
                    "PNG slice of colour type {:?}: only 8/16-bit grey slices form a volume",
                    other.color()
                ),
            )),
        };
    }
    // The folder reports progress per slice, not each slice's reader per page.
    let one = LoadOptions {
        progress: None,
        ..*opts
    };
    let mut p = super::tiff_stack::parse(file, &one)?;
    if p.dims[2] != 1 {
        return Err(IoError::invalid(
            file,
            format!(
                "a slice file must hold one page, this one has {}",
                p.dims[2]
            ),
        ));
    }
    let voxels = p
        .decoded
        .take()
        .ok_or_else(|| IoError::invalid(file, "no TIFF page decoded"))?;
    let known = p.unit.is_some();
    Ok(Slice {
        w: p.dims[0],
        h: p.dims[1],
        disk: p.disk,
        voxels,
        spacing_xy: known.then(|| ([p.spacing[0], p.spacing[1]], p.unit.clone())),
    })
}

fn append(o: &mut Voxels, v: Voxels) -> bool {
    match (o, v) {
        (Voxels::U8(a), Voxels::U8(b)) => a.extend(b),
        (Voxels::U16(a), Voxels::U16(b)) => a.extend(b),
        (Voxels::I16(a), Voxels::I16(b)) => a.extend(b),
        (Voxels::F32(a), Voxels::F32(b)) => a.extend(b),
        _ => return false,
    }
    true
}

pub(crate) fn parse(dir: &Path, opts: &LoadOptions) -> Result<Parsed, IoError> {
    let rd = std::fs::read_dir(dir).map_err(|e| IoError::os(dir, e))?;
    let mut files: Vec<PathBuf> = rd
        .flatten()
        .map(|e| e.path())
        .filter(|p| is_slice(p))
        .collect();
    files.sort_by(|a, b| {
        let n = |p: &PathBuf| {
            p.file_name()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        };
        natural_cmp(&n(a), &n(b))
    });
    let first = files
        .first()
        .ok_or_else(|| IoError::invalid(dir, "no .tif, .tiff or .png slices in this folder"))?;
    let s0 = read_slice(first, opts)?;
    let n = files.len();
    let per = (s0.w as u64) * (s0.h as u64) * s0.disk.voxel_type().size() as u64;
    let needed = per.saturating_mul(n as u64);
    let cap = common::memory_cap(opts);
    if needed > cap {
        return Err(IoError::TooLarge {
            path: dir.to_path_buf(),
            needed,
            cap,
        });
    }
    let (w, h, disk) = (s0.w, s0.h, s0.disk);
    let spacing_xy = s0.spacing_xy.clone();
    let mut out = s0.voxels;
    for (k, f) in files.iter().enumerate().skip(1) {
        let s = read_slice(f, opts)?;
        if (s.w, s.h, s.disk) != (w, h, disk) {
            return Err(IoError::invalid(
                f,
                format!(
                    "slice {k} is {}×{} {}, the first slice ({}) is {w}×{h} {}: every slice of a stack must agree",
                    s.w,
                    s.h,
                    s.disk.name(),
                    first.file_name().map(|x| x.to_string_lossy().into_owned()).unwrap_or_default(),
                    disk.name()
                ),
            ));
        }
        if !append(&mut out, s.voxels) {
            return Err(IoError::invalid(f, "slice decodes to another sample type"));
        }
        if let Some(c) = opts.cancel {
            if c() {
                return Err(IoError::Cancelled {
                    path: dir.to_path_buf(),
                });
            }
        }
        if let Some(pr) = opts.progress {
            pr((k + 1) as f32 / n as f32);
        }
    }
    let mut notes = vec![format!(
        "{n} slice files in natural order, {} … {}",
        first
            .file_name()
            .map(|x| x.to_string_lossy().into_owned())
            .unwrap_or_default(),
        files[n - 1]
            .file_name()
            .map(|x| x.to_string_lossy().into_owned())
            .unwrap_or_default()
    )];
    let (spacing, origin, unit) = match (&opts.raw, &spacing_xy) {
        (Some(r), _) => (r.spacing, r.origin, None),
        (None, Some((xy, u))) => {
            notes.push("x/y spacing from the first slice's TIFF metadata, z spacing 1 (set raw.spacing to place the slices)".into());
            ([xy[0], xy[1], 1.0], [0.0; 3], u.clone())
        }
        (None, None) => {
            notes.push(
                "spacing 1 at the origin (set raw.spacing and raw.origin to place the slices)"
                    .into(),
            );
            ([1.0; 3], [0.0; 3], None)
        }
    };
    Ok(Parsed {
        format: Format::Slices,
        dims: [w, h, n],
        frames: 1,
        disk,
        byte_order: None,
        spacing,
        origin,
        direction: crate::data::IDENTITY3,
        orientation: "none (slice images: rows top to bottom)".into(),
        rescale: None,
        payload: Payload {
            bytes: Bytes::Owned(Vec::new()),
            offset: 0,
            encoding: Encoding::Raw,
            skip: 0,
            order: ByteOrder::Little,
            file: dir.to_path_buf(),
        },
        decoded: Some(out),
        unit,
        space: None,
        notes,
    })
}

#[cfg(test)]
mod tests {
    use super::super::formats::load;
    use super::super::raw::RawParams;
    use super::*;

    #[test]
    fn natural_order() {
        let mut v = vec![
            "s_10.png",
            "s_2.png",
            "s_1.png",
            "S_3.png",
            "s_002b.png",
            "s_02.png",
        ];
        v.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(
            v,
            [
                "s_1.png",
                "s_02.png",
                "s_2.png",
                "s_002b.png",
                "S_3.png",
                "s_10.png"
            ]
        );
    }

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("voxflow-slices-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn png_folder_in_natural_order_with_params() {
        let d = dir("png");
        for z in [1u16, 2, 10] {
            let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(3, 2, |x, y| {
                image::Luma([z * 1000 + (y * 3 + x) as u16])
            });
            img.save(d.join(format!("slice_{z}.png"))).unwrap();
        }
        std::fs::write(d.join("notes.txt"), "not a slice").unwrap();
        let raw = RawParams {
            spacing: [0.5, 0.5, 2.0],
            origin: [1.0, 2.0, 3.0],
            ..RawParams::default()
        };
        let l = load(
            &d,
            &LoadOptions {
                raw: Some(raw),
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(l.field.dims(), [3, 2, 3]);
        assert_eq!(l.field.spacing(), [0.5, 0.5, 2.0]);
        assert_eq!(l.field.origin(), [1.0, 2.0, 3.0]);
        let v: Vec<f64> = (0..18).map(|i| l.field.voxels().get_f64(i)).collect();
        let want: Vec<f64> = [1u16, 2, 10]
            .iter()
            .flat_map(|z| (0..6).map(move |i| f64::from(z * 1000 + i)))
            .collect();
        assert_eq!(v, want);
        // A slice of another size is an error naming it.
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(4, 2)
            .save(d.join("slice_11.png"))
            .unwrap();
        let e = load(&d, &LoadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("slice_11.png") && e.contains("4×2"), "{e}");
        // An 8-bit slice among 16-bit ones, too.
        std::fs::remove_file(d.join("slice_11.png")).unwrap();
        image::ImageBuffer::<image::Luma<u8>, Vec<u8>>::new(3, 2)
            .save(d.join("slice_12.png"))
            .unwrap();
        let e = load(&d, &LoadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("slice_12.png") && e.contains("uint8"), "{e}");
        // A colour slice is refused.
        std::fs::remove_file(d.join("slice_12.png")).unwrap();
        image::RgbImage::new(3, 2)
            .save(d.join("slice_13.png"))
            .unwrap();
        let e = load(&d, &LoadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("slice_13.png") && e.contains("grey"), "{e}");
        // A truncated slice is an error, not a panic.
        std::fs::write(
            d.join("slice_13.png"),
            &std::fs::read(d.join("slice_1.png")).unwrap()[..30],
        )
        .unwrap();
        assert!(load(&d, &LoadOptions::default()).is_err());
    }

    fn tiff_slice(path: &Path, w: u32, h: u32, z: u16) {
        let file = std::fs::File::create(path).unwrap();
        let mut enc = ::tiff::encoder::TiffEncoder::new(std::io::BufWriter::new(file))
            .unwrap()
            .with_compression(::tiff::encoder::Compression::Deflate(
                ::tiff::encoder::compression::DeflateLevel::Balanced,
            ));
        let v: Vec<u16> = (0..w * h).map(|i| z * 100 + i as u16).collect();
        enc.write_image::<::tiff::encoder::colortype::Gray16>(w, h, &v)
            .unwrap();
    }

    #[test]
    fn damaged_slices_are_errors_naming_the_slice() {
        let d = dir("damaged");
        for z in 1..=3u16 {
            tiff_slice(&d.join(format!("img{z}.tif")), 16, 12, z);
        }
        let l = load(&d, &LoadOptions::default()).unwrap();
        assert_eq!(l.field.dims(), [16, 12, 3]);
        let good = std::fs::read(d.join("img2.tif")).unwrap();
        // A byte in the middle of the deflate strip (tiff writes the strip after the 8-byte
        // header): the strip's Adler-32 no longer matches.
        let mut m = good.clone();
        m[8 + 40] ^= 0x10;
        std::fs::write(d.join("img2.tif"), &m).unwrap();
        let e = load(&d, &LoadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("img2.tif") && e.contains("at byte"), "{e}");
        // Truncated in the strip, then in the IFD.
        for cut in [30, good.len() - 10] {
            std::fs::write(d.join("img2.tif"), &good[..cut]).unwrap();
            let e = load(&d, &LoadOptions::default()).unwrap_err().to_string();
            assert!(e.contains("img2.tif"), "cut {cut}: {e}");
        }
        // A PNG slice with a damaged IDAT byte (its chunk CRC fails).
        let p = dir("damaged-png");
        for z in 1..=2u16 {
            image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(9, 7, |x, y| {
                image::Luma([z * 1000 + (y * 9 + x) as u16])
            })
            .save(p.join(format!("s{z}.png")))
            .unwrap();
        }
        let mut b = std::fs::read(p.join("s2.png")).unwrap();
        let idat = b.windows(4).position(|w| w == b"IDAT").unwrap();
        b[idat + 10] ^= 0x01;
        std::fs::write(p.join("s2.png"), &b).unwrap();
        let e = load(&p, &LoadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("s2.png"), "{e}");
    }

    #[test]
    fn fuzz_one_slice_of_a_folder() {
        // Deterministic mutations of one TIFF and one PNG slice among good ones: Ok or Err,
        // never a panic.
        let mut rng = super::super::common::Rng(0x511CE);
        for (kind, name) in [("tif", "b.tif"), ("png", "b.png")] {
            let d = dir(&format!("fuzz-{kind}"));
            let write = |path: &Path, z: u16| {
                if kind == "tif" {
                    tiff_slice(path, 8, 6, z)
                } else {
                    image::ImageBuffer::<image::Luma<u8>, Vec<u8>>::from_fn(8, 6, |x, y| {
                        image::Luma([(z as u32 * 50 + y * 8 + x) as u8])
                    })
                    .save(path)
                    .unwrap()
                }
            };
            write(&d.join(format!("a.{kind}")), 1);
            write(&d.join(name), 2);
            write(&d.join(format!("c.{kind}")), 3);
            let valid = std::fs::read(d.join(name)).unwrap();
            let opts = LoadOptions {
                max_bytes: Some(64 << 20),
                ..Default::default()
            };
            for case in 0..150 {
                std::fs::write(d.join(name), rng.mutate(&valid)).unwrap();
                let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    if let Err(e) = load(&d, &opts) {
                        assert!(e.to_string().contains(name), "{e}");
                    }
                }));
                assert!(r.is_ok(), "{kind} case {case} panicked or named no file");
            }
        }
    }
}
