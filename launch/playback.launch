<?xml version="1.0"?>
<!-- A recorded run again, on the laptop alone: the bag played (rosbag play clock, use_sim_time)
     into the laptop side's estimator nodes, with the estimates, the ground truth and the paths
     in rviz, as the paper's authors watched their bag (their mobile_robot_all_ekf_bag.launch).

       roslaunch diffbot playback.launch bag:=FILE [rate:=1.0] [rviz:=true] [estimator:=ekf|dead_reckoning|both]

     bag:=FILE                  a bag of the topic contract (controller.launch record:=true's,
                                bags/*.bag): /joint_states, /imu/data, /cmd_vel and, if it has
                                it, /ground_truth/odom are played; nothing else of it (not its
                                recorded estimates: the nodes here make them again)
     rate:=R                    rosbag play's rate (2: twice as fast)
     estimator:=both            which estimator nodes run: ekf, dead_reckoning or both; the
                                EKF (or the one that runs) broadcasts TF odom -> base_link
     ekf:=ekf|ekf_paper         the filter behind /robot_pose_ekf
     imu_mount:=auto            the IMU's mount (estimators.launch: auto, config or "YAW PITCH ROLL")
     rviz:=true                 rviz on config/playback.rviz (fixed frame odom): both estimates,
                                the ground truth, and the paths of each (odometry_path node)
     record:=true out:=FILE     rosbag record of the played topics and the estimates made here
                                (`python -m diffbot replay FILE` reads it)
     exit_when_done:=true       end the whole launch once the bag has been played
     The estimates are those of `python -m diffbot replay FILE` (test/test_ros_playback.py). -->
<launch>
  <arg name="bag"/>
  <arg name="rate" default="1.0"/>
  <arg name="estimator" default="both"/>
  <arg name="ekf" default="ekf"/>
  <arg name="imu_mount" default="auto"/>
  <arg name="rviz" default="true"/>
  <arg name="rviz_config" default="$(find diffbot)/config/playback.rviz"/>
  <arg name="record" default="false"/>
  <arg name="out" default="$(eval optenv('ROS_HOME', env('HOME') + '/.ros') + '/diffbot_playback.bag')"/>
  <arg name="exit_when_done" default="false"/>
  <arg name="played" value="/joint_states /imu/data /cmd_vel /ground_truth/odom"/>
  <arg name="estimates" value="$(eval {'both': '/robot_pose_ekf /robot_pose_estimated', 'ekf': '/robot_pose_ekf', 'dead_reckoning': '/robot_pose_estimated'}.get(estimator, ''))"/>
  <arg name="path_topics" value="$(eval '[' + ', '.join(estimates.split() + ['/ground_truth/odom']) + ']')"/>
  <arg name="wait_for" value="$(eval ' '.join('--wait-for /robot_state_estimate/' + n for n in (('ekf', 'dead_reckoning') if estimator == 'both' else (estimator,))) + (' --wait-for /playback_record' if record else ''))"/>

  <param name="/use_sim_time" value="true"/>
  <include file="$(dirname)/params.launch"/>

  <include file="$(dirname)/estimators.launch">
    <arg name="run" value="$(arg estimator)"/>
    <arg name="tf" value="$(eval 'dead_reckoning' if estimator == 'dead_reckoning' else 'ekf')"/>
    <arg name="ekf" value="$(arg ekf)"/>
    <arg name="imu_mount" value="$(arg imu_mount)"/>
  </include>

  <!-- the wheels' TF from the played /joint_states and the URDF, for the robot model -->
  <node name="robot_state_publisher" pkg="robot_state_publisher" type="robot_state_publisher">
    <param name="publish_frequency" value="20.0"/>
  </node>
  <node name="odometry_path" pkg="diffbot" type="odometry_path" output="screen">
    <rosparam param="topics" subst_value="true">$(arg path_topics)</rosparam>
  </node>

  <node if="$(arg record)" name="playback_record" pkg="rosbag" type="record"
        args="-O $(arg out) $(arg played) $(arg estimates)"/>

  <!-- once every estimator (and the recorder) listens, so that each sees the bag's first message -->
  <node name="player" pkg="diffbot" type="bag_play" output="screen" required="$(arg exit_when_done)"
        args="$(arg wait_for) -- --clock --rate $(arg rate) $(arg bag) --topics $(arg played)"/>

  <node if="$(arg rviz)" name="rviz" pkg="rviz" type="rviz" args="-d $(arg rviz_config)" output="screen"/>
</launch>
