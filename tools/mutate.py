"""Mutation testing, one module at a time, each against its own fast test selection (issue 17).

    python tools/mutate.py MODULE [MODULE ...]     # e.g. motor_model run_summary
    python tools/mutate.py all                     # every module below but NOT_IN_ALL, one after the other
    python tools/mutate.py --list

Runs mutmut 3 (`pip install mutmut`) with the [tool.mutmut] section of pyproject.toml, overriding per
module which file is mutated, which tests run against it and where the mutants live (mutants/<MODULE>,
so results of different modules never mix and a rerun only redoes what changed). Afterwards
`cd`-free inspection: `python tools/mutate.py --results MODULE` lists survivors, and
`python tools/mutate.py --show MODULE MUTANT` prints one diff.

The selection is the tests that check the module against an independent computation (e-manual bytes,
a separately written formula), not every test that happens to import it: that keeps a full run under
30 minutes on two cores (measured: 8 min 51 s for 14 modules, 4622 mutants). docs/testing.md records the
scores.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# module -> (the file mutated, the tests run against its mutants)
MODULES: dict[str, tuple[str, list[str]]] = {
    "motor_model": (
        "drivers/motor_model.py",
        ["tests/drivers/test_units.py", "tests/hil/test_friction_compensation.py"],
    ),
    "run_summary": ("hil/runtime/settling.py", ["tests/hil/test_run_summary.py"]),
    "runtime_summary": ("hil/runtime/summary.py", ["tests/hil/test_runtime_summary.py"]),
    "safe_stop": (
        "drivers/safe_stop.py",
        [
            "tests/drivers/test_safe_stop_steps.py",
            "tests/drivers/test_safe_stop_faults.py",
            "tests/drivers/test_emulated.py",
        ],
    ),
    "servo": (
        "drivers/servo.py",
        [
            "tests/drivers/test_emulated.py",
            "tests/drivers/test_write_duty.py",
            "tests/drivers/test_measured_supply.py",
            "tests/drivers/test_servo_lifecycle.py",
            "tests/drivers/test_servo_cycle.py",
            "tests/drivers/test_servo_commands.py",
            "tests/drivers/test_servo_p1.py",
        ],
    ),
    "freshness": (
        "drivers/freshness.py",
        ["tests/drivers/test_freshness.py", "tests/drivers/test_freshness_watchdog.py"],
    ),
    "dynamixel": (
        "drivers/dynamixel.py",
        [
            "tests/drivers/test_bus_replies.py",
            "tests/drivers/test_bus_framing.py",
            "tests/drivers/test_bus_ops.py",
            "tests/drivers/test_reply_id.py",
        ],
    ),
    "safety": (
        "hil/controllers/feasibility.py",
        ["tests/hil/test_loop_safety.py", "tests/hil/test_safety.py"],
    ),
    "supervisor": ("hil/runtime/supervisor.py", ["tests/hil/test_supervisor.py"]),
    "tbg": ("hil/laws/tbg.py", ["tests/hil/test_tbg.py"]),
    "control": (
        "hil/laws/control.py",
        [
            "tests/hil/test_control_equations.py",
            "tests/hil/test_control.py::test_gains_from_poles",
            "tests/hil/test_control.py::test_gains_from_poles_are_the_characteristic_polynomial",
            "tests/hil/test_control.py::test_non_hurwitz_gains_are_refused_with_the_fix",
            "tests/hil/test_control.py::test_super_twisting_gains_must_both_be_positive",
            "tests/hil/test_control.py::test_super_twisting_needs_n_minus_1_surface_gains",
            "tests/hil/test_control.py::test_sampling_shifts_and_bad_values",
            "tests/hil/test_control.py::test_one_step_accepts_single_and_batch_shapes",
        ],
    ),
    "laws": ("hil/laws/registry.py", ["tests/hil/test_laws_registry.py"]),
    "polyakov_law": ("hil/laws/polyakov_law.py", ["tests/hil/test_laws_registry.py"]),
    "protocol": (
        "sim_backend/protocol.py",
        ["tests/sim_backend/test_protocol.py", "tests/sim_backend/test_protocol_framing.py"],
    ),
    # issue 28: the emulator's physics, the controllers, the rigid-body model and the loop
    "physics": (
        "sim_backend/physics.py",
        [
            "tests/sim_backend/test_physics.py",
            "tests/sim_backend/test_physics_timing.py",
            "tests/sim_backend/test_backlash_contact.py",
            "tests/sim_backend/test_physics_equations.py",
            "tests/sim_backend/test_physics_steps.py",
        ],
    ),
    "stepper": (
        "sim_backend/stepper.py",
        [
            "tests/sim_backend/test_backlash_contact.py",
            "tests/sim_backend/test_bite_stepper.py",
            "tests/sim_backend/test_bite_stepper_rk4.py",  # round 5: one RK4 step against scipy's DOP853
            "tests/sim_backend/test_physics.py",
            "tests/sim_backend/test_physics_friction.py",
            # under mutmut's trampoline these ran 1-70 s each (10 s of emulated hold at a fine step, the
            # bam comparison's long drives, the fine-step reference) and every surviving contact and slide
            # mutant ran them all; test_bite_stepper.py's closed forms, the breakaway, steady-speed and
            # coulomb/stribeck drive cases check the same step (physics' selection keeps test_physics.py)
            "--deselect",
            "tests/sim_backend/test_physics.py::test_backlash_pendulum_matches_a_fine_step_reference",
            "--deselect",
            "tests/sim_backend/test_physics.py::test_one_call_and_many_uneven_calls_give_the_same_state",
            "--deselect",
            "tests/sim_backend/test_physics_friction.py::test_hold_against_gravity_on_the_bench_pendulum_matches_the_source_to_one_tick",
            "--deselect",
            "tests/sim_backend/test_physics_friction.py::test_with_backlash_a_joint_held_by_the_gear_friction_stays_within_a_tick_for_10_s",
            "--deselect",
            "tests/sim_backend/test_physics_friction.py::test_a_joint_at_rest_under_a_torque_below_the_budget_does_not_move_one_tick_in_10_s",
            "--deselect",
            "tests/sim_backend/test_physics_friction.py::test_each_term_drives_and_back_drives_like_bams_integration[quadratic]",
            "--deselect",
            "tests/sim_backend/test_physics_friction.py::test_each_term_drives_and_back_drives_like_bams_integration[directional]",
            "--deselect",
            "tests/sim_backend/test_physics_friction.py::test_each_term_drives_and_back_drives_like_bams_integration[load-dependent]",
        ],
    ),
    "coupled": (
        "sim_backend/coupled.py",
        [
            "tests/sim_backend/test_coupled_back_emf.py",
            "tests/sim_backend/test_coupled_joints.py",
            "tests/hil/test_coupled_arm.py",
            "tests/sim_backend/test_physics_timing.py",
        ],
    ),
    "schedule": ("hil/controllers/schedule.py", ["tests/hil/test_schedule_and_turns.py"]),
    "pendulum_ctrl": (
        "hil/controllers/pendulum.py",
        [
            "tests/hil/test_schedule_and_turns.py",
            "tests/hil/test_feasibility_own_supply.py",
            "tests/hil/test_pendulum.py",
            "tests/hil/test_pendulum_controller.py",
        ],
    ),
    "arm": (
        "hil/controllers/arm.py",
        [
            "tests/hil/test_arm_computed_torque.py",
            "tests/hil/test_arm_feasibility.py",
            "tests/hil/test_feasibility_own_supply.py",
            "tests/hil/test_arm_controller.py",
        ],
    ),
    "rigid_body": (
        "hil/models/rigid_body.py",
        [
            "tests/hil/test_rigid_body.py",
            "tests/hil/test_rigid_body_checks.py",
            "tests/hil/test_arm_computed_torque.py",
            "tests/hil/test_coupled_arm.py::test_closed_form_matches_pinocchio_at_random_states",
        ],
    ),
    "loop": ("hil/runtime/loop.py", ["tests/hil/test_loop_feedback.py", "tests/hil/test_bite_loop.py"]),
    "emu_servo": (
        "sim_backend/servo.py",
        [
            "tests/sim_backend/test_sdk_protocol2.py",
            "tests/sim_backend/test_sdk_protocol1.py",
            "tests/sim_backend/test_servo_boundaries.py",
            "tests/sim_backend/test_emanual_round2.py",
            # round 5: the control modes' duty and the register writes' effects, lock step through the SDK
            # (not test_supply.py nor the velocity loop's unwinding: 1-3 s each under the trampoline, for
            # every surviving _apply / _duty mutant; firmware_loop's and the supply's properties)
            "tests/sim_backend/test_bite_emu_servo.py",
            "tests/sim_backend/test_models_firmware.py",
            "tests/sim_backend/test_loops_and_alarms_sdk.py::test_p2_mode_switch_starts_the_velocity_loop_afresh",
            "tests/sim_backend/test_loops_and_alarms_sdk.py::test_p1_error_bits_report_the_condition_whatever_alarm_shutdown_says",
            "tests/sim_backend/test_loops_and_alarms_sdk.py::test_p1_condition_bit_clears_with_the_condition_when_not_shut_down",
            "tests/sim_backend/test_loops_and_alarms_sdk.py::test_p2_only_conditions_named_in_shutdown_latch_alert_and_hardware_error",
            # 3 s of emulated wheel mode per run; test_p1_move_at_moving_speed_88 checks the same speed unit
            "--deselect",
            "tests/sim_backend/test_emanual_round2.py::test_p1_hold_then_wheel_runs_at_the_commanded_speed",
        ],
    ),
    "faults": (
        "sim_backend/faults.py",
        [
            "tests/sim_backend/test_fault_ranges.py",
            "tests/sim_backend/test_faults.py",
            "tests/sim_backend/test_host_faults.py",
        ],
    ),
    "pacing": (
        "hil/runtime/pacing.py",
        ["tests/hil/test_loop_pacing.py", "tests/hil/test_pacing_stats.py", "tests/hil/test_bite_pacing.py"],
    ),
    "signals": (
        "hil/runtime/signals.py",
        ["tests/hil/test_signal_guard.py", "tests/hil/test_signal_requests.py"],
    ),
    # round 5: the plant's parameters, identify, the run's lifecycle and setup's checks
    "plant": (
        "sim_backend/plant.py",
        [
            # the parameter checks (file, key, value) and the derived quantities the equations use
            "tests/hil/test_emulator_config.py",
            "tests/sim_backend/test_physics_equations.py",
            "tests/sim_backend/test_physics_steps.py",
            "tests/sim_backend/test_bite_plant.py",  # each refusal's boundary and message, the RK4 bound
        ],
    ),
    "identify_fit": (
        # round 6: simulate against DOP853 interval by interval, the windows, the parameter mapping on a
        # 0.7 s noise-free record, stiction by hand (not test_identify_fit.py's 14 s quantized refit)
        "hil/identify/fit.py",
        [
            "tests/hil/test_bite_identify_fit.py",
            "tests/hil/test_identify_velocity.py",
            # 4-6 s each, for every one of fit_model's 217 mutants: the few-free fits (0.2-0.7 s) check
            # the same mapping, residuals and windows
            "--deselect",
            "tests/hil/test_bite_identify_fit.py::test_noise_free_records_give_back_the_plant_with_the_anchor_held",
            # two of the four few-free fits: b alone and the anchor swapped (mgl, a free) check the mapping
            "--deselect",
            "tests/hil/test_bite_identify_fit.py::test_the_free_parameters_are_fitted_and_the_fixed_ones_kept[free1]",
            "--deselect",
            "tests/hil/test_bite_identify_fit.py::test_the_free_parameters_are_fitted_and_the_fixed_ones_kept[free2]",
        ],
    ),
    "identify_experiments": (
        # round 6: the Rig's rows and each sequence's duty / time profile and stop angles against the spec,
        # on the emulator in virtual time (the long legs cut short by a recorder, their stop kept)
        "hil/identify/experiments.py",
        ["tests/hil/test_bite_identify_experiments.py"],
    ),
    "run": (
        # round 6: the built run's pieces (recording size, supply sag, stall note, driver's guess, exit
        # codes, a recording failed at the flush) and one 50 ms virtual-time run (not whole moves); the
        # stops that end badly (no first read, unconfirmed, missed target, failing sink and summary)
        "hil/runtime/run.py",
        ["tests/hil/test_bite_run.py", "tests/hil/test_bite_run_stops.py"],
    ),
    "setup": (
        # hil/commands/hardware.py: setup (cmd_setup, _locate_for_setup, restore_replies, _verify,
        # read_block, _factory_frame), scan's table, the argument checks. Round 6: in process through the
        # emulator's SDK port (lock step, ~0.1 s a setup), not the CLI on a pty (test_pty_cli.py and
        # test_first_hour_round2.py keep those, in real time); the parser hil.cli builds, option by option
        "hil/commands/hardware.py",
        [
            "tests/drivers/test_bite_setup.py",
            "tests/drivers/test_bite_setup_parser.py",
            "tests/drivers/test_bite_scan_command.py",
        ],
    ),
    # the bench tools: scan and doctor's checks
    "scan": (
        "drivers/scan.py",
        [
            "tests/drivers/test_scan.py",
            "tests/drivers/test_scan_rates.py",
            "tests/drivers/test_scan_helpers.py",
            "tests/drivers/test_bite_scan.py",
            # a pty served in real time (3 s a run, wall clock): every parse and sweep mutant ran it; the
            # lock-step test_two_servos_with_one_id_are_reported_not_dropped checks the same conflict
            "--deselect",
            "tests/drivers/test_scan.py::test_cli_warns_of_an_id_conflict_on_a_pty",
        ],
    ),
    "doctor": (
        "hil/commands/doctor.py",
        [
            # lock step only: the two CLI tests on a pty of each file failed mutmut's clean run under load 15
            "tests/drivers/test_doctor_lines.py::test_every_shipped_model_is_covered",
            "tests/drivers/test_doctor_lines.py::test_each_doctor_line_shows_the_register_it_names",
            "tests/drivers/test_doctor_verdicts.py::test_a_configured_servo_at_1_mbps_is_all_ok",
            "tests/drivers/test_doctor_verdicts.py::test_below_1_mbps_the_fix_is_setup_at_3_mbps",
            "tests/drivers/test_doctor_verdicts.py::test_return_delay_must_be_zero",
            "tests/drivers/test_doctor_verdicts.py::test_status_return_level_1_or_2_answers_reads",
            "tests/drivers/test_doctor_verdicts.py::test_the_operating_mode_note_names_what_configuring_sets",
            "tests/drivers/test_doctor_verdicts.py::test_a_pwm_limit_of_zero_blocks_all_torque",
            "tests/drivers/test_doctor_verdicts.py::test_a_tripped_watchdog_needs_configuring",
            "tests/drivers/test_doctor_verdicts.py::test_a_homing_offset_or_the_reverse_bit_is_a_fix_by_setup",
            "tests/drivers/test_doctor_verdicts.py::test_the_supply_must_be_inside_the_limits_and_the_rated_range",
            "tests/drivers/test_doctor_verdicts.py::test_the_supply_is_judged_by_the_models_own_rated_range",
            "tests/drivers/test_doctor_verdicts.py::test_the_temperature_must_be_10_degc_under_its_limit",
            "tests/drivers/test_doctor_verdicts.py::test_a_latched_hardware_error_is_named_with_the_reboot_fix",
            "tests/drivers/test_doctor_verdicts.py::test_a_model_this_tool_does_not_drive_is_one_fix_naming_the_models",
            "tests/drivers/test_first_hour_round2.py::test_doctor_reads_true_values_when_replies_come_late",
            "tests/drivers/test_first_hour_round2.py::test_doctor_reads_its_registers_in_one_block",
            # the CLI (cmd_doctor, _latency_check, register) on a pty, default tier: exit codes, FIX lines
            "tests/drivers/test_first_hour_round2.py::test_doctor_and_setup_refuse_two_servos_on_one_id",
            "tests/drivers/test_first_hour_round2.py::test_homing_offset_and_reverse_mode_are_reported_by_doctor_and_reset_by_setup",
            # round 5: the latency line's branches and the printed layout, lock step
            "tests/drivers/test_bite_doctor.py",
        ],
    ),
}


# Entries below 90 % detected (docs/testing.md, Round 6) are run by name, not by `all`, until their selections
# kill enough. run (90.2 %) and setup (90.1 %) reached it at 04:57 and 05:00 (docs/mutation/run.md, setup.md).
NOT_IN_ALL: tuple[str, ...] = ()


def _configure(name: str) -> None:
    """Set mutmut's configuration for one module (mutmut reads pyproject.toml; we narrow it)."""
    from mutmut import configuration

    path, tests = MODULES[name]
    cfg = configuration._load_config()
    cfg.only_mutate = [path]
    cfg.pytest_add_cli_args_test_selection = list(tests)
    cfg.mutants_dir = Path("mutants") / name
    configuration._config = cfg


def _mutmut(args: list[str]) -> None:
    from mutmut.__main__ import cli

    try:
        cli.main(args=args, prog_name="mutmut", standalone_mode=False)
    except SystemExit as e:
        if e.code not in (0, None):
            raise


def _score(name: str) -> str:
    """killed / total from `mutmut results --all true` of one module (a fresh process: mutmut's state)."""
    out = subprocess.run(
        [sys.executable, __file__, "--results-all", name], capture_output=True, text=True, check=False
    ).stdout
    statuses = [line.rsplit(": ", 1)[1] for line in out.splitlines() if "__mutmut_" in line]
    if not statuses:
        return "not run"
    counts = {k: statuses.count(k) for k in sorted(set(statuses))}
    killed = counts.get("killed", 0)
    return f"{killed}/{len(statuses)} killed ({100 * killed / len(statuses):.0f} %) {counts}"


def main(argv: list[str]) -> int:
    os.chdir(ROOT)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0
    if argv[0] == "--list":
        for name, (path, tests) in MODULES.items():
            print(f"{name:16s} {path:28s} {' '.join(tests)}")
        return 0
    if argv[0] in ("--results", "--results-all"):
        _configure(argv[1])
        _mutmut(["results", "--all", "true"] if argv[0] == "--results-all" else ["results"])
        return 0
    if argv[0] == "--score":
        for name in argv[1:] or list(MODULES):
            print(f"{name:16s} {_score(name)}")
        return 0
    if argv[0] == "--show":
        _configure(argv[1])
        _mutmut(["show", argv[2]])
        return 0
    names = [n for n in MODULES if n not in NOT_IN_ALL] if argv == ["all"] else argv
    unknown = [n for n in names if n not in MODULES]
    if unknown:
        print(f"unknown module {unknown[0]!r}; one of: {', '.join(MODULES)}", file=sys.stderr)
        return 2
    if len(names) > 1:  # mutmut keeps per-run state in module globals: one process per module
        t0 = time.monotonic()
        for name in names:
            subprocess.run([sys.executable, __file__, name], check=False)
        print(f"== {len(names)} modules: {time.monotonic() - t0:.0f} s wall", flush=True)
        return 0
    name = names[0]
    _configure(name)
    t0 = time.monotonic()
    _mutmut(["run", "--max-children", os.environ.get("MUTATE_JOBS", "2")])
    print(f"== {name}: {time.monotonic() - t0:.0f} s wall", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
