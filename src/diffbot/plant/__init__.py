"""The robot's plant side, without ROS: who may drive, stalls, the encoders' health, and the
wheel drive from encoder counts to motor commands.

One plant loop, in plant time (s: the simulator's clock, or ROS time on the robot):

    /cmd_vel --> CommandGate: is its publisher allowed, alone, and the connection that has been
                 driving this run? --> PlantGuard (diffbot.safety) --> WheelSetpoint
    encoder readings, motor commands --> StallWatch per wheel, encoder monitor --> hold, cut

- ``config``: PlantSupervisionConfig and its parts (allow-list, stall, encoder watch,
  diagnostics), /diffbot/plant_supervision (config/plant_supervision.yaml).
- ``gate``: CommandGate, the allow-list, competing publishers and a publisher's name taken over
  by another connection.
- ``stall``: StallWatch, one wheel driven without rolling.
- ``health``: the monitors of the robot's encoder and IMU streams (diffbot.diagnostics) and when
  the robot side reports (DiagnosticsSchedule).
- ``supervisor``: PlantSupervisor, the above around the command guard, and the plant's health as
  diffbot.diagnostics.Health (the ROS layer publishes it as diagnostic_msgs).
- ``drive``: WheelDrive, the hardware plant's encoders -> wheel-speed loops -> DRV8835 motors.
"""
