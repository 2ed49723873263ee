"""The URDF arm in Rerun (hil.telemetry.arm_view): a saved .rrd of an arm2 run holds each joint's
Transform3D per frame, and read back, each is the rotation of the recorded joint angle about the URDF's
axis (y) at the URDF's joint origin, computed here from the angle, not by rerun's URDF code."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rerun.chunk import RrdReader

from hil.config.app import load_config, with_overrides
from hil.runtime.outcome import ExitReason
from tests.e2e.conftest import ROOT, virtual_experiment

ORIGINS = {"shoulder": (0.0, 0.0, 0.0), "elbow": (0.0, 0.0, -0.150)}  # hil/data/arm2.urdf


def _transforms(path: Path) -> dict[str, dict[str, np.ndarray]]:
    out: dict[str, dict[str, list]] = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        meta = batch.schema.metadata or {}
        entity = meta.get(b"rerun:entity_path", b"").decode()
        if not entity.startswith("/arm/joints/"):
            continue
        d = out.setdefault(entity.rsplit("/", 1)[1], {"t": [], "quat": [], "xyz": []})
        d["t"] += batch.column("sim_time").cast("int64").to_pylist()
        d["quat"] += [row[0] for row in batch.column("Transform3D:quaternion").to_pylist()]
        d["xyz"] += [row[0] for row in batch.column("Transform3D:translation").to_pylist()]
    return {k: {f: np.array(v) for f, v in d.items()} for k, d in out.items()}


def test_saved_recording_holds_the_arms_joint_transforms(tmp_path: Path) -> None:
    cfg = with_overrides(
        load_config(ROOT / "configs" / "arm2.toml"), experiment={"realtime": False, "hold_s": 0.2}
    )
    rrd = tmp_path / "arm2.rrd"
    result = virtual_experiment(cfg, rerun="save", rerun_target=str(rrd)).execute()
    assert result.reason is ExitReason.COMPLETED
    got = _transforms(rrd)
    assert sorted(got) == ["elbow", "shoulder"]
    t_rows = result.rows[:, result.columns.index("t")]
    for name, origin in ORIGINS.items():
        d = got[name]
        assert len(d["t"]) >= 100  # 50 frames/s over the 2.2 s run
        theta = np.interp(d["t"] * 1e-9, t_rows, result.rows[:, result.columns.index(f"theta.{name}")])
        expected = np.stack(
            [np.zeros_like(theta), np.sin(theta / 2), np.zeros_like(theta), np.cos(theta / 2)], 1
        )
        np.testing.assert_allclose(d["quat"], expected, atol=2e-6)
        np.testing.assert_allclose(d["xyz"], np.tile(origin, (len(theta), 1)), atol=1e-12)
        assert np.ptp(theta) > 0.5  # the joint moved: the transforms are animated, not static
