"""The ROS graph's benchmark (diffbot.ros.bench_graph): it reads the CPU time /proc counts, it
attributes each estimate to its sensor message and each command to its estimate and its /cmd_vel,
and on the running graph every estimate and every command is attributed (the controller's
cmd_vel_stamped carries the stamp of an estimate it received) while /cmd_vel stays a Twist.
"""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from diffbot.ros import bench_graph
from diffbot.trajectory import load_trajectory
from rosgraph_helpers import ros_environment

pytestmark = pytest.mark.ros

MS = 1_000_000                                    # ns


def proc_stat_cpu_seconds(pid: int) -> float:
    """utime + stime of /proc/PID/stat, s (10 ms ticks)."""
    stat = Path(f'/proc/{pid}/stat').read_text()
    fields = stat[stat.rindex(')') + 2:].split()      # fields 14 and 15 of the whole line
    return (int(fields[11]) + int(fields[12])) / 100.0


def test_cpu_seconds_reads_the_cpu_time_proc_stat_counts_in_ticks():
    busy = subprocess.Popen([sys.executable, '-c', 'import time\nt = time.process_time()\n'
                             'while time.process_time() - t < 0.4: pass\ntime.sleep(30)'])
    try:
        time.sleep(1.0)                               # the 0.4 s of CPU are spent, then it sleeps
        precise, ticks = bench_graph.cpu_seconds(busy.pid), proc_stat_cpu_seconds(busy.pid)
    finally:
        busy.kill()
        busy.wait()
    assert precise >= 0.4                             # its own count of CPU time
    assert ticks <= precise + 1e-9 < ticks + 0.02     # the same time, stat rounding it to ticks


def test_bench_trajectory_is_the_smallest_figure_eight_that_outlasts_the_drive(tmp_path):
    path = bench_graph.bench_trajectory(tmp_path, 70.0)
    assert path.stem == 'bench_figure8_x3'
    assert load_trajectory(path).duration >= 70.0
    assert load_trajectory(tmp_path / 'bench_figure8_x2.yaml').duration < 70.0


def records_of_a_small_graph():
    """The probe's records of 100 ms, by hand (ns): encoders every 10 ms (stamps 0, 10, ...)
    reaching the probe 1 ms after their stamps, the IMU every 4 ms after 3 ms; estimates stamped
    with a reading's stamp to within float rounding (1 ns), received 5 ms (EKF) and 4 ms (dead
    reckoning) after it; three commands and their /cmd_vel 0.5 ms before the stamped copies."""
    t0 = 1_700_000_000 * 1_000_000_000
    enc = np.array([(t0 + k * 10 * MS, t0 + k * 10 * MS + 1 * MS) for k in range(11)])
    imu = np.array([(t0 + k * 4 * MS, t0 + k * 4 * MS + 3 * MS) for k in range(26)])
    # 20, 40, 60 and 80 ms are encoder and IMU stamps both (the encoders' is fed first), 4 ms
    # an IMU stamp alone.
    ekf = np.array([(t0 + s * MS - 1, t0 + s * MS + 5 * MS) for s in (4, 20, 40, 60, 80)])
    dr = np.array([(t0 + s * MS + 1, t0 + s * MS + 4 * MS) for s in (10, 30, 50, 70)])
    stamped = np.array([(t0 + 40 * MS - 1, t0 + 52 * MS), (t0 + 80 * MS - 1, t0 + 97 * MS),
                        (t0 + 33 * MS, t0 + 99 * MS)])          # the last: no estimate stamped so
    stamped_twist = np.array([[0.1, 0.2], [0.1, 0.3], [0.0, 0.0]])
    cmd = np.array([t0 + 51_500_000, t0 + 96_500_000, t0 + 98_000_000, t0 + 98_500_000])
    cmd_twist = np.array([[0.1, 0.2], [0.1, 0.3], [0.5, 0.5], [0.0, 0.0]])
    return t0, {'joint_states': enc, 'imu': imu, 'ekf': ekf, 'dead_reckoning': dr,
                'cmd_vel_stamped': stamped, 'cmd_vel_stamped_twist': stamped_twist,
                'cmd_vel': cmd, 'cmd_vel_twist': cmd_twist}


def test_latencies_attribute_estimates_to_their_readings_and_commands_to_their_estimates():
    t0, records = records_of_a_small_graph()
    lat = bench_graph.latencies(records, t0, t0 + 200 * MS)
    assert np.array_equal(lat.delivery['joint_states'], np.full(11, 1 * MS))
    assert np.array_equal(lat.delivery['imu'], np.full(26, 3 * MS))
    # stamp to receipt: 5 ms (+1 ns of rounding); after the reading's receipt: 5 - 3 ms for the
    # IMU reading, 5 - 1 ms for the encoders' on a tie
    assert np.array_equal(lat.from_stamp['ekf'], np.full(5, 5 * MS + 1))
    assert np.array_equal(lat.from_receipt['ekf'], [2 * MS, 4 * MS, 4 * MS, 4 * MS, 4 * MS])
    assert np.array_equal(lat.from_stamp['dead_reckoning'], np.full(4, 4 * MS - 1))
    assert np.array_equal(lat.from_receipt['dead_reckoning'], np.full(4, 3 * MS))
    # commands: their /cmd_vel twin (same twist, nearest), from the estimate's stamp and receipt
    assert np.array_equal(lat.command_from_stamp, [11_500_000 + 1, 16_500_000 + 1, 65_500_000])
    assert np.array_equal(lat.command_from_receipt, [6_500_000, 11_500_000])
    assert lat.unmatched == {'ekf: no sensor message of its stamp': 0,
                             'dead_reckoning: no sensor message of its stamp': 0,
                             'command: no EKF estimate of its stamp': 1, 'command: no /cmd_vel twin': 0}


def test_latencies_count_what_they_cannot_attribute_and_keep_to_the_window():
    t0, records = records_of_a_small_graph()
    records['ekf'] = np.vstack([records['ekf'], [(t0 + 7 * MS, t0 + 9 * MS)]])   # no reading at 7 ms
    records['cmd_vel_twist'] = records['cmd_vel_twist'] + 1.0                    # no twin anywhere
    lat = bench_graph.latencies(records, t0 + 6 * MS, t0 + 60 * MS)
    assert lat.unmatched['ekf: no sensor message of its stamp'] == 1
    assert len(lat.from_stamp['ekf']) == 4 and len(lat.from_receipt['ekf']) == 3   # at 9, 9, 25, 45 ms
    assert lat.unmatched['command: no /cmd_vel twin'] == 1    # the one received at 52 ms
    assert len(lat.command_from_stamp) == len(lat.command_from_receipt) == 0
    assert np.array_equal(lat.delivery['joint_states'], np.full(5, 1 * MS))   # received 11 ... 51


def test_match_takes_the_nearest_stamp_within_the_tolerance():
    candidates = np.array([0, 10_000, 20_000])
    assert bench_graph.match(np.array([9_999, 10_000, 10_900, 15_000, 25_000]), candidates,
                             tolerance=1_000).tolist() == [1, 1, 1, -1, -1]
    assert bench_graph.match(np.array([5]), np.array([], dtype=np.int64)).tolist() == [-1]


@pytest.fixture(scope='module')
def running_graph():
    """The bench's graph, driving, with the probe's latencies of 2 s; its topic types; the
    plant's pace before and after it was stopped (SIGSTOP) for 0.6 s, and the latencies of 2 s
    after that; the plant's CPU seconds over 2 s after the master was stopped and the plant
    stopped for 0.6 s again."""
    ros_environment()
    with bench_graph.graph('test') as g:
        path = bench_graph.bench_trajectory(g.folder, 40.0)
        bench_graph.start_graph(g, path)
        g.wait_driving()
        lat = bench_graph.record_latencies(g, 2.0)
        _, _, types = g.master.getTopicTypes(bench_graph.CALLER)
        pace = [bench_graph.plant_pace(g)]
        plant = g.pid('/plant')
        os.kill(plant, signal.SIGSTOP)
        time.sleep(0.6)
        os.kill(plant, signal.SIGCONT)
        deadline = time.monotonic() + 10.0           # its next step sets ~pace (a loaded machine)
        while bench_graph.plant_pace(g) == pace[0] and time.monotonic() < deadline:
            time.sleep(0.1)
        pace.append(bench_graph.plant_pace(g))
        lat_after = bench_graph.record_latencies(g, 2.0)
        g.core.stop()                                # the master gone, the plant falls behind again
        os.kill(plant, signal.SIGSTOP)
        time.sleep(0.6)
        os.kill(plant, signal.SIGCONT)
        time.sleep(1.0)
        cpu = bench_graph.cpu_seconds(plant)
        time.sleep(2.0)
        loop_cpu = bench_graph.cpu_seconds(plant) - cpu   # its loop steps the simulator (10-15 % of a core)
    return lat, dict(types), (pace, lat_after), loop_cpu


def test_every_estimate_and_command_of_the_running_graph_is_attributed(running_graph):
    lat, _, _, _ = running_graph
    assert set(lat.unmatched.values()) == {0}, lat.unmatched
    assert 30 <= len(lat.command_from_stamp) <= 50            # 20 Hz for 2 s
    assert 80 <= len(lat.from_stamp['ekf']) <= 120            # 50 Hz
    # a command comes after the reading its estimate carries the stamp of, and from an estimate
    # younger than the controller's pose_timeout (0.5 s, config/ros.yaml)
    assert 0 < lat.command_from_stamp.min() and lat.command_from_stamp.max() < 500 * MS


def test_cmd_vel_stays_a_twist_and_the_stamped_copy_is_a_twist_stamped(running_graph):
    _, types, _, _ = running_graph
    assert types['/cmd_vel'] == 'geometry_msgs/Twist'
    assert types[bench_graph.STAMPED_TOPIC] == 'geometry_msgs/TwistStamped'


def test_the_plant_counts_how_far_it_fell_behind_its_pace_and_the_bench_reports_it(running_graph):
    _, _, ((before, after), _), _ = running_graph
    assert after['resets'] >= before['resets'] + 1
    assert after['behind'] - before['behind'] >= 0.5           # stopped for 0.6 s
    figure = bench_graph._pace_figure(before, after)
    assert figure.samples == [after['behind']]
    assert f'{after["resets"] - before["resets"]} of them during the latency window' in figure.note


def test_after_falling_behind_the_plant_stamps_the_present_and_the_controller_drives_on(running_graph):
    """Stamps left 0.6 s in the past would make every estimate older than the controller's
    pose_timeout (0.5 s): it would hold still for good."""
    _, _, (_, lat), _ = running_graph
    for topic in ('joint_states', 'imu'):
        assert np.median(lat.delivery[topic]) < 200 * MS, topic
    assert len(lat.command_from_stamp) >= 20 and lat.command_from_stamp.max() < 500 * MS


def test_the_plant_goes_on_when_it_falls_behind_while_the_master_is_gone(running_graph):
    """Counting a fall behind its pace must not make the plant's loop wait for the master, or end
    with it: the loop still runs (and uses CPU) after the master stopped and it fell behind."""
    *_, loop_cpu = running_graph
    assert loop_cpu > 0.05, f'the plant used {loop_cpu:.3f} s of CPU in 2 s: its loop has stopped'
