"""Sphinx configuration: ``python -m sphinx -W docs docs/_build`` builds the site.

The API reference is written from the ``__all__`` of spinevtk and of its public modules at every
build (:mod:`api_pages`), so a name added to an ``__all__`` appears without editing the docs.
The gallery's examples (``docs/examples``) run at build time and their pictures are rendered
off-screen then (EGL on Mesa without a display). ``SPINEVTK_DOCS_GALLERY=0`` leaves the gallery
out, for a quick build of the reference alone.
"""

import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import api_pages  # noqa: E402
import module_graph  # noqa: E402

import spinevtk  # noqa: E402

project = "spinevtk"
author = "the spinevtk developers"
copyright = "the spinevtk developers"
release = spinevtk.__version__
version = release

GALLERY = os.environ.get("SPINEVTK_DOCS_GALLERY", "1") != "0"

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_parser",
]
if GALLERY:
    extensions.append("sphinx_gallery.gen_gallery")

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = [
    "_build",
    "auto_examples/*.ipynb",
    "examples/README.rst",
    "**/*.py.md5",
    "**/*.codeobj.json",
    "**/sg_execution_times.rst",
    "sg_execution_times.rst",
]
if not GALLERY:
    exclude_patterns += ["auto_examples", "examples"]
    suppress_warnings = ["toc.not_readable"]  # the toctree's gallery entry, left out on purpose
templates_path = ["_templates"]

# the reference: one page per public name, from the __all__ lists
api_pages.write(HERE / "api")
# the architecture page's picture of the module graph, from the code as it is now
module_graph.draw(HERE / "_generated" / "module_graph.png")
autosummary_generate = True
autosummary_ignore_module_all = False
autodoc_default_options = {"members": True, "inherited-members": False, "show-inheritance": True}
autodoc_typehints = "none"  # numpydoc's Parameters sections say the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

myst_enable_extensions = ["colon_fence"]
myst_heading_anchors = 3


html_theme = "pydata_sphinx_theme"
html_title = f"spinevtk {release}"
html_theme_options = {"navigation_with_keys": False, "show_toc_level": 2}
html_static_path = []

if GALLERY:
    sphinx_gallery_conf = {
        "examples_dirs": "examples",
        "gallery_dirs": "auto_examples",
        "filename_pattern": r"/plot_",
        "within_subsection_order": "FileNameSortKey",
        "image_scrapers": ("matplotlib",),
        "download_all_examples": False,
        "remove_config_comments": True,
        "abort_on_example_error": True,
        "only_warn_on_example_error": False,
        "show_memory": False,
        "plot_gallery": "True",
    }

nitpicky = False
