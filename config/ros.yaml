# The ROS layer (diffbot.ros.params.RosConfig): topics, frames, node rates and timeouts.
# Loaded by the launch files into /diffbot/ros. Units: SI; frames REP-103/105. See docs/ros.md.
topics:
  joint_states: /joint_states
  imu: /imu/data
  cmd_vel: /cmd_vel
  ground_truth: /ground_truth/odom
  ground_truth_path: /ground_truth/path
  dead_reckoning: /robot_pose_estimated    # the paper's name for the dead-reckoning estimate
  ekf: /robot_pose_ekf                     # and for the EKF's
  gyro_odometry: /robot_pose_gyro_odometry # gyro odometry's (estimators.launch gyro_odometry:=true)
  reference_path: /reference_path
  reference_pose: /robot_controller/reference_pose
  tracking_error: /robot_controller/tracking_error
  driven_path: /robot_controller/driven_path
  controller_status: /robot_controller/status

frames:
  world: world                 # the trajectory's frame; world -> odom is the trajectory's start
  odom: odom                   # the estimators' frame, origin at the robot's start pose
  base_link: base_link         # on the floor under the wheel axle's midpoint (urdf/diffbot.urdf)
  imu: imu_link
  ground_truth: base_link_truth   # the simulated robot's true pose, child of odom

watchdog:
  period: 1.0                  # s of wall time between subscription checks
  checks: 2                    # checks without a connection (publisher listed) before resubscribing

plant:
  loop_rate: 100.0             # Hz of simulated time: command guard, wheel targets, /clock
  ground_truth_rate: 50.0      # Hz
  real_time_factor: 1.0        # simulated s per wall s; > 1 needs use_sim_time
  clock_start: 1.0             # s, ROS time at the simulator's t = 0 (under use_sim_time)
  path_spacing: 0.01           # m between poses of /ground_truth/path
  path_poses: 5000
  queue_size: 50
  wait_for_controller: true    # simulated time starts once a /cmd_vel publisher is connected
  imu_average: 1               # IMU samples sent as one /imu/data message (their mean rate; simulated plant and IMU node); 4 on a WiFi
  command_guard:
    command_timeout: 0.5       # s without cmd_vel before the wheels stop
    max_wheel_speed: 0.6       # m/s per wheel; both scaled alike (curvature kept)
    max_wheel_acceleration: 2.0  # m/s^2 per wheel while driving (stops are immediate)

estimator:
  publish_rate: 50.0           # Hz of message time; 0 publishes every estimate
  planar_variance: 1.0e-9      # m^2, rad^2: z, roll, pitch of a robot on the floor
  queue_size: 1000             # of the sensor subscribers: the backlog of a pause of the node (4 s of the IMU)

controller:
  pose_timeout: 0.5            # s; an older estimate is not acted on (zero command, status 'holding')
  path_spacing: 0.01           # m between poses of the driven path
  path_poses: 5000
  queue_size: 10

trajectory:
  path_step: 0.01              # m between poses of /reference_path

paths:                         # the odometry path node (playback.launch): estimates drawn as nav_msgs/Path
  spacing: 0.01                # m between poses
  poses: 5000
  period: 0.5                  # s of ROS time between path messages
