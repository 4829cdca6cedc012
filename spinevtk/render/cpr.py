"""Pictures of the straightened spine: its sagittal and coronal planes, each as a thin plane, a
maximum-intensity slab and an average slab, with the level names beside them, as one PNG.

The planes are cut from :attr:`~spinevtk.measure.StraightenedSpine.image` (no rendering window:
the pixels are composed with numpy and the names rasterised by VTK's FreeType text renderer), so it
works without a GPU and in a second or so."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import vtkmodules.vtkRenderingFreeType  # noqa: F401  (registers the FreeType text renderer)
from scipy import ndimage
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonDataModel import vtkImageData
from vtkmodules.vtkRenderingCore import vtkTextProperty, vtkTextRenderer

from .._files import atomic_path
from ..errors import ParameterError

__all__ = [
    "cpr_png",
    "cpr_panels",
    "cpr_panel",
    "straightened_png",
    "CprPanel",
    "slab_label",
    "PLANES",
    "SLABS",
]

WINDOW_HU = (-250.0, 1250.0)
"""Grey levels of the pictures (a bone window)."""

SLAB_MM = 10.0
"""Thickness of the MIP and average slabs."""


def cpr_panels(cpr, labels=None, names=None, *, slab_mm=SLAB_MM, window=WINDOW_HU, height_px=800):
    """The six planes of a straightened spine as RGB arrays, with each level's name and height.

    Parameters
    ----------
    cpr : StraightenedSpine
        From :func:`~spinevtk.straighten`.
    labels : VertebraLevels, label ImageData or ndarray, optional
        Levels on the source image's grid (their outlines are drawn and their names written).
    names : dict of int to str, optional
        Label value -> name for a label map (taken from a VertebraLevels).
    slab_mm : float
        Thickness (mm) of the MIP and average slabs.
    window : (float, float)
        HU shown black and white.
    height_px : int
        Height of each panel in pixels.

    Returns
    -------
    panels : list of (title, RGB uint8 array)
        Titled "sagittal", "MIP 10 mm", "average 10 mm", "coronal", "MIP 10 mm", "average 10 mm":
        sagittal thin, MIP, average; coronal thin, MIP, average (superior up; anterior left in
        the sagittal planes, the patient's right on the left in the coronal ones).
    marks : list of (name, row, RGB)
        Each level's name and the panel row of its body's middle.
    """
    if not (np.isfinite(slab_mm) and slab_mm > 0):
        raise ParameterError(f"slab_mm must be a positive thickness in mm, got {slab_mm!r}")
    nx, ny, nz = cpr.image.dimensions
    sx, sy, sz = cpr.image.spacing
    lab, names = _labels(cpr, labels, names)
    planes = []
    for plane in PLANES:
        for slab in SLABS:
            values, outline, step, _, _ = _cut(cpr, lab, plane, slab, slab_mm)
            title = plane if slab == "thin" else slab_label(slab, slab_mm)
            planes.append((title, values, step, outline if slab == "thin" else None))
    scale = height_px / (nz * sz)  # pixels per mm
    from ..segment.levels.result import level_colours

    colours = level_colours(names) if names else {}
    panels = []
    for title, plane, step, outline in planes:
        zoom = (sz * scale, step * scale)
        grey = ndimage.zoom(plane[::-1].astype(np.float32), zoom, order=1)
        g = np.clip((grey - window[0]) / (window[1] - window[0]) * 255.0, 0, 255).astype(np.uint8)
        rgb = np.repeat(g[..., None], 3, axis=2)
        if outline is not None:
            big = ndimage.zoom(outline[::-1], zoom, order=0)
            edge = (big != ndimage.grey_erosion(big, size=3)) & (big > 0)
            for value, colour in colours.items():
                rgb[edge & (big == value)] = (np.array(colour) * 255).astype(np.uint8)
        panels.append((title, rgb))
    marks = []
    if lab is not None:
        for value in sorted(colours):
            z = np.nonzero(lab == value)[0]
            if z.size:
                row = int(round((nz - 1 - np.median(z)) * sz * scale))
                marks.append((str(names[value] or value), row, tuple(int(255 * c) for c in colours[value])))
    return panels, marks


PLANES = ("sagittal", "coronal")
"""The straightened planes: sagittal (anterior left) through the canal's centre, coronal (the
patient's right on the left) through the bodies' middle."""

SLABS = ("thin", "mip", "average")
"""How a plane is drawn: the plane itself, or the maximum or the mean over a slab of ``slab_mm``
across it."""


def slab_label(slab, slab_mm=SLAB_MM) -> str:
    """A slab's name in a picture's title or a menu: "MIP 10 mm", "average 10 mm"."""
    return f"{'MIP' if slab == 'mip' else slab} {slab_mm:g} mm"


def _cut(cpr, lab, plane, slab, slab_mm):
    """One plane of the straightened image: (HU (nz, columns), labels of its middle plane or None,
    column spacing mm, (first, last) column coordinate mm along the straightened x or y, the
    plane's own coordinate mm across it)."""
    if plane not in PLANES:
        raise ParameterError(f"plane must be one of {PLANES}, got {plane!r}")
    if slab not in SLABS:
        raise ParameterError(f"slab must be one of {SLABS}, got {slab!r}")
    nx, ny, nz = cpr.image.dimensions
    sx, sy, _ = cpr.image.spacing
    x0, y0, _ = (float(c) for c in cpr.image.origin)
    hu = np.asarray(cpr.image["HU"]).reshape(nz, ny, nx)
    if plane == "sagittal":
        at, half = nx // 2, max(0, int(round(slab_mm / (2 * sx))))
        block = hu[:, :, max(0, at - half) : at + half + 1]
        values = {"thin": hu[:, :, at], "mip": block.max(axis=2), "average": block.mean(axis=2)}[slab]
        outline = None if lab is None else lab[:, :, at]
        return values, outline, sy, (y0, y0 + (ny - 1) * sy), x0 + at * sx
    at = ny // 2
    if lab is not None:  # through the bodies' middle, in front of the canal
        _, yy, _ = np.nonzero(lab)
        front = yy < ny // 2 - int(round(3.0 / sy))
        if front.any():
            at = int(np.median(yy[front]))
    half = max(0, int(round(slab_mm / (2 * sy))))
    block = hu[:, max(0, at - half) : at + half + 1, :]
    values = {"thin": hu[:, at, :], "mip": block.max(axis=1), "average": block.mean(axis=1)}[slab]
    outline = None if lab is None else lab[:, at, :]
    return values, outline, sx, (x0, x0 + (nx - 1) * sx), y0 + at * sy


def cpr_png(cpr, path, labels=None, names=None, *, slab_mm=SLAB_MM, window=WINDOW_HU, height_px=800):
    """Write the straightened spine's six planes side by side with the level names beside them.

    Parameters are those of :func:`cpr_panels`; ``path`` is the PNG to write (None writes nothing).

    Returns
    -------
    ndarray
        The picture's RGB pixels (height, width, 3).
    """
    panels, marks = cpr_panels(cpr, labels, names, slab_mm=slab_mm, window=window, height_px=height_px)
    gutter, gap, top = 60, 6, 28
    height = max(p.shape[0] for _, p in panels) + top
    width = gutter + sum(p.shape[1] + gap for _, p in panels)
    out = np.zeros((height, width, 3), np.uint8)
    x = gutter
    for title, p in panels:
        out[top : top + p.shape[0], x : x + p.shape[1]] = p
        _text(out, title, x + 2, 4, (230, 230, 230), 11)
        x += p.shape[1] + gap
    for name, row, colour in marks:
        y = top + row
        out[max(top, y - 1) : y + 1, gutter - 10 : gutter - 2] = colour
        _text(out, name, 4, y - 8, colour, 13)
    if path is not None:
        from .offscreen import _write_png

        with atomic_path(path) as tmp:
            _write_png(tmp, out)
    return out


def straightened_png(img, levels, path, *, width_mm=120.0, height_px=800):
    """Straighten ``img`` along the canal of ``levels`` and write :func:`cpr_png` (``render_png``'s
    ``view="cpr"``). Returns the RGB pixels."""
    from ..measure import straighten

    if levels is None:
        raise ParameterError('view="cpr" needs labels: the levels (or spine mask) whose canal is followed')
    cpr = straighten(img, levels, width_mm=width_mm)
    return cpr_png(cpr, path, levels, height_px=height_px)


@dataclass(frozen=True, eq=False)
class CprPanel:
    """One straightened plane (sagittal or coronal, thin or a slab) as one picture, with the level
    names in a gutter on its left, and the map between its pixels and the straightened image's mm:
    the viewer's CPR panel.

    Attributes
    ----------
    rgb : ndarray (height, width, 3) uint8
        The picture: the names' gutter (``gutter_px`` wide), then the plane (superior up;
        anterior left in a sagittal plane, the patient's right left in a coronal one).
    gutter_px : int
        Width of the names' gutter, left of the plane.
    labels : ndarray (height, width - gutter_px) or None
        The level value under each pixel of the plane's middle (0 off the levels).
    marks : list of (value, name, row, RGB)
        Each level's label value, name and the row of its body's middle (rows from the top).
    across_mm : (float, float)
        The straightened image's coordinate along the columns (y, front-back, in a sagittal
        plane; x, left-right, in a coronal one) of the first and last column.
    z_mm : (float, float)
        z (arc length) of the plane's first (top) and last row.
    plane, slab : str
        One of :data:`PLANES` and of :data:`SLABS`.
    through_mm : float
        The plane's own coordinate: x of a sagittal plane (0, the canal's centre), y of a coronal
        one (the bodies' middle).
    """

    rgb: np.ndarray
    gutter_px: int
    labels: np.ndarray | None
    marks: list
    across_mm: tuple
    z_mm: tuple
    plane: str = "sagittal"
    slab: str = "thin"
    through_mm: float = 0.0

    @property
    def y_mm(self) -> tuple:
        """A sagittal panel's :attr:`across_mm` (its columns run front to back)."""
        if self.plane != "sagittal":
            raise ParameterError("y_mm: a coronal panel's columns run along x (across_mm)")
        return self.across_mm

    @property
    def plane_shape(self) -> tuple:
        """(rows, columns) of the plane (the picture less its gutter)."""
        return self.rgb.shape[0], self.rgb.shape[1] - self.gutter_px

    def to_cpr_mm(self, column, row) -> np.ndarray:
        """The straightened (x, y, z) mm at a pixel of the picture (column from the left, row from
        the top; fractions allowed), in the plane's middle (x = 0 in a sagittal plane). A column
        in the gutter is taken as the plane's first."""
        rows, columns = self.plane_shape
        u = np.clip((float(column) - self.gutter_px) / max(columns - 1, 1), 0.0, 1.0)
        v = np.clip(float(row) / max(rows - 1, 1), 0.0, 1.0)
        across = self.across_mm[0] + u * (self.across_mm[1] - self.across_mm[0])
        z = self.z_mm[0] + v * (self.z_mm[1] - self.z_mm[0])
        if self.plane == "sagittal":
            return np.array([self.through_mm, across, z])
        return np.array([across, self.through_mm, z])

    def to_pixel(self, cpr_mm) -> tuple:
        """The (column, row) of the picture showing straightened (x, y, z) mm (the coordinate across
        the plane is ignored)."""
        rows, columns = self.plane_shape
        x, y, z = (float(c) for c in cpr_mm)
        across = y if self.plane == "sagittal" else x
        u = (across - self.across_mm[0]) / (self.across_mm[1] - self.across_mm[0])
        v = (z - self.z_mm[0]) / (self.z_mm[1] - self.z_mm[0])
        return self.gutter_px + u * (columns - 1), v * (rows - 1)

    def marked(self, row, colour=(255, 220, 0)) -> np.ndarray:
        """A copy of :attr:`rgb` with a line across the plane at ``row`` (where the viewer's
        slices cross the column)."""
        rgb = self.rgb.copy()
        r = int(round(float(row)))
        if 0 <= r < rgb.shape[0]:
            rgb[max(0, r - 1) : r + 1, self.gutter_px :] = colour
        return rgb

    def label_at(self, column, row) -> int:
        """The level value under a pixel of the plane (0 off the levels, in the gutter or outside)."""
        if self.labels is None:
            return 0
        c, r = int(round(float(column))) - self.gutter_px, int(round(float(row)))
        if 0 <= r < self.labels.shape[0] and 0 <= c < self.labels.shape[1]:
            return int(self.labels[r, c])
        return 0


def cpr_panel(
    cpr,
    labels=None,
    names=None,
    *,
    plane="sagittal",
    slab="thin",
    slab_mm=SLAB_MM,
    window=WINDOW_HU,
    height_px=600,
) -> CprPanel:
    """One straightened plane with each level's outline and name: the viewer's CPR panel.

    Parameters
    ----------
    cpr, labels, names, slab_mm, window, height_px
        As for :func:`cpr_panels`. A sagittal plane reads only the few mm of ``cpr`` across the
        canal that its slab needs; a coronal one needs ``cpr`` as wide as the bodies (about
        120 mm left-right).
    plane : {"sagittal", "coronal"}
    slab : {"thin", "mip", "average"}
        The plane itself, or the maximum or the mean over ``slab_mm`` across it.

    Returns
    -------
    CprPanel
        The picture and the map between its pixels and ``cpr``'s mm.
    """
    if not (np.isfinite(slab_mm) and slab_mm > 0):
        raise ParameterError(f"slab_mm must be a positive thickness in mm, got {slab_mm!r}")
    nx, ny, nz = cpr.image.dimensions
    sz = cpr.image.spacing[2]
    lab, names = _labels(cpr, labels, names)
    values, plane_labels, step, across, through = _cut(cpr, lab, plane, slab, slab_mm)
    scale = height_px / (nz * sz)  # pixels per mm
    zoom = (sz * scale, step * scale)
    grey = ndimage.zoom(values[::-1].astype(np.float32), zoom, order=1)
    g = np.clip((grey - window[0]) / (window[1] - window[0]) * 255.0, 0, 255).astype(np.uint8)
    picture = np.repeat(g[..., None], 3, axis=2)
    from ..segment.levels.result import level_colours

    colours = level_colours(names) if names else {}
    big = None
    if plane_labels is not None:
        big = ndimage.zoom(plane_labels[::-1], zoom, order=0)
        edge = (big != ndimage.grey_erosion(big, size=3)) & (big > 0)
        for value, colour in colours.items():
            picture[edge & (big == value)] = (np.array(colour) * 255).astype(np.uint8)
    gutter = 60
    rgb = np.zeros((picture.shape[0], gutter + picture.shape[1], 3), np.uint8)
    rgb[:, gutter:] = picture
    rows = picture.shape[0]
    marks = []
    if plane_labels is not None:
        for value in sorted(colours):
            z = np.nonzero(lab == value)[0]
            if z.size:
                row = int(round((nz - 1 - np.median(z)) * (rows - 1) / max(nz - 1, 1)))
                colour = tuple(int(255 * c) for c in colours[value])
                marks.append((int(value), str(names[value] or value), row, colour))
                rgb[max(0, row - 1) : row + 1, gutter - 10 : gutter - 2] = colour
                _text(rgb, marks[-1][1], 4, row - 8, colour, 13)
    z0 = float(cpr.image.origin[2])
    return CprPanel(
        rgb=rgb,
        gutter_px=gutter,
        labels=big,
        marks=marks,
        across_mm=across,
        z_mm=(z0 + (nz - 1) * sz, z0),
        plane=plane,
        slab=slab,
        through_mm=float(through),
    )


def png_bytes(pixels: np.ndarray) -> bytes:
    """RGB pixels (height, width, 3) as the bytes of a PNG file (nothing written to disk)."""
    from vtkmodules.util.numpy_support import numpy_to_vtk, vtk_to_numpy
    from vtkmodules.vtkIOImage import vtkPNGWriter

    height, width = pixels.shape[:2]
    data = vtkImageData()
    data.SetDimensions(width, height, 1)
    flat = np.ascontiguousarray(pixels[::-1]).reshape(-1, pixels.shape[2])
    data.GetPointData().SetScalars(numpy_to_vtk(flat, deep=True))
    writer = vtkPNGWriter()
    writer.WriteToMemoryOn()
    writer.SetInputData(data)
    writer.Write()
    return vtk_to_numpy(writer.GetResult()).tobytes()


def _labels(cpr, labels, names):
    if labels is None:
        return None, {}
    from ..measure._input import label_array

    array, given = label_array(labels, cpr.source, "labels")
    names = dict(given or {}) if names is None else dict(names)
    for value in np.unique(array):
        if value and int(value) not in names:
            names[int(value)] = str(int(value))
    lab = np.asarray(cpr.resample(array).active_scalars)
    nx, ny, nz = cpr.image.dimensions
    return lab.reshape(nz, ny, nx), names


def _text(out, text, x, y, colour, size):
    """Draw ``text`` into ``out`` (RGB) with its top-left corner at (x, y) pixels."""
    prop = vtkTextProperty()
    prop.SetFontSize(size)
    prop.SetColor(*(c / 255.0 for c in colour))
    prop.SetBold(True)
    image = vtkImageData()
    renderer = vtkTextRenderer.GetInstance()
    if renderer is None or not renderer.RenderString(prop, text, image, [0, 0], 96):
        return
    w, h, _ = image.GetDimensions()
    rgba = vtk_to_numpy(image.GetPointData().GetScalars()).reshape(h, w, 4)[::-1]
    rows, cols = np.nonzero(rgba[..., 3])
    if rows.size == 0:
        return
    rgba = rgba[rows.min() : rows.max() + 1, cols.min() : cols.max() + 1]
    y0, x0 = max(0, y), max(0, x)
    h, w = min(rgba.shape[0], out.shape[0] - y0), min(rgba.shape[1], out.shape[1] - x0)
    if h <= 0 or w <= 0:
        return
    alpha = rgba[:h, :w, 3:4] / 255.0
    region = out[y0 : y0 + h, x0 : x0 + w]
    region[:] = (alpha * rgba[:h, :w, :3] + (1 - alpha) * region).astype(np.uint8)
