"""spinevtk's built-in rendering modes (installed as the package ``spinevtk_plugins``).

Each module defines ``MODE``, a :class:`spinevtk.render.Mode`, registered in pyproject.toml under
the ``spinevtk.modes`` entry-point group.
"""
