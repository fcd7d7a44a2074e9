"""diffbot: state estimation and trajectory tracking for a differential-drive robot.

The core (everything in this package except ``diffbot.ros``) never imports rospy. Frames and
units follow REP-103: x forward, y left, z up, metres, radians, seconds.
"""
import hashlib
import os
import shutil
from pathlib import Path

__version__ = '0.1.0'

#: The folders whose modules numba-compiled code is made from (kernels, the functions they call,
#: the constants they read).
_COMPILED_FROM = ('.', 'estimation', 'sim')


def _use_numba_cache_by_sources() -> None:
    """Point numba's cache at a folder named by the state of every module compiled code comes
    from. numba keys each cached function on its own file alone, so a kernel calling functions of
    other files (estimation.ekf_batch calls ekf_math, which calls kinematics) would go on running
    the old code after those files changed. A NUMBA_CACHE_DIR set by the user is left alone."""
    if 'NUMBA_CACHE_DIR' in os.environ:
        return
    here = Path(__file__).resolve().parent
    stamp = hashlib.sha1()
    for folder in _COMPILED_FROM:
        for path in sorted((here / folder).glob('*.py')):
            st = path.stat()
            stamp.update(f'{path.relative_to(here)} {st.st_mtime_ns} {st.st_size}\n'.encode())
    caches = here / '__pycache__'
    if not os.access(here, os.W_OK):
        return
    folder = caches / f'numba-{stamp.hexdigest()[:16]}'
    for old in caches.glob('numba-*'):
        if old != folder:
            shutil.rmtree(old, ignore_errors=True)
    os.environ['NUMBA_CACHE_DIR'] = str(folder)


_use_numba_cache_by_sources()
