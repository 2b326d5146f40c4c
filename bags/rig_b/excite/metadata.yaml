rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 59998000001
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 60000
  topics_with_message_count:
  - topic_metadata:
      name: /rfl/joint_states
      type: sensor_msgs/msg/JointState
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
    message_count: 30000
  - topic_metadata:
      name: /rfl/voltage
      type: std_msgs/msg/Float64
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
    message_count: 30000
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - excite_0.mcap
  files:
  - path: excite_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
    duration:
      nanoseconds: 59998000001
    message_count: 60000
  custom_data: {}
  ros_distro: kilted
