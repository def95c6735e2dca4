//! Files written by other tools (tests/data, made by tests/data/make_fixtures.py) read with
//! the writer's dims, spacing, origin and statistics (tests/data/expected.json, computed by
//! the writing library or an independent reader in numpy float64).

use super::formats::LoadOptions;
use super::info::info;

fn repo_data(name: &str) -> std::path::PathBuf {
    std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data")).join(name)
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()).max(1.0)
}

#[test]
fn fixtures_match_their_writers() {
    let text = std::fs::read_to_string(repo_data("expected.json")).unwrap();
    let want: serde_json::Map<String, serde_json::Value> = serde_json::from_str(&text).unwrap();
    assert!(want.len() >= 17, "{} fixtures", want.len());
    let f64s = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    for (name, w) in &want {
        let i = info(&repo_data(name), &LoadOptions::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let dims: Vec<usize> = f64s(&w["dims"]).iter().map(|&d| d as usize).collect();
        // A single-slice DICOM is 3D with z = 1; others list what the writer says.
        assert_eq!(i.dims, dims, "{name}: dims");
        for (a, (got, exp)) in i.spacing.iter().zip(f64s(&w["spacing"])).enumerate() {
            assert!(
                close(*got, exp, 1e-6),
                "{name}: spacing[{a}] {got} vs {exp}"
            );
        }
        if let Some(o) = w.get("origin") {
            // The writer's LPS coordinates (DICOM, ITK) in voxflow's RAS world: x, y negated.
            let lps = w.get("frame").and_then(|f| f.as_str()) == Some("LPS");
            let sign = |a: usize| if lps && a < 2 { -1.0 } else { 1.0 };
            let exp: Vec<f64> = f64s(o)
                .iter()
                .enumerate()
                .map(|(a, v)| sign(a) * v)
                .collect();
            for (a, (got, exp)) in i.origin.iter().zip(exp).enumerate() {
                assert!(close(*got, exp, 1e-6), "{name}: origin[{a}] {got} vs {exp}");
            }
        }
        if let Some(u) = w.get("unit") {
            assert_eq!(i.unit.as_deref(), u.as_str(), "{name}: unit");
        }
        for (k, got) in [("min", i.min), ("max", i.max), ("mean", i.mean)] {
            let exp = w[k].as_f64().unwrap();
            let got = got.unwrap_or(f64::NAN);
            assert!(
                close(got, exp, 1e-9),
                "{name}: {k} {got} vs {exp} ({})",
                w["writer"]
            );
        }
    }
}

#[test]
fn damaged_payloads_of_writer_files_never_load_wrong_voxels() {
    // Every byte of the compressed payload of each file written by another tool, in turn
    // changed: the load is refused with the file's name, or (a byte the decoder never uses,
    // such as gzip's OS field) gives the very same voxels. Checksummed formats only: DICOM's
    // deflated transfer syntax has none (see dicom::inflate_dataset and its tests).
    use super::formats::load;
    let payload_start = |name: &str, b: &[u8]| -> usize {
        if name.ends_with(".nii.gz") {
            0
        } else {
            // NRRD / MetaImage: the line after the header.
            let marker: &[u8] = if name.ends_with(".nrrd") {
                b"\n\n"
            } else {
                b"ElementDataFile = LOCAL\n"
            };
            b.windows(marker.len()).position(|w| w == marker).unwrap() + marker.len()
        }
    };
    for name in [
        "nib_nifti2_u8.nii.gz",
        "nifti2_oblique_4d.nii.gz",
        "sitk_gzip_i16.nrrd",
        "sitk_zlib_f32.mha",
    ] {
        let b = std::fs::read(repo_data(name)).unwrap();
        let good = load(&repo_data(name), &LoadOptions::default()).unwrap();
        let (mut refused, mut same) = (0, 0);
        for at in payload_start(name, &b)..b.len() {
            let mut m = b.clone();
            m[at] ^= 0x5A;
            let p = super::common::test_file(name, &m);
            match load(&p, &LoadOptions::default()) {
                Err(e) => {
                    assert!(e.to_string().contains(name), "{e}");
                    refused += 1;
                }
                Ok(l) => {
                    assert!(
                        l.field.voxels() == good.field.voxels(),
                        "{name}: byte {at} changed, wrong voxels loaded"
                    );
                    same += 1;
                }
            }
        }
        assert!(
            refused > 10 * same.max(1) / 2,
            "{name}: {refused} refused, {same} harmless"
        );
    }
}
