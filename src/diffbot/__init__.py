"""diffbot: state estimation and trajectory tracking for a differential-drive robot.

The core (everything in this package except ``diffbot.ros``) never imports rospy. Frames and
units follow REP-103: x forward, y left, z up, metres, radians, seconds.
"""
import hashlib
import os
import re
from pathlib import Path

__version__ = '0.1.0'

#: The folders whose modules hold numba-compiled code.
_COMPILED_IN = ('.', 'estimation', 'sim')
_IMPORT = re.compile(r'^from diffbot\.([\w.]+) import ([\w, ()]+)', re.M)


def source_dir():
    """The folder the package's modules are imported from, a Path (None if not found).

    In a catkin workspace this file is run by devel's stand-in package, whose ``__path__`` leads
    on to that folder.
    """
    return next((Path(p).resolve() for p in __path__ if (Path(p) / 'kinematics.py').is_file()), None)


def _compiled_sources(here: Path) -> list:
    """The modules compiled code is made from: those that use numba, and the diffbot modules
    they import (the functions and constants the kernels take from them)."""
    sources = set()
    for folder in _COMPILED_IN:
        for path in (here / folder).glob('*.py'):
            text = path.read_text()
            if 'numba' not in text and 'diffbot.jit' not in text:
                continue
            sources.add(path)
            for module, names in _IMPORT.findall(text):
                base = here.joinpath(*module.split('.'))
                for candidate in [base.with_suffix('.py'), base / '__init__.py'] + [
                        base / f'{name.strip("() ")}.py' for name in names.split(',')]:
                    if candidate.is_file():
                        sources.add(candidate)
    return sorted(sources)


def _drop_stale_numba_caches() -> None:
    """Delete numba's cached machine code when a module compiled code is made from has changed.

    numba caches each compiled function beside its source and keys it on that one file alone, so
    a kernel calling functions of other files (estimation.step calls estimation.dead_reckoning, which calls
    kinematics) would go on running the old code after those files changed. A stamp of those
    modules (paths, timestamps, sizes) is kept beside the caches; when it no longer matches, the
    caches go and numba compiles afresh. With NUMBA_CACHE_DIR set, numba's caches are elsewhere
    and left alone.
    """
    if 'NUMBA_CACHE_DIR' in os.environ:
        return
    here = source_dir()
    if here is None or not os.access(here, os.W_OK):
        return
    stamp = hashlib.sha1()
    for path in _compiled_sources(here):
        st = path.stat()
        stamp.update(f'{path.relative_to(here)} {st.st_mtime_ns} {st.st_size}\n'.encode())
    marker = here / '__pycache__' / 'numba-sources.sha1'
    try:
        if marker.read_text() == stamp.hexdigest():
            return
    except OSError:
        pass
    for cached in [*here.rglob('*.nbi'), *here.rglob('*.nbc')]:
        cached.unlink(missing_ok=True)
    marker.parent.mkdir(exist_ok=True)
    fresh = marker.with_name(f'{marker.name}.{os.getpid()}')
    fresh.write_text(stamp.hexdigest())
    fresh.replace(marker)


_drop_stale_numba_caches()
