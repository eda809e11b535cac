"""Headless OpenGL selection: import MuJoCo through here so ``MUJOCO_GL`` is set first.

``MUJOCO_GL=egl`` is used when nothing else is set (software rendering through Mesa's llvmpipe
where no GPU exists). ``LP_NUM_THREADS`` may be set by the caller to cap llvmpipe's threads.

Besides MuJoCo's renderer, the renderer draws the props' triangles itself (``draw_triangles``):
one draw call for all of them, where MuJoCo's renderer makes one with a round of state changes per
geom. It calls the GL library PyOpenGL loaded for MuJoCo's backend through ctypes (PyOpenGL's
wrappers cost about 3.4 us a call here, ctypes about 0.9).
"""

from __future__ import annotations

import ctypes
import functools
import os
from dataclasses import dataclass

import numpy as np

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


# GL enums (from the OpenGL registry); only what this module uses.
# fmt: off
_GL = {
    "DEPTH_BUFFER_BIT": 0x0100, "COLOR_BUFFER_BIT": 0x4000, "TRIANGLES": 0x0004, "BACK": 0x0405,
    "FRONT_AND_BACK": 0x0408, "CCW": 0x0901, "CULL_FACE": 0x0B44, "LIGHTING": 0x0B50, "LIGHT0": 0x4000,
    "COLOR_MATERIAL": 0x0B57, "FOG": 0x0B60, "DEPTH_TEST": 0x0B71, "STENCIL_TEST": 0x0B90,
    "NORMALIZE": 0x0BA1, "ALPHA_TEST": 0x0BC0, "BLEND": 0x0BE2, "SCISSOR_TEST": 0x0C11,
    "TEXTURE_2D": 0x0DE1, "TEXTURE_CUBE_MAP": 0x8513, "CLIP_PLANE0": 0x3000, "POLYGON_OFFSET_FILL": 0x8037,
    "MULTISAMPLE": 0x809D, "FLAT": 0x1D00, "SMOOTH": 0x1D01, "MODELVIEW": 0x1700, "PROJECTION": 0x1701,
    "EQUAL": 0x0202, "GEQUAL": 0x0206, "UNSIGNED_BYTE": 0x1401, "UNSIGNED_INT": 0x1405, "FLOAT": 0x1406,
    "VERTEX_ARRAY": 0x8074, "STATIC_DRAW": 0x88E4,
    "NORMAL_ARRAY": 0x8075, "COLOR_ARRAY": 0x8076, "TEXTURE_COORD_ARRAY": 0x8078,
    "ARRAY_BUFFER": 0x8892, "ELEMENT_ARRAY_BUFFER": 0x8893, "TEXTURE0": 0x84C0, "TEXTURE1": 0x84C1,
    "EMISSION": 0x1600, "SHININESS": 0x1601, "AMBIENT_AND_DIFFUSE": 0x1602, "SPECULAR": 0x1202,
    "CLIP_DEPTH_MODE": 0x935D, "ZERO_TO_ONE": 0x935F,
}
# fmt: on
_U, _I, _F, _D, _P = ctypes.c_uint, ctypes.c_int, ctypes.c_float, ctypes.c_double, ctypes.c_void_p
_SIGNATURES = {
    "glEnable": [_U], "glDisable": [_U], "glDepthFunc": [_U], "glDepthMask": [ctypes.c_ubyte],
    "glColorMask": [ctypes.c_ubyte] * 4, "glCullFace": [_U], "glFrontFace": [_U], "glShadeModel": [_U],
    "glClearColor": [_F] * 4, "glClearDepth": [_D], "glClear": [_U], "glViewport": [_I] * 4,
    "glMatrixMode": [_U], "glLoadIdentity": [], "glTranslatef": [_F] * 3, "glScalef": [_F] * 3,
    "glFrustum": [_D] * 6, "glLoadMatrixf": [_P], "glEnableClientState": [_U],
    "glDisableClientState": [_U], "glVertexPointer": [_I, _U, _I, _P], "glNormalPointer": [_U, _I, _P],
    "glColorPointer": [_I, _U, _I, _P], "glDrawElements": [_U, _I, _U, _P], "glBindBuffer": [_U, _U],
    "glGenBuffers": [_I, _P], "glDeleteBuffers": [_I, _P], "glBufferData": [_U, ctypes.c_ssize_t, _P, _U],
    "glActiveTexture": [_U], "glGetIntegerv": [_U, _P], "glGetError": [], "glColorMaterial": [_U, _U],
    "glMaterialfv": [_U, _U, _P], "glMaterialf": [_U, _U, _F],
}  # fmt: skip


@functools.lru_cache(maxsize=1)
def _gl() -> dict:
    """The GL functions this module calls, from the library PyOpenGL loaded for MuJoCo's backend
    (imported here: MuJoCo's backend sets PYOPENGL_PLATFORM first)."""
    import OpenGL.platform

    lib = OpenGL.platform.PLATFORM.GL
    out = {}
    for name, args in _SIGNATURES.items():
        f = getattr(lib, name)
        f.argtypes = args
        f.restype = _U if name == "glGetError" else None
        out[name] = f
    return out


def reverse_z_in_use() -> bool:
    """Whether the current context maps depth to [0, 1] (ARB_clip_control), as MuJoCo's renderer sets
    it up when the driver has it; ask after one of its renders."""
    gl = _gl()
    value = ctypes.c_int(0)
    gl["glGetIntegerv"](_GL["CLIP_DEPTH_MODE"], ctypes.byref(value))
    error = gl["glGetError"]()
    return not error and value.value == _GL["ZERO_TO_ONE"]


@dataclass(frozen=True)
class View:
    """A camera as MuJoCo's renderer sets it up, for ``draw_triangles``.

    Attributes:
        viewport: width, height [px].
        frustum: left, right, bottom, top, near, far, as MuJoCo passes them to glFrustum.
        modelview: (16,) float32 world-to-camera matrix, column-major.
        reverse_z: the depth mapping MuJoCo set up (see ``reverse_z_in_use``).
    """

    viewport: tuple[int, int]
    frustum: tuple[float, float, float, float, float, float]
    modelview: np.ndarray
    reverse_z: bool


@dataclass(frozen=True)
class Lighting:
    """Lit drawing as MuJoCo's renderer draws a geom without a material, under the lights and fog
    its last render on the context left set up (positions in eye coordinates, colours, fog).

    Attributes:
        lights: how many of GL's lights MuJoCo's scene uses (all directional, none casting shadows).
        fog: whether the scene has fog on.
        specular, shininess: the geoms' material (MuJoCo's scales: 0-1).
    """

    lights: int
    fog: bool
    specular: float = 0.5
    shininess: float = 0.5


class TriangleBuffer:
    """Vertices in a GL buffer object on the current context, uploaded once, for ``draw_triangles``:
    positions, normals, colours to draw lit and label colours to draw unlit. Free it on that context.
    """

    def __init__(self, vert: np.ndarray, normal: np.ndarray, rgba: np.ndarray, code: np.ndarray) -> None:
        """``vert``, ``normal``: (n, 3) float32 world positions [m] and normals; ``rgba``: (n, 4)
        uint8 colours (lit); ``code``: (n, 4) uint8 label colours (unlit)."""
        n = len(vert)
        blocks = [
            np.ascontiguousarray(vert, np.float32),
            np.ascontiguousarray(normal, np.float32),
            np.ascontiguousarray(rgba, np.uint8),
            np.ascontiguousarray(code, np.uint8),
        ]
        if [b.shape for b in blocks] != [(n, 3), (n, 3), (n, 4), (n, 4)]:
            raise ValueError(
                f"TriangleBuffer: arrays of (n, 3), (n, 3), (n, 4), (n, 4), got {[b.shape for b in blocks]}"
            )
        sizes = [b.nbytes for b in blocks]
        self.offsets = [int(v) for v in np.cumsum([0, *sizes[:-1]])]  # vert, normal, rgba, code
        self.nbytes = sum(sizes)
        data = np.concatenate([b.view(np.uint8).ravel() for b in blocks])
        gl = _gl()
        handle = ctypes.c_uint(0)
        gl["glGenBuffers"](1, ctypes.byref(handle))
        self.handle = handle.value
        gl["glBindBuffer"](_GL["ARRAY_BUFFER"], self.handle)
        gl["glBufferData"](
            _GL["ARRAY_BUFFER"], data.nbytes, data.ctypes.data if n else None, _GL["STATIC_DRAW"]
        )
        gl["glBindBuffer"](_GL["ARRAY_BUFFER"], 0)

    def free(self) -> None:
        if self.handle:
            _gl()["glDeleteBuffers"](1, ctypes.byref(ctypes.c_uint(self.handle)))
            self.handle = 0


_CLEAR = {
    "none": 0,
    "colour": _GL["COLOR_BUFFER_BIT"],
    "all": _GL["COLOR_BUFFER_BIT"] | _GL["DEPTH_BUFFER_BIT"],
}


def draw_triangles(
    buffer: TriangleBuffer,
    index: np.ndarray,
    view: View,
    *,
    lighting: Lighting | None = None,
    clear: str = "none",
    depth_equal: bool = False,
) -> None:
    """Draws triangles of ``buffer`` into the bound framebuffer in one call, depth-tested the way
    MuJoCo's renderer tests (nearer is greater with reverse z), with MuJoCo's projection of ``view``.

    Args:
        buffer: the vertices.
        index: (m, 3) uint32 triangles of ``buffer``'s vertices, counter-clockwise seen from
            outside (back faces are culled, as MuJoCo culls them).
        view: the camera.
        lighting: draw lit (smooth, the buffer's colours and normals) with these lights and fog;
            else unlit and flat in the buffer's label colours.
        clear: "colour" clears the colour (to 0) first, "all" the depth too (to the far value),
            "none" neither.
        depth_equal: draw only where the depth buffer holds the very depth of the fragment (the
            same triangles drawn before with the same transform), without writing depth.
    """
    if clear not in _CLEAR:
        raise ValueError(f"draw_triangles: clear must be one of {sorted(_CLEAR)}, got {clear!r}")
    gl, e = _gl(), _GL
    for _ in range(16):  # errors left by earlier calls are not this draw's
        if not gl["glGetError"]():
            break
    index = np.ascontiguousarray(index, np.uint32)
    modelview = np.ascontiguousarray(view.modelview, np.float32)
    gl["glViewport"](0, 0, *view.viewport)
    for cap in ("BLEND", "ALPHA_TEST", "STENCIL_TEST", "SCISSOR_TEST", "CLIP_PLANE0", "POLYGON_OFFSET_FILL",
                "MULTISAMPLE"):  # fmt: skip
        gl["glDisable"](e[cap])
    for unit in ("TEXTURE1", "TEXTURE0"):  # MuJoCo's shadow map sits on unit 1
        gl["glActiveTexture"](e[unit])
        gl["glDisable"](e["TEXTURE_2D"])
        gl["glDisable"](e["TEXTURE_CUBE_MAP"])
    if lighting is None:
        for cap in ("LIGHTING", "FOG", "COLOR_MATERIAL", "NORMALIZE"):
            gl["glDisable"](e[cap])
        gl["glShadeModel"](e["FLAT"])
    else:
        gl["glEnable"](e["LIGHTING"])
        for i in range(lighting.lights):
            gl["glEnable"](e["LIGHT0"] + i)
        gl["glEnable" if lighting.fog else "glDisable"](e["FOG"])
        gl["glEnable"](e["NORMALIZE"])
        gl["glEnable"](e["COLOR_MATERIAL"])
        gl["glColorMaterial"](e["FRONT_AND_BACK"], e["AMBIENT_AND_DIFFUSE"])
        black, spec = np.array([0, 0, 0, 1], np.float32), np.array([lighting.specular] * 3 + [1], np.float32)
        gl["glMaterialfv"](e["FRONT_AND_BACK"], e["EMISSION"], black.ctypes.data)
        gl["glMaterialfv"](e["FRONT_AND_BACK"], e["SPECULAR"], spec.ctypes.data)
        gl["glMaterialf"](e["FRONT_AND_BACK"], e["SHININESS"], lighting.shininess * 128.0)
        gl["glShadeModel"](e["SMOOTH"])
    gl["glEnable"](e["DEPTH_TEST"])
    gl["glEnable"](e["CULL_FACE"])
    gl["glCullFace"](e["BACK"])
    gl["glFrontFace"](e["CCW"])
    gl["glDepthFunc"](e["EQUAL"] if depth_equal else e["GEQUAL"])
    gl["glDepthMask"](0 if depth_equal else 1)
    gl["glColorMask"](1, 1, 1, 1)
    if _CLEAR[clear]:
        gl["glClearColor"](0.0, 0.0, 0.0, 0.0)
        gl["glClearDepth"](0.0 if view.reverse_z else 1.0)
        gl["glClear"](_CLEAR[clear])
    gl["glMatrixMode"](e["PROJECTION"])
    gl["glLoadIdentity"]()
    if view.reverse_z:  # [near, far] -> [1, 0], as MuJoCo maps it
        gl["glTranslatef"](0.0, 0.0, 0.5)
        gl["glScalef"](1.0, 1.0, -0.5)
    else:
        gl["glScalef"](1.0, 1.0, -1.0)
    gl["glFrustum"](*view.frustum)
    gl["glMatrixMode"](e["MODELVIEW"])
    gl["glLoadMatrixf"](modelview.ctypes.data)
    gl["glBindBuffer"](e["ARRAY_BUFFER"], buffer.handle)
    gl["glBindBuffer"](e["ELEMENT_ARRAY_BUFFER"], 0)  # the triangles from client memory
    gl["glDisableClientState"](e["TEXTURE_COORD_ARRAY"])
    arrays = ["VERTEX_ARRAY", "COLOR_ARRAY"] + (["NORMAL_ARRAY"] if lighting is not None else [])
    if lighting is None:
        gl["glDisableClientState"](e["NORMAL_ARRAY"])
    for name in arrays:
        gl["glEnableClientState"](e[name])
    vert_at, normal_at, rgba_at, code_at = buffer.offsets
    try:
        gl["glVertexPointer"](3, e["FLOAT"], 0, vert_at)  # offsets into the bound buffer
        gl["glColorPointer"](4, e["UNSIGNED_BYTE"], 0, code_at if lighting is None else rgba_at)
        if lighting is not None:
            gl["glNormalPointer"](e["FLOAT"], 0, normal_at)
        if index.size:
            gl["glDrawElements"](e["TRIANGLES"], index.size, e["UNSIGNED_INT"], index.ctypes.data)
    finally:
        for name in arrays:
            gl["glDisableClientState"](e[name])
        gl["glBindBuffer"](e["ARRAY_BUFFER"], 0)
        if lighting is not None:
            for i in range(lighting.lights):
                gl["glDisable"](e["LIGHT0"] + i)
    error = gl["glGetError"]()
    if error:
        raise RuntimeError(f"OpenGL error 0x{error:x} drawing triangles")
