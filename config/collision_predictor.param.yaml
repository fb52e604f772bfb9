# collision_predictor: wheel ellipses + camera info + odometry -> cyclist states and warnings.
# Every value here is a ROS parameter of the node (dotted names = nested keys); ranges in [].
# `cyclist-state evaluate collision` reads this same file, so evaluation and node agree.
/**:
  ros__parameters:
    ellipses_topic: /cyclist/ellipses
    camera_info_topic: /camera/camera_info
    odometry_topic: /vehicle/odometry
    states_topic: /cyclist/states
    warnings_topic: /cyclist/collision_warnings
    odometry_timeout_s: 0.5          # older odometry -> tracking.default_ego_speed [0, 10]
    camera:                          # mounting in base_link (TDCB left camera defaults)
      x: 1.7                         # m [-5, 10]
      y: 0.1                         # m [-3, 3]
      z: 1.22                        # m above the road [0.2, 5]
      yaw: -0.0195                   # rad, positive turns left [-0.5, 0.5]
      pitch: 0.038                   # rad, positive looks down [-0.5, 0.5]
      roll: 0.0                      # rad [-0.5, 0.5]
    geometry:
      wheel_diameter_min: 0.5        # tyre outer diameter prior, lower end (m) [0.3, 1]
      wheel_diameter_max: 0.74       # tyre outer diameter prior, upper end (m) [0.3, 1]
      ellipse_noise_px: 1.0          # std of each fitted ellipse parameter (px) [0.1, 10]
      box_ellipse_noise_frac: 0.1    # std of a detection box's inscribed ellipse's parameters (support 0; no lean cue), fraction of its semi-major [0.01, 1]
      support_noise_px: 2.0          # a fit's centre and semi-major std grows to this times its missing support, 1 - support (px; ellipse_noise_px at least) [0, 20]
      pitch_sigma: 0.001             # std of the camera pitch to the road (rad) [0, 0.05]
      model_sigma: 0.05              # extra ground-point std for model error (m) [0, 1]
      size_error_frames: 10.0        # frames the diameter prior's error is correlated over (variance factor) [1, 100]
      max_range: 60.0                # wheels farther than this are rejected (m) [5, 200]
      min_semi_major_px: 3.0         # smallest usable semi-major axis (px) [1, 50]
      tyre_width: 0.045              # tyre (tread) width, mean: the outline's share of an edge-on wheel's axis ratio (m) [0, 0.15]
      tyre_width_sigma: 0.01         # std of the tyre width prior (m) [0, 0.05]
    pairing:
      wheelbase_min: 0.85            # plausible wheelbase on the ground, lower end (m) [0.5, 2]
      wheelbase_max: 1.25            # plausible wheelbase on the ground, upper end (m) [0.5, 2]
      wheelbase_gate_sigma: 3.0      # pairing gate beyond the range (std) [1, 10]
      max_log_size_ratio: 0.4        # largest |log| ratio of paired wheel sizes [0.05, 2]
      single_wheel_extra_var: 0.3    # variance added for a lone wheel (m^2) [0, 1]
      flip_sigma_fraction: 0.35      # pair vectors noisier than this fraction of their length count modulo pi [0.05, 2]
    life:
      confirm_hits: 3                # M: hits in the last N frames that confirm a track [1, 20]
      confirm_window: 5              # N of the M-of-N confirmation [1, 30]
      delete_misses_tentative: 2     # misses in a row that end a tentative track [1, 30]
      delete_misses_confirmed: 8     # misses in a row that end a confirmed track [1, 100]
      max_coast_s: 1.0               # longest time without an update before deletion (s) [0.1, 10]
    filter:
      filter: kalman                 # tracking filter: one of kalman, kalman_ct, particle
      accel_sigma: 0.5               # white acceleration noise of the UKF, and of a one-model Kalman or particle filter (m/s^2/sqrt(s)) [0.01, 10]
      steady_accel_sigma: 0.1        # Kalman IMM and particle modes: the steady rider's white acceleration noise (m/s^2/sqrt(s)) [0.01, 10]
      manoeuvre_accel_sigma: 0.8     # Kalman IMM and particle modes: the manoeuvring (turning, braking) rider's, 0 = one model with accel_sigma (m/s^2/sqrt(s)) [0, 10]
      manoeuvre_switch_prob: 0.02    # Kalman IMM and particle modes: model switch probability per frame [0.001, 0.5]
      turn_accel_sigma: 0.05         # white turn-rate noise (rad/s^2/sqrt(s)) [0.001, 5]
      particle_turn_accel_sigma: 0.1   # particle filter white turn-rate noise (rad/s^2/sqrt(s)) [0.001, 5]
      particle_outlier_prob: 0.05    # particle filter: chance that a position from fitted ellipses is an outlier (the likelihood's floor, at 3 std; ground truth none) [0, 0.5]
      init_speed_sigma: 3.0          # prior std of a new track's speed (m/s) [0.1, 20]
      init_across_speed_sigma: 0.3   # least prior speed std across a new track's measured heading (m/s) [0.01, 20]
      max_heading_sigma_for_prior: 0.5  # a noisier measured heading does not shape a new track's velocity prior (rad) [0, 3.2]
      heading_weave_sigma: 0.2       # std of the frame heading about the mean motion (a rider's weave), added to the heading measurement's (rad) [0, 0.5]
      max_speed: 12.0                # largest cyclist speed the particles allow (m/s) [1, 40]
      n_particles: 2000              # particle filter size [50, 20000]
      ct_switch_updates: 4           # CV updates before the coordinated-turn UKF starts [2, 50]
      heading_update: true           # use the geometric heading as a measurement
      axis_ratio_heading_update: true  # Kalman: the axis-ratio heading, resolved by motion, is the heading measurement when sharper than the rear->front one; particles: a pair's vector and axis ratios weigh separately
      min_speed_for_heading: 1.0     # below it the heading is geometric (m/s) [0, 5]
      half_wheelbase: 0.525          # lone wheel -> cyclist centre offset (m) [0.2, 1]
      seed: 0                        # particle filter random seed [0, 2.14748e+09]
    tracking:
      gate_chi2: 13.8                # association gate, squared Mahalanobis distance [1, 100]
      max_dt: 2.0                    # a longer gap between frames restarts tracking (s) [0.1, 60]
      default_ego_speed: 0.0         # ego speed without odometry (m/s) [0, 70]
    collision:
      horizon_s: 3.0                 # prediction horizon (s) [0.5, 10]
      path_dt: 0.1                   # time step of the predicted paths (s) [0.02, 1]
      margin_m: 0.3                  # growth of the ego footprint (m) [0, 3]
      n_samples: 200                 # motion hypotheses per cyclist [10, 10000]
      maneuver_accel_sigma: 0.3      # per-hypothesis acceleration std (m/s^2) [0, 5]
      maneuver_accel_mean: 0.0       # mean acceleration of the hypotheses (negative: a lean toward braking) (m/s^2) [-3, 1]
      maneuver_turn_sigma: 0.05      # per-hypothesis extra turn rate std (rad/s) [0, 1]
      ttc_critical_s: 1.2            # CRITICAL when TTC <= this ... [0, 10]
      p_critical: 0.5                # ... and probability >= this [0, 1]
      ttc_warning_s: 2.6             # WARNING when TTC <= this ... [0, 10]
      p_warning: 0.55                # ... and probability >= this [0, 1]
      ttc_caution_s: 3.0             # CAUTION when TTC <= this ... [0, 10]
      p_caution: 0.15                # ... and probability >= this [0, 1]
      min_updates_for_warning: 6     # updates a track needs before it may go past CAUTION [1, 50]
      max_velocity_sigma_for_warning: 1.0  # a track with a larger velocity std may not go past CAUTION (m/s) [0.1, 20]
      raise_frames: 2                # frames in a row a higher level must hold [1, 20]
      hold_s: 0.5                    # a shown level lasts at least this long (s) [0, 5]
      p_hysteresis: 0.1              # probability slack that keeps a shown level [0, 0.5]
      ttc_hysteresis_s: 0.3          # TTC slack that keeps a shown level (s) [0, 3]
      turn_decay_s: 4.0              # time constant of a predicted turn's fading (s) [0.1, 100]
      use_observed_acceleration: true  # carry the track's recent speed change over the horizon
      accel_window: 5                # recent track speeds the acceleration is fitted to [4, 8]
      accel_significance: 3.0        # an observed acceleration moves the mean beyond this many stds [0, 10]
      accel_hold_significance: 1.0   # a speed change carried last frame stays carried while its slope keeps this many stds [0, 10]
      max_observed_decel: 4.0        # clip of the observed deceleration (m/s^2) [0, 10]
      max_observed_accel: 0.0        # clip of the observed acceleration (m/s^2) [0, 10]
      use_observed_turn_rate: true   # constant-velocity filter: carry the track's recent heading change over the horizon
      turn_significance: 3.0         # an observed turn rate moves the mean beyond this many stds [0, 10]
      max_observed_turn_rate: 1.0    # clip of the observed turn rate (rad/s) [0, 3]
      turn_window: 6                 # recent track headings the turn rate is fitted to [4, 8]
      min_observed_turn_rate: 0.25   # slower observed heading changes are a weave, not a turn (rad/s) [0, 2]
      use_lean_turn_rate: true       # any filter: the yaw rate the bicycle's lean shows is the observed turn rate (a turning filter's own in its place) when it stands out from the rider's weave
      lean_window: 2                 # recent lean yaw rates averaged [1, 10]
      lean_weave_window: 20          # frames before them that measure the rider's own weave [4, 30]
      lean_weave_frames: 5           # of those, at least this many before a lean turn is called (<= lean_weave_window) [3, 30]
      lean_weave_gate: 2.0           # an observed turn rate must exceed this many times the weave [0, 10]
      lean_swing_gate: 1.0           # a lean turn's heading change must exceed this many times the weave's largest swing [0, 10]
      lean_young_min_rate: 0.4       # a track that has seen fewer weave frames calls a lean turn at this clear yaw rate, and (kalman) carries its heading slope only at this rate (rad/s; 0: never) [0, 2]
      lean_turn_checks_unbraked: true  # while the lean shows a turn, the paths are also predicted without an observed deceleration and the more alarming prediction kept
      lean_max_age_s: 0.25           # the last lean still counts this long after an update that showed none (a box's inscribed ellipse has no tilt) (s) [0, 1]
      seed: 0                        # random seed of the motion hypotheses [0, 2.14748e+09]
    ego:
      length: 4.7                    # ego vehicle length (m) [1, 20]
      width: 1.8                     # ego vehicle width (m) [0.5, 4]
      rear_overhang: 1.0             # rear bumper behind the rear axle (m) [0, 5]
