"""An off-screen MuJoCo view that reads colour and depth from one render.

``mujoco.Renderer`` reads either colour or depth per render; the top view of a video
needs both (its moving layer is composited over a static background by depth), so
this is the same public pipeline (``GLContext``, ``MjrContext``, ``MjvScene``,
``mjv_updateScene``, ``mjr_render``, ``mjr_readPixels``) with both buffers read at once
into arrays that are reused from frame to frame. The GL platform is OSMesa, or EGL
where OSMesa is missing (``select_gl``); its context class is imported explicitly, so
the view works even when MuJoCo was imported before ``MUJOCO_GL`` was set.
"""

from __future__ import annotations

import ctypes.util
import functools
import importlib
import os

import numpy as np
from rcnav.errors import RcnavError


class RenderError(RcnavError, RuntimeError):
    """A video that cannot be made; the message names the store, option or library."""


def select_gl() -> str:
    """Picks the off-screen GL platform (an explicit ``MUJOCO_GL``, else osmesa, else egl) and sets
    ``MUJOCO_GL`` to it."""
    wanted = os.environ.get("MUJOCO_GL")
    if wanted in (None, "", "osmesa"):
        if ctypes.util.find_library("OSMesa"):
            os.environ["MUJOCO_GL"] = "osmesa"
            return "osmesa"
        if wanted == "osmesa" or not ctypes.util.find_library("EGL"):
            raise RenderError("off-screen rendering needs libOSMesa (Debian: apt-get install libosmesa6) "
                              "or libEGL; neither was found")
        os.environ["MUJOCO_GL"] = "egl"
        return "egl"
    return wanted


def gl_context_class():
    """The ``GLContext`` class of the platform ``select_gl`` picks."""
    platform = select_gl()
    if platform not in ("osmesa", "egl", "glfw"):
        raise RenderError(f"MUJOCO_GL = {platform!r}: must be 'osmesa', 'egl' or 'glfw'")
    return _owned(importlib.import_module(f"mujoco.{platform}").GLContext)


@functools.cache
def _owned(cls):
    """``cls`` without its own ``__del__`` (which fails at interpreter exit): the view frees it."""
    return type(f"_Owned{cls.__name__}", (cls,), {"__del__": lambda self: None})


class OffscreenView:
    """Renders scenes of one model at one size; use as a context manager or ``close()`` it."""

    def __init__(self, model, width: int, height: int, max_geom: int = 10_000):
        import mujoco

        self.mujoco = mujoco
        self.model, self.width, self.height = model, width, height
        self.gl = gl_context_class()(width, height)
        self.gl.make_current()
        self.context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.context)
        self.context.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR     # depth 0 far, 1 near
        self.scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self.rect = mujoco.MjrRect(0, 0, width, height)
        self._rgb = np.empty((height, width, 3), np.uint8)
        self._depth = np.empty((height, width), np.float32)

    def update_scene(self, data, camera, option) -> None:
        m = self.mujoco
        m.mjv_updateScene(self.model, data, option, None, camera, m.mjtCatBit.mjCAT_ALL, self.scene)

    def render(self, depth: bool = False):
        """Renders the scene: RGB (height x width x 3, top row first), and the depth in
        [0, 1] (larger is nearer; 0 where nothing was drawn) when ``depth``. The arrays are
        views of buffers the next render overwrites."""
        m = self.mujoco
        self.gl.make_current()
        m.mjr_render(self.rect, self.scene, self.context)
        m.mjr_readPixels(self._rgb, self._depth if depth else None, self.rect, self.context)
        # OpenGL's rows start at the bottom
        return (self._rgb[::-1], self._depth[::-1]) if depth else self._rgb[::-1]

    def close(self) -> None:
        if getattr(self, "context", None) is not None:
            self.gl.make_current()
            self.context.free()
            self.context = None
            self.gl.free()

    def __del__(self):
        try:
            self.close()
        except Exception:       # at interpreter exit the GL modules may be gone already
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
