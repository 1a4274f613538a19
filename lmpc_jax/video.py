"""Video files: MP4 through an ffmpeg executable (imageio-ffmpeg's bundled one or a system
ffmpeg), GIF through Pillow."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np

from lmpc_jax.glbackend import RenderUnavailableError


def find_ffmpeg() -> str | None:
    """An ffmpeg executable: imageio-ffmpeg's bundled one, else ffmpeg on PATH."""
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:  # not installed, or its binary is missing for this platform
        return shutil.which("ffmpeg")


class _Mp4Writer:
    """Streams RGB frames to ffmpeg (H.264, yuv420p: plays everywhere)."""

    def __init__(self, path: str, width: int, height: int, fps: float):
        exe = find_ffmpeg()
        if exe is None:
            raise RenderUnavailableError(
                "MP4 needs ffmpeg: pip install 'lmpc-jax[render]' (imageio-ffmpeg) or "
                "apt-get install ffmpeg; or write a .gif"
            )
        self.path = path
        cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24"]
        cmd += ["-s", f"{width}x{height}", "-r", f"{fps:g}", "-i", "-"]
        # yuv420p needs even sizes
        cmd += ["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264", "-pix_fmt", "yuv420p"]
        cmd += ["-crf", "23", "-movflags", "+faststart", path]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)

    def write(self, frame: np.ndarray) -> None:
        self.proc.stdin.write(np.ascontiguousarray(frame, np.uint8).tobytes())

    def close(self) -> None:
        self.proc.stdin.close()
        err = self.proc.stderr.read().decode(errors="replace")
        if self.proc.wait() != 0:
            raise RuntimeError(f"ffmpeg failed writing {self.path}: {err.strip()[:300]}")


class _GifWriter:
    """Collects frames as palette images (1 byte per pixel) and writes an animated GIF."""

    def __init__(self, path: str, fps: float):
        self.path, self.frames = path, []
        # GIF delays are in hundredths of a second
        self.duration_ms = 10 * max(2, round(100.0 / fps))

    def write(self, frame: np.ndarray) -> None:
        from PIL import Image

        self.frames.append(Image.fromarray(frame).quantize(colors=255))

    def close(self) -> None:
        if not self.frames:
            raise RuntimeError("no frames to write")
        first, rest = self.frames[0], self.frames[1:]
        first.save(
            self.path,
            save_all=True,
            append_images=rest,
            duration=self.duration_ms,
            loop=0,
            optimize=False,
        )


def open_writer(path: str, ext: str, width: int, height: int, fps: float):
    """A frame writer (`write(frame)`, `close()`) for an .mp4 or .gif file."""
    return _Mp4Writer(path, width, height, fps) if ext == ".mp4" else _GifWriter(path, fps)
