"""Headless OpenGL selection: import MuJoCo through here so ``MUJOCO_GL`` is set first.

``MUJOCO_GL=egl`` is used when nothing else is set (software rendering through Mesa's llvmpipe
where no GPU exists). ``LP_NUM_THREADS`` may be set by the caller to cap llvmpipe's threads.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402

__all__ = ["mujoco", "GLUnavailableError", "make_context", "shared_context"]

# One offscreen context per process, shared by every renderer: creating a context and MuJoCo's
# first MjrContext on it cost ~0.15 s more than a further MjrContext on a warm one (Mesa compiles
# its shaders once per context). MuJoCo renders into its own framebuffer, so the context's own
# size does not matter. Keyed by process id: a forked child makes its own.
_SHARED: dict[int, mujoco.GLContext] = {}


class GLUnavailableError(RuntimeError):
    """No OpenGL backend could create an offscreen context."""


def make_context(width: int, height: int) -> mujoco.GLContext:
    """Creates and makes current an offscreen GL context, with a message naming the fix on failure."""
    try:
        ctx = mujoco.GLContext(width, height)
        ctx.make_current()
    except Exception as err:  # the backends raise various types
        backend = os.environ.get("MUJOCO_GL", "")
        raise GLUnavailableError(
            f"could not create an offscreen OpenGL context with MUJOCO_GL={backend!r} ({err}). "
            "Headless machines need EGL (Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri) or OSMesa "
            "(apt-get install libosmesa6, then MUJOCO_GL=osmesa); set MUJOCO_GL before importing offroad_sim."
        ) from err
    return ctx


def shared_context() -> mujoco.GLContext:
    """The process's shared offscreen GL context (made current), created on first use."""
    ctx = _SHARED.get(os.getpid())
    if ctx is None:
        ctx = _SHARED[os.getpid()] = make_context(64, 64)
    else:
        ctx.make_current()
    return ctx
