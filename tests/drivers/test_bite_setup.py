"""`tbg-hil setup` and the bench commands' helpers (hil/commands/hardware.py) in process, through the
emulator's SDK port (sim_backend.EmulatedPortHandler: the real driver and dynamixel_sdk, lock step, no pty),
each against the e-manual's registers read back from the emulated servo by name (issue 28, round 6):
the writes setup makes and the line it prints, what it refuses and how it says so, the old meaning of
`--baud`, the block read, the argument checks.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math

import pytest

from drivers.dynamixel import Bus
from drivers.errors import CommError, DriverError, FirmwareUnsupported
from hil.clock import VirtualClock
from hil.commands import hardware
from hil.commands.hardware import check_margin, cmd_scan, cmd_setup, guard, int_list, read_block
from hil.errors import UserError
from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus
from sim_backend.physics import PhysicsParams, ServoPhysics
from sim_backend.servo import EmulatedServo
from sim_backend.transport import EmulatedBus

REGS = ("ID", "Baud Rate", "Return Delay Time", "Homing Offset", "Drive Mode", "Status Return Level")
BAUD_CODE = {57600: 1, 115200: 2, 1_000_000: 3, 2_000_000: 4, 3_000_000: 5}  # e-manual MX-28(2.0) (8)


def _emu(ids: tuple[int, ...] = (1,), baud: int = 57600, duplicates: bool = False) -> EmulatedBus:
    if not duplicates:
        return build_bus(
            EmulatorConfig(ids=ids, model="MX-28(2.0)", baud=baud), VirtualClock(), wire_timing=False
        )
    clock = VirtualClock()
    servos = [EmulatedServo(i, ServoPhysics(PhysicsParams()), clock, protocol=2, baud=baud) for i in ids]
    return EmulatedBus(servos, clock, wire_timing=False, allow_duplicate_ids=True)


def _args(port: object, **kw: object) -> argparse.Namespace:
    base = {"id": 1, "new_id": None, "new_baud": None, "baud": None, "current_baud": None, "protocol": None}
    return argparse.Namespace(port=port, reply_margin_ms=10.0, **{**base, **kw})


def _setup(emu: EmulatedBus, **kw: object) -> tuple[str, str]:
    port = EmulatedPortHandler(emu)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        assert cmd_setup(_args(port, **kw)) == 0
    return out.getvalue().replace(str(port), "PORT"), err.getvalue().replace(str(port), "PORT")


def test_setup_writes_id_rate_delay_and_the_factory_frame_and_says_what_it_changed() -> None:
    emu = _emu()
    s = emu.servo(1)
    s.poke("Homing Offset", -1234)
    s.poke("Drive Mode", 5)  # reverse + time-based profile
    s.poke("Return Delay Time", 250)
    out, _ = _setup(emu, new_id=3, new_baud=1_000_000, baud="57600,1000000")
    assert out == (
        "servo ID 3 on PORT: 1000000 bps (code 3), return delay 0 us, protocol 2, homing offset -1234 ticks "
        "(-108.5 deg) -> 0, drive mode reverse -> normal: verified\n"
    )
    got = {n: emu.servo(3).register(n) for n in REGS}
    assert got == dict(zip(REGS, (3, 3, 0, 0, 4, 2), strict=True))  # the profile bit 4 kept
    assert not emu.servo(3).true_state().torque_enable


def test_setup_of_a_configured_servo_changes_nothing_and_says_so() -> None:
    emu = _emu()
    emu.servo(1).poke("Return Delay Time", 0)  # the factory's is 250 (500 us)
    before = {n: emu.servo(1).register(n) for n in REGS}
    out, err = _setup(emu, baud="57600")
    assert out == "servo ID 1 on PORT: 57600 bps (code 1), return delay 0 us, protocol 2: verified\n"
    assert err == "" and {n: emu.servo(1).register(n) for n in REGS} == before


def test_a_servo_that_answers_ping_only_gets_its_replies_back() -> None:
    emu = _emu()
    emu.servo(1).poke("Status Return Level", 0)
    out, _ = _setup(emu, new_baud=115200)
    assert out == (
        "servo ID 1 on PORT: 115200 bps (code 2), return delay 0 us, protocol 2, status return level 0 "
        "(PING only) -> 2: verified\n"
    )
    assert emu.servo(1).register("Status Return Level") == 2 and emu.servo(1).register("Baud Rate") == 2


def test_the_old_baud_meaning_is_kept_where_the_servo_is_not_at_that_rate() -> None:
    emu = _emu()
    out, err = _setup(emu, baud="3000000")  # it answers at 57600 only: 3 Mbps is the new rate, as before
    assert out.startswith("servo ID 1 on PORT: 3000000 bps (code 5),")
    assert err == (
        "note: `setup --baud 3000000` now names the servo's current rate (as in scan, doctor, reboot); the "
        "new rate is `--new-baud 3000000`: taken as the new rate, as before\n"
    )
    assert emu.servo(1).register("Baud Rate") == BAUD_CODE[3_000_000]
    emu2 = _emu()
    out, err = _setup(emu2, current_baud="57600", new_baud=2_000_000)
    assert err.startswith("note: `setup --current-baud` is deprecated: use `--baud` (the current rate)")
    assert out.startswith("servo ID 1 on PORT: 2000000 bps (code 4),")


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"new_id": 253}, "--new-id 253: a servo ID is 0..252"),
        ({"new_id": -1}, "--new-id -1: a servo ID is 0..252"),
        ({"new_id": 2}, "ID 2 is already taken on PORT: choose another --new-id"),
        ({"new_baud": 12345}, "--new-baud 12345: "),
        (
            {"id": 7, "baud": "57600,115200"},
            "servo ID 7 not found on PORT at 57600,115200, protocol 1 or 2: check power",
        ),
    ],
)
def test_setup_refuses_with_the_fix(kw: dict[str, object], message: str) -> None:
    emu = _emu((1, 2))
    before = [{n: s.register(n) for n in REGS} for s in emu.servos]
    port = EmulatedPortHandler(emu)
    with pytest.raises(UserError) as e, contextlib.redirect_stderr(io.StringIO()):
        cmd_setup(_args(port, **{"baud": "57600", **kw}))
    assert str(e.value).replace(str(port), "PORT").startswith(message)
    assert [{n: s.register(n) for n in REGS} for s in emu.servos] == before  # nothing written


def test_setup_refuses_two_servos_on_one_id_and_renames_neither() -> None:
    emu = _emu((1, 1), duplicates=True)
    port = EmulatedPortHandler(emu)
    with pytest.raises(UserError) as e, contextlib.redirect_stderr(io.StringIO()):
        cmd_setup(_args(port, new_id=2, baud="57600"))
    text = str(e.value).replace(port.getPortName(), "BUS")  # the bus's name (emu://bus0)
    assert text.startswith("servo ID 1 on BUS at 57600 bps: ") and "two servos answer this ID" in text
    assert text.endswith("`tbg-hil setup --port BUS --id 1 --new-id N` with only one of them on the bus")
    assert [s.register("ID") for s in emu.servos] == [1, 1]


def test_the_protocol_1_firmware_is_named() -> None:
    emu = build_bus(EmulatorConfig(ids=(1,), protocol=1, baud=57600), VirtualClock(), wire_timing=False)
    with pytest.raises(FirmwareUnsupported), contextlib.redirect_stderr(io.StringIO()):
        cmd_setup(_args(EmulatedPortHandler(emu), baud="57600"))


def test_a_block_read_gives_each_register_its_own_value() -> None:
    emu = _emu()
    s = emu.servo(1)
    for name, value in {
        "Homing Offset": -2000,
        "Drive Mode": 1,
        "Return Delay Time": 7,
        "PWM Limit": 600,
    }.items():
        s.poke(name, value)
    bus = Bus.open(EmulatedPortHandler(emu), 57600, 2)
    got = read_block(bus, 1, ("homing_offset", "drive_mode", "return_delay_time", "pwm_limit"))
    assert got == {"homing_offset": -2000, "drive_mode": 1, "return_delay_time": 7, "pwm_limit": 600}


def test_a_value_that_does_not_read_back_is_a_user_error_naming_it() -> None:
    emu = _emu()
    emu.servo(1).poke("Return Delay Time", 5)
    bus = Bus.open(EmulatedPortHandler(emu), 57600, 2)
    with pytest.raises(
        UserError, match=r"^servo ID 1: return_delay_time reads 5 after writing 0: retry; check the cable$"
    ):
        hardware._verify(bus, 1, "return_delay_time", 0)


def test_scan_prints_a_row_per_servo_and_where_it_stopped(capsys: pytest.CaptureFixture[str]) -> None:
    emu = _emu((1, 4))
    port = EmulatedPortHandler(emu)
    args = argparse.Namespace(port=port, reply_margin_ms=10.0, ids="0-5", baud="57600,115200", protocol=2,
                              json=False, all_bauds=False)  # fmt: skip
    assert cmd_scan(args) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{'ID':>3}  {'model':<12} {'number':>6}  {'firmware':>8}  {'protocol':>8}  {'baud':>8}"
    fw = emu.servo(1).register("Firmware Version")
    assert out[1:3] == [f"{i:>3}  {'MX-28(2.0)':<12} {30:>6}  {fw:>8}  {2:>8}  {57600:>8}" for i in (1, 4)]
    assert out[3] == "(stopped at 57600 bps, the first rate that answered; --all-bauds tries the others)"
    args.all_bauds = True
    cmd_scan(args)
    assert len(capsys.readouterr().out.splitlines()) == 3
    args.ids, args.all_bauds = "7", False
    with pytest.raises(UserError, match=r"^no servo answered on .* \(baud 57600,115200, protocol 2, IDs 7\)"):
        cmd_scan(args)


def test_an_id_or_rate_list_is_read_with_its_ranges_and_refused_naming_the_bad_part() -> None:
    assert int_list("1,2,5-7", "ids", 0, 252) == [1, 2, 5, 6, 7]
    assert int_list(" 3 ,, 0-1", "ids", 0, 252) == [3, 0, 1]
    assert int_list("252", "ids", 0, 252) == [252]
    for text, msg in [
        ("1,x", "--ids '1,x': not a list of numbers; write e.g. 1,2,5-7"),
        ("5-2", "--ids '5-2': empty; write e.g. 1,2,5-7"),
        ("1,253", "--ids '1,253': 253 is outside 0..252"),
        ("-1", "--ids '-1': not a list of numbers; write e.g. 1,2,5-7"),
        (",", "--ids ',': empty; write e.g. 1,2,5-7"),
    ]:
        with pytest.raises(UserError) as e:
            int_list(text, "ids", 0, 252)
        assert str(e.value) == msg


def test_the_reply_margin_is_finite_and_at_most_a_second() -> None:
    assert check_margin(0.0) == 0.0 and check_margin(1000.0) == 1000.0
    for bad, shown in [(math.nan, "nan"), (-0.5, "-0.5"), (1000.5, "1000.5"), (math.inf, "inf")]:
        with pytest.raises(UserError) as e:
            check_margin(bad)
        assert str(e.value) == f"--reply-margin-ms {shown}: outside 0..1000 ms; give e.g. 10"


def test_a_driver_error_becomes_one_user_line_and_a_user_error_passes() -> None:
    def fails(exc: BaseException):  # type: ignore[no-untyped-def]
        def f(_args: argparse.Namespace) -> int:
            raise exc

        return guard(f)

    ns = argparse.Namespace(reply_margin_ms=10.0)
    for exc in (DriverError("cable"), CommError("lost")):
        with pytest.raises(UserError) as e:
            fails(exc)(ns)
        assert str(e.value) == str(exc) and e.value.__cause__ is None and e.value.__suppress_context__
    mine = UserError("mine")
    with pytest.raises(UserError) as e:
        fails(mine)(ns)
    assert e.value is mine
    assert guard(lambda _a: 7)(ns) == 7
    with pytest.raises(UserError, match="reply-margin-ms"):
        guard(lambda _a: 0)(argparse.Namespace(reply_margin_ms=-1.0))
