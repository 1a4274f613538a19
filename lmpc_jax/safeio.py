"""Careful file I/O: bounded reads of regular files, atomic writes, one-line OS errors.

    text = read_text(path, "policy file", error=PolicyFileError)   # <= 16 MB, regular file
    doc = read_json(path, "config", error=ValueError)              # + JSON, nesting, UTF-8
    atomic_write(path, text)        # tmp file in the same folder + os.replace; no tmp left
    atomic_write_all({a: x, b: y})  # both written in full before either is renamed
    check_writable_file(path, "--export")  # before a long job: the path can be written
    check_output_file(path, "--out", (".png",), "curves.png")  # a file the user named
    check_output_path(path, "--export", "my_policy.json")  # its missing folders made later
    with atomic_output(path, "--out") as tmp: ...   # a writer that needs a path (ffmpeg)
    with terminate_as_interrupt(): ...  # SIGTERM cleans up as Ctrl-C does (Terminated)
    keep_interrupts()               # a Ctrl-C landing in a gc callback is not lost
    interrupts_after_imports()      # (a program's) a Ctrl-C in an import waits for its end
    from_interrupt(e)               # an error a Ctrl-C caused (an extension's failed import)
    end_interrupted()               # the program's end after its 'interrupted' line: exit 130
    with writing("--out", path): ...  # OSErrors as one line naming the option and the path

Files written through a temporary file get the mode a plain open() would give: an
existing file's own mode, else 0o666 less the umask (not mkstemp's 0o600).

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
from typing import NoReturn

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
    if code == errno.EPIPE and path == "?":  # (the output a pipe's reader closed: `| head`)
        return "the output was closed before it was all written (broken pipe)"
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


class _DuplicateKeyError(ValueError):
    pass


def _no_duplicate_keys(pairs):
    out = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKeyError(key)
        out[key] = value
    return out


def parse_json(text: str, what: str = "JSON", error=ValueError):
    """json.loads with its failures (syntax, nesting, huge integers, a key given twice in
    an object, whose later value JSON parsers would silently keep) as `error(one line)`."""
    try:
        return json.loads(text, object_pairs_hook=_no_duplicate_keys)
    except _DuplicateKeyError as e:
        key = str(e.args[0])
        raise _fail(
            error, f"{what} gives the key {key[:60]!r} twice in one object; give each key once"
        ) from None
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


def _read_umask() -> int:
    """The process's umask, without changing it where the OS tells it (Linux >= 4.7);
    elsewhere set and restored at once (another thread creating a file meanwhile would
    get the mode 0o666 & ~0o022, as under the usual umask)."""
    try:
        with open("/proc/self/status", "rb") as f:
            for line in f:
                if line.startswith(b"Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def new_file_mode() -> int:
    """The permission bits a plain open(path, "w") gives a new file: 0o666 less the umask."""
    return 0o666 & ~_read_umask()


def _mode_for(path: str) -> int:
    """The mode `path` should have after a rewrite: its own if it is a regular file (as
    open() keeps it), else a new file's."""
    try:
        st = os.stat(path)
    except OSError:
        return new_file_mode()
    return stat.S_IMODE(st.st_mode) if stat.S_ISREG(st.st_mode) else new_file_mode()


class WriteError(OSError):
    """Writing a path the user gave failed: str() is one line naming the option and the
    path (never a temporary file); errno is the cause's (a full disk stays exit 3)."""

    def __init__(self, message: str, code: int | None = None):
        super().__init__(message)
        self.errno = code


def write_error(e: OSError, what: str | None, path) -> OSError:
    """`e` as one line about the user's `path`: WriteError("WHAT PATH: cannot write there
    (REASON)") when `what` names an option, else an OSError of e's kind with filename
    `path` (no temporary file's name)."""
    path = os.fspath(path)
    if isinstance(e, WriteError) or e.errno is None:
        return e
    if what is None:
        return type(e)(e.errno, e.strerror or os.strerror(e.errno), path)
    reason = e.strerror or os.strerror(e.errno)
    return WriteError(f"{what} {path!r}: cannot write there ({reason})", e.errno)


@contextlib.contextmanager
def writing(what: str | None, path):
    """Inside, an OSError becomes `write_error(e, what, path)`."""
    try:
        yield
    except OSError as e:
        err = write_error(e, what, path)
        if err is e:
            raise
        raise err from None


def _temp_for(path: str) -> tuple[int, str]:
    folder = os.path.dirname(os.path.abspath(path))
    return tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp", dir=folder)


def _unlink_quietly(path: str) -> None:
    with contextlib.suppress(OSError):
        os.unlink(path)


@contextlib.contextmanager
def atomic_output(path, what: str | None = None):
    """The path of a new empty temporary file in `path`'s folder (made now: a real check
    that the folder takes files); when the block ends without an exception it gets the
    mode of `_mode_for(path)` and is renamed to `path`, else it is removed (Ctrl-C
    included) and `path` is untouched. Only the making, chmod and rename are reported
    through `write_error(e, what, path)`: the block's own errors pass unchanged."""
    path = os.fspath(path)
    with writing(what, path):
        fd, tmp = _temp_for(path)
        os.close(fd)
    try:
        yield tmp
        with writing(what, path):
            os.chmod(tmp, _mode_for(path))
            os.replace(tmp, path)
    except BaseException:
        _unlink_quietly(tmp)
        raise


class Terminated(KeyboardInterrupt):
    """A SIGTERM inside `terminate_as_interrupt`: a KeyboardInterrupt, so that the clean-up
    a Ctrl-C gets runs for it too and the command ends as an interrupted one (one line,
    exit 130)."""


@contextlib.contextmanager
def terminate_as_interrupt():
    """Inside, SIGTERM raises `Terminated` in the main thread instead of ending the process
    on the spot (which leaves `atomic_output`'s temporary file behind): the block's
    clean-up runs as for Ctrl-C. A SIGTERM more while that clean-up runs is ignored; after
    the block, SIGTERM ends the process again. Nothing changes outside the main thread or
    where SIGTERM already has a handler of its own (an outer block's, say)."""
    import signal
    import threading

    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
    ):
        yield
        return
    received = []

    def handler(signum, frame):
        if not received:
            received.append(signum)
            raise Terminated("terminated (SIGTERM)")

    handler._lmpc_terminate = True  # (`is_terminate_handler`: checkpoint.save holds it)
    signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def is_terminate_handler(handler) -> bool:
    """Whether `handler` (a signal.getsignal result) is the SIGTERM handler of a
    `terminate_as_interrupt` block: a block that must not be cut short (a checkpoint
    write) may hold it, then call it to raise `Terminated` once the block is done."""
    return getattr(handler, "_lmpc_terminate", False) is True


def keep_interrupts() -> None:
    """Install (once) a sys.unraisablehook that passes on a KeyboardInterrupt which Python
    would otherwise drop: one raised where exceptions cannot propagate (a garbage
    collector callback, JAX has one; a __del__; a weakref callback) is printed as
    "Exception ignored in ..." with a traceback, and the program goes on as if Ctrl-C
    had not been pressed. Here it is raised again in the main thread a moment later
    (`_thread.interrupt_main`, from a thread of its own started now: raised in the hook
    it would be dropped too), with no traceback. Everything else goes to the hook that
    was there.

    The hook only sets a flag: it starts no thread and waits for nothing, and the
    interrupt is raised again only while the main thread is not in the hook. (While a C
    extension initialises, the interrupt raised again can land in JAX's gc callback once
    more, and again; a hook that started a thread per interrupt was itself hit by one
    while it waited for that thread to start, and the Ctrl-C was lost: the command went
    on, 7 of 20 Ctrl-Cs 2-9 s into lmpc train on a busy machine.)"""
    import _thread
    import sys
    import threading
    import time

    previous = sys.unraisablehook
    if getattr(previous, "_lmpc_keeps_interrupts", False):
        return
    wanted = threading.Event()

    def in_hook() -> bool:
        return _in_stack(_main_frame(), lambda code: code is hook.__code__)

    def raise_again():
        while True:
            wanted.wait()
            wanted.clear()
            time.sleep(0.01)
            while in_hook():
                time.sleep(0.001)
            _thread.interrupt_main()

    def hook(unraisable):
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            wanted.set()
            return
        previous(unraisable)

    threading.Thread(target=raise_again, name="lmpc-keep-interrupts", daemon=True).start()
    hook._lmpc_keeps_interrupts = True
    sys.unraisablehook = hook


def interrupts_after_imports() -> None:
    """Install (once; in the main thread, where SIGINT has Python's own handler) a SIGINT
    handler that raises KeyboardInterrupt as Python's does, except while the main thread
    imports a module: then the interrupt waits until that import (the outermost) is done
    and is raised there (a thread of its own looks every 20 ms). For a program's entry
    point: a Ctrl-C landing in an import was lost or garbled, as libraries import their
    optional parts under `except BaseException` (trimesh, which MuJoCo's MJX imports: the
    Ctrl-C was swallowed and lmpc train went on) or turn it into an ImportError (pybind11,
    `from_interrupt`). An import takes seconds at most; `checkpoint`'s hold of Ctrl-C
    while a step is written takes this handler as Python's (`is_ctrl_c_handler`)."""
    import _thread
    import signal
    import threading
    import time

    main = threading.main_thread()
    if threading.current_thread() is not main:
        return
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        return  # ours already, or the program's own (or SIGINT ignored)
    pending = threading.Event()

    def importing(frame) -> bool:
        return _in_stack(frame, lambda code: code.co_filename.startswith(_IMPORTLIB))

    def handler(signum, frame):
        if importing(frame):
            pending.set()
            return
        pending.clear()
        raise KeyboardInterrupt

    def raise_after_import():
        while True:
            pending.wait()
            time.sleep(0.02)
            if pending.is_set() and not importing(_main_frame()):
                pending.clear()
                _thread.interrupt_main()  # (calls `handler` in the main thread)

    handler._lmpc_ctrl_c = True
    threading.Thread(target=raise_after_import, name="lmpc-ctrl-c", daemon=True).start()
    signal.signal(signal.SIGINT, handler)


#: the file name of the import machinery's frames (`interrupts_after_imports`)
_IMPORTLIB = "<frozen importlib._bootstrap"


def _main_frame():
    """The main thread's current frame (None where the interpreter cannot tell)."""
    import sys
    import threading

    return getattr(sys, "_current_frames", dict)().get(threading.main_thread().ident)


def _in_stack(frame, test) -> bool:
    """Whether `test(code)` holds for the code of `frame` or of a frame that called it."""
    while frame is not None:
        if test(frame.f_code):
            return True
        frame = frame.f_back
    return False


def is_ctrl_c_handler(handler) -> bool:
    """Whether `handler` (a signal.getsignal result) raises KeyboardInterrupt for Ctrl-C:
    Python's own, or `interrupts_after_imports`'."""
    import signal

    return handler is signal.default_int_handler or getattr(handler, "_lmpc_ctrl_c", False)


def from_interrupt(e: BaseException) -> bool:
    """Whether `e` is a KeyboardInterrupt or an error that one caused: a Ctrl-C landing
    while a C++ extension module initialises (MuJoCo's, pybind11) comes out as
    ImportError("initialization failed") whose cause is the KeyboardInterrupt."""
    seen = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


def end_interrupted() -> NoReturn:
    """End the process at once with EXIT_INTERRUPTED: for a program's entry point, once
    its one 'interrupted' line is printed and its clean-up is done (the run lock released,
    the checkpoint step settled: they run while the KeyboardInterrupt unwinds). From here
    SIGINT and SIGTERM are ignored; stdout, stderr and logging are flushed, a JAX cluster
    this process joined is left (`jax.distributed.shutdown`, as at a normal exit), then
    os._exit: Python's own shutdown is skipped, which crashed (SIGSEGV, exit 139) when
    the Ctrl-C or SIGTERM had landed while JAX compiled, its threads still at work."""
    import logging
    import signal
    import sys

    for signum in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(ValueError, OSError):  # (ValueError: not the main thread)
            signal.signal(signum, signal.SIG_IGN)
    if "jax" in sys.modules:
        with contextlib.suppress(Exception):
            from jax._src import distributed

            if getattr(distributed.global_state, "client", None) is not None:
                sys.modules["jax"].distributed.shutdown()
    with contextlib.suppress(Exception):
        for handler in list(logging.getLogger().handlers):
            handler.flush()
    for stream in (sys.stdout, sys.stderr, sys.__stdout__, sys.__stderr__):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(EXIT_INTERRUPTED)


def atomic_write(path, data: str | bytes, fsync: bool = True, what: str | None = None) -> str:
    """Write `data` to `path` through a temporary file in the same folder and os.replace:
    readers see the old or the new file, never a part; the temporary file is removed
    whatever happens (KeyboardInterrupt included). The file gets the mode open() would
    give it (`_mode_for`). An OSError names `path`, not the temporary file; with `what`
    (an option, "--out"), it is a WriteError naming both."""
    path = os.fspath(path)
    with writing(what, path):
        fd, tmp = _temp_for(path)
    try:
        with writing(what, path):
            with os.fdopen(fd, "wb") as f:
                _fill(f, data, fsync)
            os.chmod(tmp, _mode_for(path))
            os.replace(tmp, path)
    except BaseException:
        _unlink_quietly(tmp)
        raise
    return path


def atomic_write_all(files: dict, fsync: bool = True, what: str | None = None) -> list[str]:
    """`atomic_write` of several files as one ({path: data}): each is written in full to
    a temporary file in its folder before any is renamed, so a failed write (a full disk)
    leaves every old file as it was, never some new beside some old; the temporary files
    are removed whatever happens. Returns the paths."""
    paths = [os.fspath(p) for p in files]
    with contextlib.ExitStack() as stack:
        tmps = [stack.enter_context(atomic_output(p, what)) for p in paths]
        for path, tmp, data in zip(paths, tmps, files.values(), strict=True):
            with writing(what, path), open(tmp, "wb") as f:
                _fill(f, data, fsync)
    return paths


def _fill(f, data: str | bytes, fsync: bool) -> None:
    f.write(data.encode("utf-8") if isinstance(data, str) else data)
    f.flush()
    if fsync:
        os.fsync(f.fileno())


def check_writable_folder(folder, what: str, named=None, named_what: str | None = None) -> None:
    """Raise ValueError (one line) unless `folder` is, or can be made, a writable folder.
    Creates nothing that stays (a probe file is made and removed); named: the user's path
    in it (a file or prefix) that a refusal of new files names, as `named_what` (default
    `what`)."""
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
        st = None
    if st is not None and st.f_flag & getattr(os, "ST_RDONLY", 1):
        raise ValueError(f"{what} {folder!r} cannot be written: {probe!r} is read-only")
    # what the permission bits do not tell (root writes anywhere they allow; /proc and
    # the like refuse new files): a file made there and removed at once
    try:
        fd, name = tempfile.mkstemp(prefix=".lmpc-write-probe-", dir=probe)
    except OSError as e:  # (worded as a failed write, safeio.WriteError)
        target = folder if named is None else os.fspath(named)
        raise ValueError(
            f"{named_what or what} {target!r}: cannot write there "
            f"({e.strerror or type(e).__name__})"
        ) from None
    os.close(fd)
    os.unlink(name)


def check_writable_file(path, what: str) -> None:
    """Raise ValueError (one line) unless the file `path` can be written (creates nothing)."""
    path = os.fspath(path)
    if os.path.isdir(path):
        raise ValueError(f"{what} {path!r} is a folder; give a file path")
    if os.path.exists(path) and not os.path.isfile(path):
        raise ValueError(f"{what} {path!r} is not a regular file (a device, pipe or socket)")
    folder = os.path.dirname(os.path.abspath(path))
    check_writable_folder(folder, f"{what}'s folder of", named=path, named_what=what)


def check_output_path(
    path,
    what: str,
    example: str,
    *,
    give: str = "a file path",
    empty_example: str | None = None,
    note: str = "",
) -> str:
    """Raise ValueError (one line naming `what`, the path and what to give instead) unless
    `path` can name an output whose missing parent folders are made later, when it is
    written: not empty, not ending in a path separator, not a folder, and the first of its
    parent folders that exists is a folder, not a file. `example`: the name suggested in a
    folder given instead ("curves.png", "my_run"); `empty_example`: the suggestion for an
    empty path (default `example`); `give`: what to give ("a file path", "a path prefix");
    `note`: appended to the two folder messages. Creates nothing; returns `path`."""
    path = os.fspath(path)
    if not path.strip():
        raise ValueError(f"{what} is empty; give {give} (e.g. {empty_example or example})")
    seps = tuple(s for s in (os.sep, os.altsep) if s)
    if path.endswith(seps):
        raise ValueError(
            f"{what} {path!r} ends with {path[-1]!r}: that is a folder; give {give} in it "
            f"(e.g. {os.path.join(path, example)}){note}"
        )
    if os.path.isdir(path):
        raise ValueError(
            f"{what} {path!r} is a folder; give {give} in it "
            f"(e.g. {os.path.join(path, example)}){note}"
        )
    parent = first_existing_parent(path)
    if not os.path.isdir(parent):
        raise ValueError(f"{what} {path!r}: {parent!r} is a file, not a folder")
    return path


def first_existing_parent(path) -> str:
    """The nearest parent folder of `path` that exists (or anything there: a file), as the
    path spells it ("." for a bare name)."""
    probe = os.path.dirname(os.fspath(path)) or os.curdir
    while not os.path.exists(probe):
        up = os.path.dirname(probe) or os.curdir
        if up == probe:
            break
        probe = up
    return probe


def check_output_file(path, what: str, suffixes=(), example: str | None = None) -> str:
    """Raise ValueError (one line naming `what`, the path and what is allowed) unless
    `path` names a file that can be written in a folder that exists: the checks of
    `check_output_path` (not empty, not ending in a path separator, not a folder, not
    under a file), with one of `suffixes` (lower case, e.g. (".png",); () for any), its
    folder there, not a device or pipe. `example`: a file name suggested for a folder.
    Creates nothing; returns `path`."""
    path = os.fspath(path)
    name = example or "out" + (suffixes[0] if suffixes else "")
    check_output_path(path, what, name)
    ext = os.path.splitext(path)[1].lower()
    if suffixes and ext not in suffixes:
        raise ValueError(
            f"{what} {path!r} must end with {' or '.join(suffixes)}"
            + (f", not {ext}" if ext else "")
        )
    check_existing_folder(os.path.dirname(path) or ".", f"{what} {path!r}:")
    check_writable_file(path, what)
    return path


def check_existing_folder(folder, what: str) -> None:
    """Raise ValueError (one line) unless `folder` exists and is a folder (an output's
    parent is not made for it)."""
    folder = os.fspath(folder)
    if os.path.isdir(folder):
        return
    if os.path.exists(folder):
        raise ValueError(f"{what} {folder!r} is a file, not a folder")
    raise ValueError(f"{what} folder {folder!r} does not exist (create it first)")


def exit_code(e: BaseException) -> int:
    """The exit code of an exception under the scheme above (EXIT_INTERRUPTED also for
    an error a Ctrl-C caused, `from_interrupt`)."""
    if from_interrupt(e):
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
