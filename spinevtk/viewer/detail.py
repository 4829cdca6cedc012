"""Level of detail while the camera moves, held to a frame rate.

While the camera moves the volume is drawn with a coarser step and fewer rays (the image sample
distance ``d``: one ray per ``d x d`` pixels). One fixed choice cannot suit every machine and
volume: on llvmpipe a 140 x 512 x 512 CT at 800 x 800 drew 9 moving frames a second, and on a GPU
the same choice is needlessly coarse. So the sample distance follows the measured frame time, as
VTK's ``AutoAdjustSampleDistances`` does inside its mapper, but for the whole window (text,
outline, surface) and with spinevtk's own step: after each moving frame the distance is scaled by
``sqrt(frame time / budget)`` (the rays go as ``1 / d**2``), where the budget is
:data:`FRAME_SHARE` of the target frame period (the rest is events, and on the web page JPEG
encoding and the websocket). Where the largest distance is not enough, the step grows too (up to
4 voxels), and comes back first when frames are fast again. What is reached is kept for the next
interaction.

Multisampling is switched off while moving: it costs about 18 ms a frame at 800 x 800 on
llvmpipe (a 4-sample framebuffer cleared and resolved) and does nothing for the volume, whose
rays are cast once a pixel; the still frame has it back.
"""

from __future__ import annotations

import math
import time

from ..errors import ParameterError

__all__ = [
    "INTERACTIVE_FPS",
    "FRAME_SHARE",
    "SAMPLE_DISTANCE_RANGE",
    "STEP_RANGE",
    "next_sample_distance",
    "next_quality",
    "MovingDetail",
]

INTERACTIVE_FPS = 20.0  # the moving frames' target (frames a second)
FRAME_SHARE = 0.75  # of the target frame period for the render itself
SAMPLE_DISTANCE_RANGE = (
    1.0,
    10.0,
)  # pixels a ray, at least and at most (10: VTK's MaximumImageSampleDistance)
STEP_RANGE = (0.05, 4.0)  # voxels: the step parameter's own range
_KEEP = (0.6, 1.0)  # frame time / budget: inside it the distance stays (no flicker between frames)


def next_sample_distance(
    distance: float, frame_s: float, target_fps: float = INTERACTIVE_FPS, bounds=SAMPLE_DISTANCE_RANGE
) -> float:
    """The image sample distance for the next moving frame.

    Parameters
    ----------
    distance : float
        The distance the last frame was drawn with (pixels a ray).
    frame_s : float
        How long that frame took (seconds).
    target_fps : float
        The frame rate to hold.
    bounds : (float, float)
        The smallest and largest distance given.

    Returns
    -------
    float
        ``distance * sqrt(frame_s / budget)`` rounded to a quarter pixel and kept within
        ``bounds``; ``distance`` itself while the frame takes 60% to 100% of the budget.
    """
    budget = FRAME_SHARE / float(target_fps)
    ratio = float(frame_s) / budget
    if _KEEP[0] <= ratio <= _KEEP[1]:
        return float(distance)
    scaled = float(distance) * math.sqrt(max(ratio, 1e-3))
    return float(min(max(round(scaled * 4.0) / 4.0, bounds[0]), bounds[1]))


def next_quality(quality: dict, frame_s: float, target_fps: float, start_step: float) -> dict:
    """The moving frames' parameters after one that took ``frame_s``.

    Fewer rays first (:func:`next_sample_distance`); where the sample distance is at its largest
    and the frame still too slow, a longer step (up to :data:`STEP_RANGE`'s end: the samples go as
    ``1 / step``); where the frame is fast, the step returns to ``start_step`` before the rays
    come back.
    """
    distance, step = float(quality["image_sample_distance"]), float(quality["step_size"])
    ratio = float(frame_s) / (FRAME_SHARE / float(target_fps))
    following = dict(quality)
    if ratio > _KEEP[1] and distance >= SAMPLE_DISTANCE_RANGE[1] and step < STEP_RANGE[1]:
        following["step_size"] = min(round(step * ratio * 4.0) / 4.0, STEP_RANGE[1])
    elif ratio < _KEEP[0] and step > start_step:
        following["step_size"] = max(round(step * max(ratio, 1e-3) * 4.0) / 4.0, start_step)
    else:
        following["image_sample_distance"] = next_sample_distance(distance, frame_s, target_fps)
    return following


class MovingDetail:
    """The moving frames' parameters of one scene, and their adaptation to the frame rate.

    Parameters
    ----------
    window : vtkRenderWindow
        Its frames are timed (StartEvent to EndEvent) and its multisampling is off while moving.
    volume : spinevtk.SpineVolume
    quality : dict
        The moving frames' parameters to start from (``step_size``, ``image_sample_distance``).
    target_fps : float or None
        The frame rate to hold; None keeps ``quality`` as it is.
    """

    def __init__(self, window, volume, quality: dict, target_fps: float | None = INTERACTIVE_FPS):
        if target_fps is not None and not 1.0 <= float(target_fps) <= 240.0:
            raise ParameterError(f"interactive_fps must lie in [1, 240] or be None, got {target_fps!r}")
        self.window = window
        self.volume = volume
        self.reset(quality)
        self.target_fps = None if target_fps is None else float(target_fps)
        self.moving = False
        self.frame_times_s: list[float] = []  # the moving frames' times, latest last
        self._multisamples = None
        self._started_s = None
        window.AddObserver("StartEvent", self._frame_started)
        window.AddObserver("EndEvent", self._frame_ended)

    def reset(self, quality: dict) -> None:
        """New moving parameters to start from (and the step to come back to)."""
        self.quality = dict(quality)
        self._start_step = float(self.quality["step_size"])

    def start(self) -> dict:
        """Switch to the moving parameters; returns the still ones they replace."""
        still = {name: self.volume.get(name) for name in self.quality}
        self.volume.set(**self.quality)
        self._multisamples = self.window.GetMultiSamples()
        self.window.SetMultiSamples(0)
        self.moving = True
        return still

    def stop(self, still: dict) -> None:
        """Back to the still parameters ``still`` (what :meth:`start` returned)."""
        self.moving = False
        self.volume.set(**still)
        if self._multisamples is not None:
            self.window.SetMultiSamples(self._multisamples)
            self._multisamples = None

    def _frame_started(self, *_) -> None:
        self._started_s = time.perf_counter()

    def _frame_ended(self, *_) -> None:
        if not self.moving or self._started_s is None:
            return
        frame_s = time.perf_counter() - self._started_s
        self.frame_times_s = (self.frame_times_s + [frame_s])[-20:]
        if self.target_fps is None:
            return
        following = next_quality(self.quality, frame_s, self.target_fps, self._start_step)
        if following != self.quality:
            self.quality = following
            self.volume.set(**following)
