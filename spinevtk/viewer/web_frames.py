"""Which frames the web page's server draws, and at what quality.

trame-vtk's remote view asks the server for a frame whenever the page's view box settles (a
resize observer, a layout shift as the first picture arrives), and its image protocol throws the
server's last frame away on every ask, so the page's first load drew the same 945 x 661 frame
four times in a row (1.2-1.8 s each on llvmpipe for the 140-slice head CT) before a click could be
served. Three rules keep only the frames a user sees, without touching trame-vtk:

* *Reuse*: a frame asked for again while nothing the picture depends on has changed (the
  window's size, every renderer's camera, lights and props, the volume's shader uniforms, and
  every change the page makes) is the frame already drawn; it is sent again, not redrawn.
* *After a drag*, a frame still at the moving size (trame's animation loop ends with one) keeps
  the moving quality; the still quality returns with the first frame at another size. The
  page's very first frame, asked for before the page has said its size, is drawn quickly too,
  and a still frame follows.
* *This frame, not the last one*: the application encodes each frame as JPEG on a thread of its
  own and answers with the last finished picture, so the page got the frame before the one just
  drawn, and the new one only 0.5 s later (trame-vtk's stale timer). The server waits for the
  encoding of the frame it drew (a few to a few tens of milliseconds) and sends that.

:func:`warm_up` draws one tiny frame before the server listens, so that the page's first frame
does not wait for the shaders to compile and the volume to reach the GPU.
"""

from __future__ import annotations

import time

__all__ = ["FrameReuse", "warm_up", "InBetweenQuality", "ENCODING_WAIT_S"]

ENCODING_WAIT_S = 0.25  # the longest wait for a frame's JPEG (an 800 x 800 frame takes about 20 ms)


class FrameReuse:
    """Keep trame-vtk's ``vtkWebApplication`` from redrawing an unchanged window.

    Parameters
    ----------
    app : vtkWebApplication
        The application trame-vtk renders and encodes through; its ``InvalidateCache`` and
        ``StillRenderToBuffer`` are wrapped on this instance only.
    window : vtkRenderWindow
    """

    def __init__(self, app, window):
        self.app, self.window = app, window
        self.generation = 0  # bumped by every change the page makes (WebViewer._changed)
        self.redrawn = 0  # asks answered by a new frame
        self.reused = 0  # asks answered by the frame already drawn
        self._drawn = None  # the signature of the last frame drawn
        self._reuse_next = False
        self._invalidate, self._render = app.InvalidateCache, app.StillRenderToBuffer
        app.InvalidateCache = self._invalidate_cache
        app.StillRenderToBuffer = self._still_render
        window.AddObserver("EndEvent", self._frame_drawn, -10.0)  # after every other observer

    def changed(self) -> None:
        """Something the signature cannot see changed: the next ask draws a new frame."""
        self.generation += 1

    def signature(self) -> tuple:
        """What the window's picture depends on, as modification times and sizes."""
        parts = [self.generation, tuple(self.window.GetSize()), self.window.GetMTime()]
        renderers = self.window.GetRenderers()
        renderers.InitTraversal()
        for _ in range(renderers.GetNumberOfItems()):
            renderer = renderers.GetNextItem()
            # not the renderer's own modification time: capturing the frame for the page sets
            # and resets renderer flags (vtkWindowToImageFilter), which counts as a change
            parts += [renderer.GetBackground(), renderer.GetViewport(), renderer.GetDraw()]
            parts.append(renderer.GetActiveCamera().GetMTime())
            lights = renderer.GetLights()
            lights.InitTraversal()
            parts += [lights.GetNextItem().GetMTime() for _ in range(lights.GetNumberOfItems())]
            props = renderer.GetViewProps()
            props.InitTraversal()
            for _ in range(props.GetNumberOfItems()):
                prop = props.GetNextProp()
                parts += [prop.GetRedrawMTime(), prop.GetVisibility()]
                if prop.IsA("vtkVolume"):
                    parts.append(prop.GetShaderProperty().GetFragmentCustomUniforms().GetMTime())
        return tuple(parts)

    def _frame_drawn(self, *_) -> None:
        self._drawn = self.signature()

    def _invalidate_cache(self, view) -> None:
        if view is self.window and self._drawn is not None and self.signature() == self._drawn:
            self._reuse_next = True  # the next ask gets the frame that is there
            return
        self._reuse_next = False
        self._invalidate(view)

    def _still_render(self, view, mtime, quality):
        if view is self.window and self._reuse_next:
            self._reuse_next = False
            self.reused += 1
            return self._render(view, 0, quality)  # time 0: the cached frame, even if sent before
        self.redrawn += 1
        encoded = self._render(view, mtime, quality)
        if view is self.window and self._encoded(view, quality):
            encoded = self._render(view, 0, quality)  # the frame just drawn, now encoded
        return encoded

    def _encoded(self, view, quality, timeout_s: float = ENCODING_WAIT_S) -> bool:
        """Wait for the encoder to finish the frame just drawn; False where it was done already
        (nothing to ask again) or took longer than ``timeout_s`` (trame's stale timer sends it)."""
        if not self.app.GetHasImagesBeingProcessed(view):
            return False
        deadline = time.perf_counter() + timeout_s
        while time.perf_counter() < deadline:
            time.sleep(0.002)
            self._render(view, 0, quality)  # polls the encoder: the latest picture becomes the cached one
            if not self.app.GetHasImagesBeingProcessed(view):
                return True
        return False


class InBetweenQuality:
    """Frames no user looks at for long, drawn at the moving quality.

    * After a drag, a frame still at the moving size: trame's animation loop can send one more
      after the mouse is released; drawn at the still quality it cost 1.2 s on llvmpipe before
      the page's own still frame (at full size) could start. The still quality returns with the
      first frame at another size.
    * The page's first frame, asked for before the page has said its view's size (it comes at
      the server window's size, and the page asks again at its own within a second): drawn
      quickly, then ``refresh`` is called so that a still frame follows in any case.

    Parameters
    ----------
    scene : Scene
        Its ``start_interaction`` and ``end_interaction`` switch the quality.
    after_frame : callable, optional
        Called after each such frame (the frame reuse is told: such a frame is not the still one).
    refresh : callable, optional
        Asks for a new frame (after the first one).
    """

    def __init__(self, scene, after_frame=None, refresh=None):
        self.scene = scene
        self.moving_size = None  # the frames' size while the camera last moved
        self.first_frame_pending = False  # set by the web viewer once it serves (after its warm-up)
        self.frames_drawn = 0  # frames drawn under these rules
        self._after, self._refresh = after_frame, refresh
        self._switched = self._first = False
        window = scene.plotter.ren_win
        window.AddObserver("StartEvent", self._before_frame, 10.0)  # before the scene's own
        window.AddObserver("EndEvent", self._after_frame)

    def _before_frame(self, window, event) -> None:
        size = tuple(window.GetSize())
        if self.scene.moving:  # moving: the scene's level of detail
            self.moving_size = size
            self.first_frame_pending = False
            return
        if self.moving_size is not None and size != self.moving_size:
            self.moving_size = None
        self._first, self.first_frame_pending = self.first_frame_pending, False
        if self.moving_size is not None or self._first:
            self.scene.start_interaction()
            self._switched = True

    def _after_frame(self, *_) -> None:
        if self._switched:
            self._switched = False
            self.frames_drawn += 1
            self.scene.end_interaction()  # the web scene draws no still frame itself
            if self._after is not None:
                self._after()
            if self._first and self._refresh is not None:
                self._refresh()
            self._first = False


def warm_up(scene, size=(64, 64)) -> None:
    """Draw one small frame and put the window back as it was: the shaders compile and the
    volume is uploaded now, not when the page asks for its first frame."""
    window = scene.plotter.ren_win
    previous = tuple(window.GetSize())
    window.SetSize(*size)
    window.Render()
    window.SetSize(*previous)
