"""The benchmarks of ``python -m diffbot bench``: what each part of the stack costs here, as figures.

Figures: the EKF step (predict + encoder update + gyro update) of diffbot's EKF, of the same
model written densely as the original code computes a filter (``dense_ekf``), of the paper's
filter and of filterpy's ExtendedKalmanFilter on diffbot's model; a control step of ``lqr`` and
``lqr_paper`` (``estimators``); the offline replay of a generated bag (``bag``: IMU 250 Hz,
encoders 100 Hz, commands 20 Hz), its core and the command end to end, beside merely reading
it with rosbags' generic deserialiser (``replay``); the closed-loop simulation of the ``paper``
scenario and ``python -m diffbot compare`` (``closed_loop``). ``figures`` holds what a figure is
and the report. The ROS graph's part is diffbot.ros.bench_graph; diffbot.cli.bench runs them all.
"""
