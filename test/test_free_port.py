"""diffbot.ros.launcher.free_port: a port no outgoing connection can be given before it is bound."""
import socket

from diffbot.ros import launcher


def test_a_free_port_lies_below_the_ephemeral_range_and_can_be_bound():
    start = int(launcher.EPHEMERAL_RANGE.read_text().split()[0])
    ports = {launcher.free_port() for _ in range(50)}
    assert all(launcher.LOWEST_PORT <= p < start for p in ports), sorted(ports)
    assert len(ports) > 40                          # drawn at random, not the same each time
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(('127.0.0.1', ports.pop()))


def test_where_the_ephemeral_range_starts_low_the_kernel_chooses(monkeypatch, tmp_path):
    low = tmp_path / 'ip_local_port_range'
    low.write_text('1024\t60999\n')
    monkeypatch.setattr(launcher, 'EPHEMERAL_RANGE', low)
    port = launcher.free_port()
    assert 1024 <= port <= 65535
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(('127.0.0.1', port))
