"""Pre-integrated transfer functions (Engel, Kraus and Ertl 2001) for VTK's GPU ray caster.

A plain ray caster takes each sample's opacity from the transfer function at that one value, so
a thin opacity peak (a cortex a few HU wide under a steep preset) is hit or missed depending on
where the samples fall, and large steps show wood-grain rings. Pre-integration gives every ray
segment, from the previous sample's value (front) to this one's (back), the opacity and colour of
the whole value interval between them, assuming the value varies linearly along the segment.

The full method tabulates that integral over (front, back) in a 2-D texture. VTK's mapper gives a
custom shader no texture unit of its own, and a 2-D table fine enough for a steep CT preset does
not fit in uniforms, so this uses the paper's 1-D form (section 4, without self-attenuation
inside a segment): two integral tables over the value,

    I(s) = integral of tau(v) dv,     K(s) = integral of tau(v) c(v) dv,

where ``tau = -ln(1 - opacity)`` is the extinction per opacity unit distance and ``c`` the colour.
A segment of length ``d`` (opacity unit distances) from ``f`` to ``b`` then has

    alpha = 1 - exp(-d (I(b) - I(f)) / (b - f)),     colour = (K(b) - K(f)) / (I(b) - I(f)).

Where front and back are closer than one table entry, the interval is widened to one entry about
their midpoint, which gives a constant value the plain opacity, ``1 - (1 - opacity)^d``.
The tables are rebuilt on every transfer-function change (uniform values: no shader rebuild).
"""

from __future__ import annotations

import numpy as np

__all__ = ["ENTRIES", "integral_tables", "segment_color_opacity", "PREINTEGRATION_GLSL", "margin_entries"]

ENTRIES = 512  # table entries over the scalar range: 2048 floats of uniforms, below llvmpipe's 4096
_OVERSAMPLE = 16  # the integral is summed on a grid this much finer than the table
_MAX_OPACITY = 1.0 - 1e-6  # an opacity of 1 would be an infinite extinction


def integral_tables(tf, scalar_range, entries: int = ENTRIES) -> np.ndarray:
    """The integral tables of a transfer function, as ``(entries, 4)`` float32: I, K_r, K_g, K_b.

    Parameters
    ----------
    tf : TransferFunction
        In image units (``tf.in_units(scalar_range)`` for a normalized one).
    scalar_range : (float, float)
        The image's (min, max); entry ``i`` lies at ``min + i / (entries - 1) * (max - min)``.
    entries : int

    Returns
    -------
    ndarray
        Integrals over the normalized value (0..1 across ``scalar_range``), from 0 at entry 0.
    """
    low, high = scalar_range
    fine = np.linspace(0.0, 1.0, (entries - 1) * _OVERSAMPLE + 1)
    values = low + fine * (high - low)
    opacity = np.clip(tf.opacity_at(values), 0.0, _MAX_OPACITY)
    tau = -np.log1p(-opacity)
    weighted = np.concatenate([tau[:, None], tau[:, None] * tf.color_at(values)], axis=1)
    step = fine[1] - fine[0]
    cumulative = np.concatenate(
        [np.zeros((1, 4)), np.cumsum(0.5 * (weighted[1:] + weighted[:-1]) * step, axis=0)]
    )
    return cumulative[::_OVERSAMPLE].astype(np.float32)


def segment_color_opacity(tables: np.ndarray, front, back, distance: float):
    """What the shader computes for segments from ``front`` to ``back`` (normalized values).

    The numpy twin of :data:`PREINTEGRATION_GLSL`, for tests and reference pictures.

    Parameters
    ----------
    tables : ndarray
        From :func:`integral_tables`.
    front, back : array_like
        Normalized values (0..1) at the segment's two ends.
    distance : float
        Segment length in opacity unit distances (the step in voxels when the unit distance is
        the finest spacing, as in SpineVolume).

    Returns
    -------
    colour : ndarray (..., 3)
        Not premultiplied.
    opacity : ndarray
    """
    entries = tables.shape[0]
    h = 1.0 / (entries - 1)
    front, back = np.clip(np.asarray(front, float), 0, 1), np.clip(np.asarray(back, float), 0, 1)
    lo, hi = np.minimum(front, back), np.maximum(front, back)
    narrow = hi - lo < h
    lo = np.where(narrow, np.clip(0.5 * (lo + hi) - 0.5 * h, 0.0, 1.0 - h), lo)
    hi = np.where(narrow, lo + h, hi)
    grid = np.linspace(0.0, 1.0, entries)
    a = np.stack([np.interp(lo, grid, tables[:, k]) for k in range(4)], axis=-1)
    b = np.stack([np.interp(hi, grid, tables[:, k]) for k in range(4)], axis=-1)
    extinction = b[..., 0] - a[..., 0]
    opacity = 1.0 - np.exp(-distance * extinction / (hi - lo))
    with np.errstate(invalid="ignore", divide="ignore"):
        colour = (b[..., 1:] - a[..., 1:]) / extinction[..., None]
    colour = np.where(extinction[..., None] > 1e-7, colour, 0.0)
    return np.clip(colour, 0.0, 1.0), opacity


def margin_entries(scalar_range, vtk_entries: int) -> float:
    """How far (in entries of a ``vtk_entries`` table) a lookup reaches past its values: half a
    pre-integration entry of widening plus one entry of linear interpolation. Skipping widens
    the visible ranges by this much so that it stays exact with pre-integration on."""
    return 1.5 * (vtk_entries - 1) / (ENTRIES - 1)


# u_preint (4 * ENTRIES floats: I, Kr, Kg, Kb per entry) and u_preint_distance (the step in
# opacity unit distances) are uniforms; the front value is the previous sample's, fetched again
# when that sample was leapt over, so that skipping leaves the picture unchanged.
PREINTEGRATION_GLSL = """
float g_spinevtkFront = 0.0;
float g_spinevtkFrontT = -2.0;
float g_spinevtkSafeUntil = -1.0;  // samples up to this one stand for empty segments (skipping)

vec4 spinevtk_preint_at(float s)
{
  float x = clamp(s, 0.0, 1.0) * float(SPINEVTK_PREINT_ENTRIES - 1);
  int i = int(min(floor(x), float(SPINEVTK_PREINT_ENTRIES - 2)));
  float t = x - float(i);
  vec4 a = vec4(u_preint[4 * i], u_preint[4 * i + 1], u_preint[4 * i + 2], u_preint[4 * i + 3]);
  vec4 b = vec4(u_preint[4 * i + 4], u_preint[4 * i + 5], u_preint[4 * i + 6], u_preint[4 * i + 7]);
  return mix(a, b, t);
}

// the value at the previous sample of this ray (the segment's front); remembers this one
float spinevtk_front(float back)
{
  float front = back;
  if (g_spinevtkFrontT == g_currentT - 1.0)
  {
    front = g_spinevtkFront;
  }
  else if (g_currentT >= 1.0)
  {
    vec4 l_previous = texture3D(in_volume[0], g_rayOrigin + (g_currentT - 1.0) * g_dirStep);
    front = l_previous.r * in_volume_scale[0].r + in_volume_bias[0].r;
  }
  g_spinevtkFront = back;
  g_spinevtkFrontT = g_currentT;
  return front;
}

// colour (not premultiplied) and opacity of the segment from the previous sample to this one
vec4 spinevtk_preintegrated(float back)
{
  float front = spinevtk_front(back);
  float h = 1.0 / float(SPINEVTK_PREINT_ENTRIES - 1);
  float lo = clamp(min(front, back), 0.0, 1.0);
  float hi = clamp(max(front, back), 0.0, 1.0);
  if (hi - lo < h)
  {
    lo = clamp(0.5 * (lo + hi) - 0.5 * h, 0.0, 1.0 - h);
    hi = lo + h;
  }
  vec4 a = spinevtk_preint_at(lo);
  vec4 b = spinevtk_preint_at(hi);
  float extinction = b.x - a.x;
  float alpha = 1.0 - exp(-u_preint_distance * extinction / (hi - lo));
  vec3 color = extinction > 1e-7 ? clamp((b.yzw - a.yzw) / extinction, 0.0, 1.0) : vec3(0.0);
  return vec4(color, alpha);
}
""".replace("SPINEVTK_PREINT_ENTRIES", str(ENTRIES))
