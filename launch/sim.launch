<?xml version="1.0"?>
<!-- Both sides of the graph on one machine: the simulated plant and the controller side, on
     /clock. real_time_factor:=3 runs three times faster than real time. Arguments are those of
     plant.launch and controller.launch (respawn:=true restarts a dead controller). -->
<launch>
  <arg name="estimator" default="ekf"/>
  <arg name="ekf" default="ekf"/>
  <arg name="gyro_odometry" default="false"/>
  <arg name="controller" default="lqr"/>
  <arg name="trajectory" default="paper"/>
  <arg name="scenario" default="paper"/>
  <arg name="seed" default="-1"/>
  <arg name="real_time_factor" default="1.0"/>
  <arg name="rviz" default="false"/>
  <arg name="rviz_config" default="$(find diffbot)/config/diffbot.rviz"/>
  <arg name="record" default="false"/>
  <arg name="exit_when_done" default="false"/>
  <arg name="respawn" default="false"/>
  <arg name="bag" default="$(eval optenv('ROS_HOME', env('HOME') + '/.ros') + '/diffbot.bag')"/>

  <include file="$(dirname)/plant.launch">
    <arg name="sim" value="true"/>
    <arg name="scenario" value="$(arg scenario)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="trajectory" value="$(arg trajectory)"/>
    <arg name="real_time_factor" value="$(arg real_time_factor)"/>
  </include>
  <include file="$(dirname)/controller.launch">
    <arg name="sim" value="true"/>
    <arg name="load_params" value="false"/>
    <arg name="estimator" value="$(arg estimator)"/>
    <arg name="ekf" value="$(arg ekf)"/>
    <arg name="gyro_odometry" value="$(arg gyro_odometry)"/>
    <arg name="controller" value="$(arg controller)"/>
    <arg name="trajectory" value="$(arg trajectory)"/>
    <arg name="rviz" value="$(arg rviz)"/>
    <arg name="rviz_config" value="$(arg rviz_config)"/>
    <arg name="record" value="$(arg record)"/>
    <arg name="exit_when_done" value="$(arg exit_when_done)"/>
    <arg name="respawn" value="$(arg respawn)"/>
    <arg name="bag" value="$(arg bag)"/>
  </include>
</launch>
