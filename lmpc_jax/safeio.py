"""Careful file I/O: bounded reads of regular files, atomic writes, one-line OS errors.

    text = read_text(path, "policy file", error=PolicyFileError)   # <= 16 MB, regular file
    doc = read_json(path, "config", error=ValueError)              # + JSON, nesting, UTF-8
    atomic_write(path, text)        # tmp file in the same folder + os.replace; no tmp left
    check_writable_file(path, "--export")  # before a long job: the path can be written

The exit-code scheme of every `lmpc` command (also in `lmpc --help` and the README):
2 bad input (including a path that cannot be written, a run folder in use), 3 the
environment lacks something (an optional dependency, a display or OpenGL, disk space),
1 an internal error, 130 interrupted. `exit_code(e)` and `one_line(e)` classify exceptions.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import stat
import tempfile

#: the largest policy, config or metrics file read (bytes)
MAX_FILE_BYTES = 16 * 2**20

EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_ENVIRONMENT = 3
EXIT_INTERRUPTED = 130

#: OS errors that say the machine lacks something, not that the request was wrong
ENVIRONMENT_ERRNOS = frozenset(
    getattr(errno, n)
    for n in ("ENOSPC", "EDQUOT", "EIO", "ENOMEM", "EMFILE", "ENFILE")
    if hasattr(errno, n)
)


class EnvironmentUnavailableError(RuntimeError):
    """Something this machine lacks (an optional dependency, a display, disk space): exit 3."""


def os_error_message(e: OSError, path: str | None = None, doing: str = "writing") -> str:
    """One line for an OSError: what path and why."""
    path = path or e.filename or "?"
    code = e.errno
    if code == errno.ENOSPC:
        return f"no space left on device {doing} {path}"
    if code == getattr(errno, "EDQUOT", -1):
        return f"disk quota exceeded {doing} {path}"
    if code == errno.EROFS:
        return f"cannot write {path}: it is on a read-only file system"
    if code == errno.ENOTDIR:
        return f"cannot use {path}: a part of the path is a file, not a folder"
    if code in (errno.EACCES, errno.EPERM):
        return f"cannot write {path}: permission denied"
    if code == errno.EISDIR:
        return f"{path} is a folder, not a file"
    if code == errno.EEXIST:
        return f"{path} already exists"
    if code == errno.ENOENT:
        return f"{path} does not exist"
    reason = e.strerror or type(e).__name__
    return f"{doing} {path} failed: {reason}"


def _fail(error, msg):
    return error(msg)


def read_bytes(path, what: str = "file", error=ValueError, limit: int = MAX_FILE_BYTES) -> bytes:
    """The bytes of the regular file `path` (at most `limit`); `error(one line)` otherwise."""
    path = os.fspath(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise _fail(error, f"{what} {path!r} does not exist") from None
    except OSError as e:
        raise _fail(error, f"{what} {path!r} cannot be read: {e.strerror}") from None
    if stat.S_ISDIR(st.st_mode):
        raise _fail(error, f"{what} {path!r} is a folder, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise _fail(
            error, f"{what} {path!r} is not a regular file (a device, pipe or socket); not read"
        )
    if st.st_size > limit:
        raise _fail(
            error, f"{what} {path!r} is {st.st_size} bytes, more than the {limit} bytes allowed"
        )
    try:
        with open(path, "rb") as f:
            data = f.read(limit + 1)
    except OSError as e:
        raise _fail(error, f"{what} {path!r} cannot be read: {e.strerror}") from None
    if len(data) > limit:
        raise _fail(error, f"{what} {path!r} is more than the {limit} bytes allowed")
    return data


def read_text(path, what: str = "file", error=ValueError, limit: int = MAX_FILE_BYTES) -> str:
    """`read_bytes` decoded as UTF-8."""
    data = read_bytes(path, what, error, limit)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise _fail(error, f"{what} {os.fspath(path)!r} is not UTF-8 text: {e}") from None


def parse_json(text: str, what: str = "JSON", error=ValueError):
    """json.loads with its failures (syntax, nesting, huge integers) as `error(one line)`."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise _fail(error, f"{what} is not valid JSON: {e}") from None
    except RecursionError:
        raise _fail(error, f"{what} is nested too deeply to be a valid document") from None
    except ValueError as e:  # e.g. an integer of more digits than Python converts
        raise _fail(error, f"{what} is not a valid document: {str(e).splitlines()[0]}") from None


def read_json(path, what: str = "file", error=ValueError, limit: int = MAX_FILE_BYTES):
    """The JSON document in `path`, read with `read_text`."""
    text = read_text(path, what, error, limit)
    return parse_json(text, f"{what} {os.fspath(path)!r}", error)


def atomic_write(path, data: str | bytes, fsync: bool = True) -> str:
    """Write `data` to `path` through a temporary file in the same folder and os.replace:
    readers see the old or the new file, never a part; the temporary file is removed
    whatever happens (KeyboardInterrupt included)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode("utf-8") if isinstance(data, str) else data)
            f.flush()
            if fsync:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def check_writable_folder(folder, what: str) -> None:
    """Raise ValueError (one line) unless `folder` is, or can be made, a writable folder.
    Creates nothing."""
    folder = os.path.abspath(os.fspath(folder))
    probe = folder
    while not os.path.exists(probe):
        parent = os.path.dirname(probe)
        if parent == probe:
            break
        probe = parent
    if not os.path.isdir(probe):
        raise ValueError(f"{what} {folder!r} cannot be made: {probe!r} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ValueError(f"{what} {folder!r} cannot be written: no write permission in {probe!r}")
    try:
        st = os.statvfs(probe)
    except (OSError, AttributeError):
        return
    if st.f_flag & getattr(os, "ST_RDONLY", 1):
        raise ValueError(f"{what} {folder!r} cannot be written: {probe!r} is read-only")


def check_writable_file(path, what: str) -> None:
    """Raise ValueError (one line) unless the file `path` can be written (creates nothing)."""
    path = os.fspath(path)
    if os.path.isdir(path):
        raise ValueError(f"{what} {path!r} is a folder; give a file path")
    if os.path.exists(path) and not os.path.isfile(path):
        raise ValueError(f"{what} {path!r} is not a regular file")
    check_writable_folder(os.path.dirname(os.path.abspath(path)), f"{what}'s folder of")


def exit_code(e: BaseException) -> int:
    """The exit code of an exception under the scheme above."""
    if isinstance(e, KeyboardInterrupt):
        return EXIT_INTERRUPTED
    if isinstance(e, EnvironmentUnavailableError | ModuleNotFoundError):
        return EXIT_ENVIRONMENT
    code = getattr(e, "exit_code", None)
    if isinstance(code, int):
        return code
    if isinstance(e, OSError) and e.errno in ENVIRONMENT_ERRNOS:
        return EXIT_ENVIRONMENT
    if isinstance(e, OSError | ValueError):
        return EXIT_BAD_INPUT
    return EXIT_INTERNAL


def one_line(e: BaseException, limit: int = 300) -> str:
    """The first line of an exception's message, at most `limit` characters."""
    if isinstance(e, ModuleNotFoundError) and e.name:
        return (
            f"the optional dependency {e.name!r} is not installed "
            f"(pip install {_PIP_NAMES.get(e.name, e.name)})"
        )
    if isinstance(e, OSError) and e.errno is not None and not _has_own_text(e):
        msg = os_error_message(e)
    else:
        text = str(e).strip()
        msg = text.splitlines()[0] if text else type(e).__name__
    return msg if len(msg) <= limit else msg[: limit - 3] + "..."


def _has_own_text(e: OSError) -> bool:
    # OSError(errno, strerror[, filename]) prints "[Errno N] strerror: 'file'": ours is clearer
    return not (len(e.args) >= 2 and isinstance(e.args[0], int))


_PIP_NAMES = {
    "matplotlib": "matplotlib, or the plot extra: pip install -e '.[plot]'",
    "PIL": "pillow, or the render extra: pip install -e '.[render]'",
    "imageio_ffmpeg": "imageio-ffmpeg, or the render extra: pip install -e '.[render]'",
    "tensorboardX": "tensorboardX",
}
