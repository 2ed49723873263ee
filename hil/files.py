"""The one way tbg-hil reads a user's file (a config, `--params`, a URDF, `emulate --config`): bounded.

A config is a few kB. Reading "whatever the path gives" lets `/dev/zero` grow the process until the OOM
killer ends it, and a FIFO nobody writes to hangs the command forever. So: only a regular file (a FIFO,
device or socket is refused by its type, before it is opened), opened without blocking, and at most
`limit` bytes (one more byte read tells a larger file, which is refused instead of truncated). Each
refusal is one `UserError` line: what, where, how to fix it.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from hil.errors import UserError

MAX_BYTES = 4 * 1024 * 1024  # a config or a URDF of an arm is kB; the PA-10's URDF is 12 kB

_KINDS = (
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _kind(mode: int) -> str:
    for test, name in _KINDS:
        if test(mode):
            return name
    return "not a regular file"


def read_bounded(
    path: str | Path, what: str, hint: str, limit: int = MAX_BYTES, label: str | None = None
) -> bytes:
    """The bytes of the regular file `path` (at most `limit`), or a one-line UserError. `what` names
    the file for the message ("config file", "URDF file"); `hint` says how to fix it; `label` starts
    the message (default: the path)."""
    p = Path(label) if label is not None else Path(path)
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise UserError(f"{p}: no such {what}; {hint}") from None
    except OSError as exc:
        raise UserError(f"{p}: cannot read the {what} ({exc.strerror or exc}); {hint}") from None
    if stat.S_ISDIR(st.st_mode):
        raise UserError(f"{p}: is a directory, not a {what}; {hint}")
    if not stat.S_ISREG(st.st_mode):
        raise UserError(f"{p}: is {_kind(st.st_mode)}, not a regular file; a {what} must be a file; {hint}")
    if st.st_size > limit:
        raise UserError(f"{p}: {st.st_size} bytes, larger than a {what} can be ({limit} bytes); {hint}")
    try:
        # O_NONBLOCK: should the path have been swapped for a FIFO since the stat, open does not hang
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise UserError(f"{p}: cannot read the {what} ({exc.strerror or exc}); {hint}") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise UserError(f"{p}: is not a regular file; a {what} must be a file; {hint}")
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise UserError(f"{p}: cannot read the {what} ({exc.strerror or exc}); {hint}") from None
    finally:
        os.close(fd)
    if size > limit:  # it grew after the stat (or a /proc-like file that reports size 0)
        raise UserError(f"{p}: larger than a {what} can be ({limit} bytes); {hint}")
    return b"".join(chunks)
