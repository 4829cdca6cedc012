"""Spine segmentation: the paper's pipeline (sections IV.B / V.B, eqs. 3-5) and a bone one.

Both methods share one entry point, :func:`segment_spine`, and one result type,
:class:`Segmentation`:

``method="paper"``
    Exactly the paper: normalise (eq. 2), Otsu threshold (eq. 3), the largest connected component
    (eq. 4), a binary opening and closing with a 3x3x3 box (eq. 5). On a body CT this is the
    patient's body, not the spine; it is kept because it is what the paper specifies. Voxel for
    voxel the plain scipy/scikit-image pipeline, only faster (see :mod:`.paper`).

``method="bone"``
    What a radiologist calls the spine: bone voxels (a fixed HU floor refined by Otsu), the CT
    table and the bones that are not the vertebral column rejected, the paper's morphology, and
    the holes inside the bone filled (see :mod:`.bone`).

The modules: :mod:`.api` (:func:`segment_spine` and the table of methods), :mod:`.paper` and
:mod:`.bone` (one method each), :mod:`.result` (:class:`Segmentation`, :class:`Threshold`,
:func:`dice`), :mod:`.surface` (:func:`mask_to_surface`), :mod:`._input` (input, options, region
of interest, output), :mod:`.histogram` (value ranges, histograms, Otsu), :mod:`.runs` (connected
components on runs of voxels) and :mod:`.morphology` (erosion, dilation, hole filling).
"""

from __future__ import annotations

from .api import METHODS, segment_spine
from .bone import AIR_HU, BONE_FLOOR_HU
from .result import Segmentation, Threshold, dice
from .runs import _Runs  # noqa: F401  (tests import it from here)
from .surface import mask_to_surface

__all__ = ["segment_spine", "mask_to_surface", "dice", "Segmentation", "Threshold", "METHODS"]
