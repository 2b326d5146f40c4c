# Parameters of every RFL-HIL node in one ROS 2 parameter file (standard form:
# node_name: {ros__parameters: {...}}). Every value below is the node's own default, so loading
# this file changes nothing; edit a copy and pass it on.
#   ros2 launch rfl_msgs_tools hil.launch.py params_file:=my_hil_params.yaml
#   rfl hil --params my_hil_params.yaml ...
# Both hil.launch.py and `rfl hil` set these themselves, overriding this file: mode (all nodes),
# controller, scenario, preview_s, duration_s, and the recorder's output, lockstep and
# use_sim_time. hil.launch.py also sets min_subscribers 2 in lockstep; `rfl hil` also sets
# model_file and autostart (plant), dt_s (reference, controller), scenarios_file and
# compression. Keep dt_s of rfl_reference and rfl_controller equal to the plant model's dt.
# rfl hil's loop options (--executor, --tick, --qos, --backend, --rt-priority) set the
# parameters they name when given; in lockstep it sets the recorder's clock_source to clock_topic
# (use_sim_time false). --profile and --profile-seed set the plant's profile and profile_seed.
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

rfl_reference:
  ros__parameters:
    # Scenario name in scenarios_file: step | variable_periodic_step | constant_periodic_step
    # (the shipped ones) or any name defined in your own file.
    scenario: step
    # Scenario YAML (path). "" = the shipped share/rfl_reference/config/scenarios.yaml.
    scenarios_file: ''
    # Reference preview sent ahead of the plant's current sample (rounded to whole samples of
    # dt_s). It must be >= the controller's preview (its sidecar's max_lead samples * dt_s); the
    # shipped lqr controller needs 0.0. Unit: s. Range: [0, inf].
    preview_s: 0.0
    # Sample period; must equal the plant model's dt (0.002 s for the paper model). Unit: s.
    dt_s: 0.002
    # realtime: follow the stamps of /rfl/joint_states; lockstep: follow /clock (transient-local
    # QoS). Must match the plant's mode. One of: 'realtime', 'lockstep'.
    mode: realtime
    # Reliability of the /rfl/joint_states subscription in real time (must accept the plant's
    # publisher: best_effort accepts both). One of: 'reliable', 'best_effort'.
    reliability: reliable
    # Executor of the node's process: events (rclpy EventsExecutor, faster) | single. One of:
    # 'events', 'single'.
    executor: events

rfl_controller:
  ros__parameters:
    # A shipped controller name (a NAME.json in share/rfl_inverse_controller/models, e.g. lqr)
    # or a path to a sidecar .json, its .onnx, or their common stem.
    controller: lqr
    # realtime: never wait, hold the newest earlier reference sample when one is missing;
    # lockstep: wait for theta_ref(k .. k + preview) before answering sample k. Must match the
    # plant's mode. One of: 'realtime', 'lockstep'.
    mode: realtime
    # Sample period; must equal the plant model's dt (0.002 s for the paper model). Unit: s.
    dt_s: 0.002
    # Subscribe to /rfl/joint_states only once /rfl/voltage has this many subscribers (1: the
    # plant; 2 with a recorder, so a real-time run cannot start before the recorder gets the
    # commands). The plant waits for its min_subscribers, so it waits for this too. Range: [0,
    # inf].
    min_command_subscribers: 1
    # Inference: auto (numpy evaluation of the ONNX weights where the graph allows, checked
    # against onnxruntime at start; else onnxruntime) | onnxruntime | numpy. One of: 'auto',
    # 'onnxruntime', 'numpy'.
    backend: auto
    # Executor of the node's process: events (rclpy EventsExecutor, faster) | single. One of:
    # 'events', 'single'.
    executor: events
    # Reliability of /rfl/joint_states and /rfl/voltage in real time. One of: 'reliable',
    # 'best_effort'.
    reliability: reliable
    # SCHED_FIFO priority for the process (1..99); 0 = off. Falls back with one log line. Range:
    # [0, 99].
    rt_priority: 0
    # Period of the JSON compute-time statistics on /rfl/controller_stats and of /diagnostics (0
    # = none). Unit: s. Range: [0, inf].
    stats_period_s: 1.0
    # Real time: the command sent before the first reference, and once on deactivate (lock-step
    # sends neither: one command per sample). Unit: V. Range: [-10, 10]. Applies at run time
    # (ros2 param set). While a run is active it may only move toward 0 V (|new| <= |in force|).
    safe_voltage_v: 0.0
    # Lifecycle: false = configure and activate by itself at start (ros2 run, rfl hil); true =
    # wait unconfigured for a manager: ros2 lifecycle set NODE configure, then activate (rfl hil
    # --managed and hil.launch.py managed:=true drive them; docs/conventions.md, Lifecycle).
    managed: false

rfl_recorder:
  ros__parameters:
    # Bag folder to create (path, relative to the working directory); it must not exist yet.
    output: rfl_bag
    # Topics to record (names); only the RFL topics, whose types are known, are accepted. /clock
    # is published by the plant in lockstep mode only; /diagnostics is recorded once a node
    # publishes it.
    topics: [/rfl/joint_states, /rfl/voltage, /rfl/reference, /clock, /diagnostics, /parameter_events, /rfl_plant/transition_event, /rfl_controller/transition_event]
    # More topics to record (names; [''] = none), of any standard ROS 2 message type: each is
    # subscribed once a publisher appears, with the type it publishes (rfl hil --record-topic).
    extra_topics: ['']
    # Provenance: the run's controller, a shipped name or a sidecar .json path (the bag's
    # custom_data gets the sha256 of its sidecar and ONNX file); an outside controller's name is
    # recorded as it is. "" = not recorded.
    controller: ''
    # Provenance: the run's reference scenario (name). "" = not recorded.
    scenario: ''
    # Provenance: the plant model file of the run (path; its sha256 is recorded). "" = not
    # recorded.
    model_file: ''
    # Provenance: the plant profile of the run (name, or path of its file, whose sha256 is then
    # recorded). "" = none.
    profile: ''
    # MCAP chunk compression. One of: 'none', 'zstd'.
    compression: none
    # true = transient-local QoS as the lock-step graph uses; set it (and use_sim_time) when the
    # plant runs in lockstep mode.
    lockstep: false
    # Crash safety (> 0): the open MCAP chunk reaches the disk at least this often (wall clock),
    # so a killed recorder loses at most that much; `rfl bag repair BAG` recovers the rest.
    # Unit: s. Range: [0, inf].
    chunk_interval_s: 0.5
    # Subscribe to /rfl/joint_states only once /rfl/voltage has a publisher, so a plant waiting
    # for its min_subscribers does not start before the commands reach the bag (the launch file
    # and rfl hil --layout multi set true).
    wait_for_commands: false
    # ROS 2 built-in: stamp each message's log time with /clock (simulated time, ns) instead of
    # the wall clock. Set true in lockstep mode.
    use_sim_time: false
    # Reliability of the subscriptions in real time (best_effort accepts both kinds of
    # publisher). Lock-step: reliable. One of: 'reliable', 'best_effort'.
    reliability: reliable
    # Log time source: node (the node's clock; sim time with use_sim_time) | clock_topic (the
    # newest recorded /clock value: the same simulated time without rclpy's time source, which
    # costs lock-step a third of its throughput; rfl hil uses it in lockstep). One of: 'node',
    # 'clock_topic'.
    clock_source: node
    # Executor of the node's process: events (rclpy EventsExecutor, faster) | single. One of:
    # 'events', 'single'.
    executor: events

rfl_player:
  ros__parameters:
    # Bag folder to replay (path). Required: the default "" names no bag and the node exits with
    # an error, so set it, e.g. -p bag:=bags/run1.
    bag: ''
    # Playback speed factor (> 0, no unit): 1.0 = recorded timing, 2.0 = twice as fast (ros2 bag
    # play --rate). Range: [0, inf].
    rate: 1.0
    # Topics to replay (names); [''] or [] = every topic of the bag (ros2 bag play --topics).
    topics: ['']
    # Topics not to replay (names); [''] = none (ros2 bag play --exclude-topics).
    exclude_topics: ['']
    # Start again at the start offset when the bag is done, until stopped (ros2 bag play
    # --loop).
    loop: false
    # Publish the playback clock (bag time) on /clock at this rate; the bag's own /clock is then
    # not replayed. 0 = no /clock (ros2 bag play --clock). Unit: Hz. Range: [0, inf].
    clock_hz: 0.0
    # Start this far after the bag's first message (ros2 bag play --start-offset). Unit: s.
    # Range: [0, inf].
    start_offset_s: 0.0
    # Wait this long before playing, on every loop (ros2 bag play --delay). Unit: s. Range: [0,
    # inf].
    delay_s: 0.0
    # Play this much bag time from the start offset; negative = to the end (ros2 bag play
    # --playback-duration). Unit: s.
    playback_duration_s: -1.0
    # Wait at most this long for a matched subscriber on each topic before playing anyway. Unit:
    # s.
    wait_for_subscribers_s: 2.0
    # After the last message, wait at most this long for every subscriber to acknowledge every
    # message (reliable QoS) before the node exits; 0 = do not wait (ros2 bag play
    # --wait-for-all-acked, in ms there). Unit: s. Range: [0, inf].
    wait_for_acked_s: 5.0
