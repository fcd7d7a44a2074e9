# State estimation (diffbot.estimation). Units: SI, frames REP-103. See docs/math.md.
reorder_wait: 0.1                # s a reading waits for the other sensors, to be fed in stamp order
ekf:
  use_gyro_bias: true            # estimate the gyro's yaw-rate bias (the paper's open problem)
  use_commands: true             # commanded wheel speeds drive the prediction (paper eq 7)
  track_width_multiplier: 1.087  # effective / geometric track width in turns (wheel scrub),
                                 # calibrated from in-place turns: the gyro saw 8 % less than the
                                 # encoders claimed (1 / 0.92); see docs/math.md
  command_time_constant: 0.1     # s, how fast a wheel follows its commanded speed
  wheel_speed_noise: 0.05        # (m/s)^2 per s, random walk of each wheel speed
  wheel_slip_variance_per_metre: 1.0e-4   # m^2 per m rolled, per wheel
  bias_random_walk: 1.0e-8       # (rad/s)^2 per s
  initial_position_sigma: 1.0e-3 # m
  initial_heading_sigma: 1.0e-3  # rad
  initial_speed_sigma: 0.05      # m/s
  initial_bias_sigma: 0.03       # rad/s
  gate_sigma: 5.0                # Mahalanobis distance beyond which a measurement is rejected
  max_prediction_step: 0.05      # s
  reorder_tolerance: 0.05        # s; older measurements are rejected as late
  clock_jump_back: 1.0           # s; a stamp this far back resets the filter, once ROS time went
                                 # back too or clock_jump_readings readings in a row say so
  clock_jump_readings: 20        # readings in a row that show a jump back by themselves
  future_tolerance: 3.0          # s a stamp may be ahead of its arrival; further: rejected ('future')

ekf_paper:                       # the paper's filter as its authors ran it (docs/math.md)
  period: 0.1                    # s, fixed loop
  l: 0.0                         # m, l of eqs 8 and 12; 0 = the track width
  process_noise: 0.05
  encoder_variance: 0.0005
  gyro_variance: 5.5696e-06      # 0.00236^2
  literal_eq12: true             # eq 12 as printed (dt/l); false = the original code's 1/l

dead_reckoning:
  left_variance_per_metre: 1.0e-4    # m^2 per m rolled (1 cm after 1 m)
  right_variance_per_metre: 1.0e-4
  twist_variance: [1.0e-4, 1.0e-4]   # (m/s)^2 s, (rad/s)^2 s, when integrating a base's twist
  max_twist_gap: 1.0                 # s
  track_width_multiplier: 1.0        # the paper's dead reckoning: the wheels' claim as it is

gyro_odometry:                   # heading from the gyro less its at-rest bias, distance from the
                                 # wheels (dead reckoning's geometry and variances)
  bias_samples: 1000             # gyro readings at rest the bias is the mean of (4 s at 250 Hz)
  max_gyro_gap: 0.1              # s; the gyro silent longer, the wheels' heading change fills in
  heading_variance_rate: 1.0e-6  # rad^2 per s of the gyro's heading change
  switch_threshold: 0.0          # rad/s; > 0: gyrodometry (Borenstein & Feng 1996), the gyro's
                                 # heading only where it and the wheels' differ by more

sensors:                         # which quantities each sensor contributes, fallback variances
  encoders:                      # offers v_right, v_left, v, omega (variances add to quantisation)
    fuse: [v_right, v_left]
    variance: [1.0e-4, 1.0e-4, 1.0e-4, 1.0e-3]
  gyro:                          # offers yaw_rate
    fuse: [yaw_rate]
    variance: [4.0e-4]
  imu_orientation:               # offers yaw (absolute heading); on for an IMU with orientation
    fuse: []
    variance: [1.0e-3]
  odometry:                      # offers v, omega from a base's nav_msgs/Odometry twist
    fuse: [v, omega]
    variance: [1.0e-3, 1.0e-3]
  vo:                            # offers x, y, yaw: a visual odometry's pose change between two
    fuse: [x, y, yaw]            # messages, on the estimate's pose (as robot_pose_ekf fuses vo)
    variance: [1.0e-4, 1.0e-4, 1.0e-4]   # m^2, m^2, rad^2 of one change, where the message has none
  turn_slip_fraction: 0.05       # what scrub leaves after the multiplier, as a fraction of (v_r - v_l) / 2
  standstill_readings: 5         # readings without a count on either wheel that mean standing still
  standstill_variance: 1.0e-8    # (m/s)^2, wheel speeds fused as zero at standstill

imu_mount:                       # base_link -> imu_link rotation, rad (static-transform order)
  yaw: 0.0
  pitch: 0.0
  roll: 3.141592653589793        # the paper's robot: IMU mounted upside down

gyro_check:                      # the gyro's turns against the wheels' (a warning; fuses nothing)
  window: 0.5                    # s compared at a time
  min_turn_rate: 0.1             # rad/s of the wheels' turn, over a window, that counts as turning
  min_turning: 4.0               # s of turning before a verdict
  min_correlation: 0.8           # below, in size: the gyro does not follow the wheels; a negative one beyond: opposite
  max_scale: 2.0                 # the gyro's turn per wheel turn beyond this factor either way is wrong
  max_gap: 0.5                   # s; one sensor's readings further apart count nothing
