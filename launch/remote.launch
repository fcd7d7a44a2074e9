<?xml version="1.0"?>
<!-- The whole graph started from the laptop: the master and the controller side here, the plant
     on the robot over SSH, with a roslaunch <machine> tag.

     On the robot: the diffbot checkout set up (bash scripts/setup.sh), and an env-loader script that
     sets ROS_IP to the robot's own address and runs its arguments in diffbot's environment
     (scripts/env.sh does the latter), for example /home/pi/diffbot_env.sh:
         #!/bin/sh
         export ROS_IP=$(hostname -I | cut -d' ' -f1)
         exec /home/pi/diffbot/scripts/env.sh "$@"
     On the laptop: ROS_IP set to the laptop's address, ROS_MASTER_URI=http://LAPTOP_IP:11311,
     SSH key login to the robot, and the robot's host key in ~/.ssh/known_hosts (roslaunch's SSH
     client refuses unknown hosts). Then: roslaunch diffbot remote.launch robot_address:=ROBOT_IP
     See docs/ros.md. -->
<launch>
  <arg name="robot_address" default="raspberrypi.local"/>
  <arg name="robot_user" default="pi"/>
  <arg name="robot_env_loader" default="/home/pi/diffbot_env.sh"/>
  <arg name="sim" default="false"/>
  <arg name="imu" default="bno055"/>
  <arg name="hardware" default="real"/>
  <arg name="hardware_launch" default=""/>
  <arg name="encoders" default="kernel"/>
  <arg name="imu_average" default=""/>
  <!-- only the laptop's controller may drive the robot (see README, "Who may drive the robot") -->
  <arg name="allowed_publishers" default="/robot_controller/lqr_DR"/>
  <arg name="estimator" default="ekf"/>
  <arg name="controller" default="lqr"/>
  <arg name="trajectory" default="paper"/>
  <arg name="rviz" default="false"/>
  <arg name="record" default="false"/>
  <arg name="bag" default="$(eval optenv('ROS_HOME', env('HOME') + '/.ros') + '/diffbot.bag')"/>
  <arg name="exit_when_done" default="false"/>

  <machine name="robot" address="$(arg robot_address)" user="$(arg robot_user)"
           env-loader="$(arg robot_env_loader)" timeout="20"/>

  <include file="$(dirname)/plant.launch">
    <arg name="machine" value="robot"/>
    <arg name="sim" value="$(arg sim)"/>
    <arg name="imu" value="$(arg imu)"/>
    <arg name="hardware" value="$(arg hardware)"/>
    <arg name="hardware_launch" value="$(arg hardware_launch)"/>
    <arg name="encoders" value="$(arg encoders)"/>
    <arg name="imu_average" value="$(arg imu_average)"/>
    <arg name="allowed_publishers" value="$(arg allowed_publishers)"/>
    <arg name="trajectory" value="$(arg trajectory)"/>
  </include>
  <include file="$(dirname)/controller.launch">
    <arg name="load_params" value="false"/>
    <arg name="sim" value="$(arg sim)"/>
    <arg name="estimator" value="$(arg estimator)"/>
    <arg name="controller" value="$(arg controller)"/>
    <arg name="trajectory" value="$(arg trajectory)"/>
    <arg name="rviz" value="$(arg rviz)"/>
    <arg name="record" value="$(arg record)"/>
    <arg name="bag" value="$(arg bag)"/>
    <arg name="exit_when_done" value="$(arg exit_when_done)"/>
  </include>
</launch>
