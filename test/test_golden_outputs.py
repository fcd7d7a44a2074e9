"""The estimation code reproduces its recorded outputs (test/golden_outputs.py), bit for bit.

Every bag of bags/ and the sensor-fault bags replayed by the command line (estimates.csv's
digest, metrics.json), the Husky bag where ../shared is present, and a few closed-loop runs.
A change that is meant to move a number re-records them (``python test/golden_outputs.py
--write``) and says why in its commit.
"""
import json

import pytest

import golden_outputs as golden

RECORDED = json.loads(golden.GOLDEN.read_text())


@pytest.fixture(scope='module')
def cases(tmp_path_factory):
    return golden.replay_cases(tmp_path_factory.mktemp('golden'))


@pytest.mark.parametrize('name', sorted(RECORDED['replay']))
def test_replay_outputs_are_the_recorded_ones(name, cases, tmp_path):
    if name not in cases:
        assert name == 'husky' and not golden.PEER_BAG.exists()
        return
    bag, extra = cases[name]
    assert golden.replay_outputs(bag, extra, tmp_path) == RECORDED['replay'][name]


@pytest.mark.parametrize('case', sorted(RECORDED['closed_loop']))
def test_closed_loop_outputs_are_the_recorded_ones(case):
    scenario, controller, estimator, seed = case.split('/')
    assert golden.closed_loop_outputs(scenario, controller, estimator, int(seed)) == RECORDED['closed_loop'][case]
