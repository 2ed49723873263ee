"""`tbg-hil emulate`: serve emulated servos (any shipped model) on a pseudo-terminal until Ctrl-C or SIGTERM.

Prints the device path alone on the first stdout line; point any Dynamixel client at it.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path
from typing import Any

from hil.clock import RealClock
from hil.config.schema import read_toml
from hil.errors import ConfigError, UserError
from hil.runtime.pacing import fifo_priority
from hil.telemetry.offline import add_rerun_option

# above the run loop's SCHED_FIFO 50 (hil.runtime.pacing): a reply due to a real-time client comes first
EMULATOR_PRIORITY = 60


def _ids(text: str) -> tuple[int, ...]:
    try:
        ids = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--ids {text!r}: give servo IDs separated by commas, e.g. 1,2"
        ) from None
    if not ids:
        raise argparse.ArgumentTypeError("--ids: give at least one servo ID, e.g. --ids 1")
    return ids


def _banner(bus: Any, config: Any) -> str:
    """One line: each served servo with the model number and firmware version it reports."""
    servos = ", ".join(
        f"{s.model.name if s.protocol == 2 else 'MX-28'} ID {s.id} (model {s.register('Model Number')}, "
        f"firmware {s.register('Firmware Version')})"
        for s in bus.servos
    )
    return (
        f"tbg-hil emulate: {servos}, protocol {config.protocol}.0, {config.baud} bps, "
        f"wire timing {'on' if config.wire_timing else 'off'}; Ctrl-C to stop"
    )


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "emulate",
        help="serve emulated servos (MX-28, MX-64, XM430, XL330, ...) on a pseudo-terminal",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--ids", type=_ids, default=None, help="servo IDs, e.g. 1,2 (default 1)")
    p.add_argument(
        "--protocol", type=int, choices=(1, 2), default=None, help="Dynamixel protocol (default 2)"
    )
    p.add_argument("--baud", type=int, default=None, help="servos' baud rate in bit/s (default 57600)")
    p.add_argument(
        "--model", default=None, help="servo model of every ID, e.g. XM430-W350 (default MX-28(2.0))"
    )
    p.add_argument("--config", type=Path, default=None, help="TOML file with an [emulator] table")
    p.add_argument("--link", default=None, help="also create this symlink to the device, e.g. /tmp/ttyDXL")
    p.add_argument("--latency-ms", type=float, default=None, help="USB adapter latency (default 1 ms)")
    p.add_argument("--no-wire-timing", action="store_true", help="reply at once, no byte/return-delay time")
    p.add_argument(
        "--no-realtime",
        action="store_true",
        help=f"serve at normal priority (default: SCHED_FIFO {EMULATOR_PRIORITY} where permitted, as a "
        "servo's own microcontroller does not share the host's CPU)",
    )
    p.add_argument(
        "--torque-log",
        metavar="FILE",
        default=None,
        help="append each change of a servo's Torque Enable (time, ID, value) to FILE: when it was armed",
    )
    add_rerun_option(p)
    p.set_defaults(func=run)


def log_torque_enable(bus: Any, path: str) -> Any:
    """Wrap `bus.receive` so that every change of a servo's Torque Enable, as the instruction that made it
    is executed, is appended to `path` as one line `t id value` (t: the emulator clock [s]). A bench
    record of when the servo was armed, independent of what the client says about itself."""
    out = open(path, "a", encoding="utf-8")  # noqa: SIM115 (open for the emulator's life)
    last = {s.id: int(s.register("Torque Enable")) for s in bus.servos}
    receive = bus.receive

    def logged(data: bytes, baud: int, t: float | None = None) -> None:
        receive(data, baud, t)
        for s in bus.servos:
            value = int(s.register("Torque Enable"))
            if value != last[s.id]:
                last[s.id] = value
                out.write(f"{bus.clock.now():.6f} {s.id} {value}\n")
                out.flush()

    bus.receive = logged
    return out


LAG_REPORT_S = 1.0  # [s] at most one lag line a second on stderr while the emulator is behind


class LagReport:
    """Lines for stderr when the emulator falls behind real time (its clock a
    `sim_backend.catchup.LaggingClock`): one when a catch-up was cut short since the last line, at most
    every `LAG_REPORT_S`, and a total at exit. A user reading a run's timing figures must know that the
    emulated servos ran slower than the clock; the client cannot see that on the wire."""

    def __init__(self, clock: Any, now: Any) -> None:
        self.clock, self.now = clock, now
        self._said = (0, -LAG_REPORT_S)  # (cut_short at the last line, host time of it)

    def _line(self, what: str) -> str:
        c = self.clock
        return (
            f"tbg-hil emulate: {what} {c.dropped:.3f} s behind real time ({c.cut_short} catch-ups cut short "
            f"at {c.budget * 1e3:g} ms; {c.armed_lag:.3f} s of it with torque on; at most {c.peak_lag:.3f} s "
            f"behind at once, {c.lag:.3f} s now, the rest paid back while idle): the physics could not keep "
            "up with the clock there, so the emulated servos ran slower than it and replied late"
        )

    def poll(self) -> str | None:
        """A line if the lag grew and the last line is `LAG_REPORT_S` old, else None."""
        t = self.now()
        if self.clock.cut_short == self._said[0] or t - self._said[1] < LAG_REPORT_S:
            return None
        self._said = (self.clock.cut_short, t)
        return self._line("has fallen")

    def final(self) -> str | None:
        return self._line("fell") if self.clock.cut_short else None


def load_config(args: argparse.Namespace) -> Any:
    from hil.config.emulator import emulator_config

    table: dict[str, Any] = {}
    where = "command line"
    if args.config is not None:
        where = str(args.config)
        # hil.config.schema: one line for a missing file, a directory, non-UTF-8 text and bad TOML alike
        doc = read_toml(args.config, "configs/pendulum.toml")
        if not isinstance(doc.get("emulator"), dict):
            raise ConfigError(
                where, "emulator", doc.get("emulator"), "add an [emulator] table (ids, protocol, baud, ...)"
            )
        table = dict(doc["emulator"])
    overrides = {
        "ids": list(args.ids) if args.ids else None,
        "protocol": args.protocol,
        "baud": args.baud,
        "latency_ms": args.latency_ms,
        "wire_timing": False if args.no_wire_timing else None,
        "model": args.model,
    }
    for k, v in overrides.items():
        if v is not None:
            table[k] = v
    return emulator_config(table, where)


NO_PTY = (
    "emulate serves a POSIX pseudo-terminal, which this platform ({platform}) lacks: run it under Linux, "
    "macOS or WSL, or use the in-process emulator (`tbg-hil run`, the default backend)"
)


def _pty_server() -> Any:
    """The PtyServer class, or one line and exit 2 where there are no ptys (Windows)."""
    if not hasattr(os, "openpty"):
        raise UserError(NO_PTY.format(platform=sys.platform))
    try:
        from sim_backend.pty_server import PtyServer
    except ImportError:  # fcntl / termios / tty are POSIX-only
        raise UserError(NO_PTY.format(platform=sys.platform)) from None
    return PtyServer


def check_link(link: str | None) -> None:
    """`--link PATH` may replace an old symlink (a previous emulator's), never a file or a directory."""
    if not link:
        return
    p = Path(link)
    if p.is_symlink():
        return
    if p.exists():
        kind = "a directory" if p.is_dir() else "a file"
        raise UserError(
            f"--link {link}: {kind} is there, and --link only replaces a symlink; remove it yourself or "
            "choose another path"
        )


def run(args: argparse.Namespace) -> int:
    from hil.telemetry.offline import open_rerun, rerun_spec
    from sim_backend.catchup import LaggingClock
    from sim_backend.transport import build_bus

    PtyServer = _pty_server()
    from sim_backend.pty_server import CATCH_UP_BUDGET_S, CATCH_UP_CHUNK_S, CATCH_UP_PACKET_BUDGET_S

    config = load_config(args)
    spec = rerun_spec(args.rerun)
    check_link(args.link)
    # a packet's catch-up is bounded: a plant costlier than real time drops behind (and says so) instead
    # of making every reply, a torque-off among them, wait on a growing backlog (sim_backend.catchup)
    host = RealClock()
    clock = LaggingClock(host, CATCH_UP_BUDGET_S, CATCH_UP_CHUNK_S, CATCH_UP_PACKET_BUDGET_S)
    bus = build_bus(config, clock)
    lag = LagReport(bus.clock, host.now)
    if args.torque_log:
        try:
            log_torque_enable(bus, args.torque_log)
        except OSError as exc:
            raise UserError(f"--torque-log {args.torque_log}: cannot open it ({exc})") from None
    if not args.no_realtime:
        # The emulator stands in for servos, whose firmware has a CPU of its own: on a busy host at normal
        # priority its physics fell 0.25 s behind the clock with torque on during a 2 s move, and the
        # pendulum then lagged the TBG reference it was tracking. Set before the server starts its reader
        # thread, which inherits the policy.
        _old, note = fifo_priority(EMULATOR_PRIORITY)
        if note:
            print(
                f"tbg-hil emulate: {note}: on a busy machine the emulated servos may fall behind real time "
                "(run as root or grant an rtprio limit)",
                file=sys.stderr,
                flush=True,
            )
    try:
        server = PtyServer(bus, args.link)
    except OSError as exc:
        raise UserError(
            f"--link {args.link}: cannot create the symlink ({exc}); choose a writable path"
        ) from None
    stopping = {"flag": False}

    def _stop(signum: int, frame: object) -> None:
        stopping["flag"] = True

    sink: Any = None
    monitor: Any = None

    def should_stop() -> bool:
        # `serve` asks this on every pass of its loop (at least every 2 ms): the monitor's hook. It samples
        # only every 20 ms and leaves the sending to its own thread, so no packet waits for Rerun.
        if monitor is not None:
            monitor.poll()
        line = lag.poll()
        if line is not None:
            print(line, file=sys.stderr, flush=True)
        return stopping["flag"]

    old_term = signal.signal(signal.SIGTERM, _stop)
    old_int = signal.signal(signal.SIGINT, _stop)
    try:
        sink = open_rerun(spec, "tbg-hil-emulate")
        if sink is not None:
            from hil.telemetry.emulator_view import BusMonitor

            monitor = BusMonitor(bus, sink.rec)
        print(server.path, flush=True)
        print(_banner(bus, config), file=sys.stderr, flush=True)
        server.serve(should_stop)
    finally:
        server.close()
        line = lag.final()
        if line is not None:
            print(line, file=sys.stderr, flush=True)
        # The servo is gone from the bus now; the plots' last samples and the flush may take a while.
        if monitor is not None:
            monitor.close()
        if sink is not None:
            sink.close()
        signal.signal(signal.SIGTERM, old_term)
        signal.signal(signal.SIGINT, old_int)
    return 0
