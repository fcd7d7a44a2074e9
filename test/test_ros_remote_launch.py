"""``roslaunch diffbot remote.launch`` as docs/ros.md tells a user to run it: the plant started on
the robot over SSH by roslaunch's <machine> tag.

The robot is a network namespace running Debian's OpenSSH server (its own configuration, a host
key made for the test, key login for root only, on port 22 of the robot's address: the port is
free in a fresh namespace, as on a Pi); the laptop is another namespace with the master. The
steps are the documented ones, each done as a user does it:
- a key pair for the laptop's user, its public half in the robot's authorized keys;
- ``ssh root@ROBOT true`` once from the laptop, which puts the robot's host key into the
  laptop's known_hosts (roslaunch's SSH client refuses unknown hosts) and shows the login works;
- on the robot, the env-loader of remote.launch's comment (ROS_IP from ``hostname -I``, then
  scripts/env.sh);
- on the laptop, ``roslaunch diffbot remote.launch robot_address:=... robot_user:=root
  robot_env_loader:=...`` (with the simulated plant, a recording, and exit_when_done).
The laptop's side runs with HOME in the test's directory (its ~/.ssh is the test's); the
robot's sessions log into the test's directory (the test's sshd sets ROS_HOME, and DIFFBOT_WS so
that they use this checkout's workspace whatever the login's HOME). The closed loop must do as
well as test_ros_two_hosts.py's. Keys, configuration and daemon are removed afterwards.
"""
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from diffbot.cli.demo import read_run, to_world, tracking_metrics
from diffbot.ros.launcher import Process
from diffbot.trajectory import load_trajectory
from rosgraph_helpers import REPO, launch_and_wait, ros_environment, two_hosts

pytestmark = pytest.mark.ros

SSH_PORT = 22
SSHD_CONFIG = """\
Port {port}
ListenAddress {address}
HostKey {dir}/ssh_host_ed25519_key
PidFile {dir}/sshd.pid
AuthorizedKeysFile {dir}/authorized_keys
StrictModes no
PermitRootLogin prohibit-password
PubkeyAuthentication yes
PasswordAuthentication no
KbdInteractiveAuthentication no
UsePAM no
SetEnv ROS_HOME={robot_home} DIFFBOT_WS={workspace}
LogLevel VERBOSE
"""
# remote.launch's comment, with this checkout in place of /home/pi/diffbot
ENV_LOADER = """\
#!/bin/sh
export ROS_IP=$(hostname -I | cut -d' ' -f1)
exec {repo}/scripts/env.sh "$@"
"""


def keygen(path: Path) -> None:
    subprocess.run(['ssh-keygen', '-q', '-t', 'ed25519', '-N', '', '-C', 'diffbot-test', '-f', str(path)],
                   check=True, capture_output=True, timeout=30)


def wait_listening(netns: str, address: str, port: int, sshd: Process, timeout: float = 10.0) -> None:
    """Until something accepts TCP connections on address:port inside ``netns``."""
    probe = f'import socket; socket.create_connection(("{address}", {port}), 1).close()'
    for _ in range(int(timeout / 0.2)):
        if subprocess.run(['ip', 'netns', 'exec', netns, '/usr/bin/python3', '-c', probe],
                          capture_output=True).returncode == 0:
            return
        if not sshd.running():
            break
        subprocess.run(['sleep', '0.2'])
    raise AssertionError(f'sshd is not listening on {address}:{port}:\n{sshd.output()}')


@pytest.fixture
def privsep_dir():
    """/run/sshd, which sshd needs (privilege separation); made here if missing, and then removed."""
    path = Path('/run/sshd')
    made = not path.exists()
    path.mkdir(mode=0o755, exist_ok=True)
    yield path
    if made:
        shutil.rmtree(path, ignore_errors=True)


def test_remote_launch_starts_the_plant_over_ssh_and_completes_the_paper_trajectory(tmp_path, privsep_dir):
    env = ros_environment()
    trajectory = load_trajectory('paper')
    ssh_dir, home = tmp_path / 'ssh', tmp_path / 'laptop_home'
    for d in (ssh_dir, home / '.ssh', tmp_path / 'robot_home'):
        d.mkdir(parents=True)
    bag = tmp_path / 'laptop.bag'
    try:
        keygen(ssh_dir / 'ssh_host_ed25519_key')
        keygen(home / '.ssh' / 'id_ed25519')                   # the laptop user's key
        shutil.copy(home / '.ssh' / 'id_ed25519.pub', ssh_dir / 'authorized_keys')
        loader = ssh_dir / 'diffbot_env.sh'
        loader.write_text(ENV_LOADER.format(repo=REPO))
        loader.chmod(0o755)
        with two_hosts(tmp_path, '10.232.1') as hosts:
            config = ssh_dir / 'sshd_config'
            config.write_text(SSHD_CONFIG.format(port=SSH_PORT, address=hosts.robot_ip, dir=ssh_dir,
                                                 robot_home=tmp_path / 'robot_home',
                                                 workspace=env['DIFFBOT_WS']))
            sshd = Process(['/usr/sbin/sshd', '-D', '-e', '-f', str(config)], {'PATH': os.defpath},
                           tmp_path / 'sshd.log', netns=hosts.robot_ns)
            try:
                wait_listening(hosts.robot_ns, hosts.robot_ip, SSH_PORT, sshd)
                laptop_env = {**hosts.laptop_env, 'HOME': str(home)}
                laptop_env.pop('SSH_AUTH_SOCK', None)
                known_hosts = home / '.ssh' / 'known_hosts'
                first = subprocess.run(
                    ['ip', 'netns', 'exec', hosts.laptop_ns, 'ssh', '-p', str(SSH_PORT),
                     '-o', 'StrictHostKeyChecking=accept-new', '-o', f'UserKnownHostsFile={known_hosts}',
                     '-o', 'BatchMode=yes', '-i', str(home / '.ssh' / 'id_ed25519'),
                     f'root@{hosts.robot_ip}', 'true'],
                    env=laptop_env, capture_output=True, text=True, timeout=30)
                assert first.returncode == 0, first.stderr + sshd.output()
                assert known_hosts.read_text().strip(), 'ssh wrote no known_hosts entry'
                launch = launch_and_wait(
                    'remote.launch', {'robot_address': hosts.robot_ip, 'robot_user': 'root',
                                      'robot_env_loader': loader, 'sim': True, 'record': True,
                                      'bag': bag, 'exit_when_done': True},
                    laptop_env, tmp_path / 'remote.log', 60.0 + 2.0 * (trajectory.duration + 10.0),
                    netns=hosts.laptop_ns)
                output = launch.output()
            finally:
                sshd.stop()
            sshd_log = sshd.output()
    finally:
        shutil.rmtree(ssh_dir, ignore_errors=True)
        shutil.rmtree(home / '.ssh', ignore_errors=True)
    assert 'Accepted publickey for root' in sshd_log, sshd_log
    assert f'remote[{hosts.robot_ip}-0]: ssh connection created' in output, output[-3000:]
    robot_logs = [p.name for p in (tmp_path / 'robot_home' / 'log').rglob('*.log')]
    assert any(name.startswith('plant') for name in robot_logs), robot_logs   # /plant ran on the robot
    run = read_run(bag)
    metrics = tracking_metrics(trajectory, to_world(trajectory.start_pose(), run.truth))
    print(f'\nremote.launch: {run.end_reason}, RMS cross-track {100 * metrics.rms_cross_track:.2f} cm, '
          f'{100 * metrics.goal_distance:.2f} cm from the goal')
    assert len(run.truth) > 100
    assert run.end_reason == 'goal_reached'
    assert metrics.goal_distance <= 0.05
    assert metrics.rms_cross_track < 0.02
