"""A Dynamixel Protocol 2.0 client written only from the ROBOTIS e-manual (no dynamixel_sdk, no project code).

Usage: python emanual_client.py DEVICE [--baud 57600]

It expects two MX-28(2.0) servos with IDs 1 and 2 and, at 57600 baud: broadcast-pings them, factory-resets
ID 2 (keeping ID and baud rate), moves both in Position Control Mode with a SYNC WRITE of Goal Position and
waits for Moving (122) to drop, SYNC READs and BULK READs the result, and REBOOTs ID 1. Prints one line per
step and "ALL OK" at the end; exit status 0 on success, 1 with the failing step otherwise. The e-manual
sections followed are named at each function.
"""

from __future__ import annotations

import argparse
import sys
import time

import serial

BROADCAST = 0xFE


def crc_16(data: bytes) -> int:
    """e-manual "CRC Calculation": CRC-16, polynomial x^16 + x^15 + x^2 + 1 (0x8005), initial value 0,
    bitwise MSB-first form of the table-driven `update_crc` listed there."""
    crc = 0
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def instruction_packet(dxl_id: int, instruction: int, params: bytes = b"") -> bytes:
    """e-manual "Instruction Packet" and "Processing Order of Transmission": stuff FF FF FD -> FF FF FD FD
    in the instruction..parameter field, Length = stuffed field + 2 (CRC), CRC over the stuffed packet."""
    field = bytes([instruction]) + params
    stuffed = field.replace(b"\xff\xff\xfd", b"\xff\xff\xfd\xfd")
    length = len(stuffed) + 2
    packet = bytes([0xFF, 0xFF, 0xFD, 0x00, dxl_id, length & 0xFF, length >> 8]) + stuffed
    crc = crc_16(packet)
    return packet + bytes([crc & 0xFF, crc >> 8])


class Bus:
    def __init__(self, device: str, baud: int) -> None:
        self.port = serial.Serial(device, baud, timeout=0)
        self.buffer = b""

    def send(self, packet: bytes) -> None:
        self.port.reset_input_buffer()
        self.buffer = b""
        self.port.write(packet)

    def status(self, timeout: float = 0.3) -> tuple[int, int, bytes]:
        """e-manual "Status Packet" and "Processing Order of Reception": find the header FF FF FD (not
        followed by FD), read Length more bytes, check the CRC, then remove the stuffing.
        Returns (ID, Error, Parameters)."""
        deadline = time.monotonic() + timeout
        while True:
            start = self.buffer.find(b"\xff\xff\xfd\x00")
            if start >= 0 and len(self.buffer) >= start + 7:
                length = self.buffer[start + 5] | self.buffer[start + 6] << 8
                end = start + 7 + length
                if len(self.buffer) >= end:
                    packet, self.buffer = self.buffer[start:end], self.buffer[end:]
                    crc = packet[-2] | packet[-1] << 8
                    if crc_16(packet[:-2]) != crc or packet[7] != 0x55:
                        continue
                    body = packet[8:-2].replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")
                    return packet[4], body[0], body[1:]
            if time.monotonic() > deadline:
                raise TimeoutError("no status packet")
            self.buffer += self.port.read(256)
            time.sleep(0.0005)

    # ---- e-manual "Instruction Details" ----------------------------------------------------------------
    def ping_all(self) -> dict[int, int]:
        self.send(instruction_packet(BROADCAST, 0x01))
        found = {}
        try:
            while True:
                dxl_id, _, p = self.status(timeout=0.2)
                found[dxl_id] = p[0] | p[1] << 8
        except TimeoutError:
            return found

    def read(self, dxl_id: int, address: int, length: int) -> bytes:
        self.send(instruction_packet(dxl_id, 0x02, le(address, 2) + le(length, 2)))
        rid, error, data = self.status()
        check(rid == dxl_id and error == 0, f"READ {address} from ID {dxl_id}: error {error}")
        return data

    def write(self, dxl_id: int, address: int, data: bytes) -> None:
        self.send(instruction_packet(dxl_id, 0x03, le(address, 2) + data))
        rid, error, _ = self.status()
        check(rid == dxl_id and error == 0, f"WRITE {address} to ID {dxl_id}: error {error}")

    def sync_write(self, address: int, length: int, values: dict[int, bytes]) -> None:
        params = le(address, 2) + le(length, 2) + b"".join(bytes([i]) + v for i, v in values.items())
        self.send(instruction_packet(BROADCAST, 0x83, params))

    def sync_read(self, address: int, length: int, ids: list[int]) -> dict[int, bytes]:
        self.send(instruction_packet(BROADCAST, 0x82, le(address, 2) + le(length, 2) + bytes(ids)))
        out = {}
        for _ in ids:
            rid, error, data = self.status()
            check(error == 0, f"SYNC READ: ID {rid} error {error}")
            out[rid] = data
        return out

    def bulk_read(self, items: list[tuple[int, int, int]]) -> dict[int, bytes]:
        params = b"".join(bytes([i]) + le(a, 2) + le(n, 2) for i, a, n in items)
        self.send(instruction_packet(BROADCAST, 0x92, params))
        out = {}
        for _ in items:
            rid, error, data = self.status()
            check(error == 0, f"BULK READ: ID {rid} error {error}")
            out[rid] = data
        return out

    def factory_reset(self, dxl_id: int, option: int) -> None:
        self.send(instruction_packet(dxl_id, 0x06, bytes([option])))
        rid, error, _ = self.status()
        check(rid == dxl_id and error == 0, f"FACTORY RESET ID {dxl_id}: error {error}")

    def reboot(self, dxl_id: int) -> None:
        self.send(instruction_packet(dxl_id, 0x08))
        rid, error, _ = self.status()
        check(rid == dxl_id and error == 0, f"REBOOT ID {dxl_id}: error {error}")


def le(value: int, size: int) -> bytes:
    return (value & ((1 << (8 * size)) - 1)).to_bytes(size, "little")


def signed(data: bytes) -> int:
    return int.from_bytes(data, "little", signed=True)


def check(ok: bool, what: str) -> None:
    if not ok:
        raise RuntimeError(what)


# MX-28(2.0) control table addresses (e-manual)
TORQUE_ENABLE, MOVING, GOAL_POSITION, PRESENT_POSITION, PRESENT_INPUT_VOLTAGE, RETURN_DELAY = (
    64,
    122,
    116,
    132,
    144,
    9,
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("device")
    ap.add_argument("--baud", type=int, default=57600)
    args = ap.parse_args(argv)
    bus = Bus(args.device, args.baud)
    try:
        found = bus.ping_all()
        check(sorted(found) == [1, 2] and set(found.values()) == {30}, f"broadcast ping found {found}")
        print("broadcast ping:", found)

        bus.write(2, RETURN_DELAY, bytes([0]))
        bus.factory_reset(2, 0x02)
        check(bus.read(2, RETURN_DELAY, 1) == bytes([250]), "factory reset did not restore Return Delay Time")
        print("factory reset ID 2 (keep ID and baud): ok")

        start = {i: signed(bus.read(i, PRESENT_POSITION, 4)) for i in (1, 2)}
        for i in (1, 2):
            bus.write(i, TORQUE_ENABLE, bytes([1]))
        for step, offset in enumerate((600, 0)):
            goals = {i: start[i] + offset + 100 * i for i in (1, 2)}
            bus.sync_write(GOAL_POSITION, 4, {i: le(g, 4) for i, g in goals.items()})
            time.sleep(0.05)
            deadline = time.monotonic() + 5.0
            while any(bus.read(i, MOVING, 1)[0] for i in (1, 2)):
                check(time.monotonic() < deadline, "servos still Moving after 5 s")
                time.sleep(0.01)
            got = {i: signed(v) for i, v in bus.sync_read(PRESENT_POSITION, 4, [1, 2]).items()}
            check(
                all(abs(got[i] - goals[i]) < 50 for i in (1, 2)), f"move {step}: goal {goals}, present {got}"
            )
            print(f"move {step}: goal {goals}, sync read {got}")

        bulk = bus.bulk_read([(1, PRESENT_POSITION, 4), (2, PRESENT_INPUT_VOLTAGE, 2)])
        volts = signed(bulk[2]) / 10.0
        check(len(bulk[1]) == 4 and 9.5 <= volts <= 16.0, f"bulk read {bulk}")
        print(f"bulk read: ID 1 position {signed(bulk[1])}, ID 2 voltage {volts} V")

        bus.reboot(1)
        time.sleep(0.05)
        check(bus.read(1, TORQUE_ENABLE, 1) == b"\x00", "torque still on after reboot")
        print("reboot ID 1: ok")
    except (RuntimeError, TimeoutError) as exc:
        print(f"FAILED: {exc}")
        return 1
    finally:
        bus.port.close()
    print("ALL OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
