"""GLSL helpers shared by the built-in modes (prepended to their declarations)."""

NORMAL_GLSL = """
vec3 spinevtk_normal(vec3 gradient, vec3 toEye)
{
  // outward surface normal (against the density gradient); flat regions face the viewer
  float magnitude = length(gradient);
  return magnitude > 1e-6 ? -gradient / magnitude : toEye;
}
"""
