"""Who may drive (diffbot.plant.gate): the allow-list's names, runs, and a name taken over by
another connection; times are plant seconds passed in."""
import pytest

from diffbot.plant.config import AllowListConfig
from diffbot.plant.gate import ADMITTED, NOT_ALLOWED, TAKEN_OVER, CommandGate

NAME = '/robot_controller/lqr_DR'
FIRST, SECOND = '10.0.0.2:40001', '10.0.0.9:51234'


def gate(**allow):
    return CommandGate(AllowListConfig(publishers=(NAME,), **allow))


def test_allow_list_names_must_be_resolved_node_names():
    with pytest.raises(ValueError, match='resolved node name'):
        AllowListConfig(publishers=('lqr_DR',))
    with pytest.raises(ValueError, match='takeover_window'):
        AllowListConfig(takeover_window=0.0)


def test_the_same_publisher_reconnecting_keeps_its_address_and_drives_on():
    g = gate()
    assert g.admit(NAME, 0.0, FIRST) == ADMITTED
    assert g.admit(NAME, 0.05, FIRST) == ADMITTED           # a new TCP connection, same server
    assert g.admit(NAME, 0.10, '') == ADMITTED              # connection not found: not compared
    assert g.takeovers == 0 and g.address(NAME) == FIRST


def test_another_address_under_the_name_within_a_run_is_a_takeover_until_the_run_ends():
    g = gate()
    window = g.config.takeover_window
    g.admit(NAME, 0.0, FIRST)
    assert g.admit(NAME, 0.5 * window, SECOND) == TAKEN_OVER
    taken = g.taken_over(0.5 * window)
    assert (taken.publisher, taken.old, taken.new) == (NAME, FIRST, SECOND)
    last = 0.9 * window
    assert g.admit(NAME, last, FIRST) == TAKEN_OVER         # every command refused in the run
    assert g.taken_over(last + 0.99 * window) is taken      # the run goes on until the pause
    assert g.taken_over(last + 1.01 * window) is None       # paused: the run is over
    assert g.admit(NAME, last + 1.01 * window, SECOND) == ADMITTED   # the next: a new run
    assert g.runs == 2 and g.address(NAME) == SECOND and g.last_takeover is taken


def test_a_publisher_started_again_after_a_pause_starts_a_new_run():
    g = gate()
    window = g.config.takeover_window
    g.admit(NAME, 0.0, FIRST)
    assert g.admit(NAME, window, SECOND) == ADMITTED        # the old one ended, a new one began
    assert g.takeovers == 0 and g.runs == 2


def test_a_clock_that_went_back_starts_a_new_run():
    g = gate()
    g.admit(NAME, 100.0, FIRST)
    assert g.admit(NAME, 1.0, SECOND) == ADMITTED           # a new simulation: time started over
    assert g.runs == 2


def test_names_off_the_allow_list_are_ignored_without_touching_the_run():
    g = gate()
    g.admit(NAME, 0.0, FIRST)
    assert g.admit('/intruder', 0.1, SECOND) == NOT_ALLOWED
    assert g.ignored['/intruder'] == 1 and g.takeovers == 0
    assert not g.in_run(g.config.takeover_window + 0.05)    # the ignored one kept nothing alive
