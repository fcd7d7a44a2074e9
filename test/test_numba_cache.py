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
