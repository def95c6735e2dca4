//! `Mesh`: indexed triangles with shared vertices, per-vertex normals and an optional
//! per-vertex scalar (the field value, for colour mapping after interpolation).

/// An indexed triangle mesh in world coordinates.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<[f32; 3]>,
    /// Unit normals, one per vertex (may be empty: renderers then use face normals).
    pub normals: Vec<[f32; 3]>,
    /// Counter-clockwise triangles seen from the side the normals point to.
    pub indices: Vec<u32>,
    /// Optional per-vertex scalar (same length as `positions`).
    pub scalars: Option<Vec<f32>>,
}

impl Mesh {
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }
    pub fn triangles(&self) -> impl Iterator<Item = [u32; 3]> + '_ {
        self.indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]])
    }
    /// Axis-aligned bounds, `None` for an empty mesh.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        let mut it = self.positions.iter();
        let first = *it.next()?;
        let (mut lo, mut hi) = (first, first);
        for p in it {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        Some((lo, hi))
    }
    /// Checks internal consistency: indices in range, attribute lengths match.
    pub fn validate(&self) -> Result<(), String> {
        if !self.indices.len().is_multiple_of(3) {
            return Err(format!(
                "index count {} is not a multiple of 3",
                self.indices.len()
            ));
        }
        let n = self.positions.len();
        if let Some(bad) = self.indices.iter().find(|&&i| i as usize >= n) {
            return Err(format!("index {bad} out of range for {n} vertices"));
        }
        if !self.normals.is_empty() && self.normals.len() != n {
            return Err(format!("{} normals for {n} vertices", self.normals.len()));
        }
        if let Some(s) = &self.scalars {
            if s.len() != n {
                return Err(format!("{} scalars for {n} vertices", s.len()));
            }
        }
        Ok(())
    }
    /// The first vertex whose position is NaN or infinite.
    pub fn first_non_finite(&self) -> Option<usize> {
        self.positions
            .iter()
            .position(|v| !v.iter().all(|x| x.is_finite()))
    }
    /// Refuses NaN or infinite positions (what kernels that do geometry on them cannot use).
    pub fn check_finite(&self) -> Result<(), String> {
        match self.first_non_finite() {
            Some(i) => Err(format!(
                "vertex {i} has a non-finite position {:?}",
                self.positions[i]
            )),
            None => Ok(()),
        }
    }
    /// Area-weighted vertex normals from the faces (used when no gradient is available).
    pub fn compute_face_normals(&mut self) {
        let mut acc = vec![[0f64; 3]; self.positions.len()];
        for t in self.indices.chunks_exact(3) {
            let p = |i: u32| {
                let v = self.positions[i as usize];
                [v[0] as f64, v[1] as f64, v[2] as f64]
            };
            let (a, b, c) = (p(t[0]), p(t[1]), p(t[2]));
            let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let n = [
                e1[1] * e2[2] - e1[2] * e2[1],
                e1[2] * e2[0] - e1[0] * e2[2],
                e1[0] * e2[1] - e1[1] * e2[0],
            ];
            for &i in t {
                for a in 0..3 {
                    acc[i as usize][a] += n[a];
                }
            }
        }
        self.normals = acc
            .into_iter()
            .map(|n| {
                let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                if l > 0.0 {
                    [(n[0] / l) as f32, (n[1] / l) as f32, (n[2] / l) as f32]
                } else {
                    [0.0, 0.0, 1.0]
                }
            })
            .collect();
    }
}
