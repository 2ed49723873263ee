"""`tbg-hil`: the command line. Thin: parse, build objects, call, print.

Each subcommand lives in `hil/commands/<name>.py` and exposes `register(subparsers)`, which adds
its parser and sets `func(args) -> int`. A `UserError` anywhere becomes one line on stderr and
exit code 2; no traceback for a user's mistake. Neither is there one when stdout is closed early
(`tbg-hil run | head -1`): the output is cut short, said so on one line, exit code 2.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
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
    "run", "identify", "design", "gains", "simulate", "compare", "emulate", "hardware", "doctor", "ports",
    "reboot", "recover",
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


def _output_gone(exc: OSError) -> bool:
    """True when `exc` is the loss of our own output: stdout (or stderr) is a pipe whose reader has gone
    (`| head`: Linux poll reports POLLERR on its write end) or a terminal that hung up (EIO, POLLHUP), so
    that a BrokenPipeError of some socket, or a file's I/O error, is not mistaken for it."""
    if exc.errno not in (errno.EPIPE, errno.EIO, errno.ENXIO):
        return False
    for stream in (sys.stdout, sys.stderr):
        try:
            poller = select.poll()
            poller.register(stream.fileno(), select.POLLOUT)
            if any(ev & (select.POLLERR | select.POLLHUP) for _fd, ev in poller.poll(0)):
                return True
        except (AttributeError, OSError, ValueError):  # no real stream (captured), or no poll
            continue
    return False


def _output_lost(command: str) -> None:
    """After `| head` has gone or the terminal hung up: fd 1 and 2 to /dev/null where they are dead, so
    that the interpreter's final flush does not fail again at exit; one line on stderr if it still
    works."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError, AttributeError):
            stream.flush()
            continue
        with contextlib.suppress(OSError, ValueError, AttributeError):
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, stream.fileno())
            os.close(devnull)
    with contextlib.suppress(OSError, ValueError):
        print(
            f"tbg-hil {command}: the output was closed before all of it was written (e.g. by `| head`, or "
            "a closed terminal), so the rest was dropped; redirect to a file (> out.txt) to keep all of it",
            file=sys.stderr,
            flush=True,
        )


def main(argv: Sequence[str] | None = None) -> int:
    """The process: parse, dispatch, and the one exit-code rule (hil.runtime.outcome.ProcessOutcome) on
    whatever the command returned or however its output failed."""
    from hil.runtime.outcome import PROCESS

    parser = build_parser()
    args = parse(parser, argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    if argv is None:  # the tbg-hil process itself: a late signal after a run's stop cannot kill it
        from hil.runtime.signals import ignore_after_stop, install_process_handlers

        install_process_handlers()
    PROCESS.begin()
    try:
        return PROCESS.exit_code(_dispatch(args))
    finally:
        PROCESS.end()
        if argv is None:
            ignore_after_stop()


def _dispatch(args: argparse.Namespace) -> int:
    from hil.runtime.outcome import PROCESS

    try:
        return int(args.func(args) or 0)
    except (UserError, BenchError) as exc:
        # one line, whatever the message holds (a file name or a value with a newline in it)
        text = str(exc).replace("\n", "\\n")
        with contextlib.suppress(OSError):
            print(f"tbg-hil {args.command}: error: {text}", file=sys.stderr)
        return exc.exit_code
    except OSError as exc:
        # commands print their results after the run (its safe stop) has ended, so this cuts output only
        if not _output_gone(exc):
            raise
        _output_lost(args.command)
        return PROCESS.run_code or 2
    except KeyboardInterrupt:
        with contextlib.suppress(OSError):
            print(f"tbg-hil {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
