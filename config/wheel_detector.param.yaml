# wheel_detector: camera image -> /cyclist/wheels. All parameters are read-only (set at start).
/**:
  ros__parameters:
    image_topic: /camera/image_raw
    wheels_topic: /cyclist/wheels
    image_reliability: best_effort   # best_effort matches any camera publisher; or reliable
    weights: ""                      # .pt file (its .json beside it); "" = packaged default model
    device: cpu                      # cpu or cuda
    input_scale: 0.0                 # 0 = auto: frame resized to the model config's width (1024)
    score_threshold: 0.0             # 0 = the model config's (chosen on validation); else .01-.99
    max_detections: 64               # 1 .. 1000
    horizon_band: true               # second pass at 1.5x over the horizon band (far wheels)
    num_threads: 1                   # torch CPU threads (1 is robust when cores are shared)
