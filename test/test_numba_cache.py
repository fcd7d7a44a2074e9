"""numba's compiled code is cached in a folder named by the modules it is made from, so that a
change to a called function in another file (numba checks only the caller's file) recompiles."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def cache_dir(src: Path) -> str:
    env = {k: v for k, v in os.environ.items() if k != 'NUMBA_CACHE_DIR'}
    env['PYTHONPATH'] = str(src)
    return subprocess.run([sys.executable, '-c', 'import os, diffbot; print(os.environ["NUMBA_CACHE_DIR"])'],
                          capture_output=True, text=True, env=env, check=True).stdout.strip()


def test_editing_a_module_compiled_code_calls_into_moves_the_cache_and_drops_the_old(tmp_path):
    src = tmp_path / 'src'
    shutil.copytree(ROOT / 'src' / 'diffbot', src / 'diffbot', ignore=shutil.ignore_patterns('__pycache__'))
    first = cache_dir(src)
    assert first == cache_dir(src)                       # the same sources, the same folder
    Path(first).mkdir(parents=True)
    with open(src / 'diffbot' / 'kinematics.py', 'a') as f:
        f.write('\n# edited\n')
    second = cache_dir(src)
    assert second != first and Path(second).parent == Path(first).parent
    assert not Path(first).exists()


def test_a_cache_folder_the_user_chose_is_kept(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), PYTHONPATH=str(ROOT / 'src'))
    out = subprocess.run([sys.executable, '-c', 'import os, diffbot; print(os.environ["NUMBA_CACHE_DIR"])'],
                         capture_output=True, text=True, env=env, check=True).stdout.strip()
    assert out == str(tmp_path)


def test_editing_a_module_no_compiled_code_comes_from_keeps_the_cache(tmp_path):
    src = tmp_path / 'src'
    shutil.copytree(ROOT / 'src' / 'diffbot', src / 'diffbot', ignore=shutil.ignore_patterns('__pycache__'))
    first = cache_dir(src)
    with open(src / 'diffbot' / 'bench.py', 'a') as f:
        f.write('\n# edited\n')
    assert cache_dir(src) == first


CATKIN_STAND_IN = '''
from pkgutil import extend_path
__extended_path = {src!r}.split(';')
__path__ = extend_path(__path__, __name__)
__path__.append(__extended_path[0] + '/diffbot')
with open(__extended_path[0] + '/diffbot/__init__.py') as __fh:
    exec(__fh.read())
'''


def test_a_catkin_workspace_stand_in_package_uses_the_cache_beside_the_modules_it_imports(tmp_path):
    """catkin's devel space runs the package's __init__.py from a stand-in package of its own (as
    its template does), so __file__ is not beside the sources: the cache must be beside the
    modules that are imported."""
    src = tmp_path / 'src'
    shutil.copytree(ROOT / 'src' / 'diffbot', src / 'diffbot', ignore=shutil.ignore_patterns('__pycache__'))
    devel = tmp_path / 'devel' / 'diffbot'
    devel.mkdir(parents=True)
    (devel / '__init__.py').write_text(CATKIN_STAND_IN.format(src=str(src)))
    env = {k: v for k, v in os.environ.items() if k != 'NUMBA_CACHE_DIR'}
    env['PYTHONPATH'] = str(tmp_path / 'devel')
    out = subprocess.run([sys.executable, '-c', 'import os, diffbot, diffbot.kinematics as k; '
                          'print(os.environ["NUMBA_CACHE_DIR"]); print(k.__file__)'],
                         capture_output=True, text=True, env=env, check=True).stdout.split()
    assert 'devel' not in out[0]
    assert Path(out[0]).parent == Path(out[1]).resolve().parent / '__pycache__'
