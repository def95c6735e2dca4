//! What a file says about a field's world coordinates besides the numbers: the length unit
//! of spacing and origin, and which anatomical frame the orientation refers to.
//!
//! Design: voxflow keeps spacing and origin **in the file's own unit** (µm stays µm, no
//! conversion on load) and the field carries that unit ([`WorldMeta::unit`]); filters copy it
//! to their outputs (`filter::make_field`) and the writers write it back (NIfTI `xyzt_units`,
//! NRRD `space units`). Why not convert everything to mm on load, as ITK (and so 3D Slicer)
//! does for NIfTI: a microscopist's 0.3 µm voxels would become 0.0003, and every parameter in
//! world units (a smoothing σ, a crop box, an isosurface's measured area) would have to be
//! given and read in mm; Amira, Fiji and napari likewise keep the file's unit. What a Slicer
//! user needs is that the saved file *says* its unit, so that Slicer/ITK scale it on load:
//! ITK's NIfTI reader honours `xyzt_units` (µm and m files come out at the right size in mm).
//! A field whose unit no file stated (VTK, raw, AmiraMesh without `Units`, a generated
//! field) has `unit: None`, and writers say "unknown" rather than claim mm.

/// A length unit of spacing and origin.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum LengthUnit {
    Meter,
    Centimeter,
    Millimeter,
    Micrometer,
    Nanometer,
    Inch,
}

impl LengthUnit {
    /// Reads the usual spellings (NIfTI/NRRD/ImageJ/OME/UDUNITS): `mm`, `millimeter(s)`,
    /// `millimetre(s)`, `µm`, `um`, `micron(s)`, `micrometer` … Case-insensitive except
    /// that `m`/`mm` are lower case anyway. `None` for anything else (pixels, unknown words).
    pub fn parse(s: &str) -> Option<LengthUnit> {
        let s = s.trim().trim_matches('"').trim();
        let l = s.to_lowercase();
        let l = l.strip_suffix('s').filter(|x| x.len() > 2).unwrap_or(&l);
        Some(match l {
            "m" | "meter" | "metre" => LengthUnit::Meter,
            "cm" | "centimeter" | "centimetre" => LengthUnit::Centimeter,
            "mm" | "millimeter" | "millimetre" => LengthUnit::Millimeter,
            "µm" | "μm" | "um" | "micron" | "micrometer" | "micrometre" | "\\u00b5m"
            | "&#181;m" => LengthUnit::Micrometer,
            "nm" | "nanometer" | "nanometre" => LengthUnit::Nanometer,
            "in" | "inch" | "inche" => LengthUnit::Inch,
            _ => return None,
        })
    }

    /// The symbol `voxflow info` prints (`mm`, `µm` …).
    pub fn symbol(self) -> &'static str {
        match self {
            LengthUnit::Meter => "m",
            LengthUnit::Centimeter => "cm",
            LengthUnit::Millimeter => "mm",
            LengthUnit::Micrometer => "µm",
            LengthUnit::Nanometer => "nm",
            LengthUnit::Inch => "inch",
        }
    }

    /// An ASCII name for headers (NRRD `space units`): `um` for µm (UDUNITS' symbol).
    pub fn ascii(self) -> &'static str {
        match self {
            LengthUnit::Micrometer => "um",
            LengthUnit::Inch => "in",
            u => u.symbol(),
        }
    }

    /// Metres in one of this unit.
    pub fn meters(self) -> f64 {
        match self {
            LengthUnit::Meter => 1.0,
            LengthUnit::Centimeter => 1e-2,
            LengthUnit::Millimeter => 1e-3,
            LengthUnit::Micrometer => 1e-6,
            LengthUnit::Nanometer => 1e-9,
            LengthUnit::Inch => 0.0254,
        }
    }

    /// NIfTI-1 `xyzt_units` spatial code (1 m, 2 mm, 3 µm); `None` for units NIfTI lacks.
    pub fn nifti_code(self) -> Option<u8> {
        match self {
            LengthUnit::Meter => Some(1),
            LengthUnit::Millimeter => Some(2),
            LengthUnit::Micrometer => Some(3),
            _ => None,
        }
    }

    /// The unit of a NIfTI `xyzt_units` spatial code.
    pub fn from_nifti_code(code: i32) -> Option<LengthUnit> {
        match code & 0x07 {
            1 => Some(LengthUnit::Meter),
            2 => Some(LengthUnit::Millimeter),
            3 => Some(LengthUnit::Micrometer),
            _ => None,
        }
    }
}

/// The coordinate frame the orientation refers to, as NIfTI's `sform_code` / `qform_code`
/// name them (codes 1–5). `None` in [`WorldMeta::space`] when the file does not say.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum WorldSpace {
    /// Scanner-based anatomical coordinates (NIfTI 1; DICOM patient coordinates).
    Scanner,
    /// Aligned to another file or an anatomical truth (NIfTI 2).
    Aligned,
    /// Talairach-Tournoux atlas space (NIfTI 3).
    Talairach,
    /// MNI 152 template space (NIfTI 4).
    Mni152,
    /// Another template (NIfTI 5).
    Template,
}

impl WorldSpace {
    pub fn nifti_code(self) -> i16 {
        match self {
            WorldSpace::Scanner => 1,
            WorldSpace::Aligned => 2,
            WorldSpace::Talairach => 3,
            WorldSpace::Mni152 => 4,
            WorldSpace::Template => 5,
        }
    }
    pub fn from_nifti_code(code: i32) -> Option<WorldSpace> {
        Some(match code {
            1 => WorldSpace::Scanner,
            2 => WorldSpace::Aligned,
            3 => WorldSpace::Talairach,
            4 => WorldSpace::Mni152,
            5 => WorldSpace::Template,
            _ => return None,
        })
    }
}

/// World-coordinate metadata a field carries from its file to the writers (see the module
/// docs). Not part of a field's equality: two fields with the same grid and voxels compare
/// equal whatever their files said.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct WorldMeta {
    /// Unit of spacing and origin; `None` = unstated.
    pub unit: Option<LengthUnit>,
    /// Frame of the orientation; `None` = unstated.
    pub space: Option<WorldSpace>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_spellings() {
        for s in [
            "µm",
            "um",
            "micron",
            "microns",
            "micrometer",
            "\"micrometers\"",
            "Micron",
        ] {
            assert_eq!(LengthUnit::parse(s), Some(LengthUnit::Micrometer), "{s}");
        }
        assert_eq!(LengthUnit::parse("mm"), Some(LengthUnit::Millimeter));
        assert_eq!(
            LengthUnit::parse("millimetres"),
            Some(LengthUnit::Millimeter)
        );
        assert_eq!(LengthUnit::parse("m"), Some(LengthUnit::Meter));
        assert_eq!(LengthUnit::parse("nanometer"), Some(LengthUnit::Nanometer));
        assert_eq!(LengthUnit::parse("pixel"), None);
        assert_eq!(LengthUnit::parse(""), None);
        for u in [
            LengthUnit::Meter,
            LengthUnit::Millimeter,
            LengthUnit::Micrometer,
        ] {
            let c = u.nifti_code().unwrap();
            assert_eq!(LengthUnit::from_nifti_code(i32::from(c)), Some(u));
            assert_eq!(LengthUnit::parse(u.ascii()), Some(u));
            assert_eq!(LengthUnit::parse(u.symbol()), Some(u));
        }
    }
}
