"""numba for diffbot's compiled parts: the decorator they use, and the core's plain functions they call.

Compiled modules take ``njit`` from here. Importing this module also registers the plain-Python
functions of ``diffbot.kinematics`` with numba, so that compiled code calls the very functions the
rest of the package (the robot's side included, which never imports numba) runs as Python.
Each compiled function is cached on disk beside its module (``cache=True``).
"""
from __future__ import annotations

import functools

import numba
from numba.extending import register_jitable

from diffbot import kinematics

#: The decorator of every compiled function: nopython mode, cached beside its source.
njit = functools.partial(numba.njit, cache=True)

#: The core's plain functions that compiled code calls.
JITABLE = (kinematics.body_from_wheels, kinematics.wheels_from_body, kinematics.matrix, kinematics.sinc,
           kinematics.dsinc, kinematics.arc_step, kinematics.arc_step_jacobians)

for _function in JITABLE:
    register_jitable(_function)
