"""Pictures of the straightened spine: its sagittal and coronal planes, each as a thin plane, a
maximum-intensity slab and an average slab, with the level names beside them, as one PNG.

The planes are cut from :attr:`~spinevtk.measure.StraightenedSpine.image` (no rendering window:
the pixels are composed with numpy and the names rasterised by VTK's FreeType text renderer), so it
works without a GPU and in a second or so."""

from __future__ import annotations

import numpy as np
import vtkmodules.vtkRenderingFreeType  # noqa: F401  (registers the FreeType text renderer)
from scipy import ndimage
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonDataModel import vtkImageData
from vtkmodules.vtkRenderingCore import vtkTextProperty, vtkTextRenderer

from .._files import atomic_path
from ..errors import ParameterError

__all__ = ["cpr_png", "cpr_panels", "straightened_png"]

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
    hu = np.asarray(cpr.image["HU"]).reshape(nz, ny, nx)
    lab, names = _labels(cpr, labels, names)
    coronal_y = ny // 2
    if lab is not None:  # the coronal planes through the bodies' middle, in front of the canal
        zz, yy, xx = np.nonzero(lab)
        front = yy < ny // 2 - int(round(3.0 / sy))
        if front.any():
            coronal_y = int(np.median(yy[front]))
    half_x, half_y = max(0, int(round(slab_mm / (2 * sx)))), max(0, int(round(slab_mm / (2 * sy))))
    sag = hu[:, :, nx // 2 - half_x : nx // 2 + half_x + 1]
    cor = hu[:, max(0, coronal_y - half_y) : coronal_y + half_y + 1, :]
    planes = [
        ("sagittal", hu[:, :, nx // 2], sy, None if lab is None else lab[:, :, nx // 2]),
        (f"MIP {slab_mm:g} mm", sag.max(axis=2), sy, None),
        (f"average {slab_mm:g} mm", sag.mean(axis=2), sy, None),
        ("coronal", hu[:, coronal_y, :], sx, None if lab is None else lab[:, coronal_y, :]),
        (f"MIP {slab_mm:g} mm", cor.max(axis=1), sx, None),
        (f"average {slab_mm:g} mm", cor.mean(axis=1), sx, None),
    ]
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
