"""EmulatorConfig from TOML tables, and the real-time wire timing model on a virtual clock."""

from __future__ import annotations

import pytest

from hil.clock import VirtualClock
from hil.errors import ConfigError
from sim_backend.physics import PendulumLoad
from sim_backend.protocol import encode2, split_status2
from sim_backend.transport import EmulatorConfig, build_bus


def test_full_emulator_table() -> None:
    cfg = EmulatorConfig.from_mapping(
        {
            "ids": [1, 2],
            "protocol": 2,
            "baud": 1_000_000,
            "latency_ms": 0.5,
            "wire_timing": False,
            "faults": {"seed": 3, "drop_reply": 0.1},
            "plant": {"pendulum": {"mass": 0.2}},
        },
        "rig.toml",
    )
    assert cfg.ids == (1, 2) and cfg.baud == 1_000_000 and cfg.faults.drop_reply == 0.1
    assert isinstance(cfg.plant.load, PendulumLoad) and cfg.plant.load.mass == 0.2
    bus = build_bus(cfg, VirtualClock())
    assert [s.id for s in bus.servos] == [1, 2] and bus.servo(2).baud == 1_000_000


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ({"idz": [1]}, "emulator.idz"),
        ({"baud": 12345}, "emulator.baud"),
        ({"protocol": 3}, "emulator.protocol"),
        ({"ids": [1, 1]}, "emulator.ids"),
        ({"ids": [253]}, "emulator.ids"),
        ({"faults": {"drop_reply": 1.5}}, "emulator.faults.drop_reply"),
        ({"plant": {"pendulum": {"mass": -1.0}}}, "emulator.plant.pendulum.mass"),
    ],
)
def test_bad_values_name_file_and_key(table: dict, key: str) -> None:
    with pytest.raises(ConfigError) as exc:
        EmulatorConfig.from_mapping(table, "rig.toml")
    assert exc.value.where == "rig.toml" and exc.value.key == key


def test_wire_timing_byte_time_return_delay_and_latency() -> None:
    clock = VirtualClock()
    bus = build_bus(EmulatorConfig(ids=(1, 2), latency_ms=1.0), clock, wire_timing=True)
    byte = 10 / 57600
    ping = encode2(1, 0x01)
    bus.receive(ping, 57600)
    expected = len(ping) * byte + 500e-6 + 14 * byte + 1e-3  # instruction, Return Delay, status, adapter
    clock.advance(expected - 1e-6)
    assert bus.in_waiting() == 0
    clock.advance(2e-6)
    assert split_status2(bus.take(-1)) == [(1, 0, bytes((30, 0, 45)))]


def test_sync_read_replies_follow_each_other_on_the_wire() -> None:
    clock = VirtualClock()
    bus = build_bus(EmulatorConfig(ids=(1, 2), latency_ms=0.0), clock, wire_timing=True)
    byte = 10 / 57600
    pkt = encode2(0xFE, 0x82, bytes((132, 0, 4, 0, 2, 1)))  # order: ID 2, then ID 1
    bus.receive(pkt, 57600)
    first = len(pkt) * byte + 500e-6 + 15 * byte
    clock.advance(first + 1e-6)
    assert [pid for pid, _, _ in split_status2(bus.take(-1))] == [2]
    clock.advance(500e-6 + 15 * byte)
    assert [pid for pid, _, _ in split_status2(bus.take(-1))] == [1]
