"""One writer per output: an exclusive lock on OUT.lock, taken before anything checks or writes OUT, and the
storage's error type."""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path

from ..core.config import MjxsweepError


class StorageError(MjxsweepError, RuntimeError):
    """An output file is foreign, half-written, or belongs to another config."""


def lock_path(out: Path) -> Path:
    return Path(out).with_name(Path(out).name + ".lock")


class OutputLock:
    """An exclusive advisory lock on OUT.lock (its content: the holder's pid), kept until `release`."""

    def __init__(self, out: Path):
        self.path = lock_path(out)
        self.made = []  # the folders made for the output, deepest first: removed again if they stay empty
        folder = self.path.parent.absolute()
        while not folder.exists() and folder != folder.parent:
            self.made.append(folder)
            folder = folder.parent
        try:  # a new output folder (e.g. outputs/ in an empty working directory) is made here, before the lock
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise StorageError(f"out: cannot make the folder {self.path.parent}: {err.strerror}") from None
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except FileNotFoundError:  # the folder was removed again meanwhile (another run's lock, released)
                self.path.parent.mkdir(parents=True, exist_ok=True)
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
                os.close(fd)
                raise StorageError(f"out: {out} is being written by another mjxsweep (pid {holder}); wait for it to "
                                   "finish or stop it") from None
            try:  # the file we locked must still be the one at the path (a finishing holder unlinks it)
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        self.fd = fd

    def __enter__(self) -> OutputLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def release(self) -> None:
        """Unlink the lock file while holding it (a waiter that opened it meanwhile sees the inode change), close."""
        if self.fd is None:
            return
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()
        os.close(self.fd)
        self.fd = None
        for folder in self.made:  # a refused or failed run leaves no empty folder behind
            try:
                folder.rmdir()
            except OSError:
                break
