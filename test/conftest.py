"""pytest set-up shared by all tests: the package under src/ and the test helpers under
support/ are importable without installing; the ``ros`` marker.

A test that starts a ROS graph (roscore, launch files, nodes) carries ``pytest.mark.ros`` (a
module of them: ``pytestmark = pytest.mark.ros``), so that ``-m "not ros"`` runs the unit tests
alone. A module that uses the graph helpers without the marker is an error at collection.
"""
import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
for path in (HERE.parent / 'src', HERE / 'support'):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

import pytest  # noqa: E402

#: What a module that starts a ROS graph calls.
GRAPH_HELPERS = re.compile(r'\b(ros_graph|Roscore|RosLaunch|launch_and_wait|probe\.start|Graph)\(|run_tests')


def pytest_configure(config):
    config.addinivalue_line('markers', 'ros: the test starts a ROS graph (roscore and nodes); '
                                       '-m "not ros" runs the unit tests alone')


def pytest_collection_modifyitems(config, items):
    unmarked = set()
    for item in items:
        source = Path(str(item.fspath))
        if item.get_closest_marker('ros') is None and source.name.startswith('test_') and \
                GRAPH_HELPERS.search(source.read_text()):
            unmarked.add(source.name)
    if unmarked:
        raise pytest.UsageError(f'{", ".join(sorted(unmarked))}: starts a ROS graph but its tests are not marked '
                                f'ros (pytestmark = pytest.mark.ros)')


@pytest.fixture(scope='module')
def bad_readings_bag(tmp_path_factory):
    """synthetic.write_bad_readings_bag's bag: every kind of reading the door, the tracker or the
    filter turns away, and a mount change."""
    from synthetic import write_bad_readings_bag
    return write_bad_readings_bag(tmp_path_factory.mktemp('bags') / 'bad_readings.bag')


@pytest.fixture(scope='session')
def _dask_processes(tmp_path_factory):
    from dask_processes import DaskProcesses
    cluster = DaskProcesses(tmp_path_factory.mktemp('dask'))
    try:
        yield cluster.start()
    finally:
        cluster.stop()


@pytest.fixture
def dask_cluster(_dask_processes):
    """A dask scheduler and two workers, w1 and w2, as separate processes (dask_processes.py),
    shared by the session's tests; a worker a test killed is running again for the next."""
    _dask_processes.ensure_workers()
    return _dask_processes
