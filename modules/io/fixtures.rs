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
    assert!(want.len() >= 11, "{} fixtures", want.len());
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
            assert!(close(*got, exp, 1e-6), "{name}: spacing[{a}] {got} vs {exp}");
        }
        if let Some(o) = w.get("origin") {
            for (a, (got, exp)) in i.origin.iter().zip(f64s(o)).enumerate() {
                assert!(close(*got, exp, 1e-6), "{name}: origin[{a}] {got} vs {exp}");
            }
        }
        for (k, got) in [("min", i.min), ("max", i.max), ("mean", i.mean)] {
            let exp = w[k].as_f64().unwrap();
            assert!(close(got, exp, 1e-9), "{name}: {k} {got} vs {exp} ({})", w["writer"]);
        }
    }
}
