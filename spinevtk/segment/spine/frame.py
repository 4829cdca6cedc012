"""The spine method's working grid: the image in (superior, posterior, left) axes at about 3 mm,
and the way back to the image's own grid, where the mask's boundary is redone at full
resolution."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from skimage.filters import threshold_otsu

from .._input import _bbox
from ..morphology import _cross_dilate, _cross_erode, _dilate, _erode, _unpad
from .column import _bbox_of, _fill_planes

WORK_MM = 3.0
"""Spacing (mm) of the working grid: finer images are block-averaged to about this."""

COARSEST_WORK_MM = 3.75
"""...and never coarser than this: on a 4 mm grid a lumbar canal, 15-18 mm across, is four
voxels, and its score along the scan falls short (a 2 mm abdomen: 68 mm of its canal found
instead of 194)."""

FINE_BONE_HU = 150.0
"""Bone at full resolution, where partial volume is smaller."""

SOFT_BONE_HU = 100.0
"""Bone at full resolution when the cortex does not close at FINE_BONE_HU (see ``_refine``)."""

_ALIGNED_COS = np.cos(np.radians(10.0))  # direction matrices closer than this to the axes are not resampled


@dataclass(frozen=True)
class _Frame:
    """The working grid: the image's values in (S, P, L) axes at about WORK_MM."""

    values: np.ndarray  # float32 (nz, ny, nx) with axes superior, posterior, left
    spacing: tuple  # (sz, sy, sx) in mm of the working axes
    to_image: object  # function: array on the working grid (and a box of the image's) -> on the image's grid
    factors: tuple | None  # block factors (z, y, x) of the image when aligned, else None
    image_box: object = None  # function: bool array on the working grid -> its bounding box on the image's

    def box_on_image(self, mask, pad=0):
        """The bounding box (slices) of ``to_image(mask)``, widened by ``pad``; None when empty."""
        if self.image_box is not None:
            return self.image_box(mask, pad)
        on_image = self.to_image(mask)
        return tuple(_bbox_of(on_image, pad)) if on_image.any() else None


def _working_frame(values, spacing, direction, work_mm=WORK_MM, origin=None, coarsest_mm=None):
    """Values on an (S, P, L) grid of about ``work_mm`` (block-averaged no coarser than
    ``coarsest_mm`` where given), and the way back to the image's grid.

    With ``origin`` (the patient position of the first voxel, mm), the blocks of an aligned image
    are laid on the patient's own lattice of voxel positions, not from the array's first voxel:
    the same patient stored in another order (flipped, prone, cropped by whole voxels) gets the
    same working grid, so the same mask."""
    direction = np.asarray(direction, float)
    world_axis = np.argmax(np.abs(direction), axis=0)  # for array axes (x, y, z): world axis 0/1/2
    cosines = np.abs(direction[world_axis, np.arange(3)])
    if sorted(world_axis.tolist()) == [0, 1, 2] and cosines.min() >= _ALIGNED_COS:
        return _aligned_frame(values, spacing, direction, world_axis, work_mm, origin, coarsest_mm)
    return _resampled_frame(values, spacing, direction, work_mm)


def _block_starts(spacing, direction, world_axis, factors, origin):
    """Per array axis (z, y, x): how many voxels of padding put the block edges on the patient's
    lattice (voxel positions along the world axis, counted from 0 mm, in blocks of the factor)."""
    if origin is None:
        return (0, 0, 0)
    pads = []
    for a, f in enumerate(factors):
        image_axis = 2 - a
        if f == 1:
            pads.append(0)
            continue
        w = world_axis[image_axis]
        step = spacing[image_axis] * direction[w, image_axis]  # mm along the world axis per index
        first = int(np.floor(origin[w] / abs(step) + 0.5))  # lattice number of voxel 0
        if step > 0:  # lattice numbers rise with the index: a block starts where they are 0 mod f
            pads.append(first % f)
        else:  # they fall: a block starts (in index order) where they are f - 1 mod f
            pads.append((f - 1 - first) % f)
    return tuple(pads)


def _block_factors(array_spacing, work_mm, in_plane, coarsest_mm=None):
    """Block factor per array axis: spacings finer than ``work_mm`` / 1.5 are averaged in blocks
    to about ``work_mm``, never coarser than ``coarsest_mm``; the two ``in_plane`` axes get one
    factor where their spacings are within 10% of each other (the canal's rays are laid out in
    one in-plane spacing: a 2.0 x 1.99 mm image had been averaged to 2 x 4 mm)."""

    def factor(s):
        if s >= work_mm / 1.5:
            return 1
        f = max(1, int(round(work_mm / s)))
        while coarsest_mm is not None and f > 1 and s * f > coarsest_mm:
            f -= 1
        return f

    factors = [factor(s) for s in array_spacing]
    a, b = in_plane
    if abs(array_spacing[a] - array_spacing[b]) <= 0.1 * min(array_spacing[a], array_spacing[b]):
        factors[a] = factors[b] = factor(0.5 * (array_spacing[a] + array_spacing[b]))
    return tuple(factors)


def _aligned_frame(values, spacing, direction, world_axis, work_mm, origin=None, coarsest_mm=None):
    sx, sy, sz = spacing
    array_spacing = (sz, sy, sx)  # of the array axes (z, y, x)
    in_plane = [2 - i for i in range(3) if world_axis[i] != 2]  # array axes along L and P
    factors = _block_factors(array_spacing, work_mm, in_plane, coarsest_mm)
    lead = _block_starts(spacing, direction, world_axis, factors, origin)
    shape = values.shape
    small = _block_mean(values, factors, lead)
    # array axis a (0 = z, 1 = y, 2 = x) is image axis (x, y, z)[2 - a]
    target = {2: 0, 1: 1, 0: 2}  # world axis (x=L, y=P, z=S) -> working axis (S=0, P=1, L=2)
    order = [None, None, None]
    flips = []
    for a in range(3):
        image_axis = 2 - a
        w = world_axis[image_axis]
        order[target[w]] = a
        if direction[w, image_axis] < 0:
            flips.append(target[w])
    work = np.transpose(small, order)
    for axis in flips:
        work = np.flip(work, axis)
    work = np.ascontiguousarray(work, dtype=np.float32)
    work_spacing = tuple(array_spacing[a] * factors[a] for a in order)
    inverse = np.argsort(order)

    def on_array_axes(mask):  # the working array in the image array's axes, one voxel per block
        m = mask
        for axis in flips:
            m = np.flip(m, axis)
        return np.transpose(m, inverse)

    def to_image(mask, box=None):
        """``mask`` on the image's grid, or only on its ``box`` (slices of the image's array)."""
        box = box or tuple(slice(0, n) for n in shape)
        # the blocks that cover the box, each repeated over the image voxels it holds
        cover = tuple(
            slice((b.start + p) // f, (b.stop - 1 + p) // f + 1) for b, f, p in zip(box, factors, lead)
        )
        m = on_array_axes(mask)[cover]
        for a, f in enumerate(factors):
            if f > 1:
                m = np.repeat(m, f, axis=a)
        first = [b.start + p - c.start * f for b, c, f, p in zip(box, cover, factors, lead)]
        return np.ascontiguousarray(m[tuple(slice(i, i + b.stop - b.start) for i, b in zip(first, box))])

    def image_box(mask, pad=0):
        blocks = _bbox(on_array_axes(mask))
        if blocks is None:
            return None
        return tuple(
            slice(max(0, b.start * f - p - pad), min(n, b.stop * f - p + pad))
            for b, f, p, n in zip(blocks, factors, lead, shape)
        )

    return _Frame(work, work_spacing, to_image, factors, image_box)


def _block_mean(values, factors, lead=(0, 0, 0)):
    """The mean (float32) of each block of ``factors`` voxels, after ``lead`` voxels of padding
    before the first (the blocks' start on the patient's lattice); partial blocks are padded
    with their edge. Summed from strided views: no reduction over a reshaped copy."""
    if all(f == 1 for f in factors):
        return values
    if _exact_sums(values.dtype, factors):
        return _integer_block_sum(values, factors, lead).astype(np.float32) / np.float32(np.prod(factors))
    pad = [(p, (-(n + p)) % f) for n, f, p in zip(values.shape, factors, lead)]
    padded = np.pad(values, pad, mode="edge") if any(a or b for a, b in pad) else values
    counts = [n // f for n, f in zip(padded.shape, factors)]
    fz, fy, fx = factors
    total = None
    for i in range(fz):
        for j in range(fy):
            for k in range(fx):
                part = padded[i::fz, j::fy, k::fx][: counts[0], : counts[1], : counts[2]]
                total = part.astype(np.float32) if total is None else total + part
    return total / np.float32(fz * fy * fx)


def _exact_sums(dtype, factors=(1, 1, 1)):
    """Whether values of ``dtype`` sum exactly in float32 over blocks of ``factors`` voxels, in any
    order: integers of 16 bits or less, up to 256 of them (the sum stays below 2**24)."""
    return dtype.kind in "iu" and dtype.itemsize <= 2 and int(np.prod(factors)) <= 256


def _working_values(values):
    """The values as :func:`_working_frame` takes them: integers of 16 bits or less as they are
    (their block means are the same from any order of summing), anything else as float32."""
    return values if _exact_sums(values.dtype) else np.asarray(values, dtype=np.float32)


def _integer_block_sum(values, factors, lead):
    """The int32 sums of :func:`_block_mean`'s blocks of small integers, one axis at a time: the
    rows and slices of a block are added whole, then its columns (exact, so the order is free)."""
    total = values
    for axis, (f, p) in enumerate(zip(factors, lead)):
        if f == 1:
            continue
        pad = [(0, 0)] * values.ndim
        pad[axis] = (p, (-(total.shape[axis] + p)) % f)
        padded = np.pad(total, pad, mode="edge") if any(pad[axis]) else total
        parts = [padded[(slice(None),) * axis + (slice(i, None, f),)] for i in range(f)]
        total = parts[0].astype(np.int32)
        for part in parts[1:]:
            total += part
    return total


def _resampled_frame(values, spacing, direction, work_mm):
    """An oblique image resampled (linearly) onto an LPS-aligned grid covering it."""
    nz, ny, nx = values.shape
    scale = np.diag(spacing)  # image index (x, y, z) -> mm along the image's axes
    to_world = direction @ scale  # index (x, y, z) -> world offset from the origin
    corners = np.array(list(np.ndindex(2, 2, 2)), float) * (np.array([nx, ny, nz]) - 1)
    world = corners @ to_world.T
    lo, hi = world.min(0), world.max(0)
    step = max(work_mm, min(spacing))
    shape_xyz = np.maximum(1, np.floor((hi - lo) / step).astype(int) + 1)
    # working voxel (S, P, L) index -> world (x, y, z) = lo + step * (L, P, S)
    # image index (x, y, z) = inv(to_world) @ (world - 0); array index (z, y, x)
    inv = np.linalg.inv(to_world)
    swap = np.array([[0, 0, 1], [0, 1, 0], [1, 0, 0]], float)  # (a, b, c) <-> (c, b, a)
    matrix = swap @ inv @ (step * swap)  # working (S, P, L) -> array (z, y, x)
    offset = swap @ inv @ lo
    work = ndimage.affine_transform(
        np.asarray(values, dtype=np.float32),
        matrix,
        offset=offset,
        output_shape=tuple(shape_xyz[::-1]),
        order=1,
        cval=-1024.0,
        output=np.float32,
    )
    back = np.linalg.inv(matrix)

    def to_image(mask, box=None):  # linear, then half-way: the mask's surface moves by less than a voxel
        moved = ndimage.affine_transform(
            mask.astype(np.float32), back, offset=-back @ offset, output_shape=values.shape, order=1, cval=0.0
        )
        return moved >= 0.5 if box is None else moved[box] >= 0.5

    return _Frame(work, (step, step, step), to_image, None)


def _refine(values, frame, mask, outside, marrow, cut=None, image_spacing=None):
    """The working mask on the image's grid, redone at full resolution.

    Bone at FINE_BONE_HU within one working voxel of the coarse mask (the blurred rim of dense
    bone left out), closed and filled slice by slice (cancellous bone inside its cortex), the
    canal's lumen and the vessels left out. Where the cortex does not close at full resolution (a soft kernel,
    an image interpolated from a coarser one) that keeps less than 55% of the coarse mask; then
    the coarse mask is kept where the image reaches SOFT_BONE_HU, with the fine bone added.
    ``cut`` (the ribs' heads and necks the column's first flood held) is measured with the
    mask, so that whether the cortex closes is judged on the same bone with or without it, and
    is left out after, with the voxels around it that the mask does not hold. ``image_spacing``
    (mm, the values' (z, y, x)) sizes the boundary's peel in mm (see :func:`_half_maximum`).
    """
    cut = np.zeros(mask.shape, bool) if cut is None else cut
    out = np.zeros(values.shape, bool)
    grown = _cross_dilate(mask | cut)
    box = frame.box_on_image(grown, pad=1)
    if box is None:
        return out
    v, r = np.asarray(values[box], dtype=np.float32), frame.to_image(grown, box)
    canal = frame.to_image(outside, box)
    coarse = frame.to_image(mask | cut, box)
    fine = _fine_bone(v, r, FINE_BONE_HU) & ~canal
    if np.count_nonzero(fine) < 0.55 * np.count_nonzero(coarse):
        fine = (_fine_bone(v, r, SOFT_BONE_HU) | (coarse & (v >= SOFT_BONE_HU))) & ~canal
    fine |= frame.to_image(marrow, box) & ~canal  # fat, not bone, at any resolution
    # the coarse mask's interior is cancellous bone enclosed by cortex on the working grid: it
    # stays, whatever its HU (osteoporotic marrow reads 0-100 HU; a thin cortex need not close
    # at full resolution); only the boundary is redone
    fine |= frame.to_image(_cross_erode(mask, _working_axes(frame.spacing)), box) & ~canal
    fine = _half_maximum(v, fine, image_spacing)
    if cut.any():
        fine &= ~frame.to_image(_cross_dilate(cut) & ~mask, box)
    out[box] = fine
    return out


THICK_SLICE_MM = 3.75
"""Slices thicker than this (a 4-5 mm scan's; the working grid keeps them as they are) each
average the bone with what lies above and below them over a third of a lumbar body's height: the
mask's ends along them are judged against the bone in the next slice inwards
(:func:`_thick_slice_ends`), not peeled as a blurred surface, nor eroded."""


def _working_axes(spacing):
    """The axes of a grid of ``spacing`` (mm per array axis) spaced at most THICK_SLICE_MM: the
    arms of its 6-neighbourhood (:func:`spinevtk.segment.morphology._cross_erode`)."""
    return tuple(axis for axis, step in enumerate(spacing) if step <= THICK_SLICE_MM)


SOFT_LEVEL_HU = 40.0
"""Soft tissue beside the bone (muscle, fat and fluid mixed), for the half-maximum boundary."""


COARSE_SURFACE_FRACTION = 0.1
"""Where the working grid is the image's own (an image of about 3 mm, nothing finer to redo the
boundary on), a voxel on the mask's surface stays where its HU reach this fraction of the way from
SOFT_LEVEL_HU to the densest bone within 2 voxels (:func:`_half_maximum`): within 6 mm that bone
is the cortex of a wall or an endplate, far brighter than the thin shell a 3 mm voxel of the body's
surface averages, so its half maximum cuts bone; a voxel under a tenth of it is the blur of the
cortex into a disc, the canal or muscle (an endplate's voxel beside a disc reads 130-180 HU)."""


def _coarse_surface(work, mask, marrow):
    """The working mask's surface at COARSE_SURFACE_FRACTION (the sacrum's fatty marrow, ``marrow``,
    is fat at any resolution and stays)."""
    return _half_maximum(work, mask, fraction=COARSE_SURFACE_FRACTION) | (mask & marrow)


def _half_maximum(v, mask, spacing=None, layers=1, fraction=0.35):
    """The mask's surface moved to the bone's half maximum: a voxel on its boundary stays only
    where its HU reach ``fraction`` of the way (0.35: about halfway, past the partial-volume
    ramp's foot) from SOFT_LEVEL_HU to the densest bone within PEAK_REACH_MM (the cortex nearby;
    one voxel each way when ``spacing``, the array's (z, y, x) in mm, is not given); peeled
    ``layers`` times. A blurred cortex of 1000 HU spreads bone values over a voxel or two of soft
    tissue, which any fixed floor takes for bone. Along an axis spaced more than THICK_SLICE_MM
    (4-5 mm slices) the mask's ends are judged by :func:`_thick_slice_ends` instead (``spacing``
    given)."""
    if spacing is None:
        size, axes = (3, 3, 3), (0, 1, 2)
    else:
        size = tuple(2 * int(np.floor(PEAK_REACH_MM / s + 0.5)) + 1 for s in spacing)
        axes = _working_axes(spacing)
    peak = ndimage.grey_dilation(np.where(mask, v, np.float32(-1024.0)), size=size)
    level = SOFT_LEVEL_HU + fraction * (peak - SOFT_LEVEL_HU)
    for _ in range(layers):
        boundary = mask & ~_cross_erode(mask, axes, border_value=1)
        drop = boundary & (v < level)
        if spacing is not None:
            drop |= _thick_slice_ends(v, mask, spacing)
        mask = mask & ~drop
    return mask


PEAK_REACH_MM = 1.0
"""The cortex a boundary voxel's half maximum is measured against lies within this, rounded to
whole voxels: the next voxel each way along axes spaced up to 2 mm (0.75 and 1.5 mm alike: the
blur of a cortex), none along 3-5 mm slices, whose next slice's centre lies beyond a cortex's blur
(its bone is another endplate)."""

THICK_END_FRACTION = 0.25
"""A thick slice at the mask's top or bottom holds bone at its centre where its HU reach this
fraction of the way from SOFT_LEVEL_HU to the HU of the next slice inwards: the end slice
averages the endplate's cortex (denser than the cancellous bone inwards) with the disc or soft
tissue beyond it, so a quarter of the contrast already marks bone at its centre; a process's tip
that the slice only grazes stays below it."""


def _thick_slice_ends(v, mask, spacing):
    """The mask's end voxels along each axis spaced more than THICK_SLICE_MM (out of the mask on
    one side, in it on the other) whose HU stay below THICK_END_FRACTION of the contrast of the
    next voxel inwards."""
    drop = np.zeros(mask.shape, bool)
    for axis, step in enumerate(spacing):
        if step <= THICK_SLICE_MM or mask.shape[axis] < 3:
            continue
        m, x, out = (np.moveaxis(a, axis, 0) for a in (mask, v, drop))
        # (the neighbour beyond, the neighbour inwards) below and above each inner voxel
        for beyond, inward in ((slice(None, -2), slice(2, None)), (slice(2, None), slice(None, -2))):
            end = m[1:-1] & ~m[beyond] & m[inward]
            level = SOFT_LEVEL_HU + THICK_END_FRACTION * (x[inward] - SOFT_LEVEL_HU)
            out[1:-1] |= end & (x[1:-1] < level)
    return drop


def _fine_bone(v, region, floor):
    """Bone at ``floor`` HU in ``region``, its dense rim trimmed, closed and filled per slice."""
    low = (v >= floor) & region
    if np.count_nonzero(low) > 1 and np.ptp(v[low]) > 0:
        dense = threshold_otsu(v[low])
    else:
        dense = floor
    # the blurred rim of dense bone crosses the floor outside the bone: below the dense level a
    # voxel must have its in-plane neighbours at the floor too (as the bone method does)
    bone = (low & (v >= dense)) | _cross_erode(low, axes=(1, 2))
    square, pad = np.ones((1, 3, 3), bool), (0, 1, 1)
    bone = _unpad(_erode(_dilate(np.pad(bone, [(p, p) for p in pad]), square), square), pad)
    return _fill_planes(bone, 0) & region
