"""The torque <-> command relations are exact at every positive supply: no floor under the voltage.

drivers/motor_model.py used to replace a supply below `min_voltage` (6 V on every model but the 5 V ones,
3.7 V there) by that floor: at 5 V an MX-28 or XM430 (a sagged bench supply), or an XL330 sagged to 3.5 V
under load, got the duty of a higher voltage, i.e. less duty than the torque needs, and feasibility and the
torque clamp promised torque the servo cannot make. The independent relation, from the DC-motor equation
V d = R i + k_e omega with tau = k_t i - tau_f:

    d = (R (tau + tau_f) / k_t + k_e omega) / V,

and in current mode the normalized command max(|i| / Current Limit, |R i + k_e omega| / (V d_max)).

Bites: the old `max(voltage, self.min_voltage)` in MotorModel.duty_for_torque fails the MX-28/XM430 rows
at 5 V and below and the XL330 row at 3.5 V; in CurrentCapability, the XL330 at 3.5 V.
"""

from __future__ import annotations

import math

import pytest

from drivers.actuation import CurrentActuation, for_model
from drivers.models import MODELS, model_by_name

VOLTS = (2.0, 3.5, 5.0, 8.0, 12.0)
POINTS = ((0.2, 0.0), (0.3, 1.5), (-0.1, -2.0))  # (tau [N m], omega [rad/s])


def _stall_constants(name: str) -> tuple[float, float, float]:
    """(k_t, k_e, R) from the model's datasheet stall point (the MX-28 keeps its historical [motor] row)."""
    m = model_by_name(name)
    if name == "MX-28(2.0)":
        return 1.79, 2.08, 8.6
    s = m.stall
    return s.torque / s.current, s.voltage / s.no_load_speed, s.voltage / s.current


@pytest.mark.parametrize("name", sorted(m.name for m in MODELS.values()))
def test_duty_is_the_motor_equation_at_any_supply(name: str) -> None:
    k_t, k_e, R = _stall_constants(name)
    motor = model_by_name(name).motor_model()
    for v in VOLTS:
        for tau, w in POINTS:
            d = (R * tau / k_t + k_e * w) / v
            assert motor.duty_for_torque(tau, w, v) == pytest.approx(d, rel=1e-12), (v, tau, w)
            assert motor.torque_for_duty(d, w, v) == pytest.approx(tau, abs=1e-12), (v, tau, w)


def test_no_supply_reaches_nothing_but_the_back_emf() -> None:
    motor = model_by_name("XM430-W350").motor_model()
    k_t, k_e, R = _stall_constants("XM430-W350")
    assert motor.duty_for_torque(0.1, 0.0, 0.0) == math.inf
    assert motor.duty_for_torque(-0.1, 0.0, 0.0) == -math.inf
    assert motor.duty_for_torque(0.0, 0.0, 0.0) == 0.0
    assert motor.torque_for_duty(1.0, 2.0, 0.0) == pytest.approx(-k_t * k_e / R * 2.0)
    cap = CurrentActuation(model_by_name("XM430-W350"), motor, 1.0).capability()
    assert cap.duty_for_torque(0.1, 0.0, 0.0) == math.inf


@pytest.mark.parametrize("volts", [5.0, 3.5])
def test_xl330_current_capability_at_its_own_supply(volts: float) -> None:
    """XL330-M288 (e-manual: 3.7-6.0 V, rated 5 V; Current Limit 1750 x 1 mA; stall 0.52 N m, 1.47 A,
    103 rpm at 5 V): the current-mode command against both bounds, at 5 V and sagged to 3.5 V."""
    model = model_by_name("XL330-M288")
    k_t, k_e, R = 0.52 / 1.47, 5.0 / (103.0 * 2 * math.pi / 60), 5.0 / 1.47
    i_lim = 1750 * 1e-3
    cap = for_model(model, "current", None, 1.0).capability()
    for tau, w in POINTS:
        i = tau / k_t
        u = max(abs(i) / i_lim, abs(R * i + k_e * w) / volts)
        assert abs(cap.duty_for_torque(tau, w, volts)) == pytest.approx(u, rel=1e-12), (tau, w)
    # the capability at rest: the supply bound V / R binds below Current Limit at either supply
    assert cap.torque_for_duty(1.0, 0.0, volts) == pytest.approx(k_t * min(i_lim, volts / R), rel=1e-12)
