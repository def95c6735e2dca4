//! `voxflow info FILE`: what a reader sees in a file, as `nrrdinfo` / `fslinfo` / `mrinfo`
//! print it: format, dims (x fastest, all of them for a 4D series), stored type and byte
//! order, spacing, origin, orientation, and min / max / mean after any rescale over *all*
//! frames (nibabel's `img.get_fdata().mean()`), plus NaN/Inf counts.
//!
//! [`Info::to_json`] gives the `--json` object (keys `format, dims, type, spacing, origin,
//! min, max, mean`, then `byte_order, voxel_type, direction, orientation, rescale,
//! non_finite, notes`; for OME-Zarr also `levels` and `chunks`).

use super::common;
use super::error::IoError;
use super::formats::{build_field, parse, pick, Format, LoadOptions};
use super::zarr::{ChunkReport, Level};
use std::fmt;
use std::path::Path;

/// What `voxflow info` prints.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Info {
    pub format: String,
    /// All dims, x fastest (4 entries for a time series).
    pub dims: Vec<usize>,
    /// Sample type in the file, numpy-style (`uint8`, `int16`, `float32` …).
    #[serde(rename = "type")]
    pub stored_type: String,
    pub spacing: [f64; 3],
    pub origin: [f64; 3],
    /// Range and mean of the finite values; `null` when no voxel is finite (all NaN or ±Inf).
    pub min: Option<f64>,
    pub max: Option<f64>,
    pub mean: Option<f64>,
    /// `little-endian` / `big-endian`; absent for 1-byte samples and text data.
    pub byte_order: Option<String>,
    /// In-memory storage type after loading (`u8`, `u16`, `i16`, `f32`).
    pub voxel_type: String,
    /// Orientation matrix, `direction[row][col]`; column c is the world direction of axis c.
    pub direction: [[f64; 3]; 3],
    /// Where the orientation came from (`NIfTI sform (aligned), RAS`, `none` …).
    pub orientation: String,
    /// `(slope, intercept)` applied, if any.
    pub rescale: Option<(f64, f64)>,
    /// NaN/±Inf voxels (skipped by min/max/mean).
    pub non_finite: usize,
    /// Unit of spacing and origin as the file names it (`mm`, `µm` …); `null` if unstated.
    pub unit: Option<String>,
    pub notes: Vec<String>,
    /// OME-Zarr: every multiscale level (finest first) with dims, spacing, origin and chunk
    /// grid; the usual keys above describe the level read (the finest by default).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub levels: Option<Vec<Level>>,
    /// OME-Zarr: the chunks of the level read (how many, how many absent, the fill value).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub chunks: Option<ChunkReport>,
}

/// Reads a whole file (every frame) and summarises it.
pub fn info(path: &Path, opts: &LoadOptions) -> Result<Info, IoError> {
    let (mut p, levels, chunks) = if pick(path, opts)? == Format::OmeZarr {
        let (p, store, chunks) = super::zarr::parse_with_report(path, opts)?;
        (p, Some(store.levels), Some(chunks))
    } else {
        (parse(path, opts)?, None, None)
    };
    let mut notes = p.notes.clone();
    let (mut min, mut max, mut sum, mut n, mut bad) =
        (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0usize, 0usize);
    let mut voxel_type = String::new();
    let frames = p.frames;
    common::frames(path, &mut p, 0, frames, opts, &mut notes, |p, _, v| {
        let f = build_field(path, p, v)?;
        voxel_type = f.voxel_type().name().to_string();
        let s = f.stats();
        let finite = f.len() - s.non_finite;
        if finite > 0 {
            min = min.min(s.min);
            max = max.max(s.max);
            sum += s.mean * finite as f64;
            n += finite;
        }
        bad += s.non_finite;
        Ok(())
    })?;
    let (min, max, mean) = if n == 0 {
        (None, None, None)
    } else {
        (Some(min), Some(max), Some(sum / n as f64))
    };
    Ok(Info {
        format: p.format.name().to_string(),
        dims: p.dims4(),
        stored_type: p.disk.name().to_string(),
        spacing: p.spacing,
        origin: p.origin,
        min,
        max,
        mean,
        byte_order: p.byte_order.map(|o| o.name().to_string()),
        voxel_type,
        direction: p.direction,
        orientation: p.orientation.clone(),
        rescale: p.rescale,
        non_finite: bad,
        unit: p.unit.as_deref().map(common::unit_symbol),
        notes,
        levels,
        chunks,
    })
}

impl Info {
    /// The `--json` object.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}

impl fmt::Display for Info {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use voxflow::util::num_stored as num;
        let v3 = |v: &[f64; 3]| format!("{} {} {}", num(v[0]), num(v[1]), num(v[2]));
        writeln!(f, "format:      {}", self.format)?;
        writeln!(f, "dims:        {}", common::dims_str(&self.dims))?;
        match &self.byte_order {
            Some(o) => writeln!(
                f,
                "type:        {} ({o}), loaded as {}",
                self.stored_type, self.voxel_type
            )?,
            None => writeln!(
                f,
                "type:        {}, loaded as {}",
                self.stored_type, self.voxel_type
            )?,
        }
        match &self.unit {
            Some(u) => writeln!(f, "spacing:     {} ({u})", v3(&self.spacing))?,
            None => writeln!(f, "spacing:     {}", v3(&self.spacing))?,
        }
        writeln!(f, "origin:      {}", v3(&self.origin))?;
        writeln!(f, "orientation: {}", self.orientation)?;
        if !common::is_identity(&self.direction) {
            for r in &self.direction {
                writeln!(
                    f,
                    "             [{:>10.6} {:>10.6} {:>10.6}]",
                    r[0], r[1], r[2]
                )?;
            }
        }
        if let Some((s, i)) = self.rescale {
            writeln!(f, "rescale:     value = {s} · stored + {i}")?;
        }
        match (self.min, self.max, self.mean) {
            (Some(lo), Some(hi), Some(m)) => {
                writeln!(f, "range:       {} .. {}", num(lo), num(hi))?;
                writeln!(f, "mean:        {}", num(m))?;
            }
            _ => writeln!(f, "range:       none: no voxel is finite")?,
        }
        if self.non_finite > 0 {
            writeln!(
                f,
                "non-finite:  {} NaN/Inf voxel(s), skipped by range and mean",
                self.non_finite
            )?;
        }
        if let Some(levels) = &self.levels {
            writeln!(
                f,
                "levels:      {} (finest first; dims x fastest, chunks in the array's axis order, slowest first)",
                levels.len()
            )?;
            for (i, l) in levels.iter().enumerate() {
                let grid: Vec<String> = l.chunk_grid.iter().map(|c| c.to_string()).collect();
                let cs: Vec<String> = l.chunk_shape.iter().map(|c| c.to_string()).collect();
                let read = self.chunks.as_ref().is_some_and(|c| c.level == i);
                writeln!(
                    f,
                    "  {}{i} `{}`: {}  spacing {}  origin {}  chunks {} in a {} grid{}",
                    if read { "*" } else { " " },
                    l.path,
                    common::dims_str(&l.dims),
                    v3(&l.spacing),
                    v3(&l.origin),
                    cs.join("×"),
                    grid.join("×"),
                    if read { "  (read)" } else { "" }
                )?;
            }
        }
        if let Some(c) = &self.chunks {
            writeln!(f, "chunks:      {}", super::zarr::absent_note(c))?;
        }
        for n in &self.notes {
            writeln!(f, "note:        {n}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::common::test_file;
    use super::*;

    #[test]
    fn json_has_the_required_keys() {
        let mut f =
            b"NRRD0004\ntype: int16\ndimension: 3\nsizes: 2 1 1\nendian: big\nencoding: raw\n\n"
                .to_vec();
        f.extend_from_slice(&[0xff, 0xfe, 0, 4]);
        let i = info(&test_file("j.nrrd", &f), &LoadOptions::default()).unwrap();
        let j = i.to_json();
        for k in [
            "format", "dims", "type", "spacing", "origin", "min", "max", "mean",
        ] {
            assert!(j.get(k).is_some(), "{k} missing in {j}");
        }
        assert_eq!(j["type"], "int16");
        assert_eq!((i.min, i.max, i.mean), (Some(-2.0), Some(4.0), Some(1.0)));
        let text = i.to_string();
        assert!(text.contains("int16 (big-endian)"), "{text}");
    }

    /// No finite voxel: min, max and mean are `null`, not a range of 0 … 0 that no voxel has
    /// (review 34); tiny and huge numbers keep their digits in exponent form.
    #[test]
    fn a_field_with_no_finite_value_has_no_range() {
        let mut f =
            b"NRRD0004\ntype: float\ndimension: 3\nsizes: 2 1 1\nendian: little\nencoding: raw\n\n"
                .to_vec();
        f.extend_from_slice(&f32::NAN.to_le_bytes());
        f.extend_from_slice(&f32::INFINITY.to_le_bytes());
        let i = info(&test_file("nan.nrrd", &f), &LoadOptions::default()).unwrap();
        assert_eq!((i.min, i.max, i.mean), (None, None, None));
        let j = i.to_json();
        assert!(j["min"].is_null() && j["max"].is_null(), "{j}");
        let text = i.to_string();
        assert!(
            text.contains("range:       none: no voxel is finite"),
            "{text}"
        );
        let mut f =
            b"NRRD0004\ntype: float\ndimension: 3\nsizes: 2 1 1\nendian: little\nencoding: raw\n\n"
                .to_vec();
        f.extend_from_slice(&(-3e38f32).to_le_bytes());
        f.extend_from_slice(&1e-40f32.to_le_bytes());
        let text = info(&test_file("big.nrrd", &f), &LoadOptions::default())
            .unwrap()
            .to_string();
        assert!(text.contains("range:       -3e38 .. 1e-40"), "{text}");
    }
}
