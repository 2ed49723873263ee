"""User-facing errors: the CLI prints them on one line and exits with code 2, no traceback."""

from __future__ import annotations

import reprlib

# A message is one line a user reads: a hostile value (a 5000-element array, an integer of 10^4 digits,
# arrays nested 900 deep) is shown shortened, never in full.
_SHOW_MAX = 200


class _Short(reprlib.Repr):
    def repr_int(self, x: int, level: int) -> str:
        # str() of an int past ~4300 digits raises ValueError (CVE-2020-10735 limit); say its size instead
        if x.bit_length() > 200:
            return f"<an integer of about {int(x.bit_length() * 0.30103)} digits>"
        return super().repr_int(x, level)


_repr = _Short()
_repr.maxlevel, _repr.maxlist, _repr.maxtuple, _repr.maxdict = 4, 12, 12, 8
_repr.maxstring, _repr.maxlong, _repr.maxother = 120, 60, 120


def show(value: object) -> str:
    """repr(value), shortened to about 200 characters for a one-line message."""
    try:
        text = repr(value)
    except (RecursionError, ValueError):  # ValueError: an int too long for str()
        text = _repr.repr(value)
    if len(text) > _SHOW_MAX:
        text = _repr.repr(value)
    return text if len(text) <= _SHOW_MAX else text[: _SHOW_MAX - 3] + "..."


class UserError(Exception):
    """A mistake the user can fix: bad input, a missing port, an infeasible request.

    The message must say what is wrong, where (file, key, value) and how to fix it.
    """

    exit_code = 2


class ConfigError(UserError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""

    def __init__(self, where: str, key: str, value: object, fix: str) -> None:
        self.where = where
        self.key = key
        self.value = value
        self.fix = fix
        super().__init__(f"{where}: {key} = {show(value)}: {fix}")


class RecordingError(Exception):
    """The recording can no longer be written (a full disk, an I/O error): the run stops safely with
    its own exit reason (`recording_error`) instead of moving on unrecorded."""
