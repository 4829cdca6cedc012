"""The entry point, :func:`segment_spine`: it checks the input and the options, runs the method
asked for, looked up by name in ``_METHODS``, and wraps the mask in a :class:`Segmentation`. A new
method is a module with a function of the same signature as :func:`~spinevtk.segment.paper._paper`
and one entry in ``_METHODS``; the per-method defaults of ``structure`` and ``fill_holes`` are set in
:meth:`~spinevtk.segment._input._Options.check`. A method may return a fifth item, the result's
``confidence``."""

from __future__ import annotations

from ..errors import ParameterError
from ._input import _apply_roi, _Options, _output, _Timer, _Volume, _warn
from .bone import _bone
from .paper import _paper
from .result import Segmentation
from .spine import _spine, spine_parameters

_METHODS = {"spine": _spine, "bone": _bone, "paper": _paper}
"""Method name -> ``f(values, inside, vol, offset, opts, timer, log)`` returning
``(box and mask or None, Threshold, components, kept[, confidence])``."""

METHODS = tuple(_METHODS)


def segment_spine(
    img, method="spine", *, connectivity=1, structure=None, roi=None, threshold=None, fill_holes=None
) -> Segmentation:
    """Segment the spine of a CT volume.

    Parameters
    ----------
    img : pyvista.ImageData or ndarray
        The volume in HU (active point scalars of an ImageData, as from
        :func:`~spinevtk.read_dicom`), or an array of shape (nz, ny, nx) (then spacing 1 mm,
        origin 0, identity direction). Any real dtype. NaN and +-inf voxels are left out of the
        histogram and never pass the threshold; like any other one-voxel hole, the closing or
        the hole filling may still cover them.
    method : {"spine", "bone", "paper"}
        ``"spine"`` (default): the vertebral column and nothing else (vertebral bodies with
        their cancellous bone, posterior elements, sacrum, coccyx), found from the spinal canal
        on real CT with the pelvis, ribs, femurs and contrast-filled vessels left out; an empty
        mask and a warning when there is no column (see :mod:`spinevtk.segment.spine`). The
        intervertebral discs between the bodies' endplates are in this mask where they are as
        bright as the bodies' cancellous bone; :func:`~spinevtk.label_vertebrae`, which finds
        the discs' planes, gives the column without them as its result's ``spine``.
        ``"bone"``: all bone of the component(s) that straddle the body's midline in its back
        half, with whatever is fused to them at the threshold (on a real abdomen CT: the
        column with the pelvis and ribs; on the phantom, the vertebrae). ``"paper"``: the
        paper's pipeline exactly (on a body CT this is the body; see
        :mod:`spinevtk.segment.paper`).
    connectivity : {1, 2, 3}
        Neighbourhood of the connected components, as in :func:`scipy.ndimage.generate_binary_structure`
        (1: 6 faces, the default of :func:`scipy.ndimage.label`; 2: 18; 3: 26). "bone" and
        "paper" only, as are ``structure``, ``threshold`` and ``fill_holes``: "spine" sizes its
        own steps in mm and raises a ParameterError naming any of them that is given.
    structure : array_like of bool, optional
        3-D structuring element of the opening and closing, array order (z, y, x). Default for
        "paper": ``np.ones((3, 3, 3))`` (eq. 5). Default for "bone": 3 voxels along each axis
        whose spacing is at most 1.5 mm and 1 voxel along coarser axes, so the element stays
        about 2-4.5 mm wide on thick-slice CT instead of 9 mm along z.
    roi : tuple of 3 slices, or bool array / ImageData of the image's shape, optional
        Region of interest: (z, y, x) index slices, or a mask (nonzero = inside). Only voxels
        inside it are thresholded (the histogram, eq. 2's range and Otsu use only them) and
        only they can be in the mask.
    threshold : float or (float, float), optional
        ``method="bone"`` only, in HU. A number: a plain threshold (floor = dense-bone level).
        A pair (floor, dense): both levels. Default: the floor is 150 HU and the dense level is
        Otsu's threshold on the voxels at or above it.
    fill_holes : bool, optional
        Fill the cavities of the mask (3-D, the volume's faces count as outside, as in
        :func:`scipy.ndimage.binary_fill_holes`). Default True for "bone", False for "paper".

    Returns
    -------
    Segmentation
        The mask (uint8 ImageData with the input's geometry), threshold, component counts,
        per-step timings and warnings; for "spine" also ``confidence`` (the canal's tracked
        length, the fraction of slices with the column). An empty result (a warning says why)
        is returned for a constant volume, a volume without finite values, when nothing survives
        a step, or ("spine") when no spinal canal runs along the scan.

    Raises
    ------
    ParameterError
        If an argument is not one of the documented values (the message names it).

    Notes
    -----
    The Notes below are about ``method="bone"``; ``"spine"`` is described step by step in
    :mod:`spinevtk.segment.spine`.

    *Bone threshold.* Voxels at or above the floor (150 HU) are bone; at the edge of dense
    cortical bone, blur makes a rim of voxels outside the bone cross the floor, so where a voxel
    is below the dense level it must also have all its in-plane neighbours at or above the floor
    (an erosion of the floor mask by the default element's in-plane part). The dense level
    (Otsu on the voxels >= the floor) lands halfway between soft tissue and cortical bone,
    where a blurred edge crosses the true surface.

    *Choosing the column.* The body is the largest component of the voxels above -500 HU
    (on a coarse grid); components whose centre lies outside it (the CT table, across its air
    gap) are dropped, and so are wide flat ones (a table touching the body). The column is the
    components that straddle the body's left-right midline in its posterior half (in LPS
    patient coordinates: x left, y posterior), together with those whose centre lies inside the
    in-plane box of these (detached processes). Ribs, the iliac wings and the sternum are
    lateral or anterior, so they are not chosen; bones fused to the column at the threshold
    (ribs at their joints) are kept.

    *Borders.* The opening treats voxels outside the volume as background (scipy's default).
    The closing is computed on the mask padded with background as wide as the element's radius,
    so it never removes voxels (closing is extensive); scipy's ``binary_closing`` without
    padding erodes the mask where it touches the volume's border (for a body CT, the first and
    last slices of the body), which is an artefact of the array's end, not of the anatomy.

    Examples
    --------
    >>> from spinevtk.data import spine_phantom
    >>> from spinevtk.segment import segment_spine, dice
    >>> img, truth = spine_phantom((24, 128, 128), spacing=(3.0, 3.0, 3.0))
    >>> seg = segment_spine(img)
    >>> seg.mask.dimensions == img.dimensions
    True
    >>> dice(seg.mask, truth) > 0.9
    True
    >>> seg.confidence["found"]
    True
    """
    timer, log = _Timer(), []
    with timer.step("input"):
        method = _check_method(method)
        vol = _Volume.from_input(img)
        values, inside, offset = _apply_roi(vol, roi)
        opts, notes = _Options.check(
            method, vol, values.shape, connectivity, structure, threshold, fill_holes
        )
    for note in notes:
        _warn(log, note)
    mask_box, thr, ncomp, kept, *extra = _METHODS[method](values, inside, vol, offset, opts, timer, log)
    with timer.step("output"):
        mask = _output(vol, mask_box, offset)
    timer.times["total"] = sum(timer.times.values())
    parameters = spine_parameters() if method == "spine" else opts.as_dict()
    return Segmentation(
        mask=mask,
        method=method,
        threshold=thr,
        components=ncomp,
        kept=kept,
        timings=timer.times,
        warnings=log,
        parameters=parameters,
        confidence=extra[0] if extra else None,
    )


def _check_method(method):
    if method not in METHODS:
        raise ParameterError(f"segment_spine: method must be one of {METHODS}, got {method!r}")
    return method
