"""Spine segmentation: the vertebral column on real CT, the paper's pipeline (sections IV.B / V.B,
eqs. 3-5) and a bone one.

The methods share one entry point, :func:`segment_spine`, and one result type,
:class:`Segmentation`:

``method="spine"`` (the default)
    The vertebral column and nothing else, found from its spinal canal: vertebral bodies with
    their cancellous bone, posterior elements, sacrum and coccyx, with the pelvis, ribs, femurs
    and contrast-filled vessels left out; an empty mask and a warning where there is no column
    (see :mod:`.spine`, a package: :mod:`.spine.frame`, :mod:`.spine.canal`, :mod:`.spine.column`).

``method="paper"``
    Exactly the paper: normalise (eq. 2), Otsu threshold (eq. 3), the largest connected component
    (eq. 4), a binary opening and closing with a 3x3x3 box (eq. 5). On a body CT this is the
    patient's body, not the spine; it is kept because it is what the paper specifies. Voxel for
    voxel the plain scipy/scikit-image pipeline, only faster (see :mod:`.paper`).

``method="bone"``
    All bone of the component(s) that straddle the body's midline in its back half: bone voxels
    (a fixed HU floor refined by Otsu), the CT table and separate bones rejected, the paper's
    morphology, and the holes inside the bone filled (see :mod:`.bone`). On a real CT whatever is
    fused to the column at the threshold (pelvis, ribs) comes with it.

:func:`label_vertebrae` splits the spine's mask into vertebrae at the discs and names them from the
sacrum and the lowest ribs (see :mod:`.levels`, a package: :mod:`.levels.discs`,
:mod:`.levels.split`, :mod:`.levels.anchors`, :mod:`.levels.result`).

The modules: :mod:`.api` (:func:`segment_spine` and the table of methods), :mod:`.spine`,
:mod:`.paper` and :mod:`.bone` (one method each), :mod:`.result` (:class:`Segmentation`, :class:`Threshold`,
:func:`dice`), :mod:`.surface` (:func:`mask_to_surface`), :mod:`._input` (input, options, region
of interest, output), :mod:`.histogram` (value ranges, histograms, Otsu), :mod:`.runs` (connected
components on runs of voxels) and :mod:`.morphology` (erosion, dilation, hole filling).
"""

from __future__ import annotations

from .api import METHODS, segment_spine
from .bone import AIR_HU, BONE_FLOOR_HU  # noqa: F401  (the benchmark imports them from here)
from .levels import VertebraLevels, label_vertebrae
from .result import Segmentation, Threshold, dice
from .runs import _Runs  # noqa: F401  (tests import it from here)
from .surface import mask_to_surface

__all__ = [
    "segment_spine",
    "label_vertebrae",
    "VertebraLevels",
    "mask_to_surface",
    "dice",
    "Segmentation",
    "Threshold",
    "METHODS",
]
