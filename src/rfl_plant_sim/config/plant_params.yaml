# Parameters of plant_node (rfl_plant_sim): the simulated Quanser rotary flexible link.
# Every value below is the node's own default, so loading this file changes nothing.
# Use:  ros2 run rfl_plant_sim plant_node --ros-args --params-file plant_params.yaml
#   or  ros2 launch rfl_plant_sim plant.launch.py params_file:=plant_params.yaml
# Generated from the nodes' PARAMETERS tables (docs/conventions.md, Parameters): edit the
# tables, then run `python tests/test_param_files.py --write` in the source tree.

rfl_plant:
  ros__parameters:
    # Plant model YAML (A, B, C, D, dt, discretization; path). "" = the shipped paper model,
    # share/rfl_plant_sim/config/paper_model.yaml (dt = 0.002 s).
    model_file: ''
    # realtime: the plant steps on wall-clock time and holds the latest command (late commands
    # are counted, never waited for). lockstep: one sample per command (the first sent after the
    # sample; more are refused and counted as excess_commands), /clock published before each
    # sample (deterministic; the recorder then needs use_sim_time and lockstep: true). One of:
    # 'realtime', 'lockstep'.
    mode: realtime
    # Step rate. 0.0 = 1 / model dt (500 Hz for the paper model). Unit: Hz. Range: [0, inf].
    rate_hz: 0.0
    # x(0), the model's state vector (the model basis, not physical units; C maps it to deg).
    # Used only when its length equals the model order (4); the default [0.0] means x(0) = 0.
    initial_state: [0.0]
    # Plant profile (docs/profiles.md): a shipped name (nominal, realistic, uncertain) or a
    # profile YAML path. It sets the amplifier limit, deadzone, friction, delays, quantisation
    # and noise, and factors on the model (nominal = the model file's plant exactly).
    profile: nominal
    # Seed of the run's plant (integer): seeds the measurement noise and, for a random profile,
    # draws the plant from it (an independent stream of the same seed); negative = a fresh seed
    # each run, logged at start.
    profile_seed: -1
    # Discretisation of the continuous model. "" = the model file's discretization. One of: '',
    # 'euler', 'zoh'.
    integrator: ''
    # Run length; the plant stops stepping after round(duration_s * rate_hz) samples. 0.0 =
    # unlimited (until the node is stopped). Unit: s. Range: [0, inf].
    duration_s: 0.0
    # Start by itself as soon as min_subscribers subscribe to /rfl/joint_states and a controller
    # publishes /rfl/voltage (both modes). false = wait for a message on /rfl/plant_start. A
    # managed plant (managed: true) starts when activated instead.
    autostart: true
    # autostart: subscribers of /rfl/joint_states to wait for (count). hil.launch.py sets 2 in
    # lockstep (controller, recorder), 3 in realtime (+ reference). Range: [0, inf].
    min_subscribers: 1
    # End the node after duration_s (a launch file's shutdown-on-exit then ends the run).
    shutdown_when_done: false
    # Controller-silence watchdog. 0.0 = the mode's default: 0.05 s in realtime (then the plant
    # applies safe_voltage_v until commands return), 1 s in lockstep (then the plant ends the
    # run with an error: it cannot step without commands). Negative = off. Unit: s. Applies at
    # run time (ros2 param set). While a run is active it may be retuned but stays on, at most 1
    # s (or the value in force, if longer; switching it off is refused).
    watchdog_s: 0.0
    # Voltage applied by the watchdog, before the first command, after the alpha limit and on
    # deactivate; within +-saturation_v of the profile. Unit: V. Applies at run time (ros2 param
    # set). While a run is active it may only move toward 0 V (|new| <= |in force|).
    safe_voltage_v: 0.0
    # Stop the run safely when |alpha| exceeds this (0.15 rad = 8.6 deg, paper eq. 17). 0.0 =
    # off. Unit: rad. Range: [0, inf]. Applies at run time (ros2 param set). While a run is
    # active it may only be tightened (a limit at or below the one in force; switching it off is
    # refused).
    alpha_limit_rad: 0.15
    # Real-time tick: loop (absolute time.perf_counter deadlines, driven by the node's main or
    # rfl hil) | timer (an rclpy wall timer, drifts and jitters more: measured;
    # docs/realtime.md). One of: 'loop', 'timer'.
    tick_source: loop
    # Executor of the node's process: events (rclpy EventsExecutor, faster) | single. One of:
    # 'events', 'single'.
    executor: events
    # Reliability of /rfl/joint_states and /rfl/voltage in real time (every subscriber must then
    # be best_effort or reliable-compatible). Lock-step: reliable. One of: 'reliable',
    # 'best_effort'.
    reliability: reliable
    # SCHED_FIFO priority for the process (1..99); 0 = off. Falls back with one log line. Range:
    # [0, 99].
    rt_priority: 0
    # Busy wait before each deadline (covers the executor's wake-up latency). Unit: us. Range:
    # [0, inf].
    busy_wait_us: 300.0
    # Catching up after a stall, ticks come at least this fraction of a period apart (0 = back
    # to back; 0.9 spreads a 30 ms stall over 140 periods 10 % short). Range: [0, 1].
    catch_up_period_fraction: 0.9
    # Period of the JSON loop statistics on /rfl/loop_stats and of /diagnostics (0 = only the
    # final ones). Unit: s. Range: [0, inf].
    stats_period_s: 1.0
    # Lifecycle: false = configure and activate by itself at start (ros2 run, rfl hil); true =
    # wait unconfigured for a manager: ros2 lifecycle set NODE configure, then activate (rfl hil
    # --managed and hil.launch.py managed:=true drive them; docs/conventions.md, Lifecycle).
    managed: false
