"""Rigid-body dynamics of a fixed-base serial arm from a URDF, with pinocchio (Featherstone's [22]).

The paper's equations of motion (26) and computed torque (27), Sec. IV.A.2:

    B(q) q'' + 𝒞(q, q') = u,        u = B(q) v + 𝒞(q, q'),

where the paper's 𝒞(q, q') = C(q, q') q' + D(.) q' + g(q) lumps the Coriolis/centrifugal vector, the
damping and the gravity vector. Here the three are kept apart, because the HIL arm needs g(q) on its
own and the URDF models no damping (D = 0):

- ``B(q)``: the joint-space inertia matrix by the Composite Rigid Body algorithm (``pin.crba``; the
  C++ algorithm fills the upper triangle only, so B is rebuilt from that triangle whatever the binding
  returns);
- ``C(q, q')``: the Coriolis/centrifugal vector C(q, q') q', by recursive Newton-Euler with q'' = 0
  minus gravity, RNEA(q, q', 0) - g(q);
- ``g(q)``: the gravity vector (``pin.computeGeneralizedGravity``);
- ``nonlinear(q, q')``: the paper's 𝒞 = C(q, q') q' + g(q) = RNEA(q, q', 0), one pass;
- ``computed_torque(q, q', v)``: (27), u = B(q) v + C(q, q') q' + g(q);
- ``forward_dynamics(q, q', u)``: q'' from (26) by the Articulated Body Algorithm (``pin.aba``), for
  the simulated plant.

Units: SI (rad, rad/s, N m, kg m^2). Gravity is the URDF world's -z at ``gravity`` m/s^2.
One instance owns one ``pinocchio.Data`` workspace: not thread-safe, build one model per thread
(the loop thread, the emulator's plant). Every method returns fresh arrays.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hil.errors import UserError
from hil.files import read_bounded
from hil.models.robots import PA10_URDF

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class JointInfo:
    """What a caller needs to know of the model's joints (order = the q vector's order)."""

    names: tuple[str, ...]
    lower: FloatArray  # position limits from the URDF [rad]
    upper: FloatArray
    velocity_limit: FloatArray  # [rad/s]
    effort_limit: FloatArray  # [N m], as the URDF states it (may be a placeholder, see the file)


_INERTIA = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _numbers(el: ET.Element, attr: str, n: int, where: str) -> list[float]:
    raw = el.get(attr, " ".join(["0"] * n))
    try:
        vals = [float(x) for x in raw.split()]
    except ValueError:
        vals = []
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise UserError(f"{where} {attr}={raw!r}: give {n} finite numbers; fix the URDF")
    return vals


def _check_inertial(inertial: ET.Element, where: str) -> None:
    """Mass finite and > 0; inertia finite and positive semi-definite (a point mass has 0 moments)."""
    mass_el = inertial.find("mass")
    raw = None if mass_el is None else mass_el.get("value")
    try:
        mass = float(raw) if raw is not None else math.nan
    except ValueError:
        mass = math.nan
    if not (math.isfinite(mass) and mass > 0):
        raise UserError(f"{where} <mass value={raw!r}>: give the link's mass in kg, finite and > 0")
    inertia = inertial.find("inertia")
    if inertia is None:
        raise UserError(f"{where}: <inertial> has no <inertia>; give ixx ixy ixz iyy iyz izz [kg m^2]")
    vals = {}
    for key in _INERTIA:
        try:
            vals[key] = float(inertia.get(key, "nan"))
        except ValueError:
            vals[key] = math.nan
        if not math.isfinite(vals[key]):
            raise UserError(f"{where} <inertia {key}={inertia.get(key)!r}>: give a finite number [kg m^2]")
    m = np.array([[vals["ixx"], vals["ixy"], vals["ixz"]], [vals["ixy"], vals["iyy"], vals["iyz"]],
                  [vals["ixz"], vals["iyz"], vals["izz"]]])  # fmt: skip
    moments = np.linalg.eigvalsh(m)
    if moments[0] < -1e-12 * max(1.0, float(np.max(np.abs(moments)))):
        raise UserError(
            f"{where} <inertia>: principal moments {', '.join(f'{x:.4g}' for x in moments)} kg m^2: a "
            "negative moment is no body's (a point mass has 0); fix the URDF"
        )
    origin = inertial.find("origin")
    if origin is not None:
        _numbers(origin, "xyz", 3, f"{where} <inertial><origin>")
        _numbers(origin, "rpy", 3, f"{where} <inertial><origin>")


def check_physical(text: bytes, path: Path) -> None:
    """Every link's mass and inertia, and every length (joint and inertial origins, limits), finite and
    physical: a UserError naming the link or joint and the value, before any torque goes on."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise UserError(f"{path}: not a loadable URDF (XML: {exc}); check the file") from None
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is not None:
            _check_inertial(inertial, f"{path}: link {link.get('name')!r}")
    for joint in root.iter("joint"):
        where = f"{path}: joint {joint.get('name')!r}"
        origin = joint.find("origin")
        if origin is not None:
            _numbers(origin, "xyz", 3, f"{where} <origin>")
            _numbers(origin, "rpy", 3, f"{where} <origin>")
        axis = joint.find("axis")
        if axis is not None and not any(_numbers(axis, "xyz", 3, f"{where} <axis>")):
            raise UserError(f"{where} <axis xyz={axis.get('xyz')!r}>: a zero axis; give a direction")
        limit = joint.find("limit")
        for key in ("lower", "upper", "effort", "velocity") if limit is not None else ():
            if limit is not None and limit.get(key) is not None:
                _numbers(limit, key, 1, f"{where} <limit>")


def _pinocchio():  # type: ignore[no-untyped-def]
    try:
        import pinocchio as pin
    except ImportError:
        raise UserError("rigid-body dynamics need pinocchio: pip install pin") from None
    return pin


class RigidBodyModel:
    """B(q), C(q, q') q', g(q), computed torque (27) and forward dynamics of a fixed-base URDF arm.

    Only single-DoF joints (revolute, continuous treated as revolute, prismatic) are accepted, so that
    nq == nv and q is the vector of joint angles the paper writes. ``frames`` names the frames whose
    world positions `positions` returns, for plots (default: "universe", the world origin, then every
    joint's origin, then the URDF's last frame if it is not a joint's, e.g. a flange).
    """

    def __init__(self, urdf: str | Path, gravity: float = 9.81, frames: tuple[str, ...] | None = None):
        pin = _pinocchio()
        path = Path(urdf)
        text = read_bounded(path, "URDF file", f"pass an existing .urdf (e.g. {PA10_URDF})")
        check_physical(text, path)  # urdfdom skips an unparsable inertial with a message, not an error
        try:
            model = pin.buildModelFromXML(text.decode("utf-8"))
        except (RuntimeError, ValueError, UnicodeDecodeError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise UserError(f"{path}: not a loadable URDF ({first}); check the file") from None
        if model.nq != model.nv or model.nq == 0:
            raise UserError(
                f"{path}: the model has nq = {model.nq}, nv = {model.nv}; only arms of single-DoF joints "
                f"(revolute, prismatic) with at least one joint are supported"
            )
        if not (np.isfinite(gravity) and gravity >= 0):
            raise UserError(f"gravity = {gravity!r}: use a magnitude >= 0 [m/s^2]")
        model.gravity.linear = np.array([0.0, 0.0, -float(gravity)])
        self._pin = pin
        self.model = model
        self.data = model.createData()
        self.urdf = path
        self.n = int(model.nq)
        self.joints = JointInfo(
            names=tuple(model.names[1:]),
            lower=np.array(model.lowerPositionLimit, dtype=float),
            upper=np.array(model.upperPositionLimit, dtype=float),
            velocity_limit=np.array(model.velocityLimit, dtype=float),
            effort_limit=np.array(model.effortLimit, dtype=float),
        )
        self._zero = np.zeros(self.n)
        self._lower = np.tril_indices(self.n, -1)
        self._frame_ids = self._resolve_frames(frames)

    def _resolve_frames(self, frames: tuple[str, ...] | None) -> list[int]:
        model = self.model
        if frames is None:
            names = ["universe", *self.joints.names]
            last = model.frames[len(model.frames) - 1].name
            frames = (*names, last) if last not in names else tuple(names)
        ids = []
        for name in frames:
            if not model.existFrame(name):
                known = ", ".join(f.name for f in model.frames)
                raise UserError(f"{self.urdf}: no frame {name!r}; known frames: {known}")
            ids.append(model.getFrameId(name))
        return ids

    def _q(self, q: ArrayLike, name: str = "q") -> FloatArray:
        a = np.asarray(q, dtype=float)
        if a.shape != (self.n,):
            raise ValueError(f"{name} must have shape ({self.n},), got {a.shape}")
        return a

    def B(self, q: ArrayLike) -> FloatArray:
        """The inertia matrix B(q) of (26) by CRBA, symmetric (n, n)."""
        M = np.array(self._pin.crba(self.model, self.data, self._q(q)))
        M[self._lower] = M.T[self._lower]  # the strict lower triangle from the upper one
        return M

    def g(self, q: ArrayLike) -> FloatArray:
        """The gravity vector g(q) (part of the paper's 𝒞): the torques that hold the arm still at q."""
        return np.array(self._pin.computeGeneralizedGravity(self.model, self.data, self._q(q)))

    def nonlinear(self, q: ArrayLike, qd: ArrayLike) -> FloatArray:
        """The paper's 𝒞(q, q') of (26)-(27) with D = 0: C(q, q') q' + g(q) = RNEA(q, q', q'' = 0)."""
        return np.array(self._pin.rnea(self.model, self.data, self._q(q), self._q(qd, "qd"), self._zero))

    def C(self, q: ArrayLike, qd: ArrayLike) -> FloatArray:
        """The Coriolis/centrifugal vector C(q, q') q' = RNEA(q, q', 0) - g(q) (gravity excluded)."""
        return self.nonlinear(q, qd) - self.g(q)

    def computed_torque(self, q: ArrayLike, qd: ArrayLike, v: ArrayLike) -> FloatArray:
        """(27): u = B(q) v + C(q, q') q' + g(q), with B by CRBA and the rest by RNEA at q'' = 0."""
        return self.B(q) @ self._q(v, "v") + self.nonlinear(q, qd)

    def forward_dynamics(self, q: ArrayLike, qd: ArrayLike, u: ArrayLike) -> FloatArray:
        """q'' solving (26), B(q) q'' + C(q, q') q' + g(q) = u, by ABA."""
        return np.array(self._pin.aba(self.model, self.data, self._q(q), self._q(qd, "qd"), self._q(u, "u")))

    @property
    def frame_names(self) -> tuple[str, ...]:
        return tuple(self.model.frames[i].name for i in self._frame_ids)

    def positions(self, q: ArrayLike) -> FloatArray:
        """World positions (k, 3) [m] of `frame_names` at q: the arm as a polyline, base to tip."""
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, self._q(q))
        return np.array([self.data.oMf[i].translation for i in self._frame_ids])
