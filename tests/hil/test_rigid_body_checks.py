"""hil.models.rigid_body's checks of a URDF before any torque goes on, and its argument shapes: each bad value
is a UserError naming the link or joint, the attribute and the value, with the fix. Also the joint table
(names and limits as the file states them) and the frames a plot draws.

The URDFs are written here: a one-link arm (base, one revolute joint, one link with a point mass
offset along x) with one value changed per case."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hil.errors import UserError
from hil.models.rigid_body import RigidBodyModel

ONE = """<?xml version="1.0"?>
<robot name="one">
  <link name="base"/>
  <link name="arm">
    <inertial><origin xyz="{com}" rpy="{irpy}"/><mass value="{mass}"/>
      <inertia ixx="{ixx}" ixy="{ixy}" ixz="0" iyy="{iyy}" iyz="0" izz="0.002"/></inertial>
  </link>
  <joint name="shoulder" type="{jtype}"><parent link="base"/><child link="arm"/>
    <origin xyz="{jxyz}" rpy="{jrpy}"/><axis xyz="{axis}"/>
    <limit lower="{lower}" upper="1.5" effort="4.5" velocity="5.8"/>
  </joint>
</robot>
"""
GOOD = {
    "com": "0.1 0 0", "irpy": "0 0 0", "mass": "0.2", "ixx": "0.001", "ixy": "0", "iyy": "0.003",
    "jtype": "revolute", "jxyz": "0 0 0", "jrpy": "0 0 0", "axis": "0 -1 0", "lower": "-1.2",
}  # fmt: skip


def _write(tmp_path: Path, **change: str) -> Path:
    path = tmp_path / "one.urdf"
    path.write_text(ONE.format(**{**GOOD, **change}))
    return path


def test_the_good_one_link_arm_loads_with_its_limits_and_physics(tmp_path: Path) -> None:
    model = RigidBodyModel(_write(tmp_path), gravity=9.5)
    assert model.n == 1 and model.joints.names == ("shoulder",)
    assert model.joints.lower.tolist() == [-1.2] and model.joints.upper.tolist() == [1.5]
    assert model.joints.velocity_limit.tolist() == [5.8] and model.joints.effort_limit.tolist() == [4.5]
    # a point mass 0.2 kg at r = 0.1 m plus iyy 0.003 about the axis: B = m r^2 + I. The link lies along +x
    # at q = 0 and turns about -y, i.e. up toward +z: its height is r sin q, so g(q) = m g r cos q
    q = np.array([0.4])
    assert model.B(q)[0, 0] == pytest.approx(0.2 * 0.1**2 + 0.003, rel=1e-12)
    assert model.g(q)[0] == pytest.approx(0.2 * 9.5 * 0.1 * math.cos(0.4), rel=1e-12)
    assert model.C(q, np.array([3.0]))[0] == pytest.approx(0.0, abs=1e-12)  # one joint: no Coriolis
    u = model.computed_torque(q, np.array([3.0]), np.array([2.0]))
    assert u[0] == pytest.approx((0.2 * 0.01 + 0.003) * 2.0 + 0.2 * 9.5 * 0.1 * math.cos(0.4), rel=1e-12)
    assert model.forward_dynamics(q, np.array([3.0]), u)[0] == pytest.approx(2.0, rel=1e-10)
    assert model.frame_names == ("universe", "shoulder", "arm")  # the link after the last joint too
    np.testing.assert_allclose(model.positions(q)[-1], [0.0, 0.0, 0.0], atol=1e-12)  # the arm's frame


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"mass": "0"}, "link 'arm' <mass value='0'>: give the link's mass in kg, finite and > 0"),
        ({"mass": "-0.2"}, "<mass value='-0.2'>: give the link's mass in kg, finite and > 0"),
        ({"mass": "heavy"}, "<mass value='heavy'>: give the link's mass in kg"),
        ({"mass": "inf"}, "<mass value='inf'>: give the link's mass in kg"),
        ({"ixx": "nan"}, "link 'arm' <inertia ixx='nan'>: give a finite number [kg m^2]"),
        ({"iyy": "x"}, "<inertia iyy='x'>: give a finite number [kg m^2]"),
        (
            {"ixx": "0.001", "ixy": "0.01"},
            "a negative moment is no body's (a point mass has 0); fix the URDF",
        ),
        ({"com": "0.1 0"}, "link 'arm' <inertial><origin> xyz='0.1 0': give 3 finite numbers; fix the URDF"),
        ({"irpy": "0 0 nan"}, "<inertial><origin> rpy='0 0 nan': give 3 finite numbers"),
        ({"jxyz": "0 0 a"}, "joint 'shoulder' <origin> xyz='0 0 a': give 3 finite numbers"),
        ({"jrpy": "0 0"}, "joint 'shoulder' <origin> rpy='0 0': give 3 finite numbers"),
        ({"axis": "0 0 0"}, "joint 'shoulder' <axis xyz='0 0 0'>: a zero axis; give a direction"),
        ({"axis": "0 1"}, "joint 'shoulder' <axis> xyz='0 1': give 3 finite numbers"),
        ({"lower": "inf"}, "joint 'shoulder' <limit> lower='inf': give 1 finite numbers"),
        ({"jtype": "fixed"}, "only arms of single-DoF joints (revolute, prismatic) with at least one joint"),
        ({"jtype": "floating"}, "only arms of single-DoF joints"),
    ],
)
def test_an_unphysical_urdf_is_refused_naming_where_and_what(
    tmp_path: Path, change: dict[str, str], words: str
) -> None:
    path = _write(tmp_path, **change)
    with pytest.raises(UserError) as info:
        RigidBodyModel(path)
    assert words in str(info.value)
    assert str(info.value).startswith(str(path))


def test_a_semi_definite_inertia_is_a_point_mass_and_is_taken(tmp_path: Path) -> None:
    # a point mass: all moments 0 about its centre
    path = _write(tmp_path, ixx="0", iyy="0")
    text = path.read_text().replace('izz="0.002"', 'izz="0"')
    path.write_text(text)
    assert RigidBodyModel(path).B(np.array([0.0]))[0, 0] == pytest.approx(0.2 * 0.01, rel=1e-12)


def test_an_inertial_without_inertia_or_mass_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path)
    path.write_text(
        path.read_text().replace('<inertia ixx="0.001" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.002"/>', "")
    )
    with pytest.raises(
        UserError, match=r"<inertial> has no <inertia>; give ixx ixy ixz iyy iyz izz \[kg m\^2\]"
    ):
        RigidBodyModel(path)
    path.write_text(_write(tmp_path).read_text().replace('<mass value="0.2"/>', ""))
    with pytest.raises(UserError, match=r"<mass value=None>: give the link's mass in kg"):
        RigidBodyModel(path)


def test_a_file_that_is_no_xml_is_not_a_loadable_urdf(tmp_path: Path) -> None:
    path = tmp_path / "broken.urdf"
    path.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(UserError, match=r"broken\.urdf: not a loadable URDF \(XML: .*\); check the file"):
        RigidBodyModel(path)


@pytest.mark.parametrize("g", [-9.81, math.nan, math.inf])
def test_gravity_must_be_a_finite_magnitude(tmp_path: Path, g: float) -> None:
    with pytest.raises(UserError, match=r"gravity = .*: use a magnitude >= 0 \[m/s\^2\]"):
        RigidBodyModel(_write(tmp_path), gravity=g)
    assert RigidBodyModel(_write(tmp_path), gravity=0.0).g(np.array([0.3]))[0] == 0.0


def test_each_argument_of_the_wrong_shape_is_named(tmp_path: Path) -> None:
    model = RigidBodyModel(_write(tmp_path))
    one, two = np.zeros(1), np.zeros(2)
    with pytest.raises(ValueError, match=r"^q must have shape \(1,\), got \(2,\)$"):
        model.B(two)
    with pytest.raises(ValueError, match=r"^qd must have shape \(1,\), got \(2,\)$"):
        model.nonlinear(one, two)
    with pytest.raises(ValueError, match=r"^v must have shape \(1,\), got \(2,\)$"):
        model.computed_torque(one, one, two)
    with pytest.raises(ValueError, match=r"^u must have shape \(1,\), got \(2,\)$"):
        model.forward_dynamics(one, one, two)


def test_named_frames_are_resolved_in_order_and_an_unknown_one_lists_the_known(tmp_path: Path) -> None:
    model = RigidBodyModel(_write(tmp_path), frames=("arm", "universe"))
    assert model.frame_names == ("arm", "universe")
    with pytest.raises(UserError, match=r"no frame 'hand'; known frames: universe, .*shoulder.*arm"):
        RigidBodyModel(_write(tmp_path), frames=("universe", "hand"))


@pytest.mark.parametrize("key", ["upper", "effort", "velocity"])
def test_every_limit_attribute_is_checked(tmp_path: Path, key: str) -> None:
    path = _write(tmp_path)
    text = path.read_text()
    old = {"upper": 'upper="1.5"', "effort": 'effort="4.5"', "velocity": 'velocity="5.8"'}[key]
    path.write_text(text.replace(old, f'{key}="fast"'))
    with pytest.raises(UserError) as info:
        RigidBodyModel(path)
    assert f"joint 'shoulder' <limit> {key}='fast': give 1 finite numbers" in str(info.value)


def test_a_missing_inertia_moment_is_named(tmp_path: Path) -> None:
    path = _write(tmp_path)
    path.write_text(path.read_text().replace(' iyz="0"', ""))
    with pytest.raises(UserError, match=r"link 'arm' <inertia iyz=None>: give a finite number \[kg m\^2\]"):
        RigidBodyModel(path)


def test_a_urdf_pinocchio_cannot_build_is_refused_with_its_first_line(tmp_path: Path) -> None:
    path = _write(tmp_path)
    path.write_text(path.read_text().replace('<child link="arm"/>', '<child link="hand"/>'))
    with pytest.raises(UserError) as info:
        RigidBodyModel(path)
    # pinocchio's own first line (urdfdom prints the missing link on stderr)
    assert str(info.value) == (
        f"{path}: not a loadable URDF (The XML stream does not contain a valid URDF model.); check the file"
    )
    assert RigidBodyModel(_write(tmp_path)).urdf == tmp_path / "one.urdf"
