"""The packaged robots: one table, name -> URDF file under hil/data/, read by both arm configs (the
offline `simulate` arm, hil.config.arm, and the run's `[arm]`, hil.controllers.arm).

- "pa10": the Mitsubishi PA-10 of the paper's Sec. IV.A.2 (Fig. 2);
- "arm2": the two-link arm of two MX-28s that `tbg-hil run` drives (configs/arm2.toml);
- "omx": the OpenMANIPULATOR-X, joints 1-4 (configs/omx.toml; hil/data/omx.urdf cites its source).
"""

from __future__ import annotations

from pathlib import Path

DATA = Path(__file__).resolve().parent.parent / "data"
PA10_URDF = DATA / "pa10.urdf"
ARM2_URDF = DATA / "arm2.urdf"
OMX_URDF = DATA / "omx.urdf"
ROBOTS: dict[str, Path] = {"pa10": PA10_URDF, "arm2": ARM2_URDF, "omx": OMX_URDF}


def urdf_path(urdf: str, config_dir: Path) -> Path:
    """A packaged robot's URDF by name, else `urdf` as a path (relative to the config's directory)."""
    path = ROBOTS.get(urdf) or Path(urdf)
    return path if path.is_absolute() else config_dir / path
