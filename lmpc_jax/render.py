"""See it walk: offscreen video (MP4 or GIF) and the interactive viewer of a CPU-runtime
episode (`deploy.Runner`, MuJoCo C physics, numpy controller).

The episode is the runtime's own `Runner.run` (the MuJoCo C batch episode with a batch of
one); its `watch` hook shows the physics state before every substep, so the video shows
exactly the episode that `lmpc evaluate --backend mujoco` measures. The model is the
robot's MJCF with the track added as visual-only boxes (`terrain.add_track_visual`): that
changes no physics.

Headless OpenGL: `choose_gl_backend` probes EGL, then OSMesa, each in a subprocess
(MuJoCo fixes its GL backend when it is imported, and a failed probe must not poison
this process), and sets MUJOCO_GL before the renderer is made.

MP4 needs an ffmpeg executable: the one inside the `imageio-ffmpeg` wheel
(`pip install 'lmpc-jax[render]'`) or a system ffmpeg. GIF needs only Pillow.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from lmpc_jax.glbackend import (  # noqa: F401  (re-exported)
    GL_PACKAGES,
    HEADLESS_BACKENDS,
    RenderUnavailableError,
    choose_gl_backend,
)
from lmpc_jax.video import (  # noqa: F401  (re-exported)
    VIDEO_EXTENSIONS,
    find_ffmpeg,
    open_writer,
    write_video,
)

MAX_SIZE = 4096  # pixels; MuJoCo's offscreen buffer is sized to the request
#: pushes are drawn with this length per newton (m/N), capped at PUSH_ARROW_MAX (m)
PUSH_ARROW_M_PER_N = 0.02
PUSH_ARROW_MAX = 1.2

# ---------------------------------------------------------------------------------------
# The episode
# ---------------------------------------------------------------------------------------


@dataclass
class Episode:
    """Physics states sampled at the frame times of one episode.

    t (F,) s; qpos (F, nq); mocap_pos (F, n_mocap, 3); mocap_quat (F, n_mocap, 4);
    result: the runtime's deploy.Result of the same episode.
    """

    t: np.ndarray
    qpos: np.ndarray
    mocap_pos: np.ndarray
    mocap_quat: np.ndarray
    result: object = None
    meta: dict = field(default_factory=dict)


def render_model(robot, track, width: int = 640, height: int = 360):
    """The robot's MuJoCo model with the track drawn (visual only) and an offscreen buffer
    of at least width x height pixels."""
    import mujoco

    from lmpc_jax import terrain

    spec = mujoco.MjSpec.from_file(robot.model_path())
    terrain.add_track_visual(spec, track)
    # a sky instead of MuJoCo's black background (textures do not touch the physics)
    spec.add_texture(
        name="lmpc_sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.55, 0.7, 0.9],
        rgb2=[0.95, 0.97, 1.0],
        width=64,
        height=64,
    )
    spec.visual.global_.offwidth = max(int(width), int(spec.visual.global_.offwidth))
    spec.visual.global_.offheight = max(int(height), int(spec.visual.global_.offheight))
    return spec.compile()


class _Sampler:
    """A `Runner.run(watch=...)` hook: keeps the state (time, qpos, mocap pose) at every
    frame time (the state before the first physics substep at or after it) and calls
    on_sample(model, data) with an MjData holding it."""

    def __init__(self, model, frame_dt: float, on_sample=None):
        self.model, self.frame_dt, self.on_sample = model, frame_dt, on_sample
        self.samples = []
        self.next_t = 0.0
        self.data = None

    def __call__(self, b) -> None:
        t = float(b.time[0])
        if t + 1e-9 < self.next_t:
            return
        self.samples.append((t, b.qpos[0].copy(), b.mocap_pos[0].copy(), b.mocap_quat[0].copy()))
        self.next_t = t + self.frame_dt - 1e-9
        if self.on_sample is not None:
            import mujoco

            if self.data is None:
                self.data = mujoco.MjData(self.model)
            d = self.data
            d.time, d.qpos[:], d.qvel[:] = t, b.qpos[0], b.qvel[0]
            d.mocap_pos[:], d.mocap_quat[:] = b.mocap_pos[0], b.mocap_quat[0]
            mujoco.mj_forward(self.model, d)
            self.on_sample(self.model, d)


def record_episode(
    robot,
    params,
    track,
    seconds: float,
    pushes=(),
    fps: float = 25.0,
    model=None,
    joint_noise=None,
) -> Episode:
    """Run the CPU runtime's episode and sample its state at `fps` frames per second
    (the state before each physics step at or after every frame time). joint_noise:
    initial joint offsets (rad, (nu,)) as in `Runner.run`."""
    from lmpc_jax import terrain

    if isinstance(track, str):
        track = terrain.parse_track(track)
    from lmpc_jax.deploy import Runner

    model = render_model(robot, track) if model is None else model
    sampler = _Sampler(model, 1.0 / fps)
    result = Runner(robot, params, model=model).run(
        track, seconds, pushes=tuple(pushes), joint_noise=joint_noise, watch=sampler
    )
    ordered = sampler.samples
    return Episode(
        t=np.array([s[0] for s in ordered]),
        qpos=np.stack([s[1] for s in ordered]),
        mocap_pos=np.stack([s[2] for s in ordered]),
        mocap_quat=np.stack([s[3] for s in ordered]),
        result=result,
        meta={"fps": fps, "track": track.spec(), "seconds": seconds},
    )


# ---------------------------------------------------------------------------------------
# Frames
# ---------------------------------------------------------------------------------------


def _add_arrow(scene, start, end, rgba=(0.95, 0.1, 0.05, 1.0), width=0.04) -> None:
    """Append an arrow geom from `start` to `end` (world, m) to an MjvScene."""
    import mujoco

    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(
        g,
        mujoco.mjtGeom.mjGEOM_ARROW,
        np.zeros(3),
        np.zeros(3),
        np.eye(3).ravel(),
        np.asarray(rgba, np.float32),
    )
    mujoco.mjv_connector(
        g, mujoco.mjtGeom.mjGEOM_ARROW, width, np.asarray(start, float), np.asarray(end, float)
    )
    scene.ngeom += 1


def push_arrow(force_xy, point) -> tuple[np.ndarray, np.ndarray] | None:
    """(start, end) of the arrow drawn for a horizontal force (N) acting at `point` (m):
    a force vector, its tail at the point of application, along the force, length
    PUSH_ARROW_M_PER_N per newton up to PUSH_ARROW_MAX; None for no force."""
    f = np.array([force_xy[0], force_xy[1], 0.0])
    mag = float(np.linalg.norm(f))
    if mag <= 0:
        return None
    length = min(PUSH_ARROW_M_PER_N * mag, PUSH_ARROW_MAX)
    start = np.asarray(point, float)
    return start, start + f / mag * length


def overlay_text(frame: np.ndarray, lines: list[str]) -> np.ndarray:
    """The frame (H, W, 3) uint8 with `lines` written in its top-left corner."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img, "RGBA")
    size = max(8, img.height // 24)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: fixed-size bitmap font
        font = ImageFont.load_default()
    pad, step = size // 2, int(size * 1.3)
    width = max(draw.textlength(s, font=font) for s in lines) if lines else 0
    draw.rectangle([0, 0, width + 2 * pad, pad * 2 + step * len(lines)], fill=(0, 0, 0, 140))
    for i, s in enumerate(lines):
        draw.text((pad, pad + i * step), s, fill=(255, 255, 255, 255), font=font)
    return np.asarray(img)


class FrameRenderer:
    """Renders an Episode's frames: camera following the torso from the side, push arrows
    while pushes act, time and local slope in the corner."""

    def __init__(self, robot, model, track, pushes=(), width: int = 640, height: int = 360):
        import mujoco

        from lmpc_jax import terrain

        for name, v in (("width", width), ("height", height)):
            if not 16 <= int(v) <= MAX_SIZE:
                raise ValueError(f"--{name} {v!r} must be in [16, {MAX_SIZE}] pixels")
        choose_gl_backend()
        self.robot, self.model = robot, model
        self.bp = terrain.breakpoints(track)
        self.pushes = tuple(pushes)
        self.data = mujoco.MjData(model)
        try:
            self.renderer = mujoco.Renderer(model, height=int(height), width=int(width))
        except Exception as e:  # GL libraries present but unusable
            backend = os.environ.get("MUJOCO_GL", "?")
            raise RenderUnavailableError(
                f"MuJoCo cannot render with MUJOCO_GL={backend} ({type(e).__name__}: "
                f"{str(e).splitlines()[0] if str(e) else ''}); install "
                f"{GL_PACKAGES.get(backend, GL_PACKAGES['egl'])} (Debian)"
            ) from None
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = 3.2
        self.camera.azimuth = 90.0  # looking along +y: the robot walks left to right
        self.camera.elevation = -8.0
        self.torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot.torso_body)

    def close(self) -> None:
        self.renderer.close()

    def sample(self, ep: Episode, i: int, note: str = "") -> np.ndarray:
        """Frame of the episode's i-th sample."""
        return self.frame(ep.t[i], ep.qpos[i], ep.mocap_pos[i], ep.mocap_quat[i], note)

    def frame(self, t: float, qpos, mocap_pos, mocap_quat, note: str = "") -> np.ndarray:
        """One RGB frame (H, W, 3) uint8 of the state at time t (s)."""
        import mujoco

        from lmpc_jax import terrain
        from lmpc_jax.world.pushes import push_rows, push_rows_force

        d = self.data
        d.qpos[:] = qpos
        d.mocap_pos[:] = mocap_pos
        d.mocap_quat[:] = mocap_quat
        d.time = t
        mujoco.mj_forward(self.model, d)
        pose = self.robot.torso_pose(d.qpos, np.zeros(self.model.nv))
        x = float(pose["x"])
        self.camera.lookat[:] = [x, float(pose["y"]), float(pose["z"]) - 0.15]
        self.renderer.update_scene(d, camera=self.camera)
        force = push_rows_force(push_rows(self.pushes), t)
        arrow = push_arrow(force, d.xipos[self.torso])
        if arrow is not None:
            _add_arrow(self.renderer.scene, *arrow)
        rgb = self.renderer.render()
        slope = math.degrees(float(terrain.slope_at(self.bp, np.asarray(x))))
        lines = [f"t = {t:5.2f} s", f"slope {slope:+5.1f} deg"]
        if arrow is not None:
            lines.append(f"push {np.hypot(force[0], force[1]):.0f} N")
        if note:
            lines.append(note)
        return overlay_text(rgb, lines)


# ---------------------------------------------------------------------------------------
# Video files
# ---------------------------------------------------------------------------------------


def _check_out(path: str) -> str:
    """The extension of the video file `path` (.mp4 or .gif); ValueError (one line) unless
    it can be written in a folder that exists (not empty, not a folder, not ending in
    '/'). Creates nothing."""
    from lmpc_jax.safeio import check_output_file

    check_output_file(path, "--out", VIDEO_EXTENSIONS, "walk.mp4")
    return os.path.splitext(path)[1].lower()


def render_video(
    robot,
    params,
    track,
    seconds: float,
    out: str,
    pushes=(),
    fps: float = 25.0,
    width: int = 640,
    height: int = 360,
    joint_noise=None,
) -> dict:
    """Render the CPU runtime's episode to `out` (.mp4 or .gif). Returns a summary: the
    path, frames, backend and the episode's metrics. joint_noise: as in `Runner.run`.

    `out` is checked, and its temporary file made (`video.write_video`), before the
    episode is simulated; the video appears under `out` only when it is complete. A
    SIGTERM in here is a `safeio.Terminated` (a KeyboardInterrupt; write_video removes
    its temporary file for it as for Ctrl-C): the command ends as interrupted (one line),
    whatever step it was at; a Ctrl-C landing in a garbage-collector callback is not
    dropped (`safeio.keep_interrupts`)."""
    from lmpc_jax import safeio

    safeio.keep_interrupts()
    with safeio.terminate_as_interrupt():
        return _render_video(
            robot, params, track, seconds, out, pushes, fps, width, height, joint_noise
        )


def _render_video(robot, params, track, seconds, out, pushes, fps, width, height, joint_noise):
    from lmpc_jax import terrain

    _check_out(out)
    if not (1.0 <= float(fps) <= 120.0):
        raise ValueError(f"--fps {fps!r} must be in [1, 120]")
    for name, v in (("width", width), ("height", height)):  # before the model is sized
        if not 16 <= int(v) <= MAX_SIZE:
            raise ValueError(f"--{name} {v!r} must be in [16, {MAX_SIZE}] pixels")
    if isinstance(track, str):
        track = terrain.parse_track(track)
    done = {}

    def frames():
        # runs when write_video asks for the first frame: after its temporary file is made
        done["gl"] = choose_gl_backend()
        model = render_model(robot, track, width, height)
        fr = FrameRenderer(robot, model, track, pushes, width, height)
        try:
            ep = record_episode(robot, params, track, seconds, pushes, fps, model, joint_noise)
            done["result"] = ep.result
            for i in range(len(ep.t)):
                yield fr.sample(ep, i)
            if ep.result.fell:  # hold the last picture for a second, saying so
                still = fr.sample(ep, len(ep.t) - 1, f"fell at {ep.result.time_s:.2f} s")
                for _ in range(int(round(fps))):
                    yield still
        finally:
            fr.close()

    n = write_video(out, frames(), width, height, fps)
    return {"out": out, "frames": n, "fps": fps, "gl": done["gl"], **done["result"].summary()}


# ---------------------------------------------------------------------------------------
# Interactive viewer
# ---------------------------------------------------------------------------------------


class _ViewerClosedError(Exception):
    pass


def view(robot, params, track, seconds: float, pushes=(), realtime: float = 1.0):
    """Show the CPU runtime's episode in MuJoCo's interactive viewer (needs a desktop).

    Runs `Runner.run` and syncs the viewer at every control step, paced to `realtime`
    times wall-clock speed. Returns the episode's metrics (up to closing the window).
    """
    from lmpc_jax import terrain
    from lmpc_jax.glbackend import check_window_system

    check_window_system()  # a desktop set and reachable, else one line (exit 3)
    if os.environ.get("MUJOCO_GL", "").lower() in HEADLESS_BACKENDS:
        raise RenderUnavailableError(
            f"lmpc view needs a window, but MUJOCO_GL={os.environ['MUJOCO_GL']} is headless; "
            "unset MUJOCO_GL"
        )
    import mujoco.viewer

    if isinstance(track, str):
        track = terrain.parse_track(track)
    model = render_model(robot, track)
    state = {"handle": None, "wall0": None}
    dt = robot.control_dt(model)

    def on_sample(m, d):
        h = state["handle"]
        if h is None:
            h = state["handle"] = mujoco.viewer.launch_passive(m, d)
            state["wall0"] = time.perf_counter() - d.time / realtime
        if not h.is_running():
            raise _ViewerClosedError
        h.sync()
        lag = d.time / realtime - (time.perf_counter() - state["wall0"])
        if lag > 0:
            time.sleep(lag)

    from lmpc_jax.deploy import Runner

    sampler = _Sampler(model, dt, on_sample)
    try:
        result = Runner(robot, params, model=model).run(
            track, seconds, pushes=tuple(pushes), watch=sampler
        )
        summary = result.summary()
    except _ViewerClosedError:
        summary = {"closed_at_s": round(float(sampler.samples[-1][0]), 3)}
    finally:
        if state["handle"] is not None:
            state["handle"].close()
    return summary
