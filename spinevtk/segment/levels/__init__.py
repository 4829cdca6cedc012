"""Vertebra levels: the spine's mask split into vertebrae at the intervertebral discs and named
from the anatomy's own landmarks (the sacrum, the lowest rib-bearing vertebra).

:func:`label_vertebrae` works on the spine method's working grid (about 3 mm, patient axes; see
:mod:`spinevtk.segment.spine.frame`):

1. *Axis* (:mod:`.discs`): per slice, the centroid of the column's mask weighted by the fourth
   power of the in-plane distance to its edge (the body, the thickest part), smoothed over 12 mm.
2. *Discs* (:mod:`.discs`): a disk of the body's core radius across the axis, tilted over
   -40..40 degrees sagittally and -15..15 coronally about the axis' tangent (lordosis, kyphosis,
   scoliosis), holds little of the mask at a disc (the mask leaves discs out). The deep local
   minima of that profile between two body-like stretches are disc candidates; a candidate whose
   plane is ringed by bone (a hole in the mask inside a body: cortex all round) or that is not
   darker than both endplates beside it is dropped.
3. *Split* (:mod:`.split`): seeds in each body (near the axis, 3 mm clear of the planes) flood
   the mask through a black top-hat of the HU, so floods meet in the joint lines and each
   vertebra's posterior elements stay with its body (they reach it through the pedicles).
4. *Anchors and names* (:mod:`.anchors`): the sacrum is the lowest level both iliac bones touch
   (the sacroiliac joints); a level that reaches well above the joints holds L5 too (a bridged,
   tilted L5-S1 disc) and is split at its darkest plane. The lowest rib-bearing vertebra is T12
   when a level without ribs lies below it. Names count up from the sacrum (L5, L4, ... T12, ...),
   else from T12; with no anchor in view the levels are numbered from the top and their names are
   None, with a warning. Disagreeing anchors (six vertebrae without ribs above the sacrum, or
   four) are warned about, naming what was seen.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import pyvista as pv
from scipy import ndimage

from ...errors import ParameterError, SpinevtkWarning
from .._input import _Volume
from ..spine.canal import skull_above
from ..spine.column import BONE_HU
from ..spine.frame import _working_frame
from .anchors import CODES, rib_sides, sacroiliac_contact
from .discs import body_axis, disc_chain, disc_scores, enclosed, valley
from .naming import doubtful_levels, level_heights, name_levels
from .result import VertebraLevels
from .split import best_valley, split_levels

__all__ = ["label_vertebrae", "VertebraLevels", "CODES"]

LEVELS_MM = 1.5
"""Spacing (mm) of the grid the levels are found on: a cervical disc is 4-6 mm tall."""

ENCLOSED_MAX = 0.7
"""A disc candidate whose plane meets bone on this fraction of its rays or more is a hole in a body."""

VALLEY_MIN_HU = 20.0
"""A disc is at least this much darker (HU, disk means) than the endplates on both sides."""

STRONG_VALLEY_HU = 80.0
"""A plane this much darker than both endplates is a disc even where bone rings it (the uncinate
processes and facets beside a cervical disc, rib heads beside a thoracic one)."""

SACRUM_REACH_MM = 15.0
"""A sacral level reaching more than this above its highest sacroiliac contact holds L5 as well."""


def label_vertebrae(img, seg=None) -> VertebraLevels:
    """Split the spine into vertebrae and name them.

    Parameters
    ----------
    img : pyvista.ImageData
        The CT in HU (as from :func:`~spinevtk.read_dicom`).
    seg : Segmentation, pyvista.ImageData or ndarray, optional
        The spine's mask on the image's grid (nonzero = spine), e.g. from
        :func:`~spinevtk.segment_spine` or read from another tool's file; by default
        ``segment_spine(img)`` is run.

    Returns
    -------
    VertebraLevels
        ``image``, a uint8 label map on the input's grid; ``names``, label -> name (``"L3"``,
        ``"sacrum"``, or None where no anchor was in view); ``centroids`` (patient mm, LPS),
        ``voxels`` and ``volumes_ml`` per level, the ``anchors`` seen and every warning. Named
        labels use the VerSe convention's values (C1 = 1 ... T12 = 19, L1 = 20 ... L5 = 24,
        sacrum = 26, coccyx included); unnamed levels are numbered 1, 2, ... from the top.

    Raises
    ------
    ParameterError
        If ``seg`` is not on the image's grid.

    Examples
    --------
    >>> import spinevtk as sv
    >>> img, truth = sv.data.spine_levels_phantom()
    >>> levels = sv.label_vertebrae(img)
    >>> levels.label_names()
    ['T10', 'T11', 'T12', 'L1', 'L2', 'L3', 'L4', 'L5', 'sacrum']
    """
    start = time.perf_counter()
    vol = _Volume.from_input(img)
    timings = {}
    if seg is None:
        from ..api import segment_spine

        seg = segment_spine(img)
        timings["segment"] = float(seg.timings.get("total", 0.0))
    mask = _mask_array(seg, vol.values.shape)
    t0 = time.perf_counter()
    box = _region(mask, vol)  # the column and the ribs and iliac bones beside it
    values = np.asarray(vol.values[box], dtype=np.float32)
    frame = _working_frame(values, vol.spacing, vol.direction, LEVELS_MM)
    work_mask = (
        _working_frame(mask[box].astype(np.float32), vol.spacing, vol.direction, LEVELS_MM).values >= 0.5
    )
    ordinal, names, info = _levels(frame.values, work_mask, frame.spacing)
    labels = np.zeros(mask.shape, np.int16)
    labels[box] = _to_image(ordinal, len(names), frame, mask[box])
    timings["levels"] = time.perf_counter() - t0
    values_by_ordinal = _label_values(names)
    lookup = np.zeros(max(values_by_ordinal, default=0) + 1, np.uint8)
    for k, value in values_by_ordinal.items():
        lookup[k] = value
    out = lookup[labels]
    names_by_value = {values_by_ordinal[k]: names[k] for k in values_by_ordinal}
    naming = {values_by_ordinal[k]: how for k, how in info.get("naming", {}).items()}
    for message in info["warnings"]:
        warnings.warn(message, SpinevtkWarning, stacklevel=2)
    timings["total"] = time.perf_counter() - start  # the segmentation included, when it ran here
    return VertebraLevels.from_labels(
        out,
        vol,
        names_by_value,
        anchors=info["anchors"],
        warnings=info["warnings"],
        timings=timings,
        naming=naming,
    )


def _region(mask, vol):
    """Index box of the mask widened by CROP_MM (the lateral reach on the in-plane axes whose
    direction is not the patient's z; the whole image when the mask is empty)."""
    found = ndimage.find_objects(mask.view(np.uint8))
    if not found:
        return tuple(slice(0, n) for n in mask.shape)
    direction = np.abs(np.asarray(vol.direction, float))
    box = []
    for array_axis, s in enumerate(found[0]):
        image_axis = 2 - array_axis  # (z, y, x) array axes are image axes (2, 1, 0)
        along_z = direction[2, image_axis] > 0.9
        pad_mm = CROP_MM[0] if along_z else CROP_MM[2]
        pad = int(np.ceil(pad_mm / vol.spacing[image_axis])) + 1
        box.append(slice(max(0, s.start - pad), min(mask.shape[array_axis], s.stop + pad)))
    return tuple(box)


def _mask_array(seg, shape):
    if hasattr(seg, "mask") and isinstance(seg.mask, pv.ImageData):
        seg = seg.mask
    if isinstance(seg, pv.ImageData):
        if seg.active_scalars is None:
            raise ParameterError("label_vertebrae: seg has no active point scalars")
        nx, ny, nz = seg.dimensions
        array = np.asarray(seg.active_scalars).reshape(nz, ny, nx)
    else:
        array = np.asarray(seg)
    if array.shape != shape:
        raise ParameterError(
            f"label_vertebrae: seg has shape {array.shape} (slices, rows, columns); the image has {shape}"
        )
    return array != 0


CROP_MM = (48.0, 15.0, 75.0)
"""Around the mask's bounding box (superior, posterior, left): the skull is looked for 45 mm above
the column, ribs are followed 60 mm to each side."""


def _levels(hu, mask, spacing):
    """Ordinal labels (1 = the lowest level) on the working grid, names by ordinal, and what was
    seen (``anchors``, ``warnings``, ``discs``)."""
    if not mask.any():
        info = {
            "warnings": ["label_vertebrae: the spine's mask is empty; no levels"],
            "anchors": {},
            "discs": [],
        }
        return np.zeros(mask.shape, np.int16), {}, info
    box = tuple(
        slice(max(0, s.start - int(np.ceil(pad / step))), s.stop + int(np.ceil(pad / step)))
        for s, pad, step in zip(ndimage.find_objects(mask.astype(np.uint8))[0], CROP_MM, spacing)
    )
    labels, names, info = _levels_in_box(hu[box], mask[box], spacing)
    out = np.zeros(mask.shape, np.int16)
    out[box] = labels
    return out, names, info


def _levels_in_box(hu, mask, spacing):
    info = {"warnings": [], "anchors": {}, "discs": []}
    axis, radius = body_axis(mask, spacing)
    score, normals = disc_scores(hu, mask, axis, radius, spacing)
    discs, strength = [], {}
    for disc in disc_chain(score, normals, axis, spacing):
        ring = enclosed(hu, disc.point, disc.normal, spacing)
        dark = valley(hu, disc.point, disc.normal, radius, spacing)
        if (ring < ENCLOSED_MAX or dark >= STRONG_VALLEY_HU) and dark >= VALLEY_MIN_HU:
            discs.append(disc)
            strength[disc.z] = dark * (1.0 - ring)
    discs = _regular(discs, strength, hu, mask, axis, radius, spacing)
    other = (hu >= BONE_HU) & ~mask
    contact = sacroiliac_contact(mask, other, axis, spacing)
    labels, count = split_levels(mask, hu, discs, axis, radius, spacing)
    sacrum = _sacral_levels(labels, count, contact)
    if sacrum:
        top = max(sacrum)
        contact_top = int(np.nonzero(contact & (labels == top))[0].max())
        level_top = int(np.nonzero(labels == top)[0].max()) if top == count else discs[top - 1].z
        if (level_top - contact_top) * spacing[0] > SACRUM_REACH_MM:
            # the promontory (S1's top) may lie a little above the joints' top
            low = contact_top - int(round(SACRUM_REACH_MM / 2 / spacing[0]))
            high = level_top - int(round(SACRUM_REACH_MM / spacing[0]))
            hidden = best_valley(hu, axis, radius, spacing, (low, high))
            if hidden is not None and hidden[0] >= VALLEY_MIN_HU:
                discs = sorted(discs + [hidden[1]], key=lambda d: d.z)
                labels, count = split_levels(mask, hu, discs, axis, radius, spacing)
                sacrum = _sacral_levels(labels, count, contact)
    info["discs"] = discs
    present = [k for k in range(1, count + 1) if np.any(labels == k)]
    exclude = np.zeros(mask.shape, bool)  # the iliac bones: other bone in the sacrum's joint slices
    exclude[np.flatnonzero((contact & np.isin(labels, sacrum)).any(axis=(1, 2)))] = True
    sides = rib_sides(labels, count, other, axis, spacing, exclude & other)
    ribbed = {k for k in present if sides[k] == {"left", "right"}}
    heights = level_heights(discs, count, spacing)
    anchors = []
    if sacrum:
        base = max(sacrum)
        for k in present:
            if k <= base:
                labels[labels == k] = base
        present = [k for k in present if k >= base]
        heights[base] = None
        anchors.append(("sacrum", base))
        info["anchors"]["sacrum"] = True
    lowest = _rib_border(present, ribbed, upward=False)
    if lowest is not None:
        anchors.append(("T12", lowest))
    highest = _rib_border(present, ribbed, upward=True)
    if highest is not None and highest != lowest:
        anchors.append(("T1", highest))
    top = max(present) if present else None
    if top is not None and skull_above(
        hu,
        axis[np.flatnonzero(~np.isnan(axis[:, 0]))[-1]].round().astype(int),
        int(np.nonzero(labels == top)[0].max()),
        spacing,
    ):
        info["anchors"]["skull"] = True
        top_height = (int(np.nonzero(labels == top)[0].max()) - (discs[-1].z if discs else 0)) * spacing[0]
        if top_height <= C1_MAX_MM:
            anchors.append(("C1", top))
            if top - 1 in present and (heights.get(top - 1) or 0.0) <= C2_MAX_MM:
                heights[top - 1] = None  # C2 (its dens rising into C1's ring) is taller than C3
        elif top_height <= C1_C2_MAX_MM:  # C1 and C2 as one level (no disc between them)
            anchors.append(("C2", top))
            heights[top] = None
            info["merged_top"] = top
    doubtful = doubtful_levels(heights, _end_heights(labels, present, discs, spacing))
    anchors = [(name, k) for name, k in anchors if k not in doubtful or name in ("sacrum", "C2")]
    if "merged_top" in info:
        doubtful.add(info["merged_top"])
    names, naming, warned = name_levels(present, anchors, doubtful)
    info["naming"] = naming
    info["warnings"] += warned
    if sacrum and lowest is not None:
        info["anchors"]["lowest_ribs"] = names.get(lowest)
        free = lowest - max(sacrum) - 1
        if free != 5:
            info["warnings"].append(
                f"label_vertebrae: {free} vertebrae without ribs between the sacrum and the lowest "
                f"rib-bearing vertebra (5 expected)"
            )
    elif lowest is not None:
        info["anchors"]["lowest_ribs"] = "T12"
    if highest is not None and highest != lowest:
        info["anchors"]["highest_ribs"] = names.get(highest)
    if not anchors:
        info["warnings"].append(
            f"label_vertebrae: no anchor in the field of view (no sacrum touching both iliac bones, no "
            f"rib-bearing vertebra beside a rib-free one, no skull above the column): the {len(present)} "
            f"levels are numbered 1 to {len(present)} from the top and their names are None"
        )
    elif all(n is None for n in names.values()):
        info["warnings"].append(
            "label_vertebrae: no level could be named with confidence (the levels between the anchors "
            "do not fit their neighbours' heights); they are numbered from the top"
        )
    return labels, names, info


C1_MAX_MM = 25.0
"""The top level under a skull is C1 alone when no taller than this (the atlas is 10-20 mm)."""

C1_C2_MAX_MM = 65.0
"""...and C1 with C2 (no disc between them) when no taller than this."""

C2_MAX_MM = 45.0
"""Below C1, a level up to this tall is C2 (the dens rises into C1's ring): not doubtful for it."""


def _end_heights(labels, present, discs, spacing):
    """The lowest and highest levels' heights so far as they are in view (mm, from the disc to
    the end of their voxels along the superior axis): at least what they are."""
    if not present or not discs:
        return {}
    low, high = min(present), max(present)
    out = {}
    zs = np.nonzero(labels == low)[0]
    if zs.size:
        out[low] = (discs[0].z - zs.min()) * spacing[0]
    zs = np.nonzero(labels == high)[0]
    if zs.size:
        out[high] = (zs.max() - discs[-1].z) * spacing[0]
    return out


def _rib_border(present, ribbed, upward):
    """The ordinal of T12 (``upward`` False: the lowest rib-bearing level with a rib-free one
    directly below) or T1 (True: the highest with a rib-free one directly above), or None. The
    next level on the ribbed side must bear ribs too, and the two next on the free side be free,
    where they are in view: a single rib missed or a stray contact does not make a border."""
    step = 1 if upward else -1
    found = []
    for k in present:
        if k not in ribbed or (k + step) not in present or (k + step) in ribbed:
            continue
        if (k + 2 * step) in ribbed or ((k - step) in present and (k - step) not in ribbed):
            continue
        found.append(k)
    if not found:
        return None
    return max(found) if upward else min(found)


TOO_CLOSE = 0.65
"""Two discs closer than this times the median level height: the weaker is a hole in a body."""

TOO_TALL = 1.5
"""A level taller than this times the median level height hides a disc (the mask bridges it)."""


def _regular(discs, strength, hu, mask, axis, radius, spacing):
    """Discs at the spacing vertebrae have: of two much closer than the others the weaker (valley
    times openness) is dropped; a level much taller than the others (the lowest excepted: the sacrum
    is long) gets the darkest plane in its middle as a disc when that plane passes the disc tests."""

    def median_gap(ds):
        gaps = np.diff([d.z for d in ds])
        return float(np.median(gaps)) if gaps.size >= 2 else None

    discs = list(discs)
    while (gap := median_gap(discs)) is not None:
        close = [i for i in range(len(discs) - 1) if discs[i + 1].z - discs[i].z < TOO_CLOSE * gap]
        if not close:
            break
        i = close[0]
        discs.pop(i if strength[discs[i].z] < strength[discs[i + 1].z] else i + 1)
    gap = median_gap(discs)
    if gap is None:
        return discs
    top = int(np.nonzero(mask.any(axis=(1, 2)))[0].max())
    bounds = [d.z for d in discs] + [top]
    added = []
    for lower, upper in zip(bounds[:-1], bounds[1:]):
        if upper - lower <= TOO_TALL * gap:
            continue
        margin = int(round(0.6 * gap))
        found = best_valley(hu, axis, radius, spacing, (lower + margin, upper - margin))
        if found is None or found[0] < VALLEY_MIN_HU:
            continue
        disc = found[1]
        if enclosed(hu, disc.point, disc.normal, spacing) < ENCLOSED_MAX:
            added.append(disc)
    return sorted(discs + added, key=lambda d: d.z)


def _sacral_levels(labels, count, contact):
    """The lowest run of levels that touch both iliac bones in two slices or more, with any
    level below it (the coccyx): the sacrum."""
    touching = []
    for k in range(1, count + 1):
        slices = np.unique(np.nonzero(contact & (labels == k))[0])
        touching.append(slices.size >= 2)
    if not any(touching):
        return []
    first = touching.index(True)
    last = first
    while last + 1 < count and touching[last + 1]:
        last += 1
    return list(range(1, last + 2))


def _label_values(names):
    """Label value per ordinal: the VerSe code of its name; unnamed levels are numbered from the
    top, 1, 2, ... when none is named and 101, 102, ... beside named ones (clear of the codes)."""
    ordered = sorted(names, reverse=True)
    if names and all(name is None for name in names.values()):
        return {k: i + 1 for i, k in enumerate(ordered)}
    unnamed = [k for k in ordered if names[k] is None]
    values = {k: CODES[name] for k, name in names.items() if name is not None}
    values.update({k: UNNAMED_BASE + i + 1 for i, k in enumerate(unnamed)})
    return values


UNNAMED_BASE = 100
"""Unnamed levels beside named ones are labelled from UNNAMED_BASE + 1 down the column."""


def _to_image(ordinal, count, frame, mask):
    """The working labels on the image's grid, every voxel of the image's mask labelled (those the
    coarse grid left out take their nearest level)."""
    if count == 0:
        return np.zeros(mask.shape, np.int16)
    # the fine mask reaches a little past the coarse one: grow the labels two working voxels
    # into the background first (cheap on the coarse grid), so few voxels need the distance map
    ordinal = ordinal.copy()
    for _ in range(3):
        grown = ndimage.grey_dilation(ordinal, size=(3, 3, 3))
        empty = ordinal == 0
        ordinal[empty] = grown[empty]
    if frame.factors is not None:
        coarse = frame.to_image(ordinal)
    else:
        coarse = np.zeros(mask.shape, np.int16)
        for k in np.unique(ordinal[ordinal > 0]):
            coarse[frame.to_image(ordinal == k)] = k
    coarse = np.where(mask, coarse, 0)
    missing = mask & (coarse == 0)
    if missing.any() and (coarse > 0).any():  # rare: far from the coarse mask; the nearest level
        box = ndimage.find_objects(missing.view(np.uint8))[0]
        box = tuple(slice(max(0, b.start - 8), b.stop + 8) for b in box)
        part = coarse[box]
        if (part > 0).any():
            _, index = ndimage.distance_transform_edt(part == 0, return_indices=True)
            gaps = missing[box]
            part[gaps] = part[tuple(i[gaps] for i in index)]
    return coarse
