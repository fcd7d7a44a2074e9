"""A measurement given to a filter by hand: a vector of named state quantities with a covariance.

The sensors' readings become measurements inside the compiled pipeline (diffbot.estimation.
sensors); this value type is what a filter used alone takes (diffbot.estimation.ekf), checked
as the compiled code checks a measurement it makes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from diffbot.estimation.model import ANGULAR, QUANTITIES

_KNOWN = frozenset(QUANTITIES)


class MeasurementError(ValueError):
    """A measurement is malformed (unknown quantity, wrong shapes, non-finite values)."""


@dataclass(frozen=True)
class Measurement:
    """A sensor reading as the filter sees it.

    stamp: s, when it was measured. source: the sensor's name (rejections are counted per source).
    quantities: names from QUANTITIES, one per element of z. z: (m,) values in the quantities'
    units. R: (m, m) covariance, symmetric positive definite.
    """
    stamp: float
    source: str
    quantities: tuple
    z: np.ndarray
    R: np.ndarray

    def __post_init__(self):
        z, R = self.z, self.R
        if not (type(z) is np.ndarray and z.dtype == np.float64 and z.ndim == 1):
            z = np.asarray(z, dtype=float).reshape(-1)
            object.__setattr__(self, 'z', z)
        if not (type(R) is np.ndarray and R.dtype == np.float64 and R.shape == (z.size, z.size)):
            R = np.asarray(R, dtype=float).reshape(z.size, z.size)
            object.__setattr__(self, 'R', R)
        if type(self.quantities) is not tuple:
            object.__setattr__(self, 'quantities', tuple(self.quantities))
        if not _KNOWN.issuperset(self.quantities):
            unknown = [q for q in self.quantities if q not in _KNOWN]
            raise MeasurementError(f'{self.source}: unknown quantity {unknown[0]!r}')
        if len(self.quantities) != z.size:
            raise MeasurementError(f'{self.source}: {len(self.quantities)} quantities, {z.size} values')
        values = R.ravel().tolist()
        if not (math.isfinite(self.stamp) and all(map(math.isfinite, z.tolist())) and all(map(math.isfinite, values))):
            raise MeasurementError(f'{self.source}: non-finite value')
        if not _symmetric_positive_definite(R, values):
            raise MeasurementError(f'{self.source}: covariance is not symmetric positive definite')

    @property
    def angular(self) -> np.ndarray:
        """Boolean mask of the elements whose innovation is an angle."""
        return np.array([q in ANGULAR for q in self.quantities])


def _symmetric_positive_definite(R: np.ndarray, values: list) -> bool:
    """np.allclose(R, R.T) and every eigenvalue (of the lower triangle, as eigvalsh) positive;
    closed forms for the 1x1 and 2x2 that every sensor sends. values: R's elements, row by row."""
    if len(R) == 1:
        return values[0] > 0.0
    if len(R) == 2:
        a, b, c, d = values
        close = abs(b - c) <= 1e-8 + 1e-5 * abs(c) and abs(c - b) <= 1e-8 + 1e-5 * abs(b)
        return close and a > 0.0 and a * d - c * c > 0.0
    return bool(np.allclose(R, R.T) and not np.any(np.linalg.eigvalsh(R) <= 0.0))
