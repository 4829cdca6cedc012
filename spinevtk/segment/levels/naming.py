"""Names for the separated levels, counted from the anchors actually in view.

An anchor is a vertebra the anatomy itself names: the sacrum (both sacroiliac joints), T12 (the
lowest rib-bearing vertebra, rib-free ones below it), T1 (the highest rib-bearing vertebra,
rib-free ones above it), C1 (the ring under the skull base) or, where C1 and C2 were not told
apart, C2 (the dens rising into C1's ring, one level with it). Every other level is named by
counting from an anchor; each level counted multiplies the confidence by STEP_CONFIDENCE, and a
count never passes a level whose height does not fit its neighbours' (two vertebrae merged over a
missed disc, or one split by a false disc): such a level and everything beyond it get no name from
that anchor. Where two anchors give a level different names (a transitional vertebra, eleven or
thirteen rib pairs) the nearer anchor is trusted and a warning says so. Names below
MIN_CONFIDENCE are not given.
"""

from __future__ import annotations

import numpy as np

from .anchors import SUCCESSION

ORDER = ["sacrum"] + SUCCESSION
"""Names from the bottom up: sacrum, L5 ... L1, T12 ... T1, C7 ... C1."""

ANCHOR_CONFIDENCE = {"sacrum": 0.95, "T12": 0.9, "T1": 0.9, "C1": 0.95, "C2": 0.9}
"""How sure each anchor is of its own level."""

STEP_CONFIDENCE = 0.93
"""Each level counted away from an anchor keeps this share of the confidence (a disc missed or
one too many shifts every name beyond it)."""

MIN_CONFIDENCE = 0.6
"""A name less sure than this is not given (from the sacrum: up to T12, six levels; from T12 or T1:
five levels each way, T7 to L5 and C3 to T6)."""

TALL = 1.45
"""A level taller than this times its neighbours' median height holds two vertebrae."""

SHORT = 0.6
"""A level shorter than this times its neighbours' median height is part of one."""

TALLEST_MM = 48.0
"""No vertebra is taller than this from disc to disc (a large L3: a 30 mm body and a 12 mm disc)."""


def level_heights(discs, count, spacing):
    """Height (mm, along the superior axis) of each level 1..count between two discs; None for the
    lowest and highest levels, which a scan's edge, the sacrum or the skull may cut."""
    zs = [d.z for d in discs]
    heights = {k: None for k in range(1, count + 1)}
    for k in range(2, count):
        heights[k] = (zs[k - 1] - zs[k - 2]) * spacing[0]
    return heights


def doubtful_levels(heights, at_least=None):
    """Levels whose height does not fit the median of their nearest two measured neighbours on
    each side (TALL, SHORT), and end levels (``at_least``: ordinal -> the height in view) already
    too tall where the scan or the mask cuts them."""
    measured = sorted(k for k, h in heights.items() if h is not None)
    out = set()
    for k, partial in (at_least or {}).items():
        near = [heights[j] for j in sorted(measured, key=lambda j: abs(j - k))[:2]]
        if partial > TALLEST_MM or (len(near) == 2 and partial > TALL * float(np.median(near))):
            out.add(k)
    for i, k in enumerate(measured):
        if heights[k] > TALLEST_MM:
            out.add(k)
            continue
        near = [heights[j] for j in measured[max(0, i - 2) : i] + measured[i + 1 : i + 3]]
        if len(near) < 2:
            continue
        ref = float(np.median(near))
        if heights[k] > TALL * ref or heights[k] < SHORT * ref:
            out.add(k)
    return out


def tallest(name):
    """The tallest a level of this name is from disc to disc (mm): C3-C7 about 15-18 mm, T1-T4
    20-23, T5-T9 24-28, T10-T12 28-34, lumbar 33-45; C2 with its dens, the sacrum and C1 have
    no bound here."""
    if name in ("sacrum", "C1", "C2"):
        return np.inf
    region, number = name[0], int(name[1:])
    if region == "C":
        return 24.0
    if region == "T":
        return 28.0 if number <= 4 else 34.0 if number <= 9 else 40.0
    return TALLEST_MM


def name_levels(present, anchors, doubtful, heights=None, sure=None):
    """Names by ordinal (1 = the lowest level) and how each was named.

    Parameters
    ----------
    present : list of int
        The ordinals of the levels, bottom up.
    anchors : list of (str, int)
        Anchor name and the ordinal it names.
    doubtful : set of int
        Levels that are not counted through and get no name (see :func:`doubtful_levels`).
    heights : dict, optional
        Ordinal -> height (mm) or None: a count stops at a level taller than :func:`tallest`
        allows for the name it would give.
    sure : dict, optional
        Anchor name -> its confidence, where it is less than ANCHOR_CONFIDENCE (a T1 seen with
        one first rib only).

    Returns
    -------
    names : dict
        Ordinal -> name or None.
    naming : dict
        Ordinal -> {"anchor", "levels_away", "confidence"} for each named level.
    warnings : list of str
    """
    options = {k: [] for k in present}
    heights = heights or {}
    anchors, warnings = consistent_anchors(anchors)
    for anchor, k0 in anchors:
        i0 = ORDER.index(anchor)
        if (heights.get(k0) or 0.0) > tallest(anchor):
            continue  # the anchor's own level holds more than one vertebra
        for step in (1, -1):  # up the column, then down, from the anchor; a count stops at a doubt
            k = k0 if step == 1 else k0 - 1
            while k in options:
                i = i0 + (k - k0)
                if not 0 <= i < len(ORDER) or (k != k0 and k in doubtful):
                    break
                if (heights.get(k) or 0.0) > tallest(ORDER[i]):
                    break
                confidence = (sure or {}).get(anchor, ANCHOR_CONFIDENCE[anchor]) * STEP_CONFIDENCE ** abs(
                    k - k0
                )
                options[k].append((confidence, ORDER[i], anchor, abs(k - k0)))
                k += step
    names = {k: None for k in present}
    naming = {}
    for k, found in options.items():
        if not found:
            continue
        confidence, name, anchor, away = max(found)
        if confidence >= MIN_CONFIDENCE:
            names[k] = name
            naming[k] = {"anchor": anchor, "levels_away": away, "confidence": round(confidence, 3)}
    # two levels may end up with one name where anchors disagree: the less sure one gets none
    by_name = {}
    for k, name in names.items():
        if name is not None:
            by_name.setdefault(name, []).append(k)
    for name, ks in by_name.items():
        keep = max(ks, key=lambda k: naming[k]["confidence"])
        for k in ks:
            if k != keep:
                names[k] = None
                naming.pop(k)
    for (a, ka), (b, kb) in zip(anchors, anchors[1:]):
        offset = (ORDER.index(b) - ORDER.index(a)) - (kb - ka)  # levels the anatomy has and the scan not
        if offset:
            warnings.append(
                f"label_vertebrae: transitional anatomy: {a} and {b} are {abs(kb - ka)} levels apart, "
                f"{abs(offset)} {'more' if offset < 0 else 'fewer'} than their names allow (a lumbarised S1 or "
                "sixth lumbar vertebra, a sacralised L5, eleven or thirteen rib pairs, or a cervical rib); "
                "each level is named from the nearer anchor"
            )
    return names, naming, warnings


TRANSITIONAL_LEVELS = 1
"""Two anchors may disagree by this many levels (a transitional vertebra, eleven or thirteen rib
pairs); a larger disagreement means one of them is wrong."""


def consistent_anchors(anchors):
    """The anchors that agree with the most others, within TRANSITIONAL_LEVELS, and a warning for
    each one left out; where no anchor has more support than another it disagrees with, none is
    kept (a name counted from a wrong anchor is worse than none)."""
    if len(anchors) < 2:
        return list(anchors), []
    start = {i: ORDER.index(name) - k for i, (name, k) in enumerate(anchors)}  # the name index of ordinal 0

    def support(i):
        return sum(abs(start[i] - start[j]) <= TRANSITIONAL_LEVELS for j in start)

    best = max(support(i) for i in start)
    kept = [i for i in start if support(i) == best]
    if any(abs(start[i] - start[j]) > TRANSITIONAL_LEVELS for i in kept for j in kept):
        kept = []  # a tie between anchors that disagree
    warnings = [
        f"label_vertebrae: the {anchors[i][0]} anchor (level {anchors[i][1]}) disagrees with "
        f"{'the other anchors' if kept else 'another anchor'} by more than a transitional vertebra "
        "explains; it names nothing"
        for i in start
        if i not in kept
    ]
    return [anchors[i] for i in kept], warnings


def end_heights(labels, present, discs, spacing):
    """The lowest and highest levels' heights so far as they are in view (mm, from the disc to
    the end of their voxels along the superior axis): at least what they are."""
    if not present or not discs:
        return {}
    low, high = min(present), max(present)
    out = {}
    zs = np.flatnonzero((labels == low).any(axis=(1, 2)))  # the slices holding the level
    if zs.size:
        out[low] = (discs[0].z - zs.min()) * spacing[0]
    zs = np.flatnonzero((labels == high).any(axis=(1, 2)))
    if zs.size:
        out[high] = (zs.max() - discs[-1].z) * spacing[0]
    return out


def fits(heights, names):
    """Whether each level's measured height (ordinal -> name) is within what its name allows."""
    return all((heights.get(k) or 0.0) <= tallest(name) for k, name in names.items())
