"""configs/arm2.toml's bad input: one line naming the file, the key and the fix, exit 2, no traceback."""

from __future__ import annotations

from pathlib import Path

import pytest

from hil.cli import main

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "arm2.toml"
SECOND_JOINT = """[[joint]]
name = "elbow"
id = 2
"""


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        ((SECOND_JOINT, "[unused]\nname = 'elbow'\nid = 2\n"), "unknown section"),
        (('[[joint]]\nname = "elbow"', '[[jnt]]\nname = "elbow"'), "unknown section"),
        (("armature = [3.24e-3, 3.24e-3]", "armature = [3.24e-3]"), "arm.armature"),
        (("armature = [3.24e-3, 3.24e-3]", "armature = [3.24e-3, -1.0]"), "arm.armature"),
        (('urdf = "arm2"', 'urdf = "nowhere.urdf"'), "arm.urdf"),
        (("mount = [0.0, 0.0]", "mount = [0.0]"), "arm.mount"),
        (("ids = [1, 2]", "ids = [1, 2, 3]"), "emulator.ids"),
        (("mass1 = 0.0963", "mass1 = -0.1"), "emulator.arm.mass1"),
        (("com2 = 0.1032", "com_2 = 0.1032"), "emulator.arm.com_2"),
        (("angle_window = [-1.6, 2.0]", "angle_window = [2.0, -1.6]"), "joint[1].angle_window"),
        (("speed_max = 5.8 ", "speed_max = -1.0 "), "joint[1].speed_max"),
        (
            ("speed_max = 5.8 ", "speed_max = 6.0 "),
            "joint[1].speed_max = 6.0: URDF joint 2 (elbow) allows 5.8",
        ),
        (("[-1.6, 2.0]", "[-1.6, 2.7]"), "joint[1].angle_window = [-1.6, 2.7]: URDF joint 2 (elbow) allows"),
        (("theta_d = 0.7854 ", "theta_d = 3.0 "), "joint[1].theta_d = 3.0: arm2.urdf joint elbow allows"),
    ],
)
def test_bad_arm2_config_is_one_line_exit_2(
    tmp_path: Path, capsys, edit: tuple[str, str], needle: str
) -> None:
    text = CONFIG.read_text()
    assert edit[0] in text
    cfg = tmp_path / "arm.toml"
    cfg.write_text(text.replace(edit[0], edit[1], 1))
    assert main(["run", str(cfg), "--virtual-time", "--rerun", "off"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and str(cfg) in err, err


def test_one_joint_for_a_two_joint_urdf_names_the_joints(tmp_path: Path, capsys) -> None:
    text = CONFIG.read_text()
    start = text.index(SECOND_JOINT)
    end = text.index("\n[arm]") + 1
    cfg = tmp_path / "arm.toml"
    cfg.write_text(text[:start] + text[end:])
    assert main(["run", str(cfg), "--virtual-time", "--rerun", "off"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "['shoulder', 'elbow']" in err and "[[joint]]" in err, err
