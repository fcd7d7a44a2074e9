"""The plant's supervision configuration, /diffbot/plant_supervision
(config/plant_supervision.yaml): who may drive, stalls, encoder faults, the robot side's
diagnostics. Times in s of plant time."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from diffbot.config import require_positive


@dataclass(frozen=True)
class AllowListConfig:
    """Who may drive. publishers: resolved ROS node names (``/robot_controller/lqr_DR``) whose
    /cmd_vel the plant obeys; empty: any node. compete_window: s; two publishers that both sent
    a command within it compete, and every command is refused until one of them has been silent
    that long. takeover_window: s; a run is a stretch of commands without a pause this long, and
    within a run a publisher's name must keep its connection (diffbot.plant.gate)."""
    publishers: tuple[str, ...] = ()
    compete_window: float = 0.5
    takeover_window: float = 1.0

    def __post_init__(self):
        for name in self.publishers:
            if not (isinstance(name, str) and name.startswith('/') and len(name) > 1):
                raise ValueError(f'publishers: {name!r} is not a resolved node name (e.g. '
                                 f'/robot_controller/lqr_DR)')
        require_positive(self, 'compete_window', 'takeover_window')


@dataclass(frozen=True)
class StallConfig:
    """A wheel is stalled when its motor command stays at least min_command (driver units of
    +-480) for time s while the wheel rolls less than min_travel (m). Both motors are then cut
    and commands refused for cooldown s; the next command after it drives again. Defaults: 150
    of 480 is 1.9 V, 0.5 A into a blocked 120:1 motor; a free wheel at that command rolls about
    0.25 m/s, 12 cm in 0.5 s, far beyond 3 mm (23 encoder counts)."""
    min_command: float = 150.0
    min_travel: float = 0.003
    time: float = 0.5
    cooldown: float = 2.0

    def __post_init__(self):
        require_positive(self, 'min_command', 'min_travel', 'time')
        if not (math.isfinite(self.cooldown) and self.cooldown >= 0.0):
            raise ValueError(f'cooldown must be 0 or more seconds, got {self.cooldown!r}')


@dataclass(frozen=True)
class EncoderWatchConfig:
    """timeout: s without an encoder reading before they count as lost (ERROR; the hardware
    plant stops its motors, its wheel-speed loop being blind). frozen_time: s both wheels'
    readings may stay exactly the same while a motor is driven with at least
    stall.min_command before they count as frozen (ERROR)."""
    timeout: float = 0.2
    frozen_time: float = 0.3

    def __post_init__(self):
        require_positive(self, 'timeout', 'frozen_time')


@dataclass(frozen=True)
class PlantDiagnosticsConfig:
    """The robot side's diagnostics (the laptop side's are diffbot.diagnostics.DiagnosticsConfig).

    period: s between /diagnostics messages (a change of level is published at once).
    rate_window: s over which sensor rates are measured. min_rate_fraction: a sensor slower than
    this fraction of its nominal rate is reported (WARN). report_time: s a past fault (a stall,
    an ignored publisher) stays reported as WARN. imu_timeout: s without an IMU sample before
    the IMU counts as lost (ERROR)."""
    period: float = 1.0
    rate_window: float = 2.0
    min_rate_fraction: float = 0.8
    report_time: float = 5.0
    imu_timeout: float = 0.5

    def __post_init__(self):
        require_positive(self, 'period', 'rate_window', 'report_time', 'imu_timeout')
        if not 0.0 < self.min_rate_fraction <= 1.0:
            raise ValueError(f'min_rate_fraction must be in (0, 1], got {self.min_rate_fraction!r}')


@dataclass(frozen=True)
class PlantSupervisionConfig:
    """/diffbot/plant_supervision: who may drive, stalls, encoder faults, diagnostics."""
    allow_list: AllowListConfig = field(default_factory=AllowListConfig)
    stall: StallConfig = field(default_factory=StallConfig)
    encoders: EncoderWatchConfig = field(default_factory=EncoderWatchConfig)
    diagnostics: PlantDiagnosticsConfig = field(default_factory=PlantDiagnosticsConfig)
