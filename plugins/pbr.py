"""Physically based shading: a Cook-Torrance microfacet BRDF (GGX, Smith, Schlick) on the gradient normal."""

from spinevtk.render.modes import Mode, Parameter

from ._common import NORMAL_GLSL

MODE = Mode(
    name="pbr",
    doc="GGX microfacet specular with Smith-Schlick geometry and Schlick Fresnel over a Lambert base; "
    "metalness tints the reflection with the transfer-function colour; shading fades out where "
    "the gradient is weaker than a surface's.",
    parameters=(
        Parameter("roughness", 0.4, 0.05, 1.0, "perceptual roughness (alpha = roughness^2)"),
        Parameter("metalness", 0.1, 0.0, 1.0, "0 dielectric, 1 metal"),
        Parameter("light_intensity", 3.0, 0.0, 10.0, "radiance of the headlight"),
        Parameter(
            "surface_threshold",
            50.0,
            0.0,
            2000.0,
            "gradient magnitude (HU/mm) at which a sample is fully a surface; below it the "
            "shading fades to the unlit colour, so noise in flat tissue does not sparkle",
        ),
    ),
    declarations=NORMAL_GLSL,
    shade="""
  vec3 n = spinevtk_normal(gradient, toEye);
  if (dot(n, toEye) < 0.0) { n = -n; }
  vec3 h = normalize(toLight + toEye);
  float nl = max(dot(n, toLight), 0.0);
  float nv = max(dot(n, toEye), 1e-4);
  float nh = max(dot(n, h), 0.0);
  float a = u_roughness * u_roughness;
  float a2 = a * a;
  float q = nh * nh * (a2 - 1.0) + 1.0;
  float d = a2 / (3.14159265 * q * q);
  float k = (u_roughness + 1.0) * (u_roughness + 1.0) / 8.0;
  float g = (nl / (nl * (1.0 - k) + k)) * (nv / (nv * (1.0 - k) + k));
  vec3 f0 = mix(vec3(0.04), color, u_metalness);
  vec3 f = f0 + (1.0 - f0) * pow(clamp(1.0 - dot(h, toEye), 0.0, 1.0), 5.0);  // pow of a negative is NaN
  vec3 specular = d * g * f / max(4.0 * nl * nv, 1e-4);
  vec3 diffuse = (1.0 - f) * (1.0 - u_metalness) * color / 3.14159265;
  vec3 rgb = u_ambient * color + (diffuse + specular) * nl * u_light_intensity;
  float surface = smoothstep(0.0, max(u_surface_threshold, 1e-3), length(gradient));
  return vec4(mix(color, rgb, surface), alpha);
""",
)
