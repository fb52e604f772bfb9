# ellipse_fitter: camera image + wheel boxes (matched by stamp) -> wheel ellipses.
# Every value here is a ROS parameter of the node (fit.* = core.ellipse_fit.EllipseFitParams);
# ranges in []. Only debug_image may change at run time.
/**:
  ros__parameters:
    image_topic: /camera/image_raw
    wheels_topic: /cyclist/wheels
    ellipses_topic: /cyclist/ellipses
    debug_topic: ~/debug_image         # private; /cyclist/debug_image is debug_overlay's
    image_reliability: best_effort     # best_effort | reliable
    debug_image: false                 # publish the overlay on debug_topic
    queue_size: 10                     # messages kept per input while unmatched [1, 100]
    slop_s: 0.005                      # largest stamp difference of a pair (s) [0, 1]
    fit:
      canny_percentile: 70.0           # Canny high threshold = percentile of gradient magnitude [50, 99]
      blur_sigma: 1.0                  # Gaussian blur before derivatives (working px) [0, 4]
      min_arc_length: 8                # shortest arc kept (working px) [3, 200]
      max_arc_residual: 1.2            # largest RMS distance of an arc from its ellipse (px) [0.3, 5]
      min_support: 0.45                # least perimeter fraction backed by edges; below = no ellipse [0.05, 1]
      min_axis_ratio: 0.05             # smallest semi-minor / semi-major (a tyre edge-on: tread / diameter, 0.04-0.12) [0.02, 1]
      max_residual: 1.5                # largest RMS distance of the backing edge pixels (px) [0.05, 5]
      work_size: 96                    # box longer side resized to this (px) [32, 512]
      box_margin: 0.2                  # fraction of the box added on each side [0, 1]
      max_arcs_per_quadrant: 3         # longest arcs per quadrant class (per frame) combined [1, 16]
      box_fallback_max_ratio: 0.35     # an unfitted box >= 16 px tall narrower than this (w / h) is reported as its inscribed ellipse, support 0 (0: never) [0, 1]
