"""The friction model's rows of the identify fragment ([motor] friction_* beyond Coulomb-viscous, the keys of
hil.models.gear_friction.RICH_KEYS) from hil.identify.friction_fit's choice.

The fragment always names the whole friction model, so that `run --params` never mixes it with richer terms
left in the config: the richer model's estimates with 95 % intervals when the held-out data support it,
else every richer term written as 0 (the Coulomb-viscous model) with the verdict as its source. The richer
terms were fitted on the main fit's rigid body (hil.identify.friction_fit), which the fragment carries
whichever model is chosen; their intervals are given that rigid body.
"""

from __future__ import annotations

from hil.identify.friction_fit import ALPHAS, RICH, FrictionChoice

__all__ = ["friction_rows"]

Row = tuple[str, float, float, str, str]  # key, value, standard deviation, unit, source (report.Estimate)

UNITS = {"stribeck": "N m", "stribeck_velocity": "rad/s"}


def friction_rows(choice: FrictionChoice) -> list[Row]:
    """The [motor] rows of the chosen friction model (module docstring); hil.identify.report makes them
    Estimates (the 95 % half-width from the standard deviation)."""
    out = []
    rich = choice.chosen == "stribeck-load"
    held = (
        f"held out: {choice.held_out_rich * 1e3:.3f} vs {choice.held_out_cv * 1e3:.3f} mrad Coulomb-viscous"
    )
    for name in RICH:
        unit = UNITS.get(name, "1")
        if rich:
            fit = choice.rich
            source = "torque" if name == "stribeck" else "ratio"
            note = f"fit (Stribeck + load model on the main fit's rigid body; {held})" + (
                "; scales with the assumed k_t/R" if source == "torque" else ""
            )
            value = fit.params[name]
            if name != "stribeck_velocity" and value < 1e-6:  # at its bound: absent, not estimated
                note = f"constrained: 0, the term is absent (Stribeck + load model; {held})"
            out.append((f"motor.friction_{name}", value, fit.sd(name), unit, note))
        else:
            value = 1.0 if name == "stribeck_velocity" else 0.0
            out.append((f"motor.friction_{name}", value, 0.0, unit, f"fixed: Coulomb-viscous ({held})"))
    alpha = choice.rich.params["stribeck_exponent"] if rich else 1.0
    tried = " or ".join(f"{a:g}" for a in ALPHAS)
    note = (
        f"chosen: alpha {tried}, the held-out data's best ({held})"
        if rich
        else f"fixed: Coulomb-viscous ({held})"
    )
    out.append(("motor.friction_stribeck_exponent", alpha, 0.0, "1", note))
    return out
