"""diffbot: state estimation and trajectory tracking for a differential-drive robot.

The core (everything in this package except ``diffbot.ros``) never imports rospy. Frames and
units follow REP-103: x forward, y left, z up, metres, radians, seconds.
"""
import hashlib
import os
import re
import shutil
from pathlib import Path

__version__ = '0.1.0'

#: The folders whose modules hold numba-compiled code.
_COMPILED_IN = ('.', 'estimation', 'sim')
_IMPORT = re.compile(r'^from diffbot\.([\w.]+) import ([\w, ()]+)', re.M)


def _compiled_sources(here: Path) -> list:
    """The modules compiled code is made from: those that use numba, and the diffbot modules
    they import (the functions and constants the kernels take from them)."""
    sources = set()
    for folder in _COMPILED_IN:
        for path in (here / folder).glob('*.py'):
            text = path.read_text()
            if 'numba' not in text:
                continue
            sources.add(path)
            for module, names in _IMPORT.findall(text):
                base = here.joinpath(*module.split('.'))
                for candidate in [base.with_suffix('.py'), base / '__init__.py'] + [
                        base / f'{name.strip("() ")}.py' for name in names.split(',')]:
                    if candidate.is_file():
                        sources.add(candidate)
    return sorted(sources)


def _use_numba_cache_by_sources() -> None:
    """Point numba's cache at a folder named by the state of every module compiled code comes
    from. numba keys each cached function on its own file alone, so a kernel calling functions of
    other files (estimation.ekf_batch calls ekf_math, which calls kinematics) would go on running
    the old code after those files changed. A NUMBA_CACHE_DIR set by the user is left alone."""
    if 'NUMBA_CACHE_DIR' in os.environ:
        return
    # the package's sources: in a catkin workspace this file is run by devel's stand-in package,
    # whose __path__ leads on to the sources
    here = next((Path(p).resolve() for p in __path__ if (Path(p) / 'kinematics.py').is_file()), None)
    if here is None or not os.access(here, os.W_OK):
        return
    stamp = hashlib.sha1()
    for path in _compiled_sources(here):
        st = path.stat()
        stamp.update(f'{path.relative_to(here)} {st.st_mtime_ns} {st.st_size}\n'.encode())
    caches = here / '__pycache__'
    folder = caches / f'numba-{stamp.hexdigest()[:16]}'
    for old in caches.glob('numba-*'):
        if old != folder:
            shutil.rmtree(old, ignore_errors=True)
    os.environ['NUMBA_CACHE_DIR'] = str(folder)


_use_numba_cache_by_sources()
