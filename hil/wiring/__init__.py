"""Config -> port or emulator -> joint group -> controller: the one public way to build a run, used by
`run` (hil.commands.run), `identify` (hil.identify.session), the benchmarks and the tools.

- `build_experiment(cfg, options)`: everything a run needs, wired, nothing started;
- `use_hardware`, `low_latency_advice`, `is_pty` (drivers.latency's): which backend, and the serial port's
  preparation;
- `emulator_bus`, `emulator_port`, `emulator_connect`: the in-process emulator sharing the clock;
- `joint_group`: the driver's joint group on a port (any servo settings) (these four: hil.wiring.group);
- `motor_model`, `driver_motor_model(s)`, `capabilities`, `friction_compensation`, `segments_for`,
  `TBGCache`, `build_controller`, `prepare_law`: the pieces of a run's controller and driver, per joint
  (each joint's own servo model: a bus may mix models).
"""

from drivers.latency import is_pty
from hil.wiring.experiment import (
    Experiment,
    RunOptions,
    TBGCache,
    build_controller,
    build_experiment,
    capabilities,
    driver_motor_model,
    driver_motor_models,
    friction_compensation,
    low_latency_advice,
    motor_model,
    prepare_law,
    run_experiment,
    segments_for,
    use_hardware,
)
from hil.wiring.group import emulator_bus, emulator_connect, emulator_port, joint_group

__all__ = [
    "Experiment",
    "RunOptions",
    "TBGCache",
    "build_controller",
    "build_experiment",
    "capabilities",
    "driver_motor_model",
    "driver_motor_models",
    "emulator_bus",
    "emulator_connect",
    "emulator_port",
    "friction_compensation",
    "is_pty",
    "joint_group",
    "low_latency_advice",
    "motor_model",
    "prepare_law",
    "run_experiment",
    "segments_for",
    "use_hardware",
]
