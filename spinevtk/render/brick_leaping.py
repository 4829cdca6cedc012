"""Exact empty-space skipping from a brick-resolution texture of spinevtk's own.

The volume is cut into bricks of ``skipping.BRICK`` (8) voxels
(:class:`~spinevtk.render.skipping.BrickRanges` keeps each brick's value range, next voxel layer
included). A transfer-function change derives,
per brick, whether it may show anything and the chessboard distance ``D`` (in bricks) to the
nearest brick that may: one byte a brick, 1/512 of a byte a voxel at 8-voxel bricks, uploaded as a
small 3-D texture. The shader finds the brick of each sample; if it is empty, the cube of
``2 D - 1`` bricks around it is empty too, and the ray leaps, in whole steps, to where it leaves
that cube (a ray-box exit, not a conservative radius). The sample positions stay those of a plain
march (glsl.POSITION_GLSL), so the picture does not change.

VTK's mapper has no texture slot for a custom shader. This module binds its own
``vtkTextureObject`` around each draw: on the mapper's ``VolumeMapperRenderStartEvent`` (fired on
every frame, the one that builds the shader included, with the window's context current) it
activates the texture, which reserves a texture unit from the window's unit manager, and puts
that unit in an ``int`` custom uniform; a post-replacement retypes the uniform's declaration to
``sampler3D``. ``VolumeMapperRenderEndEvent`` releases the unit.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from vtkmodules.vtkCommonCore import VTK_UNSIGNED_CHAR, vtkCommand
from vtkmodules.vtkRenderingOpenGL2 import vtkTextureObject

__all__ = [
    "BrickLeapTexture",
    "brick_codes",
    "SAMPLER_UNIFORM",
    "SAMPLER_DECLARATION",
    "BRICK_LEAP_DECLARATIONS",
]

SAMPLER_UNIFORM = "u_spinevtk_bricks"
# VTK declares every custom uniform itself; an int one is retyped to the sampler it holds
SAMPLER_DECLARATION = (f"uniform int {SAMPLER_UNIFORM};", f"uniform sampler3D {SAMPLER_UNIFORM};")
_LARGEST_CODE = 255

# Declared once before the ray loop's function: the first step at which the ray may have left
# the occupied brick it was last found in (until then no lookup: its samples are drawn anyway).
BRICK_LEAP_DECLARATIONS = """
float g_spinevtkBrickCheckT = -1.0;
"""

# The brick of a sample and, where it is empty, the leap to where the ray leaves the empty cube
# around it. A margin of 1/64 voxel keeps a sample that the texture unit would place in the next
# cell (fixed-point coordinates) from being taken for one in this brick. Sides at the volume's
# edge are open: beyond them the ray leaves the volume. In an occupied brick the lookups stop
# until the step where the ray leaves it (a sample wrongly taken as inside is only drawn, never
# skipped). Sets l_leap (-1: the sample may show).
BRICK_LEAP_GLSL = """
    float l_leap = -1.0;
    if (g_currentT >= g_spinevtkBrickCheckT)
    {
      vec3 l_voxel = (g_rayOrigin + g_currentT * g_dirStep) * u_volumeDimensions - 0.5;
      vec3 l_step = g_dirStep * u_volumeDimensions;
      vec3 l_far = max(abs(l_step), vec3(1.0e-9));
      ivec3 l_grid = ivec3(u_brick_grid + 0.5);
      ivec3 l_brick = clamp(ivec3(floor(l_voxel / u_brick_size)), ivec3(0), l_grid - 1);
      float l_distance = floor(texelFetch(u_spinevtk_bricks, l_brick, 0).r * 255.0 + 0.5);
      bvec3 l_ahead = greaterThanEqual(l_step, vec3(0.0));
      if (l_distance >= 1.0)
      {
        vec3 l_first = vec3(l_brick) - (l_distance - 1.0);
        vec3 l_last = vec3(l_brick) + (l_distance - 1.0);
        vec3 l_low = l_first * u_brick_size + 0.015625;
        vec3 l_high = (l_last + 1.0) * u_brick_size - 0.015625;
        l_low = mix(l_low, vec3(-1.0e9), lessThanEqual(l_first, vec3(0.0)));
        l_high = mix(l_high, vec3(1.0e9), greaterThanEqual(l_last, vec3(l_grid - 1)));
        if (all(greaterThanEqual(l_voxel, l_low)) && all(lessThanEqual(l_voxel, l_high)))
        {
          vec3 l_exit = mix(l_voxel - l_low, l_high - l_voxel, l_ahead) / l_far;
          l_leap = floor(min(l_exit.x, min(l_exit.y, l_exit.z)));
          l_leap = max(min(l_leap, g_terminatePointMax - g_currentT - 1.0), 0.0);
        }
      }
      else
      {
        vec3 l_low = vec3(l_brick) * u_brick_size;
        vec3 l_exit = mix(l_voxel - l_low, l_low + u_brick_size - l_voxel, l_ahead) / l_far;
        g_spinevtkBrickCheckT = g_currentT + max(floor(min(l_exit.x, min(l_exit.y, l_exit.z))), 0.0) + 1.0;
      }
    }
"""

# Plain samples: an empty brick's sample is skipped, and so is every step inside its cube.
BRICK_SKIP_GLSL = """
    if (l_leap >= 0.0)
    {
      g_skip = true;
      if (l_leap >= 1.0)
      {
        g_dataPos += l_leap * g_dirStep;
        g_currentT += l_leap;
      }
    }
"""

# Pre-integration: a sample stands for the segment from the previous one, so it is skipped only
# inside the reach of a leap taken from an earlier sample of the same empty cube
# (g_spinevtkSafeUntil); the first sample past an occupied brick is drawn.
BRICK_SKIP_PREINTEGRATED_GLSL = """
    if (l_leap >= 0.0)
    {
      bool l_safe = g_currentT <= g_spinevtkSafeUntil;
      g_skip = l_safe;
      if (l_leap >= 1.0)
      {
        g_spinevtkSafeUntil = g_currentT + l_leap;
        if (l_safe)
        {
          g_dataPos += l_leap * g_dirStep;
          g_currentT += l_leap;
        }
      }
    }
"""


def brick_codes(occupied: np.ndarray) -> np.ndarray:
    """uint8 per brick: 0 where the brick may show, else the chessboard distance (in bricks, at
    most 255) to the nearest brick that may; 255 everywhere when none may."""
    if not occupied.any():
        return np.full(occupied.shape, _LARGEST_CODE, dtype=np.uint8)
    distance = ndimage.distance_transform_cdt(~occupied, metric="chessboard")
    return np.minimum(distance, _LARGEST_CODE).astype(np.uint8)


class BrickLeapTexture:
    """The brick codes as a 3-D texture bound around each draw of ``mapper``.

    Parameters
    ----------
    mapper : vtkOpenGLGPUVolumeRayCastMapper
    actor : vtkVolume
        Its renderers (the actor's consumers) give the window whose context holds the texture.
    uniforms : vtkOpenGLUniforms
        The fragment custom uniforms, where the texture unit goes.
    """

    def __init__(self, mapper, actor, uniforms):
        self._actor = actor
        self._uniforms = uniforms
        self._codes: np.ndarray | None = None
        self._version = 0
        self._texture = None  # (vtkTextureObject, window, version uploaded)
        self._bound = None
        mapper.AddObserver(vtkCommand.VolumeMapperRenderStartEvent, self._bind)
        mapper.AddObserver(vtkCommand.VolumeMapperRenderEndEvent, self._unbind)

    @property
    def codes(self) -> np.ndarray | None:
        return self._codes

    @property
    def nbytes(self) -> int:
        return 0 if self._codes is None else self._codes.nbytes

    def set_codes(self, codes: np.ndarray | None) -> None:
        """New codes (uint8, shape (gz, gy, gx)), uploaded on the next draw; None: not drawn."""
        if codes is not None and self._codes is not None and np.array_equal(codes, self._codes):
            return  # a TF change that leaves every brick as it was: nothing to upload
        self._codes = None if codes is None else np.ascontiguousarray(codes, dtype=np.uint8)
        self._version += 1

    def _window(self):
        windows = []
        for index in range(self._actor.GetNumberOfConsumers()):
            window = getattr(self._actor.GetConsumer(index), "GetRenderWindow", lambda: None)()
            if window is not None:
                windows.append(window)
        current = [w for w in windows if w.IsCurrent()]
        return (current or windows or [None])[0]

    def _bind(self, caller=None, event=None) -> None:
        if self._codes is None:
            return
        window = self._window()
        if window is None:
            return
        texture, owner, version = self._texture or (None, None, -1)
        if owner is not window or texture.GetContext() is None:
            if texture is not None and texture.GetContext() is not None:
                texture.ReleaseGraphicsResources(owner)
            texture, version = vtkTextureObject(), -1
            texture.SetContext(window)
        if version != self._version:
            gz, gy, gx = self._codes.shape
            texture.Create3DFromRaw(gx, gy, gz, 1, VTK_UNSIGNED_CHAR, self._codes)
            texture.SetMinificationFilter(vtkTextureObject.Nearest)
            texture.SetMagnificationFilter(vtkTextureObject.Nearest)
            version = self._version
        self._texture = (texture, window, version)
        texture.Activate()
        self._uniforms.SetUniformi(SAMPLER_UNIFORM, texture.GetTextureUnit())
        self._bound = texture

    def _unbind(self, caller=None, event=None) -> None:
        if self._bound is not None:
            self._bound.Deactivate()
            self._bound = None
