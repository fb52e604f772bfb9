# debug_overlay: image + every stage's output (joined by stamp) -> /cyclist/debug_image.
# Every value here is a ROS parameter of the node; ranges in []. The camera mounting (camera.*)
# comes from collision_predictor.param.yaml, loaded before this file, so paths are drawn where
# the predictor put them.
/**:
  ros__parameters:
    image_topic: /camera/image_raw
    camera_info_topic: /camera/camera_info
    wheels_topic: /cyclist/wheels
    ellipses_topic: /cyclist/ellipses
    states_topic: /cyclist/states
    warnings_topic: /cyclist/collision_warnings
    debug_topic: /cyclist/debug_image
    image_reliability: best_effort     # best_effort | reliable
    queue_size: 10                     # frames kept while waiting for every stage [1, 100]
