"""sim_backend.faults without a bus: which control-table bytes each instruction touches (the e-manual's
parameter layouts, written here per instruction), which packets an armed one-shot fault meets (an address
matches from a range's first byte up to, not including, first + length), and the fault injector's
bookkeeping (counts, one-shot lifetimes, seeded probabilities, mutes, late-reply modes).

Instruction codes (Protocol 2.0 / 1.0 e-manual): PING 0x01, READ 0x02, WRITE 0x03, REG_WRITE 0x04,
ACTION 0x05, SYNC_READ 0x82, SYNC_WRITE 0x83, BULK_READ 0x92, BULK_WRITE 0x93."""

from __future__ import annotations

import random

import pytest

from sim_backend.faults import FaultConfig, FaultInjector, touched_ranges
from sim_backend.protocol import Frame


def f2(inst: int, params: list[int]) -> Frame:
    return Frame(2, 1, inst, bytes(params))


def f1(inst: int, params: list[int]) -> Frame:
    return Frame(1, 1, inst, bytes(params))


def le(v: int) -> list[int]:
    return [v & 0xFF, v >> 8]


@pytest.mark.parametrize(
    ("frame", "ranges"),
    [
        (f2(0x02, le(132) + le(4)), [(132, 4)]),  # READ Present Position
        (f2(0x02, le(300) + le(600)), [(300, 600)]),  # both bytes of address and length
        (f2(0x03, [*le(116), 1, 2, 3, 4]), [(116, 4)]),  # WRITE Goal Position: 4 data bytes
        (f2(0x04, [*le(64), 1]), [(64, 1)]),  # REG_WRITE
        (f2(0x82, le(126) + le(10) + [1, 2]), [(126, 10)]),  # SYNC_READ of IDs 1, 2
        (f2(0x83, le(100) + le(2) + [1, 5, 0, 2, 6, 0]), [(100, 2)]),  # SYNC_WRITE Goal PWM
        (f2(0x92, [1, *le(132), *le(4), 2, *le(126), *le(2)]), [(132, 4), (126, 2)]),  # BULK_READ
        (
            f2(0x93, [1, *le(64), *le(1), 1, 2, *le(116), *le(4), 0, 8, 0, 0]),
            [(64, 1), (116, 4)],
        ),  # BULK_WRITE
        (f2(0x01, []), []),  # PING
        (f2(0x05, []), []),  # ACTION
        (f2(0x02, [132]), []),  # cut short
        (f2(0x02, [*le(132), 4]), []),
        (f1(0x02, [36, 2]), [(36, 2)]),  # 1.0 READ Present Position
        (f1(0x03, [30, 0, 2]), [(30, 2)]),  # 1.0 WRITE Goal Position
        (f1(0x04, [24, 1]), [(24, 1)]),  # 1.0 REG_WRITE Torque Enable
        (f1(0x83, [32, 2, 1, 0, 1, 2, 0, 2]), [(32, 2)]),  # 1.0 SYNC_WRITE Moving Speed
        (f1(0x92, [0x00, 2, 1, 36, 2, 2, 38]), [(36, 2), (38, 2)]),  # 1.0 BULK_READ (len, id, addr)
        (f1(0x01, []), []),
        (f1(0x02, [36]), []),
    ],
)
def test_each_instruction_touches_the_bytes_its_parameters_name(
    frame: Frame, ranges: list[tuple[int, int]]
) -> None:
    assert touched_ranges(frame) == ranges


WRITE_PWM = f2(0x03, [*le(100), 16, 0])  # Goal PWM, addr 100, 2 bytes: touches 100 and 101


@pytest.mark.parametrize(
    ("address", "hit"), [(99, False), (100, True), (101, True), (102, False), (None, True)]
)
def test_an_address_matches_a_write_from_its_first_byte_to_its_last(address: int | None, hit: bool) -> None:
    inj = FaultInjector()
    inj.drop_instructions(1, address=address)
    assert (inj.on_instruction(WRITE_PWM) == ("drop", 0.0)) is hit
    assert inj.pending_instruction_faults() == (0 if hit else 1)


def test_an_instruction_filter_takes_codes_names_and_several() -> None:
    inj = FaultInjector()
    inj.corrupt_instructions(2, instruction=("write", 0x83))
    assert inj.on_instruction(f2(0x02, le(100) + le(2))) is None  # a READ: not filtered in
    assert inj.on_instruction(WRITE_PWM) == ("corrupt", 0.0)
    assert inj.on_instruction(f2(0x83, le(100) + le(2) + [1, 0, 0])) == ("corrupt", 0.0)
    assert inj.on_instruction(WRITE_PWM) is None  # both armed packets used
    assert inj.injected["corrupt_instruction"] == 2 and inj.pending_instruction_faults() == 0
    with pytest.raises(ValueError, match=r"^instruction 'WRIT': use one of PING, READ, WRITE"):
        inj.drop_instructions(instruction="WRIT")


def test_one_shot_rules_are_used_in_the_order_armed_and_each_for_k_packets() -> None:
    inj = FaultInjector()
    inj.delay_instructions(2, 0.004, instruction="WRITE")
    inj.drop_instructions(1)
    assert inj.pending_instruction_faults() == 3
    assert inj.on_instruction(WRITE_PWM) == ("delay", 0.004)
    assert inj.on_instruction(f2(0x01, [])) == ("drop", 0.0)  # the delay rule wants WRITEs only
    assert inj.on_instruction(WRITE_PWM) == ("delay", 0.004)
    assert inj.on_instruction(WRITE_PWM) is None
    assert inj.injected["delay_instruction"] == 2 and inj.injected["drop_instruction"] == 1
    with pytest.raises(ValueError, match=r"^k=0: arm at least one packet$"):
        inj.drop_instructions(0)
    with pytest.raises(ValueError, match=r"^seconds=-0\.001: use a delay >= 0$"):
        inj.delay_instructions(1, -0.001)
    inj.delay_instructions(1)  # default: the config's delay_ms
    assert inj.on_instruction(WRITE_PWM) == ("delay", 0.005)


def test_configured_instruction_faults_follow_the_seeded_stream_in_order() -> None:
    cfg = FaultConfig(
        seed=11, drop_instruction=0.2, corrupt_instruction=0.3, delay_instruction=0.4, delay_ms=2.0
    )
    inj = FaultInjector(cfg)
    rng = random.Random(11)
    for _ in range(300):
        if rng.random() < 0.2:
            want = ("drop", 0.0)
        elif rng.random() < 0.3:
            want = ("corrupt", 0.0)
        elif rng.random() < 0.4:
            want = ("delay", 0.002)
        else:
            want = None
        assert inj.on_instruction(WRITE_PWM) == want


def test_configured_reply_faults_follow_the_seeded_stream_in_order() -> None:
    cfg = FaultConfig(seed=5, drop_reply=0.1, corrupt_byte=0.2, delay_reply=0.3, delay_ms=3.0)
    inj = FaultInjector(cfg)
    rng = random.Random(5)
    data = bytes(range(1, 15))
    for _ in range(300):
        if rng.random() < 0.1:
            want: tuple[bytes | None, float, bool] = (None, 0.0, False)
        else:
            out = data
            if rng.random() < 0.2:
                buf = bytearray(data)
                buf[rng.randrange(len(buf))] ^= rng.randrange(1, 256)
                out = bytes(buf)
            delay = 0.003 if rng.random() < 0.3 else 0.0
            want = (out, delay, False)
        assert inj.on_reply(1, data) == want


def test_one_shot_reply_faults_and_mutes_are_counted() -> None:
    inj = FaultInjector(FaultConfig(mute_ids=(7,)))
    data = bytes(range(1, 15))
    assert inj.on_reply(7, data) == (None, 0.0, False) and inj.injected["mute"] == 1
    inj.mute(7, False)
    inj.mute(3)
    assert inj.on_reply(7, data) == (data, 0.0, False)
    assert inj.on_reply(3, data)[0] is None
    inj.drop_next(2)
    assert [inj.on_reply(1, data)[0] for _ in range(3)] == [None, None, data]
    inj.corrupt_next(1)
    bad, _, _ = inj.on_reply(1, data)
    assert bad is not None and bad != data and sum(a != b for a, b in zip(bad, data, strict=True)) == 1
    assert inj.on_reply(1, data)[0] == data
    assert (inj.injected["drop"], inj.injected["corrupt"], inj.injected["mute"]) == (2, 1, 2)


def test_a_delayed_reply_waits_for_the_next_request_only_in_that_mode() -> None:
    inj = FaultInjector(FaultConfig(delay_ms=4.0))
    data = b"\x01\x02\x03"
    inj.delay_next(1)
    assert inj.on_reply(1, data) == (data, 0.004, False)  # on_time: the config's default
    inj.delay_next(1, 0.002, late="next_request")
    assert inj.on_reply(1, data) == (data, 0.002, True)
    inj.late_replies = "next_request"
    inj.delay_next(2, 0.001)
    assert inj.on_reply(1, data) == (data, 0.001, True)
    assert inj.on_reply(1, data) == (data, 0.001, True)
    assert inj.on_reply(1, data) == (data, 0.0, False)  # not delayed: never held
    assert inj.injected["delay"] == 4
    with pytest.raises(ValueError, match=r"^late='later': use one of on_time, next_request$"):
        inj.delay_next(1, late="later")
    with pytest.raises(ValueError, match=r"^late_replies: use one of on_time, next_request$"):
        FaultConfig(late_replies="soon")
    assert FaultInjector(FaultConfig(late_replies="next_request")).late_replies == "next_request"


def test_a_fault_on_an_unknown_servo_names_the_ids() -> None:
    inj = FaultInjector()
    with pytest.raises(KeyError, match=r"no emulated servo with ID 4 \(IDs: \[\]\)"):
        inj.raise_hardware_error(4, 0x04)
    assert not inj.port_closed
    inj.close_port()
    assert inj.port_closed


def test_bulk_addresses_and_lengths_above_255_and_a_write_of_no_data() -> None:
    bulk_read = f2(0x92, [1, *le(0x1234), *le(0x0201), 2, *le(300), *le(4)])
    assert touched_ranges(bulk_read) == [(0x1234, 0x0201), (300, 4)]
    assert touched_ranges(f2(0x03, le(116))) == [(116, 0)]  # address, no data: touches nothing, no error
    assert touched_ranges(f2(0x03, [116])) == []


def test_one_shot_counts_add_up_and_each_kind_takes_its_address_filter() -> None:
    data = bytes(range(1, 15))
    inj = FaultInjector()
    inj.drop_next()  # k defaults to one packet, and the counts add up
    inj.drop_next()
    assert [inj.on_reply(1, data)[0] for _ in range(3)] == [None, None, data]
    inj.corrupt_next()
    inj.corrupt_next()
    assert [inj.on_reply(1, data)[0] != data for _ in range(3)] == [True, True, False]
    inj.delay_next(seconds=0.002)
    assert [inj.on_reply(1, data)[1] for _ in range(2)] == [0.002, 0.0]
    assert inj.injected["corrupt"] == 2
    inj.corrupt_instructions(address=300)
    inj.delay_instructions(seconds=0.0, address=300)  # a delay of 0 s is allowed
    assert inj.pending_instruction_faults() == 2  # k defaults to one packet each
    assert inj.on_instruction(WRITE_PWM) is None  # address 100: neither rule
    assert inj.on_instruction(f2(0x03, [*le(300), 1])) == ("corrupt", 0.0)
    assert inj.on_instruction(f2(0x03, [*le(300), 1])) == ("delay", 0.0)
    assert inj.on_instruction(f2(0x03, [*le(300), 1])) is None
    inj.drop_instructions()
    assert inj.on_instruction(WRITE_PWM) == ("drop", 0.0) and inj.on_instruction(WRITE_PWM) is None
