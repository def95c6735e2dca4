#!/usr/bin/env python3
"""Fixtures written by other tools for voxflow's reader tests, and what those tools say.

Run from the repository root:

    python3 -m venv /tmp/venv && /tmp/venv/bin/pip install pydicom numpy nibabel SimpleITK tifffile
    /tmp/venv/bin/python tests/data/make_fixtures.py

Writes (all tiny, deterministic):
  - dicom_deflated_u16.dcm   pydicom: Deflated Explicit VR Little Endian, one CT slice, u16
  - sitk_gzip_i16.nrrd       SimpleITK: gzip NRRD, int16, anisotropic spacing, origin, oblique
  - sitk_zlib_f32.mha        SimpleITK: MetaImage with zlib-compressed data, float32
  - nib_nifti2_u8.nii.gz     nibabel: NIfTI-2 .nii.gz, uint8, no scaling, spacing in pixdim
  - tifffile_imagej_u8.tif   tifffile: ImageJ hyperstack (z only), u8, spacing + unit
  - imagej_tczyx_u16.tif     tifffile: ImageJ hyperstack, 2 time points × 3 channels × 2 slices
  - tifffile_ome_u16.ome.tif tifffile: OME-TIFF, u16, PhysicalSize X/Y/Z with units
and expected.json: for these files and the older fixtures in this folder (imagej_zcyx_u16.tif,
ome_tiled_f32.ome.tif, plain_i16_packbits_be.tif, nifti2_f32.nii, nifti2_oblique_4d.nii.gz),
dims (x fastest), spacing, min, max and mean as the *writing* library (or, for the older files,
its reader) reports them, computed in numpy float64. voxflow's test `fixtures_match_their_writers`
compares `voxflow info` against this file. This script rewrites expected.json: run
make_vtk_unit_fixtures.py (nibabel µm NIfTI, VTK legacy files) after it, which adds its entries.
"""

import json
import os

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def p(name):
    return os.path.join(HERE, name)


def stats(a):
    a = np.asarray(a, dtype=np.float64)
    return {"min": float(a.min()), "max": float(a.max()), "mean": float(a.mean())}


expected = {}


def dicom_deflated():
    import pydicom
    from pydicom.dataset import Dataset, FileMetaDataset
    from pydicom.uid import DeflatedExplicitVRLittleEndian, generate_uid

    rows, cols = 6, 8
    px = (np.arange(rows * cols, dtype=np.uint16).reshape(rows, cols) * 37 + 1000).astype("<u2")
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = "1.2.840.10008.5.1.4.1.1.2"
    meta.MediaStorageSOPInstanceUID = "1.2.826.0.1.3680043.8.498.1"
    meta.TransferSyntaxUID = DeflatedExplicitVRLittleEndian
    meta.ImplementationClassUID = "1.2.826.0.1.3680043.8.498.2"
    ds = Dataset()
    ds.file_meta = meta
    ds.SOPClassUID = meta.MediaStorageSOPClassUID
    ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
    ds.Modality = "CT"
    ds.SeriesInstanceUID = "1.2.826.0.1.3680043.8.498.3"
    ds.StudyInstanceUID = "1.2.826.0.1.3680043.8.498.4"
    ds.InstanceNumber = 1
    ds.ImagePositionPatient = [-12.5, 30.0, 7.25]
    ds.ImageOrientationPatient = [1, 0, 0, 0, 1, 0]
    ds.PixelSpacing = [0.75, 0.5]  # row spacing (y), column spacing (x)
    ds.SliceThickness = 2.0
    ds.SamplesPerPixel = 1
    ds.PhotometricInterpretation = "MONOCHROME2"
    ds.Rows, ds.Columns = rows, cols
    ds.BitsAllocated, ds.BitsStored, ds.HighBit = 16, 16, 15
    ds.PixelRepresentation = 0
    ds.RescaleSlope, ds.RescaleIntercept = 1, -1024
    ds.PixelData = px.tobytes()
    ds.save_as(p("dicom_deflated_u16.dcm"), enforce_file_format=True)
    back = pydicom.dcmread(p("dicom_deflated_u16.dcm"))
    assert back.file_meta.TransferSyntaxUID == DeflatedExplicitVRLittleEndian
    v = back.pixel_array.astype(np.float64) * 1 - 1024
    expected["dicom_deflated_u16.dcm"] = {
        "dims": [cols, rows, 1],
        "spacing": [0.5, 0.75, 2.0],  # z: one slice, SliceThickness
        "origin": [-12.5, 30.0, 7.25],
        "frame": "LPS",  # patient coordinates; voxflow's world is RAS
        **stats(v),
        "writer": f"pydicom {pydicom.__version__}",
    }


def sitk_files():
    import SimpleITK as sitk

    z, y, x = np.mgrid[0:5, 0:6, 0:7]
    a = (x * 11 - y * 23 + z * 101 - 150).astype(np.int16)  # numpy z, y, x
    img = sitk.GetImageFromArray(a)
    img.SetSpacing((0.4, 0.7, 1.9))
    img.SetOrigin((-3.5, 12.25, 100.0))
    c, s = np.cos(0.2), np.sin(0.2)
    img.SetDirection((c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0))
    sitk.WriteImage(img, p("sitk_gzip_i16.nrrd"), useCompression=True)
    back = sitk.ReadImage(p("sitk_gzip_i16.nrrd"))
    expected["sitk_gzip_i16.nrrd"] = {
        "dims": list(back.GetSize()),
        "spacing": list(back.GetSpacing()),
        "origin": list(back.GetOrigin()),
        "frame": "LPS",  # ITK's world; voxflow's is RAS
        **stats(sitk.GetArrayFromImage(back)),
        "writer": f"SimpleITK {sitk.Version_VersionString()}",
    }
    f = (np.sin(x * 0.5) * np.cos(y * 0.3) * (z + 1) * 2.5).astype(np.float32)
    img = sitk.GetImageFromArray(f)
    img.SetSpacing((1.25, 1.25, 3.0))
    img.SetOrigin((0.5, -0.5, 2.0))
    sitk.WriteImage(img, p("sitk_zlib_f32.mha"), useCompression=True)
    back = sitk.ReadImage(p("sitk_zlib_f32.mha"))
    expected["sitk_zlib_f32.mha"] = {
        "dims": list(back.GetSize()),
        "spacing": list(back.GetSpacing()),
        "origin": list(back.GetOrigin()),
        "frame": "LPS",  # ITK's world; voxflow's is RAS
        **stats(sitk.GetArrayFromImage(back)),
        "writer": f"SimpleITK {sitk.Version_VersionString()}",
    }


def nibabel_files():
    import nibabel as nib

    i, j, k = np.meshgrid(np.arange(9), np.arange(7), np.arange(4), indexing="ij")
    a = ((i * 13 + j * 7 + k * 29) % 251).astype(np.uint8)  # nibabel order: i (x), j, k
    aff = np.diag([0.9, 1.1, 2.5, 1.0])
    aff[:3, 3] = [-40.0, -50.0, -20.0]
    img = nib.Nifti2Image(a, aff)
    img.header.set_xyzt_units("mm")
    nib.save(img, p("nib_nifti2_u8.nii.gz"))
    back = nib.load(p("nib_nifti2_u8.nii.gz"))
    assert isinstance(back, nib.Nifti2Image)
    expected["nib_nifti2_u8.nii.gz"] = {
        "dims": list(back.shape),
        "spacing": [float(s) for s in back.header.get_zooms()[:3]],
        "origin": [float(o) for o in back.affine[:3, 3]],
        **stats(back.get_fdata()),
        "writer": f"nibabel {nib.__version__}",
    }


def tifffile_files():
    import tifffile

    z, y, x = np.mgrid[0:4, 0:10, 0:12]
    a = ((x * 3 + y * 5 + z * 40) % 256).astype(np.uint8)
    # ImageJ TCZYX hyperstack, u16, 2 time points × 3 channels × 2 slices of 3×4 pixels,
    # value 10000t + 1000c + 100z + 10y + x: which page is (t, c, z) (test
    # `imagej_time_points_and_channels`; not in expected.json).
    t, c, z, y, x = np.mgrid[0:2, 0:3, 0:2, 0:3, 0:4]
    tczyx = (10000 * t + 1000 * c + 100 * z + 10 * y + x).astype(np.uint16)
    tifffile.imwrite(
        p("imagej_tczyx_u16.tif"),
        tczyx.transpose(0, 2, 1, 3, 4),  # ImageJ's TZCYX page order: channel fastest
        imagej=True,
        resolution=(4.0, 4.0),
        metadata={"spacing": 2.0, "unit": "um", "axes": "TZCYX"},
    )
    tifffile.imwrite(
        p("tifffile_imagej_u8.tif"),
        a,
        imagej=True,
        resolution=(1 / 0.3, 1 / 0.3),
        metadata={"spacing": 1.2, "unit": "um", "axes": "ZYX"},
    )
    b = (x * 100 + y * 10 + z * 1000).astype(np.uint16)
    tifffile.imwrite(
        p("tifffile_ome_u16.ome.tif"),
        b,
        ome=True,
        compression="zlib",
        metadata={
            "axes": "ZYX",
            "PhysicalSizeX": 0.65,
            "PhysicalSizeXUnit": "µm",
            "PhysicalSizeY": 0.65,
            "PhysicalSizeYUnit": "µm",
            "PhysicalSizeZ": 2.0,
            "PhysicalSizeZUnit": "µm",
        },
    )
    for name, sp in [
        ("tifffile_imagej_u8.tif", [0.3, 0.3, 1.2]),
        ("tifffile_ome_u16.ome.tif", [0.65, 0.65, 2.0]),
    ]:
        v = tifffile.imread(p(name))
        expected[name] = {
            "dims": [v.shape[2], v.shape[1], v.shape[0]],
            "spacing": sp,
            **stats(v),
            "writer": f"tifffile {tifffile.__version__}",
        }


def older_fixtures():
    """Statistics of the fixtures committed before this script, by independent readers."""
    import nibabel as nib
    import tifffile

    for name in ["nifti2_f32.nii", "nifti2_oblique_4d.nii.gz"]:
        img = nib.load(p(name))
        expected[name] = {
            "dims": list(img.shape),
            "spacing": [float(s) for s in img.header.get_zooms()[:3]],
            **stats(img.get_fdata()),
            "writer": f"read by nibabel {nib.__version__}",
        }
    # TIFF: the loaded volume is channel 0 of time point 0 (ImageJ ZCYX) or all pages.
    v = tifffile.imread(p("imagej_zcyx_u16.tif"))  # Z, C, Y, X
    expected["imagej_zcyx_u16.tif"] = {
        "dims": [v.shape[3], v.shape[2], v.shape[0]],
        "spacing": [0.25, 0.5, 2.0],
        **stats(v[:, 0]),
        "writer": f"read by tifffile {tifffile.__version__} (channel 0)",
    }
    # LZW needs imagecodecs to read back: the values of ome_tiled_f32.ome.tif from the formula
    # it was written with (f32 ZYX 2×32×32, v = z + 0.5y − 0.25x).
    z, y, x = np.mgrid[0:2, 0:32, 0:32].astype(np.float32)
    expected["ome_tiled_f32.ome.tif"] = {
        "dims": [32, 32, 2],
        "spacing": [0.125, 0.25, 1.5],
        **stats(z + np.float32(0.5) * y - np.float32(0.25) * x),
        "writer": "tifffile (values from the formula it was written with)",
    }
    for name, sp in [
        ("plain_i16_packbits_be.tif", [1.0, 1.0, 1.0]),
    ]:
        v = tifffile.imread(p(name))
        expected[name] = {
            "dims": [v.shape[2], v.shape[1], v.shape[0]],
            "spacing": sp,
            **stats(v),
            "writer": f"read by tifffile {tifffile.__version__}",
        }


if __name__ == "__main__":
    dicom_deflated()
    sitk_files()
    nibabel_files()
    tifffile_files()
    older_fixtures()
    with open(p("expected.json"), "w") as f:
        json.dump(expected, f, indent=1, sort_keys=True)
        f.write("\n")
    for k in sorted(expected):
        print(k, os.path.getsize(p(k)), expected[k])
