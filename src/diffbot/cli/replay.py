"""``python -m diffbot replay BAG``: recorded sensor data through the estimators, offline."""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Optional

from diffbot import config as cfg
from diffbot.bag import Topics
from diffbot.bag.contract import SENSORS
from diffbot.estimation import ESTIMATORS, load_estimation_config, load_geometry
from diffbot.estimation.config import MountConfig, SensorsConfig
from diffbot.estimation.mount import ImuMount, parse_mount
from diffbot.plotting import PathPlotter
from diffbot.replay import OutputExists, check_outputs, run_replay, write_outputs


def topic_setting(sensor) -> str:
    """The name of a sensor's topic setting: ``--odom-topic``'s ``odom_topic``."""
    return f'{sensor.flag.replace("-", "_")}_topic'


#: A ``--sensors FILE``: the same settings as the replay flags, for another robot's bag. A topic
#: per sensor of the contract (``joint_states_topic``, ``imu_topic``, ``odom_topic``, ...;
#: an empty string switches one off). imu_orientation: fuse the IMU's absolute yaw. imu_mount:
#: (yaw, pitch, roll) rad of base_link -> imu_link, or empty to take it from /tf_static or the
#: configuration. sensors: per-sensor fusion settings, as the ``sensors`` section of
#: config/estimation.yaml.
SensorSetup = dataclasses.make_dataclass('SensorSetup', [
    (topic_setting(s), str, dataclasses.field(default=getattr(Topics(), s.field) or '')) for s in SENSORS] + [
    ('imu_orientation', bool, False), ('imu_mount', tuple, ()), ('sensors', Optional[SensorsConfig], None)],
    frozen=True)


def add_parsers(sub) -> None:
    p = sub.add_parser('replay', help='replay a bag through the estimators (no ROS master needed)',
                       description='Replay a ROS 1 bag through the estimators and write estimates.csv, '
                                   'metrics.json and trajectory.png.')
    p.add_argument('bag', help='ROS 1 bag file')
    p.add_argument('--out', default='out/replay', help='output folder (default: out/replay)')
    p.add_argument('--force', action='store_true', help='overwrite existing outputs')
    add_settings_arguments(p)
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    p.add_argument('--strict', action='store_true',
                   help='exit code 1 when any reading was dropped or rejected, or the gyro disagrees '
                        'with the wheels (otherwise a warning)')
    p.set_defaults(func=run)


def add_settings_arguments(p) -> None:
    """The flags that say how to replay a bag: estimators, topics, sensors, robot, configuration
    (read by ``settings_from_args``)."""
    p.add_argument('--estimator', default='all', choices=list(ESTIMATORS) + ['all'],
                   help='which estimator(s) to run (default: all)')
    for s in SENSORS:
        default = getattr(Topics(), s.field)
        p.add_argument(f'--{s.flag}-topic', default=default, help=f'{s.description} (default {default or "off"})')
    p.add_argument('--cmd-topic', default='/cmd_vel')
    p.add_argument('--truth-topic', default='/ground_truth/odom')
    p.add_argument('--imu-orientation', action='store_true', help="fuse the IMU's absolute yaw")
    p.add_argument('--imu-mount', default=None, metavar='"YAW PITCH ROLL"',
                   help='base_link -> imu_link rotation in radians (static-transform order)')
    p.add_argument('--imu-frame', default='imu_link',
                   help="the IMU's frame, whose base_link transform in /tf_static is its mount (default imu_link)")
    p.add_argument('--sensors', default=None, metavar='FILE', help='YAML with the settings above')
    p.add_argument('--robot', default=None, metavar='FILE', help='robot geometry YAML (default config/robot.yaml)')
    p.add_argument('--config', default=None, metavar='FILE',
                   help='estimation YAML (default config/estimation.yaml)')


def chosen_estimators(args) -> list:
    """The estimators --estimator names ('all': every one)."""
    return list(ESTIMATORS) if args.estimator == 'all' else [args.estimator]


def _error(message: str) -> int:
    print(f'diffbot replay: error: {message}', file=sys.stderr)
    return 2


def _parse_mount(text: str) -> MountConfig:
    try:
        return parse_mount(text)
    except ValueError as exc:
        raise cfg.ConfigError(f'--imu-mount: {exc}') from None


def settings_from_args(args) -> tuple:
    """(geometry, estimation config, topics, mount) from the flags of ``add_settings_arguments``
    and the optional --sensors file. Raises cfg.ConfigError for a bad file or flag."""
    geometry = load_geometry(args.robot)
    config = load_estimation_config(args.config)
    setup = SensorSetup(**{topic_setting(s): getattr(args, topic_setting(s)) or '' for s in SENSORS},
                        imu_orientation=args.imu_orientation)
    if args.sensors:
        setup = cfg.from_mapping(SensorSetup, cfg.load_yaml(args.sensors), 'sensors file')
    mount = None
    if args.imu_mount:
        mount = ImuMount(_parse_mount(args.imu_mount))
    elif setup.imu_mount:
        if len(setup.imu_mount) != 3:
            raise cfg.ConfigError('sensors file: imu_mount wants [yaw, pitch, roll]')
        mount = ImuMount(MountConfig(*setup.imu_mount))
    sensors = setup.sensors or config.sensors
    if setup.imu_orientation and 'yaw' not in sensors.imu_orientation.fuse:
        sensors = dataclasses.replace(sensors, imu_orientation=dataclasses.replace(
            sensors.imu_orientation, fuse=('yaw',)))
    config = dataclasses.replace(config, sensors=sensors)
    topics = Topics(**{s.field: getattr(setup, topic_setting(s)) or None for s in SENSORS},
                    cmd_vel=args.cmd_topic or None, ground_truth=args.truth_topic or None)
    return geometry, config, topics, mount


def run(args) -> int:
    out = Path(args.out)
    try:
        geometry, config, topics, mount = settings_from_args(args)
        check_outputs(out, args.force)
    except (cfg.ConfigError, ValueError, OutputExists) as exc:
        return _error(str(exc))
    with PathPlotter() as plotter:            # matplotlib's import and the plot on the other core
        result = run_replay(args.bag, chosen_estimators(args), topics, geometry, config, mount,
                            imu_frame=args.imu_frame, progress=not args.no_progress)
        wrote_any = any(len(t.rows) for t in result.tracks.values())
        if wrote_any or result.error is None:
            write_outputs(result, out, draw=plotter.plot_paths)
            plot_error = plotter.wait()
            if plot_error:
                return _error(plot_error)
    if result.error:
        return _error(result.error + (f' (wrote what could be read to {out})' if wrote_any else ''))
    _print_report(result, out)
    gyro = result.gyro_check.message if result.gyro_check and result.gyro_check.problem else None
    warnings = [w for w in (gyro, result.warning) if w]      # a wrong gyro first: it causes rejections
    for warning in warnings:
        print(f'diffbot replay: warning: {warning}', file=sys.stderr)
    return 1 if warnings and args.strict else 0


def _print_report(result, out: Path) -> None:
    print(f'IMU mount: {result.imu_mount}')
    print(f'{"estimator":<16}{"estimates":>10}{"pos RMSE m":>12}{"hdg RMSE rad":>14}{"final err m":>13}  final pose')
    for name, m in result.metrics.items():
        if name in ('bag_rejected', 'gyro_check'):
            continue
        fp = m.get('final_pose')
        pose = f'({fp["x"]:.3f}, {fp["y"]:.3f}, {fp["theta"]:.3f})' if fp else '-'
        print(f'{name:<16}{m["estimates"]:>10}{_fmt(m.get("position_rmse")):>12}'
              f'{_fmt(m.get("heading_rmse")):>14}{_fmt(m.get("final_position_error")):>13}  {pose}')
    print(f'wrote {out}/estimates.csv, metrics.json, trajectory.png')


def _fmt(v) -> str:
    return '-' if v is None else f'{v:.4f}'
