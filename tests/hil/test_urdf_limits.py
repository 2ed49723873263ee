"""Joint limits from the URDF (hil.runtime.limits): the supervisor's per-joint position and speed limits and
the torque cap are the URDF's, tightened by the config, never loosened; a run past a URDF velocity limit is
stopped by the supervisor. The expected numbers are read from the URDF's XML here, not through pinocchio."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from hil.config.app import load_config, with_overrides
from hil.errors import ConfigError
from hil.runtime.limits import effort_limits, joint_limits
from hil.runtime.outcome import ExitReason
from tests.e2e.conftest import ROOT, virtual_experiment

OMX = ROOT / "configs" / "omx.toml"
ARM2 = ROOT / "configs" / "arm2.toml"


def _xml_limits(path: Path) -> dict[str, dict[str, float]]:
    root = ET.parse(path).getroot()
    return {
        j.get("name"): {k: float(v) for k, v in j.find("limit").attrib.items()}
        for j in root.iter("joint")
        if j.get("type") == "revolute"
    }


def test_omx_limits_are_the_urdfs() -> None:
    cfg = load_config(OMX)
    xml = _xml_limits(ROOT / "hil" / "data" / "omx.urdf")
    lims = joint_limits(cfg)
    for j, lim in zip(cfg.joint_list(), lims, strict=True):
        x = xml[j.name]
        # [limits] speed_max 8.0 and the default window are wider: the URDF's own apply
        assert lim.angle_window == (
            max(cfg.limits.angle_window[0], x["lower"]),
            min(cfg.limits.angle_window[1], x["upper"]),
        )
        assert lim.speed_max == x["velocity"]
    np.testing.assert_array_equal(effort_limits(cfg), [xml[j.name]["effort"] for j in cfg.joint_list()])


def test_a_joint_may_tighten_but_not_loosen() -> None:
    base = load_config(OMX)
    tight = with_overrides(base, limits={"speed_max": 2.0})
    assert [lim.speed_max for lim in joint_limits(tight)] == [2.0] * 4
    raw_joints = [dict(j) for j in base.raw["joint"]]
    raw_joints[1]["angle_window"] = [-0.5, 0.9]
    raw_joints[2]["speed_max"] = 3.0
    tightened = with_overrides(base, joint=raw_joints)
    lims = joint_limits(tightened)
    assert lims[1].angle_window == (-0.5, 0.9) and lims[2].speed_max == 3.0
    raw_joints[1]["angle_window"] = [-1.6, 0.9]  # joint2's URDF lower limit is -1.5
    with pytest.raises(ConfigError, match=r"joint\[1\]\.angle_window.*not loosen"):
        joint_limits(with_overrides(base, joint=raw_joints))
    raw_joints[1]["angle_window"] = [-0.5, 0.9]
    raw_joints[3]["speed_max"] = 5.0  # URDF velocity 4.8
    with pytest.raises(ConfigError, match=r"joint\[3\]\.speed_max.*allows 4\.8"):
        joint_limits(with_overrides(base, joint=raw_joints))


def test_the_supervisor_stops_a_joint_at_its_urdf_velocity_limit(tmp_path: Path) -> None:
    """arm2 with the elbow's URDF velocity lowered to 0.4 rad/s (the move peaks near 1 rad/s): the run ends
    with a speed limit on that joint, not completed."""
    text = (ROOT / "hil" / "data" / "arm2.urdf").read_text()
    head, _, tail = text.partition('<joint name="elbow"')
    tail = tail.replace('velocity="5.8"', 'velocity="0.4"', 1)
    urdf = tmp_path / "slow.urdf"
    urdf.write_text(head + '<joint name="elbow"' + tail)
    cfg = load_config(ARM2)
    joints = [dict(j) for j in cfg.raw["joint"]]
    joints[1].pop("speed_max")
    cfg = with_overrides(cfg, arm={"urdf": str(urdf)}, joint=joints, experiment={"realtime": False})
    assert joint_limits(cfg)[1].speed_max == 0.4
    result = virtual_experiment(cfg).execute()
    assert result.reason is ExitReason.LIMIT
    assert result.detail.startswith("joint 2: speed limit") and "beyond 0.4 rad/s" in result.detail, (
        result.detail
    )
