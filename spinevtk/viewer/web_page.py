"""The web viewer's page: the drawer of controls (mode, preset, the mode's parameters, views,
layers, slices, clip plane, crop box, light, the transfer function over the histogram) and the
remote view, bound to a :class:`~spinevtk.viewer.web.WebViewer`'s state and callbacks.
"""

from __future__ import annotations

from ..render import COMMON_PARAMETERS, modes
from .scene import VIEWS

__all__ = ["build_page"]

COMPACT = {"density": "compact", "hide_details": True}
"""Every control of the page's side panel: dense, without a hint line below it."""


def build_page(viewer):
    """The trame layout of ``viewer``'s page (its ``layout``); sets ``viewer.view`` and the
    controller's ``view_update``."""
    v, html, vtk_widgets = viewer._v, viewer._html, viewer._vtk
    with viewer._layout_class(viewer.server, full_height=True) as layout:
        layout.title.set_text(viewer.state.trame__title)
        with layout.toolbar:
            v.VProgressLinear(  # the busy sign: the frame shown is stale, a new one is on its way
                indeterminate=True,
                v_show=("busy",),
                absolute=True,
                location="bottom",
                color="orange",
                id="busy",
            )
            v.VSpacer()
            html.Div(
                "{{ status }}",
                id="status",
                style="font-family: monospace; font-size: 12px; white-space: pre;",
            )
        with layout.drawer as drawer:
            drawer.width = 340
            with v.VContainer(classes="pa-2", fluid=True):
                v.VSelect(
                    v_model=("mode",),
                    items=("modes",),
                    label="mode",
                    id="mode",
                    **COMPACT,
                    classes="mb-2",
                )
                v.VSelect(
                    v_model=("preset",),
                    items=("presets",),
                    label="preset",
                    id="preset",
                    **COMPACT,
                    classes="mb-2",
                )
                for mode_name in modes():
                    for p in _mode_parameters(mode_name):
                        v.VSlider(
                            v_model=(_param_key(p.name),),
                            v_if=f"mode === '{mode_name}'",
                            label=p.name,
                            min=p.minimum,
                            max=p.maximum,
                            step=_step(p),
                            **COMPACT,
                            thumb_label=True,
                            classes="mb-1",
                        )
                html.Div("views", classes="text-caption mt-2")
                with html.Div(classes="d-flex flex-wrap"):
                    for name in VIEWS:
                        v.VBtn(
                            name,
                            click=(viewer.set_view, f"['{name}']"),
                            size="x-small",
                            classes="ma-1",
                            id=f"view-{name}",
                        )
                html.Div("layers", classes="text-caption mt-2")
                with html.Div(classes="d-flex flex-wrap"):
                    v.VCheckbox(v_model=("layer_volume",), label="volume", **COMPACT)
                    v.VCheckbox(
                        v_model=("layer_surface",),
                        label="segmentation",
                        **COMPACT,
                        v_if=("has_mask",),
                        id="layer-surface",
                    )
                    v.VCheckbox(v_model=("layer_slices",), label="slices", **COMPACT)
                    v.VCheckbox(v_model=("layer_outline",), label="outline", **COMPACT)
                for name in "xyz":
                    v.VSlider(
                        v_model=(f"slice_{name}",),
                        min=(f"bounds_{name}[0]",),
                        max=(f"bounds_{name}[1]",),
                        label=f"slice {name} mm",
                        **COMPACT,
                        v_if=("layer_slices",),
                    )
                v.VSwitch(
                    v_model=("cpr_on",),
                    label="straightened spine (CPR) beside the view",
                    **COMPACT,
                    v_if=("has_levels",),
                    id="cpr-on",
                )
                v.VSelect(
                    v_model=("cpr_view",),
                    items=("cpr_views",),
                    label="CPR view",
                    **COMPACT,
                    v_if=("has_levels && cpr_on",),
                    id="cpr-view",
                    classes="mb-2",
                )
                v.VSwitch(
                    v_model=("clip_on",),
                    label="clip plane",
                    **COMPACT,
                    id="clip-on",
                )
                with html.Div(v_if=("clip_on",)):
                    v.VSelect(
                        v_model=("clip_axis",),
                        items=("clip_axes",),
                        label="normal",
                        **COMPACT,
                    )
                    for bounds, letter in (("bounds_x", "L"), ("bounds_y", "P"), ("bounds_z", "I")):
                        v.VSlider(  # one slider per normal axis, over that axis' bounds
                            v_model=("clip_position",),
                            label="at mm",
                            **COMPACT,
                            min=(f"{bounds}[0]",),
                            max=(f"{bounds}[1]",),
                            v_if=f"clip_axis[0] === '{letter}'",
                        )
                    v.VCheckbox(
                        v_model=("clip_flip",),
                        label="keep the other half",
                        **COMPACT,
                    )
                v.VSwitch(v_model=("crop_on",), label="crop box", **COMPACT)
                for name in "xyz":
                    v.VRangeSlider(
                        v_model=(f"crop_{name}",),
                        min=(f"bounds_{name}[0]",),
                        max=(f"bounds_{name}[1]",),
                        label=f"crop {name} mm",
                        **COMPACT,
                        v_if=("crop_on",),
                    )
                html.Div("light", classes="text-caption mt-2")
                for name, low, high, step in (
                    ("azimuth", -90, 90, 1),
                    ("elevation", -90, 90, 1),
                    ("intensity", 0, 2, 0.05),
                ):
                    v.VSlider(v_model=(f"light_{name}",), min=low, max=high, step=step, label=name, **COMPACT)
                html.Div(
                    "transfer function: opacity points over the histogram (log counts)",
                    classes="text-caption mt-2",
                )
                html.Img(src=("tf_plot",), style="width: 100%;", id="tf-plot")
                with html.Div(v_for="(point, i) in tf_points", key="i", classes="d-flex align-center"):
                    html.Span("{{ i }}", classes="text-caption mr-1")
                    v.VSlider(
                        v_model=("point.hu",),
                        min=("value_range[0]",),
                        max=("value_range[1]",),
                        **COMPACT,
                        end=(viewer._on_tf_point, "[i, 'hu', $event]"),
                    )
                    v.VSlider(
                        v_model=("point.opacity",),
                        min=0,
                        max=1,
                        step=0.01,
                        **COMPACT,
                        end=(viewer._on_tf_point, "[i, 'opacity', $event]"),
                    )
                    v.VBtn("x", size="x-small", variant="text", click=(viewer.remove_opacity_point, "[i]"))
                v.VBtn("add point", size="x-small", click=viewer.add_opacity_point)
        with layout.content:
            with v.VContainer(fluid=True, classes="pa-0 fill-height"):
                with html.Div(style="display: flex; width: 100%; height: 100%;"):
                    with html.Div(style="flex: 1 1 auto; min-width: 0; height: 100%; position: relative;"):
                        view = vtk_widgets.VtkRemoteView(
                            viewer.scene.plotter.ren_win,
                            ref="view",
                            still_quality=95,
                            interactive_ratio=viewer.interactive_ratio,
                            interactive_quality=60,
                            # the page sends the mouse's moves (vtk.js starts each run with StartMouseMove)
                            interactor_events=("view_events", ["StartMouseMove", "MouseMove"]),
                            StartMouseMove=(viewer._on_mouse_move, "[$event.position]"),
                            MouseMove=(viewer._on_mouse_move, "[$event.position]"),
                        )
                    # the straightened spine beside the view, made on the server: a click on a level
                    # centres the view and the slices on it
                    with html.Div(
                        v_if=("has_levels && cpr_on",),
                        id="cpr",
                        style="flex: 0 0 30%; max-width: 30%; height: 100%; display: flex;"
                        " flex-direction: column; background: black;",
                    ):
                        html.Img(
                            src=("cpr_png",),
                            id="cpr-panel",
                            # the whole picture, its pixels square, at the top of the column
                            style="width: 100%; height: calc(100% - 20px); object-fit: contain;"
                            " object-position: center top; display: block; cursor: crosshair;",
                            click=(
                                viewer.click_cpr_panel,
                                "[$event.offsetX, $event.offsetY,"
                                " $event.target.clientWidth, $event.target.clientHeight]",
                            ),
                        )
                        html.Div(
                            "{{ cpr_pick }}",
                            id="cpr-pick",
                            style="height: 20px; font-family: monospace; font-size: 12px; color: #ddd;",
                        )
                viewer.ctrl.view_update = view.update
                viewer.view = view
    return layout


def _mode_parameters(name: str):
    from ..render import get_mode

    mode = get_mode(name)
    return tuple(mode.parameters) + tuple(p for p in COMMON_PARAMETERS if p.name in mode.controls)


def _mode_parameter_names(name: str) -> list[str]:
    return [p.name for p in _mode_parameters(name)]


def _param_key(name: str) -> str:
    return f"param_{name}"


def _step(parameter) -> float:
    """Slider steps: whole numbers for integer ranges of few values, else a hundredth."""
    span = parameter.maximum - parameter.minimum
    integral = float(parameter.minimum).is_integer() and float(parameter.maximum).is_integer()
    if integral and float(parameter.default).is_integer() and span <= 20:
        return 1
    return float(f"{span / 100:.2g}")
