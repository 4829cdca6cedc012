"""The picture of spinevtk's module graph on the architecture page, drawn from the code at every
docs build.

:func:`package_imports` walks every ``.py`` file under ``spinevtk/`` with :mod:`ast` and keeps
the imports between spinevtk's parts (a subpackage, or a module at the top level); :func:`draw`
lays the parts out in the pipeline's stages, from the sources on the left to the front ends on
the right, and draws one arrow for each part that imports another (matplotlib, no graphviz).
``python docs/module_graph.py out.png`` draws it alone.
"""

from __future__ import annotations

import ast
import sys
from collections import defaultdict
from pathlib import Path


def _package_folder() -> Path:
    """spinevtk's folder: the one imported (the docs build's copy of docs/ has none beside it)."""
    import spinevtk

    return Path(spinevtk.__file__).resolve().parent


ROOT = _package_folder()

# the stages, left to right: where each part sits in the data flow (a part not named is "other")
STAGES = {
    "sources": ["io", "data"],
    "values": ["intensity", "transfer"],
    "segmentation": ["segment", "shell"],
    "rendering": ["render"],
    "front ends": ["viewer", "cli", "batch", "pacs", "bench"],
}
SHARED = {"errors", "_files", "_progress"}  # imported by nearly everything: left out of the picture


def part_of(module: str) -> str | None:
    """The part (``io``, ``render``, ``transfer``, ...) of a dotted module under spinevtk."""
    pieces = module.split(".")
    if pieces[0] != "spinevtk" or len(pieces) < 2:
        return None
    return pieces[1]


def _module_name(path: Path) -> str:
    relative = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(relative.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imported(node, module: str, is_package: bool) -> list[str]:
    """The modules an import statement names, relative ones resolved against ``module``."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if node.level == 0:
        return [node.module or ""]
    base = module.split(".")
    base = base if is_package else base[:-1]
    base = base[: len(base) - (node.level - 1)]
    target = ".".join(base + ([node.module] if node.module else []))
    if node.module:
        return [target]
    return [f"{target}.{alias.name}" for alias in node.names]


def package_imports(root: Path = ROOT) -> dict[str, set[str]]:
    """For each part of spinevtk, the other parts it imports (anywhere in its files, lazily too)."""
    edges: dict[str, set[str]] = defaultdict(set)
    for path in sorted(root.rglob("*.py")):
        module = _module_name(path)
        source = part_of(module) or "spinevtk"
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for name in _imported(node, module, path.name == "__init__.py"):
                    target = part_of(name)
                    if target and target != source and source != "spinevtk":
                        edges[source].add(target)
    return dict(edges)


def _parts(root: Path = ROOT) -> list[str]:
    names = [p.stem for p in root.glob("*.py") if p.stem != "__init__"]
    names += [p.name for p in root.iterdir() if (p / "__init__.py").exists()]
    return sorted(n for n in set(names) if n not in SHARED)


def draw(path, root: Path = ROOT) -> Path:
    """Write the graph as a PNG at ``path`` (only when its picture changes); returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    edges = package_imports(root)
    parts = _parts(root)
    staged = {name: stage for stage, names in STAGES.items() for name in names}
    columns = list(STAGES) + ["other"]
    placed: dict[str, tuple[float, float]] = {}
    for x, stage in enumerate(columns):
        names = [n for n in parts if staged.get(n, "other") == stage]
        for y, name in enumerate(names):
            placed[name] = (x * 2.6, (len(names) - 1) * 0.7 - y * 1.4)
    figure = Figure(figsize=(11, 4.8), dpi=110)
    axes = figure.add_axes((0.01, 0.01, 0.98, 0.9))
    axes.set_axis_off()
    for x, stage in enumerate(columns):
        if any(staged.get(n, "other") == stage for n in parts):
            axes.text(x * 2.6, 3.9, stage, ha="center", va="bottom", fontsize=10, color="0.35")
    for source, targets in sorted(edges.items()):
        for target in sorted(targets):
            if source in placed and target in placed:
                (x0, y0), (x1, y1) = placed[source], placed[target]
                backwards = x1 > x0  # an import from a later stage's part: drawn in red
                axes.annotate(
                    "",
                    xy=(x1, y1),
                    xytext=(x0, y0),
                    arrowprops={
                        "arrowstyle": "-|>",
                        "color": (0.8, 0.2, 0.15, 0.8) if backwards else (0.2, 0.3, 0.55, 0.45),
                        "shrinkA": 16,
                        "shrinkB": 16,
                        "connectionstyle": "arc3,rad=0.08",
                    },
                )
    for name, (x, y) in placed.items():
        axes.text(
            x,
            y,
            name,
            ha="center",
            va="center",
            fontsize=9,
            bbox={"boxstyle": "round,pad=0.35", "fc": (0.93, 0.95, 1.0), "ec": (0.3, 0.35, 0.5)},
        )
    axes.set_xlim(-1.0, (len(columns) - 1) * 2.6 + 1.0)
    ys = [y for _, y in placed.values()] or [0.0]
    axes.set_ylim(min(ys) - 0.8, 4.4)
    figure.suptitle(
        "spinevtk's parts and their imports (an arrow: A imports B; red: from an earlier stage to a later one)",
        fontsize=9,
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    import io

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", metadata={"Software": None})
    if not path.exists() or path.read_bytes() != buffer.getvalue():
        path.write_bytes(buffer.getvalue())
    return path


if __name__ == "__main__":
    print(draw(sys.argv[1] if len(sys.argv) > 1 else "module_graph.png"))
