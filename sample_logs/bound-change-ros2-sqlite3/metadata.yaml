rosbag2_bagfile_information:
  compression_format: zstd
  compression_mode: file
  custom_data:
    impplan_truth.json: '{"scenario": "bound-change", "seed": 1, "rate_hz": 400.0,
      "samples": 4801, "duration_s": 12.0, "axes": ["x", "y", "z", "roll", "pitch",
      "yaw"], "m": [30.0, 30.0, 30.0, 0.6, 1.6, 1.8], "d_intrinsic": [50.4885, 64.4859,
      75.6533, 0.0, 0.0, 0.0], "noise": true, "x0_max": [0.026183288373391234, 0.016182815774301425,
      0.006998151363675367, 0.01520600072086344, 0.010138608556489345, 0.011525541178667754],
      "xdot0_max": [0.1957998794609933, 0.13938026005574666, 0.07376836578167645,
      0.40677822144395254, 0.14042309510546974, 0.14062361855137756], "config": {"seed":
      1, "duration_s": 12.0, "rate_hz": 400.0, "start_time_ns": 1700000000000000000,
      "frames": {"world": "odom", "body": "base_link"}, "robot": {"m": [30.0, 30.0,
      30.0, 0.6, 1.6, 1.8], "d_intrinsic": [50.4885, 64.4859, 75.6533, 0.0, 0.0, 0.0]},
      "gains": {"k": [500.0, 500.0, 500.0, 200.0, 200.0, 200.0], "d": [90.0, 90.0,
      90.0, 10.0, 10.0, 10.0]}, "initial_error": {"x": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
      "xdot": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]}, "walk": {"speed_mps": 0.4, "height_m":
      0.48, "gait_frequency_hz": 1.25, "sway_m": 0.012, "bounce_m": 0.006, "roll_rad":
      0.02, "pitch_rad": 0.01, "yaw_rad": 0.01, "turn_every_s": 15.0, "turn_duration_s":
      3.0, "turn_max_rad": 0.6}, "touchdown": {"enabled": true, "impulse": [5.0, 4.0,
      2.2, 0.3, 0.35, 0.28], "pattern": [0.0, 0.3, 0.5, 0.4, 0.2, 0.0], "duration_s":
      0.02}, "step_forces": [], "obstacles": [], "contact_substeps": 10, "noise":
      {"enabled": true, "position_m": 0.0005, "orientation_rad": 0.001, "linear_velocity_mps":
      0.005, "angular_velocity_radps": 0.005}, "schedule": [{"t_s": 0.0, "b": [0.06,
      0.055, 0.05, 0.5235987755982988, 0.5235987755982988, 0.5235987755982988]}, {"t_s":
      4.0, "b": [0.02, 0.02, 0.02, 0.5235987755982988, 0.5235987755982988, 0.5235987755982988]},
      {"t_s": 8.0, "b": [0.06, 0.055, 0.05, 0.5235987755982988, 0.5235987755982988,
      0.5235987755982988]}]}, "bounds": [{"t_s": 0.0, "b": [0.06, 0.055, 0.05, 0.5235987755982988,
      0.5235987755982988, 0.5235987755982988]}, {"t_s": 4.0, "b": [0.02, 0.02, 0.02,
      0.5235987755982988, 0.5235987755982988, 0.5235987755982988]}, {"t_s": 8.0, "b":
      [0.06, 0.055, 0.05, 0.5235987755982988, 0.5235987755982988, 0.5235987755982988]}]}'
  duration:
    nanoseconds: 12000000000
  files:
  - duration:
      nanoseconds: 12000000000
    message_count: 24009
    path: bound-change-ros2-sqlite3.db3.zstd
    starting_time:
      nanoseconds_since_epoch: 1700000000000000000
  message_count: 24009
  relative_file_paths:
  - bound-change-ros2-sqlite3.db3.zstd
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1700000000000000000
  storage_identifier: sqlite3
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
  - message_count: 3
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
