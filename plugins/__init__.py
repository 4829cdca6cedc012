"""Rendering-mode plugins for spinevtk (filled by the rendering engine; see README.md here)."""
