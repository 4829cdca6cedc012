"""SpineVolume: a vtkVolume on VTK's GPU ray caster with a mode plugin, a transfer function and
exact empty-space skipping."""

from __future__ import annotations

import warnings

import numpy as np
import pyvista as pv
from vtkmodules.util.misc import calldata_type
from vtkmodules.vtkCommonCore import VTK_STRING, vtkCommand
from vtkmodules.vtkCommonDataModel import vtkImageData, vtkPiecewiseFunction
from vtkmodules.vtkRenderingCore import vtkColorTransferFunction, vtkVolume, vtkVolumeProperty
from vtkmodules.vtkRenderingVolumeOpenGL2 import vtkOpenGLGPUVolumeRayCastMapper

from ..errors import ParameterError, RenderError
from ..transfer import TransferFunction
from . import glsl
from .brick_leaping import SAMPLER_UNIFORM, BrickLeapTexture, brick_codes
from .modes import COMMON_PARAMETERS, Mode, Parameter, get_mode
from .preintegration import integral_tables, margin_entries
from .skipping import BrickRanges, level_codes, mask_codes
from .texture_limit import fit_texture_limit

__all__ = ["SpineVolume", "add_volume"]

_SKIP_CHOICES = ("auto", "mask", "off")
_SAMPLING_ONLY = {"step_size", "image_sample_distance"}  # set on the mapper alone (see _apply_sampling)
_EDGE_WEIGHT = next(p for p in COMMON_PARAMETERS if p.name == "edge_weight")
_BLEND = {
    "composite": "SetBlendModeToComposite",
    "maximum": "SetBlendModeToMaximumIntensity",
    "average": "SetBlendModeToAverageIntensity",
}


class SpineVolume:
    """A volume-rendered image, ready to add to any VTK renderer or PyVista plotter.

    Parameters
    ----------
    image : pyvista.ImageData
        The volume (its active point scalars, e.g. "HU" from :func:`spinevtk.read_dicom`). It is
        uploaded as it is (int16 stays int16) and is not copied.
    tf : str or TransferFunction
        A preset name (:func:`spinevtk.transfer_presets`) or a transfer function.
    mode : str
        A registered rendering mode (:func:`spinevtk.modes`).
    mask : pyvista.ImageData or ndarray, optional
        A segmentation with the image's dimensions (non-zero inside); needed for ``skip="mask"``.
    skip : {"auto", "mask", "off"}
        "auto" leaps over space the transfer function shows nothing in (exact: the picture does
        not change); "mask" renders only inside ``mask`` (the paper's focus rendering), leaping
        over the rest; "off" samples everywhere.
    preintegrate : bool
        Pre-integrated transfer functions (:mod:`spinevtk.render.preintegration`): each ray
        segment gets the opacity and colour of every value between its two samples, so large
        steps keep thin opacity peaks; composite modes only (mip and aip ignore it).
    max_texture_size : int, optional
        Largest side, in voxels, of the texture sent to the GPU. By default the OpenGL limit
        (asked only for an image longer than 2048 voxels on a side). A longer image is rendered
        from a block-averaged copy that fits, with a SpinevtkWarning; ``image`` then holds the copy.
    **params
        Any parameter of the mode or of :data:`spinevtk.render.modes.COMMON_PARAMETERS`.

    Attributes
    ----------
    actor : vtkVolume
        Add it to a renderer: ``renderer.AddVolume(vol.actor)``.
    mapper : vtkOpenGLGPUVolumeRayCastMapper
    property : vtkVolumeProperty

    Examples
    --------
    >>> img, truth = sv.data.spine_phantom(shape=(20, 128, 128))     # doctest: +SKIP
    >>> vol = sv.SpineVolume(img, tf="ct-bone", mode="toon", levels=4)  # doctest: +SKIP
    >>> vol.set(mode="pbr", roughness=0.3)                            # doctest: +SKIP
    """

    def __init__(
        self,
        image: pv.ImageData,
        tf="spine",
        mode: str = "phong",
        mask=None,
        skip: str = "auto",
        max_texture_size: int | None = None,
        preintegrate: bool = False,
        **params,
    ):
        if not isinstance(image, vtkImageData) or image.GetPointData().GetScalars() is None:
            raise ParameterError("image must be a pyvista.ImageData with active point scalars")
        self.image = image if isinstance(image, pv.ImageData) else pv.wrap(image)
        if np.asarray(self.image.active_scalars).ndim != 1:
            raise ParameterError("image: the renderer needs one scalar component")
        if max_texture_size is not None and (
            not isinstance(max_texture_size, (int, np.integer)) or max_texture_size < 2
        ):
            raise ParameterError(f"max_texture_size must be an integer >= 2, got {max_texture_size!r}")
        mask, levels = (None, None) if mask is None else _mask_and_levels(mask, self.image.dimensions)
        self.image, self._mask = fit_texture_limit(self.image, mask, max_texture_size)
        self._level_codes = None  # texture codes of a level map, for the modes that colour levels
        if levels is not None:
            if self._mask.shape != levels.shape:  # reduced to fit the texture limit: nearest level
                steps = [-(-n // m) for n, m in zip(levels.shape, self._mask.shape)]
                levels = levels[:: steps[0], :: steps[1], :: steps[2]][
                    tuple(slice(0, m) for m in self._mask.shape)
                ]
            self._level_codes = level_codes(levels)
        values = np.asarray(self.image.active_scalars)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN: said below
            low, high = float(np.nanmin(values)), float(np.nanmax(values))
        if np.isnan(low):
            raise ParameterError("image: every value is NaN; there is nothing to render")
        if not (np.isfinite(low) and np.isfinite(high)):
            raise ParameterError(
                f"image: holds infinite values ({low:g} .. {high:g}); replace them first, "
                "e.g. with numpy.nan_to_num"
            )
        if high <= low:
            # VTK normalises the texture by the data range: a constant volume would divide by
            # zero and render black. One corner voxel of a copy is moved instead.
            self.image = self.image.copy()
            values = np.asarray(self.image.active_scalars)
            values[0] = _next_value(values.dtype, low)
            low, high = float(np.min(values)), float(np.max(values))
        self.scalar_range = (low, high)
        self._brick_ranges: BrickRanges | None = None  # made when skipping first needs them
        self._mask_bricks = None  # bricks holding a voxel of the mask (skip="mask")
        self._occupied = None  # the bricks that may show, for the codes uploaded last

        self.mapper = vtkOpenGLGPUVolumeRayCastMapper()
        self.mapper.SetInputData(self.image)
        self.mapper.AutoAdjustSampleDistancesOff()
        self.property = vtkVolumeProperty()
        self.property.SetInterpolationTypeToLinear()
        self._color_function = vtkColorTransferFunction()
        self._opacity_function = vtkPiecewiseFunction()
        self.property.SetColor(self._color_function)
        self.property.SetScalarOpacity(self._opacity_function)
        self.actor = vtkVolume()
        self.actor.SetMapper(self.mapper)
        self.actor.SetProperty(self.property)
        self.errors: list[str] = []  # what VTK reported while rendering (shader compile errors)
        self.mapper.AddObserver(vtkCommand.ErrorEvent, _error_recorder(self.errors))
        self._mask_image = None  # per-voxel mask codes, only for scenes that need them
        self._mask_image_key = None
        self._bricks = BrickLeapTexture(
            self.mapper, self.actor, self.actor.GetShaderProperty().GetFragmentCustomUniforms()
        )
        self._writing_functions = False
        self._values: dict[str, float] = {p.name: p.default for p in COMMON_PARAMETERS}
        self._explicit: set[str] = set()  # parameters the user set: they survive mode switches
        self._mode: Mode | None = None
        self._lens: dict | None = None
        self._light = None
        self._skip = None
        self._tf = None
        self._preintegrate = False
        self.set(tf=tf, mode=mode, skip=skip, preintegrate=preintegrate, **params)

    # ------------------------------------------------------------------ public
    @property
    def mode(self) -> Mode:
        return self._mode

    @property
    def transfer_function(self) -> TransferFunction:
        return self._tf

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        """Every parameter the current mode accepts (its own, the lens mode's, then the common ones)."""
        own = self._mode.parameters
        names = {p.name for p in own}
        lens = tuple(p for p in (self._lens["mode"].parameters if self._lens else ()) if p.name not in names)
        names |= {p.name for p in lens}
        return own + lens + tuple(p for p in COMMON_PARAMETERS if p.name not in names)

    def get(self, name: str) -> float:
        """Current value of a parameter."""
        self._parameter(name)
        return self._values[name]

    @property
    def preintegrate(self) -> bool:
        return self._preintegrate

    def set(self, *, mode=None, tf=None, skip=None, preintegrate=None, **params) -> None:
        """Change the mode, transfer function, skipping, pre-integration or parameters; effective
        on the next render.

        A mode change or turning pre-integration on or off rebuilds the shader once; parameters
        and transfer functions only set uniforms, textures or VTK properties.
        """
        if preintegrate is not None and not isinstance(preintegrate, (bool, np.bool_)):
            raise ParameterError(f"preintegrate must be True or False, got {preintegrate!r}")
        if preintegrate is not None and bool(preintegrate) != self._preintegrate:
            self._preintegrate = bool(preintegrate)
            if self._mode is not None and mode is None:
                self._apply_mode(self._mode)
        if mode is not None and not isinstance(mode, (str, Mode)):
            raise ParameterError(f"mode must be a mode name or a Mode, got {mode!r}")
        if tf is not None and not isinstance(tf, (str, TransferFunction)):
            raise ParameterError(f"tf must be a preset name or a TransferFunction, got {tf!r}")
        if mode is not None and (self._mode is None or mode != self._mode.name):
            self._apply_mode(get_mode(mode) if isinstance(mode, str) else mode)
        if skip is not None:
            if skip not in _SKIP_CHOICES:
                raise ParameterError(f"skip must be one of {_SKIP_CHOICES}, got {skip!r}")
            if skip == "mask" and self._mask is None:
                raise ParameterError("skip='mask' needs mask= (a segmentation of the image)")
            if skip != self._skip:
                self._skip = skip
                self._apply_mode(self._mode)
        for name, value in params.items():
            self._values[name] = self._parameter(name).check(value)
            self._explicit.add(name)
        if tf is not None:
            self._tf = TransferFunction.preset(tf) if isinstance(tf, str) else tf.copy()
        if tf is None and params and set(params) <= _SAMPLING_ONLY and not self._preintegrate:
            self._apply_sampling()  # the viewer's level of detail, every moving frame: no TF work
        elif tf is not None or params:
            self._apply_values()

    def check(self) -> None:
        """Raise RenderError if VTK reported an error (e.g. a shader that failed to compile)."""
        if self.errors:
            lines = [line.strip() for line in self.errors[0].strip().splitlines() if line.strip()]
            self.errors.clear()
            raise RenderError(f"mode {self._mode.name!r}: VTK could not render: {lines[-1]}")

    # ----------------------------------------------------------------- private

    def _parameter(self, name: str) -> Parameter:
        for parameter in self.parameters:
            if parameter.name == name:
                return parameter
        names = ", ".join(p.name for p in self.parameters)
        raise ParameterError(f"mode {self._mode.name!r} has no parameter {name!r}; it has: {names}")

    def set_lens(
        self,
        center=None,
        radius=None,
        mode=None,
        context_opacity=None,
        context_saturation=None,
        edge_weight=None,
    ) -> None:
        """A magic lens: inside a sphere (patient mm) ``mode`` draws, outside the main mode, faded.

        ``edge_weight`` is the edge enhancement inside the lens (by default the lens mode's: 0.6
        for "edge"); outside, the volume's own ``edge_weight`` applies. Moving or resizing the
        lens only sets uniforms; turning it on, or changing its mode, rebuilds the shader once.
        The main mode must shade samples itself (every mode but the VTK-native phong, mip and aip).
        """
        lens = dict(
            self._lens
            or {
                "mode": self._mode,
                "center": tuple(self.image.center),
                "radius": 0.25 * min(np.ptp(np.reshape(self.image.bounds, (3, 2)), axis=1)),
                "context_opacity": 0.25,
                "context_saturation": 0.0,
            }
        )
        rebuild = self._lens is None
        if mode is not None:
            lens["mode"], rebuild = (get_mode(mode) if isinstance(mode, str) else mode), True
        if rebuild and edge_weight is None:
            lens["edge_weight"] = lens["mode"].default(_EDGE_WEIGHT)
        if center is not None:
            lens["center"] = vec3(center, "center")
        for key, value in (
            ("radius", radius),
            ("context_opacity", context_opacity),
            ("context_saturation", context_saturation),
            ("edge_weight", edge_weight),
        ):
            if value is not None:
                try:
                    lens[key] = float(value)
                except (TypeError, ValueError):
                    raise ParameterError(f"{key} must be a number, got {value!r}") from None
        if self._mode.shade is None or lens["mode"].shade is None:
            raise ParameterError(
                f"the magic lens needs modes that shade samples themselves; {self._mode.name!r} or "
                f"{lens['mode'].name!r} is drawn by VTK's own code (phong, mip, aip)"
            )
        if (
            not (np.isfinite(lens["radius"]) and lens["radius"] > 0)
            or not 0 <= lens["context_opacity"] <= 1
            or not 0 <= lens["context_saturation"] <= 1
            or not 0 <= lens["edge_weight"] <= 1
        ):
            raise ParameterError(
                "the lens radius must be a positive number of mm, context_opacity, "
                "context_saturation and edge_weight in [0, 1]"
            )
        self._lens = lens
        if rebuild:
            self._apply_mode(self._mode)
        else:
            self._apply_lens_uniforms()

    def clear_lens(self) -> None:
        if self._lens is not None:
            self._lens = None
            self._apply_mode(self._mode)

    @property
    def lens(self) -> dict | None:
        """The lens settings (mode given by name), or None."""
        return None if self._lens is None else {**self._lens, "mode": self._lens["mode"].name}

    def set_light(self, direction=None) -> None:
        """Light from ``direction`` (a world vector toward the light) in the modes spinevtk shades;
        None: a headlight from the viewer (the default)."""
        uniforms = self.actor.GetShaderProperty().GetFragmentCustomUniforms()
        if direction is None:
            uniforms.SetUniformf("u_light_custom", 0.0)
            uniforms.SetUniform3f("u_light_direction", [0.0, 0.0, 1.0])  # declared, unused
        else:
            direction = np.asarray(vec3(direction, "direction"))
            if np.linalg.norm(direction) == 0:
                raise ParameterError("direction must not be the zero vector")
            uniforms.SetUniformf("u_light_custom", 1.0)
            uniforms.SetUniform3f("u_light_direction", list(direction / np.linalg.norm(direction)))
        self._light = None if direction is None else tuple(direction / np.linalg.norm(direction))

    def _apply_lens_uniforms(self) -> None:
        if self._lens is None:
            return
        uniforms = self.actor.GetShaderProperty().GetFragmentCustomUniforms()
        uniforms.SetUniform3f("u_lens_center", list(self._lens["center"]))
        uniforms.SetUniformf("u_lens_radius", self._lens["radius"])
        uniforms.SetUniformf("u_lens_context_opacity", self._lens["context_opacity"])
        uniforms.SetUniformf("u_lens_context_saturation", self._lens["context_saturation"])
        uniforms.SetUniformf("u_lens_edge_weight", self._lens["edge_weight"])

    def _apply_mode(self, mode: Mode) -> None:
        self._mode = mode
        lens = self._lens["mode"] if getattr(self, "_lens", None) else None
        if lens is not None and mode.shade is None:
            self._lens, lens = None, None  # a VTK-native mode cannot carry the lens
        for parameter in self.parameters:  # the new mode's defaults, where the user set nothing
            if parameter.name not in self._explicit:
                self._values[parameter.name] = mode.default(parameter)
        getattr(self.mapper, _BLEND[mode.blend])()
        self.property.SetShade(bool(mode.vtk_shading or (lens is not None and lens.vtk_shading)))
        shader = self.actor.GetShaderProperty()
        shader.ClearAllFragmentShaderReplacements()
        if mode.uses_mask and self._mask is None:
            raise ParameterError(f"mode {mode.name!r} colours the segmentation: pass mask=")
        leaping = self._leaps(mode)
        for replacement in glsl.replacements(
            mode, leaping, lens, self._preintegrate, mask_codes=self._uses_mask_codes(mode)
        ):
            shader.AddFragmentShaderReplacement(*replacement)
        uniforms = shader.GetFragmentCustomUniforms()
        uniforms.RemoveAllUniforms()
        uniforms.SetUniform3f("u_volumeDimensions", [float(n) for n in self.image.dimensions])
        if leaping:
            uniforms.SetUniformi(SAMPLER_UNIFORM, 0)  # the unit, set around each draw
            uniforms.SetUniformf("u_brick_size", float(self._ranges().brick))
            uniforms.SetUniform3f("u_brick_grid", [float(n) for n in self._ranges().minimum.shape[::-1]])
        self._update_mask_input(mode)
        # a gradient along the image axes to the data frame: the inverse transpose of the direction
        # (GLSL reads the 9 numbers column by column, i.e. this matrix's inverse, row by row)
        to_data = np.linalg.inv(np.asarray(self.image.direction_matrix, dtype=float))
        uniforms.SetUniformMatrix3x3("u_gradient_to_data", [float(v) for v in to_data.reshape(-1)])
        self.set_light(getattr(self, "_light", None))
        uniforms.SetUniformf("u_lens_edge_weight", 0.0)  # declared for spinevtk_edges; a lens sets it
        self._apply_lens_uniforms()
        if self._tf is not None:
            self._apply_values()

    def _apply_values(self) -> None:
        values = self._values
        uniforms = self.actor.GetShaderProperty().GetFragmentCustomUniforms()
        for parameter in self.parameters:  # python-side ones too: shaders may read them (u_ambient)
            uniforms.SetUniformf(parameter.uniform, float(values[parameter.name]))
        spacing = min(self.image.spacing)
        self._apply_sampling()
        self.property.SetAmbient(values["ambient"])
        self.property.SetDiffuse(values["diffuse"])
        self.property.SetSpecular(values["specular"])
        self.property.SetSpecularPower(values["shininess"])
        self.property.SetScalarOpacityUnitDistance(spacing)
        tf = self._effective_tf()
        self._writing_functions = True  # observers of the VTK functions (an editor) see our own writes
        try:
            tf.update_vtk(self._color_function, self._opacity_function, self.scalar_range)
        finally:
            self._writing_functions = False
        if self._mode.blend == "average":  # average what the transfer function shows, every band
            visible = tf.visible_ranges(self.scalar_range) or [(0.0, 0.0)]
            low, high = min(r[0] for r in visible), max(r[1] for r in visible)
            self.mapper.SetAverageIPScalarRange(
                max(low, self.scalar_range[0]), min(high, self.scalar_range[1])
            )
        if self._preintegrate:
            tables = integral_tables(tf, self.scalar_range)
            uniforms.SetUniform1fv("u_preint", tables.size, [float(v) for v in tables.reshape(-1)])
            uniforms.SetUniformf("u_preint_distance", float(values["step_size"]))
        self._update_leap_map(tf)

    def _apply_sampling(self) -> None:
        """The ray step and the rays a pixel: the mapper's own settings, nothing derived from them
        (without pre-integration, whose tables hold the step)."""
        uniforms = self.actor.GetShaderProperty().GetFragmentCustomUniforms()
        for parameter in self.parameters:
            if parameter.name in _SAMPLING_ONLY:
                uniforms.SetUniformf(parameter.uniform, float(self._values[parameter.name]))
        self.mapper.SetSampleDistance(self._values["step_size"] * min(self.image.spacing))
        self.mapper.SetImageSampleDistance(self._values["image_sample_distance"])

    def _effective_tf(self) -> TransferFunction:
        """The transfer function in image units, with the density threshold applied."""
        tf = self._tf.in_units(self.scalar_range) if self._tf.units == "normalized" else self._tf.copy()
        threshold = self._values["density_threshold"]
        if threshold > 0:
            low, high = self.scalar_range
            tf = tf.with_opacity_below(low + threshold * (high - low))
        return tf

    def _leaps(self, mode: Mode) -> bool:
        return self._skip in ("auto", "mask") and mode.skip_rule != "none"

    def _uses_mask_codes(self, mode: Mode) -> bool:
        return self._skip == "mask" or mode.uses_mask

    def _ranges(self) -> BrickRanges:
        """Per-brick value ranges, computed once per image and only for a scene that skips."""
        if self._brick_ranges is None:
            nx, ny, nz = self.image.dimensions
            self._brick_ranges = BrickRanges(np.asarray(self.image.active_scalars).reshape(nz, ny, nx))
        return self._brick_ranges

    def _update_leap_map(self, tf: TransferFunction) -> None:
        """The brick codes for this transfer function: per brick, not per voxel."""
        mode = self._mode
        if not self._leaps(mode):
            self._bricks.set_codes(None)
            self._occupied = None
            return
        extra = margin_entries(self.scalar_range, _TABLE_ENTRIES) if self._preintegrate else 0.0
        occupied = self._ranges().occupied(_gpu_visible_ranges(tf, self.scalar_range, extra), mode.skip_rule)
        if self._skip == "mask":
            if self._mask_bricks is None:
                self._mask_bricks = self._ranges().has_mask(self._mask)
            occupied &= self._mask_bricks
        if self._occupied is None or not np.array_equal(occupied, self._occupied):
            self._bricks.set_codes(brick_codes(occupied))  # not when a drag leaves every brick as it was
        self._occupied = occupied

    def _update_mask_input(self, mode: Mode) -> None:
        """The mapper's mask input: per-voxel codes (skipping.mask_codes), only where the scene
        needs them; they do not depend on the transfer function, so they are built once."""
        keep = self._skip == "mask"
        mark = mode.uses_mask
        if not (keep or mark):
            self.mapper.SetMaskInput(None)
            self._mask_image = self._mask_image_key = None
            return
        if self._mask_image_key == (keep, mark):
            return
        mark_codes = (self._mask if self._level_codes is None else self._level_codes) if mark else None
        codes = mask_codes(keep=self._mask if keep else None, mark=mark_codes)
        self._mask_image = pv.ImageData(
            dimensions=self.image.dimensions,
            spacing=self.image.spacing,
            origin=self.image.origin,
            direction_matrix=self.image.direction_matrix,
        )
        self._mask_image.point_data["codes"] = codes.reshape(-1)
        self._mask_image_key = (keep, mark)
        self.mapper.SetMaskTypeToBinary()
        self.mapper.SetMaskInput(self._mask_image)


# VTK samples the opacity function into a table of at least 1024 entries over the scalar range
# (vtkOpenGLVolumeLookupTable) and the GPU reads it with linear filtering, half a texel off the
# sampling points: a value up to about 1.5 entries below a visible range can already get a little
# opacity. Skipping treats two entries on each side as visible.
_TABLE_ENTRIES = 1024
_TABLE_MARGIN_ENTRIES = 2.0


def _gpu_visible_ranges(
    tf: TransferFunction, scalar_range, extra_entries: float = 0.0
) -> list[tuple[float, float]]:
    """The value ranges the GPU may show: the transfer function's, widened by its table's step
    (and by ``extra_entries`` more, for lookups that reach further: pre-integration)."""
    low, high = scalar_range
    margin = (_TABLE_MARGIN_ENTRIES + extra_entries) * (high - low) / (_TABLE_ENTRIES - 1)
    return [(a - margin, b + margin) for a, b in tf.visible_ranges(scalar_range)]


def add_volume(plotter: pv.Plotter, image: pv.ImageData, **kwargs) -> SpineVolume:
    """Create a :class:`SpineVolume` and add it to a PyVista plotter; returns it.

    Parameters
    ----------
    plotter : pyvista.Plotter
        The plotter whose renderer gets the volume (its camera is reset to fit it).
    image : pyvista.ImageData
        The volume, in patient mm.
    **kwargs
        Passed to :class:`SpineVolume` (``tf``, ``mode``, ``mask``, ``skip`` and any parameter).
        Without ``mode`` and ``tf``, the default look (:func:`~spinevtk.render.look.default_look`):
        the bones through transparent soft tissue, the spine in colour where ``mask`` is given.
    """
    from .look import default_look

    look = default_look(kwargs.pop("mode", None), kwargs.get("mask"))
    volume = SpineVolume(image, **look.volume_options(kwargs))
    plotter.renderer.AddVolume(volume.actor)
    plotter.renderer.ResetCamera()
    return volume


def vec3(value, name: str) -> tuple[float, float, float]:
    """Three finite numbers, or a ParameterError naming ``name``."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        array = np.empty(0)
    if array.shape != (3,) or not np.isfinite(array).all():
        raise ParameterError(f"{name} must be three finite numbers, got {value!r}")
    return tuple(float(v) for v in array)


def _error_recorder(errors: list):
    @calldata_type(VTK_STRING)
    def record(caller, event, message):
        errors.append(message)

    return record


def _next_value(dtype, value: float):
    """A value of ``dtype`` next to ``value``: one unit above (below at the type's maximum), or
    the next float where one unit is lost to rounding."""
    if np.issubdtype(dtype, np.bool_):
        return not value
    if np.issubdtype(dtype, np.integer):
        return value + 1 if value < np.iinfo(dtype).max else value - 1
    above = dtype.type(value + 1)
    return above if above != value else np.nextafter(dtype.type(value), dtype.type(np.inf))


def _mask_array(mask, dimensions) -> np.ndarray:
    """The mask as a bool (nz, ny, nx) array; see :func:`_mask_and_levels`."""
    return _mask_and_levels(mask, dimensions)[0]


def _mask_and_levels(mask, dimensions):
    """(bool mask, label map or None): a label map (integer values above 1, e.g. the image of
    :func:`~spinevtk.label_vertebrae`) is kept for the modes that colour each level."""
    nx, ny, nz = dimensions
    for attribute in ("image", "mask"):  # a VertebraLevels, a Segmentation
        inner = getattr(mask, attribute, None)
        if isinstance(inner, vtkImageData):
            mask = inner
            break
    if isinstance(mask, vtkImageData):
        mask = pv.wrap(mask)
        if tuple(mask.dimensions) != tuple(dimensions):
            raise ParameterError(f"mask has dimensions {mask.dimensions}, the image {tuple(dimensions)}")
        values = np.asarray(mask.active_scalars)
    else:
        values = np.asarray(mask)
    if values.size != nx * ny * nz:
        raise ParameterError(f"mask has {values.size} voxels, the image {nx * ny * nz}")
    if values.ndim != 1 and values.shape != (nz, ny, nx):
        raise ParameterError(
            f"mask must be flat (VTK's point order) or shaped (slices, rows, columns) = "
            f"{(nz, ny, nx)}, got shape {values.shape}"
        )
    values = values.reshape(nz, ny, nx)
    if values.dtype == bool:  # a boolean mask is used as it is
        return values, None
    levels = values if np.issubdtype(values.dtype, np.integer) and values.max(initial=0) > 1 else None
    return values != 0, levels
