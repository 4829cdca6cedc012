"""docs/plugins.md: its example mode runs and draws what it says; broken plugins are left out."""

from __future__ import annotations

import importlib
import re
from importlib.metadata import EntryPoint
from pathlib import Path

import pytest

import spinevtk as sv

registry = importlib.import_module("spinevtk.render.modes")  # the module, not the modes() function

DOC = Path(__file__).resolve().parents[1] / "docs" / "plugins.md"


def _run_the_example() -> dict:
    code = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S).group(1)
    namespace: dict = {}
    exec(compile(code, str(DOC), "exec"), namespace)
    return namespace


def test_the_documented_gooch_mode_runs_and_its_parameters_move_the_hue():
    example = _run_the_example()
    image, gooch = example["image"], example["GOOCH"]
    warm = example["pixels"].astype(float)
    drawn = warm.sum(axis=2) > 30
    assert drawn.mean() > 0.05

    def red_over_blue(pixels):
        return (pixels[..., 0] - pixels[..., 2])[drawn]

    phong = sv.render_png(image, None, mode="phong", tf="ct-bone", size=(160, 160)).astype(float)
    cold = sv.render_png(
        image, None, mode=gooch, tf="ct-bone", size=(160, 160), warmth=0.0, coolness=1.0
    ).astype(float)
    # warmth=0.8 pulls the lit side toward orange: warmer than Phong's ivory; with no warmth and
    # full coolness every surface not squarely facing the light turns blue
    assert red_over_blue(warm).mean() > red_over_blue(phong).mean() + 5
    assert (red_over_blue(warm) < 0).mean() < 0.05
    assert (red_over_blue(cold) < 0).mean() > 0.8
    volume = example["volume"]
    assert volume.get("coolness") == 0.3 and volume.mode.name == "gooch"


def test_a_broken_plugin_is_left_out_with_a_warning_naming_it(monkeypatch):
    group = registry.ENTRY_POINT_GROUP
    points = [
        EntryPoint("toon", "spinevtk_plugins.toon:MODE", group),
        EntryPoint("vanished", "no_such_package.modes:MODE", group),
        EntryPoint("helper", "spinevtk_plugins._common:NORMAL_GLSL", group),
        EntryPoint("glow", "spinevtk_plugins.toon:MODE", group),
    ]
    monkeypatch.setattr(registry, "entry_points", lambda group: points)
    monkeypatch.setattr(registry, "_CACHE", None)
    with pytest.warns(sv.SpinevtkWarning) as caught:
        names = sv.modes()
    assert names == ["toon"]
    messages = " | ".join(str(w.message) for w in caught)
    assert "'vanished' (no_such_package.modes:MODE" in messages and "could not be imported" in messages
    assert "'helper'" in messages and "is a str, not a spinevtk Mode" in messages
    assert "'glow'" in messages and "holds the mode 'toon'" in messages
