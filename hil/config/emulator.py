"""The `[emulator]` TOML table -> `sim_backend.EmulatorConfig`, with errors that name file, key and fix.

The emulator declares its configuration as frozen dataclasses whose field metadata holds the allowed
ranges (plain dicts, `hil.config.schema.rng`'s keys) and whose `__post_init__` raises ValueError on
cross-field
conflicts; reading TOML is hil's job (docs/architecture.md: sim_backend imports nothing from hil). Two
parts do not map one-to-one onto fields and are read here by hand:

- `[emulator.plant]`: the load is either a `pendulum` table (default: the paper's rig) or an `inertia`
  (a table with key `inertia`, or a plain number), never both;
- a cross-field ValueError of the form "key: fix" is reported against that key, e.g. `emulator.ids`.
"""

from __future__ import annotations

import dataclasses
import functools
import typing
from collections.abc import Mapping
from typing import Any

from hil.config.chain import chain_params
from hil.config.schema import from_mapping
from hil.errors import ConfigError
from sim_backend.chain import load_chain_model
from sim_backend.coupled import TwoLinkParams
from sim_backend.faults import FaultConfig
from sim_backend.firmware_models import FirmwareModel, firmware_model
from sim_backend.plant import FrictionParams, InertiaLoad, MotorParams, PendulumLoad, PhysicsParams
from sim_backend.presets import with_preset
from sim_backend.transport import EmulatorConfig

_PLANT_TABLES = ("motor", "friction", "pendulum", "inertia")


@functools.cache
def _scalars(cls: type, skip: tuple[str, ...]) -> type:
    """A frozen dataclass with `cls`'s fields (types, defaults, range metadata) except `skip`, so that
    `from_mapping` validates the plain keys with the emulator's own ranges and messages."""
    hints = typing.get_type_hints(cls)
    specs = []
    for f in dataclasses.fields(cls):
        if f.name in skip or not f.init:
            continue
        kw: dict[str, Any] = {"metadata": f.metadata}
        if f.default is not dataclasses.MISSING:
            kw["default"] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            kw["default_factory"] = f.default_factory
        specs.append((f.name, hints[f.name], dataclasses.field(**kw)))
    return dataclasses.make_dataclass(f"{cls.__name__}Keys", specs, frozen=True)


def _string_choices(cls: type, table: Any, where: str, prefix: str) -> None:
    """hil.config.schema checks `choices` for numbers only; a string with a choice list is checked here, so
    that
    the message names its key (e.g. emulator.faults.late_replies)."""
    if not isinstance(table, Mapping):
        return
    for f in dataclasses.fields(cls):
        choices = f.metadata.get("choices")
        value = table.get(f.name)
        if choices is not None and isinstance(value, str) and value not in choices:
            raise ConfigError(where, prefix + f.name, value, "use one of " + ", ".join(map(repr, choices)))


def _load(d: Mapping[str, Any], where: str, prefix: str) -> PendulumLoad | InertiaLoad:
    if "pendulum" in d and "inertia" in d:
        raise ConfigError(
            where, prefix + "inertia", d["inertia"], "give either a pendulum or an inertia load, not both"
        )
    if "inertia" not in d:
        return from_mapping(PendulumLoad, d.get("pendulum", {}), where, prefix + "pendulum.")
    raw = d["inertia"]
    if isinstance(raw, int | float) and not isinstance(raw, bool):
        return from_mapping(InertiaLoad, {"inertia": raw}, where, prefix)
    return from_mapping(InertiaLoad, raw, where, prefix + "inertia.")


def plant_params(
    d: Mapping[str, Any],
    where: str,
    prefix: str = "emulator.plant.",
    motor_base: MotorParams | None = None,
    backlash: float = 0.0,
) -> PhysicsParams:
    """`[emulator.plant]`: optional `preset` (a published fit, `sim_backend.presets`), subtables `motor`,
    `friction` and `pendulum` or `inertia`, and the scalars of `PhysicsParams` (step, ambient_temperature,
    thermal_resistance, thermal_time_constant).
    `where` names the file, `prefix` the section's dotted path for messages. Unknown keys and bad values
    raise `ConfigError` naming the dotted key. `motor_base`: the servo model's motor, which the keys of
    `motor` override (default: MotorParams', the MX-28's). `backlash`: the servo model's datasheet play,
    the default of `friction.backlash` (a preset's own 0 and the table's key win) where the joint has a
    load side for the play to act on (a load inertia and a rotor; a bare rotor stays rigid)."""
    if not isinstance(d, Mapping):
        raise ConfigError(where, prefix.rstrip(".") or "<root>", d, "expected a table")
    try:
        d = with_preset(d)  # `preset`: a published fit's motor and friction keys under the table's own
    except ValueError as exc:
        raise ConfigError(where, prefix + "preset", d.get("preset"), str(exc).partition(": ")[2]) from None
    keys = _scalars(PhysicsParams, ("motor", "friction", "load"))
    known = (*_PLANT_TABLES, *(f.name for f in dataclasses.fields(keys)))
    unknown = sorted(set(d) - set(known))
    if unknown:
        raise ConfigError(
            where, prefix + unknown[0], d[unknown[0]], f"unknown key; known keys: {', '.join(known)}"
        )
    given = d.get("motor", {})
    if motor_base is not None and isinstance(given, Mapping):
        given = {**dataclasses.asdict(motor_base), **given}
    motor = from_mapping(MotorParams, given, where, prefix + "motor.")
    friction_raw = d.get("friction", {})
    friction = from_mapping(FrictionParams, friction_raw, where, prefix + "friction.")
    load = _load(d, where, prefix)
    base = from_mapping(keys, {k: v for k, v in d.items() if k not in _PLANT_TABLES}, where, prefix)
    try:
        plant = PhysicsParams(motor=motor, friction=friction, load=load, **vars(base))
    except ValueError as exc:
        raise ConfigError(where, prefix.rstrip(".") or "<root>", dict(d), str(exc)) from None
    if backlash > 0.0 and "backlash" not in friction_raw and load.inertia > 0.0 and motor.rotor_inertia > 0.0:
        return _with_play(plant, backlash, where, prefix)
    return plant


def _with_play(plant: PhysicsParams, backlash: float, where: str, prefix: str) -> PhysicsParams:
    """`plant` with the servo model's datasheet backlash; a ConfigError naming `friction.backlash` if only
    the play makes it unfit (the two-inertia model too stiff for the step)."""
    try:
        return dataclasses.replace(plant, friction=dataclasses.replace(plant.friction, backlash=backlash))
    except ValueError as exc:
        raise ConfigError(
            where,
            prefix + "friction.backlash",
            backlash,
            f"the servo's datasheet backlash (the default) does not fit this plant: {exc}; or set "
            f"{prefix}friction.backlash = 0 for a rigid gear train",
        ) from None


def _model(name: Any, where: str, key: str) -> FirmwareModel:
    try:
        return firmware_model(str(name))
    except ValueError as exc:
        raise ConfigError(where, key, name, str(exc).split("; ", 1)[-1]) from None


def _models(rest: dict[str, Any], where: str, prefix: str, n_ids: int) -> tuple[str, tuple[str, ...]]:
    """`model` (one for every ID) and `models` (one per ID, e.g. from the `[[joint]]` tables)."""
    model = _model(rest.pop("model", "MX-28(2.0)"), where, prefix + "model").name
    raw = rest.pop("models", None)
    if raw is None:
        return model, ()
    if not isinstance(raw, list | tuple) or len(raw) != n_ids:
        raise ConfigError(where, prefix + "models", raw, f"give one model name per ID ({n_ids})")
    return model, tuple(_model(m, where, f"{prefix}models[{k}]").name for k, m in enumerate(raw))


def _friction_gives_backlash(plant_raw: Any) -> bool:
    """Whether `[emulator.plant.friction] backlash` is given, by the table or by its preset (whose own 0
    keeps a published fit as published): then it, not the servo models' datasheet play, is each joint's."""
    if not isinstance(plant_raw, Mapping):
        return False
    friction = with_preset(plant_raw).get("friction", {})
    return isinstance(friction, Mapping) and "backlash" in friction


def emulator_config(table: Mapping[str, Any], where: str, prefix: str = "emulator.") -> EmulatorConfig:
    """The `[emulator]` table (ids, protocol, baud, latency_ms, wire_timing, return_delay_us, theta0,
    `model` (every ID; sim_backend.firmware_models) or `models` (one per ID), `[emulator.faults]`,
    `[emulator.firmware]`, `[emulator.plant]` (its `motor` keys override the model's own motor; a single
    joint's `friction.backlash` defaults to the model's datasheet play, `FirmwareModel.backlash`, and so
    does each joint of a chain, as `[emulator.chain] backlash`, one play per joint, unless that key or
    `friction.backlash` is given),
    `[emulator.arm]` (the coupled two-link arm, sim_backend.coupled.TwoLinkParams), `[emulator.chain]`
    (any URDF chain, hil.config.chain); see
    `sim_backend.EmulatorConfig`)."""
    if not isinstance(table, Mapping):
        raise ConfigError(where, prefix.rstrip("."), table, "expected a table [emulator]")
    rest = dict(table)
    plant_raw = rest.pop("plant", None)
    arm_raw = rest.pop("arm", None)
    chain_raw = rest.pop("chain", None)
    ids = rest.get("ids", [1])
    model, models = _models(rest, where, prefix, len(ids) if isinstance(ids, list | tuple) else 1)
    _string_choices(FaultConfig, rest.get("faults"), where, prefix + "faults.")
    skip = ("plant", "arm", "chain", "model", "models", "plants")
    base = from_mapping(_scalars(EmulatorConfig, skip), rest, where, prefix=prefix)

    # The two-link closed form does not model backlash (it refuses it); a URDF chain takes each joint's
    # datasheet play through ChainParams.backlash (below), not through the shared friction table, so that a
    # plant table's load (the single joint's, which a chain does not have) never judges a chain's play.
    coupled = arm_raw is not None or chain_raw is not None

    def plant_for(name: str) -> PhysicsParams:
        fm = firmware_model(name)
        play = 0.0 if coupled else fm.backlash
        return plant_params(
            plant_raw if plant_raw is not None else {}, where, prefix + "plant.", fm.motor, play
        )

    plants = tuple(plant_for(m) for m in models) if len(set(models)) > 1 else ()
    if plants and arm_raw is not None:  # sim_backend.coupled drives both links with one motor
        raise ConfigError(
            where, prefix + "models", list(models), "[emulator.arm] (the two-link closed form) has one motor "
            "for both joints: for servos of different models use [emulator.chain] (urdf = \"arm2\"), "
            "each joint with its own motor",
        )  # fmt: skip
    plant = plant_for(models[0] if models else model)
    arm = None if arm_raw is None else from_mapping(TwoLinkParams, arm_raw, where, prefix + "arm.")
    chain = None if chain_raw is None else chain_params(chain_raw, where, prefix + "chain.")
    if chain is not None and "backlash" not in chain_raw and not _friction_gives_backlash(plant_raw):
        n = len(ids) if isinstance(ids, list | tuple) else 1
        plays = tuple(firmware_model(m).backlash for m in (models or (model,) * n))
        if any(plays) and n == load_chain_model(chain).nq:  # else the IDs' count is the error to report
            chain = dataclasses.replace(chain, backlash=plays)
    try:
        return EmulatorConfig(
            plant=plant, arm=arm, chain=chain, model=model, models=models, plants=plants, **vars(base)
        )
    except ValueError as exc:
        key, _, fix = str(exc).partition(": ")
        raise ConfigError(where, prefix + key, table.get(key), fix or str(exc)) from None
