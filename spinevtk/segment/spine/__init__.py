"""``method="spine"``: the vertebral column of a real CT, found from its spinal canal.

The column is the one bone structure that encloses a low-density channel, the spinal canal, along
the trunk. The method finds that channel first and builds the column around it, on a working grid
of about 3 mm in the patient's axes (LPS). The steps, and the module that holds each:

1. *Working frame* (:mod:`.frame`). The image is brought to (superior, posterior, left) axes:
   transposed and flipped when its direction matrix is within 10 degrees of the patient axes,
   resampled otherwise; block-averaged to about 3 mm (noise and metal streaks average out).
2. *Canal score* (:mod:`.canal`) per voxel of each axial slice: soft tissue (-200..110 HU)
   enclosed by bone (200 HU) on most of 16 rays of 25 mm, mirror-symmetric about the sagittal
   plane or one turned by up to 22.5 degrees (a patient rolled on the table), with a vertebral
   body's bone in front; weighted towards the body's midline and its back half (a closed ring
   nearer the middle of the body's depth where no ring lies behind it: the lower neck and upper
   thorax under the shoulders' muscles), and against a candidate with a twin across the midline
   (a femoral head, an iliac wing).
3. *Tracking* (:mod:`.canal`). The canal is the path through the slices of maximum summed score
   under a stiff penalty on sideways and a mild one on forward-backward moves (dynamic
   programming over every position of every slice). The column is where the score along it stays
   high: the longest such stretch, at least 30 mm (or 60% of a shorter scan), with a mean score
   of 0.15 and the canal closed all round (85% of the rays meeting bone, as at the pedicles) in a
   tenth of its slices. It is continued below (sacrum, coccyx) and above along the midline bone.
4. *Bone of the column* (:mod:`.column`). Contrast-filled vessels (homogeneous, mostly surrounded
   by darker tissue) and the stents in them are taken out of the bone (130 HU); the rest is split
   between the column and the other bones (ilium, ribs, femurs, sternum) by a watershed from
   markers (bone near the canal, bone outside the column's corridor) that meets in the joint
   lines (a black top-hat of the HU). The ribs' heads and necks that flood gave the column are
   flooded apart again from a narrow core (the canal's ring, the body and the spinous process)
   and from the ribs (thin, small pieces of other bone touching the column and reaching 50 mm
   to its side, and the column's own thin bone beyond 50 mm), so that they meet at the
   costovertebral and costotransverse joints.
5. *Cancellous bone* (:mod:`.column`). Holes are filled in axial, coronal and sagittal planes (the
   canal's lumen and disc values spared), the partial-volume rim below 60 HU is trimmed, and
   between the sacroiliac joints and below them (S3 to the coccyx) the sacrum's fatty marrow is
   filled after a 15 mm closing, out to the joints (what the column and the iliac bones enclose
   together); never under a skull (the occipital condyles touch C1 like joints).
6. *Full resolution* (:mod:`.frame`). When the working grid is coarser than the image, the mask
   is carried back to the image's grid and its boundary redone there: moved to the bone's half
   maximum (against the cortex in the next voxel, along axes spaced up to 2 mm). Across slices
   thicker than 3.75 mm (4-5 mm scans) the mask's top and bottom slices are not peeled as a
   blurred surface (such a slice averages the endplate with the disc): each end voxel stays where
   it holds a quarter of the HU contrast of the slice inwards. When the working grid is the
   image's own (about 3 mm), the surface voxels that hold only the blur of the cortex nearby (a
   tenth of the way from soft tissue to it: an endplate's blur into a disc) are dropped.

No column (a head CT, a phantom without one): no canal stretch passes, the mask is empty and a
warning says so. The result's ``confidence`` says how sure the method is: the canal's tracked
length in mm, the fraction of the slices where the column was found, and the mean canal score.
:class:`Steps` switches steps off one at a time (the benchmark shows what each is worth).
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from .._input import _Volume, _warn
from ..result import Threshold
from .canal import (
    _CLOSED_RING,
    RAY_BONE_HU,
    SKULL_MARGIN_MM,
    SOFT_HU,
    _body_prior,
    _canal_score,
    _column_run,
    _follow_midline_bone,
    _track,
    _unpaired,
    _without_gaps,
    canal_contrast,
    skull_above,
)
from .column import BONE_HU, DISC_HU, METAL_HU, RIM_HU, VESSEL_HU, _beside_ilia, _column_bone, _fill_planes
from .frame import (
    COARSEST_WORK_MM,
    FINE_BONE_HU,
    SOFT_BONE_HU,
    WORK_MM,
    _coarse_surface,
    _refine,
    _working_frame,
    _working_values,
)

__all__ = [
    "Steps",
    "spine_mask",
    "spine_parameters",
    "WORK_MM",
    "RAY_BONE_HU",
    "SOFT_HU",
    "BONE_HU",
    "RIM_HU",
    "DISC_HU",
    "VESSEL_HU",
    "METAL_HU",
    "FINE_BONE_HU",
    "SOFT_BONE_HU",
    "_fill_planes",
]


@dataclass(frozen=True)
class Steps:
    """Which steps of the method run (all by default); the benchmark switches them off one at a
    time to show what each is worth."""

    symmetry: bool = True  # the canal score's left-right mirror term
    body_prior: bool = True  # the canal near the body's midline, in its back half, and unpaired
    follow_bone: bool = True  # the column continued along the midline bone past the canal's ends
    vessels: bool = True  # contrast-filled vessels (and stents in them) kept out of the bone
    split_joints: bool = True  # the watershed between the column and the other bones
    ribs_off: bool = True  # the ribs' heads and necks flooded apart from the column at their joints
    fill_across: bool = True  # cancellous bone filled in coronal and sagittal planes too
    sacral_fill: bool = True  # the sacrum's fatty marrow between and below the sacroiliac joints
    trim_rim: bool = True  # the partial-volume rim below RIM_HU dropped
    refine: bool = True  # the boundary redone at full resolution


def spine_mask(vol, inside=None, timer=None, steps=Steps()):
    """The column's mask on the image's grid, how sure the method is, and what to warn about.

    Parameters
    ----------
    vol : spinevtk.segment._input._Volume
        The values (nz, ny, nx) in HU with their spacing and direction matrix.
    inside : bool ndarray of the values' shape, optional
        Region of interest: voxels outside it count as air and are never in the mask.
    timer : spinevtk.segment._input._Timer, optional
        Receives the time of each step.
    steps : Steps

    Returns
    -------
    mask : bool ndarray (nz, ny, nx) or None
        None when no column was found.
    confidence : dict
        ``found``; ``canal_length_mm``, the length of the tracked canal; ``slices_fraction``,
        the fraction of the (working grid's) slices that hold the column; ``canal_score``, the
        mean canal score (0..1) along the tracked canal.
    notes : list of str
    """
    timer = timer or _NoTimer()
    with timer.step("frame"):
        values = _working_values(vol.values)  # 16-bit HU stay integers: cheaper block means
        if inside is not None:
            values = np.where(inside, np.asarray(values, dtype=np.float32), np.float32(-1024.0))
        frame = _working_frame(
            values, vol.spacing, vol.direction, origin=vol.origin, coarsest_mm=COARSEST_WORK_MM
        )
        work = frame.values
        spacing = frame.spacing
        sz, sy, sx = spacing
    with timer.step("canal"):
        path, run, along = _find_canal(work, spacing, steps)
        contrast = canal_contrast(work, path, run, spacing) if run is not None else None
        if contrast is not None:
            # a myelogram: the sac's contrast is the canal's content, not bone; track again
            work = np.where(contrast, np.float32(0.0), work)
            path2, run2, along2 = _find_canal(work, spacing, steps)
            if run2 is not None:
                path, run, along = path2, run2, along2
    if run is None:
        confidence = {"found": False, "canal_length_mm": 0.0, "slices_fraction": 0.0, "canal_score": 0.0}
        return (
            None,
            confidence,
            [
                "no spinal canal was found along the scan (no vertebral column in the "
                "field of view?); the mask is empty"
            ],
        )
    z0, z1 = run
    with timer.step("column"):
        centres = {z: (int(path[z, 0]), int(path[z, 1])) for z in range(z0, z1 + 1)}
        strong = np.flatnonzero(along[z0 : z1 + 1] >= STRONG_CANAL) + z0
        last = int(strong[-1]) if strong.size else z1
        # where the canal's clear part ends well below the run's top, the track wandered on (into
        # the posterior fossa, where an oblique scan's slanted top reaches higher): the skull is
        # looked for above the clear part
        top = last if (z1 - last) * sz > WANDERED_MM else z1
        skull = skull_above(work, path[top], top, spacing)
        if steps.follow_bone:
            followed = _follow_midline_bone(work, path, z0, z1, spacing)
            centres.update({z: c for z, c in followed.items() if z < z0 or not skull})
        centres = _without_gaps(centres)
        beside_ilia = _beside_ilia(work >= BONE_HU, centres, spacing)
        # under a skull the canal's top reaches into the foramen magnum: the column's flood
        # starts below it, the skull's above, and they meet in the atlanto-occipital joints
        seed_top = None
        if skull:  # from the last slice where the canal is still clearly there (the run's end wavers)
            seed_top = last - int(round(SKULL_MARGIN_MM / sz))
        mask, outside, marrow, ribs = _column_bone(
            work, centres, (z0, z1), spacing, steps, beside_ilia, seed_top=seed_top
        )
    confidence = {
        "found": True,
        "canal_length_mm": float((z1 - z0 + 1) * sz),
        "slices_fraction": float(np.count_nonzero(mask.any(axis=(1, 2))) / work.shape[0]),
        "canal_score": float(along[z0 : z1 + 1].mean()),
    }
    with timer.step("refine"):
        if not steps.refine:
            full = frame.to_image(mask)
        elif frame.factors is not None and all(f == 1 for f in frame.factors):
            full = frame.to_image(_coarse_surface(work, mask, marrow))  # the image is the working grid
        else:
            full = _refine(values, frame, mask, outside, marrow, ribs, tuple(vol.spacing[::-1]))
        if inside is not None:
            full &= inside
    return full, confidence, []


WANDERED_MM = 20.0
"""A run whose top lies this far above its last clear canal slice (STRONG_CANAL) wandered on (on
the real neck the two are 12 mm apart; turned 15 degrees about left-right either way, 30 and 54
mm; rolled 15 degrees, 24 mm)."""

STRONG_CANAL = 0.25
"""A canal score this high along the path: the canal is clearly there (a closed ring, soft inside)."""


def _find_canal(work, spacing, steps):
    """The canal's path (nz, 2), its run (first, last slice) or None, and the score along it."""
    sx = spacing[2]
    score, enclosed = _canal_score(work, sx, symmetry=steps.symmetry)
    if steps.body_prior:
        prior, mid = _body_prior(work, sx, ringed=score * (enclosed >= _CLOSED_RING))
        prior = prior * _unpaired(score, mid, sx)
    else:
        prior = 1.0
    path = _track(score * prior, spacing)
    on_path = (np.arange(work.shape[0]), path[:, 0], path[:, 1])
    run = _column_run(score[on_path], enclosed[on_path], spacing[0])
    return path, run, score[on_path]


def _spine(values, inside, vol, offset, opts, timer, log):
    """The method as :func:`~spinevtk.segment.segment_spine` calls it (see :mod:`.api`)."""
    corner = vol.world(np.array([offset[::-1]], float))[0]  # the ROI's first voxel, patient mm
    region = _Volume(values, vol.spacing, tuple(corner), vol.direction)
    mask, confidence, notes = spine_mask(region, inside, timer)
    for note in notes:
        _warn(log, note)
    threshold = Threshold(BONE_HU, float("nan"), FINE_BONE_HU)
    if mask is None or not mask.any():
        if mask is not None:
            _warn(log, "the canal was found but no bone around it; the mask is empty")
        return None, threshold, 0, 0, confidence
    box = tuple(slice(0, n) for n in values.shape)
    return (box, mask), threshold, 1, 1, confidence


def spine_parameters():
    """The levels and sizes the method uses, for the result's ``parameters``."""
    return {
        "working_mm": WORK_MM,
        "ray_bone_hu": RAY_BONE_HU,
        "canal_hu": SOFT_HU,
        "bone_hu": BONE_HU,
        "rim_hu": RIM_HU,
        "disc_hu": DISC_HU,
        "fine_bone_hu": FINE_BONE_HU,
        "soft_bone_hu": SOFT_BONE_HU,
    }


class _NoTimer:
    @contextmanager
    def step(self, name):
        yield
