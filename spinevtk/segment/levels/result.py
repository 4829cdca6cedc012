"""The result of :func:`~spinevtk.label_vertebrae`: :class:`VertebraLevels`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyvista as pv

from .anchors import CODES


@dataclass(frozen=True, eq=False)
class VertebraLevels:
    """Vertebrae of a CT, one label each.

    Attributes
    ----------
    image : pyvista.ImageData
        Point array ``"level"`` (uint8, active scalars; 0 outside the spine) with the input's
        dimensions, spacing, origin and direction matrix.
    names : dict of int to str or None
        Label value -> name ("L3", "T12", "sacrum"); None for every level when no anchor was in
        view (then the labels are 1, 2, ... from the top).
    centroids : dict
        Name (or label value, when unnamed) -> (x, y, z) centre of the level's voxels in patient
        mm (LPS).
    voxels : dict
        Name (or label value) -> voxel count.
    volumes_ml : dict
        Name (or label value) -> volume in mL.
    anchors : dict
        What named the levels: ``"sacrum"`` (True when seen) and ``"lowest_ribs"`` (the name given
        to the lowest rib-bearing vertebra).
    warnings : list of str
        No anchor, transitional anatomy, an empty mask (also issued as SpinevtkWarning).
    timings : dict of str to float
        Seconds: ``"segment"`` (when the spine was segmented here), ``"levels"``, ``"total"``.
    naming : dict
        Label value -> how that level was named: ``{"anchor": "sacrum", "levels_away": 2,
        "confidence": 0.82}`` (the anchor seen, how many levels were counted from it, and the
        confidence, 0..1); only named levels are in it.
    spine : pyvista.ImageData or None
        The spine's mask that was split (point array ``"mask"``, uint8, the input's grid) less the
        intervertebral discs' own voxels, which lie between the endplates of the discs found
        (:mod:`spinevtk.segment.levels.disc_space`), with the marrow each level's cortex encloses
        in its sagittal planes (:func:`spinevtk.segment.levels.split.fill_marrow`): the column
        without its discs, its bodies filled.
    """

    image: pv.ImageData
    names: dict
    centroids: dict = field(default_factory=dict)
    voxels: dict = field(default_factory=dict)
    volumes_ml: dict = field(default_factory=dict)
    anchors: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    naming: dict = field(default_factory=dict)
    spine: pv.ImageData | None = None

    @classmethod
    def from_labels(cls, labels, vol, names, within=None, **kwargs):
        """Wrap a (nz, ny, nx) label array on ``vol``'s grid (a ``_Volume``) with its statistics;
        ``within`` (slices, optional) is a box outside which the labels are all 0."""
        nz, ny, nx = labels.shape
        image = pv.ImageData(
            dimensions=(nx, ny, nz), spacing=vol.spacing, origin=vol.origin, direction_matrix=vol.direction
        )
        image.point_data["level"] = labels.reshape(-1)
        image.set_active_scalars("level")
        voxel_ml = float(np.prod(vol.spacing)) / 1000.0
        centroids, voxels, volumes = {}, {}, {}
        box = within or tuple(slice(0, n) for n in labels.shape)
        where = np.nonzero(labels[box])  # one pass over the box; the rest over the spine's voxels
        values_at = labels[box][where]
        length = max(names, default=0) + 1
        counts = np.bincount(values_at, minlength=length)
        sums = [
            np.bincount(values_at, weights=index + b.start, minlength=length) for index, b in zip(where, box)
        ]
        for value in sorted(names):
            if counts[value] == 0:
                continue
            name = names[value]
            key = name if name is not None else value
            z, y, x = (s[value] / counts[value] for s in sums)
            centroids[key] = tuple(float(c) for c in vol.world(np.array([[x, y, z]]))[0])
            voxels[key] = int(counts[value])
            volumes[key] = counts[value] * voxel_ml
        names = {v: n for v, n in names.items() if (n if n is not None else v) in voxels}
        return cls(image=image, names=names, centroids=centroids, voxels=voxels, volumes_ml=volumes, **kwargs)

    @property
    def array(self) -> np.ndarray:
        """The label map as a (nz, ny, nx) uint8 view."""
        nx, ny, nz = self.image.dimensions
        return np.asarray(self.image.point_data["level"]).reshape(nz, ny, nx)

    def mask(self, name):
        """The bool (nz, ny, nx) mask of one level, by name ("L3") or label value."""
        value = self.value(name)
        return self.array == value

    def value(self, name):
        """The label value of a level given by name or value."""
        if name in self.names:
            return name
        for value, n in self.names.items():
            if n == name:
                return value
        from ...errors import ParameterError

        raise ParameterError(f"VertebraLevels: no level {name!r}; the levels are {self.label_names()}")

    def label_names(self):
        """Names from the top down (label values as text where unnamed)."""
        order = sorted(self.names, key=lambda v: -self.centroids[self._key(v)][2])
        return [self._key(v) if self.names[v] is not None else str(v) for v in order]

    def name_at(self, point_mm):
        """The name (or label value) of the level at a patient point (x, y, z mm, LPS); None outside."""
        index = np.rint(self.image.find_closest_point(point_mm))
        value = int(np.asarray(self.image.point_data["level"])[int(index)])
        if value == 0:
            return None
        return self._key(value)

    def _key(self, value):
        name = self.names.get(value)
        return name if name is not None else value

    def save(self, path, *, source=None):
        """Write the label map with its names: ``.dcm`` a DICOM SEG with one segment per level
        (``source``: the DICOM series it was drawn on), otherwise through
        :func:`~spinevtk.write_image` (NIfTI, NRRD, MetaImage) with a 3D Slicer colour table
        beside it (``<name>.ctbl``: value, name and colour per line). Returns the path written."""
        from ...io.dicom_seg import write_dicom_seg
        from ...io.formats import image_format, write_image

        path = Path(path)
        labels = {v: (n if n is not None else f"level {v}") for v, n in self.names.items()}
        if image_format(path) == "dicom":
            return write_dicom_seg(
                self.image, path, source=source, names=labels, algorithm="spinevtk label_vertebrae"
            )
        written = write_image(self.image, path)
        table = _colour_table_path(path)
        colours = level_colours(self.names)
        lines = ["# spinevtk label_vertebrae: value name R G B A"]
        lines += [
            f"{v} {labels[v]} {' '.join(str(int(round(255 * c))) for c in colours[v])} 255"
            for v in sorted(labels)
        ]
        tmp = table.with_name(table.name + ".part")
        tmp.write_text("\n".join(lines) + "\n")
        tmp.replace(table)
        return written

    def __repr__(self):
        return f"VertebraLevels({', '.join(self.label_names())}; warnings={len(self.warnings)})"


def _colour_table_path(path):
    name = path.name
    for ext in (".nii.gz", ".nii", ".nrrd", ".nhdr", ".mha", ".mhd"):
        if name.lower().endswith(ext):
            return path.with_name(name[: -len(ext)] + ".ctbl")
    return path.with_name(name + ".ctbl")


PALETTE = (
    (0.894, 0.102, 0.110),
    (0.216, 0.494, 0.722),
    (0.302, 0.686, 0.290),
    (0.596, 0.306, 0.639),
    (1.000, 0.498, 0.000),
    (1.000, 1.000, 0.200),
    (0.400, 0.761, 0.647),
    (0.969, 0.506, 0.749),
    (0.651, 0.337, 0.157),
    (0.553, 0.627, 0.796),
)
"""A qualitative palette (ColorBrewer Set1 and Set2 colours), indexed by label value modulo 10: the
sacrum (26) is teal beside L5's orange (24), and no two levels within two of each other share a hue."""


def level_colours(names):
    """RGB (0..1) per label value: by the VerSe code when named (so L3 has the same colour in
    every scan), else by the value."""
    out = {}
    for value, name in names.items():
        code = CODES.get(name, value) if name is not None else value
        out[value] = PALETTE[code % len(PALETTE)]
    return out
