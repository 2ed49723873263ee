"""A URDF arm in Rerun's 3D view, animated from the run's joint angles (beside the per-joint plots).

rerun-sdk 0.41's URDF support (facts/rerun.md): `rerun.urdf.UrdfTree.from_file_path` reads the tree,
`log_urdf_to_recording` logs its geometry and static transforms once, and each moving joint's
`UrdfJoint.compute_transform_columns(q)` gives the columnar `Transform3D` (parent and child frame named) that
`send_columns` sends per batch, off the loop thread (hil.telemetry.rerun_sink's sender). Angles: the
recorded servo angle `theta.<joint>` minus the joint's `[arm] mount` (the URDF's q), at `frame_rate`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr

from hil.telemetry.blueprint import TIMELINE  # the plots' timeline: the arm moves with them

ARM_ROOT = "arm"


class ArmView:
    """The arm's statics and per-batch joint transforms for one recording stream."""

    def __init__(
        self,
        urdf: Path | str,
        joint_names: Sequence[str],
        mount: Sequence[float],
        columns: Sequence[str],
        frame_rate: float = 50.0,
    ) -> None:
        from rerun.urdf import UrdfTree

        self.urdf = Path(urdf)
        self.tree = UrdfTree.from_file_path(str(self.urdf), entity_path_prefix=ARM_ROOT)
        by_name = {j.name: j for j in self.tree.joints()}
        missing = [n for n in joint_names if n not in by_name]
        if missing:
            raise ValueError(f"{self.urdf.name} has no joint {missing[0]!r} (joints: {sorted(by_name)})")
        self.joints = [by_name[n] for n in joint_names]
        self.mount = np.asarray(mount, dtype=float)
        self._idx = np.array([list(columns).index(f"theta.{n}") for n in joint_names])
        self.frame_rate = float(frame_rate)
        self._last_frame = -(2**62)

    @staticmethod
    def entity(joint_name: str) -> str:
        return f"{ARM_ROOT}/joints/{joint_name}"

    def log_statics(self, rec: rr.RecordingStream) -> None:
        self.tree.log_urdf_to_recording(rec)

    def send(self, rec: rr.RecordingStream, t: np.ndarray, rows: np.ndarray) -> None:
        """The joints' transforms at the first cycle of each frame in `rows` (times `t` [s])."""
        frame = np.floor(t * self.frame_rate + 1e-6).astype(np.int64)
        first = np.empty(len(frame), dtype=bool)
        first[0] = frame[0] != self._last_frame
        first[1:] = frame[1:] != frame[:-1]
        self._last_frame = int(frame[-1])
        if not first.any():
            return
        q = rows[first][:, self._idx] - self.mount
        index = [rr.TimeColumn(TIMELINE, duration=t[first])]
        for k, joint in enumerate(self.joints):
            columns = joint.compute_transform_columns(q[:, k].tolist(), clamp=False)
            rec.send_columns(self.entity(joint.name), indexes=index, columns=columns)
