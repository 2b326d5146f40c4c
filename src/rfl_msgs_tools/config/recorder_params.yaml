# Parameters of recorder_node (rfl_msgs_tools): records RFL topics into a rosbag2 (MCAP) folder.
# Every value below is the node's own default, so loading this file changes nothing.
# Use:  ros2 run rfl_msgs_tools recorder_node --ros-args --params-file recorder_params.yaml
rfl_recorder:
  ros__parameters:
    # Bag folder to create (path, relative to the working directory); it must not exist yet.
    output: rfl_bag
    # Topics to record (names); only the RFL topics, whose types are known, are accepted.
    # /clock is published by the plant in lockstep mode only.
    topics: [/rfl/joint_states, /rfl/voltage, /rfl/reference, /clock]
    # MCAP chunk compression: none | zstd.
    compression: none
    # true = transient-local QoS as the lock-step graph uses; set it (and use_sim_time) when the
    # plant runs in lockstep mode.
    lockstep: false
    # ROS 2 built-in: stamp each message's log time with /clock (simulated time, ns) instead of
    # the wall clock. Set true in lockstep mode.
    use_sim_time: false
