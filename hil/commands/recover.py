"""`tbg-hil recover PATH`: a crash journal (`PATH.partial.arrows`, left by a run that was killed) into the
Parquet recording PATH, as the run would have written it at its end."""

from __future__ import annotations

import argparse
from typing import Any

from hil.telemetry.recorder import recover


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "recover",
        help="turn a killed run's crash journal (PATH.partial.arrows) into its Parquet recording PATH",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("path", metavar="PATH", help="the --record PATH of the killed run (or its journal)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing PATH")
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    path, rows = recover(args.path, args.overwrite)
    print(f"recovered {rows} rows into {path}")
    return 0
