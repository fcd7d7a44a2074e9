# The comparison the paper did not measure (python -m diffbot compare): every controller on every
# estimator, on each scenario, over many seeds. Scenarios written as command scripts keep their
# robot, sensors and disturbances and drive the paper's trajectory.
scenarios: [paper, straight, square, figure8, slip, gyro_bias, kidnap, imu_dropout]
controllers: [lqr, lqr_paper, pid, pure_pursuit]
estimators: [ekf, dead_reckoning, gyro_odometry, truth]
seeds: 20
