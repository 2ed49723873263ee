"""Set-up of a joint group, shared by `run` (hil.runtime.run) and `identify` (hil.identify.session):
connect, then configure (torque still off); a transient communication failure is retried."""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import Any

from drivers.errors import CommError, PortError, ServoNotFound
from drivers.state import JointGroup

Event = Callable[..., None]  # event(text, level="info")


def open_group(
    connect: Callable[[], JointGroup],
    check: Callable[[], None],
    keep: Callable[[JointGroup | None], None],
    event: Event | None = None,
    attempts: int = 3,
) -> JointGroup:
    """connect + configure, `check()` (pending stop signals) before and after each. `keep(group)` is
    called as soon as a group is open, so that the caller's safe stop reaches it whatever fails next;
    a CommError or ServoNotFound (not a PortError: a missing port stays missing) is retried up to
    `attempts` times, the failed group safe-stopped and closed first (and `keep(None)`)."""
    say = event or (lambda *_a, **_k: None)
    for attempt in range(1, attempts + 1):
        check()
        say("connect")
        group: Any = None
        try:
            group = connect()
            keep(group)
            check()
            say("configure")
            group.configure()
            check()
            return group
        except (CommError, ServoNotFound) as exc:
            if attempt == attempts or isinstance(exc, PortError):
                raise
            say(f"set-up attempt {attempt} failed ({exc}); retrying", "warn")
            if group is not None:
                group.safe_stop()
                with contextlib.suppress(Exception):
                    group.close()
                keep(None)
    raise AssertionError("unreachable")
