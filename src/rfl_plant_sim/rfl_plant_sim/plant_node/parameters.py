"""The plant node's ROS parameters: one table, from which the node declares them and the
shipped ``config/plant_params.yaml`` and the parameter descriptors are made
(:mod:`rfl_plant_sim.common.parameters`; docs/conventions.md, Parameters).
"""

from __future__ import annotations

from rfl_plant_sim.common.managed_node import MANAGED_PARAMETER
from rfl_plant_sim.common.node_main import EXECUTOR_PARAMETER, RT_PRIORITY_PARAMETER
from rfl_plant_sim.common.parameters import (
    RUNNING_KEPT_ON,
    RUNNING_TIGHTER,
    RUNNING_TOWARD_ZERO,
    ParameterSpec,
)
from rfl_plant_sim.common.qos import RELIABILITIES
from rfl_plant_sim.common.realtime import DEFAULT_BUSY_WAIT_S, TICK_SOURCES
from rfl_plant_sim.plant.limits import ALPHA_LIMIT_RAD
from rfl_plant_sim.plant.model import DISCRETIZATIONS
from rfl_plant_sim.plant.supervisor import CATCH_UP_PERIOD_FRACTION, MODES, REALTIME

__all__ = ["PARAMETERS", "S_PER_US", "WATCHDOG_RUNNING_MAX_S"]

#: The longest watchdog a change during a run may set, s: the lock-step default; the watchdog
#: can be retuned while a run is active, never switched off (docs/security.md).
WATCHDOG_RUNNING_MAX_S = 1.0
S_PER_US = 1e-6

#: The plant's ROS parameters (docs/conventions.md, Parameters).
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "model_file", "",
        "Plant model YAML (A, B, C, D, dt, discretization; path). \"\" = the shipped paper "
        "model, share/rfl_plant_sim/config/paper_model.yaml (dt = 0.002 s)",
    ),
    ParameterSpec(
        "mode", REALTIME,
        "realtime: the plant steps on wall-clock time and holds the latest command (late "
        "commands are counted, never waited for). lockstep: one sample per command (the first "
        "sent after the sample; more are refused and counted as excess_commands), "
        "/clock published before each sample (deterministic; the recorder then needs "
        "use_sim_time and lockstep: true)",
        choices=MODES,
    ),
    ParameterSpec(
        "rate_hz", 0.0, "Step rate. 0.0 = 1 / model dt (500 Hz for the paper model)",
        unit="Hz", minimum=0.0,
    ),
    ParameterSpec(
        "initial_state", [0.0],
        "x(0), the model's state vector (the model basis, not physical units; C maps it to "
        "deg). Used only when its length equals the model order (4); the default [0.0] means "
        "x(0) = 0",
    ),
    ParameterSpec(
        "profile", "nominal",
        "Plant profile (docs/profiles.md): a shipped name (nominal, realistic, uncertain) or a "
        "profile YAML path. It sets the amplifier limit, deadzone, friction, delays, "
        "quantisation and noise, and factors on the model (nominal = the model file's plant "
        "exactly)",
    ),
    ParameterSpec(
        "profile_seed", -1,
        "Seed of the run's plant (integer): seeds the measurement noise and, for a random "
        "profile, draws the plant from it (an independent stream of the same seed); negative "
        "= a fresh seed each run, logged at start",
    ),
    ParameterSpec(
        "integrator", "",
        "Discretisation of the continuous model. \"\" = the model file's discretization",
        choices=("", *DISCRETIZATIONS),
    ),
    ParameterSpec(
        "duration_s", 0.0,
        "Run length; the plant stops stepping after round(duration_s * rate_hz) samples. "
        "0.0 = unlimited (until the node is stopped)",
        unit="s", minimum=0.0,
    ),
    ParameterSpec(
        "autostart", True,
        "Start by itself as soon as min_subscribers subscribe to /rfl/joint_states and a "
        "controller publishes /rfl/voltage (both modes). false = wait for a message on "
        "/rfl/plant_start. A managed plant (managed: true) starts when activated instead",
    ),
    ParameterSpec(
        "min_subscribers", 1,
        "autostart: subscribers of /rfl/joint_states to wait for (count). hil.launch.py sets 2 "
        "in lockstep (controller, recorder), 3 in realtime (+ reference)",
        minimum=0,
    ),
    ParameterSpec(
        "shutdown_when_done", False,
        "End the node after duration_s (a launch file's shutdown-on-exit then ends the run)",
    ),
    ParameterSpec(
        "watchdog_s", 0.0,
        "Controller-silence watchdog. 0.0 = the mode's default: 0.05 s in realtime (then the "
        "plant applies safe_voltage_v until commands return), 1 s in lockstep (then the plant "
        "ends the run with an error: it cannot step without commands). Negative = off",
        unit="s", read_only=False, while_running=RUNNING_KEPT_ON,
        running_max=WATCHDOG_RUNNING_MAX_S,
    ),
    ParameterSpec(
        "safe_voltage_v", 0.0,
        "Voltage applied by the watchdog, before the first command, after the alpha limit and "
        "on deactivate; within +-saturation_v of the profile",
        unit="V", read_only=False, while_running=RUNNING_TOWARD_ZERO,
    ),
    ParameterSpec(
        "alpha_limit_rad", ALPHA_LIMIT_RAD,
        "Stop the run safely when |alpha| exceeds this (0.15 rad = 8.6 deg, paper eq. 17). "
        "0.0 = off",
        unit="rad", minimum=0.0, read_only=False, while_running=RUNNING_TIGHTER,
    ),
    ParameterSpec(
        "tick_source", TICK_SOURCES[0],
        "Real-time tick: loop (absolute time.perf_counter deadlines, driven by the node's main "
        "or rfl hil) | timer (an rclpy wall timer, drifts and jitters more: measured; "
        "docs/realtime.md)",
        choices=TICK_SOURCES,
    ),
    EXECUTOR_PARAMETER,
    ParameterSpec(
        "reliability", RELIABILITIES[0],
        "Reliability of /rfl/joint_states and /rfl/voltage in real time (every subscriber must "
        "then be best_effort or reliable-compatible). Lock-step: reliable",
        choices=RELIABILITIES,
    ),
    RT_PRIORITY_PARAMETER,
    ParameterSpec(
        "busy_wait_us", round(DEFAULT_BUSY_WAIT_S / S_PER_US, 3),
        "Busy wait before each deadline (covers the executor's wake-up latency)",
        unit="us", minimum=0.0,
    ),
    ParameterSpec(
        "catch_up_period_fraction", CATCH_UP_PERIOD_FRACTION,
        "Catching up after a stall, ticks come at least this fraction of a period apart "
        "(0 = back to back; 0.9 spreads a 30 ms stall over 140 periods 10 % short)",
        minimum=0.0, maximum=1.0,
    ),
    ParameterSpec(
        "stats_period_s", 1.0,
        "Period of the JSON loop statistics on /rfl/loop_stats and of /diagnostics (0 = only "
        "the final ones)",
        unit="s", minimum=0.0,
    ),
    MANAGED_PARAMETER,
)

