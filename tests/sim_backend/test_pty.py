"""`tbg-hil emulate` on a pseudo-terminal, spawned as a real subprocess and driven by clients that know
nothing of the emulator: dynamixel_sdk's stock PortHandler, plain pyserial, and the e-manual client."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import serial
from dynamixel_sdk import (
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupBulkRead,
    GroupBulkWrite,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)

HERE = Path(__file__).parent


@contextmanager
def emulator(*args: str) -> Iterator[tuple[str, subprocess.Popen[str]]]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "hil", "emulate", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 20.0)
        assert ready, "tbg-hil emulate printed no device path"
        path = proc.stdout.readline().strip()  # type: ignore[union-attr]
        assert path.startswith("/dev/"), path
        yield path, proc
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@contextmanager
def sdk_port(path: str, baud: int) -> Iterator[PortHandler]:
    port = PortHandler(path)
    assert port.openPort() and port.setBaudRate(baud)
    try:
        yield port
    finally:
        port.closePort()


@pytest.mark.realtime  # the stock SDK's fixed reply timeouts against an emulator process: load decides
def test_every_protocol2_instruction_over_the_pty() -> None:
    with (
        emulator("--ids", "1,2", "--baud", "1000000", "--latency-ms", "0.5") as (path, _),
        sdk_port(path, 1_000_000) as port,
    ):
        ph = PacketHandler(2.0)
        assert ph.ping(port, 1) == (30, COMM_SUCCESS, 0)
        found, result = ph.broadcastPing(port)
        assert result == COMM_SUCCESS and sorted(found) == [1, 2]
        assert ph.write1ByteTxRx(port, 1, 65, 1) == (COMM_SUCCESS, 0)
        assert ph.read1ByteTxRx(port, 1, 65) == (1, COMM_SUCCESS, 0)
        assert ph.regWriteTxRx(port, 2, 65, 1, [1]) == (COMM_SUCCESS, 0)
        ph.action(port, 0xFE)
        assert ph.read1ByteTxRx(port, 2, 65)[0] == 1
        sw = GroupSyncWrite(port, ph, 108, 4)
        sw.addParam(1, [7, 0, 0, 0])
        sw.addParam(2, [9, 0, 0, 0])
        assert sw.txPacket() == COMM_SUCCESS
        sr = GroupSyncRead(port, ph, 108, 4)
        sr.addParam(1)
        sr.addParam(2)
        assert sr.txRxPacket() == COMM_SUCCESS
        assert (sr.getData(1, 108, 4), sr.getData(2, 108, 4)) == (7, 9)
        bw = GroupBulkWrite(port, ph)
        bw.addParam(1, 112, 4, [5, 0, 0, 0])
        bw.addParam(2, 65, 1, [0])
        assert bw.txPacket() == COMM_SUCCESS
        br = GroupBulkRead(port, ph)
        br.addParam(1, 112, 4)
        br.addParam(2, 65, 1)
        assert br.txRxPacket() == COMM_SUCCESS
        assert (br.getData(1, 112, 4), br.getData(2, 65, 1)) == (5, 0)
        assert ph.clearMultiTurn(port, 1) == (COMM_SUCCESS, 0)
        assert ph.reboot(port, 1) == (COMM_SUCCESS, 0)
        assert ph.read1ByteTxRx(port, 1, 65)[0] == 0  # RAM back to defaults
        assert ph.factoryReset(port, 2, 0x02) == (COMM_SUCCESS, 0)
        assert ph.ping(port, 2)[1] == COMM_SUCCESS


@pytest.mark.realtime  # the stock SDK's fixed reply timeouts against an emulator process: load decides
def test_protocol1_over_the_pty() -> None:
    with (
        emulator("--ids", "1,2", "--protocol", "1", "--baud", "1000000") as (path, _),
        sdk_port(path, 1_000_000) as port,
    ):
        ph = PacketHandler(1.0)
        assert ph.ping(port, 2) == (29, COMM_SUCCESS, 0)
        assert ph.write2ByteTxRx(port, 1, 32, 300) == (COMM_SUCCESS, 0)
        assert ph.read2ByteTxRx(port, 1, 32) == (300, COMM_SUCCESS, 0)
        assert ph.regWriteTxRx(port, 2, 25, 1, [1]) == (COMM_SUCCESS, 0)
        assert ph.action(port, 2) == COMM_SUCCESS
        assert ph.read1ByteTxRx(port, 2, 25)[0] == 1
        sw = GroupSyncWrite(port, ph, 25, 1)
        sw.addParam(1, [1])
        sw.addParam(2, [0])
        assert sw.txPacket() == COMM_SUCCESS
        assert ph.bulkReadTx(port, [1, 1, 25, 1, 2, 25], 6) == COMM_SUCCESS
        assert ph.readRx(port, 1, 1)[:2] == ([1], COMM_SUCCESS)
        assert ph.readRx(port, 2, 1)[:2] == ([0], COMM_SUCCESS)
        assert ph.factoryReset(port, 2) == (COMM_SUCCESS, 0)
        assert ph.ping(port, 2)[1] == COMM_RX_TIMEOUT  # now ID 1 at 57600 (and clashing with the other 1)


def test_client_at_the_wrong_baud_rate_gets_no_reply_and_4M5_works_through_pyserial() -> None:
    with emulator("--baud", "4500000") as (path, _):
        with sdk_port(path, 57600) as port:
            assert PacketHandler(2.0).ping(port, 1)[1] == COMM_RX_TIMEOUT
        ping = bytes.fromhex("FF FF FD 00 01 03 00 01 19 4E")
        with serial.Serial(path, 4_500_000, timeout=0.5) as s:  # non-standard rate: pyserial uses BOTHER
            s.write(ping)
            reply = s.read(14)
        assert reply[:9] == bytes.fromhex("FF FF FD 00 01 07 00 55 00") and reply[9:11] == bytes([30, 0])


@pytest.mark.realtime  # the stock SDK's fixed reply timeouts against an emulator process: load decides
def test_emanual_client_runs_unchanged_against_the_emulator() -> None:
    with emulator("--ids", "1,2") as (path, _):
        run = subprocess.run(
            [sys.executable, str(HERE / "emanual_client.py"), path],
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.strip().endswith("ALL OK")


@pytest.mark.realtime  # the stock SDK's fixed reply timeouts against an emulator process: load decides
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_cleanly_and_removes_the_link(tmp_path: Path, sig: signal.Signals) -> None:
    link = tmp_path / "ttyDXL"
    with emulator("--link", str(link), "--no-wire-timing") as (path, proc):
        assert os.path.realpath(link) == path
        with sdk_port(str(link), 57600) as port:
            assert PacketHandler(2.0).ping(port, 1)[1] == COMM_SUCCESS
        proc.send_signal(sig)
        assert proc.wait(10) == 0
    assert not link.exists()


def test_bad_arguments_are_one_line_user_errors(tmp_path: Path) -> None:
    bad = tmp_path / "emu.toml"
    bad.write_text("[emulator]\nbaud = 12345\n")
    for args in (["--config", str(bad)], ["--ids", "1,x"], ["--config", str(tmp_path / "missing.toml")]):
        run = subprocess.run(
            [sys.executable, "-m", "hil", "emulate", *args], capture_output=True, text=True, timeout=30
        )
        assert run.returncode == 2, args
        last = run.stderr.strip().splitlines()[-1]
        assert last.startswith("tbg-hil emulate: error:") and "Traceback" not in run.stderr
    assert (
        "baud"
        in subprocess.run(
            [sys.executable, "-m", "hil", "emulate", "--config", str(bad)],
            capture_output=True,
            text=True,
            timeout=30,
        ).stderr
    )


@pytest.mark.parametrize(("protocol", "model"), [("2", 30), ("1", 29)])
def test_banner_names_each_servos_model_and_firmware(protocol: str, model: int) -> None:
    with emulator("--ids", "1,3", "--protocol", protocol, "--baud", "1000000") as (path, proc):
        banner = proc.stderr.readline()  # type: ignore[union-attr]
        with sdk_port(path, 1_000_000) as port:
            ph = PacketHandler(float(protocol))
            for dxl in (1, 3):
                for _ in range(10):  # a pty round trip on a loaded VM sometimes outlasts the SDK's timeout
                    firmware, result, _ = ph.read1ByteTxRx(port, dxl, 6 if protocol == "2" else 2)
                    if result == COMM_SUCCESS:
                        break
                assert result == COMM_SUCCESS
                assert f"ID {dxl} (model {model}, firmware {firmware})" in banner, banner
