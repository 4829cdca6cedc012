"""The result of a segmentation: :class:`Segmentation` (the mask and what was done to get it), the
:class:`Threshold` it used, and :func:`dice`, the overlap of two masks."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pyvista as pv

from ..errors import ParameterError


class Threshold(NamedTuple):
    """The threshold a segmentation used.

    Attributes
    ----------
    hu : float
        Voxels with a value >= ``hu`` (input units, HU for CT) passed the threshold. For
        ``method="paper"`` this is the smallest input level whose normalised value reaches
        ``normalized``; for ``method="bone"`` it is the dense-bone threshold; for
        ``method="spine"`` the bone level on its working grid.
    normalized : float
        The same level on the 0..255 scale of eq. (2). For "paper" it is eq. (3)'s tau: the
        lowest level of Otsu's upper class, i.e. ``skimage.filters.threshold_otsu`` of the
        normalised volume plus one (skimage returns the top of the lower class and takes
        ``V > t`` as foreground; ``V >= t`` would put the threshold's own level in the upper
        class, and on a two-valued image select everything). NaN for "spine".
    low_hu : float or None
        ``method="bone"``: the bone floor (HU); bone at or above it is kept where it is not the
        partial-volume rim of denser bone. ``method="spine"``: the bone level at full resolution
        (``hu`` is the one on its 3 mm working grid).
    """

    hu: float
    normalized: float
    low_hu: float | None = None


@dataclass(frozen=True, eq=False)
class Segmentation:
    """Result of :func:`segment_spine`.

    Attributes
    ----------
    mask : pyvista.ImageData
        Point array ``"mask"`` (uint8, 0/1, active scalars) with the input's dimensions,
        spacing, origin and direction matrix.
    method : str
        ``"spine"``, ``"bone"`` or ``"paper"``.
    threshold : Threshold
        The threshold in HU and on the normalised 0..255 scale.
    components : int
        Connected components after thresholding ("paper") or after the opening ("bone"); for
        "spine" 1 when a column was found, else 0.
    kept : int
        How many of them are in the mask (1 for "paper"; the column's pieces for "bone").
    timings : dict of str to float
        Seconds per step, in order, and ``"total"``.
    warnings : list of str
        What was repaired or odd (also issued as :class:`~spinevtk.errors.SpinevtkWarning`).
    parameters : dict
        The options in effect (connectivity, structuring element shape, hole filling, ...).
    confidence : dict or None
        ``method="spine"`` only: how sure it is that the mask is the vertebral column.
        ``found`` (bool), ``canal_length_mm`` (the spinal canal's tracked length),
        ``slices_fraction`` (the fraction of the slices that hold the column) and
        ``canal_score`` (the mean canal score along the tracked canal, 0..1; about 0.2 to 0.5
        on CT with a spine, and a column is not taken below 0.15).
    """

    mask: pv.ImageData
    method: str
    threshold: Threshold
    components: int
    kept: int
    timings: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    parameters: dict = field(default_factory=dict)
    confidence: dict | None = None

    @property
    def array(self) -> np.ndarray:
        """The mask as a (nz, ny, nx) uint8 view."""
        nx, ny, nz = self.mask.dimensions
        return np.asarray(self.mask.point_data["mask"]).reshape(nz, ny, nx)

    @property
    def voxels(self) -> int:
        """Number of voxels in the mask."""
        return int(np.count_nonzero(self.array))

    @property
    def empty(self) -> bool:
        """True when the mask holds no voxel."""
        return self.voxels == 0

    def save(self, path, *, source=None, names=None):
        """Write the mask: ``.dcm`` a DICOM SEG referencing ``source`` (the DICOM folder or files the
        image was read from), any other extension through :func:`~spinevtk.write_image`.

        See :func:`spinevtk.io.dicom_seg.write_dicom_seg` (``names``: segment labels by mask value).
        Returns the path written.
        """
        from ..io.dicom_seg import save_segmentation

        return save_segmentation(self, path, source=source, names=names)

    def __repr__(self):
        return (
            f"Segmentation(method={self.method!r}, voxels={self.voxels}, threshold={self.threshold}, "
            f"components={self.components}, kept={self.kept}, "
            f"total={self.timings.get('total', float('nan')):.3f} s, warnings={len(self.warnings)})"
        )


def dice(a, b) -> float:
    """Dice coefficient ``2 |A & B| / (|A| + |B|)`` of two masks (1.0 when both are empty).

    Parameters
    ----------
    a, b : pyvista.ImageData, Segmentation or ndarray
        Masks of the same number of voxels (nonzero = inside).

    Examples
    --------
    >>> import numpy as np
    >>> dice(np.array([1, 1, 0, 0]), np.array([1, 0, 0, 0]))
    0.6666666666666666
    """
    x, y = _flat_mask(a), _flat_mask(b)
    if x.size != y.size:
        raise ParameterError(f"dice: the masks have {x.size} and {y.size} voxels")
    total = int(np.count_nonzero(x)) + int(np.count_nonzero(y))
    return 1.0 if total == 0 else 2.0 * int(np.count_nonzero(x & y)) / total


def _flat_mask(a):
    if isinstance(a, Segmentation):
        a = a.mask
    if isinstance(a, pv.ImageData):
        a = a.active_scalars
        if a is None:
            raise ParameterError("dice: the image has no active point scalars")
    return np.asarray(a).reshape(-1) != 0
