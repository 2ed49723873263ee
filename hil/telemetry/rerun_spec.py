"""The `--rerun MODE[=TARGET]` option, parsed without importing rerun (which costs ~0.5 s at start-up).

One syntax for every command (run, simulate, compare, emulate); `hil.telemetry.rerun_sink` builds the
sink from the parsed `RerunSpec`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from hil.errors import UserError

MODES: tuple[str, ...] = ("spawn", "connect", "serve", "save", "off")
DEFAULT_CONNECT_URL = "rerun+http://127.0.0.1:9876/proxy"
DEFAULT_GRPC_PORT = 9876
DEFAULT_WEB_PORT = 9090


def has_display(env: Mapping[str, str] = os.environ) -> bool:
    """A viewer window can open: X11 or Wayland. Without one `rr.spawn` hangs ~11 s, then fails."""
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def default_rerun_mode(env: Mapping[str, str] = os.environ) -> str:
    """`spawn` on a desktop, `off` without a display or on CI (the CI variable set)."""
    if env.get("CI") or not has_display(env):
        return "off"
    return "spawn"


@dataclass(frozen=True)
class RerunSpec:
    """A parsed `--rerun` value: the mode and its optional target (URL, [HOST:]PORT or PATH.rrd)."""

    mode: str
    target: str | None = None


RERUN_HELP = (
    "live plots: spawn[=PORT] | connect[=URL] | serve[=[HOST:]PORT] | save=PATH.rrd (or just PATH.rrd) | off "
    "(default: spawn with a display, off without one or on CI)"
)


def parse_rerun_spec(text: str | None, env: Mapping[str, str] = os.environ) -> RerunSpec:
    """`--rerun MODE[=TARGET]` to a `RerunSpec`; None gives the default mode. Bad input: `UserError`."""
    if text is None or text == "":
        return RerunSpec(default_rerun_mode(env))
    mode, sep, target = text.partition("=")
    mode = mode.strip().lower()
    if not sep and mode.endswith(".rrd"):
        check_target("save", text, where=f"--rerun {text!r}")
        return RerunSpec("save", text)
    if mode not in MODES:
        raise UserError(f"--rerun {text!r}: unknown mode {mode!r}; use one of {RERUN_HELP.split(': ', 1)[1]}")
    spec = RerunSpec(mode, target or None)
    check_target(spec.mode, spec.target, where=f"--rerun {text!r}")
    return spec


def add_rerun_argument(parser: object) -> None:
    """Add `--rerun MODE[=TARGET]` to an argparse parser (for run, simulate, compare, emulate)."""
    parser.add_argument("--rerun", metavar="MODE[=TARGET]", default=None, help=RERUN_HELP)  # type: ignore[attr-defined]


def check_target(mode: str, target: str | None, where: str) -> None:
    if mode == "save":
        if not target or not target.endswith(".rrd"):
            raise UserError(f"{where}: save needs a file name ending in .rrd, e.g. save=run.rrd")
        parent = Path(target).expanduser().parent
        if not parent.is_dir():
            raise UserError(f"{where}: directory {parent} does not exist; create it or choose another path")
    elif mode == "connect":
        if target and not target.startswith(("rerun://", "rerun+http://", "rerun+https://")):
            raise UserError(
                f"{where}: the URL must start with rerun+http://, rerun+https:// or rerun:// "
                f"and end in /proxy, e.g. {DEFAULT_CONNECT_URL}"
            )
    elif mode in ("serve", "spawn") and target:
        parse_bind(target, where)


def parse_bind(target: str | None, where: str) -> tuple[str, int]:
    """`[HOST:]PORT` for serve; localhost unless the user names another interface."""
    if not target:
        return "127.0.0.1", DEFAULT_GRPC_PORT
    host, sep, port = target.rpartition(":")
    if not sep:
        host, port = "127.0.0.1", target
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not 0 < number < 65536:
        raise UserError(f"{where}: serve takes [HOST:]PORT with PORT in 1..65535, e.g. serve=127.0.0.1:9876")
    return host or "127.0.0.1", number
