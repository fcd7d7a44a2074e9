"""The outputs a change of the estimation code must reproduce: recorded once, compared by the tests.

``python test/support/golden_outputs.py --write`` records, into test/data/golden_outputs.json, what
``python -m diffbot replay`` writes (a digest of estimates.csv and the whole metrics.json) for
every bag in bags/, the sensor-fault bags (synthetic.write_bad_readings_bag, a bag with stamps
out of order), the Husky bag of ../shared/peer-bags with the README's settings, and what the
closed-loop simulation measures on a few scenarios. test_golden_outputs.py compares the present
code's outputs with them, bit for bit.
"""
from __future__ import annotations

import hashlib
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
for path in (ROOT / 'src', ROOT / 'test' / 'support'):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

GOLDEN = ROOT / 'test' / 'data' / 'golden_outputs.json'
BAGS = ROOT / 'bags'
PEER_BAG = ROOT.parent / 'shared' / 'peer-bags' / 'husky_parking_lot.bag'
HUSKY_ARGS = ('--joint-states-topic', '', '--odom-topic', '/husky_velocity_controller/odom',
              '--imu-orientation', '--imu-mount', '-1.570796327 0 1.570796327')
#: (scenario, controller, estimator, seed) of the closed-loop runs recorded.
CLOSED_LOOP = [('paper', 'lqr', 'ekf', 1), ('paper', 'lqr', 'dead_reckoning', 1), ('paper', 'lqr', 'ekf_paper', 1),
               ('paper', 'pid', 'ekf', 2), ('slip', 'lqr', 'ekf', 1), ('gyro_bias', 'lqr', 'ekf', 1),
               ('paper', 'lqr', 'gyro_odometry', 1)]


def unsorted_bag(path: Path) -> Path:
    """Encoder readings of which every tenth is stamped 0.5 s in the past (test_replay's case)."""
    from diffbot.bag import BagWriter
    from synthetic import Segment, drive, wheel_angles
    d = drive([Segment(1.0, 0.1, 0.1), Segment(1.0, 0.2, 0.2)])
    with BagWriter(path) as w:
        for k, reading in enumerate(wheel_angles(d)):
            stamp = reading.stamp - 0.5 if k % 10 == 5 else reading.stamp
            w.wheels(reading.stamp + 0.001, type(reading)(stamp, reading.left, reading.right))
    return path


def replay_cases(folder: Path) -> dict:
    """Case name -> (bag, extra CLI arguments)."""
    from synthetic import write_bad_readings_bag
    cases = {f'bags/{bag.stem}': (bag, ()) for bag in sorted(BAGS.glob('*.bag'))}
    bad = write_bad_readings_bag(folder / 'bad_readings.bag')
    cases['bad_readings'] = (bad, ())
    cases['bad_readings/given_mount'] = (bad, ('--imu-mount', '0 0 3.0'))
    cases['unsorted_stamps'] = (unsorted_bag(folder / 'unsorted.bag'), ())
    if PEER_BAG.exists():
        cases['husky'] = (PEER_BAG, HUSKY_ARGS)
    return cases


def replay_outputs(bag: Path, extra, out: Path) -> dict:
    """What ``python -m diffbot replay BAG --estimator all`` writes: the exit code, the
    estimates' digest and row count, and metrics.json."""
    from diffbot.cli import main
    code = main(['replay', str(bag), '--estimator', 'all', '--out', str(out), '--force', '--no-progress', *extra])
    csv = (out / 'estimates.csv').read_bytes()
    return {'exit_code': code, 'estimates_sha256': hashlib.sha256(csv).hexdigest(),
            'estimates_rows': csv.count(b'\n') - 1,
            'metrics': json.loads((out / 'metrics.json').read_text())}


def closed_loop_outputs(scenario: str, controller: str, estimator: str, seed: int) -> dict:
    """The metrics and a digest of the rows of one closed-loop run."""
    from diffbot.closed_loop import run_closed_loop
    from diffbot.sim.scenario import load_scenario
    run = run_closed_loop(load_scenario(scenario), controller, estimator, seed=seed)
    metrics = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in run.metrics.items()}
    return {'metrics': metrics, 'rows_sha256': hashlib.sha256(run.rows.tobytes()).hexdigest()}


def record(folder: Path) -> dict:
    out = {'replay': {}, 'closed_loop': {}}
    for name, (bag, extra) in replay_cases(folder).items():
        out['replay'][name] = replay_outputs(bag, extra, folder / name.replace('/', '_'))
    for case in CLOSED_LOOP:
        out['closed_loop']['/'.join(map(str, case))] = closed_loop_outputs(*case)
    return out


if __name__ == '__main__':
    import tempfile
    if sys.argv[1:] != ['--write']:
        sys.exit('usage: python test/support/golden_outputs.py --write')
    with tempfile.TemporaryDirectory() as tmp:
        GOLDEN.parent.mkdir(exist_ok=True)
        GOLDEN.write_text(json.dumps(record(Path(tmp)), indent=1, sort_keys=True) + '\n')
    print(f'wrote {GOLDEN}')
