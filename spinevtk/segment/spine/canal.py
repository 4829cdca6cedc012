"""The spinal canal: scored in every axial slice of the working grid, tracked through the slices
by dynamic programming, and the stretch where the column is present."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from ..morphology import _cross_dilate, _cross_erode
from .column import BONE_HU

RAY_BONE_HU = 200.0
"""A ray from a canal candidate stops at the first voxel at or above this (cortical bone)."""

SOFT_HU = (-200.0, 110.0)
"""HU range of the canal's content (fat, CSF, cord) on the working grid."""

_RAY_MM = 25.0  # how far a ray looks for bone: a canal is 12-25 mm wide

_SCORE_FOUND = 0.08  # smoothed canal score along the path above which the column is present

_MIN_RUN_MM = 30.0  # a canal shorter than this (and than 60% of the scan) is not taken for a column

_MIN_MEAN_SCORE = 0.15  # nor one whose mean canal score is below this

_CLOSED_RING = 0.85  # fraction of the rays meeting bone where the canal is closed all round

CONTRAST_HU = 250.0
"""Contrast in the canal (CT myelography): the thecal sac at or above this, brighter than bone."""

_CONTRAST_RUN_MM = 30.0  # ...continuous along the canal over this length (bone is broken by discs and gaps)

_CONTRAST_SHARE = 0.4  # ...in this share of the canal's slices at least: the scan is a myelogram


_NRAYS = 16
_ANGLES = 2 * np.pi * np.arange(_NRAYS) / _NRAYS  # 0 = towards the left (+x), pi / 2 = posterior (+y)
# ray i mirrored about a plane turned by k * 11.25 degrees from the sagittal one: the patient may
# lie rolled by up to about 25 degrees on the table
_MIRRORS = [[(_NRAYS // 2 + 2 * k - i) % _NRAYS for i in range(_NRAYS)] for k in (-2, -1, 0, 1, 2)]


def _ray_lengths(bone, step_mm, reach_mm):
    """(16, nz, ny, nx) distance (mm) to the first bone voxel along each in-plane direction,
    ``1.5 * reach_mm`` where there is none within ``reach_mm``."""
    far = np.float32(1.5 * reach_mm)
    out = np.empty((_NRAYS,) + bone.shape, np.float32)
    steps = int(np.ceil(reach_mm / step_mm))
    lengths = np.array([far] + [k * step_mm for k in range(1, steps + 1)], np.float32)  # by step, 0: none
    ny, nx = bone.shape[1:]
    kind = np.min_scalar_type(steps)  # uint8 for every grid the method uses
    is_bone = bone.astype(kind)
    for i, angle in enumerate(_ANGLES):
        first = {}  # (dy, dx) -> the first step that lands there
        for k in range(1, steps + 1):
            first.setdefault((int(round(k * np.sin(angle))), int(round(k * np.cos(angle)))), k)
        # the step of the first bone along the ray: the farthest step first, each nearer one
        # overwriting it where it meets bone (k - step added where bone, in unsigned arithmetic)
        step = np.zeros(bone.shape, kind)
        for (dy, dx), k in sorted(first.items(), key=lambda item: -item[1]):
            if abs(dy) >= ny or abs(dx) >= nx:
                continue
            dst_y, src_y = slice(max(0, -dy), ny - max(0, dy)), slice(max(0, dy), ny - max(0, -dy))
            dst_x, src_x = slice(max(0, -dx), nx - max(0, dx)), slice(max(0, dx), nx - max(0, -dx))
            view = step[:, dst_y, dst_x]
            view += (kind.type(k) - view) * is_bone[:, src_y, src_x]
        np.take(lengths, step, out=out[i])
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
    score = (soft * enclosed**2 * body).astype(np.float32)
    if symmetry:  # only where the rest of the score is not already nil
        where = np.nonzero(score)
        lengths = rays[(slice(None),) + where]  # (16, candidates)
        mismatch = np.min([np.abs(lengths - lengths[m]).mean(axis=0) for m in _MIRRORS], axis=0)
        score[where] *= np.exp(-mismatch / 6.0)
    return score, enclosed


def _body_prior(work, step_mm, ringed=None):
    """(nz, ny, nx) weight of where in the body a spinal canal can be.

    Left-right: near the body's midline (scoliosis moves the canal by centimetres, so the weight
    is wide: a Gaussian of sigma 12% of the body's width, at least 30 mm). Front-back: in the
    back half of the body (0 in front of 45% of its depth, 1 behind 60%), which rules out the
    pubic symphysis and the sternum, midline structures enclosed by bone too. The body is the
    largest component above -400 HU once thin links (a CT table's pad) are opened.

    With ``ringed`` (the canal score where the canal is closed all round by bone, 0 elsewhere):
    in a slice where no such ring in the back half scores RINGED_BACK_SCORE, a ring may lie as
    far forward as RINGED_FRONT of the depth (the lower neck and upper thorax, where the
    shoulders' and back's muscles put the canal near the middle of the body's depth; in front of
    it the tracked canal had been pulled into the soft tissue behind the laminae).
    """
    nz, ny, nx = work.shape
    body = _cross_dilate(_cross_erode(work > -400.0))  # an opening by the 6-neighbourhood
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
    if ringed is not None:
        # a closed bony ring may lie farther forward (under the shoulders' and back's thick
        # muscles), in a slice where no ring lies in the back half
        lone = (ringed * behind).max(axis=(1, 2)) < RINGED_BACK_SCORE
        forward = (ringed > 0) & lone[:, None, None]
        behind = np.where(forward, np.clip((rel - RINGED_FRONT) / 0.15, 0.0, 1.0), behind)
    return (lateral[:, None, :] * behind).astype(np.float32), mid


RINGED_FRONT = 0.30
"""A canal candidate closed all round by bone (_CLOSED_RING of its rays) may lie this far back in
the body's depth and more (the lower neck and upper thorax under the shoulders' and back's muscles
put the canal near the middle of the body's depth)."""


RINGED_BACK_SCORE = 0.25
"""...only in a slice where no closed ring in the back half scores this much (in the lumbar
spine the canal is there, and a ring farther forward is a vertebral body's fatty marrow)."""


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
    cost = np.array(
        [0.03 * (oy * sy / sz) ** 2 + 0.3 * (ox * sx / sz) ** 2 for oy, ox in offsets], np.float32
    )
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
    if length < min(_MIN_RUN_MM, 0.6 * along.size * sz) or along[z0 : z1 + 1].mean() < _MIN_MEAN_SCORE:
        return None
    closed = np.count_nonzero(enclosed[z0 : z1 + 1] >= _CLOSED_RING)
    if closed < max(1, 0.1 * (z1 - z0 + 1)):
        return None
    return int(z0), int(z1)


BELOW_RUN_REACH = 3
"""Below the canal's run, the midline bone is followed this many times as far behind the last
centre as in front of it."""


def _follow_midline_bone(work, path, z0, z1, spacing):
    """Centres below and above the canal's run, following the bone on the midline (the sacrum
    and coccyx below the sacral canal's end), until no bone is near for more than 9 mm. Below
    the run the bone is looked for three times as far behind as in front: the sacrum curves
    backwards under the lumbar bodies, and where its thin cortex is blurred below BONE_HU (soft
    kernels, thick or resampled slices) the next bone of it lies well behind the last."""
    sz, sy, sx = spacing
    bone = work >= BONE_HU
    reach = int(np.ceil((1.2 * sz + 3.0) / sy))
    half = max(1, int(round(6.0 / sx)))
    centres = {}
    for zs, (cy, cx), behind in (
        (range(z0 - 1, -1, -1), path[z0], BELOW_RUN_REACH * reach),
        (range(z1 + 1, work.shape[0]), path[z1], reach),
    ):
        cy, cx, missed = int(cy), int(cx), 0
        for z in zs:
            lo = max(0, cy - reach)
            column = bone[z, lo : cy + behind + 1, max(0, cx - half) : cx + half + 1].any(axis=1)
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
    return {
        int(z): (int(round(y)), int(round(x)))
        for z, y, x in zip(every, np.interp(every, zs, rows), np.interp(every, zs, cols))
    }


def canal_contrast(work, path, run, spacing):
    """Contrast filling the spinal canal (a CT myelogram), on the working grid, or None.

    In a window of 14 mm around the tracked canal, straightened along it (each slice shifted so
    that the canal's centre is the window's), a voxel is contrast when it is at or above
    CONTRAST_HU and stays so over _CONTRAST_RUN_MM along the canal (a grey opening along the
    straightened axis): the thecal sac is one continuous tube, while the bone beside the canal
    (the bodies' back walls, the pedicles and laminae) is broken by discs, foramina and the gaps
    between the laminae. Only the parts within 6 mm of the canal's centre count, and only when
    they are there in _CONTRAST_SHARE of the canal's slices and fill the canal there, not line
    it: in that share of the slices some voxel of them has them on all four sides (the sac is a
    filled tube, 9 mm across or more; the thoracic laminae, shingled one over the next, are a
    wall along the canal as steady as a sac, one working voxel thick). The scan is then a
    myelogram and the returned voxels are the sac's contrast.
    """
    sz, sy, sx = spacing
    nz, ny, nx = work.shape
    z0, z1 = run
    ry, rx = int(np.ceil(14.0 / sy)), int(np.ceil(14.0 / sx))
    window = np.full((z1 - z0 + 1, 2 * ry + 1, 2 * rx + 1), -1024.0, np.float32)
    for i, z in enumerate(range(z0, z1 + 1)):
        cy, cx = path[z]
        ys, xs = slice(max(0, cy - ry), min(ny, cy + ry + 1)), slice(max(0, cx - rx), min(nx, cx + rx + 1))
        window[i, ys.start - (cy - ry) : ys.stop - (cy - ry), xs.start - (cx - rx) : xs.stop - (cx - rx)] = (
            work[z, ys, xs]
        )
    length = max(3, int(round(_CONTRAST_RUN_MM / sz)) | 1)
    steady = ndimage.grey_opening(window, size=(length, 1, 1))
    bright = (window >= CONTRAST_HU) & (steady >= CONTRAST_HU)
    yy, xx = np.mgrid[-ry : ry + 1, -rx : rx + 1]
    centre = (yy * sy) ** 2 + (xx * sx) ** 2 <= 6.0**2
    labels, count = ndimage.label(bright, ndimage.generate_binary_structure(3, 1))
    if count == 0:
        return None
    central = np.unique(labels[bright & centre[None]])
    sac = np.isin(labels, central[central > 0])
    if np.count_nonzero((sac & centre[None]).any(axis=(1, 2))) < _CONTRAST_SHARE * sac.shape[0]:
        return None
    filled = _cross_erode(sac, axes=(1, 2))
    if np.count_nonzero(filled.any(axis=(1, 2))) < _CONTRAST_SHARE * sac.shape[0]:
        return None
    out = np.zeros(work.shape, bool)
    for i, z in enumerate(range(z0, z1 + 1)):
        ys, xs = np.nonzero(sac[i])
        ys, xs = ys + path[z][0] - ry, xs + path[z][1] - rx
        keep = (ys >= 0) & (ys < ny) & (xs >= 0) & (xs < nx)
        out[z, ys[keep], xs[keep]] = True
    return out


SKULL_ML = 25.0
"""Bone volume 30-60 mm from the canal's axis in the 45 mm above the canal's top beyond which
the skull sits there (the occipital bone and the mastoids); a vertebra's processes hold a few mL."""

SKULL_MARGIN_MM = 9.0
"""Under a skull, the column's flood starts this far below the canal's last clear slice (the
foramen magnum)."""


def skull_above(work, top_centre, z_top, spacing):
    """Whether the skull lies above the canal's top slice ``z_top``: at least SKULL_ML of bone
    (BONE_HU) 30-60 mm from the canal's axis within the 45 mm above."""
    sz, sy, sx = spacing
    nz, ny, nx = work.shape
    z1 = min(nz, z_top + 1 + int(round(45.0 / sz)))
    if z1 <= z_top + 1:
        return False
    cy, cx = top_centre
    yy, xx = np.mgrid[:ny, :nx]
    distance = np.hypot((yy - cy) * sy, (xx - cx) * sx)
    annulus = (distance >= 30.0) & (distance <= 60.0)
    bone = work[z_top + 1 : z1] >= BONE_HU
    return bool(np.count_nonzero(bone & annulus[None]) * sz * sy * sx >= SKULL_ML * 1000.0)
