"""Vertebra levels: the spine's mask split into vertebrae at the intervertebral discs and named
only from the anatomy's own landmarks that are in view.

:func:`label_vertebrae` works on a grid of about 1.5 mm in the patient's axes (LEVELS_MM; a
cervical disc is 4-6 mm tall; see :mod:`spinevtk.segment.spine.frame`):

1. *Axis* (:mod:`.discs`): per slice, the centroid of the column's mask weighted by the fourth
   power of the in-plane distance to its edge (the body, the thickest part), smoothed over 12 mm.
2. *Discs* (:mod:`.discs`): a disk of the body's core radius across the axis, tilted over
   -40..40 degrees sagittally and -15..15 coronally about the axis' tangent (lordosis, kyphosis,
   scoliosis), scores as a disc where it holds little of the mask (lumbar and thoracic discs are
   left out of it) or is darker than the endplates 3-6 mm above and below (cervical discs, bright
   with partial volume, are in it). On slices 4 mm or thicker a thin disc cannot be resolved
   between its endplates: the slice near it samples both endplates' cortex and reads brighter
   than the marrow 5-10 mm above and below (a ridge), so the chain of ridges is scored too and
   the better of the two chains is kept. The discs are the chain of candidates that scores best
   while keeping the column's rhythm (the height changes little from one vertebra to the next); a
   candidate ringed by bone and barely darker than its endplates (a hole in a body) is dropped.
   A level much taller than the rhythm gets its darkest plane (on ridge-found discs, the plane
   least like the bodies beside it) as a disc, again while any level stays that tall (thick
   slices miss several discs in a row); the lowest too, unless
   the sacroiliac joints are in view (only the sacrum is that long): where the scan cuts it, as
   soon as it is as tall as naming would doubt, and as near the scan's edge as 3 mm (the
   vertebra below may show only its upper endplate).
   Under a skull no disc is taken within 34 mm of the column's top (C1 and C2 have none).
3. *Split* (:mod:`.split`): seeds in each body (near the axis, 3 mm clear of the planes) flood
   the mask through a black top-hat of the HU, so floods meet in the joint lines and each
   vertebra's posterior elements stay with its body (they reach it through the pedicles). Where
   the discs were found as ridges (slices too thick to resolve them, nor the facet joints),
   each level is the mask between its disc planes. A
   level named T1-T12 keeps nothing farther than 40 mm to the side of the axis (a rib the mask
   took in; RIB_BEARING_HALF_WIDTH_MM). On the image's grid, each level's holes in its sagittal
   planes are its own (:func:`.split.fill_marrow`: the marrow its cortex encloses; a disc lies
   between two levels and stays out).
4. *Anchors* (:mod:`.anchors`): the sacrum, the lowest level both iliac bones touch (the
   sacroiliac joints, within 130 mm of the column's bottom and never under a skull); a sacrum
   still reaching well above the joints after a search for the hidden L5-S1 disc holds L5 too,
   and names only itself; a level touching the joints only below its lower disc (L5's processes
   beside the iliac crests) is not sacral. T12: the lowest rib-bearing level (a thin piece of
   other bone touching it reaching 60 mm to both sides; each rib counts for the level it
   touches most, its head and tubercle) with rib-free levels below; T1: the
   highest with rib-free levels above (a level whose ribs' heads are seen on both sides, the
   rest of them cut by the scan's bottom, bears ribs where the level below does), or, where none
   is seen so, the highest with a rib on one
   side whose own voxels reach past 40 mm on the other (that rib held by the spine's mask),
   with a warning and one count's less confidence. C1: under a skull (bone 30-60 mm from the axis in the 45 mm above the column),
   the part of the column's top above the lateral atlanto-axial joints, less the dens; where no
   such joint is seen, C1 and C2 stay one level that anchors "C2" and gets no name of its own. A
   C1 or C2 far larger than the levels below holds the skull's base and anchors nothing.
5. *Names* (:mod:`.naming`): each level is named by counting from an anchor, the confidence
   falling with every level counted; a count stops at a level whose height does not fit its
   neighbours' or its name's (two vertebrae over a missed disc), and names below the confidence
   threshold are not given. Anchors that disagree (a transitional vertebra, eleven or thirteen rib
   pairs) are warned about and each level is named from the nearer one. With no anchor in view
   the levels are numbered from the top and their names are None, with a warning.
6. *Disc spaces* (:mod:`.disc_space`): the mask's voxels between the two endplates of each disc
   above the sacrum (darker than halfway from the disc to its endplates, an endplate above and
   below them) are a disc, not a vertebra: they are left out of the level map and of the
   result's ``spine``, the column without its discs. The spine method cannot leave them out
   itself: osteoporotic cancellous bone reads as low as a disc, and only the discs' planes,
   found here, tell the two apart.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import pyvista as pv
from scipy import ndimage

from ...errors import ParameterError, SpinevtkWarning
from .._input import _bbox, _output, _Volume
from ..spine.canal import skull_above
from ..spine.column import BONE_HU
from ..spine.frame import _working_frame, _working_values
from .anchors import CODES, held_ribs, rib_border, rib_sides, ribbed_levels, sacroiliac_contact
from .atlas import C1_C2_ZONE_MM, atlas_anchor
from .disc_space import disc_voxels
from .discs import (
    DISC_COST,
    THICK_SLICE_MM,
    body_axis,
    disc_chain,
    disc_scores,
    either,
    enclosed,
    mask_gap,
    ridge,
    valley,
)
from .naming import TALL, doubtful_levels, end_heights, fits, level_heights, name_levels
from .result import VertebraLevels
from .split import best_valley, fill_marrow, split_levels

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
    values = _working_values(vol.values[box])
    corner = vol.world(np.array([[b.start for b in box[::-1]]], float))[0]  # the box's first voxel
    frame = _working_frame(values, vol.spacing, vol.direction, LEVELS_MM, origin=corner)
    work_mask = (
        _working_frame(mask[box].view(np.uint8), vol.spacing, vol.direction, LEVELS_MM, origin=corner).values
        >= 0.5
    )
    ordinal, names, info = _levels(frame.values, work_mask, frame.spacing)
    array_spacing = tuple(vol.spacing[::-1])  # (z, y, x) of the image's array
    placed = _to_image(ordinal, len(names), frame, mask[box], array_spacing)
    # before the discs go (a disc's voxels are no level's hole); on the mask's box, where the
    # levels lie and so the marrow they enclose
    extent = _bbox(mask)
    if extent is not None:
        in_box = tuple(slice(e.start - b.start, e.stop - b.start) for e, b in zip(extent, box))
        fill_marrow(placed[in_box], vol.direction)
    spine = mask.copy()  # the spine's mask with the marrow the levels enclose, less the discs' own voxels
    spine[box] |= placed > 0
    spine[box] &= placed != DISC_SPACE
    placed[placed == DISC_SPACE] = 0
    timings["levels"] = time.perf_counter() - t0
    values_by_ordinal = _label_values(names)
    lookup = np.zeros(max(values_by_ordinal, default=0) + 1, np.uint8)
    for k, value in values_by_ordinal.items():
        lookup[k] = value
    out = np.zeros(mask.shape, np.uint8)  # no level outside the box
    out[box] = lookup[placed]
    names_by_value = {values_by_ordinal[k]: names[k] for k in values_by_ordinal}
    naming = {values_by_ordinal[k]: how for k, how in info.get("naming", {}).items()}
    for message in info["warnings"]:
        warnings.warn(message, SpinevtkWarning, stacklevel=2)
    timings["total"] = time.perf_counter() - start  # the segmentation included, when it ran here
    return VertebraLevels.from_labels(
        out,
        vol,
        names_by_value,
        within=extent,
        anchors=info["anchors"],
        warnings=info["warnings"],
        timings=timings,
        naming=naming,
        spine=_output(vol, (tuple(slice(0, n) for n in spine.shape), spine), (0, 0, 0)),
    )


def _region(mask, vol):
    """Index box of the mask widened by CROP_MM (the lateral reach on the in-plane axes whose
    direction is not the patient's z; the whole image when the mask is empty)."""
    found = _bbox(mask)
    if found is None:
        return tuple(slice(0, n) for n in mask.shape)
    direction = np.abs(np.asarray(vol.direction, float))
    box = []
    for array_axis, s in enumerate(found):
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
        for s, pad, step in zip(_bbox(mask), CROP_MM, spacing)
    )
    labels, names, info = _levels_in_box(hu[box], mask[box], spacing)
    out = np.zeros(mask.shape, np.int16)
    out[box] = labels
    return out, names, info


def _levels_in_box(hu, mask, spacing):
    info = {"warnings": [], "anchors": {}, "discs": []}
    axis, radius = body_axis(mask, spacing)
    discs, strength, contrast = _disc_candidates(hu, mask, axis, radius, spacing)
    column_bottom, column_top = (int(z) for z in np.flatnonzero(mask.any(axis=(1, 2)))[[0, -1]])
    defined = np.flatnonzero(~np.isnan(axis[:, 0]))
    skull = skull_above(hu, axis[defined[-1]].round().astype(int), column_top, spacing)
    other = (hu >= BONE_HU) & ~mask
    # the sacroiliac joints are at the column's bottom, and never in a column under a skull
    # (a whole spine is longer than WHOLE_SPINE_MM)
    if skull and (column_top - column_bottom) * spacing[0] < WHOLE_SPINE_MM:
        contact = np.zeros(mask.shape, bool)
    else:
        highest = column_bottom + int(round(SACRUM_SPAN_MM / spacing[0]))
        contact = sacroiliac_contact(mask, other, axis, spacing, highest=highest)
    discs = _regular(
        discs, strength, hu, mask, axis, radius, spacing, sacrum_below=bool(contact.any()), contrast=contrast
    )
    if skull:  # C1 and C2 have no disc between them: dips there are joints, the dens' base
        discs = [d for d in discs if (column_top - d.z) * spacing[0] > C1_C2_ZONE_MM]
    labels, count = split_levels(mask, hu, discs, axis, radius, spacing, by_planes=contrast is not None)
    sacrum = _sacral_levels(labels, count, contact, discs)
    if sacrum:
        contact_top, level_top = _sacral_reach(labels, count, sacrum, contact, discs)
        if (level_top - contact_top) * spacing[0] > SACRUM_REACH_MM:
            # the promontory (S1's top) may lie a little above the joints' top
            low = contact_top - int(round(SACRUM_REACH_MM / 2 / spacing[0]))
            high = level_top - int(round(SACRUM_REACH_MM / spacing[0]))
            hidden = best_valley(hu, axis, radius, spacing, (low, high), contrast)
            if hidden is not None and hidden[0] >= VALLEY_MIN_HU:
                discs = _beside_hidden(discs, hidden, hu, radius, spacing)
                labels, count = split_levels(
                    mask, hu, discs, axis, radius, spacing, by_planes=contrast is not None
                )
                sacrum = _sacral_levels(labels, count, contact, discs)
    sacrum_counts = bool(sacrum)  # whether names may be counted from the sacrum
    if sacrum:
        # still reaching well above the joints: L5 (or more) is in it, so the sacrum names only itself
        contact_top, level_top = _sacral_reach(labels, count, sacrum, contact, discs)
        sacrum_counts = (level_top - contact_top) * spacing[0] <= SACRUM_REACH_MM
    info["discs"] = discs
    present = [k for k in range(1, count + 1) if np.any(labels == k)]
    exclude = np.zeros(mask.shape, bool)  # the iliac bones: other bone in the sacrum's joint slices
    exclude[np.flatnonzero((contact & np.isin(labels, sacrum)).any(axis=(1, 2)))] = True
    sides = rib_sides(labels, count, other, axis, spacing, exclude & other)
    ribbed, unknown = ribbed_levels({k: sides[k] for k in present})
    ribbed -= set(sacrum)  # the iliac bones beside the sacrum are no ribs
    heights = level_heights(discs, count, spacing)
    anchors = []
    if sacrum:
        base = max(sacrum)
        for k in present:
            if k <= base:
                labels[labels == k] = base
        present = [k for k in present if k >= base]
        heights[base] = None
        if sacrum_counts:
            anchors.append(("sacrum", base))
        info["anchors"]["sacrum"] = True
    lowest = rib_border(present, ribbed, upward=False, unknown=unknown)
    if lowest is not None and fits(heights, {lowest: "T12", lowest - 1: "L1"}):
        anchors.append(("T12", lowest))
    # the first ribs run down to the sternum, below a neck CT's last slice: their heads at a level
    # on both sides, cut by the scan, above a rib-bearing level, bear ribs too
    cut_both = {k for k in present if {"left cut", "right cut"} <= sides[k] and k - 1 in ribbed}
    highest = rib_border(present, ribbed | cut_both, upward=True, unknown=unknown - cut_both)
    sure = {}
    if highest is None or highest == lowest:
        # a rib seen on one side only, the other side's rib held by the spine's mask
        held = held_ribs(
            labels, {k: sides[k] for k in present if k in unknown}, axis, spacing, RIB_BEARING_HALF_WIDTH_MM
        )
        border = rib_border(present, ribbed | cut_both | held, upward=True, unknown=unknown - cut_both - held)
        if border in held and border != lowest:
            highest = border
            sure["T1"] = ONE_SIDED_T1
    if highest is not None and highest != lowest and fits(heights, {highest: "T1", highest + 1: "C7"}):
        anchors.append(("T1", highest))
    top = max(present) if present else None
    if top is not None and skull:
        info["anchors"]["skull"] = True
        heights[top] = None
        before = count
        labels, count, atlas = atlas_anchor(hu, labels, count, present, axis, column_top, spacing)
        if count > before:  # C1 split off the top
            present.append(count)
            heights[count] = None
        if atlas is not None:
            anchors.append(atlas)
            if atlas[0] == "C2":  # C1 and C2 as one level: it anchors the count, no name
                info["merged_top"] = atlas[1]
    doubtful = doubtful_levels(heights, end_heights(labels, present, discs, spacing))
    anchors = [(name, k) for name, k in anchors if k not in doubtful or name in ("sacrum", "C1", "C2")]
    if "merged_top" in info:
        doubtful.add(info["merged_top"])
    names, naming, warned = name_levels(present, anchors, doubtful, heights, sure)
    if "T1" in sure and any(how["anchor"] == "T1" for how in naming.values()):
        # said only where a name comes from it (a level of a lumbar scan can show one "rib": an
        # iliac crest)
        info["warnings"].append(
            "label_vertebrae: the highest rib-bearing vertebra (named T1) shows a whole rib on one side "
            "only, the other side's rib held by the spine's mask; a cervical rib on C7 would look alike, "
            "so the names counted from it are less sure"
        )
    if "merged_top" in info:  # C1 and C2 in one level: it anchors the count, but is neither
        names[info["merged_top"]] = None
        naming.pop(info["merged_top"], None)
    _leave_ribs_out(labels, [k for k, name in names.items() if name and name[0] == "T"], axis, spacing)
    # the discs' own voxels are no vertebra (disc i lies between levels i + 1 and i + 2; the
    # sacrum's fused segments have none)
    base = max(sacrum) if sacrum else 0
    between = [d for i, d in enumerate(discs) if i + 2 > base]
    labels[disc_voxels(hu, mask, between, axis, radius, spacing) & (labels > 0)] = DISC_SPACE
    if sacrum and not sacrum_counts and "sacrum" not in names.values():
        names[max(sacrum)] = "sacrum"
        naming[max(sacrum)] = {"anchor": "sacrum", "levels_away": 0, "confidence": SACRUM_ALONE}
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


def _disc_candidates(hu, mask, axis, radius, spacing):
    """The chain's discs that pass the disc tests, each one's strength, and the HU cue that finds
    more of them: None for the valley (:func:`.discs.valley`), or on thick slices
    :func:`.discs.either` where the discs' planes read brighter than the marrow (the chain of
    ridges scored more than that of valleys).

    A valley's disc is no hole in a body: it is not ringed by bone (ENCLOSED_MAX) unless it is
    STRONG_VALLEY_HU dark. On thick slices (THICK_SLICE_MM) the endplates ring every disc's
    plane; a ridge's disc needs only its contrast. Ridges are looked for only where the valleys'
    discs are mostly in the mask: where the mask leaves them out (RESOLVED_GAP), the slices
    resolved each disc apart from its endplates, and each endplate would be a ridge."""
    found = []
    for cue in (valley, ridge):
        if cue is ridge:
            gaps = [mask_gap(mask, d.point, d.normal, radius, spacing) for d in found[0][1]]
            if spacing[0] < THICK_SLICE_MM or (gaps and np.median(gaps) >= RESOLVED_GAP):
                break
        score, normals = disc_scores(
            hu, mask, axis, radius, spacing, **({} if cue is valley else {"contrast": cue})
        )
        discs, strength = [], {}
        for disc in disc_chain(score, normals, axis, spacing):
            ring = enclosed(hu, disc.point, disc.normal, spacing)
            dark = cue(hu, disc.point, disc.normal, radius, spacing)
            if dark < VALLEY_MIN_HU:
                continue
            if cue is valley and ring >= ENCLOSED_MAX and dark < STRONG_VALLEY_HU:
                continue
            discs.append(disc)
            strength[disc.z] = dark * (1.0 - ring) if cue is valley else dark
        value = sum(d.depth - DISC_COST for d in discs)
        found.append((value, discs, strength, None if cue is valley else either))
    value, discs, strength, contrast = max(found, key=lambda f: f[0])
    return discs, strength, contrast


RESOLVED_GAP = 0.5
"""Valley-found discs whose body-core disk is, in the median, at least this much out of the mask
were resolved by the slices (a disc's 60-120 HU seen apart from its endplates is left out)."""

ONE_SIDED_T1 = 0.9 * 0.93
"""The confidence of a T1 seen with a whole rib on one side only (the other side's rib in the
spine's mask): one count less sure than a T1 with both first ribs (a one-sided cervical rib on
C7, in about 0.5% of people, would look alike)."""

SACRUM_ALONE = 0.7
"""The confidence of a sacrum that holds more than itself (L5 not split from it): it is named, but
nothing is counted from it."""

SACRUM_SPAN_MM = 130.0
"""The sacroiliac joints lie within this of the column's lowest voxel (sacrum and coccyx are
100-130 mm long)."""

WHOLE_SPINE_MM = 450.0
"""A column under a skull that is shorter than this has no sacrum in view."""

TOO_CLOSE = 0.65
"""Two discs closer than this times the median level height: the weaker is a hole in a body."""

TOO_TALL = 1.5
"""A level taller than this times the median level height hides a disc (the mask bridges it)."""

CUT_MARGIN_MM = 3.0
"""A disc hidden in the lowest level, where the scan cuts it, lies at least this above the mask's
lowest slice: the vertebra below shows its upper endplate at least."""


def _regular(discs, strength, hu, mask, axis, radius, spacing, sacrum_below=True, contrast=None):
    """Discs at the spacing vertebrae have: of two much closer than the others the weaker (valley
    times openness) is dropped; a level much taller than the others gets the darkest plane in its
    middle (of largest ``contrast``) as a disc when that plane passes the disc tests, for up to
    REGULAR_ROUNDS rounds. The lowest level is excepted where it
    may be the sacrum (``sacrum_below``: the sacroiliac joints are in view; the sacrum is long);
    elsewhere the scan's bottom cuts it, and cut it is no shorter than what it shows."""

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
    slices = np.flatnonzero(mask.any(axis=(1, 2)))
    for _ in range(REGULAR_ROUNDS):
        added = _fill_tall(discs, gap, slices, hu, axis, radius, spacing, sacrum_below, contrast)
        if not added:
            break
        discs = sorted(discs + added, key=lambda d: d.z)
    return discs


def _fill_tall(discs, gap, slices, hu, axis, radius, spacing, sacrum_below, contrast):
    """One disc (the plane of largest ``contrast``) for each level taller than the rhythm asks."""
    bounds = [d.z for d in discs] + [int(slices[-1])]
    if not sacrum_below:
        bounds.insert(0, int(slices[0]))
    added = []
    for lower, upper in zip(bounds[:-1], bounds[1:]):
        # the lowest level cut by the scan: as tall as naming doubts, and the vertebra below may
        # show no more than its upper endplate
        cut = not sacrum_below and lower == bounds[0]
        if upper - lower <= (TALL if cut else TOO_TALL) * gap:
            continue
        margin = int(np.ceil(TOO_CLOSE * gap))  # not too close to either disc beside it
        start = lower + (int(np.ceil(CUT_MARGIN_MM / spacing[0])) if cut else margin)
        found = best_valley(hu, axis, radius, spacing, (start, upper - margin), contrast)
        if found is None or found[0] < VALLEY_MIN_HU:
            continue
        added.append(found[1])  # the rhythm asks for a disc here: bone around it (rib heads) is no hole
    return added


REGULAR_ROUNDS = 3
"""A level still too tall after a disc was added to it gets another, up to this many rounds (thick
slices miss several discs in a row)."""


def _beside_hidden(discs, hidden, hu, radius, spacing):
    """The discs with the hidden L5-S1 disc (``hidden``: its valley and plane) added. A disc below
    it nearer than TOO_CLOSE times the median gap lies in the sacrum (a dip in S1, or the remnant
    of the S1-S2 disc, taken for L5-S1 where the joints' contact did not reach up to it) and
    goes; one above it that near goes where its valley is shallower."""
    dark, disc = hidden
    gaps = np.diff([d.z for d in discs])
    if gaps.size >= 2:
        near = TOO_CLOSE * float(np.median(gaps))

        def keep(d):
            if abs(d.z - disc.z) >= near:
                return True
            return d.z > disc.z and valley(hu, d.point, d.normal, radius, spacing) >= dark

        discs = [d for d in discs if keep(d)]
    return sorted(discs + [disc], key=lambda d: d.z)


RIB_BEARING_HALF_WIDTH_MM = 40.0
"""A thoracic vertebra reaches no farther than this to either side of its axis (T1's transverse
processes, the widest of the thoracic spine, span 70-80 mm): beyond it a level named T1-T12 holds
a rib the spine's mask took in. Unnamed levels keep all their voxels (an iliac crest touching a
lumbar crop's lowest level can look like a rib; the sacrum's alae reach 50-60 mm)."""

RIB_IN_MASK = -1
"""Working label of such rib voxels: kept apart from the levels and left out of the level map."""


DISC_SPACE = -2
"""Working label of a disc's own voxels (:mod:`.disc_space`): left out of the level map and of
the spine's mask that the result carries (``spine``)."""


def _leave_ribs_out(labels, thoracic, axis, spacing):
    """Mark (RIB_IN_MASK, in place) the voxels of the ``thoracic`` levels (ordinals) farther than
    RIB_BEARING_HALF_WIDTH_MM to the side of the axis."""
    if not thoracic:
        return
    x = np.arange(labels.shape[2])[None, :]
    with np.errstate(invalid="ignore"):  # NaN where the axis is undefined: never far
        far = np.abs(x - axis[:, 1:2]) * spacing[2] > RIB_BEARING_HALF_WIDTH_MM  # (slices, columns)
    slices = np.flatnonzero(far.any(axis=1))
    if slices.size == 0:
        return
    is_thoracic = np.zeros(int(labels.max()) + 1, bool)
    is_thoracic[list(thoracic)] = True
    part = labels[slices]
    part[is_thoracic[np.maximum(part, 0)] & far[slices][:, None, :]] = RIB_IN_MASK
    labels[slices] = part


def _sacral_reach(labels, count, sacrum, contact, discs):
    """The highest slice of the sacroiliac contact on the sacrum's top level, and that level's top
    (its voxels' highest slice, or the disc above it)."""
    top = max(sacrum)
    contact_top = int(np.nonzero(contact)[0][labels[contact] == top].max())
    level_top = (
        int(np.flatnonzero((labels == top).any(axis=(1, 2)))[-1]) if top == count else discs[top - 1].z
    )
    return contact_top, level_top


def _sacral_levels(labels, count, contact, discs=()):
    """The lowest run of levels that touch both iliac bones in two slices or more at or above the
    disc below them on the axis (``discs``, bottom up), with any level below it (the coccyx): the
    sacrum. L5's transverse and articular processes hang below its lower disc beside the iliac
    crests; touching there makes it no sacral level."""
    touching = []
    contact_z = np.nonzero(contact)[0]  # the contact voxels' slices and levels, once
    contact_level = labels[contact]
    for k in range(1, count + 1):
        slices = np.unique(contact_z[contact_level == k])
        if k >= 2 and len(discs) >= k - 1:
            slices = slices[slices >= discs[k - 2].z]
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


FILL_MM = 6.0
"""A voxel of the spine's mask that no level reached (a piece the separation could not give to a
vertebra: the skull's base beside C1, a rib fragment) takes its nearest level when that is this
close, and stays out of the level map (0) otherwise."""


GROW = 3
"""The working labels grow this many voxels into the background before they go to the image's grid."""


def _to_image(ordinal, count, frame, mask, spacing):
    """The working labels on the image's grid: every voxel of the image's mask within FILL_MM of a
    level gets the nearest one (the coarse grid leaves some of the fine mask's edge out)."""
    labelled = _bbox(ordinal != 0)
    if count == 0 or labelled is None:
        return np.zeros(mask.shape, np.int16)
    # the fine mask reaches a little past the coarse one: grow the labels GROW working voxels
    # into the background first (cheap on the coarse grid), so few voxels need the distance map
    # (on the labels' box, widened by one voxel more than they grow: all background there)
    ordinal = ordinal.copy()
    around = tuple(
        slice(max(0, b.start - GROW - 1), min(n, b.stop + GROW + 1)) for b, n in zip(labelled, ordinal.shape)
    )
    part = ordinal[around]
    for _ in range(GROW):
        grown = ndimage.grey_dilation(part, size=(3, 3, 3))
        empty = part == 0
        part[empty] = grown[empty]
    if frame.factors is not None:
        coarse = np.zeros(mask.shape, np.int16)
        on_image = frame.box_on_image(ordinal != 0)
        coarse[on_image] = frame.to_image(ordinal, on_image)
    else:
        coarse = np.zeros(mask.shape, np.int16)
        for k in np.unique(ordinal[ordinal != 0]):
            coarse[frame.to_image(ordinal == k)] = k
    coarse = np.where(mask, coarse, 0)
    missing = mask & (coarse == 0)
    if missing.any() and (coarse > 0).any():  # rare: far from the coarse mask; the nearest level
        box = _bbox(missing)
        box = tuple(slice(max(0, b.start - 8), b.stop + 8) for b in box)
        part = coarse[box]
        if (part > 0).any():
            distance, index = ndimage.distance_transform_edt(part == 0, sampling=spacing, return_indices=True)
            gaps = missing[box] & (distance <= FILL_MM)
            part[gaps] = part[tuple(i[gaps] for i in index)]
    coarse[coarse == RIB_IN_MASK] = 0  # a rib the mask took in is no vertebra
    return coarse
