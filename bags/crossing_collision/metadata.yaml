rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  ros_distro: jazzy
  relative_file_paths:
  - crossing_collision_0.mcap
  duration:
    nanoseconds: 2900000000
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 240
  topics_with_message_count:
  - message_count: 30
    topic_metadata:
      name: /camera/image_raw
      offered_qos_profiles: ''
      serialization_format: cdr
      type: sensor_msgs/msg/Image
      type_description_hash: RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47
  - message_count: 30
    topic_metadata:
      name: /camera/camera_info
      offered_qos_profiles: ''
      serialization_format: cdr
      type: sensor_msgs/msg/CameraInfo
      type_description_hash: RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275
  - message_count: 30
    topic_metadata:
      name: /ground_truth/label_data
      offered_qos_profiles: ''
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  - message_count: 30
    topic_metadata:
      name: /vehicle/odometry
      offered_qos_profiles: ''
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  - message_count: 30
    topic_metadata:
      name: /ground_truth/wheels
      offered_qos_profiles: ''
      serialization_format: cdr
      type: cyclist_state_msgs/msg/WheelDetectionArray
      type_description_hash: RIHS01_dcf6906d94383cb8f55ee363c611ba7eb063b2993aff1aaa0ab0ed8d9bcf5fc0
  - message_count: 30
    topic_metadata:
      name: /ground_truth/ellipses
      offered_qos_profiles: ''
      serialization_format: cdr
      type: cyclist_state_msgs/msg/WheelEllipseArray
      type_description_hash: RIHS01_cea1d53a7cd08de1d3abb54601cf3e42fdf53a406e8736f44b7b9776c903e3f7
  - message_count: 30
    topic_metadata:
      name: /ground_truth/states
      offered_qos_profiles: ''
      serialization_format: cdr
      type: cyclist_state_msgs/msg/CyclistStateArray
      type_description_hash: RIHS01_8723e0f197949e367db6bce181771ecfca8b3b440cf340c31048dd6bee02d957
  - message_count: 30
    topic_metadata:
      name: /ground_truth/collisions
      offered_qos_profiles: ''
      serialization_format: cdr
      type: cyclist_state_msgs/msg/CollisionWarningArray
      type_description_hash: RIHS01_c81bad92dd20bcb5bfe665816ce337d77138ded0d75680c64ef457ba4259f810
  compression_format: ''
  compression_mode: ''
  custom_data: null
  files:
  - path: crossing_collision_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
    duration:
      nanoseconds: 2900000000
    message_count: 240
