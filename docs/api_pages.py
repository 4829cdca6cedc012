"""The API reference's pages, written from ``__all__`` at every docs build.

:func:`public_modules` names spinevtk and each module or package directly under it that declares
``__all__`` (and the subpackages of those), except the command line and the benchmarks, which
have pages of their own in the README. A name re-exported from a submodule is documented once,
where spinevtk's top level exports it.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
from pathlib import Path

import spinevtk

# not library API: the command line (documented by --help and the README) and the benchmark harness
EXCLUDED = {"spinevtk.cli", "spinevtk.bench"}


def public_modules() -> list[str]:
    """Names of spinevtk's public modules: spinevtk, and those one level below it with ``__all__``."""
    names = ["spinevtk"]
    for info in pkgutil.walk_packages(spinevtk.__path__, "spinevtk."):
        parts = info.name.split(".")
        if any(p.startswith("_") for p in parts) or any(
            info.name == e or info.name.startswith(e + ".") for e in EXCLUDED
        ):
            continue
        if len(parts) == 2 or (info.ispkg and len(parts) == 3):
            module = importlib.import_module(info.name)
            if hasattr(module, "__all__"):
                names.append(info.name)
    return names


def documented_names() -> dict[str, list[str]]:
    """For each public module, the names of its ``__all__`` it documents (not modules, not repeats)."""
    seen: set[int] = set()
    pages: dict[str, list[str]] = {}
    for module_name in public_modules():
        module = importlib.import_module(module_name)
        names = []
        for name in module.__all__:
            value = getattr(module, name)
            if name.startswith("_") or inspect.ismodule(value) or id(value) in seen:
                continue
            seen.add(id(value))
            names.append(name)
        pages[module_name] = names
    return pages


def write(folder: Path) -> None:
    """Write ``index.rst`` of the reference into ``folder`` (only when its text changes)."""
    folder.mkdir(parents=True, exist_ok=True)
    lines = [
        "API reference",
        "=============",
        "",
        "Every name in ``spinevtk.__all__`` and in the ``__all__`` of its public modules, "
        "from their numpydoc docstrings.",
        "",
    ]
    for module_name, names in documented_names().items():
        module = importlib.import_module(module_name)
        summary = (inspect.getdoc(module) or "").split("\n\n")[0].replace("\n", " ")
        title = f"``{module_name}``"
        if not names:
            continue  # everything it exports is documented where the top level exports it
        lines += [title, "-" * len(title), "", summary, "", f".. currentmodule:: {module_name}", ""]
        lines += [".. autosummary::", "   :toctree: generated", "   :nosignatures:", ""]
        lines += [f"   {name}" for name in names]
        lines += [""]
    text = "\n".join(lines) + "\n"
    index = folder / "index.rst"
    if not index.exists() or index.read_text() != text:
        index.write_text(text)
