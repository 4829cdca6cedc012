"""``method="spine"``: the vertebral column of a real CT, found from its spinal canal.

The column is the one bone structure that encloses a low-density channel, the spinal canal, along
the whole length of the trunk. The method finds that channel first and builds the column around
it, on a working grid of about 3 mm aligned with the patient's axes (LPS):

1. *Working frame.* The image is brought to (superior, posterior, left) axes: transposed and
   flipped when its direction matrix is within 10 degrees of the patient axes, resampled
   otherwise; block-averaged to about 3 mm (noise and metal streaks average out).
2. *Canal score* per voxel of each axial slice: soft tissue (-200..110 HU) enclosed by bone
   (200 HU) on most of 8 rays of 25 mm, left-right symmetric (the ray lengths mirrored about
   the sagittal plane agree), with the vertebral body's bone in front.
3. *Tracking.* The canal is the path through the slices that maximises the summed score under a
   stiff penalty on sideways and a mild one on forward-backward moves, with a weak prior for the
   body's left-right midline (dynamic programming over every position of every slice). Where the
   score along the path stays high is where the column is; the longest such run is kept and
   continued below (sacrum, coccyx) and above along the midline bone.
4. *Bone of the column.* Bone (130 HU, closed) is split between the column and the other bones
   (ilium, ribs, femurs, sternum) by a watershed on the smoothed HU from markers: bone near the
   canal for the column, bone far outside the column's corridor for the rest, so the split
   falls in the dark joint lines (sacroiliac, costovertebral).
5. *Cancellous bone.* Holes are filled in axial, coronal and sagittal planes (the canal's lumen
   spared), and the partial-volume rim below 60 HU is trimmed.
6. *Full resolution.* When the working grid is coarser than the image, the mask is carried back
   to the image's grid and its boundary redone there (bone at 150 HU within one working voxel of
   the coarse surface, holes filled slice by slice).

No column (a head CT, a phantom without one): the canal is not found along enough of the scan,
the mask is empty and a warning says so. The result's ``confidence`` says how sure the method
is: the canal's tracked length in mm, the fraction of the slices where the column was found, and
the mean canal score along it.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from skimage.filters import threshold_otsu
from skimage.segmentation import watershed

from ._input import _Volume, _warn
from .result import Threshold

WORK_MM = 3.0
"""Spacing (mm) of the working grid: finer images are block-averaged to about this."""

RAY_BONE_HU = 200.0
"""A ray from a canal candidate stops at the first voxel at or above this (cortical bone)."""

SOFT_HU = (-200.0, 110.0)
"""HU range of the canal's content (fat, CSF, cord) on the working grid."""

BONE_HU = 130.0
"""Bone of the column on the working grid (cancellous and cortical, partial volume included)."""

RIM_HU = 60.0
"""Boundary voxels of the working mask below this (smoothed) are partial volume and dropped."""

DISC_HU = (50.0, 125.0)
"""Intervertebral discs: voxels in this range that only coronal or sagittal filling would add
(between two endplates) are left out; cancellous bone enclosed in an axial slice is kept."""

VESSEL_HU = (150.0, 600.0)
"""Blood with contrast: homogeneous regions in this range are vessels, not cancellous bone."""

METAL_HU = 1200.0
"""Metal (a stent, wires) beside a vessel belongs to the vessel."""

FINE_BONE_HU = 150.0
"""Bone at full resolution, where partial volume is smaller."""

SOFT_BONE_HU = 100.0
"""Bone at full resolution when the cortex does not close at FINE_BONE_HU (see ``_refine``)."""

_RAY_MM = 25.0  # how far a ray looks for bone: a canal is 12-25 mm wide
_ALIGNED_COS = np.cos(np.radians(10.0))  # direction matrices closer than this to the axes are not resampled
_SCORE_FOUND = 0.08  # smoothed canal score along the path above which the column is present
_MIN_RUN_MM = 30.0  # a canal shorter than this (and than 60% of the scan) is not taken for a column
_MIN_MEAN_SCORE = 0.15  # nor one whose mean canal score is below this
_CLOSED_RING = 0.85  # fraction of the rays meeting bone where the canal is closed all round


@dataclass(frozen=True)
class _Frame:
    """The working grid: the image's values in (S, P, L) axes at about WORK_MM."""

    values: np.ndarray  # float32 (nz, ny, nx) with axes superior, posterior, left
    spacing: tuple  # (sz, sy, sx) in mm of the working axes
    to_image: object  # function: bool array on the working grid -> bool array on the image's grid
    factors: tuple | None  # block factors (z, y, x) of the image when aligned, else None


@dataclass(frozen=True)
class Steps:
    """Which steps of the method run (all by default); the benchmark switches them off one at a
    time to show what each is worth."""

    symmetry: bool = True  # the canal score's left-right mirror term
    body_prior: bool = True  # the canal near the body's midline, in its back half, and unpaired
    follow_bone: bool = True  # the column continued along the midline bone past the canal's ends
    vessels: bool = True  # contrast-filled vessels (and stents in them) kept out of the bone
    split_joints: bool = True  # the watershed between the column and the other bones
    fill_across: bool = True  # cancellous bone filled in coronal and sagittal planes too
    sacral_fill: bool = True  # the sacrum's fatty marrow between the sacroiliac joints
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
        values = np.asarray(vol.values, dtype=np.float32)
        if inside is not None:
            values = np.where(inside, values, np.float32(-1024.0))
        frame = _working_frame(values, vol.spacing, vol.direction)
        work = frame.values
        spacing = frame.spacing
        sz, sy, sx = spacing
    with timer.step("canal"):
        score, enclosed = _canal_score(work, sx, symmetry=steps.symmetry)
        if steps.body_prior:
            prior, mid = _body_prior(work, sx)
            prior = prior * _unpaired(score, mid, sx)
        else:
            prior = 1.0
        path = _track(score * prior, spacing)
        on_path = (np.arange(work.shape[0]), path[:, 0], path[:, 1])
        run = _column_run(score[on_path], enclosed[on_path], sz)
        along = score[on_path]
    if run is None:
        confidence = {"found": False, "canal_length_mm": 0.0, "slices_fraction": 0.0, "canal_score": 0.0}
        return None, confidence, ["no spinal canal was found along the scan (no vertebral column in the "
                                  "field of view?); the mask is empty"]
    z0, z1 = run
    with timer.step("column"):
        centres = {z: (int(path[z, 0]), int(path[z, 1])) for z in range(z0, z1 + 1)}
        if steps.follow_bone:
            centres.update(_follow_midline_bone(work, path, z0, z1, spacing))
        centres = _without_gaps(centres)
        beside_ilia = _beside_ilia(work >= BONE_HU, centres, spacing)
        mask, outside, marrow = _column_bone(work, centres, (z0, z1), spacing, steps, beside_ilia)
    confidence = {"found": True, "canal_length_mm": float((z1 - z0 + 1) * sz),
                  "slices_fraction": float(np.count_nonzero(mask.any(axis=(1, 2))) / work.shape[0]),
                  "canal_score": float(along[z0:z1 + 1].mean())}
    with timer.step("refine"):
        if not steps.refine or (frame.factors is not None and all(f == 1 for f in frame.factors)):
            full = frame.to_image(mask)
        else:
            full = _refine(values, frame, mask, outside, marrow)
        if inside is not None:
            full &= inside
    return full, confidence, []


def _spine(values, inside, vol, offset, opts, timer, log):
    """The method as :func:`~spinevtk.segment.segment_spine` calls it (see :mod:`.api`)."""
    region = _Volume(values, vol.spacing, vol.origin, vol.direction)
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
    return {"working_mm": WORK_MM, "ray_bone_hu": RAY_BONE_HU, "canal_hu": SOFT_HU, "bone_hu": BONE_HU,
            "rim_hu": RIM_HU, "disc_hu": DISC_HU, "fine_bone_hu": FINE_BONE_HU,
            "soft_bone_hu": SOFT_BONE_HU}


class _NoTimer:
    @contextmanager
    def step(self, name):
        yield


# --------------------------------------------------------------------------------------------
# The working frame
# --------------------------------------------------------------------------------------------
def _working_frame(values, spacing, direction):
    """Values on an (S, P, L) grid of about WORK_MM, and the way back to the image's grid."""
    direction = np.asarray(direction, float)
    world_axis = np.argmax(np.abs(direction), axis=0)  # for array axes (x, y, z): world axis 0/1/2
    cosines = np.abs(direction[world_axis, np.arange(3)])
    if sorted(world_axis.tolist()) == [0, 1, 2] and cosines.min() >= _ALIGNED_COS:
        return _aligned_frame(values, spacing, direction, world_axis)
    return _resampled_frame(values, spacing, direction)


def _aligned_frame(values, spacing, direction, world_axis):
    sx, sy, sz = spacing
    array_spacing = (sz, sy, sx)  # of the array axes (z, y, x)
    factors = tuple(max(1, int(round(WORK_MM / s))) if s < WORK_MM / 1.5 else 1 for s in array_spacing)
    small = _block_mean(values, factors)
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

    def to_image(mask):
        m = mask
        for axis in flips:
            m = np.flip(m, axis)
        m = np.transpose(m, inverse)
        for a, f in enumerate(factors):
            if f > 1:
                m = np.repeat(m, f, axis=a)
        return np.ascontiguousarray(m[tuple(slice(0, n) for n in values.shape)])

    return _Frame(work, work_spacing, to_image, factors)


def _block_mean(values, factors):
    """The mean of each block of ``factors`` voxels (the last blocks padded with their edge)."""
    if all(f == 1 for f in factors):
        return values
    pad = [(0, (-n) % f) for n, f in zip(values.shape, factors)]
    padded = np.pad(values, pad, mode="edge") if any(p for _, p in pad) else values
    shape = []
    for n, f in zip(padded.shape, factors):
        shape += [n // f, f]
    return padded.reshape(shape).mean(axis=(1, 3, 5), dtype=np.float32)


def _resampled_frame(values, spacing, direction):
    """An oblique image resampled (linearly) onto an LPS-aligned grid covering it."""
    nz, ny, nx = values.shape
    scale = np.diag(spacing)  # image index (x, y, z) -> mm along the image's axes
    to_world = direction @ scale  # index (x, y, z) -> world offset from the origin
    corners = np.array(list(np.ndindex(2, 2, 2)), float) * (np.array([nx, ny, nz]) - 1)
    world = corners @ to_world.T
    lo, hi = world.min(0), world.max(0)
    step = max(WORK_MM, min(spacing))
    shape_xyz = np.maximum(1, np.floor((hi - lo) / step).astype(int) + 1)
    # working voxel (S, P, L) index -> world (x, y, z) = lo + step * (L, P, S)
    # image index (x, y, z) = inv(to_world) @ (world - 0); array index (z, y, x)
    inv = np.linalg.inv(to_world)
    swap = np.array([[0, 0, 1], [0, 1, 0], [1, 0, 0]], float)  # (a, b, c) <-> (c, b, a)
    matrix = swap @ inv @ (step * swap)  # working (S, P, L) -> array (z, y, x)
    offset = swap @ inv @ lo
    work = ndimage.affine_transform(values, matrix, offset=offset,
                                    output_shape=tuple(shape_xyz[::-1]), order=1, cval=-1024.0,
                                    output=np.float32)
    back = np.linalg.inv(matrix)

    def to_image(mask):  # linear, then half-way: the mask's surface moves by less than a voxel
        moved = ndimage.affine_transform(mask.astype(np.float32), back, offset=-back @ offset,
                                         output_shape=values.shape, order=1, cval=0.0)
        return moved >= 0.5

    return _Frame(work, (step, step, step), to_image, None)


# --------------------------------------------------------------------------------------------
# The canal
# --------------------------------------------------------------------------------------------
_NRAYS = 16
_ANGLES = 2 * np.pi * np.arange(_NRAYS) / _NRAYS  # 0 = towards the left (+x), pi / 2 = posterior (+y)
# ray i mirrored about a plane turned by k * 11.25 degrees from the sagittal one: the patient may
# lie rolled by up to about 25 degrees on the table
_MIRRORS = [[(_NRAYS // 2 + 2 * k - i) % _NRAYS for i in range(_NRAYS)] for k in (-2, -1, 0, 1, 2)]


def _ray_lengths(bone, step_mm, reach_mm):
    """(16, nz, ny, nx) distance (mm) to the first bone voxel along each in-plane direction,
    ``1.5 * reach_mm`` where there is none within ``reach_mm``."""
    far = np.float32(1.5 * reach_mm)
    out = np.full((_NRAYS,) + bone.shape, far, np.float32)
    steps = int(np.ceil(reach_mm / step_mm))
    for i, angle in enumerate(_ANGLES):
        hit = np.zeros(bone.shape, bool)
        seen = set()
        for k in range(1, steps + 1):
            dy, dx = int(round(k * np.sin(angle))), int(round(k * np.cos(angle)))
            if (dy, dx) in seen:
                continue
            seen.add((dy, dx))
            moved = _shift(bone, dy, dx)
            new = moved & ~hit
            out[i][new] = k * step_mm
            hit |= moved
    return out


def _shift(a, dy, dx, fill=0):
    """``out[..., y, x] = a[..., y + dy, x + dx]`` (``fill`` outside)."""
    out = np.full_like(a, fill)
    ny, nx = a.shape[-2:]
    if abs(dy) >= ny or abs(dx) >= nx:
        return out
    dst_y, src_y = slice(max(0, -dy), ny - max(0, dy)), slice(max(0, dy), ny - max(0, -dy))
    dst_x, src_x = slice(max(0, -dx), nx - max(0, dx)), slice(max(0, dx), nx - max(0, -dx))
    out[..., dst_y, dst_x] = a[..., src_y, src_x]
    return out


def _canal_score(work, step_mm, symmetry=True):
    """0..1 per voxel: how much it looks like the inside of the spinal canal (see module doc),
    and the fraction of the rays that met bone."""
    bone = work >= RAY_BONE_HU
    rays = _ray_lengths(bone, step_mm, _RAY_MM)
    enclosed = (rays <= _RAY_MM).mean(axis=0, dtype=np.float32)
    half_y, half_x = int(round(20 / step_mm)), int(round(12 / step_mm))
    in_front = ndimage.uniform_filter(bone.astype(np.float32), (1, 2 * half_y + 1, 2 * half_x + 1))
    body = np.clip(_shift(in_front, -int(round(25 / step_mm)), 0) / 0.25, 0, 1)
    soft = (work > SOFT_HU[0]) & (work < SOFT_HU[1])
    score = (soft * enclosed ** 2 * body).astype(np.float32)
    if symmetry:  # only where the rest of the score is not already nil
        where = np.nonzero(score)
        lengths = rays[(slice(None),) + where]  # (16, candidates)
        mismatch = np.min([np.abs(lengths - lengths[m]).mean(axis=0) for m in _MIRRORS], axis=0)
        score[where] *= np.exp(-mismatch / 6.0)
    return score, enclosed


def _body_prior(work, step_mm):
    """(nz, ny, nx) weight of where in the body a spinal canal can be.

    Left-right: near the body's midline (scoliosis moves the canal by centimetres, so the weight
    is wide: a Gaussian of sigma 12% of the body's width, at least 30 mm). Front-back: in the
    back half of the body (0 in front of 45% of its depth, 1 behind 60%), which rules out the
    pubic symphysis and the sternum, midline structures enclosed by bone too. The body is the
    largest component above -400 HU once thin links (a CT table's pad) are opened.
    """
    nz, ny, nx = work.shape
    body = ndimage.binary_opening(work > -400.0, ndimage.generate_binary_structure(3, 1))
    labels, count = ndimage.label(body)
    if count > 1:
        sizes = np.bincount(labels.ravel())
        sizes[0] = 0
        body = labels == np.argmax(sizes)
    counts = body.sum(axis=1).astype(np.float64)  # (nz, nx)
    total = counts.sum(axis=1)
    xs = np.arange(nx)
    with np.errstate(invalid="ignore", divide="ignore"):
        mid = np.where(total > 0, (counts * xs).sum(axis=1) / total, (nx - 1) / 2)
    width = (counts > 0).sum(axis=1) * step_mm
    sigma = np.maximum(0.12 * width, 30.0)
    lateral = np.exp(-0.5 * (((xs[None, :] - mid[:, None]) * step_mm) / sigma[:, None]) ** 2)
    any_y = body.any(axis=1)  # (nz, nx)
    front = np.where(any_y, np.argmax(body, axis=1), 0)
    back = np.where(any_y, ny - 1 - np.argmax(body[:, ::-1, :], axis=1), ny - 1)
    depth = np.maximum(back - front, 1).astype(np.float32)
    rel = (np.arange(ny)[None, :, None] - front[:, None, :]) / depth[:, None, :]
    behind = np.clip((rel - 0.45) / 0.15, 0.0, 1.0)
    return (lateral[:, None, :] * behind).astype(np.float32), mid


def _unpaired(score, mid, step_mm):
    """(nz, ny, nx) weight against paired structures: a canal candidate more than 15 mm from
    the body's midline whose mirror image across the midline scores as well (a femoral head, an
    iliac wing; its twin may lie 9 mm off the exact mirror image) is one of a pair; the spine has
    no twin. Full weight within 15 mm of the
    midline, none for a perfect twin beyond 30 mm."""
    nz, ny, nx = score.shape
    xs = np.arange(nx)
    twin_x = np.clip(np.rint(2 * mid[:, None] - xs[None, :]).astype(np.intp), 0, nx - 1)  # (nz, nx)
    inside = (2 * mid[:, None] - xs[None, :] >= 0) & (2 * mid[:, None] - xs[None, :] <= nx - 1)
    r = max(1, int(round(9.0 / step_mm)))  # a pair is symmetric to within about 9 mm
    nearby = ndimage.maximum_filter(score, size=(3, 2 * r + 1, 2 * r + 1))
    twin = np.take_along_axis(nearby, np.broadcast_to(twin_x[:, None, :], score.shape), axis=2)
    twin = np.where(inside[:, None, :], twin, 0.0)
    paired = np.minimum(twin, score) / np.maximum(score, 1e-6)
    off = np.clip((np.abs(xs[None, :] - mid[:, None]) * step_mm - 15.0) / 15.0, 0.0, 1.0)
    return (1.0 - paired * off[:, None, :]).astype(np.float32)


def _track(score, spacing):
    """(nz, 2) row and column of the canal in every slice: the path of maximum summed score."""
    sz, sy, sx = spacing
    nz, ny, nx = score.shape
    reach_y = int(np.floor((1.0 * sz + 1.5) / sy))  # the sacrum's curve: up to 45 degrees and more
    reach_x = int(np.floor((0.6 * sz + 1.5) / sx))  # scoliosis: up to about 30 degrees
    offsets = [(oy, ox) for oy in range(-reach_y, reach_y + 1) for ox in range(-reach_x, reach_x + 1)]
    cost = np.array([0.03 * (oy * sy / sz) ** 2 + 0.3 * (ox * sx / sz) ** 2 for oy, ox in offsets],
                    np.float32)
    value = score[0].copy()
    choice = np.zeros((nz, ny, nx), np.int16)
    for z in range(1, nz):
        best = np.full((ny, nx), -np.inf, np.float32)
        pick = np.zeros((ny, nx), np.int16)
        for j, (oy, ox) in enumerate(offsets):
            candidate = _shift(value, oy, ox, fill=-np.inf) - cost[j]
            better = candidate > best
            best[better] = candidate[better]
            pick[better] = j
        value = score[z] + best
        choice[z] = pick
    y, x = np.unravel_index(int(np.argmax(value)), value.shape)
    path = np.zeros((nz, 2), np.intp)
    for z in range(nz - 1, -1, -1):
        path[z] = (y, x)
        if z:
            oy, ox = offsets[choice[z, y, x]]
            y, x = y + oy, x + ox
    return path


def _column_run(along, enclosed, sz):
    """(first, last) slice of the longest stretch where the canal is present, or None.

    A stretch counts when it is long enough (30 mm, about a vertebra and a disc, or 60% of a
    shorter scan), its mean canal
    score reaches 0.15, and in at least a tenth of its slices (one at least) the canal is closed
    all round (85% of the rays meet bone): a real canal is, at each vertebra's pedicles and
    laminae, while a point beside one round bone (a femur, a rod in a phantom) never is.
    """
    window = max(3, int(round(27.0 / sz)) | 1)
    present = ndimage.uniform_filter1d(along.astype(np.float64), window, mode="nearest") > _SCORE_FOUND
    gap = int(20.0 / sz)
    runs, start, last = [], None, None
    for z in np.flatnonzero(present):
        if start is None or z - last > gap + 1:
            if start is not None:
                runs.append((start, last))
            start = z
        last = z
    if start is None:
        return None
    runs.append((start, last))
    z0, z1 = max(runs, key=lambda r: r[1] - r[0])
    length = (z1 - z0 + 1) * sz
    if length < min(_MIN_RUN_MM, 0.6 * along.size * sz) or along[z0:z1 + 1].mean() < _MIN_MEAN_SCORE:
        return None
    closed = np.count_nonzero(enclosed[z0:z1 + 1] >= _CLOSED_RING)
    if closed < max(1, 0.1 * (z1 - z0 + 1)):
        return None
    return int(z0), int(z1)


def _follow_midline_bone(work, path, z0, z1, spacing):
    """Centres below and above the canal's run, following the bone on the midline (the sacrum
    and coccyx below the sacral canal's end), until no bone is near for more than 9 mm."""
    sz, sy, sx = spacing
    bone = work >= BONE_HU
    reach = int(np.ceil((1.2 * sz + 3.0) / sy))
    half = max(1, int(round(6.0 / sx)))
    centres = {}
    for zs, (cy, cx) in ((range(z0 - 1, -1, -1), path[z0]), (range(z1 + 1, work.shape[0]), path[z1])):
        cy, cx, missed = int(cy), int(cx), 0
        for z in zs:
            lo = max(0, cy - reach)
            column = bone[z, lo:cy + reach + 1, max(0, cx - half):cx + half + 1].any(axis=1)
            rows = np.flatnonzero(column) + lo
            if rows.size == 0:
                missed += 1
                if missed * sz > 9.0:
                    break
                continue
            missed = 0
            cy = int(rows[np.argmin(np.abs(rows - cy))])
            centres[z] = (cy, cx)
    return centres


def _without_gaps(centres):
    """Centres for every slice between the first and the last, linear across the missing ones."""
    zs = np.array(sorted(centres))
    rows = np.array([centres[z][0] for z in zs], float)
    cols = np.array([centres[z][1] for z in zs], float)
    every = np.arange(zs[0], zs[-1] + 1)
    return {int(z): (int(round(y)), int(round(x)))
            for z, y, x in zip(every, np.interp(every, zs, rows), np.interp(every, zs, cols))}


# --------------------------------------------------------------------------------------------
# The column's bone
# --------------------------------------------------------------------------------------------
def _boxes(shape, centres, spacing, half_width_mm, front_mm, back_mm):
    sz, sy, sx = spacing
    out = np.zeros(shape, bool)
    w, a, p = int(half_width_mm / sx), int(front_mm / sy), int(back_mm / sy)
    for z, (cy, cx) in centres.items():
        out[z, max(0, cy - a):cy + p + 1, max(0, cx - w):cx + w + 1] = True
    return out


def _fill_planes(mask, axis):
    """Holes filled in every plane normal to ``axis`` (as scipy's binary_fill_holes in 2-D),
    with one labelling of the background: its components that touch a plane's border are
    outside."""
    moved = np.moveaxis(mask, axis, 0)
    if not moved.any():
        return mask.copy()
    in_plane = np.zeros((3, 3, 3), bool)
    in_plane[1] = ndimage.generate_binary_structure(2, 1)
    labels, count = ndimage.label(~moved, in_plane)
    border = np.zeros(count + 1, bool)
    for edge in (labels[:, 0, :], labels[:, -1, :], labels[:, :, 0], labels[:, :, -1]):
        border[edge] = True
    border[0] = True  # the mask itself
    return np.moveaxis(moved | ~border[labels], 0, axis)


def _lumen(work, centres, run, spacing):
    """The canal's content: soft voxels within 14 mm of the path, connected to it in its slice
    through more than a one-voxel neck (an opening by reconstruction), so that the canal does not
    leak through the basivertebral foramen into the fatty marrow of the vertebral body."""
    sz, sy, sx = spacing
    nz, ny, nx = work.shape
    lumen = np.zeros(work.shape, bool)
    yy, xx = np.mgrid[:ny, :nx]
    cross = ndimage.generate_binary_structure(2, 1)
    for z, (cy, cx) in centres.items():
        if not run[0] <= z <= run[1]:
            continue
        near = ((yy - cy) * sy) ** 2 + ((xx - cx) * sx) ** 2 <= 14.0 ** 2
        soft = (work[z] < RIM_HU) & near
        core = ndimage.binary_erosion(soft, cross)
        labels, count = ndimage.label(core)
        if count == 0:
            continue
        window = labels[max(0, cy - 1):cy + 2, max(0, cx - 1):cx + 2]
        hit = window[window > 0]
        if hit.size == 0:
            continue
        seed = labels == np.bincount(hit).argmax()
        lumen[z] = ndimage.binary_dilation(seed, cross) & soft
    return lumen


def _column_bone(work, centres, run, spacing, steps, beside_ilia):
    """The column's voxels on the working grid (see the module doc, steps 4 and 5)."""
    smooth = ndimage.gaussian_filter(work, 0.6)
    corridor = _boxes(work.shape, centres, spacing, 65.0, 70.0, 55.0)
    box = _bbox_of(corridor, pad=2)
    sub = tuple(box)
    w, s, c = work[sub], smooth[sub], corridor[sub]
    local = {z - box[0].start: (y - box[1].start, x - box[2].start) for z, (y, x) in centres.items()
             if box[0].start <= z < box[0].stop}
    lrun = (run[0] - box[0].start, run[1] - box[0].start)
    lumen = _lumen(w, local, lrun, spacing)
    vessels = _vessels(w, spacing) if steps.vessels else np.zeros(w.shape, bool)
    bone = (w >= BONE_HU) & ~vessels  # not closed: a one-voxel joint line keeps the ilium and ribs apart
    bone = _fill_planes(bone, 0) & ~lumen & ~vessels
    near = _boxes(w.shape, local, spacing, 35.0, 50.0, 40.0)
    markers = np.zeros(w.shape, np.int32)
    markers[bone & near] = 1
    markers[bone & ~c] = 2
    if steps.split_joints:
        split = watershed(_landscape(s), markers, mask=bone)
        column = split == 1
    else:  # the bone connected to the canal's ring, in the corridor
        labels, _ = ndimage.label(bone & c)
        seeds = np.unique(labels[markers == 1])
        column = np.isin(labels, seeds[seeds > 0])
    disk = np.zeros((1, 5, 5), bool)
    yy, xx = np.mgrid[-2:3, -2:3]
    disk[0] = yy ** 2 + xx ** 2 <= 4
    closed = ndimage.binary_closing(np.pad(column, ((0, 0), (3, 3), (3, 3))), disk)[:, 3:-3, 3:-3]
    across = _fill_planes(column, 1) | _fill_planes(column, 2) if steps.fill_across else column
    disc_like = (s > DISC_HU[0]) & (s < DISC_HU[1])  # enclosed between two endplates: a disc
    filled = _fill_planes(closed, 0) | (across & ~disc_like) | column
    filled &= ~(lumen | vessels)
    if steps.trim_rim:
        rim = filled & ~ndimage.binary_erosion(filled, ndimage.generate_binary_structure(3, 2))
        filled &= ~(rim & (s < RIM_HU))
    marrow = np.zeros(w.shape, bool)
    if steps.sacral_fill and steps.split_joints:
        marrow = _sacral_marrow(column, split == 2, beside_ilia[box[0]], local, spacing) & ~(lumen | vessels)
        filled |= marrow
    out = np.zeros(work.shape, bool)
    out[sub] = filled
    outside = np.zeros(work.shape, bool)  # never bone of the column: the canal and the vessels
    outside[sub] = lumen | vessels
    enclosed = np.zeros(work.shape, bool)
    enclosed[sub] = marrow
    return out, outside, enclosed


def _beside_ilia(bone, centres, spacing):
    """Per slice: whether large bone lies on both sides of the column (over 600 mm2 on each side,
    55-110 mm from the canal, within 50 mm of its front-back level): the iliac bones, or the
    scapulae; ribs are thin. ``_sacral_marrow`` tells the two apart by contact."""
    sz, sy, sx = spacing
    out = np.zeros(bone.shape[0], bool)
    near, far, half = int(55.0 / sx), int(110.0 / sx), int(50.0 / sy)
    for z, (cy, cx) in centres.items():
        rows = bone[z, max(0, cy - half):cy + half + 1]
        left = np.count_nonzero(rows[:, cx + near:cx + far + 1]) * sx * sy
        right = np.count_nonzero(rows[:, max(0, cx - far):max(0, cx - near + 1)]) * sx * sy
        out[z] = min(left, right) > 600.0
    return out


def _sacral_marrow(column, other, beside_ilia, centres, spacing):
    """The fatty marrow of the sacrum: in slices where both iliac bones lie beside the column
    and touch it (other bone within 9 mm of the column on each side: the sacroiliac joints), the
    holes of the column closed over 15 mm. The sacral alae hold marrow near fat (under 60 HU)
    behind thin cortex, open to the outside through the sacral foramina, so neither a threshold
    nor a plain hole filling keeps them."""
    sz, sy, sx = spacing
    nz, ny, nx = column.shape
    reach = _disk(9.0 / sx)
    slices = []
    for z in np.flatnonzero(beside_ilia):
        if z not in centres or not column[z].any():
            continue
        touching = column[z] & ndimage.binary_dilation(other[z], reach[0])
        xs = np.nonzero(touching)[1]
        cx = centres[z][1]
        if np.count_nonzero(xs > cx) >= 3 and np.count_nonzero(xs < cx) >= 3:
            slices.append(z)
    marrow = np.zeros(column.shape, bool)
    if not slices:
        return marrow
    radius = max(1, int(round(15.0 / sx)))
    pad = radius + 1
    part = np.pad(column[slices], ((0, 0), (pad, pad), (pad, pad)))
    closed = ndimage.binary_closing(part, _disk(radius))[:, pad:-pad, pad:-pad]
    marrow[slices] = _fill_planes(closed, 0) & ~other[slices] & ~column[slices]
    return marrow


def _landscape(smooth):
    """Where the watershed's floods meet: dark lines between bright bone (a black top-hat over
    3 voxels, about 9 mm), i.e. the joint spaces, not the dimmest cancellous bone."""
    return ndimage.black_tophat(smooth, size=(3, 3, 3))


def _vessels(work, spacing):
    """Bright blood (contrast) and what is in it, on the working grid.

    Candidates are homogeneous (3 x 3 in-plane standard deviation below 1.5 times the noise, at
    least 25 HU) regions of 150-600 HU, at least 6 mm thick. Cancellous bone can look like that
    in places, but it lies inside a brighter cortex; a vessel, even one flush against a vertebral
    body, is mostly surrounded by darker tissue. So a candidate region (3-D) is a vessel when
    more than half of the voxels 6-12 mm outside it are 100 HU darker than it, and it holds at
    least 0.3 mL. It is then grown out to its wall (up to 6 mm, through voxels within 60 HU of
    its level, or metal: a stent's struts, >= 1200 HU), and its partial-volume ring is added.
    """
    sz, sy, sx = spacing
    plain = work < METAL_HU  # the struts of a stent must not count as texture
    weight = plain.astype(np.float32)
    values = np.where(plain, work, 0.0).astype(np.float32)
    size = (1, 3, 3)
    count = np.maximum(ndimage.uniform_filter(weight, size), 1e-3)
    mean = ndimage.uniform_filter(values, size) / count
    spread = np.sqrt(np.maximum(ndimage.uniform_filter(values * values, size) / count - mean * mean, 0.0))
    soft = (mean > -50.0) & (mean < 100.0)
    noise = float(np.percentile(spread[soft], 25)) if soft.any() else 10.0  # the quiet quarter
    candidate = (mean >= VESSEL_HU[0]) & (mean <= VESSEL_HU[1]) & plain
    candidate &= spread < max(25.0, 1.5 * noise)
    candidate = ndimage.binary_opening(candidate, _disk(3.0 / sx))
    labels, n = ndimage.label(candidate)
    if n == 0:
        return candidate
    cross = ndimage.generate_binary_structure(3, 1)
    near, far = _disk(6.0 / sx), _disk(12.0 / sx)
    inner = ndimage.binary_dilation(candidate, near)  # the vessel's own edge: not homogeneous
    ring = ndimage.binary_dilation(candidate, far) & ~inner & plain
    owner = ndimage.grey_dilation(labels, footprint=far)[ring]
    voxels = np.bincount(labels.ravel(), minlength=n + 1)
    level = np.bincount(labels.ravel(), weights=work.ravel(), minlength=n + 1) / np.maximum(voxels, 1)
    darker = work[ring] < level[owner] - 100.0
    around = np.bincount(owner, minlength=n + 1)
    fraction = np.bincount(owner, weights=darker, minlength=n + 1) / np.maximum(around, 1)
    big = voxels * sz * sy * sx >= 300.0
    keep = (fraction > 0.5) & big
    keep[0] = False
    vessel = keep[labels]
    if not vessel.any():
        return vessel
    # out to the vessel's wall: up to 6 mm into voxels within 60 HU of its level (or metal),
    # then the partial-volume ring; a cortex (brighter) stops it
    similar = (np.abs(work - level[ndimage.grey_dilation(labels * keep[labels], footprint=far)]) < 60.0)
    similar = (similar & (work < 400.0)) | ~plain
    grown = ndimage.binary_dilation(vessel, cross, iterations=max(1, int(round(6.0 / sx))), mask=similar)
    return grown | (ndimage.binary_dilation(grown, cross) & ((work < VESSEL_HU[0]) | ~plain))


def _disk(radius):
    """In-plane disk (1, n, n) of ``radius`` voxels (at least 1)."""
    r = max(1, int(round(radius)))
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    return (yy ** 2 + xx ** 2 <= r * r)[None]


def _bbox_of(mask, pad=0):
    box = []
    for axis in range(mask.ndim):
        hit = np.flatnonzero(mask.any(axis=tuple(a for a in range(mask.ndim) if a != axis)))
        box.append(slice(max(0, int(hit[0]) - pad), min(mask.shape[axis], int(hit[-1]) + 1 + pad)))
    return box


# --------------------------------------------------------------------------------------------
# Back to the image's grid
# --------------------------------------------------------------------------------------------
def _refine(values, frame, mask, outside, marrow):
    """The working mask on the image's grid, redone at full resolution.

    Bone at FINE_BONE_HU within one working voxel of the coarse mask (the blurred rim of dense
    bone left out), closed and filled slice by slice (cancellous bone inside its cortex), the
    canal's lumen and the vessels left out. Where the cortex does not close at full resolution (a soft kernel,
    an image interpolated from a coarser one) that keeps less than 55% of the coarse mask; then
    the coarse mask is kept where the image reaches SOFT_BONE_HU, with the fine bone added.
    """
    region = frame.to_image(ndimage.binary_dilation(mask))
    if not region.any():
        return region
    box = tuple(_bbox_of(region, pad=1))
    v, r = values[box], region[box]
    canal = frame.to_image(outside)[box]
    coarse = frame.to_image(mask)[box]
    fine = _fine_bone(v, r, FINE_BONE_HU) & ~canal
    if np.count_nonzero(fine) < 0.55 * np.count_nonzero(coarse):
        fine = (_fine_bone(v, r, SOFT_BONE_HU) | (coarse & (v >= SOFT_BONE_HU))) & ~canal
    fine |= frame.to_image(marrow)[box] & ~canal  # fat, not bone, at any resolution
    out = np.zeros(values.shape, bool)
    out[box] = fine
    return out


def _fine_bone(v, region, floor):
    """Bone at ``floor`` HU in ``region``, its dense rim trimmed, closed and filled per slice."""
    low = (v >= floor) & region
    if np.count_nonzero(low) > 1 and np.ptp(v[low]) > 0:
        dense = threshold_otsu(v[low])
    else:
        dense = floor
    # the blurred rim of dense bone crosses the floor outside the bone: below the dense level a
    # voxel must have its in-plane neighbours at the floor too (as the bone method does)
    cross = np.zeros((1, 3, 3), bool)
    cross[0, 1, :] = cross[0, :, 1] = True
    bone = (low & (v >= dense)) | ndimage.binary_erosion(low, cross)
    disk = np.ones((1, 3, 3), bool)
    bone = ndimage.binary_closing(np.pad(bone, ((0, 0), (1, 1), (1, 1))), disk)[:, 1:-1, 1:-1]
    return _fill_planes(bone, 0) & region
