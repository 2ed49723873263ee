"""User-facing errors: the CLI prints them on one line and exits with code 2, no traceback."""

from __future__ import annotations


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
        super().__init__(f"{where}: {key} = {value!r}: {fix}")
