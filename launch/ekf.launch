<?xml version="1.0"?>
<!-- diffbot's EKF alone, for any ROS 1 robot (in the place of the orphaned robot_pose_ekf): it fuses
     a base's wheel odometry (nav_msgs/Odometry: its forward speed and yaw rate, with the message's
     covariance) and an IMU (sensor_msgs/Imu: yaw rate and, with imu_orientation, absolute yaw),
     with the IMU's mounting rotation from TF or given here.

       roslaunch diffbot ekf.launch odom:=/husky_velocity_controller/odom imu:=/imu/data

     odom:=TOPIC              the base's nav_msgs/Odometry
     vo:=TOPIC                visual odometry (nav_msgs/Odometry; its pose changes between messages
                              are fused, as robot_pose_ekf's vo input); '' (the default) off
     imu:=TOPIC               sensor_msgs/Imu (REP-145)
     imu_orientation:=true    fuse the IMU's absolute yaw (the estimate's heading is then the IMU's)
     imu_mount:=tf            none when the IMU's messages are in base_frame, else base_frame -> their
                              frame from /tf_static (auto: the same); config: config/estimation.yaml's;
                              or "YAW PITCH ROLL" (rad)
     joint_states:=false      also fuse /joint_states wheel angles (a diffbot-like robot)
     odom_frame, base_frame   the frames of the output (REP-105)
     publish_tf:=true         broadcast odom_frame -> base_frame
     odom_combined:=true      also publish odom_combined (geometry_msgs/PoseWithCovarianceStamped),
                              robot_pose_ekf's output
     Output: /robot_pose_ekf (nav_msgs/Odometry with pose and twist covariance). -->
<launch>
  <arg name="odom" default="/odom"/>
  <arg name="vo" default=""/>
  <arg name="imu" default="/imu/data"/>
  <arg name="imu_orientation" default="true"/>
  <arg name="imu_mount" default="tf"/>
  <arg name="joint_states" default="false"/>
  <arg name="odom_frame" default="odom"/>
  <arg name="base_frame" default="base_link"/>
  <arg name="publish_tf" default="true"/>
  <arg name="odom_combined" default="true"/>
  <arg name="use_sim_time" default="false"/>

  <param name="/use_sim_time" value="$(arg use_sim_time)"/>
  <include file="$(dirname)/params.launch"/>
  <param name="/diffbot/ros/frames/odom" value="$(arg odom_frame)"/>
  <param name="/diffbot/ros/frames/base_link" value="$(arg base_frame)"/>
  <param name="/diffbot/ros/topics/imu" value="$(arg imu)"/>

  <group ns="robot_state_estimate">
    <node name="ekf" pkg="diffbot" type="estimator" output="screen" required="true">
      <param name="estimator" value="ekf"/>
      <param name="odom_topic" value="$(arg odom)"/>
      <param name="vo_topic" value="$(arg vo)"/>
      <param name="use_joint_states" value="$(arg joint_states)"/>
      <param name="imu_orientation" value="$(arg imu_orientation)"/>
      <param name="imu_mount" value="$(arg imu_mount)"/>
      <param name="publish_tf" value="$(arg publish_tf)"/>
      <param name="odom_combined_topic" value="$(eval '/odom_combined' if odom_combined else '')"/>
    </node>
  </group>
</launch>
