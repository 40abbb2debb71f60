"""The OpenGL context of offscreen rendering, and the one line that names its fix.

MuJoCo chooses its back end (``MUJOCO_GL``) when it is first imported; :func:`ensure_gl`
checks that a context can be made with it, and every failure to make one becomes a
:class:`RenderError` whose message names the fix for that back end.
"""

from __future__ import annotations

import os
import sys

import mujoco

from heli_mj.errors import WorkFailure

__all__ = ["RenderError", "ensure_gl", "gl_error", "renderer"]

_FIXES = {
    "egl": "install libegl1 and libgl1-mesa-dri, or set MUJOCO_GL=osmesa",
    "osmesa": "install libosmesa6, or set MUJOCO_GL=egl",
    "glfw": "glfw needs a display; set MUJOCO_GL=egl for headless rendering",
    "glx": "glx needs an X display; set MUJOCO_GL=egl for headless rendering",
}
_WHAT = {"egl": "no EGL display available", "osmesa": "OSMesa could not create a context"}


class RenderError(RuntimeError, WorkFailure):
    """No OpenGL context could be created for offscreen rendering (message: one line)."""


def _loaded_backend() -> str | None:
    """The back end MuJoCo chose when it was imported (``MUJOCO_GL`` then), if known."""
    for name in ("mujoco.rendering.classic.gl_context", "mujoco.gl_context"):
        module = sys.modules.get(name)
        if module is not None and isinstance(getattr(module, "_MUJOCO_GL", None), str):
            return module._MUJOCO_GL.strip().lower() or "glfw"
    return None


def gl_error(exc: BaseException) -> RenderError:
    backend = os.environ.get("MUJOCO_GL", "").strip().lower() or "glfw"
    loaded = _loaded_backend()
    if loaded is not None and loaded != backend:
        return RenderError(
            f"MuJoCo was imported with MUJOCO_GL={loaded}, now {backend}: set MUJOCO_GL "
            "before the first 'import mujoco' (importing heli_mj first does it)"
        )
    what = _WHAT.get(backend, "cannot create an OpenGL context")
    fix = _FIXES.get(backend, "set MUJOCO_GL=egl (or osmesa) for headless rendering")
    return RenderError(f"{what} (MUJOCO_GL={backend}): {fix}")


def renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except ValueError:
        raise  # a bad size: not a GL problem
    except Exception as exc:  # noqa: BLE001 - GL back ends raise all sorts
        raise gl_error(exc) from exc


def ensure_gl() -> None:
    """Check that MuJoCo can render offscreen with the current ``MUJOCO_GL``.

    Raises:
        RenderError: One line naming the fix, e.g. ``no EGL display available
            (MUJOCO_GL=egl): install libegl1 and libgl1-mesa-dri, or set
            MUJOCO_GL=osmesa``.
    """
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><geom size='0.1'/></worldbody></mujoco>"
    )
    context = renderer(model, 8, 8)
    try:
        context.update_scene(mujoco.MjData(model))
        context.render()
    except Exception as exc:  # noqa: BLE001
        raise gl_error(exc) from exc
    finally:
        context.close()
