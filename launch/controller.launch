<?xml version="1.0"?>
<!-- The laptop side of the paper's graph (its Fig. 6): both estimators, the trajectory and the
     controller, optionally rviz and a bag of the plant's topics.

     estimator:=ekf|dead_reckoning   which estimate the controller drives on (a remap of
                                     /robot_pose_estimated to /robot_pose_ekf, as in the paper)
                                     and which estimator broadcasts TF odom -> base_link
     ekf:=ekf|ekf_paper              the filter behind /robot_pose_ekf
     gyro_odometry:=true             also gyro odometry (/robot_pose_gyro_odometry; recorded too)
     imu_mount:=auto|config|"Y P R"  the IMU's mount (estimators.launch): auto from the messages'
                                     frame and TF
     controller:=lqr|lqr_paper|pid|pure_pursuit
     trajectory:=paper|straight|square|figure8|FILE.yaml
     rviz:=true                      rviz on config/diffbot.rviz
     record:=true bag:=FILE          rosbag record of the plant's topics and both estimates
     sim:=true                       the plant is simulated: use /clock (use_sim_time)
     exit_when_done:=true            end the whole launch once the trajectory is done
     cmd_vel_stamped:=false          do not also publish each computed command on
                                     /robot_controller/cmd_vel_stamped (geometry_msgs/
                                     TwistStamped, stamped with its estimate's stamp)
     respawn:=true                   start the controller again when it dies (it resumes the
                                     run from its saved progress); the launch then does not end
                                     by itself. The trajectory node is always restarted; the
                                     estimators are not (a new one would start at the origin),
                                     their death ends the launch and the plant's guard stops. -->
<launch>
  <arg name="estimator" default="ekf"/>
  <arg name="ekf" default="ekf"/>
  <arg name="gyro_odometry" default="false"/>
  <arg name="imu_mount" default="auto"/>
  <arg name="recorded_gyro_odometry" value="$(eval '/robot_pose_gyro_odometry' if gyro_odometry else '')"/>
  <arg name="controller" default="lqr"/>
  <arg name="trajectory" default="paper"/>
  <arg name="rviz" default="false"/>
  <arg name="rviz_config" default="$(find diffbot)/config/diffbot.rviz"/>
  <arg name="record" default="false"/>
  <arg name="exit_when_done" default="false"/>
  <arg name="bag" default="$(eval optenv('ROS_HOME', env('HOME') + '/.ros') + '/diffbot.bag')"/>
  <arg name="respawn" default="false"/>
  <arg name="cmd_vel_stamped" default="true"/>
  <arg name="sim" default="false"/>
  <arg name="use_sim_time" default="$(arg sim)"/>
  <!-- false when another launch file of the same roslaunch (sim.launch) loaded them already -->
  <arg name="load_params" default="true"/>

  <param name="/use_sim_time" value="$(arg use_sim_time)"/>
  <include file="$(dirname)/params.launch" if="$(arg load_params)">
    <arg name="trajectory" value="$(arg trajectory)"/>
  </include>

  <include file="$(dirname)/estimators.launch">
    <arg name="tf" value="$(arg estimator)"/>
    <arg name="ekf" value="$(arg ekf)"/>
    <arg name="gyro_odometry" value="$(arg gyro_odometry)"/>
    <arg name="imu_mount" value="$(arg imu_mount)"/>
  </include>

  <node name="trajectory" pkg="diffbot" type="trajectory" output="screen" respawn="true"/>

  <group ns="robot_controller">
    <node name="lqr_DR" pkg="diffbot" type="controller" output="screen" clear_params="true"
          required="$(eval not respawn)" respawn="$(arg respawn)">
      <param name="controller" value="$(arg controller)"/>
      <param name="pose_source" value="$(arg estimator)"/>
      <param name="exit_when_done" value="$(arg exit_when_done)"/>
      <param name="cmd_vel_stamped" value="$(eval 'cmd_vel_stamped' if cmd_vel_stamped else '')" type="str"/>
      <remap from="/robot_pose_estimated" to="/robot_pose_ekf" if="$(eval estimator == 'ekf')"/>
    </node>
  </group>

  <node if="$(arg rviz)" name="rviz" pkg="rviz" type="rviz" args="-d $(arg rviz_config)" output="screen"/>

  <node if="$(arg record)" name="record" pkg="rosbag" type="record"
        args="-O $(arg bag) /joint_states /imu/data /cmd_vel /ground_truth/odom /robot_pose_ekf /robot_pose_estimated /robot_controller/tracking_error /robot_controller/status $(arg recorded_gyro_odometry)"/>
</launch>
