"""Video files: MP4 through an ffmpeg executable (imageio-ffmpeg's bundled one or a system
ffmpeg), GIF through Pillow.

`write_video(path, frames, ...)` writes into a temporary file beside `path` and renames
it at the end: an interrupted (Ctrl-C; SIGTERM under `safeio.terminate_as_interrupt`, as
lmpc render has it) or failed video never lies under the final name (an older file there
stays as it was) and leaves no temporary file, and the file gets the mode a plain open()
would give.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess

import numpy as np

from lmpc_jax.glbackend import RenderUnavailableError

VIDEO_EXTENSIONS = (".mp4", ".gif")


def find_ffmpeg() -> str | None:
    """An ffmpeg executable: imageio-ffmpeg's bundled one, else ffmpeg on PATH."""
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:  # not installed, or its binary is missing for this platform
        return shutil.which("ffmpeg")


def _no_ffmpeg() -> RenderUnavailableError:
    return RenderUnavailableError(
        "MP4 needs ffmpeg: pip install 'lmpc-jax[render]' (imageio-ffmpeg) or "
        "apt-get install ffmpeg; or write a .gif"
    )


class _Mp4Writer:
    """Streams RGB frames to ffmpeg (H.264, yuv420p: plays everywhere). `name`: the path
    named in messages (the final one when `path` is a temporary file)."""

    def __init__(self, path: str, width: int, height: int, fps: float, name: str | None = None):
        exe = find_ffmpeg()
        if exe is None:
            raise _no_ffmpeg()
        self.path, self.name = path, name or path
        cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24"]
        cmd += ["-s", f"{width}x{height}", "-r", f"{fps:g}", "-i", "-"]
        # yuv420p needs even sizes
        cmd += ["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264", "-pix_fmt", "yuv420p"]
        # -f mp4: the format whatever the file's name (a temporary one ends in .tmp)
        cmd += ["-crf", "23", "-movflags", "+faststart", "-f", "mp4", path]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)

    def write(self, frame: np.ndarray) -> None:
        try:
            self.proc.stdin.write(np.ascontiguousarray(frame, np.uint8).tobytes())
        except BrokenPipeError:  # ffmpeg stopped: say why
            self.close()
            raise RuntimeError(f"ffmpeg stopped writing {self.name}") from None

    def close(self) -> None:
        with contextlib.suppress(BrokenPipeError):
            self.proc.stdin.close()
        err = self.proc.stderr.read().decode(errors="replace")
        if self.proc.wait() != 0:
            raise RuntimeError(f"ffmpeg failed writing {self.name}: {err.strip()[:300]}")

    def abort(self) -> None:
        """Stop ffmpeg without finishing the file."""
        self.proc.kill()
        with contextlib.suppress(OSError):
            self.proc.stdin.close()
        self.proc.wait()
        with contextlib.suppress(OSError):
            self.proc.stderr.close()


class _GifWriter:
    """Collects frames as palette images (1 byte per pixel) and writes an animated GIF."""

    def __init__(self, path: str, fps: float, name: str | None = None):
        self.path, self.name, self.frames = path, name or path, []
        # GIF delays are in hundredths of a second
        self.duration_ms = 10 * max(2, round(100.0 / fps))

    def write(self, frame: np.ndarray) -> None:
        from PIL import Image

        self.frames.append(Image.fromarray(frame).quantize(colors=255))

    def close(self) -> None:
        if not self.frames:
            raise RuntimeError(f"no frames to write to {self.name}")
        first, rest = self.frames[0], self.frames[1:]
        first.save(
            self.path,
            format="GIF",  # whatever the file's name (a temporary one ends in .tmp)
            save_all=True,
            append_images=rest,
            duration=self.duration_ms,
            loop=0,
            optimize=False,
        )

    def abort(self) -> None:
        self.frames = []


def open_writer(path: str, ext: str, width: int, height: int, fps: float, name=None):
    """A frame writer (`write(frame)`, `close()`, `abort()`) for an .mp4 or .gif file
    (`ext`; `path` may be a temporary file: `name` is the path named in messages)."""
    if ext == ".mp4":
        return _Mp4Writer(path, width, height, fps, name)
    return _GifWriter(path, fps, name)


def write_video(path: str, frames, width: int, height: int, fps: float, what="--out") -> int:
    """Write the RGB frames (H, W, 3) uint8 of the iterable `frames` to the video `path`
    (.mp4 or .gif); returns how many. The temporary file beside `path` is made before the
    first frame is asked for (so a folder that takes no files is found before a long
    episode is simulated), renamed to `path` at the end and removed on any failure or
    Ctrl-C (`path` untouched), and on SIGTERM where the caller raises it as
    `safeio.Terminated`, a KeyboardInterrupt, with `safeio.terminate_as_interrupt` (as
    `render.render_video`, lmpc render's, does around the whole command). Errors writing
    are one line naming `what` (the option) and `path`; errors of `frames` itself pass
    unchanged; `frames.close()` is called."""
    from lmpc_jax import safeio

    ext = os.path.splitext(path)[1].lower()
    if ext not in VIDEO_EXTENSIONS:
        raise ValueError(f"{what} {path!r} must end with {' or '.join(VIDEO_EXTENSIONS)}")
    if ext == ".mp4" and find_ffmpeg() is None:
        raise _no_ffmpeg()
    n = 0
    try:
        with safeio.atomic_output(path, what) as tmp:
            writer = open_writer(tmp, ext, width, height, fps, name=path)
            try:
                for frame in frames:
                    with safeio.writing(what, path):
                        writer.write(frame)
                    n += 1
                with safeio.writing(what, path):
                    writer.close()
            except BaseException:
                writer.abort()
                raise
    finally:
        close = getattr(frames, "close", None)
        if callable(close):
            close()
    return n
