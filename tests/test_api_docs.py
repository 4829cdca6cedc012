"""Every public name is documented: a numpydoc docstring, and a place in the built API reference."""

import dataclasses
import importlib
import inspect
import os
import shutil
import sys
from pathlib import Path

import pytest

import spinevtk

ROOT = Path(__file__).resolve().parents[1]
PUBLIC = [name for name in spinevtk.__all__ if not inspect.ismodule(getattr(spinevtk, name))]
MODULES = [name for name in spinevtk.__all__ if inspect.ismodule(getattr(spinevtk, name))]


def _need(module: str):
    try:
        return importlib.import_module(module)
    except ImportError:
        if os.environ.get("CI"):
            raise
        pytest.skip(f"{module} is not installed (pip install -e '.[docs]')")


@pytest.mark.parametrize("name", PUBLIC)
def test_public_name_has_a_numpydoc_docstring(name):
    docscrape = _need("numpydoc.docscrape")
    obj = getattr(spinevtk, name)
    text = inspect.getdoc(obj)
    assert text, f"spinevtk.{name} has no docstring"
    doc = (
        docscrape.ClassDoc(obj, config={"show_class_members": False})
        if inspect.isclass(obj)
        else docscrape.FunctionDoc(obj)
    )
    assert doc["Summary"] and doc["Summary"][0].strip(), f"spinevtk.{name}: no summary line"
    if inspect.isclass(obj) and issubclass(obj, BaseException):
        return  # an exception's signature is Exception's
    if inspect.isclass(obj) and dataclasses.is_dataclass(obj):
        wanted = {f.name for f in dataclasses.fields(obj) if not f.name.startswith("_")}
    elif inspect.isclass(obj) and issubclass(obj, tuple) and hasattr(obj, "_fields"):
        wanted = set(obj._fields)  # a named tuple
    else:
        target = obj.__init__ if inspect.isclass(obj) else obj
        wanted = {p for p in inspect.signature(target).parameters if p not in ("self", "cls")}
        wanted = {p for p in wanted if not p.startswith("_")}
    documented = set()
    for section in ("Parameters", "Attributes", "Other Parameters"):
        for parameter in doc[section]:
            documented |= {part.strip().lstrip("*") for part in parameter.name.split(",")}
    missing = sorted(wanted - documented)
    assert not missing, f"spinevtk.{name}: parameters or fields not documented: {missing}"


def test_the_built_reference_lists_every_public_name(tmp_path, monkeypatch):
    _need("sphinx")
    _need("numpydoc")
    _need("myst_parser")
    _need("pydata_sphinx_theme")
    from sphinx.cmd.build import build_main
    from sphinx.util.inventory import InventoryFile

    # the docs and the Markdown they include, copied: the build writes its API pages into its source
    source = tmp_path / "repo"
    shutil.copytree(
        ROOT / "docs",
        source / "docs",
        ignore=shutil.ignore_patterns("_build", "auto_examples", "api", "__pycache__"),
    )
    for name in ("README.md", "CONTRIBUTING.md", "CHANGELOG.md"):
        shutil.copy(ROOT / name, source / name)
    monkeypatch.setenv("SPINEVTK_DOCS_GALLERY", "0")  # the reference alone: seconds, not a minute
    monkeypatch.setattr(sys, "path", list(sys.path))  # conf.py puts the copied docs folder first
    monkeypatch.delitem(sys.modules, "api_pages", raising=False)
    status = build_main(["-W", "-q", "-b", "html", str(source / "docs"), str(tmp_path / "html")])
    sys.modules.pop("api_pages", None)
    assert status == 0, "the reference build failed or warned (run python -m sphinx -W docs docs/_build)"
    with open(tmp_path / "html" / "objects.inv", "rb") as stream:
        inventory = InventoryFile.load(stream, "", lambda base, uri: uri)
    objects = {
        name: getattr(item, "uri", None) or item[2]
        for entries in inventory.values()
        for name, item in entries.items()
    }
    expected = [f"spinevtk.{name}" for name in PUBLIC]
    expected += [
        f"{module.__name__}.{name}"
        for module in (getattr(spinevtk, m) for m in MODULES)
        for name in module.__all__
        if not name.startswith("_") and getattr(module, name) not in [getattr(spinevtk, p) for p in PUBLIC]
    ]
    missing = [name for name in expected if name not in objects]
    assert not missing, f"not in the built API reference: {missing}"
    page = (tmp_path / "html" / objects["spinevtk.read_dicom"].split("#")[0]).read_text()
    summary = inspect.getdoc(spinevtk.read_dicom).split("\n")[0]
    assert summary.split()[0] in page and "Parameters" in page
