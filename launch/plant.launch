<?xml version="1.0"?>
<!-- The robot side of the paper's graph (its Fig. 6): on the Raspberry Pi, or the simulated plant.

     sim:=true   the simulated plant (nodes/plant_sim): /joint_states, /imu/data, /ground_truth/odom
                 and /clock from diffbot.sim, taking /cmd_vel through the command guard.
     sim:=false  the robot's hardware, on the wall clock, as config/hardware.yaml (or
                 hardware_config:=FILE) describes it:
                   hardware:=real      nodes/plant_hw (encoders, wheel-speed loops, DRV8835) as
                                       /plant and nodes/imu as /imu, on the Pi's devices;
                   hardware:=emulated  nodes/hardware_emulated as /plant: the simulator as the
                                       world behind emulated devices, driven by the same plant
                                       and IMU code (scenario, seed, initial_pose apply; it also
                                       publishes /ground_truth/odom);
                 imu:=bno055|mpu6050 sets imu.type, encoders:=kernel|serial|gpio
                 encoders.backend (empty: hardware.yaml's). hardware_launch:=FILE runs that
                 launch file instead (another robot's hardware; it gets this file's arguments).
     Both publish robot_state_publisher's TF of the wheels from /joint_states and the URDF.
     imu_average:=N sends the mean of every N IMU samples as one message (a WiFi's share;
     diffbot.drivers.imu.ImuAverage), in every mode.

     Who may drive (/diffbot/plant_supervision, diffbot.plant.gate): allowed_publishers:=
     comma-separated node names whose /cmd_vel the plant obeys, e.g. /robot_controller/lqr_DR
     (empty: any node); commands from others are ignored and reported on /diagnostics, and while
     two publishers compete the robot is stopped. See README.md, "Who may drive the robot".

     Two machines: run this on the robot with ROS_MASTER_URI pointing at the laptop's master and
     ROS_IP set to the robot's own address (docs/ros.md), or start it from the laptop with
     launch/remote.launch (a roslaunch <machine> tag). -->
<launch>
  <arg name="sim" default="true"/>
  <arg name="imu" default="bno055"/>
  <arg name="hardware" default="real"/>
  <arg name="encoders" default=""/>
  <arg name="hardware_config" default="$(find diffbot)/config/hardware.yaml"/>
  <arg name="allowed_publishers" default=""/>
  <!-- simulation and emulation -->
  <arg name="scenario" default="paper"/>
  <arg name="seed" default="-1"/>
  <arg name="trajectory" default="paper"/>
  <arg name="initial_pose" default="trajectory"/>
  <arg name="real_time_factor" default="1.0"/>
  <arg name="use_sim_time" default="$(arg sim)"/>
  <!-- IMU samples sent as one /imu/data message (their mean rate); 4 on a WiFi (docs/ros.md);
       empty: config/ros.yaml plant.imu_average -->
  <arg name="imu_average" default=""/>
  <!-- emulation only: a file recording every change of the motor pins' commands ('' none) -->
  <arg name="motor_trace" default=""/>
  <!-- the machine (a roslaunch <machine> name) the plant's nodes run on; empty: this one -->
  <arg name="machine" default=""/>
  <!-- another robot's hardware nodes: a launch file taking this file's arguments; empty: diffbot's -->
  <arg name="hardware_launch" default=""/>

  <param name="/use_sim_time" value="$(arg use_sim_time)"/>
  <include file="$(dirname)/params.launch">
    <arg name="trajectory" value="$(arg trajectory)"/>
  </include>
  <rosparam param="/diffbot/plant_supervision/allow_list/publishers" subst_value="true"
            if="$(eval allowed_publishers != '')">[$(arg allowed_publishers)]</rosparam>

  <group if="$(arg sim)">
    <param name="/diffbot/ros/plant/real_time_factor" value="$(arg real_time_factor)" type="double"/>
    <node name="plant" pkg="diffbot" type="plant_sim" output="screen" required="true"
          machine="$(arg machine)">
      <param name="scenario" value="$(arg scenario)"/>
      <param name="seed" value="$(arg seed)" type="int"/>
      <param name="initial_pose" value="$(arg initial_pose)"/>
      <param name="imu_average" value="$(arg imu_average)" type="int" unless="$(eval imu_average == '')"/>
    </node>
  </group>

  <group unless="$(arg sim)">
    <!-- Anything but real or emulated stops roslaunch here with this sentence as its error. -->
    <arg unless="$(eval hardware in ('real', 'emulated'))" name="hardware_unknown"
         value="$(eval {}['hardware:=' + hardware + ' is not real or emulated'])"/>
    <rosparam command="load" file="$(find diffbot)/config/wheel_loop.yaml" ns="/diffbot/wheel_loop"/>

    <include unless="$(eval hardware_launch == '')" file="$(arg hardware_launch)" pass_all_args="true"/>
    <group if="$(eval hardware_launch == '')">
      <group if="$(eval hardware == 'real')">
        <node name="plant" pkg="diffbot" type="plant_hw" output="screen" required="true"
              machine="$(arg machine)">
          <param name="hardware_config" value="$(arg hardware_config)"/>
          <param name="encoders" value="$(arg encoders)"/>
        </node>
        <!-- an IMU that fails to start (absent, or the robot moved during its calibration) is
             started again; the plant drives on without it meanwhile -->
        <node name="imu" pkg="diffbot" type="imu" output="screen" respawn="true" respawn_delay="5"
              machine="$(arg machine)">
          <param name="hardware_config" value="$(arg hardware_config)"/>
          <param name="imu" value="$(arg imu)"/>
          <param name="imu_average" value="$(arg imu_average)" type="int" unless="$(eval imu_average == '')"/>
        </node>
      </group>
      <node if="$(eval hardware == 'emulated')" name="plant" pkg="diffbot" type="hardware_emulated"
            output="screen" required="true" machine="$(arg machine)">
        <param name="scenario" value="$(arg scenario)"/>
        <param name="seed" value="$(arg seed)" type="int"/>
        <param name="initial_pose" value="$(arg initial_pose)"/>
        <param name="motor_trace" value="$(arg motor_trace)"/>
        <param name="hardware_config" value="$(arg hardware_config)"/>
        <param name="imu" value="$(arg imu)"/>
        <param name="encoders" value="$(arg encoders)"/>
        <param name="imu_average" value="$(arg imu_average)" type="int" unless="$(eval imu_average == '')"/>
      </node>
    </group>
  </group>

  <node name="robot_state_publisher" pkg="robot_state_publisher" type="robot_state_publisher"
        machine="$(arg machine)">
    <param name="publish_frequency" value="20.0"/>
  </node>
</launch>
