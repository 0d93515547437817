rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    impplan_truth.json: '{"scenario": "push", "seed": 1, "rate_hz": 400.0, "samples":
      4801, "duration_s": 12.0, "axes": ["x", "y", "z", "roll", "pitch", "yaw"], "m":
      [30.0, 30.0, 30.0, 0.6, 1.6, 1.8], "d_intrinsic": [50.4885, 64.4859, 75.6533,
      0.0, 0.0, 0.0], "noise": true, "x0_max": [0.024790974649133962, 0.3722103407403496,
      0.045280087798242045, 0.01520600072086344, 0.010138608556489345, 0.011525541178667754],
      "xdot0_max": [0.1957998794609933, 0.7161971111641103, 0.26636035952651493, 0.40677822144395254,
      0.13998210695286112, 0.14062361855137756], "config": {"seed": 1, "duration_s":
      12.0, "rate_hz": 400.0, "start_time_ns": 1700000000000000000, "frames": {"world":
      "odom", "body": "base_link"}, "robot": {"m": [30.0, 30.0, 30.0, 0.6, 1.6, 1.8],
      "d_intrinsic": [50.4885, 64.4859, 75.6533, 0.0, 0.0, 0.0]}, "gains": {"k": [500.0,
      500.0, 500.0, 200.0, 200.0, 200.0], "d": [90.0, 90.0, 90.0, 10.0, 10.0, 10.0]},
      "initial_error": {"x": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "xdot": [0.0, 0.0, 0.0,
      0.0, 0.0, 0.0]}, "walk": {"speed_mps": 0.4, "height_m": 0.48, "gait_frequency_hz":
      1.25, "sway_m": 0.012, "bounce_m": 0.006, "roll_rad": 0.02, "pitch_rad": 0.01,
      "yaw_rad": 0.01, "turn_every_s": 0.0, "turn_duration_s": 3.0, "turn_max_rad":
      0.6}, "touchdown": {"enabled": true, "impulse": [5.0, 4.0, 2.2, 0.3, 0.35, 0.28],
      "pattern": [0.0, 0.3, 0.5, 0.4, 0.2, 0.0], "duration_s": 0.02}, "step_forces":
      [{"axis": "y", "start_s": 1.0, "duration_s": 1.0, "force": 170.0}], "obstacles":
      [{"ramp_s": 0.5, "axis": "z", "start_s": 3.0, "end_s": 5.5, "stiffness": 20000.0,
      "surface": 0.46, "side": 1.0}], "contact_substeps": 10, "noise": {"enabled":
      true, "position_m": 0.0005, "orientation_rad": 0.001, "linear_velocity_mps":
      0.005, "angular_velocity_radps": 0.005}, "gains_high": {"k": [1500.0, 1500.0,
      1500.0, 300.0, 300.0, 300.0], "d": [200.0, 200.0, 200.0, 80.0, 80.0, 80.0]}},
      "contacts": [{"label": "low_impedance obstacle 1", "axis": "z", "force_max":
      137.5432594216482, "force_mean": 14.106606859834315, "penetration_max": 0.00687716297108241},
      {"label": "high_impedance obstacle 1", "axis": "z", "force_max": 155.07872704216425,
      "force_mean": 31.856603037971585, "penetration_max": 0.007753936352108212}],
      "halves": [{"name": "low_impedance", "start_s": 0.0, "gains": [500.0, 500.0,
      500.0, 200.0, 200.0, 200.0, 90.0, 90.0, 90.0, 10.0, 10.0, 10.0]}, {"name": "high_impedance",
      "start_s": 6.0, "gains": [1500.0, 1500.0, 1500.0, 300.0, 300.0, 300.0, 200.0,
      200.0, 200.0, 80.0, 80.0, 80.0]}]}'
  duration:
    nanoseconds: 12000000000
  files:
  - duration:
      nanoseconds: 12000000000
    message_count: 24012
    path: push-ros2-mcap.mcap
    starting_time:
      nanoseconds_since_epoch: 1700000000000000000
  message_count: 24012
  relative_file_paths:
  - push-ros2-mcap.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1700000000000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 4801
    topic_metadata:
      name: /odom
      offered_qos_profiles: []
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: 
        RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  - message_count: 4801
    topic_metadata:
      name: /base_ref/pose
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PoseStamped
      type_description_hash: 
        RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
  - message_count: 4801
    topic_metadata:
      name: /base_ref/twist
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/TwistStamped
      type_description_hash: 
        RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64
  - message_count: 4801
    topic_metadata:
      name: /impedance/gains
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 4801
    topic_metadata:
      name: /impedance/inertia
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 6
    topic_metadata:
      name: /experiment/event
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  - message_count: 1
    topic_metadata:
      name: /impplan_truth
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  version: 9
