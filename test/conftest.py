"""pytest set-up shared by all tests: the package under src/ is importable without installing."""
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / 'src'
if str(SRC) not in sys.path:
    sys.path.insert(0, str(SRC))

import pytest  # noqa: E402


@pytest.fixture(scope='module')
def bad_readings_bag(tmp_path_factory):
    """synthetic.write_bad_readings_bag's bag: every kind of reading the door, the tracker or the
    filter turns away, and a mount change."""
    from synthetic import write_bad_readings_bag
    return write_bad_readings_bag(tmp_path_factory.mktemp('bags') / 'bad_readings.bag')
