"""Hostile files through the CLI (issue 26, items 4 and 5): a URDF whose masses or inertias are not a real
body's never reaches the servo; a config, `--params` or `emulate --config` that is a device or a FIFO is
refused with one line (no 24 GB read of /dev/zero, no hang on a FIFO nobody writes to).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.e2e.test_realtime_pty import ROOT, TBG_HIL

ARM2 = ROOT / "hil" / "data" / "arm2.urdf"


def tbg(*argv: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*TBG_HIL, *argv], capture_output=True, text=True, cwd=cwd, timeout=timeout)


def one_line_refusal(proc: subprocess.CompletedProcess[str], *words: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    for w in words:
        assert w in lines[0], lines[0]


def bad_urdf(tmp_path: Path, old: str, new: str) -> Path:
    text = ARM2.read_text()
    assert old in text
    urdf = tmp_path / "bad.urdf"
    urdf.write_text(text.replace(old, new, 1))
    cfg = (ROOT / "configs" / "arm2.toml").read_text()
    assert 'urdf = "arm2"' in cfg
    path = tmp_path / "arm.toml"
    path.write_text(cfg.replace('urdf = "arm2"', f'urdf = "{urdf}"'))
    return path


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        ('<mass value="0.0963"/>', '<mass value="0"/>', ("link", "mass", "'0'", "> 0")),
        ('<mass value="0.0963"/>', '<mass value="nan"/>', ("link", "mass", "'nan'")),
        ('izz="1.56e-5"', 'izz="-1.56e-5"', ("inertia", "negative moment")),
        ('izz="1.56e-5"', 'izz="inf"', ("inertia", "izz", "'inf'")),
    ],
    ids=["zero mass", "nan mass", "negative inertia", "infinite inertia"],
)
def test_an_unphysical_urdf_is_refused_before_torque_on(
    tmp_path: Path, old: str, new: str, words: tuple[str, ...]
) -> None:
    proc = tbg("run", str(bad_urdf(tmp_path, old, new)), "--virtual-time", cwd=tmp_path)
    one_line_refusal(proc, "bad.urdf", *words)
    assert "armed" not in proc.stdout + proc.stderr


def test_an_infinite_joint_length_is_refused(tmp_path: Path) -> None:
    text = ARM2.read_text()
    i = text.index('<origin xyz="', text.index("<joint"))
    j = text.index('"', i + len('<origin xyz="'))
    urdf = tmp_path / "bad.urdf"
    urdf.write_text(text[:i] + '<origin xyz="0 0 inf' + text[j:])
    cfg = tmp_path / "arm.toml"
    cfg.write_text((ROOT / "configs" / "arm2.toml").read_text().replace('urdf = "arm2"', f'urdf = "{urdf}"'))
    one_line_refusal(tbg("run", str(cfg), "--virtual-time", cwd=tmp_path), "joint", "xyz", "finite")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs /dev/zero and mkfifo")
@pytest.mark.parametrize("kind", ["device", "fifo", "huge"])
@pytest.mark.parametrize("where", ["run", "--params", "emulate --config"])
def test_a_config_that_is_not_a_small_regular_file_is_one_line(tmp_path: Path, kind: str, where: str) -> None:
    if kind == "device":
        path = Path("/dev/zero")
    elif kind == "fifo":
        path = tmp_path / "cfg.toml"
        os.mkfifo(path)
    else:  # a regular file far larger than any config: refused by its size, not read
        path = tmp_path / "huge.toml"
        with open(path, "wb") as f:
            f.truncate(1 << 30)  # sparse: 1 GiB of zeros that take no disk
    argv = {
        "run": ["run", str(path), "--virtual-time"],
        "--params": ["run", "--virtual-time", "--params", str(path)],
        "emulate --config": ["emulate", "--config", str(path)],
    }[where]
    proc = tbg(*argv, cwd=tmp_path, timeout=60)  # a hang on the FIFO fails here
    words = {"device": "character device", "fifo": "FIFO", "huge": "larger than"}[kind]
    one_line_refusal(proc, str(path), words)
