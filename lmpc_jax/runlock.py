"""A lock on a run folder while a training writes to it.

    with RunLock.acquire(run_dir, warn=print):
        ...  # only this process writes run_dir

The lock is the file RUN_DIR/.lock, created exclusively (O_CREAT | O_EXCL), holding the
holder's pid, host and start time. A second writer is refused with one line naming the
holder (`RunLockedError`, bad input: exit 2). A lock whose holder is gone (a pid that no
longer runs on this host, e.g. after SIGKILL) is taken over with a warning; a lock held
from another host is never taken over (delete the file by hand if that host is gone).
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import socket
import time

LOCK_NAME = ".lock"
#: a lock file that stays empty this long (s) is the leftover of a killed writer
_EMPTY_GRACE_S = 10.0


class RunLockedError(ValueError):
    """The run folder is being written by another training."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by another user
        return True
    except OSError:
        return True
    return True


def _read(path):
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read(4096)
    except OSError:
        return None
    try:
        info = json.loads(text)
    except ValueError:
        return None
    return info if isinstance(info, dict) else None


def holder(run_dir: str) -> str | None:
    """Read-only: the one-line refusal if a live training holds `run_dir`'s lock, else None
    (no lock, or a stale one that `RunLock.acquire` will take over)."""
    path = os.path.join(run_dir, LOCK_NAME)
    if not os.path.exists(path):
        return None
    info = _read(path)
    try:
        if RunLock._stale(path, info, socket.gethostname()) is not None:
            return None
    except RunLockedError as e:
        return str(e)
    return _refusal(run_dir, path, info)


def _refusal(run_dir, path, info) -> str:
    return (
        f"run folder {run_dir!r} is in use by pid {info.get('pid')} on {info.get('host')} "
        f"since {info.get('started')}; wait for that training to end (or, if it is gone, "
        f"delete {path})"
    )


class RunLock:
    def __init__(self, path: str, info: dict):
        self.path, self.info = path, info

    @classmethod
    def acquire(cls, run_dir: str, warn=print) -> RunLock:
        """Take the lock of `run_dir` (an existing folder); RunLockedError if it is held."""
        path = os.path.join(run_dir, LOCK_NAME)
        info = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        }
        for _ in range(5):
            try:
                fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                holder = _read(path)
                stale = cls._stale(path, holder, info["host"])
                if stale is None:
                    raise RunLockedError(_refusal(run_dir, path, holder)) from None
                warn(f"warning: taking over the lock of {run_dir!r}: {stale}")
                cls._remove(path)
                continue
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                json.dump(info, f)
            return cls(path, info)
        raise RunLockedError(f"run folder {run_dir!r}: could not take its lock {path}")

    @staticmethod
    def _stale(path, holder, host):
        """Why the lock at `path` is stale, or None if its holder may still be writing."""
        if holder is None:
            try:
                age = time.time() - os.path.getmtime(path)
            except OSError:
                return "it vanished"
            if age < _EMPTY_GRACE_S:
                # being written right now by its creator: treat as held
                raise RunLockedError(
                    f"run folder {os.path.dirname(path)!r} is being locked by another "
                    "training right now"
                )
            return "its lock file is empty or unreadable (a writer killed while locking)"
        pid = holder.get("pid")
        if holder.get("host") != host or not isinstance(pid, int) or isinstance(pid, bool):
            return None
        if _alive(pid):  # this process too: another thread's training
            return None
        return f"its holder, pid {pid} (since {holder.get('started')}), is no longer running"

    @staticmethod
    def _remove(path):
        # rename first: of two processes taking over the same stale lock, one wins
        tmp = f"{path}.stale-{os.getpid()}"
        try:
            os.rename(path, tmp)
        except FileNotFoundError:
            return
        os.unlink(tmp)

    def release(self):
        holder = _read(self.path)
        if (
            holder is not None
            and holder.get("pid") == self.info["pid"]
            and (holder.get("started") == self.info["started"])
        ):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()
        return False
