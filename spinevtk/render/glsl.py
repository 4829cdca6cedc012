"""GLSL shared by every mode, and how a Mode becomes shader replacements.

Tags and names are those of VTK's raycasterfs.glsl template (see ../shared/VTK_NOTES.md). The
code added before ``computeLighting()`` (at ``//VTK::ComputeDensityGradient::Dec``) declares the
colour style and the mode's shade function; ``//VTK::Shading::Impl`` is replaced by a front-to-back
compositor that calls them, so every custom mode composites, leaps and terminates the same way.
"""

from __future__ import annotations

from .brick_leaping import (
    BRICK_LEAP_DECLARATIONS,
    BRICK_LEAP_GLSL,
    BRICK_SKIP_GLSL,
    BRICK_SKIP_PREINTEGRATED_GLSL,
    SAMPLER_DECLARATION,
)
from .modes import Mode
from .preintegration import PREINTEGRATION_GLSL
from .skipping import MASK_CODES_GLSL

DECLARATIONS_TAG = "//VTK::ComputeDensityGradient::Dec"

STYLE_GLSL = """
float g_spinevtkInMask = 0.0;
int g_spinevtkLevel = -1;  // the level colour of a sample in a vertebra level map (-1: none)
float g_spinevtkInLens = 0.0;  // set by the magic lens for the sample being shaded

vec3 spinevtk_hue_rotate(vec3 rgb, float turns)
{
  float angle = 6.2831853 * turns;
  vec3 axis = vec3(0.57735027);
  return rgb * cos(angle) + cross(axis, rgb) * sin(angle) + axis * dot(axis, rgb) * (1.0 - cos(angle));
}

// The paper's edge enhancement: where the gradient (HU/mm) passes the threshold, toward white
// and more opaque; a transparent sample stays transparent, so skipping stays exact.
vec4 spinevtk_edges(vec4 color, vec3 gradient)
{
  float weight = g_spinevtkInLens > 0.5 ? u_lens_edge_weight : u_edge_weight;
  if (weight <= 0.0)
  {
    return color;
  }
  float edge = clamp((length(gradient) - u_gradient_threshold) / max(u_gradient_threshold, 1.0), 0.0, 1.0);
  return vec4(mix(color.rgb, vec3(1.0), weight * edge),
              clamp(color.a * (1.0 + u_edge_enhancement * edge), 0.0, 1.0));
}

vec4 spinevtk_style(vec4 color)
{
  vec3 rgb = color.rgb * u_brightness;
  rgb = (rgb - 0.5) * u_contrast + 0.5;
  float grey = dot(rgb, vec3(0.299, 0.587, 0.114));
  rgb = mix(vec3(grey), rgb, u_saturation);
  if (u_color_shift != 0.0)
  {
    rgb = spinevtk_hue_rotate(rgb, u_color_shift);
  }
  return vec4(clamp(rgb, 0.0, 1.0), clamp(color.a * (1.0 - u_translucency), 0.0, 1.0));
}
"""

SHADE_SIGNATURE = (
    "vec4 spinevtk_shade(vec3 color, float alpha, vec3 gradient, float value, vec3 toEye, vec3 toLight)"
)

COMPOSITE_GLSL = """
    if (!g_skip)
    {
      vec4 l_scalar = texture3D(in_volume[0], g_dataPos);
      l_scalar.r = l_scalar.r * in_volume_scale[0].r + in_volume_bias[0].r;
      l_scalar = vec4(l_scalar.r);
      float l_alpha = computeOpacity(l_scalar);
      if (l_alpha > 0.0)
      {
        float l_span = in_scalarsRange[0].y - in_scalarsRange[0].x;
        vec3 l_color = texture2D(in_colorTransferFunc_0[0], vec2(l_scalar.w, 0.0)).xyz;
        vec3 l_gradient = GRADIENT;
        vec3 l_toEye = -computeRayDirection();
        float l_value = in_scalarsRange[0].x + l_scalar.r * l_span;
        vec3 l_toLight = u_light_custom > 0.5 ? normalize(u_light_direction) : l_toEye;
        vec4 l_src = spinevtk_style(spinevtk_edges(SHADE_CALL, l_gradient));
        l_src.rgb *= l_src.a;
        g_fragColor = (1.0 - g_fragColor.a) * l_src + g_fragColor;
      }
    }
"""

# VTK's lighting normalises a zero gradient (flat regions, constant volumes) into NaN under the
# light kit, and leaves only ambient light with a headlight: such samples are lit as if they
# faced the light, so they are neither black nor speckled.
LIGHTING_EXIT_GLSL = """
  if (!(length(shading_gradient.xyz) > 0.0) || any(isnan(finalColor.xyz)))
  {
    finalColor.xyz = (in_ambient[lightingComponent] + in_diffuse[lightingComponent]) * color.rgb;
  }
  // VTK's gradient is the difference over two cells per spacing, in texture units: to HU/mm
  finalColor = spinevtk_edges(finalColor, 0.5 * (in_scalarsRange[0].y - in_scalarsRange[0].x) *
                              shading_gradient.xyz);
  finalColor = spinevtk_style(finalColor);
"""
# VTK leaves the projection's colour premultiplied by its opacity: styled straight, then
# premultiplied again, so that contrast cannot light up empty pixels and translucency shows
PROJECTION_EXIT_GLSL = """
  if (g_fragColor.a > 0.0)
  {
    vec4 l_styled = spinevtk_style(vec4(g_fragColor.rgb / g_fragColor.a, g_fragColor.a));
    g_fragColor = vec4(l_styled.rgb * l_styled.a, l_styled.a);
  }
"""
# Central differences over two cells, in image units per mm (VTK defines computeGradient when
# shading). computeGradient works along the image's own axes; u_gradient_to_data (the inverse
# transpose of the direction matrix) turns that into the data frame of the rays and the light,
# or an oblique, flipped or tilted image is lit from the wrong side.
GRADIENT_GLSL = "u_gradient_to_data * (0.5 * l_span * computeGradient(g_dataPos, 0, in_volume[0], 0).xyz)"
# The same correction inside VTK's own lighting (phong): the headlight code compares the
# gradient with light vectors in the data frame; the light-kit code then maps it to the eye with
# the texture-to-eye matrix, which would apply the direction matrix (and the extents) again.
VTK_LIGHTING_GRADIENT = (
    (
        "vec4 shading_gradient = computeGradient(g_dataPos, component, in_volume[0], 0);",
        "vec4 shading_gradient = computeGradient(g_dataPos, component, in_volume[0], 0);\n"
        "  shading_gradient.xyz = u_gradient_to_data * shading_gradient.xyz;",
    ),
    (
        "normalize((in_textureToEye[0] * vec4(shading_gradient.xyz, 0.0)).xyz)",
        "normalize((in_modelViewMatrix * in_volumeMatrix[0] * vec4(shading_gradient.xyz, 0.0)).xyz)",
    ),
)
# Pre-integration (preintegration.py): the segment's opacity and colour replace the sample's,
# in spinevtk's compositor and, after VTK's own pass, in VTK's (phong); VTK's lighting still applies.
PREINTEGRATED_COMPOSITE = (
    (
        "float l_alpha = computeOpacity(l_scalar);",
        "vec4 l_preint = spinevtk_preintegrated(l_scalar.w);\n      float l_alpha = l_preint.a;",
    ),
    (
        "vec3 l_color = texture2D(in_colorTransferFunc_0[0], vec2(l_scalar.w, 0.0)).xyz;",
        "vec3 l_color = l_preint.rgb;",
    ),
)
PREINTEGRATED_VTK = (
    (
        "g_srcColor.a = computeOpacity(scalar);",
        "vec4 l_preint = spinevtk_preintegrated(scalar.w);\n      g_srcColor.a = l_preint.a;",
    ),
    (
        "g_srcColor = computeColor(scalar, g_srcColor.a);",
        "g_srcColor = clamp(computeLighting(vec4(l_preint.rgb, g_srcColor.a), 0, 0.0), 0.0, 1.0);",
    ),
)
# Every sample position from the step count: leaping then visits exactly the positions a plain
# march does, not ones shifted by accumulated rounding (quantised modes would flip bands).
POSITION_GLSL = "\n    g_dataPos = g_rayOrigin + g_currentT * g_dirStep;\n"
MAX_STEPS_GLSL = "\n    if (g_currentT >= u_max_steps) { break; }\n"
# early ray termination at an opacity the user sets (VTK's constant is 1 - 1/255)
TERMINATION = ("(g_fragColor.a > g_opacityThreshold)", "(g_fragColor.a > u_termination_opacity)")


SHADE_ARGUMENTS = "(l_color, l_alpha, l_gradient, l_value, l_toEye, l_toLight)"
# The magic lens: inside a sphere (world mm) the lens mode shades; outside, the main mode, faded
LENS_CALL = "spinevtk_lens" + SHADE_ARGUMENTS
LENS_GLSL = """
vec4 spinevtk_lens(vec3 color, float alpha, vec3 gradient, float value, vec3 toEye, vec3 toLight)
{
  vec3 world = (in_volumeMatrix[0] * in_textureDatasetMatrix[0] * vec4(g_dataPos, 1.0)).xyz;
  g_spinevtkInLens = distance(world, u_lens_center) <= u_lens_radius ? 1.0 : 0.0;
  if (g_spinevtkInLens > 0.5)
  {
    return spinevtk_lens_shade(color, alpha, gradient, value, toEye, toLight);
  }
  vec4 context = spinevtk_shade(color, alpha, gradient, value, toEye, toLight);
  float grey = dot(context.rgb, vec3(0.299, 0.587, 0.114));
  return vec4(mix(vec3(grey), context.rgb, u_lens_context_saturation), context.a * u_lens_context_opacity);
}
"""


def replacements(
    mode: Mode,
    leaping: bool,
    lens: Mode | None = None,
    preintegrate: bool = False,
    mask_codes: bool = False,
) -> list[tuple[str, bool, str, bool]]:
    """(tag, replace_first, code, replace_all) for ``AddFragmentShaderReplacement``.

    ``leaping``: rays leap over empty bricks (spinevtk's brick texture, brick_leaping.py).
    ``mask_codes``: the mapper's mask input holds per-voxel codes (skipping.MASK_CODES_GLSL).
    ``lens``: the mode drawn inside the magic lens (needs a main mode with its own ``shade``).
    ``preintegrate``: pre-integrated segments instead of point samples (composite modes only).
    """
    preintegrate = preintegrate and mode.blend == "composite"
    declarations = STYLE_GLSL + (PREINTEGRATION_GLSL if preintegrate else "")
    declarations += BRICK_LEAP_DECLARATIONS if leaping else ""
    if mode.shade is not None:
        declarations += mode.declarations + f"\n{SHADE_SIGNATURE}\n{{\n{mode.shade}\n}}\n"
    if lens is not None:
        if lens.declarations and lens.declarations != mode.declarations:
            declarations += lens.declarations
        lens_signature = SHADE_SIGNATURE.replace("spinevtk_shade", "spinevtk_lens_shade")
        declarations += f"\n{lens_signature}\n{{\n{lens.shade}\n}}\n" + LENS_GLSL
    result = [
        (DECLARATIONS_TAG, True, DECLARATIONS_TAG + "\n" + declarations, False),
        ("//VTK::Terminate::Impl", True, "//VTK::Terminate::Impl" + MAX_STEPS_GLSL, False),
        ("//VTK::PreComputeGradients::Impl", True, "//VTK::PreComputeGradients::Impl" + POSITION_GLSL, False),
        (TERMINATION[0], False, TERMINATION[1], False),
    ]
    if mode.shade is not None:
        shades_gradient = mode.vtk_shading or (lens is not None and lens.vtk_shading)
        gradient = GRADIENT_GLSL if shades_gradient else "vec3(0.0)"
        call = LENS_CALL if lens is not None else "spinevtk_shade" + SHADE_ARGUMENTS
        code = COMPOSITE_GLSL.replace("GRADIENT", gradient).replace("SHADE_CALL", call)
        for original, preintegrated in PREINTEGRATED_COMPOSITE if preintegrate else ():
            code = code.replace(original, preintegrated)
        result.append(("//VTK::Shading::Impl", True, code, False))
    elif mode.blend == "composite":
        # the tag only exists inside the computeLighting() VTK generates: replace after VTK's pass
        result.append(("//VTK::ComputeLighting::Exit", False, LIGHTING_EXIT_GLSL, False))
        result += [(original, False, code, False) for original, code in VTK_LIGHTING_GRADIENT]
        if preintegrate:
            result += [(original, False, code, False) for original, code in PREINTEGRATED_VTK]
    else:
        result.append(("//VTK::Shading::Exit", True, "//VTK::Shading::Exit\n" + PROJECTION_EXIT_GLSL, False))
    skipping = ""
    if leaping:
        skipping += BRICK_LEAP_GLSL + (BRICK_SKIP_PREINTEGRATED_GLSL if preintegrate else BRICK_SKIP_GLSL)
        result.append((SAMPLER_DECLARATION[0], False, SAMPLER_DECLARATION[1], False))
    if mask_codes:
        skipping += MASK_CODES_GLSL
    if skipping:
        result.append(("//VTK::BinaryMask::Impl", True, skipping, False))
    return result
