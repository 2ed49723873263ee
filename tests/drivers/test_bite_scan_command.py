"""`tbg-hil scan` (hil/commands/hardware.py `cmd_scan`, `scan_servos`) in process through the emulator's SDK
port, each against what is written here (issue 28, round 6): the IDs it pings by default, the rates and
protocol it is given, servos at two rates, `--json`'s rows, the Protocol 1.0 firmware's row and note, two
servos on one ID on stderr, the "no servo" line with its defaults and hint. (The progress bar on a terminal is
not tested here: tqdm's monitor thread deadlocks mutmut's forked children, every such mutant a timeout.)
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json

import pytest

from hil.clock import VirtualClock
from hil.commands import hardware
from hil.commands.hardware import cmd_scan, cmd_setup, int_list
from hil.errors import UserError
from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus
from sim_backend.physics import PhysicsParams, ServoPhysics
from sim_backend.servo import EmulatedServo
from sim_backend.transport import EmulatedBus

HEADER = f"{'ID':>3}  {'model':<12} {'number':>6}  {'firmware':>8}  {'protocol':>8}  {'baud':>8}"


def _bus(servos: list[tuple[int, int, int]], duplicates: bool = False) -> EmulatedBus:
    """(ID, baud, protocol) each."""
    clock = VirtualClock()
    made = [EmulatedServo(i, ServoPhysics(PhysicsParams()), clock, protocol=p, baud=b) for i, b, p in servos]
    return EmulatedBus(made, clock, wire_timing=False, allow_duplicate_ids=duplicates)


def _args(emu: EmulatedBus, **kw: object) -> argparse.Namespace:
    base: dict[str, object] = {"ids": None, "baud": "57600", "protocol": 2, "json": False, "all_bauds": False}
    return argparse.Namespace(port=EmulatedPortHandler(emu), reply_margin_ms=10.0, **{**base, **kw})


def _scan(emu: EmulatedBus, **kw: object) -> tuple[int, list[str], str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cmd_scan(_args(emu, **kw))
    return code, out.getvalue().splitlines(), err.getvalue()


def _row(sid: int, model: str, number: int, fw: object, protocol: int, baud: int) -> str:
    return f"{sid:>3}  {model:<12} {number:>6}  {fw!s:>8}  {protocol:>8}  {baud:>8}"


def test_by_default_every_id_0_to_252_is_pinged() -> None:
    emu = _bus([(0, 57600, 2), (252, 57600, 2)])
    code, out, _err = _scan(emu)
    fw = emu.servo(0).register("Firmware Version")
    assert code == 0 and out == [
        HEADER,
        _row(0, "MX-28(2.0)", 30, fw, 2, 57600),
        _row(252, "MX-28(2.0)", 30, fw, 2, 57600),
    ]
    with pytest.raises(UserError) as e:
        _scan(emu, ids="253")
    assert str(e.value) == "--ids '253': 253 is outside 0..252"


def test_servos_at_two_rates_are_both_found_with_all_bauds() -> None:
    emu = _bus([(1, 57600, 2), (2, 1_000_000, 2)])
    _c, out, _e = _scan(emu, baud="57600,1000000")
    assert [line.split()[0] for line in out[1:-1]] == ["1"]
    assert out[-1] == "(stopped at 57600 bps, the first rate that answered; --all-bauds tries the others)"
    _c, out, _e = _scan(emu, baud="57600,1000000", all_bauds=True)
    assert [(line.split()[0], line.split()[-1]) for line in out[1:]] == [("1", "57600"), ("2", "1000000")]
    # found at the last rate asked for: every rate was tried, nothing to say about stopping
    _c, out, _e = _scan(_bus([(3, 1_000_000, 2)]), baud="57600,1000000")
    assert out == [HEADER, out[1]] and out[1].split()[0] == "3"


def test_the_protocol_asked_for_is_the_one_used(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(hardware, "is_pty", lambda _port: True)  # the emulator stands behind a pty
    emu = _bus([(1, 57600, 2)])
    with pytest.raises(UserError) as e:  # a 2.0 servo does not answer 1.0 packets
        _scan(emu, protocol=1, ids="1")
    assert "(baud 57600, protocol 1, IDs 1)" in str(e.value)
    assert _scan(emu, protocol=None, ids="1")[0] == 0  # no protocol: 2.0 first


def test_a_rate_outside_1_to_10_mbps_is_refused_naming_it() -> None:
    emu = _bus([(1, 57600, 2)])
    for baud, bad in [("0", 0), ("10000001", 10_000_001)]:
        with pytest.raises(UserError) as e:
            _scan(emu, baud=baud)
        assert str(e.value) == f"--baud {baud!r}: {bad} is outside 1..10000000"
    assert _scan(emu, baud="1,57600,10000000", all_bauds=True)[0] == 0  # both ends allowed


def test_json_gives_each_servo_with_its_model_name() -> None:
    emu = _bus([(4, 57600, 2)])
    _c, out, _e = _scan(emu, json=True)
    rows = json.loads("\n".join(out))
    assert len(rows) == 1
    fw = emu.servo(4).register("Firmware Version")
    assert rows[0] == {"servo_id": 4, "model_number": 30, "firmware": fw, "protocol": 2, "baudrate": 57600,
                       "model_name": "MX-28(2.0)"}  # fmt: skip


def test_the_protocol_1_firmware_shows_its_row_and_the_note() -> None:
    emu = build_bus(EmulatorConfig(ids=(1,), protocol=1, baud=57600), VirtualClock(), wire_timing=False)
    _c, out, _e = _scan(emu, protocol=1, ids="1")
    fw = emu.servo(1).register("Firmware Version")
    assert out == [
        HEADER,
        _row(1, "MX-28", 29, fw, 1, 57600),
        "note: model 29 runs the Protocol 1.0 firmware; torque control needs the 2.0 firmware",
    ]


def test_two_servos_on_one_id_are_warned_on_stderr() -> None:
    emu = _bus([(1, 57600, 2), (1, 57600, 2)], duplicates=True)
    _c, out, err = _scan(emu, ids="0-3")
    assert "two servos may share an ID" in err and err.startswith("warning: ")
    assert "(`tbg-hil setup --new-id`)" in err and "two servos" not in "\n".join(out)


def test_no_servo_says_what_was_tried_and_how_long_the_1_0_sweep_takes(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    emu = _bus([(1, 57600, 2)])
    monkeypatch.setattr(hardware, "is_pty", lambda _port: True)  # the emulator stands behind a pty
    with pytest.raises(UserError) as e:
        _scan(emu, ids="9", baud=None, protocol=None)
    text = str(e.value)
    assert "(baud all standard rates, protocol 1 and 2, IDs 9): check the servo's power (12 V)" in text
    # one ID at 8 rates, 1 ms latency, 10 ms margin: well under a second; at 16 ms 0.35 s
    assert text.endswith(
        "a U2D2 needs its power hub or a supply; the Protocol 1.0 sweep alone takes up to 0 s here (0 s at "
        "a 16 ms latency timer): `--protocol 2` skips it (an MX-28(2.0) answers 2.0), `--baud` and `--ids` "
        "narrow it"
    )
    with pytest.raises(UserError) as e:
        _scan(emu, ids="9", baud=None, protocol=2)
    assert str(e.value).endswith(
        "(baud all standard rates, protocol 2, IDs 9): check the servo's power (12 V) and the cable; a U2D2 "
        "needs its power hub or a supply"
    )
    with pytest.raises(UserError) as e:
        _scan(_bus([]), protocol=2)  # no --ids: every ID
    assert "IDs 0-252)" in str(e.value)


def test_a_range_is_split_at_its_first_dash_only() -> None:
    with pytest.raises(UserError) as e:  # "-1-3" is not the range -1..3 (nor 1..3)
        int_list("-1-3", "ids", 0, 252)
    assert str(e.value) == "--ids '-1-3': not a list of numbers; write e.g. 1,2,5-7"


def test_setup_of_a_missing_servo_says_it_searched_every_rate_and_protocol() -> None:
    emu = _bus([(1, 57600, 2)])
    args = argparse.Namespace(port=EmulatedPortHandler(emu), reply_margin_ms=10.0, id=5, new_id=None,
                              new_baud=None, baud=None, current_baud=None, protocol=None)  # fmt: skip
    with pytest.raises(UserError) as e, contextlib.redirect_stderr(io.StringIO()):
        cmd_setup(args)
    assert " at any standard rate, protocol 1 or 2: check power and cable" in str(e.value)


def _setup_args(emu: EmulatedBus, **kw: object) -> argparse.Namespace:
    base = {"id": 1, "new_id": None, "new_baud": None, "baud": None, "current_baud": None, "protocol": None}
    return argparse.Namespace(port=EmulatedPortHandler(emu), reply_margin_ms=10.0, **{**base, **kw})


def _run_setup(emu: EmulatedBus, **kw: object) -> None:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert cmd_setup(_setup_args(emu, **kw)) == 0


def test_setup_takes_ids_0_and_252_and_turns_torque_off_and_the_delay_to_0() -> None:
    for new_id in (0, 252):
        emu = _bus([(1, 57600, 2)])
        _run_setup(emu, new_id=new_id, baud="57600,115200")
        assert emu.servo(new_id).register("ID") == new_id
    emu = _bus([(1, 57600, 2)])
    emu.servo(1).poke("Torque Enable", 1)
    emu.servo(1).poke("Return Delay Time", 1)  # 2 us: still not 0
    _run_setup(emu, baud="57600,115200")
    assert emu.servo(1).register("Torque Enable") == 0 and emu.servo(1).register("Return Delay Time") == 0


def test_setups_old_style_rate_is_bounded_like_any_rate() -> None:
    emu = _bus([(1, 57600, 2)])
    for baud, bad in [("0", 0), ("10000001", 10_000_001)]:
        with pytest.raises(UserError) as e, contextlib.redirect_stderr(io.StringIO()):
            cmd_setup(_setup_args(emu, baud=baud))
        assert str(e.value) == f"--baud {baud!r}: {bad} is outside 1..10000000"


def test_a_servo_whose_replies_do_not_come_back_is_named_ping_only() -> None:
    emu = build_bus(
        EmulatorConfig(ids=(1,), model="MX-28(2.0)", baud=57600), VirtualClock(), wire_timing=False
    )
    emu.servo(1).poke("Status Return Level", 0)
    emu.faults.drop_instructions(10**6, instruction="WRITE", address=68)  # Status Return Level (2.0 table)
    with pytest.raises(UserError) as e, contextlib.redirect_stderr(io.StringIO()):
        cmd_setup(_setup_args(emu, baud="57600"))
    assert str(e.value).startswith(
        "servo ID 1 on "
    ) and " answers PING but not READ: its Status Return" in str(e.value)
    assert "`tbg-hil setup --port " in str(e.value) and " --id 1` sets it back to 2" in str(e.value)


def test_the_reserved_id_253_is_not_scanned_by_default(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(hardware, "is_pty", lambda _port: True)  # the emulator stands behind a pty
    # 253 is reserved (the e-manual: IDs 0..252, 254 broadcast); a 1.0 servo, as 1.0 pings ID by ID
    emu = _bus([(253, 57600, 1)])
    with pytest.raises(UserError, match=r"IDs 0-252\)"):
        _scan(emu, protocol=1)
