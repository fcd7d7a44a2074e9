# The plant's supervision (diffbot.plant.config.PlantSupervisionConfig): who may drive, stall
# and encoder watch, the robot side's /diagnostics. Loaded into /diffbot/plant_supervision.
allow_list:
  publishers: []          # resolved node names whose /cmd_vel is obeyed; empty: any node
  compete_window: 0.5     # s; two allowed publishers within it compete: commands refused, robot stops
  takeover_window: 1.0    # s; a pause this long ends a run. Within a run a name's cmd_vel arriving
                          # from another address (a node started under that name) holds the robot
                          # still until cmd_vel pauses this long (README, "Who may drive the robot")
stall:
  min_command: 150.0      # driver units of +-480 (1.9 V)
  min_travel: 0.003       # m a driven wheel must roll within `time`
  time: 0.5               # s
  cooldown: 2.0           # s both motors stay cut after a stall
encoders:
  timeout: 0.2            # s without a reading: lost (ERROR, the hardware plant stops)
  frozen_time: 0.3        # s of identical readings while driven: frozen (ERROR)
diagnostics:
  period: 1.0             # s between /diagnostics messages (a level change goes out at once)
  rate_window: 2.0        # s over which rates are measured
  min_rate_fraction: 0.8  # slower than this fraction of the nominal rate: WARN
  report_time: 5.0        # s a past fault stays reported as WARN
  imu_timeout: 0.5        # s without an IMU sample: lost (ERROR)
