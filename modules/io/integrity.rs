//! Integrity of compressed payloads, across every reader that inflates: a stream damaged in
//! the middle (not only at the end) must be refused with an error naming the file and the
//! check that failed, never decode to wrong voxels and never panic.
//!
//! Each case writes a small file of a known `u16` ramp with a compressed payload, then flips
//! bytes at several places inside the compressed bytes. Stored (uncompressed-deflate) streams
//! make the checksum the only line of defence, so those cases must name CRC-32 / Adler-32.

use super::common::test_file;
use super::formats::{load, LoadOptions};
use super::info::info;
use std::io::Write;

const DIMS: [usize; 3] = [16, 16, 8];

fn values() -> Vec<u16> {
    (0..DIMS.iter().product::<usize>())
        .map(|i| ((i * 7919) % 1021 + i / 64) as u16)
        .collect()
}

fn le_bytes() -> Vec<u8> {
    values().iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn gz(b: &[u8], level: u32) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::new(level));
    e.write_all(b).unwrap();
    e.finish().unwrap()
}

fn zlib(b: &[u8], level: u32) -> Vec<u8> {
    let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::new(level));
    e.write_all(b).unwrap();
    e.finish().unwrap()
}

/// A file: its name, bytes, and the range of the compressed bytes inside it.
struct Case {
    name: &'static str,
    bytes: Vec<u8>,
    z: std::ops::Range<usize>,
    /// The word a checksum failure names.
    check: &'static str,
}

fn nrrd(level: u32) -> Case {
    let mut f =
        b"NRRD0004\ntype: uint16\ndimension: 3\nsizes: 16 16 8\nendian: little\nencoding: gzip\n\n"
            .to_vec();
    let s = f.len();
    f.extend(gz(&le_bytes(), level));
    let e = f.len();
    Case {
        name: "a.nrrd",
        bytes: f,
        z: s..e,
        check: "CRC-32",
    }
}

fn nifti_gz(level: u32) -> Case {
    let mut h = vec![0u8; 352];
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    for (i, d) in [3i16, 16, 16, 8, 1, 1, 1, 1].iter().enumerate() {
        h[40 + 2 * i..42 + 2 * i].copy_from_slice(&d.to_le_bytes());
    }
    h[70..72].copy_from_slice(&512i16.to_le_bytes()); // uint16
    h[72..74].copy_from_slice(&16i16.to_le_bytes());
    for i in 0..4 {
        h[76 + 4 * i..80 + 4 * i].copy_from_slice(&1f32.to_le_bytes());
    }
    h[108..112].copy_from_slice(&352f32.to_le_bytes());
    h[344..348].copy_from_slice(b"n+1\0");
    h.extend(le_bytes());
    let z = gz(&h, level);
    // The samples start 352 bytes into the inflated stream; damage past the first quarter.
    let n = z.len();
    Case {
        name: "a.nii.gz",
        bytes: z,
        z: n / 4..n,
        check: "CRC-32",
    }
}

fn mha(level: u32) -> Case {
    let d = zlib(&le_bytes(), level);
    let mut f = format!(
        "ObjectType = Image\nNDims = 3\nDimSize = 16 16 8\nElementType = MET_USHORT\nBinaryData = True\nBinaryDataByteOrderMSB = False\nCompressedData = True\nCompressedDataSize = {}\nElementDataFile = LOCAL\n",
        d.len()
    )
    .into_bytes();
    let s = f.len();
    f.extend(d);
    let e = f.len();
    Case {
        name: "a.mha",
        bytes: f,
        z: s..e,
        check: "Adler-32",
    }
}

fn vti(level: u32) -> Case {
    let data = le_bytes();
    let bs = 1024;
    let chunks: Vec<Vec<u8>> = data.chunks(bs).map(|c| zlib(c, level)).collect();
    let mut h = Vec::new();
    h.extend((chunks.len() as u32).to_le_bytes());
    h.extend((bs as u32).to_le_bytes());
    h.extend(((data.len() % bs) as u32).to_le_bytes());
    for c in &chunks {
        h.extend((c.len() as u32).to_le_bytes());
    }
    let mut f = b"<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt32\" compressor=\"vtkZLibDataCompressor\">\n\
<ImageData WholeExtent=\"0 15 0 15 0 7\" Origin=\"0 0 0\" Spacing=\"1 1 1\">\n<Piece Extent=\"0 15 0 15 0 7\">\n<PointData Scalars=\"s\">\n\
<DataArray type=\"UInt16\" Name=\"s\" format=\"appended\" offset=\"0\"/>\n</PointData>\n<CellData/>\n</Piece>\n</ImageData>\n<AppendedData encoding=\"raw\">\n   _".to_vec();
    f.extend(&h);
    // Damage the third block (of four): checked per block, not only at the end.
    let s = f.len() + chunks[0].len() + chunks[1].len();
    let e = s + chunks[2].len();
    f.extend(chunks.concat());
    f.extend_from_slice(b"\n</AppendedData>\n</VTKFile>\n");
    Case {
        name: "a.vti",
        bytes: f,
        z: s..e,
        check: "Adler-32",
    }
}

fn amira(level: u32) -> Case {
    let d = zlib(&le_bytes(), level);
    let mut f = format!(
        "# AmiraMesh BINARY-LITTLE-ENDIAN 2.1\n\ndefine Lattice 16 16 8\n\nParameters {{\n    BoundingBox 0 15 0 15 0 7,\n    CoordType \"uniform\"\n}}\n\nLattice {{ ushort Data }} @1(HxZip,{})\n\n# Data section follows\n@1\n",
        d.len()
    )
    .into_bytes();
    let s = f.len();
    f.extend(d);
    let e = f.len();
    f.push(b'\n');
    Case {
        name: "a.am",
        bytes: f,
        z: s..e,
        check: "Adler-32",
    }
}

fn cases(level: u32) -> Vec<Case> {
    vec![
        nrrd(level),
        nifti_gz(level),
        mha(level),
        vti(level),
        amira(level),
    ]
}

fn opts() -> LoadOptions<'static> {
    LoadOptions::default()
}

#[test]
fn intact_files_read_exactly() {
    let want: Vec<f64> = values().iter().map(|&v| f64::from(v)).collect();
    for level in [0, 6] {
        for c in cases(level) {
            let p = test_file(c.name, &c.bytes);
            let l = load(&p, &opts()).unwrap_or_else(|e| panic!("{}: {e}", c.name));
            assert_eq!(l.field.dims(), DIMS, "{}", c.name);
            let got: Vec<f64> = (0..want.len())
                .map(|i| l.field.voxels().get_f64(i))
                .collect();
            assert_eq!(got, want, "{}", c.name);
        }
    }
}

#[test]
fn damage_in_the_middle_is_refused() {
    for level in [0, 1, 6, 9] {
        for c in cases(level) {
            let len = c.z.len();
            // Ten places spread over the middle of the compressed bytes, two kinds of damage.
            for k in 1..=10 {
                for flip in [0x01u8, 0xff] {
                    let at = c.z.start + len * (20 + 6 * k) / 100;
                    let mut b = c.bytes.clone();
                    b[at] ^= flip;
                    let p = test_file(c.name, &b);
                    let r = load(&p, &opts());
                    let e = match r {
                        Ok(_) => panic!(
                            "{} (level {level}): byte {at} of {} damaged but the file loaded",
                            c.name,
                            b.len()
                        ),
                        Err(e) => e.to_string(),
                    };
                    assert!(e.contains(c.name), "{e}");
                    assert!(e.contains("at byte"), "{e}");
                    if level == 0 && !c.name.ends_with(".vti") {
                        // A stored block has no structure to break: only the checksum sees it.
                        assert!(e.contains(c.check), "{} level 0: {e}", c.name);
                    }
                    assert!(info(&p, &opts()).is_err(), "{}: info accepted it", c.name);
                }
            }
        }
    }
}

#[test]
fn stored_vti_block_damage_names_adler() {
    let c = vti(0);
    let mut b = c.bytes.clone();
    // Past the 2-byte zlib header and 5-byte stored-block header of the third block.
    b[c.z.start + 100] ^= 0x10;
    let e = load(&test_file(c.name, &b), &opts())
        .unwrap_err()
        .to_string();
    assert!(e.contains("Adler-32"), "{e}");
}

#[test]
fn truncated_trailers_are_refused() {
    for c in cases(6) {
        // Cut inside the trailer (gzip: 8 bytes, zlib: 4 bytes) of the compressed stream.
        let mut b = c.bytes.clone();
        b.drain(c.z.end - 2..c.z.end);
        let r = load(&test_file(c.name, &b), &opts());
        assert!(r.is_err(), "{}: trailer cut but the file loaded", c.name);
    }
}

#[test]
fn a_damaged_later_frame_fails_loading_frame_zero() {
    // 4D NIfTI: the damage sits in frame 1; asking for frame 0 still verifies the stream.
    let mut h = vec![0u8; 352];
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    for (i, d) in [4i16, 16, 16, 8, 2, 1, 1, 1].iter().enumerate() {
        h[40 + 2 * i..42 + 2 * i].copy_from_slice(&d.to_le_bytes());
    }
    h[70..72].copy_from_slice(&512i16.to_le_bytes());
    h[72..74].copy_from_slice(&16i16.to_le_bytes());
    for i in 0..5 {
        h[76 + 4 * i..80 + 4 * i].copy_from_slice(&1f32.to_le_bytes());
    }
    h[108..112].copy_from_slice(&352f32.to_le_bytes());
    h[344..348].copy_from_slice(b"n+1\0");
    h.extend(le_bytes());
    h.extend(le_bytes());
    let mut z = gz(&h, 0);
    let n = z.len();
    z[n * 3 / 4] ^= 0x04;
    let e = load(&test_file("f.nii.gz", &z), &opts())
        .unwrap_err()
        .to_string();
    assert!(e.contains("CRC-32") && e.contains("f.nii.gz"), "{e}");
}

#[test]
fn concatenated_gzip_members_are_each_verified() {
    let d = le_bytes();
    let (a, b) = d.split_at(3000);
    let mut f =
        b"NRRD0004\ntype: uint16\ndimension: 3\nsizes: 16 16 8\nendian: little\nencoding: gzip\n\n"
            .to_vec();
    let s = f.len();
    f.extend(gz(a, 0));
    let m2 = f.len();
    f.extend(gz(b, 0));
    assert!(load(&test_file("m.nrrd", &f), &opts()).is_ok());
    let mut g = f.clone();
    g[s + (m2 - s) / 2] ^= 1;
    let e = load(&test_file("m.nrrd", &g), &opts())
        .unwrap_err()
        .to_string();
    assert!(e.contains("CRC-32") && e.contains("member 1"), "{e}");
    let mut g = f.clone();
    g[m2 + (f.len() - m2) / 2] ^= 1;
    let e = load(&test_file("m.nrrd", &g), &opts())
        .unwrap_err()
        .to_string();
    assert!(e.contains("CRC-32") && e.contains("member 2"), "{e}");
}
