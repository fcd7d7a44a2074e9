"""Load: the EKF node fed an IMU at 1 kHz and encoders at 200 Hz for 60 s, in real time.

A generator (reliability_probe.py load) publishes a robot on a steady arc: wheel angles
quantised to the encoders' 1440 counts and a gyro that agrees with them (upside down, biased,
noisy), each message stamped with its nominal time on the wall clock. The EKF node runs alone
on its own master. The run keeps up when
- every message the generator published was received and used: the node's /diagnostics count
  as received exactly what was sent, and nothing was dropped for want of time (no backlog, no
  reading that came too late for the ordering);
- its inbox does not grow: it ends empty, and at its deepest it held less than a tenth of a
  second of readings (120);
- the delay from a message's stamp to the published estimate that used it (the first estimate
  stamped at or after it, received by a subscriber) stays bounded: its 99th percentile below
  the ordering's ``reorder_wait`` (0.1 s: a reading waiting longer would let the ordering treat
  the other sensor as silent), and it does not grow from the first ten seconds to the last.
The figures (p50, p99 and the generator's own lateness) are printed and written to
``load.json`` in the test's directory; docs/reliability.md quotes a run.
"""
import json
import os
import time

import numpy as np

import pytest

from diffbot.ros.launcher import Process
from rosgraph_helpers import ros_environment, ros_graph
import reliability_probe as probe


pytestmark = pytest.mark.ros
DURATION = 60.0
IMU_HZ, ENCODER_HZ = 1000.0, 200.0
REORDER_WAIT = 0.1          # s, config/estimation.yaml
EKF = '/robot_state_estimate/ekf'

LAUNCH = '''<launch>
  <include file="$(find diffbot)/launch/params.launch"/>
  <group ns="robot_state_estimate">
    <node name="ekf" pkg="diffbot" type="estimator" output="screen" required="true">
      <param name="estimator" value="ekf"/>
    </node>
  </group>
</launch>'''


def delays(sensor_stamps: np.ndarray, est_stamps: np.ndarray, est_received: np.ndarray) -> np.ndarray:
    """For each sensor stamp, the wall time from it to the receipt of the first estimate
    stamped at or after it (NaN when no estimate came after it)."""
    order = np.argsort(est_stamps, kind='stable')
    stamps, received = est_stamps[order], est_received[order]
    # the first estimate stamped >= s that was received (estimates arrive in stamp order)
    i = np.searchsorted(stamps, sensor_stamps - 1e-9)
    out = np.full(sensor_stamps.shape, np.nan)
    ok = i < len(stamps)
    out[ok] = received[i[ok]] - sensor_stamps[ok]
    return out


def run_load(tmp_path, launch_text: str, duration: float, imu_hz: float, encoder_hz: float):
    """The EKF node of ``launch_text`` fed by the generator for ``duration`` s, recorded: the
    recording (the estimates and /diagnostics) and the generator's record of what it sent."""
    out, sent = tmp_path / 'probe.jsonl', tmp_path / 'sent.npz'
    (tmp_path / 'load.launch').write_text(launch_text)
    with ros_graph(tmp_path) as env:
        recorder = probe.start('record', [out, '/robot_pose_ekf:odom', '/diagnostics:diag'], env,
                               tmp_path / 'probe.log')
        launch = Process(['roslaunch', '--wait', str(tmp_path / 'load.launch')], env,
                         tmp_path / 'launch.log')
        generator = probe.start('load', [sent, duration, imu_hz, encoder_hz], env,
                                tmp_path / 'generator.log')
        try:
            assert generator.wait(duration + 60.0) == 0, generator.output()[-3000:]
            time.sleep(2.5)                  # the last diagnostics (every second)
            assert launch.running(), launch.output()[-3000:]
        finally:
            generator.stop()
            launch.stop()
            recorder.stop()
    return out, np.load(sent)


def test_the_ekf_node_keeps_up_with_a_1khz_imu_and_200hz_encoders(tmp_path):
    ros_environment()
    load_before = os.getloadavg()
    out, data = run_load(tmp_path, LAUNCH, DURATION, IMU_HZ, ENCODER_HZ)
    load_after = os.getloadavg()
    est = probe.records(out, '/robot_pose_ekf')
    est_stamps = np.array([r['stamp'] for r in est])
    est_received = np.array([r['wall'] for r in est])
    imu_delay = delays(data['imu_stamps'], est_stamps, est_received)
    enc_delay = delays(data['enc_stamps'], est_stamps, est_received)
    every = np.concatenate([imu_delay, enc_delay])
    stamps = np.concatenate([data['imu_stamps'], data['enc_stamps']])
    lateness = np.concatenate([data['imu_sent'] - data['imu_stamps'], data['enc_sent'] - data['enc_stamps']])
    p50, p99 = np.nanpercentile(every, [50, 99])
    t0 = stamps.min()
    first = np.nanmedian(every[stamps < t0 + 10.0])
    last = np.nanmedian(every[stamps > t0 + DURATION - 10.0])
    figures = {'imu_hz': IMU_HZ, 'encoder_hz': ENCODER_HZ, 'duration_s': DURATION,
               'messages': int(len(every)), 'estimates': len(est),
               'delay_p50_ms': 1e3 * p50, 'delay_p99_ms': 1e3 * p99,
               'delay_max_ms': 1e3 * float(np.nanmax(every)),
               'imu_delay_p50_ms': 1e3 * float(np.nanpercentile(imu_delay, 50)),
               'imu_delay_p99_ms': 1e3 * float(np.nanpercentile(imu_delay, 99)),
               'encoder_delay_p50_ms': 1e3 * float(np.nanpercentile(enc_delay, 50)),
               'encoder_delay_p99_ms': 1e3 * float(np.nanpercentile(enc_delay, 99)),
               'first_10s_median_ms': 1e3 * first, 'last_10s_median_ms': 1e3 * last,
               'generator_late_p50_ms': 1e3 * float(np.percentile(lateness, 50)),
               'generator_late_p99_ms': 1e3 * float(np.percentile(lateness, 99)),
               'load_average_before_after': [load_before[0], load_after[0]]}
    diags = probe.records(out, '/diagnostics')
    final = {s['name']: s for s in diags[-1]['status']}
    estimate = final[f'{EKF}: estimate']['values']
    figures.update(inbox_max=int(estimate['inbox_max']),
                   received_imu=int(final[f'{EKF}: /imu/data']['values']['received']),
                   received_joint_states=int(final[f'{EKF}: /joint_states']['values']['received']),
                   rejected={k: v for k, v in estimate.items() if k.startswith('rejected/')})
    (tmp_path / 'load.json').write_text(json.dumps(figures, indent=1))
    print('\nload figures:', json.dumps(figures, indent=1))

    assert figures['received_imu'] == len(data['imu_stamps'])
    assert figures['received_joint_states'] == len(data['enc_stamps'])
    dropped = {k: v for k, v in figures['rejected'].items()
               if k.endswith('/backlog') or k.endswith('/late') or 'out_of_order' in k}
    assert not dropped, dropped
    assert int(estimate['inbox']) == 0
    assert figures['inbox_max'] < 0.1 * (IMU_HZ + ENCODER_HZ)
    assert not np.isnan(every[stamps < stamps.max() - 1.0]).any()
    assert p99 < REORDER_WAIT
    assert last <= first + 0.01


SMALL_INBOX_LAUNCH = LAUNCH.replace(
    '<include file="$(find diffbot)/launch/params.launch"/>',
    '<include file="$(find diffbot)/launch/params.launch"/>\n'
    '  <param name="/diffbot/ros/estimator/queue_size" value="1"/>')


def test_an_inbox_smaller_than_a_publish_slots_messages_is_read_before_it_is_full(tmp_path):
    """estimator.queue_size 1: the node's inbox holds 5 messages, fewer than the 7 that come
    between two publications at the paper's rates (IMU 250 Hz, encoders 100 Hz, 50 estimates a
    second), which the node otherwise leaves unread until one may give a due estimate. It reads
    them when the inbox is full: nothing is dropped as backlog, and every slot is published."""
    assert SMALL_INBOX_LAUNCH != LAUNCH          # the queue size really set
    ros_environment()
    duration = 8.0
    out, _ = run_load(tmp_path, SMALL_INBOX_LAUNCH, duration, 250.0, 100.0)
    final = {s['name']: s for s in probe.records(out, '/diagnostics')[-1]['status']}
    estimate = final[f'{EKF}: estimate']['values']
    assert int(estimate['inbox_max']) < 5
    assert not {k: v for k, v in estimate.items() if k.endswith('/backlog')}, estimate
    stamps = np.array([r['stamp'] for r in probe.records(out, '/robot_pose_ekf')])
    assert len(stamps) > 0.8 * 50 * duration, len(stamps)
