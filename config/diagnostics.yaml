# Sensor health and /diagnostics of the estimator and controller nodes
# (diffbot.diagnostics.DiagnosticsConfig, loaded into /diffbot/diagnostics). Keys left out keep
# their defaults (docs/reliability.md lists them all; the cmd_vel stream, with no rate to expect,
# is never stale or silent).
period: 1.0            # s of wall time between /diagnostics messages (a change of level at once)
clock_stall: 2.0       # s of wall time without the ROS clock advancing: the clock stopped
joint_states:          # the encoders, 100 Hz on the paper's robot
  min_rate: 20.0       # Hz below which the stream is reported (WARN)
  stale_after: 0.1     # s since the last reading: late (WARN)
  silent_after: 0.5    # s: silent (ERROR)
  frozen_after: 0.5    # s of identical readings while a motion is commanded: frozen
  max_rate: 200.0      # Hz above which the stream is a flood (WARN): twice the encoders' rate
imu:                   # 250 Hz on the paper's robot
  min_rate: 50.0
  stale_after: 0.1
  silent_after: 0.5
  frozen_after: 0.25   # s of identical readings: a stuck driver or bus (real readings always differ)
  clip_level: 8.7      # rad/s, just below the range (an MPU6050 at 500 deg/s); BNO055: 34.9
  max_rate: 500.0      # Hz above which the stream is a flood (WARN): twice the IMU's rate
odometry:
  min_rate: 5.0
pose:                  # the controller's estimate
  min_rate: 10.0
  stale_after: 0.2
  silent_after: 0.5
clock_offset:          # the robot's clock against this computer's (diffbot.clock_offset; docs/ros.md, "Clocks")
  window: 30.0         # s over which the smallest delay from a reading's stamp to its arrival is taken
  min_span: 1.0        # s of readings in the window before the offset is judged (the controller waits that long)
  warn_above: 0.05     # s: WARN
  error_above: 0.25    # s: ERROR, and the controller holds the robot still
