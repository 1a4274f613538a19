"""Headless OpenGL for MuJoCo's renderer: `choose_gl_backend` probes EGL, then OSMesa,
each in a subprocess (MuJoCo fixes its GL backend when it is imported, and a failed probe
must not poison this process), and sets MUJOCO_GL before a renderer is made."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys

#: OpenGL backends tried for offscreen rendering, in order
HEADLESS_BACKENDS = ("egl", "osmesa")
#: the Debian packages that provide each backend
GL_PACKAGES = {"egl": "libegl1 libgl1-mesa-dri", "osmesa": "libosmesa6"}

_PROBE = "import mujoco\nc = mujoco.GLContext(16, 16)\nc.make_current()\nc.free()\n"
_chosen_backend: str | None = None
#: MUJOCO_GL values MuJoCo accepts (the platform-specific ones included)
_KNOWN_GL = ("egl", "osmesa", "glfw", "glx", "cgl", "wgl", "enable", "enabled", "on", "true", "1")


class RenderUnavailableError(RuntimeError):
    """No OpenGL backend (or no video encoder) is usable on this machine."""


def _probe_backend(name: str, timeout: float = 60.0) -> bool:
    """True if a fresh Python can make a MuJoCo GL context with MUJOCO_GL=name."""
    env = {**os.environ, "MUJOCO_GL": name, "PYOPENGL_PLATFORM": name}
    try:
        r = subprocess.run(
            [sys.executable, "-c", _PROBE], env=env, capture_output=True, timeout=timeout
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0


def _apply_backend(name: str) -> None:
    """Make MuJoCo in this process use backend `name` (reloading its GL module if MuJoCo
    was imported earlier with another backend)."""
    os.environ["MUJOCO_GL"] = name
    if name in HEADLESS_BACKENDS:
        os.environ.setdefault("PYOPENGL_PLATFORM", name)
    mod = sys.modules.get("mujoco.rendering.classic.gl_context")
    if mod is not None and getattr(mod, "_MUJOCO_GL", None) != name:
        try:
            importlib.reload(mod)
        except Exception as e:  # e.g. an invalid MUJOCO_GL value
            raise RenderUnavailableError(f"MUJOCO_GL={name!r} cannot be used: {e}") from None


def choose_gl_backend() -> str:
    """The OpenGL backend for offscreen rendering: MUJOCO_GL if set, else the first of
    EGL, OSMesa that works here. Raises RenderUnavailableError naming what to install."""
    global _chosen_backend
    if _chosen_backend is not None:
        return _chosen_backend
    given = os.environ.get("MUJOCO_GL", "").strip().lower()
    if given and given not in _KNOWN_GL:
        raise RenderUnavailableError(
            f"MUJOCO_GL={given!r} is not a MuJoCo GL backend; use egl or osmesa, or unset it"
        )
    if given:
        _apply_backend(given)
        _chosen_backend = given
        return given
    for name in HEADLESS_BACKENDS:
        if _probe_backend(name):
            _apply_backend(name)
            _chosen_backend = name
            return name
    raise RenderUnavailableError(
        "no headless OpenGL for MuJoCo: install EGL (Debian: apt-get install "
        f"{GL_PACKAGES['egl']}) or OSMesa (Debian: apt-get install {GL_PACKAGES['osmesa']})"
    )
