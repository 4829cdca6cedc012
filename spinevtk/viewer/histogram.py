"""The image's histogram with the transfer function's opacity curve over it, as the web page's
picture (the desktop's editor draws its own with VTK)."""

from __future__ import annotations

import numpy as np

from ..transfer import TransferFunction


class _Histogram:
    """The image's histogram (log counts) as a picture with the opacity curve over it."""

    def __init__(self, values, value_range):
        counts, self.edges = np.histogram(
            values[:: max(1, values.size // 2_000_000)], bins=128, range=value_range
        )
        self.heights = np.log1p(counts) / max(np.log1p(counts).max(), 1)
        self.range = value_range

    def plot(self, tf: TransferFunction) -> str:
        """A PNG data URL: histogram bars, the opacity curve and its numbered points."""
        import base64
        import io

        from matplotlib.figure import Figure

        figure = Figure(figsize=(3.2, 1.3), dpi=100)
        axes = figure.add_axes((0.1, 0.22, 0.88, 0.74))
        axes.bar(
            self.edges[:-1],
            self.heights,
            width=np.diff(self.edges),
            align="edge",
            color=(0.16, 0.35, 0.78, 0.6),
        )
        xs = np.linspace(*self.range, 256)
        axes.plot(xs, tf.opacity_at(xs), color="white", lw=1)
        points = [(p.x, p.opacity) for p in tf.points]
        axes.scatter(*zip(*points), c=[tuple(p.color) for p in tf.points], edgecolors="white", s=18, zorder=3)
        for n, (x, y) in enumerate(points):
            axes.annotate(
                str(n), (x, y), textcoords="offset points", xytext=(2, 3), color="white", fontsize=6
            )
        axes.set_xlim(*self.range)
        axes.set_ylim(0, 1.05)
        axes.set_facecolor("black")
        figure.patch.set_facecolor((0.12, 0.12, 0.14))
        axes.tick_params(colors="white", labelsize=6)
        axes.set_xlabel("HU", color="white", fontsize=6, labelpad=1)
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png", facecolor=figure.get_facecolor())
        return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


def _histogram(scene) -> _Histogram:
    return _Histogram(np.asarray(scene.image.active_scalars), scene.volume.scalar_range)
