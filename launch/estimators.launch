<?xml version="1.0"?>
<!-- The estimator nodes of the laptop side, /robot_state_estimate/dead_reckoning (publishing
     /robot_pose_estimated) and /robot_state_estimate/ekf (/robot_pose_ekf), as controller.launch
     and playback.launch run them. They are required: a new one would start at the origin.

     run:=both|ekf|dead_reckoning   which of the two to start
     tf:=ekf|dead_reckoning         which one broadcasts TF odom -> base_link
     ekf:=ekf|ekf_paper             the filter behind /robot_pose_ekf
     gyro_odometry:=true            also /robot_state_estimate/gyro_odometry (publishing
                                    /robot_pose_gyro_odometry): the gyro's heading, the wheels'
                                    distance, the reference the EKF is judged against
     imu_mount:=auto                the IMU's mount for the nodes that read it: auto (none when
                                    its messages are in base_link, else TF base_link -> their
                                    frame), config (config/estimation.yaml), or "YAW PITCH ROLL" -->
<launch>
  <arg name="run" default="both"/>
  <arg name="tf" default="ekf"/>
  <arg name="ekf" default="ekf"/>
  <arg name="gyro_odometry" default="false"/>
  <arg name="imu_mount" default="auto"/>
  <!-- Anything else stops roslaunch here with this sentence as its error. -->
  <arg unless="$(eval run in ('both', 'ekf', 'dead_reckoning'))" name="estimator_unknown"
       value="$(eval {}['estimator:=' + run + ' is not ekf, dead_reckoning or both'])"/>

  <group ns="robot_state_estimate">
    <node if="$(eval run in ('both', 'dead_reckoning'))" name="dead_reckoning" pkg="diffbot"
          type="estimator" output="screen" required="true">
      <param name="estimator" value="dead_reckoning"/>
      <param name="publish_tf" value="$(eval tf == 'dead_reckoning')"/>
    </node>
    <node if="$(eval run in ('both', 'ekf'))" name="ekf" pkg="diffbot" type="estimator"
          output="screen" required="true">
      <param name="estimator" value="$(arg ekf)"/>
      <param name="publish_tf" value="$(eval tf == 'ekf')"/>
      <param name="imu_mount" value="$(arg imu_mount)"/>
    </node>
    <node if="$(arg gyro_odometry)" name="gyro_odometry" pkg="diffbot" type="estimator"
          output="screen" required="true">
      <param name="estimator" value="gyro_odometry"/>
      <param name="imu_mount" value="$(arg imu_mount)"/>
    </node>
  </group>
</launch>
