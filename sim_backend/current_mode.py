"""Current mode of the emulated firmware (Operating Mode 0, models with current sensing).

An ideal inner current loop. Each
physics step (0.1 ms) the bridge gets the duty that makes the winding current equal Goal Current
(clamped to Current Limit), d = (R I* + k_e omega_m) / V, itself clamped to the PWM limit: the current
is exact wherever the supply allows it, and |I| <= (V d_max - k_e |omega_m|) / R beyond. omega_m is the
motor's speed referred to the joint (PhysicsState.motor_speed): with backlash the winding turns with the
gear side, not the output shaft the encoder reads, and a loop that regulates the measured current cancels
the back-EMF of the speed the winding actually has; rigid, omega_m = omega. Ideal, not first
order, because ROBOTIS publishes no current-loop bandwidth and the loop runs far faster than the 1 ms
control period; its 0.1 ms zero-order hold is the only lag. Present Current is the winding current
rounded to the model's unit. Overload (Hardware Error bit 5) in current mode: the demand at or above
`overload_duty` of Current Limit (or the bridge saturated) with the joint stalled for overload_time.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sim_backend.firmware_loop import PWM_FULL
from sim_backend.physics import PhysicsState

if TYPE_CHECKING:
    from sim_backend.servo import EmulatedServo


def register_126(sv: EmulatedServo, s: PhysicsState, load: float) -> int:
    """Address 126: Present Current in the model's unit (the winding current, rounded, firmware
    frame) on models with current sensing; Present Load in 0.1 % on the others."""
    if sv.current_unit:
        amps = 0.0 if sv.bridge_open else sv.cache.sign * s.current
        return max(-32768, min(32767, round(amps / sv.current_unit)))
    return max(-1000, min(1000, round(1000.0 * load)))


def current_loop_pwm(sv: EmulatedServo, s: PhysicsState, limit: float) -> float:
    """Current mode's output (the module docstring): the PWM that drives Goal Current, in 1/885."""
    c = sv.cache
    m = sv.physics.params.motor
    i_goal = max(-c.current_limit, min(c.current_limit, c.goal_current)) * sv.current_unit
    duty = (i_goal * m.resistance + m.k_e * c.sign * s.motor_speed) / max(s.voltage, 1e-3)
    return max(-limit, min(limit, duty * PWM_FULL))
