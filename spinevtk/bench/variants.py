"""Real CT scans with a vertebra reference, and the variants of them that the column benchmark and
the tests build: crops to each part of the column, flipped and prone storage, oblique (turned)
direction matrices, other spacings, noise, metal with its streaks, and a stented contrast-filled
aorta laid against the bodies.

Every variant carries its reference transformed the same way, so that Dice and names are measured
against what the variant really shows. A case is a :class:`Case`; reference labels use the VerSe
values of :data:`spinevtk.segment.levels.CODES` (0 = not spine).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pyvista as pv
from scipy import ndimage

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
REAL = SHARED / "real"
DICOM = SHARED / "dicom"

MIN_LEVEL_ML = 2.5
"""A reference level counts as in view when at least this much of it is (a sliver of a process at
the scan's edge is not a vertebra to name)."""


@dataclass(frozen=True)
class Case:
    """One scan: the CT, its reference levels (or None) and, for the stent variant, the aorta."""

    label: str
    image: pv.ImageData
    reference: np.ndarray | None = None  # (nz, ny, nx) uint8 VerSe values
    aorta: np.ndarray | None = None  # (nz, ny, nx) bool
    expect_names: bool = True  # False: no anchor is in view, so no name may be given

    @property
    def hu(self):
        nx, ny, nz = self.image.dimensions
        return np.asarray(self.image.active_scalars).reshape(nz, ny, nx)

    def levels_in_view(self):
        """Reference label values with at least MIN_LEVEL_ML in view."""
        if self.reference is None:
            return []
        voxel_ml = float(np.prod(self.image.spacing)) / 1000.0
        counts = np.bincount(self.reference.ravel(), minlength=27)
        return [v for v in range(1, counts.size) if counts[v] * voxel_ml >= MIN_LEVEL_ML]


def image(values, spacing, origin=(0.0, 0.0, 0.0), direction=np.eye(3), name="HU"):
    """An ImageData holding ``values`` (nz, ny, nx) with the given geometry."""
    nz, ny, nx = values.shape
    img = pv.ImageData(dimensions=(nx, ny, nz), spacing=spacing, origin=origin, direction_matrix=direction)
    img.point_data[name] = np.ascontiguousarray(values).reshape(-1)
    img.set_active_scalars(name)
    return img


def _geometry(img):
    return tuple(img.spacing), np.array(img.origin, float), np.array(img.direction_matrix, float)


def shared_cases():
    """The shared real CTs with references (neck, lumbar, abdomen), where ../shared is there."""
    import spinevtk as sv

    from ..segment.levels.anchors import CODES

    out = []
    for name in ("ts_neck", "ts_lumbar"):
        folder = REAL / name
        if not (folder / "ct.nii.gz").exists():
            continue
        img = sv.read_image(folder / "ct.nii.gz")
        ref = sv.read_image(folder / "levels.nii.gz")
        nx, ny, nz = ref.dimensions
        out.append(Case(name, img, np.asarray(ref.active_scalars).reshape(nz, ny, nx).astype(np.uint8)))
    folder = REAL / "ts_abdomen"
    if (folder / "dicom").exists():
        img = sv.read_dicom(folder / "dicom")
        npz = np.load(folder / "reference_spine.npz")
        names = {i: str(n) for i, n in enumerate(npz["names"]) if i > 0}
        lookup = np.zeros(len(npz["names"]), np.uint8)
        for i, n in names.items():
            lookup[i] = CODES[n]
        out.append(Case("ts_abdomen", img, lookup[npz["labels"]]))
    return out


def dicom_cases():
    """The shared real DICOM exams (a head phantom: no spine, so no mask and no name is right)."""
    import warnings

    import spinevtk as sv

    out = []
    for label, folder, kwargs in (
        ("philips S2010 (head phantom, 5 mm)", DICOM / "philips_exam" / "S2010", {}),
        ("philips S2020 (head phantom)", DICOM / "philips_exam" / "S2020", {}),
        ("philips tilt (head phantom)", DICOM / "philips_tilt", {"series": 1}),
    ):
        if folder.exists():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                out.append(Case(label, sv.read_dicom(folder, **kwargs), None, expect_names=False))
    return out


def _z_axis(img):
    """The array axis (0 = slices, 1 = rows, 2 = columns) most along the patient's z."""
    direction = np.abs(np.asarray(img.direction_matrix, float))
    image_axis = int(np.argmax(direction[2]))  # image axes x, y, z = array axes 2, 1, 0
    return 2 - image_axis


def crop_to_levels(case, lowest, highest, label=None, margin_mm=0.0, expect_names=True):
    """The slices from the lowest voxel of reference level ``lowest`` to the highest of ``highest``
    (names), widened by ``margin_mm``; the origin moves so every voxel keeps its patient position."""
    from ..segment.levels.anchors import CODES

    axis = _z_axis(case.image)
    moving = np.moveaxis(case.reference, axis, 0)
    spacing, origin, direction = _geometry(case.image)
    step = spacing[2 - axis]
    world_up = np.sign(direction[2, 2 - axis]) or 1.0
    positions = []
    for name in (lowest, highest):
        idx = np.nonzero((moving == CODES[name]).any(axis=(1, 2)))[0]
        if idx.size == 0:
            raise ValueError(f"{case.label}: no {name} in the reference")
        positions.append(idx)
    low = positions[0].min() if world_up > 0 else positions[0].max()
    high = positions[1].max() if world_up > 0 else positions[1].min()
    a, b = sorted((low, high))
    pad = int(round(margin_mm / step))
    a, b = max(0, a - pad), min(moving.shape[0] - 1, b + pad)
    return crop_slices(case, a, b + 1, label or f"{case.label}: {lowest}-{highest}", expect_names)


def crop_slices(case, start, stop, label, expect_names=True):
    """Array slices ``start:stop`` along the patient's z axis, the origin moved to match."""
    axis = _z_axis(case.image)
    index = [slice(None)] * 3
    index[axis] = slice(start, stop)
    index = tuple(index)
    spacing, origin, direction = _geometry(case.image)
    shift = np.zeros(3)
    shift[2 - axis] = start * spacing[2 - axis]
    new_origin = origin + direction @ shift
    img = image(case.hu[index], spacing, new_origin, direction)
    ref = case.reference[index] if case.reference is not None else None
    aorta = case.aorta[index] if case.aorta is not None else None
    return replace(case, label=label, image=img, reference=ref, aorta=aorta, expect_names=expect_names)


def flipped(case, axes, label):
    """The same patient stored with the array axes ``axes`` (0 = slices, 1 = rows, 2 = columns)
    reversed: the direction matrix and origin change so every voxel keeps its patient position
    (axes (1, 2) is how a prone scan's rows and columns run against a supine one's)."""
    spacing, origin, direction = _geometry(case.image)
    shape = case.hu.shape
    new_direction = direction.copy()
    shift = np.zeros(3)
    for a in axes:
        image_axis = 2 - a
        shift[image_axis] = (shape[a] - 1) * spacing[image_axis]
        new_direction[:, image_axis] *= -1
    new_origin = origin + direction @ shift
    img = image(np.flip(case.hu, axes).copy(), spacing, new_origin, new_direction)
    ref = np.flip(case.reference, axes).copy() if case.reference is not None else None
    aorta = np.flip(case.aorta, axes).copy() if case.aorta is not None else None
    return replace(case, label=label, image=img, reference=ref, aorta=aorta)


def turned(case, axis, degrees, label):
    """The same array with its direction matrix turned by ``degrees`` about the patient's ``axis``
    ("x": a tilted gantry's slices, or a neck bent forward; "y": a patient rolled on the table),
    about the volume's centre: the anatomy lies oblique to the patient's axes, so the methods take
    their resampled path. Array and reference are unchanged, voxel for voxel."""
    spacing, origin, direction = _geometry(case.image)
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    turn = {"x": [[1, 0, 0], [0, c, -s], [0, s, c]], "y": [[c, 0, s], [0, 1, 0], [-s, 0, c]]}[axis]
    turn = np.array(turn, float)
    centre = origin + direction @ ((np.array(case.hu.shape[::-1]) - 1) * np.array(spacing) / 2.0)
    new_direction = turn @ direction
    new_origin = centre + turn @ (origin - centre)
    return replace(case, label=label, image=image(case.hu, spacing, new_origin, new_direction))


def resampled(case, spacing_mm, label):
    """The scan on another grid (linear for the HU, nearest for the labels), covering the same
    extent from the same first voxel."""
    spacing, origin, direction = _geometry(case.image)
    zoom = [spacing[2 - a] / spacing_mm[2 - a] for a in range(3)]  # array axes (z, y, x)
    values = ndimage.zoom(case.hu.astype(np.float32), zoom, order=1)
    ref = ndimage.zoom(case.reference, zoom, order=0) if case.reference is not None else None
    new_spacing = tuple(spacing[i] * case.hu.shape[2 - i] / values.shape[2 - i] for i in range(3))
    img = image(np.rint(values).astype(np.int16), new_spacing, origin, direction)
    return replace(case, label=label, image=img, reference=ref, aorta=None)


def noisier(case, sigma_hu, label, seed=0):
    """Gaussian noise of ``sigma_hu`` added (a low-dose scan)."""
    rng = np.random.default_rng(seed)
    values = case.hu.astype(np.float32) + rng.normal(0.0, sigma_hu, case.hu.shape).astype(np.float32)
    spacing, origin, direction = _geometry(case.image)
    img = image(np.rint(values).astype(np.int16), spacing, origin, direction)
    return replace(case, label=label, image=img)


def with_metal(case, label, level="L3", seed=0):
    """A pedicle screw (3,000 HU, 6 mm across, 45 mm long) driven from behind into a body, and the
    streaks its beam hardening throws across every slice it is in (+-500 HU, a few directions,
    fading over 60 mm)."""
    from ..segment.levels.anchors import CODES

    spacing, origin, direction = _geometry(case.image)
    sx, sy, sz = spacing
    values = case.hu.astype(np.float32).copy()
    target = case.reference == CODES[level]
    zz, yy, xx = np.nonzero(target)
    zc, yc, xc = int(np.median(zz)), float(yy.mean()), float(xx.mean())
    # the screw runs in the slice, from behind the body to its centre, 15 degrees off the midline
    posterior_sign = np.sign(direction[1, 1]) or 1.0  # +rows towards patient posterior
    angle = np.radians(15.0)
    ny, nx = values.shape[1:]
    rows, cols = np.mgrid[:ny, :nx]
    along = ((rows - yc) * sy * posterior_sign) * np.cos(angle) + ((cols - xc) * sx) * np.sin(angle)
    across = -((rows - yc) * sy * posterior_sign) * np.sin(angle) + ((cols - xc) * sx) * np.cos(angle)
    screw = (along >= -5.0) & (along <= 40.0) & (np.abs(across) <= 3.0)
    rng = np.random.default_rng(seed)
    half = max(1, int(round(3.0 / sz)))
    for z in range(max(0, zc - half), min(values.shape[0], zc + half + 1)):
        values[z][screw] = 3000.0
        distance = np.hypot((rows - yc) * sy, (cols - xc) * sx)
        theta = np.arctan2((rows - yc) * sy, (cols - xc) * sx)
        streaks = np.zeros_like(distance)
        for phase in rng.uniform(0, np.pi, 4):
            streaks += np.cos(2 * (theta - phase)) ** 40
        values[z] += (500.0 * (streaks - streaks.mean()) * np.exp(-distance / 60.0)).astype(np.float32)
    img = image(np.rint(np.clip(values, -1024, 3071)).astype(np.int16), spacing, origin, direction)
    return replace(case, label=label, image=img)


def with_stented_aorta(case, label, radius_mm=13.0, contrast_hu=320.0, seed=0):
    """A contrast-filled aorta (``contrast_hu``) holding a stent graft (metal struts of 2,500 HU
    in a diamond mesh on its wall) laid against the left front of the vertebral bodies along the
    whole spine, its centre line smooth (averaged over 30 mm) and its wall as close to the bone
    as that allows, as it lies in the chest and the upper abdomen; ``aorta`` marks it."""
    spacing, origin, direction = _geometry(case.image)
    sx, sy, sz = spacing
    values = case.hu.astype(np.float32).copy()
    ref = case.reference > 0
    rng = np.random.default_rng(seed)
    ny, nx = values.shape[1:]
    rows, cols = np.mgrid[:ny, :nx]
    left_sign = np.sign(direction[0, 0]) or 1.0  # +columns towards patient left
    front_sign = -(np.sign(direction[1, 1]) or 1.0)  # +rows towards patient anterior
    aorta = np.zeros(values.shape, bool)
    zs = np.flatnonzero(ref.any(axis=(1, 2)))  # the slices holding the spine
    toward = np.array([front_sign * 0.6, left_sign * 0.8])  # left and in front of the body
    fronts, needed = [], []
    for z in zs:
        ys, xs = np.nonzero(ref[z])
        depth = (ys - ys.mean()) * front_sign
        front = depth >= np.percentile(depth, 66)  # the body's front third
        cy, cx = ys[front].mean(), xs[front].mean()
        grown = ndimage.binary_dilation(ref[z], iterations=1)
        for distance in np.arange(radius_mm, radius_mm + 60.0, 1.0):
            ty, tx = cy + toward[0] * distance / sy, cx + toward[1] * distance / sx
            if not (grown & (np.hypot((rows - ty) * sy, (cols - tx) * sx) <= radius_mm)).any():
                break
        fronts.append((cy, cx))
        needed.append(distance)
    # a real aorta runs smoothly: its centre line averaged over 30 mm, kept clear of every body
    half = max(1, int(round(15.0 / sz)))
    fronts = ndimage.uniform_filter1d(np.array(fronts), 2 * half + 1, axis=0, mode="nearest")
    needed = ndimage.maximum_filter1d(np.array(needed), 2 * half + 1, mode="nearest")
    for z, (cy, cx), distance in zip(zs, fronts, needed):
        ty, tx = cy + toward[0] * distance / sy, cx + toward[1] * distance / sx
        r = np.hypot((rows - ty) * sy, (cols - tx) * sx)
        tube = r <= radius_mm
        aorta[z] = tube
        values[z][tube] = contrast_hu + rng.normal(0.0, 12.0, np.count_nonzero(tube))
        # the stent: struts on the wall, a diamond pattern turning with z
        theta = np.arctan2((rows - ty) * sy, (cols - tx) * sx)
        wall = np.abs(r - (radius_mm - 1.0)) <= 0.8
        phase = 2 * np.pi * (z * sz) / 20.0
        strut = wall & ((np.cos(6 * theta + phase) > 0.92) | (np.cos(6 * theta - phase) > 0.92))
        values[z][strut] = 2500.0
    img = image(np.rint(np.clip(values, -1024, 3071)).astype(np.int16), spacing, origin, direction)
    return replace(case, label=label, image=img, aorta=aorta)


def variant_cases(cases):
    """The variants of the shared scans the benchmark and the tests measure (see the module doc)."""
    by_name = {c.label: c for c in cases}
    out = []
    neck, lumbar, abdomen = (by_name.get(n) for n in ("ts_neck", "ts_lumbar", "ts_abdomen"))
    if neck is not None:
        out.append(crop_to_levels(neck, "C3", "C1", "neck: C1-C3 (upper cervical)", margin_mm=60.0))
        out.append(crop_to_levels(neck, "T1", "C5", "neck: C5-T1 with the shoulders"))
        out.append(crop_to_levels(neck, "T3", "T2", "neck: T2-T3 (upper thoracic)", expect_names=False))
        out.append(flipped(neck, (1, 2), "neck: prone (rows, columns reversed)"))
        out.append(resampled(neck, (1.5, 1.5, 3.0), "neck: 3 mm slices"))
        out.append(resampled(neck, (1.5, 1.5, 5.0), "neck: 5 mm slices"))
        out.append(resampled(neck, (1.5, 1.5, 4.0), "neck: 4 mm slices"))
        out.append(resampled(neck, (0.75, 0.75, 1.5), "neck: 0.75 mm in-plane"))
        out.append(turned(neck, "x", 15.0, "neck: turned 15 degrees about left-right (a tilted gantry)"))
    if lumbar is not None:
        out.append(crop_to_levels(lumbar, "L3", "T10", "lumbar: T10-L3 (no sacrum)"))
        out.append(
            crop_to_levels(lumbar, "L5", "L1", "lumbar: L1-L5 (no sacrum, no ribs)", expect_names=False)
        )
        out.append(flipped(lumbar, (0, 2), "lumbar: flipped (slices, columns reversed)"))
        out.append(resampled(lumbar, (1.5, 1.5, 5.0), "lumbar: 5 mm slices"))
        out.append(resampled(lumbar, (1.5, 1.5, 3.0), "lumbar: 3 mm slices"))
        out.append(turned(lumbar, "y", 15.0, "lumbar: turned 15 degrees about front-back (rolled)"))
        out.append(noisier(lumbar, 40.0, "lumbar: noise sigma 40 HU"))
        mid = lumbar.hu.shape[_z_axis(lumbar.image)] // 2
        out.append(crop_slices(lumbar, mid - 10, mid + 10, "lumbar: 20 slices", expect_names=False))
    if abdomen is not None:
        out.append(resampled(abdomen, (0.75, 0.75, 3.0), "abdomen: 0.75 mm in-plane"))
        out.append(resampled(abdomen, (2.0, 2.0, 2.0), "abdomen: 2 mm voxels"))
        out.append(resampled(abdomen, (1.5, 1.5, 1.5), "abdomen: 1.5 mm voxels"))
        out.append(with_metal(abdomen, "abdomen: pedicle screw in L3, streaks"))
        out.append(with_stented_aorta(abdomen, "abdomen: stented contrast aorta against the bodies"))
        out.append(crop_to_levels(abdomen, "L2", "T12", "abdomen: T12-L2 (no sacrum)"))
    return out
