"""Files written whole or not at all: a temporary file beside the target, flushed to disk, then renamed.

A reader (or a resumed run) then sees either the old file or the complete new one, never a truncated one,
whatever kills the writer: a signal, a full disk, a crash. A failed write removes its temporary file and raises
:class:`OutputError`, one line naming the file and the cause. :func:`check_writable` tries a folder before any
work is done, so that an unwritable output is refused in the first second instead of after an hour's episodes.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Iterator

__all__ = ["OutputError", "atomic_output", "atomic_write_text", "atomic_write_bytes", "atomic_write_json",
           "check_writable", "describe"]


def _default_mode() -> int:
    """The mode an ordinary ``open(path, "w")`` gives a new file under this process's umask (mkstemp gives
    0600, which would hide results from the other users of a shared machine)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


_MODE = _default_mode()


class OutputError(OSError):
    """A file could not be written (or a folder cannot be): the message names it and says why, in one line."""

    def __str__(self) -> str:
        return str(self.strerror)


def describe(err: OSError) -> str:
    """The cause of an OS error in words ("no space left on the device", "permission denied", ...)."""
    if err.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
        return "no space left (the disk or the file size limit is full)"
    return (err.strerror or str(err)).lower() if err.errno else str(err)


@contextlib.contextmanager
def atomic_output(path: str | Path, suffix: str | None = None) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; on leaving the block it is flushed to disk and renamed to
    ``path``. On an error inside the block (or while flushing) the temporary file is removed and the target is
    left as it was. ``suffix`` (default: the target's) keeps writers that add an extension (SB3's ``save`` adds
    ``.zip``) from writing elsewhere."""
    path = Path(path)
    folder = path.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix if suffix is None else suffix,
                                        dir=folder)
        os.close(fd)
    except OSError as err:
        raise OutputError(err.errno, f"cannot write {path}: {describe(err)}") from None
    tmp = Path(tmp_name)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, _MODE)
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise OutputError(err.errno, f"cannot write {path}: {describe(err)}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    with contextlib.suppress(OSError):            # the rename itself on disk (not every file system allows it)
        dir_fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; the path."""
    with atomic_output(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
    return Path(path)


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; the path."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | Path, data: Any, indent: int | None = 1) -> Path:
    """Write ``data`` as JSON to ``path`` atomically; the path."""
    return atomic_write_text(path, json.dumps(data, indent=indent))


def check_writable(folder: str | Path, what: str = "output folder") -> Path:
    """Create ``folder`` if needed and write and remove a probe file in it; an :class:`OutputError` naming it
    otherwise (before any work is done)."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=".write-check.", dir=folder)
        try:
            os.write(fd, b"x")
            os.fsync(fd)
        finally:
            os.close(fd)
            os.unlink(name)
    except OSError as err:
        raise OutputError(err.errno, f"{what} {folder} is not writable: {describe(err)}") from None
    return folder
