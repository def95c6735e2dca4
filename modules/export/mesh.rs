//! `io.export_mesh`: writes a mesh as binary PLY, OBJ or binary STL — deterministic bytes
//! for the same mesh, written atomically.
//!
//! Formats: PLY (Turk, "The PLY Polygon File Format", 1994; binary_little_endian 1.0 with
//! x y z nx ny nz [+ scalar] and int vertex lists), Wavefront OBJ (`v`, `vn`, `f a//a …`,
//! 1-based), STL (80-byte header, u32 count, per facet normal + 3 vertices + u16).

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};
use voxflow::data::Mesh;
use voxflow::graph::{
    Inputs, ModuleInfo, NodeError, NodeModule, Outputs, ParamDoc, ParamError, ParamMeta,
    ParamRules, PortSpec, PortType, RunContext,
};

/// Mesh file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum MeshFormat {
    /// From the file extension (.ply, .obj, .stl).
    #[default]
    Auto,
    Ply,
    Obj,
    Stl,
}

impl MeshFormat {
    /// Resolves `Auto` from a path's extension.
    pub fn resolve(self, path: &Path) -> Result<MeshFormat, String> {
        if self != MeshFormat::Auto {
            return Ok(self);
        }
        match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
            Some("ply") => Ok(MeshFormat::Ply),
            Some("obj") => Ok(MeshFormat::Obj),
            Some("stl") => Ok(MeshFormat::Stl),
            _ => Err(format!(
                "cannot tell the mesh format of {} from its extension; use .ply, .obj or .stl or set format",
                path.display()
            )),
        }
    }
}

/// Encodes a mesh in memory (the kernel; pure).
pub fn encode(mesh: &Mesh, format: MeshFormat) -> Result<Vec<u8>, String> {
    mesh.validate()?;
    let mut out = Vec::new();
    let normals = |i: usize| mesh.normals.get(i).copied().unwrap_or([0.0; 3]);
    match format {
        MeshFormat::Auto => return Err("format must be resolved first".into()),
        MeshFormat::Ply => {
            // Normals only where the mesh has them (`normals: None`): zeros would read as
            // normals to a viewer that uses them.
            let has_n = !mesh.normals.is_empty();
            let mut h = format!(
                "ply\nformat binary_little_endian 1.0\ncomment written by voxflow\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n",
                mesh.vertex_count()
            );
            if has_n {
                h.push_str("property float nx\nproperty float ny\nproperty float nz\n");
            }
            if mesh.scalars.is_some() {
                h.push_str("property float scalar\n");
            }
            h.push_str(&format!(
                "element face {}\nproperty list uchar int vertex_indices\nend_header\n",
                mesh.triangle_count()
            ));
            // The exact size: a large mesh's buffer is not regrown (and copied) on the way.
            let nf = if has_n { 6 } else { 3 };
            let per_vertex = 4 * nf + if mesh.scalars.is_some() { 4 } else { 0 };
            out.reserve_exact(
                h.len() + mesh.vertex_count() * per_vertex + mesh.triangle_count() * 13,
            );
            out.extend_from_slice(h.as_bytes());
            // One record at a time, assembled in a fixed array and appended whole: an append
            // per number cost a capacity check each (Marschner–Lobb 256³ mesh, `cargo bench
            // --bench kernels -- ply_encode`, alternated runs, medians 12.0–16.5 → 8.3–11.7 ms).
            let mut rec = [0u8; 28];
            for (i, p) in mesh.positions.iter().enumerate() {
                for (k, v) in p.iter().chain(normals(i).iter()).take(nf).enumerate() {
                    rec[4 * k..4 * k + 4].copy_from_slice(&v.to_le_bytes());
                }
                if let Some(s) = &mesh.scalars {
                    rec[4 * nf..4 * nf + 4].copy_from_slice(&s[i].to_le_bytes());
                }
                out.extend_from_slice(&rec[..per_vertex]);
            }
            let mut face = [3u8; 13];
            for t in mesh.triangles() {
                for (k, i) in t.iter().enumerate() {
                    face[1 + 4 * k..5 + 4 * k].copy_from_slice(&(*i as i32).to_le_bytes());
                }
                out.extend_from_slice(&face);
            }
        }
        MeshFormat::Obj => {
            let _ = writeln!(
                out,
                "# written by voxflow: {} vertices, {} triangles",
                mesh.vertex_count(),
                mesh.triangle_count()
            );
            for p in &mesh.positions {
                let _ = writeln!(out, "v {} {} {}", p[0], p[1], p[2]);
            }
            let has_n = !mesh.normals.is_empty();
            for n in &mesh.normals {
                let _ = writeln!(out, "vn {} {} {}", n[0], n[1], n[2]);
            }
            for t in mesh.triangles() {
                let [a, b, c] = t.map(|i| i + 1);
                if has_n {
                    let _ = writeln!(out, "f {a}//{a} {b}//{b} {c}//{c}");
                } else {
                    let _ = writeln!(out, "f {a} {b} {c}");
                }
            }
        }
        MeshFormat::Stl => {
            let mut header = [0u8; 80];
            let tag = b"voxflow binary STL";
            header[..tag.len()].copy_from_slice(tag);
            out.reserve_exact(84 + mesh.triangle_count() * 50);
            out.extend_from_slice(&header);
            let n =
                u32::try_from(mesh.triangle_count()).map_err(|_| "too many triangles for STL")?;
            out.extend_from_slice(&n.to_le_bytes());
            for t in mesh.triangles() {
                let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
                let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
                let mut nrm = [
                    e1[1] * e2[2] - e1[2] * e2[1],
                    e1[2] * e2[0] - e1[0] * e2[2],
                    e1[0] * e2[1] - e1[1] * e2[0],
                ];
                let l = (nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]).sqrt();
                if l > 0.0 {
                    nrm = nrm.map(|v| v / l);
                }
                for v in nrm.iter().chain(a.iter()).chain(b.iter()).chain(c.iter()) {
                    out.extend_from_slice(&v.to_le_bytes());
                }
                out.extend_from_slice(&0u16.to_le_bytes());
            }
        }
    }
    Ok(out)
}

/// Params of `io.export_mesh`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExportMeshParams {
    /// Output file; a relative path is resolved against the run's output folder
    /// (`voxflow run --out`), or the project's folder when there is none.
    pub path: String,
    pub format: MeshFormat,
}

impl Default for ExportMeshParams {
    fn default() -> Self {
        ExportMeshParams {
            path: "mesh.ply".into(),
            format: MeshFormat::Auto,
        }
    }
}

impl ParamRules for ExportMeshParams {
    fn validate(&self) -> Result<(), ParamError> {
        if self.path.trim().is_empty() {
            return Err(ParamError::new("path", "must not be empty"));
        }
        MeshFormat::resolve(self.format, Path::new(&self.path))
            .map_err(|e| ParamError::new("path", e))?;
        // An explicit format that another known extension contradicts: programs go by the
        // extension, and a PLY named `.stl` fails in a slicer.
        if self.format != MeshFormat::Auto {
            if let Ok(by_name) = MeshFormat::Auto.resolve(Path::new(&self.path)) {
                if by_name != self.format {
                    return Err(ParamError::new(
                        "format",
                        format!(
                            "{:?} contradicts the path {:?}, whose extension names {by_name:?} \
                             (programs open a file by its extension): change one, or use Auto",
                            self.format, self.path
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc {
                name: "path",
                doc: "output file (.ply, .obj, .stl), relative to the output folder",
            },
            ParamDoc {
                name: "format",
                doc: "Auto | Ply | Obj | Stl",
            },
        ]
    }

    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::*;
        vec![
            ParamMeta::new("path", "File", save_path(&["ply", "obj", "stl"]))
                .doc("relative paths go to the run's output folder"),
            ParamMeta::new("format", "Format", choice(&["Auto", "Ply", "Obj", "Stl"]))
                .doc("Auto = from the file extension"),
        ]
    }
}

/// The `io.export_mesh` module (a sink).
pub struct ExportMesh;

impl NodeModule for ExportMesh {
    type Params = ExportMeshParams;
    fn info() -> ModuleInfo {
        ModuleInfo {
            type_id: "io.export_mesh",
            name: "Export mesh",
            type_version: 1,
            doc: "Writes a mesh as binary PLY, OBJ or binary STL (deterministic, atomic).",
            inputs: vec![PortSpec::input("mesh", PortType::Mesh, "the mesh to write")],
            outputs: vec![],
            sink: true,
        }
    }
    fn run(p: &ExportMeshParams, inputs: &Inputs, ctx: &RunContext) -> Result<Outputs, NodeError> {
        let mesh = inputs.mesh("mesh")?;
        let path = ctx.resolve_output(&p.path)?;
        let format = p.format.resolve(&path)?;
        let bytes = encode(mesh, format)?;
        voxflow::util::write_atomic(&path, &bytes)
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        Ok(Outputs::new())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> Mesh {
        Mesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 0.0],
                [0.0, 1.0, 0.0],
            ],
            normals: vec![[0.0, 0.0, 1.0]; 4],
            indices: vec![0, 1, 2, 0, 2, 3],
            scalars: Some(vec![0.0, 1.0, 2.0, 3.0]),
        }
    }

    #[test]
    fn a_format_the_extension_contradicts_is_refused() {
        let p = |path: &str, format| ExportMeshParams {
            path: path.into(),
            format,
        };
        let e = p("mesh.stl", MeshFormat::Ply).validate().unwrap_err();
        assert_eq!(e.field, "format");
        assert!(e.to_string().contains("names Stl"), "{e}");
        assert!(p("mesh.stl", MeshFormat::Stl).validate().is_ok());
        assert!(p("mesh.STL", MeshFormat::Auto).validate().is_ok());
        // An extension that names no mesh format leaves the format to the param.
        assert!(p("mesh.bin", MeshFormat::Ply).validate().is_ok());
    }

    #[test]
    fn ply_layout() {
        let b = encode(&quad(), MeshFormat::Ply).unwrap();
        let text = String::from_utf8_lossy(&b);
        let end = text.find("end_header\n").unwrap() + "end_header\n".len();
        assert!(text.starts_with("ply\nformat binary_little_endian 1.0\n"));
        assert!(
            text[..end].contains("element vertex 4\n") && text[..end].contains("element face 2\n")
        );
        // 4 vertices × 7 floats + 2 faces × (1 + 3 × 4) bytes.
        assert_eq!(b.len() - end, 4 * 7 * 4 + 2 * 13);
        assert_eq!(b[end + 4 * 28], 3);
    }

    #[test]
    fn ply_values_read_back() {
        let m = quad();
        let b = encode(&m, MeshFormat::Ply).unwrap();
        let end = b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        let f = |o: usize| f32::from_le_bytes(b[o..o + 4].try_into().unwrap());
        for (i, p) in m.positions.iter().enumerate() {
            let o = end + i * 28;
            let want = [
                p[0],
                p[1],
                p[2],
                m.normals[i][0],
                m.normals[i][1],
                m.normals[i][2],
            ];
            assert_eq!((0..6).map(|k| f(o + 4 * k)).collect::<Vec<_>>(), want);
            assert_eq!(f(o + 24), m.scalars.as_ref().unwrap()[i]);
        }
        let faces = end + 4 * 28;
        for (t, tri) in m.indices.chunks(3).enumerate() {
            let o = faces + t * 13;
            assert_eq!(b[o], 3);
            for (k, &v) in tri.iter().enumerate() {
                let at = o + 1 + 4 * k;
                assert_eq!(
                    i32::from_le_bytes(b[at..at + 4].try_into().unwrap()),
                    v as i32
                );
            }
        }
        // Without scalars a vertex is 24 bytes.
        let mut plain = quad();
        plain.scalars = None;
        let b = encode(&plain, MeshFormat::Ply).unwrap();
        let end = b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        assert_eq!(b.len() - end, 4 * 24 + 2 * 13);
        assert_eq!(
            f32::from_le_bytes(b[end + 24..end + 28].try_into().unwrap()),
            1.0
        );
        // Without normals (`normals: None`) there are no normal properties: a vertex is its
        // position and scalar, 16 bytes.
        let mut bare = quad();
        bare.normals.clear();
        let b = encode(&bare, MeshFormat::Ply).unwrap();
        let end = b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        assert!(!String::from_utf8_lossy(&b[..end]).contains("nx"));
        assert_eq!(b.len() - end, 4 * 16 + 2 * 13);
        let f = |o: usize| f32::from_le_bytes(b[o..o + 4].try_into().unwrap());
        assert_eq!(
            [f(end + 16), f(end + 20), f(end + 24), f(end + 28)],
            [1.0, 0.0, 0.0, 1.0]
        );
    }

    #[test]
    fn obj_is_one_based() {
        let b = encode(&quad(), MeshFormat::Obj).unwrap();
        let s = String::from_utf8(b).unwrap();
        assert!(s.contains("f 1//1 2//2 3//3\n") && s.contains("f 1//1 3//3 4//4\n"));
        assert_eq!(s.lines().filter(|l| l.starts_with("v ")).count(), 4);
    }

    #[test]
    fn stl_size_and_normal() {
        let b = encode(&quad(), MeshFormat::Stl).unwrap();
        assert_eq!(b.len(), 84 + 2 * 50);
        assert_eq!(u32::from_le_bytes(b[80..84].try_into().unwrap()), 2);
        let nz = f32::from_le_bytes(b[92..96].try_into().unwrap());
        assert_eq!(nz, 1.0);
    }

    #[test]
    fn deterministic_and_checked() {
        assert_eq!(
            encode(&quad(), MeshFormat::Ply).unwrap(),
            encode(&quad(), MeshFormat::Ply).unwrap()
        );
        let mut bad = quad();
        bad.indices.push(9);
        assert!(encode(&bad, MeshFormat::Obj).is_err());
        assert!(MeshFormat::Auto.resolve(Path::new("a.xyz")).is_err());
        assert_eq!(
            MeshFormat::Auto.resolve(Path::new("a.STL")).unwrap(),
            MeshFormat::Stl
        );
    }
}
