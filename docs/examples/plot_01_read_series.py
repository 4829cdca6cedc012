"""
Read a DICOM series and look at its geometry
============================================

A CT exam folder holds more than one volume: here the built-in phantom is written as a tilted
DICOM series (gantry tilt of 12 degrees) with a localizer and a secondary capture beside it.
:func:`spinevtk.list_series` says what each series is and why some are not volumes;
:func:`spinevtk.read_dicom` reads the volume in patient LPS millimetres with exact Hounsfield
units, resampled onto an orthogonal grid so every pixel keeps its patient position.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import spinevtk as sv

phantom, _ = sv.data.spine_phantom(shape=(24, 128, 128), seed=0, spacing=(1.5, 1.5, 3.0))
exam = Path(tempfile.mkdtemp()) / "exam"
sv.data.write_dicom_series(phantom, exam, tilt_degrees=12.0, localizer=True, secondary_capture=True)

series = sv.list_series(exam)
print(series.table())

# %%
# The largest axial CT is the volume; the tilt is measured from the slice positions.
image = sv.read_dicom(exam, progress=False)
print("dimensions (columns, rows, slices):", image.dimensions)
print("spacing mm:", np.round(image.spacing, 3))
print("origin mm (LPS):", np.round(image.origin, 2))
print("direction matrix:\n", np.round(image.direction_matrix, 3))
print("HU range:", image["HU"].min(), "..", image["HU"].max(), image["HU"].dtype)
metadata = sv.get_metadata(image)
print(f"tilt {metadata['tilt_degrees']:.1f} degrees, {metadata['tilt_handling']}")
centre = [k // 2 for k in image.dimensions]
print(
    "patient position of voxel",
    centre,
    "mm:",
    np.round((image.index_to_physical_matrix @ [*centre, 1])[:3], 2),
)

# %%
# The grid read back is orthogonal but turned with the gantry (its direction matrix), so the
# slices are drawn in millimetres along the grid's own axes. Read with ``tilt="shear"`` the
# grid keeps the scanner's sheared slices instead.
hu = image["HU"].reshape(image.dimensions[::-1])  # (slices, rows, columns)
nz, ny, nx = hu.shape
dx, dy, dz = image.spacing
fig, (axial, sagittal) = plt.subplots(1, 2, figsize=(9, 4.5))
axial.imshow(hu[nz // 2], cmap="gray", vmin=-200, vmax=1000, extent=(0, nx * dx, ny * dy, 0))
axial.set(title=f"slice {nz // 2}", xlabel="mm along the rows", ylabel="mm along the columns")
sagittal.imshow(
    hu[:, :, nx // 2], cmap="gray", vmin=-200, vmax=1000, origin="lower", extent=(0, ny * dy, 0, nz * dz)
)
sagittal.set(title="mid-sagittal", xlabel="mm along the columns", ylabel="mm along the slices")
fig.tight_layout()
plt.show()
