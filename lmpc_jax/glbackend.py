"""Headless OpenGL for MuJoCo's renderer: `choose_gl_backend` probes EGL, then OSMesa,
each in a subprocess (MuJoCo fixes its GL backend when it is imported, and a failed probe
must not poison this process), and sets MUJOCO_GL before a renderer is made.
`check_window_system` probes, also in a subprocess, that the desktop MuJoCo's viewer
would open its window on (DISPLAY, WAYLAND_DISPLAY) can be reached."""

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
    """No OpenGL backend, window system (or video encoder) is usable on this machine."""


#: what `lmpc view` users on a machine without a desktop do instead
HEADLESS_HINT = "on a headless machine use: lmpc render POLICY.json --track SPEC --out walk.mp4"

#: GLFW (MuJoCo's viewer's window library) initialised in a fresh Python: exit 0 if it
#: can, else 1 with GLFW's reason on stdout (its warnings never printed)
_WINDOW_PROBE = """
import sys, warnings
warnings.simplefilter("ignore")
try:
    import glfw
except Exception as e:
    print(f"the Python package glfw cannot be imported ({type(e).__name__}: {e})")
    sys.exit(1)
why = []
def keep(code, text):
    why.append(text.decode("utf-8", "replace") if isinstance(text, bytes) else str(text))
glfw.set_error_callback(keep)
ok = glfw.init()
if ok:
    glfw.terminate()
print(" ".join(why[:1]))
sys.exit(0 if ok else 1)
"""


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
    if given == "glfw":  # a window's context: GLFW's warnings if no desktop is reachable
        why = window_problem()
        if why is not None:
            raise RenderUnavailableError(
                f"MUJOCO_GL=glfw renders through a window, but {why}; unset MUJOCO_GL to "
                "render headless (EGL or OSMesa)"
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


def window_problem(timeout: float = 30.0) -> str | None:
    """Why GLFW, with which MuJoCo opens windows (its viewer, MUJOCO_GL=glfw), cannot reach
    the desktop named by DISPLAY or WAYLAND_DISPLAY here, or None if it can. Probed in a
    fresh Python: an unreachable display must cost this process neither GLFW's warnings
    nor the viewer's "could not initialize GLFW" exit. macOS and Windows always have a
    desktop: not probed."""
    if sys.platform in ("darwin", "win32"):
        return None
    names = [n for n in ("DISPLAY", "WAYLAND_DISPLAY") if os.environ.get(n)]
    if not names:
        return "no DISPLAY or WAYLAND_DISPLAY is set"
    where = " ".join(f"{n}={os.environ[n]!r}" for n in names)
    try:
        r = subprocess.run(
            [sys.executable, "-c", _WINDOW_PROBE], capture_output=True, text=True, timeout=timeout
        )
    except subprocess.TimeoutExpired:
        why = f"no answer within {timeout:g} s"
    except OSError as e:
        why = f"the probe could not run ({e.strerror or type(e).__name__})"
    else:
        if r.returncode == 0:
            return None
        lines = [ln.strip() for ln in (r.stdout or "").splitlines() if ln.strip()]
        why = lines[-1] if lines else f"GLFW could not be initialised (exit {r.returncode})"
    why = why if len(why) <= 160 else why[:157] + "..."
    return f"the desktop {where} cannot be reached ({why})"


def check_window_system(timeout: float = 30.0) -> None:
    """Raise RenderUnavailableError (one line; exit 3, the environment) unless `lmpc view`
    can open its window here (`window_problem`)."""
    why = window_problem(timeout)
    if why is not None:
        raise RenderUnavailableError(f"lmpc view needs a desktop: {why}; {HEADLESS_HINT}")
