"""numba's cached machine code is dropped when a module compiled code is made from changes, so
that a change to a called function in another file (numba checks only the caller's file) is
compiled, not skipped."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def copy_package(tmp_path) -> Path:
    src = tmp_path / 'src'
    shutil.copytree(ROOT / 'src' / 'diffbot', src / 'diffbot', ignore=shutil.ignore_patterns('__pycache__'))
    return src


def import_diffbot(path: Path, **env_extra) -> None:
    env = {k: v for k, v in os.environ.items() if k != 'NUMBA_CACHE_DIR'}
    env.update(PYTHONPATH=str(path), **env_extra)
    subprocess.run([sys.executable, '-c', 'import diffbot'], env=env, check=True)


def cached_file(src: Path) -> Path:
    """A stand-in for one of numba's cache files beside a kernel."""
    f = src / 'diffbot' / 'estimation' / '__pycache__' / 'ekf_math.predict-1.py311.nbi'
    f.parent.mkdir(parents=True, exist_ok=True)
    f.write_bytes(b'cached')
    return f


def edit(path: Path) -> None:
    with open(path, 'a') as f:
        f.write('\n# edited\n')


def test_editing_a_module_compiled_code_calls_into_drops_the_caches(tmp_path):
    src = copy_package(tmp_path)
    import_diffbot(src)
    cached = cached_file(src)
    import_diffbot(src)
    assert cached.exists()                               # the same sources: kept
    edit(src / 'diffbot' / 'kinematics.py')
    import_diffbot(src)
    assert not cached.exists()


def test_editing_a_module_no_compiled_code_comes_from_keeps_the_caches(tmp_path):
    src = copy_package(tmp_path)
    import_diffbot(src)
    cached = cached_file(src)
    edit(src / 'diffbot' / 'plotting.py')
    import_diffbot(src)
    assert cached.exists()


def test_caches_the_user_put_elsewhere_are_left_alone(tmp_path):
    src = copy_package(tmp_path)
    import_diffbot(src)
    cached = cached_file(src)
    edit(src / 'diffbot' / 'kinematics.py')
    import_diffbot(src, NUMBA_CACHE_DIR=str(tmp_path / 'elsewhere'))
    assert cached.exists()


CATKIN_STAND_IN = '''
from pkgutil import extend_path
__extended_path = {src!r}.split(';')
__path__ = extend_path(__path__, __name__)
__path__.insert(0, __extended_path[0] + '/diffbot')
with open(__extended_path[0] + '/diffbot/__init__.py') as __fh:
    exec(__fh.read())
'''


def test_a_catkin_workspace_stand_in_package_checks_the_caches_of_the_modules_it_imports(tmp_path):
    """catkin's devel space runs the package's __init__.py from a stand-in package of its own (as
    its template does), so __file__ is not beside the sources."""
    src = copy_package(tmp_path)
    devel = tmp_path / 'devel' / 'diffbot'
    devel.mkdir(parents=True)
    (devel / '__init__.py').write_text(CATKIN_STAND_IN.format(src=str(src)))
    import_diffbot(tmp_path / 'devel')
    cached = cached_file(src)
    edit(src / 'diffbot' / 'kinematics.py')
    import_diffbot(tmp_path / 'devel')
    assert not cached.exists()
    assert not (devel / '__pycache__' / 'numba-sources.sha1').exists()
