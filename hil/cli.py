"""`tbg-hil`: the command line. Thin: parse, build objects, call, print.

Each subcommand lives in `hil/commands/<name>.py` and exposes `register(subparsers)`, which adds
its parser and sets `func(args) -> int`. A `UserError` anywhere becomes one line on stderr and
exit code 2; no traceback for a user's mistake. Neither is there one when stdout is closed early
(`tbg-hil run | head -1`): the output is cut short, said so on one line, exit code 2.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import re
import select
import sys
from collections.abc import Sequence

from drivers.errors import BenchError
from hil import __version__
from hil.config.overrides import looks_like_override
from hil.errors import UserError

# Order is the order of `tbg-hil --help`. A module that does not exist yet is skipped, so that the
# CLI works while parts of the project are still being built.
COMMAND_MODULES = (
    "run", "identify", "design", "gains", "simulate", "compare", "emulate", "hardware", "ports", "reboot"
)  # fmt: skip


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own errors: exit 2, one usage line
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="tbg-hil",
        description="Predefined-time TBG control (Becerra et al.) of a Dynamixel MX-28T pendulum at 1 kHz, "
        "on the servo or on its protocol-level emulator.",
    )
    parser.add_argument("--version", action="version", version=f"tbg-hil {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"hil.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"hil.commands.{name}":
                continue
            raise
        module.register(sub)
    return parser


_NEGATIVE = re.compile(r"^-(\d|\.\d)")


def _subparser(parser: argparse.ArgumentParser, argv: list[str]) -> argparse.ArgumentParser | None:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for tok in argv:
                if tok in action.choices:
                    return action.choices[tok]
    return None


def _join_negative_values(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """`--e0 -1.5,4` -> `--e0=-1.5,4`: argparse takes a value that starts with '-' for an option unless
    it is a plain number; here any option that takes a value accepts a negative one."""
    sub = _subparser(parser, argv)
    takes_value = {opt for a in (sub or parser)._actions if a.nargs != 0 for opt in a.option_strings}
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok in takes_value and i + 1 < len(argv) and _NEGATIVE.match(argv[i + 1]):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


def parse(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> argparse.Namespace:
    """Parse with `section.key=value` overrides allowed anywhere among the flags (for commands that
    take overrides), and negative numbers as option values."""
    tokens = _join_negative_values(parser, list(sys.argv[1:] if argv is None else argv))
    args, extras = parser.parse_known_args(tokens)
    if extras:
        if hasattr(args, "overrides") and all(looks_like_override(x) for x in extras):
            args.overrides = [*(args.overrides or []), *extras]
        else:
            parser.error(f"unrecognized arguments: {' '.join(extras)}")
    return args


def _stdout_is_closed_pipe() -> bool:
    """True when stdout is a pipe whose reader has gone (Linux poll reports POLLERR on its write end),
    so that a BrokenPipeError of some socket is not mistaken for `| head`."""
    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
        return any(ev & select.POLLERR for _fd, ev in poller.poll(0))
    except (AttributeError, OSError, ValueError):  # no real stdout (captured), or no poll
        return False


def _stdout_closed(command: str) -> int:
    """After `| head` has gone: fd 1 to /dev/null, so that the interpreter's final flush of what is left
    in sys.stdout's buffer does not fail again at exit; one line on stderr."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)
    with contextlib.suppress(OSError):  # stderr may be the same closed pipe (`2>&1 | head`)
        print(
            f"tbg-hil {command}: stdout was closed before all output was written (e.g. by `| head`), so "
            "the rest was dropped; redirect to a file (> out.txt) to keep all of it",
            file=sys.stderr,
            flush=True,
        )
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parse(parser, argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    if argv is None:  # the tbg-hil process itself: a late signal after a run's stop cannot kill it
        from hil.runtime.signals import ignore_after_stop, install_process_handlers

        install_process_handlers()
    try:
        return _dispatch(args)
    finally:
        if argv is None:
            ignore_after_stop()


def _dispatch(args: argparse.Namespace) -> int:
    try:
        return int(args.func(args) or 0)
    except (UserError, BenchError) as exc:
        # one line, whatever the message holds (a file name or a value with a newline in it)
        text = str(exc).replace("\n", "\\n")
        print(f"tbg-hil {args.command}: error: {text}", file=sys.stderr)
        return exc.exit_code
    except BrokenPipeError:
        # commands print their results after the run (its safe stop) has ended, so this cuts output only
        if not _stdout_is_closed_pipe():
            raise
        return _stdout_closed(args.command)
    except KeyboardInterrupt:
        print(f"tbg-hil {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
